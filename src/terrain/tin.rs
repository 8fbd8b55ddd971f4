//! A triangulated irregular network (TIN) of scattered points, sampled on a regular grid: the way
//! LiDAR tools (PDAL's `filters.delaunay` + `writers.gdal`, LAStools' `las2dem`) turn ground
//! returns into a DTM, instead of binning (which leaves most cells empty under trees).
//!
//! The Delaunay triangulation is `spade`'s. A node is interpolated linearly on the triangle that
//! contains it (exact for planes; for a convex quadratic the error is bounded by the
//! circumradius, see [`tin_to_grid`]) or, optionally, by natural-neighbour (Sibson)
//! interpolation. A node outside the points' convex hull, or inside a triangle with an edge
//! longer than `max_edge`, has no data close enough and is void (`NaN`).

use serde::{Deserialize, Serialize};
use spade::{DelaunayTriangulation, HasPosition, Point2, PositionInTriangulation, Triangulation};

use crate::{Error, Result};

/// How a grid node is interpolated from the TIN.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TinInterpolation {
    /// Linear (barycentric) on the containing triangle.
    #[default]
    Linear,
    /// Sibson's natural-neighbour interpolation (smooth away from the data points; same support
    /// test as linear).
    #[serde(alias = "natural_neighbour")]
    NaturalNeighbor,
}

/// A regular grid of nodes `(x0 + i·dx, y0 + j·dy)`, `i < nx`, `j < ny`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeGrid {
    /// Nodes along x (east).
    pub nx: usize,
    /// Nodes along y (north).
    pub ny: usize,
    /// x of node (0, 0), metres.
    pub x0: f64,
    /// y of node (0, 0), metres.
    pub y0: f64,
    /// Node spacing along x, metres.
    pub dx: f64,
    /// Node spacing along y, metres.
    pub dy: f64,
}

/// A point of the triangulation, with its height.
#[derive(Debug, Clone, Copy)]
struct Vertex {
    p: Point2<f64>,
    z: f64,
}

impl HasPosition for Vertex {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.p
    }
}

/// Triangulates `points` (`[x, y, z]`, metres) and samples the TIN at the nodes of `grid`
/// (row-major, x fastest, like [`crate::terrain::GridCloud::z`]); `NaN` where a node is outside
/// the hull or in a triangle with an edge longer than `max_edge`.
///
/// Error bound of the linear case: on a triangle with circumcentre `c` and circumradius `R`, the
/// linear interpolant of `f = a·|p|² + (linear)` is `f + a·(R² − |p − c|²)`, so it is exact for
/// planes and off a paraboloid by at most `a·R²` (and never below it for `a > 0`).
///
/// Points with the same (x, y) are merged (spade keeps one). Errors when fewer than three
/// distinct, non-collinear points are given or a coordinate is not finite.
pub fn tin_to_grid(points: &[[f64; 3]], grid: &NodeGrid, max_edge: f64, method: TinInterpolation) -> Result<Vec<f64>> {
    if max_edge.is_nan() || max_edge <= 0.0 {
        return Err(Error::input("tin", format!("max_edge {max_edge} must be positive")));
    }
    if let Some(p) = points.iter().find(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::input("tin", format!("point {p:?} is not finite")));
    }
    let verts: Vec<Vertex> = points.iter().map(|p| Vertex { p: Point2::new(p[0], p[1]), z: p[2] }).collect();
    let tri = DelaunayTriangulation::<Vertex>::bulk_load(verts)
        .map_err(|e| Error::input("tin", format!("the points cannot be triangulated: {e:?}")))?;
    if tri.num_inner_faces() == 0 {
        return Err(Error::input(
            "tin",
            format!("{} points give no triangle (fewer than 3 distinct points, or all collinear)", points.len()),
        ));
    }
    let l2 = max_edge * max_edge;
    let nn = tri.natural_neighbor();
    let mut out = Vec::with_capacity(grid.nx * grid.ny);
    for j in 0..grid.ny {
        // Serpentine order keeps consecutive queries close (spade starts each walk at the last hit).
        let row: Vec<usize> = if j % 2 == 0 { (0..grid.nx).collect() } else { (0..grid.nx).rev().collect() };
        let mut zs = vec![f64::NAN; grid.nx];
        for i in row {
            let q = Point2::new(grid.x0 + i as f64 * grid.dx, grid.y0 + j as f64 * grid.dy);
            let linear = match tri.locate(q) {
                PositionInTriangulation::OnVertex(v) => Some(tri.vertex(v).data().z),
                PositionInTriangulation::OnEdge(e) => {
                    let e = tri.directed_edge(e);
                    if e.length_2() > l2 {
                        None
                    } else {
                        let (a, b) = (e.from(), e.to());
                        let (pa, pb) = (a.position(), b.position());
                        let len2 = e.length_2();
                        let t = ((q.x - pa.x) * (pb.x - pa.x) + (q.y - pa.y) * (pb.y - pa.y)) / len2;
                        let t = t.clamp(0.0, 1.0);
                        Some((1.0 - t) * a.data().z + t * b.data().z)
                    }
                }
                PositionInTriangulation::OnFace(f) => {
                    let f = tri.face(f);
                    if f.adjacent_edges().iter().any(|e| e.length_2() > l2) {
                        None
                    } else {
                        let w = f.barycentric_interpolation(q);
                        let v = f.vertices();
                        Some(w[0] * v[0].data().z + w[1] * v[1].data().z + w[2] * v[2].data().z)
                    }
                }
                PositionInTriangulation::OutsideOfConvexHull(_) | PositionInTriangulation::NoTriangulation => None,
            };
            zs[i] = match (linear, method) {
                (Some(z), TinInterpolation::Linear) => z,
                (Some(z), TinInterpolation::NaturalNeighbor) => nn.interpolate(|v| v.data().z, q).unwrap_or(z),
                (None, _) => f64::NAN,
            };
        }
        out.extend_from_slice(&zs);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(n: usize, h: f64, f: impl Fn(f64, f64) -> f64) -> Vec<[f64; 3]> {
        let mut pts = Vec::new();
        for j in 0..n {
            for i in 0..n {
                // A fixed jitter so the triangulation is not degenerate.
                let (x, y) = (i as f64 * h + 0.1 * h * ((i * 7 + j * 3) % 5) as f64 / 5.0, j as f64 * h);
                pts.push([x, y, f(x, y)]);
            }
        }
        pts
    }

    #[test]
    fn natural_neighbour_is_exact_on_a_plane_too() {
        let pts = lattice(20, 1.0, |x, y| 2.0 + 0.5 * x - 0.25 * y);
        let g = NodeGrid { nx: 10, ny: 10, x0: 2.0, y0: 2.0, dx: 1.3, dy: 1.1 };
        let z = tin_to_grid(&pts, &g, 3.0, TinInterpolation::NaturalNeighbor).unwrap();
        for j in 0..g.ny {
            for i in 0..g.nx {
                let (x, y) = (g.x0 + i as f64 * g.dx, g.y0 + j as f64 * g.dy);
                assert!((z[j * g.nx + i] - (2.0 + 0.5 * x - 0.25 * y)).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn degenerate_input_is_an_error() {
        let g = NodeGrid { nx: 2, ny: 2, x0: 0.0, y0: 0.0, dx: 1.0, dy: 1.0 };
        let line = [[0.0, 0.0, 1.0], [1.0, 1.0, 1.0], [2.0, 2.0, 1.0]];
        assert!(tin_to_grid(&line, &g, 10.0, TinInterpolation::Linear).is_err());
        assert!(tin_to_grid(&[[0.0, f64::NAN, 0.0]], &g, 10.0, TinInterpolation::Linear).is_err());
    }
}
