//! Deterministic test and benchmark instances like the paper's: grid waypoints at a fixed height
//! over mild random relief, the depot at the grid centre at mission altitude.

use serde::{Deserialize, Serialize};

use super::heuristic::SplitMix64;
use super::{Fleet, Instance};
use crate::Result;

/// A generated grid instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridSpec {
    pub cols: usize,
    pub rows: usize,
    /// Waypoint spacing, metres (the paper's cell size is 130 m at 150 m AGL).
    pub spacing_m: f64,
    /// Height of the waypoints (and the depot) above the ground, metres.
    pub altitude_m: f64,
    /// Peak-to-peak-ish amplitude of the relief, metres.
    pub relief_m: f64,
    pub seed: u64,
    pub uavs: usize,
    pub route_bound_m: f64,
    pub speed_mps: f64,
}

impl Default for GridSpec {
    /// The paper's scale: 10 × 10 waypoints 130 m apart, 150 m AGL, 3 UAVs, D = 4800 m, 8 m/s.
    fn default() -> Self {
        GridSpec {
            cols: 10,
            rows: 10,
            spacing_m: 130.0,
            altitude_m: 150.0,
            relief_m: 30.0,
            seed: 1,
            uavs: 3,
            route_bound_m: 4800.0,
            speed_mps: 8.0,
        }
    }
}

impl GridSpec {
    /// A short name: `grid10x10-s130-seed1`.
    pub fn name(&self) -> String {
        format!("grid{}x{}-s{}-seed{}", self.cols, self.rows, self.spacing_m, self.seed)
    }

    /// Builds the instance (ids 0..n in row-major order).
    pub fn generate(&self) -> Result<Instance> {
        let mut rng = SplitMix64::new(self.seed);
        // relief: a sum of four sinusoids with random directions, wavelengths 300–1200 m and phases
        let waves: Vec<[f64; 4]> = (0..4)
            .map(|_| {
                let th = rng.next_f64() * std::f64::consts::TAU;
                let k = std::f64::consts::TAU / (300.0 + 900.0 * rng.next_f64());
                [k * th.cos(), k * th.sin(), rng.next_f64() * std::f64::consts::TAU, 0.5 + 0.5 * rng.next_f64()]
            })
            .collect();
        let amp = self.relief_m / 4.0;
        let ground =
            |x: f64, y: f64| waves.iter().map(|w| amp * w[3] * (w[0] * x + w[1] * y + w[2]).sin()).sum::<f64>();
        let mut wps = Vec::with_capacity(self.cols * self.rows);
        for r in 0..self.rows {
            for c in 0..self.cols {
                let x = c as f64 * self.spacing_m;
                let y = r as f64 * self.spacing_m;
                wps.push([x, y, ground(x, y) + self.altitude_m]);
            }
        }
        let cx = (self.cols as f64 - 1.0) * self.spacing_m / 2.0;
        let cy = (self.rows as f64 - 1.0) * self.spacing_m / 2.0;
        let depot = [cx, cy, ground(cx, cy) + self.altitude_m];
        let ids = (0..wps.len()).collect();
        let fleet = Fleet { uavs: self.uavs, route_bound_m: self.route_bound_m, speed_mps: self.speed_mps };
        Instance::new(self.name(), depot, wps, ids, fleet)
    }
}

/// A small random instance: `n` waypoints uniform in a `side_m` square at 150 m ± relief, the
/// depot at the centre; for tests.
pub fn random_instance(n: usize, side_m: f64, uavs: usize, route_bound_m: f64, seed: u64) -> Result<Instance> {
    let mut rng = SplitMix64::new(seed);
    let wps: Vec<[f64; 3]> =
        (0..n).map(|_| [rng.next_f64() * side_m, rng.next_f64() * side_m, 150.0 + 20.0 * rng.next_f64()]).collect();
    let fleet = Fleet { uavs, route_bound_m, speed_mps: 8.0 };
    Instance::new(format!("random{n}-seed{seed}"), [side_m / 2.0, side_m / 2.0, 160.0], wps, (0..n).collect(), fleet)
}
