//! Deterministic synthetic terrains at the paper's point counts.
//!
//! * [`SyntheticKind::Coastal`] — Point Loma-like: open sea at 0 m to the west, a steep sea cliff
//!   along a wavy coastline, a north-south ridge near 130 m, ravines cut into its western flank,
//!   and a gentler fall to a bay in the east.
//! * [`SyntheticKind::Desert`] — Death Valley-like: a basin floor near −80 m, a range front to the
//!   east and overlapping alluvial fans spreading from canyon mouths onto the floor, with shallow
//!   channels: moderate curvature everywhere.
//!
//! The shape parameters (coastline phase, ravine and fan positions, roughness) are drawn from a
//! seeded ChaCha8 generator, and LiDAR-like noise is i.i.d. Gaussian with the given σ from an
//! independent stream of the same seed, so the noise-free surface is kept beside the noisy heights.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::GridCloud;
use crate::{Error, Result};

/// Which synthetic terrain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SyntheticKind {
    Coastal,
    Desert,
}

impl std::fmt::Display for SyntheticKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SyntheticKind::Coastal => "coastal",
            SyntheticKind::Desert => "desert",
        })
    }
}

/// Everything that determines a synthetic terrain.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SyntheticSpec {
    pub kind: SyntheticKind,
    /// Extent east-west, metres (the grid spans `[0, width_m]`).
    pub width_m: f64,
    /// Extent north-south, metres.
    pub height_m: f64,
    /// Nodes along x.
    pub nx: usize,
    /// Nodes along y.
    pub ny: usize,
    /// Standard deviation of the added LiDAR-like noise, metres.
    pub noise_sigma_m: f64,
    pub seed: u64,
}

/// A random but seed-determined set of shape parameters.
struct Shape {
    phase: [f64; 4],
    features: Vec<[f64; 4]>,
    bumps: Vec<[f64; 5]>,
}

impl Shape {
    fn draw(kind: SyntheticKind, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7e55_a1a2);
        let phase = [0.0; 4].map(|_: f64| rng.random::<f64>() * std::f64::consts::TAU);
        let n_features = match kind {
            SyntheticKind::Coastal => 5, // ravines
            SyntheticKind::Desert => 6,  // fans
        };
        // Features spread along y with jitter: [position, width, depth/height, extra].
        let features = (0..n_features)
            .map(|k| {
                let base = (k as f64 + 0.5) / n_features as f64;
                [
                    base + (rng.random::<f64>() - 0.5) * 0.6 / n_features as f64,
                    rng.random::<f64>(),
                    rng.random::<f64>(),
                    rng.random::<f64>(),
                ]
            })
            .collect();
        // Smooth roughness: a sum of Gaussian bumps [x, y, radius, amplitude sign, unused].
        let bumps = (0..40)
            .map(|_| {
                [
                    rng.random::<f64>(),
                    rng.random::<f64>(),
                    0.02 + 0.05 * rng.random::<f64>(),
                    rng.random::<f64>() * 2.0 - 1.0,
                    0.0,
                ]
            })
            .collect();
        Shape { phase, features, bumps }
    }

    fn roughness(&self, u: f64, v: f64) -> f64 {
        self.bumps
            .iter()
            .map(|b| {
                let r2 = ((u - b[0]).powi(2) + (v - b[1]).powi(2)) / (b[2] * b[2]);
                b[3] * (-r2).exp()
            })
            .sum()
    }
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Noise-free coastal height at metres `(x, y)` of a `w × h` extent.
fn coastal(s: &Shape, x: f64, y: f64, w: f64, h: f64) -> f64 {
    use std::f64::consts::TAU;
    let (u, v) = (x / w, y / h);
    // Coastline and ridge line, both wavy in y.
    let coast = w * (0.16 + 0.035 * (TAU * 1.3 * v + s.phase[0]).sin() + 0.015 * (TAU * 3.1 * v + s.phase[1]).sin());
    let ridge = w * (0.47 + 0.04 * (TAU * 0.8 * v + s.phase[2]).sin());
    let inland = x - coast;
    if inland <= 0.0 {
        return 0.0; // the sea
    }
    let across = (x - ridge) / (0.24 * w);
    let mut z = 18.0 + 112.0 * (-across * across).exp();
    // Ravines on the western flank, fading out towards the ridge crest.
    let west = smoothstep(ridge, coast, x);
    for f in &s.features {
        let yc = f[0] * h + 0.05 * h * (TAU * u * 1.5 + f[3] * TAU).sin();
        let width = (0.015 + 0.02 * f[1]) * h;
        let depth = 12.0 + 22.0 * f[2];
        z -= depth * west * (-((y - yc) / width).powi(2)).exp();
    }
    z += 2.5 * s.roughness(u, v);
    // The cliff: from the sea to the top over about 25 m, steepest in the middle.
    z.max(1.0) * smoothstep(0.0, 25.0, inland)
}

/// Noise-free desert height at metres `(x, y)` of a `w × h` extent.
fn desert(s: &Shape, x: f64, y: f64, w: f64, h: f64) -> f64 {
    use std::f64::consts::TAU;
    let (u, v) = (x / w, y / h);
    // Basin floor sloping gently east, range front near the east edge.
    let front = w * (0.86 + 0.03 * (TAU * 1.1 * v + s.phase[0]).sin());
    let mut z = -80.0 + 6.0 * u + 3.0 * (TAU * 0.5 * v + s.phase[1]).sin();
    z += 160.0 * smoothstep(front - 0.02 * w, front + 0.12 * w, x);
    // Alluvial fans: cones from canyon mouths on the range front, concave up.
    for f in &s.features {
        let (ax, ay) = (front, f[0] * h);
        let radius = (0.35 + 0.3 * f[1]) * w;
        let apex = 35.0 + 45.0 * f[2];
        let r = ((x - ax).powi(2) + (y - ay).powi(2)).sqrt() / radius;
        if r < 1.0 {
            let fan = apex * (1.0 - r).powi(2);
            // A shallow channel down the fan's axis.
            let off = (y - ay) / (0.012 * h + 1e-9);
            z += fan - 1.5 * (1.0 - r) * (-off * off).exp();
        }
    }
    z + 1.5 * s.roughness(u, v)
}

impl SyntheticSpec {
    /// Checks the spec's values.
    pub fn validate(&self) -> Result<()> {
        if !(self.width_m > 0.0 && self.width_m.is_finite() && self.height_m > 0.0 && self.height_m.is_finite()) {
            return Err(Error::input(
                "synthetic terrain",
                format!("extent {} × {} m must be positive", self.width_m, self.height_m),
            ));
        }
        if self.nx < 2 || self.ny < 2 {
            return Err(Error::input(
                "synthetic terrain",
                format!("{} × {} points; at least 2 per side", self.nx, self.ny),
            ));
        }
        if !(self.noise_sigma_m >= 0.0 && self.noise_sigma_m.is_finite()) {
            return Err(Error::input("synthetic terrain", format!("noise σ = {} m must be ≥ 0", self.noise_sigma_m)));
        }
        Ok(())
    }

    /// The noise-free height at `(x, y)` (metres in the grid's frame).
    pub fn truth_at(&self, x: f64, y: f64) -> f64 {
        let shape = Shape::draw(self.kind, self.seed);
        self.eval(&shape, x, y)
    }

    fn eval(&self, shape: &Shape, x: f64, y: f64) -> f64 {
        match self.kind {
            SyntheticKind::Coastal => coastal(shape, x, y, self.width_m, self.height_m),
            SyntheticKind::Desert => desert(shape, x, y, self.width_m, self.height_m),
        }
    }

    /// Generates the grid: noisy heights in `z`, the noise-free surface in `truth`.
    pub fn generate(&self) -> Result<GridCloud> {
        self.validate()?;
        let shape = Shape::draw(self.kind, self.seed);
        let dx = self.width_m / (self.nx - 1) as f64;
        let dy = self.height_m / (self.ny - 1) as f64;
        let truth: Vec<f64> = (0..self.ny)
            .flat_map(|j| (0..self.nx).map(move |i| (i, j)))
            .map(|(i, j)| self.eval(&shape, i as f64 * dx, j as f64 * dy))
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let z = truth
            .iter()
            .map(|t| {
                if self.noise_sigma_m == 0.0 {
                    *t
                } else {
                    // Box-Muller.
                    let u1: f64 = 1.0 - rng.random::<f64>();
                    let u2: f64 = rng.random::<f64>();
                    t + self.noise_sigma_m * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
                }
            })
            .collect();
        let mut g = GridCloud::new(self.nx, self.ny, 0.0, 0.0, dx, dy, z)?;
        g.truth = Some(truth);
        g.source = format!(
            "synthetic:{} {}x{} over {} x {} m, sigma {} m, seed {}",
            self.kind, self.nx, self.ny, self.width_m, self.height_m, self.noise_sigma_m, self.seed
        );
        Ok(g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: SyntheticKind, n: usize, sigma: f64) -> SyntheticSpec {
        SyntheticSpec { kind, width_m: 2555.0, height_m: 2555.0, nx: n, ny: n, noise_sigma_m: sigma, seed: 7 }
    }

    #[test]
    fn deterministic_from_seed_and_differs_across_seeds() {
        let a = spec(SyntheticKind::Coastal, 64, 0.1).generate().unwrap();
        let b = spec(SyntheticKind::Coastal, 64, 0.1).generate().unwrap();
        assert_eq!(a.z, b.z);
        let mut s = spec(SyntheticKind::Coastal, 64, 0.1);
        s.seed = 8;
        assert_ne!(a.z, s.generate().unwrap().z);
    }

    #[test]
    fn coastal_has_sea_cliff_and_ridge_near_130m() {
        let g = spec(SyntheticKind::Coastal, 512, 0.0).generate().unwrap();
        let (lo, hi) = g.z_range();
        assert_eq!(lo, 0.0, "sea at 0 m");
        assert!((115.0..=145.0).contains(&hi), "ridge top {hi}");
        let sea = g.z.iter().filter(|&&z| z == 0.0).count() as f64 / g.len() as f64;
        assert!((0.05..0.35).contains(&sea), "sea share {sea}");
        // A steep cliff: some neighbouring nodes differ by more than a 45° slope.
        let steep = (0..g.ny).any(|j| (1..g.nx).any(|i| (g.at(i, j) - g.at(i - 1, j)).abs() > g.dx));
        assert!(steep);
    }

    #[test]
    fn desert_has_basin_floor_and_moderate_slopes() {
        let g = spec(SyntheticKind::Desert, 640, 0.0).generate().unwrap();
        let (lo, hi) = g.z_range();
        assert!((-90.0..-60.0).contains(&lo), "basin floor {lo}");
        assert!(hi > 0.0 && hi < 300.0, "top {hi}");
        let max_slope = (0..g.ny)
            .flat_map(|j| (1..g.nx).map(move |i| (i, j)))
            .map(|(i, j)| ((g.at(i, j) - g.at(i - 1, j)) / g.dx).abs())
            .fold(0.0, f64::max);
        assert!(max_slope < 1.0, "desert slopes stay moderate: {max_slope}");
    }

    #[test]
    fn noise_has_the_requested_sigma() {
        let g = spec(SyntheticKind::Desert, 200, 0.5).generate().unwrap();
        let t = g.truth.as_ref().unwrap();
        let n = g.len() as f64;
        let mean: f64 = g.z.iter().zip(t).map(|(z, t)| z - t).sum::<f64>() / n;
        let var: f64 = g.z.iter().zip(t).map(|(z, t)| (z - t - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.01 && (var.sqrt() - 0.5).abs() < 0.01, "mean {mean} sd {}", var.sqrt());
    }
}
