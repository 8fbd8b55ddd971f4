//! Scanning waypoints (§2.2): cells over the area of interest, one waypoint above each cell
//! centre, offset vertically or along the terrain's unit normal, with the camera's pointing.
//!
//! Fixes to the paper (PAPER-NOTES): the paper's vertical offset `x_c + [0 0 H]ᵀ` is written in a
//! north-east-down frame, where it would put the UAV under ground; we work in east-north-up and put
//! the UAV H above the cell centre. Its normal offset `x_c + Nᵀ·H` with `N = [f_x, f_y, −1]` is
//! not normalised (and points down); we use the upward *unit* normal, so the stand-off distance is
//! exactly H along it, and the camera looks back along −n̂.

use serde::{Deserialize, Serialize};

use crate::terrain::{Rect, Surface};
use crate::{Error, Result};

/// How the camera views the terrain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum View {
    /// H straight above the cell centre, camera at nadir.
    Vertical,
    /// H along the terrain's unit normal, camera looking along −n̂.
    Normal,
}

impl View {
    pub const ALL: [View; 2] = [View::Vertical, View::Normal];
    pub fn as_str(&self) -> &'static str {
        match self {
            View::Vertical => "vertical",
            View::Normal => "normal",
        }
    }
}

impl std::fmt::Display for View {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Which terrain normal the normal view follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NormalMode {
    /// The normal of the least-squares plane of the surface over the cell (sampled on a
    /// 9 × 9 grid across the cell, clipped to the surface's extent): ripples within the fit
    /// tolerance, a cliff's foot or a single knot cannot steer it.
    #[default]
    Cell,
    /// The paper's point normal at the cell centre (§2.2, eq. 29), kept for reproduction.
    Point,
}

/// Samples per side of the cell for [`NormalMode::Cell`].
const CELL_NORMAL_SAMPLES: usize = 9;

/// The upward unit normal of the least-squares plane z = a·x + b·y + c of `surface` over `cell`
/// (clipped to the surface's extent).
pub fn cell_normal(surface: &dyn Surface, cell: &Rect) -> [f64; 3] {
    let ext = surface.extent();
    let (x0, x1) = (cell.x_min.max(ext.x_min), cell.x_max.min(ext.x_max));
    let (y0, y1) = (cell.y_min.max(ext.y_min), cell.y_max.min(ext.y_max));
    let k = CELL_NORMAL_SAMPLES;
    // centred coordinates (Σu = Σv = 0 on the symmetric sample grid), so the slope equations
    // do not involve the intercept
    let (xm, ym) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (mut sxx, mut syy, mut sxy, mut sxz, mut syz) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for j in 0..k {
        let y = y0 + (y1 - y0) * j as f64 / (k - 1) as f64;
        for i in 0..k {
            let x = x0 + (x1 - x0) * i as f64 / (k - 1) as f64;
            let z = surface.height(x, y);
            let (u, v) = (x - xm, y - ym);
            sxx += u * u;
            syy += v * v;
            sxy += u * v;
            sxz += u * z;
            syz += v * z;
        }
    }
    let det = sxx * syy - sxy * sxy;
    let (a, b) = if det > 0.0 { ((syy * sxz - sxy * syz) / det, (sxx * syz - sxy * sxz) / det) } else { (0.0, 0.0) };
    let n = (a * a + b * b + 1.0).sqrt();
    [-a / n, -b / n, 1.0 / n]
}

/// A grid of cells over the area of interest.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CellGrid {
    pub aoi: Rect,
    /// Cell size east-west and north-south, metres.
    pub cell_m: [f64; 2],
    /// Number of cells east-west and north-south.
    pub cols: usize,
    pub rows: usize,
    /// South-west corner of the cell grid (centred on the AOI; cells may overhang it by less
    /// than half a cell on each side, so that the whole AOI is covered).
    pub origin: [f64; 2],
}

impl CellGrid {
    /// How many cells (columns, rows) cover `aoi`, saturating at `usize::MAX`; nothing is
    /// allocated, so a caller can refuse an absurd count first.
    pub fn count(aoi: Rect, cell_m: [f64; 2]) -> Result<(usize, usize)> {
        if !(cell_m[0] > 0.0 && cell_m[1] > 0.0 && cell_m.iter().all(|c| c.is_finite())) {
            return Err(Error::input("cell size", format!("{cell_m:?} m must be positive")));
        }
        // `as usize` saturates for huge or infinite values
        let cols = ((aoi.width() / cell_m[0]) - 1e-9).ceil().max(1.0) as usize;
        let rows = ((aoi.height() / cell_m[1]) - 1e-9).ceil().max(1.0) as usize;
        Ok((cols, rows))
    }

    /// The fewest cells that cover `aoi`, centred on it.
    pub fn cover(aoi: Rect, cell_m: [f64; 2]) -> Result<Self> {
        let (cols, rows) = Self::count(aoi, cell_m)?;
        let origin = [
            aoi.x_min - (cols as f64 * cell_m[0] - aoi.width()) / 2.0,
            aoi.y_min - (rows as f64 * cell_m[1] - aoi.height()) / 2.0,
        ];
        Ok(CellGrid { aoi, cell_m, cols, rows, origin })
    }
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cols * self.rows
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Centre of cell `(col, row)`.
    pub fn centre(&self, col: usize, row: usize) -> [f64; 2] {
        [self.origin[0] + (col as f64 + 0.5) * self.cell_m[0], self.origin[1] + (row as f64 + 0.5) * self.cell_m[1]]
    }
    /// The rectangle of cell `(col, row)`.
    pub fn cell_rect(&self, col: usize, row: usize) -> Rect {
        let x = self.origin[0] + col as f64 * self.cell_m[0];
        let y = self.origin[1] + row as f64 * self.cell_m[1];
        Rect { x_min: x, y_min: y, x_max: x + self.cell_m[0], y_max: y + self.cell_m[1] }
    }
}

/// One scanning waypoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Waypoint {
    /// Index of the cell, row-major from the south-west (`row · cols + col`); the same id in
    /// both views.
    pub id: usize,
    pub col: usize,
    pub row: usize,
    /// Terrain point under the cell centre, ENU metres.
    pub ground: [f64; 3],
    /// Where the UAV takes the image, ENU metres.
    pub position: [f64; 3],
    pub view: View,
    /// Camera pitch below the horizon, degrees: −90 looks straight down.
    pub pitch_deg: f64,
    /// Compass heading of the camera's look direction, degrees clockwise from north in [0, 360).
    pub heading_deg: f64,
}

/// Places one waypoint per cell at stand-off `h_m` in the given view, the normal view along the
/// cell normal ([`NormalMode::Cell`]).
pub fn scanning_waypoints(surface: &dyn Surface, cells: &CellGrid, h_m: f64, view: View) -> Result<Vec<Waypoint>> {
    scanning_waypoints_with(surface, cells, h_m, view, NormalMode::Cell)
}

/// [`scanning_waypoints`] with the choice of normal for the normal view.
pub fn scanning_waypoints_with(
    surface: &dyn Surface,
    cells: &CellGrid,
    h_m: f64,
    view: View,
    normal: NormalMode,
) -> Result<Vec<Waypoint>> {
    if !(h_m > 0.0 && h_m.is_finite()) {
        return Err(Error::input("altitude", format!("{h_m} m must be positive")));
    }
    let ext = surface.extent();
    if !ext.contains_rect(&cells.aoi) {
        return Err(Error::input(
            "aoi",
            format!(
                "[{:.1}, {:.1}, {:.1}, {:.1}] is not inside the terrain's extent [{:.1}, {:.1}, {:.1}, {:.1}]",
                cells.aoi.x_min,
                cells.aoi.y_min,
                cells.aoi.x_max,
                cells.aoi.y_max,
                ext.x_min,
                ext.y_min,
                ext.x_max,
                ext.y_max
            ),
        ));
    }
    let mut out = Vec::with_capacity(cells.len());
    for row in 0..cells.rows {
        for col in 0..cells.cols {
            let [cx, cy] = cells.centre(col, row);
            let gz = surface.height(cx, cy);
            let ground = [cx, cy, gz];
            let (position, pitch_deg, heading_deg) = match view {
                View::Vertical => ([cx, cy, gz + h_m], -90.0, 0.0),
                View::Normal => {
                    let n = match normal {
                        NormalMode::Cell => cell_normal(surface, &cells.cell_rect(col, row)),
                        NormalMode::Point => surface.normal(cx, cy),
                    };
                    let pos = [cx + h_m * n[0], cy + h_m * n[1], gz + h_m * n[2]];
                    pointing([-n[0], -n[1], -n[2]]).map(|(p, hd)| (pos, p, hd)).unwrap_or((pos, -90.0, 0.0))
                }
            };
            out.push(Waypoint { id: row * cells.cols + col, col, row, ground, position, view, pitch_deg, heading_deg });
        }
    }
    Ok(out)
}

/// Pitch (degrees below the horizon, negative) and compass heading of a look direction.
/// `None` heading ambiguity is resolved as heading 0 for a nadir look.
pub fn pointing(look: [f64; 3]) -> Option<(f64, f64)> {
    let horiz = (look[0] * look[0] + look[1] * look[1]).sqrt();
    if !(horiz.is_finite() && look[2].is_finite()) {
        return None;
    }
    let pitch = look[2].atan2(horiz).to_degrees();
    let heading = if horiz < 1e-12 { 0.0 } else { look[0].atan2(look[1]).to_degrees().rem_euclid(360.0) };
    Some((pitch, heading))
}

/// The depot node: at mission altitude `h_m` above the take-off point (the paper's times exclude
/// take-off and landing).
pub fn depot(surface: &dyn Surface, takeoff: [f64; 2], h_m: f64) -> Result<[f64; 3]> {
    let ext = surface.extent();
    let [x, y] = takeoff;
    if !(x >= ext.x_min && x <= ext.x_max && y >= ext.y_min && y <= ext.y_max) {
        return Err(Error::input(
            "fleet.takeoff",
            format!(
                "[{x}, {y}] lies outside the terrain's extent [{}, {}, {}, {}]",
                ext.x_min, ext.y_min, ext.x_max, ext.y_max
            ),
        ));
    }
    Ok([x, y, surface.height(x, y) + h_m])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// z = a·x + b·y + c, exactly.
    struct Plane {
        a: f64,
        b: f64,
        c: f64,
    }
    impl Surface for Plane {
        fn height(&self, x: f64, y: f64) -> f64 {
            self.a * x + self.b * y + self.c
        }
        fn gradient(&self, _: f64, _: f64) -> [f64; 2] {
            [self.a, self.b]
        }
        fn extent(&self) -> Rect {
            Rect { x_min: 0.0, y_min: 0.0, x_max: 1000.0, y_max: 800.0 }
        }
    }

    fn dist(p: [f64; 3], q: [f64; 3]) -> f64 {
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    }

    #[test]
    fn cells_cover_the_aoi_centred() {
        let aoi = Rect::new(100.0, 50.0, 400.0, 300.0).unwrap();
        let g = CellGrid::cover(aoi, [130.0, 130.0]).unwrap();
        assert_eq!((g.cols, g.rows), (3, 2));
        assert!((g.centre(1, 0)[0] - 250.0).abs() < 1e-9);
        let r = g.cell_rect(0, 0);
        assert!(r.x_min <= aoi.x_min && r.y_min <= aoi.y_min);
        let r = g.cell_rect(2, 1);
        assert!(r.x_max >= aoi.x_max && r.y_max >= aoi.y_max);
        // An exact fit has no overhang.
        let g = CellGrid::cover(Rect::new(0.0, 0.0, 260.0, 130.0).unwrap(), [130.0, 130.0]).unwrap();
        assert_eq!((g.cols, g.rows), (2, 1));
    }

    #[test]
    fn vertical_and_normal_views_over_a_tilted_plane() {
        let (a, b) = (0.3, -0.4);
        let plane = Plane { a, b, c: 20.0 };
        let g = CellGrid::cover(Rect::new(200.0, 200.0, 600.0, 600.0).unwrap(), [100.0, 100.0]).unwrap();
        let h = 150.0;
        let vert = scanning_waypoints(&plane, &g, h, View::Vertical).unwrap();
        let norm = scanning_waypoints(&plane, &g, h, View::Normal).unwrap();
        assert_eq!(vert.len(), 16);
        let len = (a * a + b * b + 1.0_f64).sqrt();
        let n_hat = [-a / len, -b / len, 1.0 / len];
        let slope = (a * a + b * b).sqrt().atan().to_degrees();
        // Uphill direction (the camera looks back up the slope): heading of (a, b).
        let heading = a.atan2(b).to_degrees().rem_euclid(360.0);
        for (v, n) in vert.iter().zip(&norm) {
            assert_eq!(v.id, n.id);
            assert!((v.position[2] - v.ground[2] - h).abs() < 1e-9);
            assert_eq!((v.position[0], v.position[1]), (v.ground[0], v.ground[1]));
            assert_eq!(v.pitch_deg, -90.0);
            // H along the unit normal.
            assert!((dist(n.position, n.ground) - h).abs() < 1e-9);
            for k in 0..3 {
                assert!((n.position[k] - n.ground[k] - h * n_hat[k]).abs() < 1e-9);
            }
            // Pitch is the slope angle away from nadir, heading faces uphill.
            assert!((n.pitch_deg - (-(90.0 - slope))).abs() < 1e-9, "pitch {}", n.pitch_deg);
            assert!((n.heading_deg - heading).abs() < 1e-9, "heading {} vs {heading}", n.heading_deg);
        }
        // Flat ground: both views coincide.
        let flat = Plane { a: 0.0, b: 0.0, c: 5.0 };
        let n = scanning_waypoints(&flat, &g, h, View::Normal).unwrap();
        assert!(n.iter().all(|w| w.pitch_deg == -90.0 && (w.position[2] - 155.0).abs() < 1e-12));
    }

    /// The upper half of a sphere of radius `r` centred at `(cx, cy, cz)`.
    struct Cap {
        r: f64,
        c: [f64; 3],
    }
    impl Surface for Cap {
        fn height(&self, x: f64, y: f64) -> f64 {
            let (u, v) = (x - self.c[0], y - self.c[1]);
            self.c[2] + (self.r * self.r - u * u - v * v).sqrt()
        }
        fn gradient(&self, x: f64, y: f64) -> [f64; 2] {
            let (u, v) = (x - self.c[0], y - self.c[1]);
            let w = (self.r * self.r - u * u - v * v).sqrt();
            [-u / w, -v / w]
        }
        fn extent(&self) -> Rect {
            Rect { x_min: 0.0, y_min: 0.0, x_max: 1000.0, y_max: 800.0 }
        }
    }

    #[test]
    fn cell_normal_of_a_plane_is_exact_and_of_a_cap_is_radial() {
        let (a, b) = (0.7, -0.2);
        let plane = Plane { a, b, c: 3.0 };
        let len = (a * a + b * b + 1.0_f64).sqrt();
        let cell = Rect::new(100.0, 100.0, 230.0, 230.0).unwrap();
        let n = cell_normal(&plane, &cell);
        for (k, want) in [-a / len, -b / len, 1.0 / len].into_iter().enumerate() {
            assert!((n[k] - want).abs() < 1e-12, "{n:?}");
        }
        // A cell clipped by the extent still gives the plane's normal.
        let n = cell_normal(&plane, &Rect::new(950.0, 700.0, 1080.0, 830.0).unwrap());
        assert!((n[2] - 1.0 / len).abs() < 1e-12);
        // On a sphere the cell normal is close to the radial direction at the cell centre, by
        // symmetry exact to second order: 130 m cells on R = 2 km, off-centre by up to 800 m.
        let cap = Cap { r: 2000.0, c: [500.0, 400.0, -1900.0] };
        for (cx, cy) in [(500.0, 400.0), (800.0, 300.0), (150.0, 700.0), (900.0, 100.0)] {
            let cell = Rect::new(cx - 65.0, cy - 65.0, cx + 65.0, cy + 65.0).unwrap();
            let n = cell_normal(&cap, &cell);
            let p = [cx, cy, cap.height(cx, cy)];
            let radial: Vec<f64> = (0..3).map(|k| (p[k] - cap.c[k]) / cap.r).collect();
            let cos = (0..3).map(|k| n[k] * radial[k]).sum::<f64>();
            assert!(cos.min(1.0).acos().to_degrees() < 0.1, "cell ({cx}, {cy}): {:.4}°", cos.acos().to_degrees());
        }
    }

    #[test]
    fn cell_normal_ignores_a_ripple_the_point_normal_follows() {
        // a flat plane with a 3 m ripple of 6 m wavelength: at the cell centres (x = 65 + 130k)
        // the point normal tilts by atan(π·cos 300°) ≈ 57°, the cell normal stays upright
        struct Ripple;
        impl Surface for Ripple {
            fn height(&self, x: f64, _: f64) -> f64 {
                3.0 * (x * std::f64::consts::TAU / 6.0).sin()
            }
            fn gradient(&self, x: f64, _: f64) -> [f64; 2] {
                [3.0 * std::f64::consts::TAU / 6.0 * (x * std::f64::consts::TAU / 6.0).cos(), 0.0]
            }
            fn extent(&self) -> Rect {
                Rect { x_min: 0.0, y_min: 0.0, x_max: 1000.0, y_max: 800.0 }
            }
        }
        let g = CellGrid::cover(Rect::new(0.0, 0.0, 520.0, 520.0).unwrap(), [130.0, 130.0]).unwrap();
        let cell = scanning_waypoints_with(&Ripple, &g, 150.0, View::Normal, NormalMode::Cell).unwrap();
        let point = scanning_waypoints_with(&Ripple, &g, 150.0, View::Normal, NormalMode::Point).unwrap();
        assert!(cell.iter().all(|w| w.pitch_deg < -85.0), "{:?}", cell.iter().map(|w| w.pitch_deg).collect::<Vec<_>>());
        assert!(
            point.iter().all(|w| w.pitch_deg > -45.0),
            "{:?}",
            point.iter().map(|w| w.pitch_deg).collect::<Vec<_>>()
        );
    }

    #[test]
    fn aoi_outside_the_terrain_is_refused() {
        let plane = Plane { a: 0.0, b: 0.0, c: 0.0 };
        let g = CellGrid::cover(Rect::new(900.0, 0.0, 1200.0, 100.0).unwrap(), [100.0, 100.0]).unwrap();
        let e = scanning_waypoints(&plane, &g, 100.0, View::Vertical).unwrap_err().to_string();
        assert!(e.contains("aoi") && e.contains("extent"), "{e}");
        assert!(depot(&plane, [-5.0, 0.0], 100.0).unwrap_err().to_string().contains("fleet.takeoff"));
    }
}
