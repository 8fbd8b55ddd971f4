//! A routing instance: depot, waypoints, the 3D Euclidean distance matrix and the fleet.
//! Instances round-trip through JSON so that any solve can be saved and replayed.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// The fleet: identical UAVs with a route bound D (metres) each.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fleet {
    /// Number of UAVs m.
    pub uavs: usize,
    /// Route bound D per UAV in metres (endurance × speed).
    pub route_bound_m: f64,
    /// Cruise speed, m/s; mission time = distance / speed.
    pub speed_mps: f64,
}

/// A square matrix of distances between nodes; node 0 is the depot, nodes 1..=n the waypoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DistanceMatrix {
    pub size: usize,
    /// Row-major `size × size`.
    pub data: Vec<f64>,
}

impl DistanceMatrix {
    /// 3D Euclidean distances between `points`.
    pub fn euclidean(points: &[[f64; 3]]) -> Self {
        let size = points.len();
        let mut data = vec![0.0; size * size];
        for i in 0..size {
            for j in 0..size {
                let p = points[i];
                let q = points[j];
                data[i * size + j] = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            }
        }
        DistanceMatrix { size, data }
    }
    /// Distance from node `i` to node `j`.
    #[inline]
    pub fn d(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.size + j]
    }
}

/// A routing instance.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Instance {
    pub name: String,
    /// Node 0: the depot at mission altitude above the take-off point (ENU metres).
    pub depot: [f64; 3],
    /// Nodes 1..=n: the waypoints (ENU metres).
    pub waypoints: Vec<[f64; 3]>,
    /// The waypoint ids (as in waypoints.csv) of nodes 1..=n.
    pub waypoint_ids: Vec<usize>,
    pub fleet: Fleet,
    /// Distances between nodes 0..=n.
    pub dist: DistanceMatrix,
}

/// Shortest leg between two waypoints, metres: closer waypoints are one point given twice.
pub const MIN_LEG_M: f64 = 1e-3;
/// Longest distance an instance may hold, metres (a hundred times round the Earth).
pub const MAX_DISTANCE_M: f64 = 4e9;

impl Instance {
    /// An instance with 3D Euclidean distances.
    pub fn new(
        name: impl Into<String>,
        depot: [f64; 3],
        waypoints: Vec<[f64; 3]>,
        waypoint_ids: Vec<usize>,
        fleet: Fleet,
    ) -> Result<Self> {
        let mut pts = Vec::with_capacity(waypoints.len() + 1);
        pts.push(depot);
        pts.extend_from_slice(&waypoints);
        let mut inst = Instance {
            name: name.into(),
            depot,
            dist: DistanceMatrix::euclidean(&pts),
            waypoints,
            waypoint_ids,
            fleet,
        };
        inst.validate()?;
        inst.tighten_route_bound();
        Ok(inst)
    }

    /// Lowers the route bound D to Σᵢ (d₀ᵢ + dᵢ₀) when it is larger: by the triangle inequality
    /// no route can be longer (each leg a → b is at most a → depot → b), so the instance is the
    /// same, but a D of 10⁹ m used as the models' big-M breaks HiGHS's tolerances (routes that
    /// skip waypoints were reported optimal).
    fn tighten_route_bound(&mut self) {
        let all: f64 = (1..=self.n()).map(|i| self.d(0, i) + self.d(i, 0)).sum();
        if all > 0.0 && all < self.fleet.route_bound_m {
            self.fleet.route_bound_m = all;
        }
    }

    /// An instance with given distances (node 0 the depot, then the waypoints): the legs'
    /// lengths as flown, when they are not straight lines.
    pub fn with_distances(
        name: impl Into<String>,
        depot: [f64; 3],
        waypoints: Vec<[f64; 3]>,
        waypoint_ids: Vec<usize>,
        fleet: Fleet,
        dist: DistanceMatrix,
    ) -> Result<Self> {
        let mut inst = Instance { name: name.into(), depot, dist, waypoints, waypoint_ids, fleet };
        inst.validate()?;
        inst.tighten_route_bound();
        Ok(inst)
    }

    /// Number of waypoints n.
    pub fn n(&self) -> usize {
        self.waypoints.len()
    }

    /// Distance between nodes `i` and `j` (0 = depot).
    #[inline]
    pub fn d(&self, i: usize, j: usize) -> f64 {
        self.dist.d(i, j)
    }

    /// Whether d_ij = d_ji for all pairs (to 1e-9 relative).
    pub fn is_symmetric(&self) -> bool {
        let n = self.n();
        (0..=n).all(|i| (i + 1..=n).all(|j| (self.d(i, j) - self.d(j, i)).abs() <= 1e-9 * self.d(i, j).abs().max(1.0)))
    }

    /// Checks shapes and values.
    pub fn validate(&self) -> Result<()> {
        let n = self.n();
        let what = format!("instance {}", self.name);
        if self.waypoint_ids.len() != n {
            return Err(Error::input(what, format!("{} waypoint ids for {n} waypoints", self.waypoint_ids.len())));
        }
        // the exports map route nodes to waypoints by id: a repeated one would put two nodes on
        // one waypoint and leave another unflown
        let mut seen = std::collections::HashSet::with_capacity(n);
        if let Some(id) = self.waypoint_ids.iter().find(|id| !seen.insert(**id)) {
            return Err(Error::input(
                what,
                format!("waypoint_ids: id {id} is given twice; every waypoint needs its own"),
            ));
        }
        if self.dist.size != n + 1 {
            return Err(Error::input(
                what,
                format!(
                    "dist.size = {0}: a distance matrix of {0} × {0}, expected {1} × {1} (the depot and {n} waypoints)",
                    self.dist.size,
                    n + 1
                ),
            ));
        }
        if self.dist.data.len() != (n + 1) * (n + 1) {
            return Err(Error::input(
                what,
                format!(
                    "dist.data holds {} entries; a {1} × {1} distance matrix (the depot and {n} waypoints) needs {2}",
                    self.dist.data.len(),
                    n + 1,
                    (n + 1) * (n + 1)
                ),
            ));
        }
        if let Some(v) = self.dist.data.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
            return Err(Error::input(what, format!("distance {v} must be finite and ≥ 0")));
        }
        if let Some(v) = self.dist.data.iter().find(|v| **v > MAX_DISTANCE_M) {
            return Err(Error::input(
                what,
                format!("distance {v} m is beyond any flight (at most {MAX_DISTANCE_M:e} m): are the units metres?"),
            ));
        }
        // Two waypoints at one point: the models' distance-flow subtour elimination needs every
        // leg between waypoints to have a length (a cycle of zero-length legs carries its flow
        // unchanged and was accepted as a route set that skips waypoints).
        for i in 1..=n {
            for j in i + 1..=n {
                let d = self.d(i, j).min(self.d(j, i));
                if d < MIN_LEG_M {
                    return Err(Error::input(
                        what,
                        format!(
                            "waypoints {i} and {j} (ids {} and {}) are {d:e} m apart, less than {MIN_LEG_M} m: one \
                             capture point given twice; merge them",
                            self.waypoint_ids[i - 1],
                            self.waypoint_ids[j - 1]
                        ),
                    ));
                }
            }
        }
        if self.fleet.uavs == 0 {
            return Err(Error::input(what, "fleet.uavs must be ≥ 1"));
        }
        if !(self.fleet.route_bound_m > 0.0 && self.fleet.route_bound_m.is_finite()) {
            return Err(Error::input(
                what,
                format!("fleet.route_bound_m = {} must be positive", self.fleet.route_bound_m),
            ));
        }
        if !(self.fleet.speed_mps > 0.0 && self.fleet.speed_mps.is_finite()) {
            return Err(Error::input(what, format!("fleet.speed_mps = {} must be positive", self.fleet.speed_mps)));
        }
        Ok(())
    }

    /// Saves as pretty JSON (written to a temporary file, then renamed).
    pub fn save_json(&self, path: &Path) -> Result<()> {
        crate::io::write_json(path, self)
    }

    /// Loads and validates an instance saved by [`Instance::save_json`], including
    /// [`Instance::check_metric`]: a hand-edited matrix that breaks what the models and their
    /// reductions assume is refused, never solved into a wrong "optimal".
    pub fn load_json(path: &Path) -> Result<Self> {
        let mut inst: Instance = crate::io::read_json(path)?;
        inst.validate().map_err(|e| Error::parse(path, e.to_string()))?;
        inst.check_metric().map_err(|e| Error::parse(path, e.to_string()))?;
        inst.tighten_route_bound();
        Ok(inst)
    }

    /// Checks that the distances can be flown and form a metric: a zero diagonal, no entry
    /// shorter than the straight line between its nodes' coordinates (a leg cannot be shorter
    /// than that), and the triangle inequality (arc elimination, the flow bounds and the
    /// round-trip precheck rely on it), each within a relative 1e-9. Terraplan's own instances
    /// hold it by construction (legs as flown, closed under shortest paths). O(n³).
    pub fn check_metric(&self) -> Result<()> {
        let n1 = self.n() + 1;
        let what = format!("instance {}", self.name);
        let tol = |v: f64| 1e-9 * v.abs().max(1.0);
        let mut pts = Vec::with_capacity(n1);
        pts.push(self.depot);
        pts.extend_from_slice(&self.waypoints);
        for i in 0..n1 {
            if self.d(i, i) != 0.0 {
                return Err(Error::input(
                    what,
                    format!("d[{i}][{i}] = {} must be 0 (a node is no distance from itself)", self.d(i, i)),
                ));
            }
            for j in 0..n1 {
                let (p, q) = (pts[i], pts[j]);
                let e = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                if self.d(i, j) < e - tol(e) {
                    return Err(Error::input(
                        what,
                        format!(
                            "d[{i}][{j}] = {:.3} m is shorter than the straight line between the two nodes' coordinates ({e:.3} m): \
                             no leg can be flown that short",
                            self.d(i, j)
                        ),
                    ));
                }
            }
        }
        for k in 0..n1 {
            for i in 0..n1 {
                let dik = self.d(i, k);
                for j in 0..n1 {
                    let via = dik + self.d(k, j);
                    if self.d(i, j) > via + tol(via) {
                        return Err(Error::input(
                            what,
                            format!(
                                "d[{i}][{j}] = {:.3} m is longer than d[{i}][{k}] + d[{k}][{j}] = {via:.3} m: the matrix breaks the \
                                 triangle inequality the models rely on; give its shortest-path closure (flying {i} → {k} → {j} \
                                 is a way from {i} to {j})",
                                self.d(i, j)
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trip_and_distances() {
        let fleet = Fleet { uavs: 2, route_bound_m: 1000.0, speed_mps: 8.0 };
        let inst =
            Instance::new("t", [0.0, 0.0, 10.0], vec![[3.0, 4.0, 10.0], [0.0, 0.0, 22.0]], vec![0, 1], fleet).unwrap();
        assert!((inst.d(0, 1) - 5.0).abs() < 1e-12 && (inst.d(0, 2) - 12.0).abs() < 1e-12);
        assert!((inst.d(1, 2) - 13.0).abs() < 1e-12);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("i.json");
        inst.save_json(&p).unwrap();
        let back = Instance::load_json(&p).unwrap();
        assert_eq!(back.dist, inst.dist);
        assert_eq!(back.fleet, inst.fleet);
    }

    /// The three non-metric instances of the fault report are refused by name when loaded.
    #[test]
    fn non_metric_matrices_are_refused() {
        let fleet = Fleet { uavs: 2, route_bound_m: 5000.0, speed_mps: 8.0 };
        let pts = vec![[300.0, 0.0, 50.0], [300.0, 400.0, 50.0], [0.0, 400.0, 50.0]];
        let good = Instance::new("t", [0.0, 0.0, 50.0], pts, vec![0, 1, 2], fleet).unwrap();
        assert!(good.check_metric().is_ok());
        let edit = |f: &dyn Fn(&mut Instance)| {
            let mut i = good.clone();
            f(&mut i);
            i.check_metric().unwrap_err().to_string()
        };
        let size = good.dist.size;
        // one entry made 10× smaller than its straight line
        let e = edit(&|i| i.dist.data[size + 2] /= 10.0);
        assert!(e.contains("d[1][2]") && e.contains("shorter than the straight line"), "{e}");
        // a non-zero diagonal
        let e = edit(&|i| i.dist.data[0] = 50.0);
        assert!(e.contains("d[0][0] = 50") && e.contains("must be 0"), "{e}");
        // one depot distance ×10: longer than going over another waypoint
        let e = edit(&|i| i.dist.data[1] *= 10.0);
        assert!(e.contains("triangle inequality") && e.contains("d[0][1]"), "{e}");
        // and through the file, naming it
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.json");
        let mut bad = good.clone();
        bad.dist.data[1] *= 10.0;
        bad.save_json(&p).unwrap();
        let e = Instance::load_json(&p).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("triangle"), "{e}");
    }

    /// A waypoint id given twice (the exports map nodes to waypoints by id: two nodes would land on
    /// one waypoint and another go unflown) is refused; NaN, which Python's json writes, is named.
    #[test]
    fn repeated_ids_and_nan_are_refused_by_name() {
        let fleet = Fleet { uavs: 2, route_bound_m: 5000.0, speed_mps: 8.0 };
        let pts = vec![[300.0, 0.0, 50.0], [300.0, 400.0, 50.0], [0.0, 400.0, 50.0]];
        let e = Instance::new("t", [0.0, 0.0, 50.0], pts, vec![4, 7, 4], fleet).unwrap_err().to_string();
        assert!(e.contains("waypoint_ids") && e.contains("id 4 is given twice"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("nan.json");
        std::fs::write(&p, r#"{"name": "x", "route_bound_m": NaN}"#).unwrap();
        let e = Instance::load_json(&p).unwrap_err().to_string();
        assert!(e.contains("nan.json") && e.contains("no NaN"), "{e}");
    }
}
