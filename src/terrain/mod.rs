//! Terrain: the gridded point cloud, the surface trait every terrain model implements, a bicubic
//! grid sampler, and the deterministic synthetic terrains.

pub mod grid;
pub mod readers;
pub mod sampler;
pub mod synthetic;
pub mod tin;

pub use grid::{GridCloud, Rect};
pub use sampler::GridSampler;
pub use synthetic::{SyntheticKind, SyntheticSpec};

/// A terrain height field z = f(x, y) in local ENU metres.
///
/// Waypoints and normals come only through this trait, so the bicubic grid sampler and the NURBS
/// model are interchangeable.
pub trait Surface: Send + Sync {
    /// Height at `(x, y)`.
    fn height(&self, x: f64, y: f64) -> f64;
    /// Gradient `[∂f/∂x, ∂f/∂y]` at `(x, y)`.
    fn gradient(&self, x: f64, y: f64) -> [f64; 2];
    /// The rectangle on which the surface is defined.
    fn extent(&self) -> Rect;
    /// Upward unit normal `(-f_x, -f_y, 1) / |·|` at `(x, y)`.
    fn normal(&self, x: f64, y: f64) -> [f64; 3] {
        let [gx, gy] = self.gradient(x, y);
        let n = (gx * gx + gy * gy + 1.0).sqrt();
        [-gx / n, -gy / n, 1.0 / n]
    }
}
