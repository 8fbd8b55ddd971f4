//! The gridded point cloud shared by the synthetic generators, the file readers and the NURBS fit.

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// An axis-aligned rectangle in local east-north metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rect {
    pub x_min: f64,
    pub y_min: f64,
    pub x_max: f64,
    pub y_max: f64,
}

impl Rect {
    /// A rectangle; errors unless `x_min < x_max` and `y_min < y_max` (all finite).
    pub fn new(x_min: f64, y_min: f64, x_max: f64, y_max: f64) -> Result<Self> {
        let ok = [x_min, y_min, x_max, y_max].iter().all(|v| v.is_finite()) && x_min < x_max && y_min < y_max;
        if !ok {
            return Err(Error::input(
                "rectangle",
                format!("[{x_min}, {y_min}, {x_max}, {y_max}] must be finite with x_min < x_max and y_min < y_max"),
            ));
        }
        Ok(Rect { x_min, y_min, x_max, y_max })
    }
    pub fn width(&self) -> f64 {
        self.x_max - self.x_min
    }
    pub fn height(&self) -> f64 {
        self.y_max - self.y_min
    }
    /// Whether `other` lies inside `self` (boundaries included, with a 1 mm tolerance).
    pub fn contains_rect(&self, other: &Rect) -> bool {
        let t = 1e-3;
        other.x_min >= self.x_min - t
            && other.y_min >= self.y_min - t
            && other.x_max <= self.x_max + t
            && other.y_max <= self.y_max + t
    }
}

/// Heights sampled on a regular grid in local ENU metres.
///
/// Node `(i, j)` (column `i` along x/east, row `j` along y/north) sits at
/// `(x0 + i·dx, y0 + j·dy)` and its height is `z[j·nx + i]`. Every stored height is finite:
/// voids and nodata are filled (and counted in [`GridCloud::filled`]) or refused by the readers
/// before a grid is built, so they never reach the fit as numbers.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GridCloud {
    pub nx: usize,
    pub ny: usize,
    pub x0: f64,
    pub y0: f64,
    pub dx: f64,
    pub dy: f64,
    /// Heights, row-major with x fastest.
    pub z: Vec<f64>,
    /// Noise-free heights of a synthetic terrain, for measuring fit error against the truth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<Vec<f64>>,
    /// How many nodes were voids or nodata filled from their neighbours.
    #[serde(default)]
    pub filled: usize,
    /// Where the heights came from, for reports (e.g. `synthetic:coastal seed 7`, a file path).
    #[serde(default)]
    pub source: String,
    /// Per node (same order as `z`): `false` where the height was filled, not measured (set by
    /// [`crate::terrain::read_terrain`] when it filled any hole; `None`: every node is data). On a
    /// grid resampled coarser than its source, a node whose bilinear corners are data is data here
    /// even where a void under its footprint makes it unknown ground for the clearance check. The fit
    /// takes filled heights into its least squares, so the surface spans the voids, but bounds,
    /// reports and its control cap count only the data.
    #[serde(skip)]
    pub known: Option<Vec<bool>>,
}

impl GridCloud {
    /// Builds a grid after checking its shape and that every height is finite.
    pub fn new(nx: usize, ny: usize, x0: f64, y0: f64, dx: f64, dy: f64, z: Vec<f64>) -> Result<Self> {
        let g = GridCloud { nx, ny, x0, y0, dx, dy, z, truth: None, filled: 0, source: String::new(), known: None };
        g.validate()?;
        Ok(g)
    }

    /// Checks the invariants: at least 2 × 2 nodes, positive finite spacing, `nx·ny` finite heights.
    pub fn validate(&self) -> Result<()> {
        if self.nx < 2 || self.ny < 2 {
            return Err(Error::input("grid", format!("{} × {} nodes; at least 2 × 2 are needed", self.nx, self.ny)));
        }
        if !(self.dx > 0.0 && self.dx.is_finite() && self.dy > 0.0 && self.dy.is_finite()) {
            return Err(Error::input(
                "grid",
                format!("spacing dx = {}, dy = {} must be positive and finite (a monotone grid)", self.dx, self.dy),
            ));
        }
        if !(self.x0.is_finite() && self.y0.is_finite()) {
            return Err(Error::input("grid", "origin must be finite"));
        }
        if self.z.len() != self.nx * self.ny {
            return Err(Error::input("grid", format!("{} heights for {} × {} nodes", self.z.len(), self.nx, self.ny)));
        }
        if let Some(k) = self.z.iter().position(|v| !v.is_finite()) {
            return Err(Error::input(
                "grid",
                format!(
                    "height at node ({}, {}) is {}; voids must be filled or masked before use",
                    k % self.nx,
                    k / self.nx,
                    self.z[k]
                ),
            ));
        }
        if self.known.as_ref().is_some_and(|m| m.len() != self.z.len()) {
            return Err(Error::input("grid", "the measured-node mask does not match the grid size"));
        }
        if let Some(t) = &self.truth {
            if t.len() != self.z.len() {
                return Err(Error::input("grid", "noise-free heights do not match the grid size"));
            }
        }
        Ok(())
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nx * self.ny
    }
    /// Whether node `k` (index into `z`) holds a measured height, not a filled one.
    pub fn is_known(&self, k: usize) -> bool {
        self.known.as_ref().is_none_or(|m| m[k])
    }
    /// Number of nodes with measured heights (the data points).
    pub fn known_count(&self) -> usize {
        self.known.as_ref().map_or(self.len(), |m| m.iter().filter(|&&b| b).count())
    }
    /// Whether the grid has no nodes (never true for a validated grid).
    pub fn is_empty(&self) -> bool {
        self.z.is_empty()
    }
    /// x of column `i`.
    pub fn x(&self, i: usize) -> f64 {
        self.x0 + i as f64 * self.dx
    }
    /// y of row `j`.
    pub fn y(&self, j: usize) -> f64 {
        self.y0 + j as f64 * self.dy
    }
    /// Height of node `(i, j)`.
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.z[j * self.nx + i]
    }
    /// The extent covered by the nodes.
    pub fn extent(&self) -> Rect {
        Rect { x_min: self.x0, y_min: self.y0, x_max: self.x(self.nx - 1), y_max: self.y(self.ny - 1) }
    }
    /// Minimum and maximum height.
    pub fn z_range(&self) -> (f64, f64) {
        self.z.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)))
    }
}
