//! Plots of a saved results folder (plotters; every figure as PNG and SVG). Everything here reads
//! the files of the folder (`summary.json`, `terrain_preview.json`, `waypoints_<view>.csv`), never
//! in-memory state of a run.
//!
//! Figures written by [`render_all`] into `DIR/plots/`:
//! - `terrain`: filled height contours with the AOI, the cells and the depot;
//! - `fit_error`, `fit_error_hist`: the signed vertical fit error (surface − data) on the preview
//!   grid and its full-resolution histogram (when the preview holds them);
//! - `knots`: the fitted surface's knot lines over the terrain (when the preview holds them);
//! - `routes_<variant>`: each UAV's route in top view over the terrain, one colour per UAV;
//! - `profile_<variant>`: altitude against distance flown along each route (one panel per UAV),
//!   with the ground beneath (preview heights, bilinear);
//! - `times`: per-UAV scanning time, grouped per variant, against the endurance line.
//!
//! Optional inputs are skipped: no `terrain_preview.json` means no terrain, fit or knot figures
//! (routes are then drawn on white and profiles without ground); a variant without routes has no
//! route or profile figure. A missing or unreadable `summary.json` is an error naming it.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::results::{Summary, TerrainPreview, VariantResult, WaypointRow, load_waypoints};
use super::tables::ordered_variants;
use crate::io::write_atomic;
use crate::{Error, Result};

/// Pixel size of the map figures (terrain, fit error, knots, routes).
pub const MAP_SIZE: (u32, u32) = (1000, 820);
/// Pixel size of the histogram, the times chart and [`line_plot`].
pub const CHART_SIZE: (u32, u32) = (1000, 620);

/// Pixel size of a profile figure with `uavs` panels.
pub fn profile_size(uavs: usize) -> (u32, u32) {
    (1000, (70 + 240 * uavs.max(1) as u32).min(2600))
}

const FONT: &str = "sans-serif";

type DrawResult<DB> = std::result::Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;
type Chart2d<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Something that can draw itself on any plotters backend at a fixed size.
trait Figure {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// Renders `fig` to `stem.png` and `stem.svg`, each written under a temporary name and renamed
/// into place.
fn save<F: Figure>(fig: &F, stem: &Path) -> Result<Vec<PathBuf>> {
    let png = PathBuf::from(format!("{}.png", stem.display()));
    let svg = PathBuf::from(format!("{}.svg", stem.display()));
    let dir = match stem.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let name = stem.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "plot".into());
    let tmp = dir.join(format!(".{name}.tmp-{}.png", std::process::id()));
    let plot_err = |p: &Path, e: String| Error::io(p, std::io::Error::other(e));
    let drawn = (|| {
        let root = BitMapBackend::new(&tmp, fig.size()).into_drawing_area();
        root.fill(&WHITE)?;
        fig.draw(&root)?;
        root.present()
    })();
    if let Err(e) = drawn {
        let _ = std::fs::remove_file(&tmp);
        return Err(plot_err(&png, e.to_string()));
    }
    std::fs::rename(&tmp, &png).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(&png, e)
    })?;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, fig.size()).into_drawing_area();
        let drawn = (|| {
            root.fill(&WHITE)?;
            fig.draw(&root)?;
            root.present()
        })();
        drawn.map_err(|e| plot_err(&svg, e.to_string()))?;
    }
    write_atomic(&svg, text.as_bytes())?;
    Ok(vec![png, svg])
}

// ---------------------------------------------------------------------------------------------
// Colours

/// Per-UAV colours: distinct from each other and from the (lightened) terrain colours.
const UAV_COLOURS: [RGBColor; 8] = [
    RGBColor(0x1f, 0x4e, 0xd8),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x7b, 0x2c, 0xbf),
    RGBColor(0x10, 0x10, 0x10),
    RGBColor(0x00, 0x9e, 0xa8),
    RGBColor(0xe3, 0x4b, 0xb4),
    RGBColor(0xe6, 0x7e, 0x00),
    RGBColor(0x55, 0x6b, 0x2f),
];

fn uav_colour(uav: usize) -> RGBColor {
    UAV_COLOURS[uav.saturating_sub(1) % UAV_COLOURS.len()]
}

fn lerp_stops(stops: &[(f64, [u8; 3])], t: f64) -> RGBColor {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    for w in stops.windows(2) {
        let ((t0, c0), (t1, c1)) = (w[0], w[1]);
        if t <= t1 {
            let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
            let m = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * s).round() as u8;
            return RGBColor(m(c0[0], c1[0]), m(c0[1], c1[1]), m(c0[2], c1[2]));
        }
    }
    let c = stops[stops.len() - 1].1;
    RGBColor(c[0], c[1], c[2])
}

/// A terrain colour map (green lowlands, tan, brown, near-white peaks).
fn terrain_colour(t: f64) -> RGBColor {
    lerp_stops(
        &[
            (0.0, [0x2b, 0x83, 0x4a]),
            (0.3, [0xa6, 0xd9, 0x6a]),
            (0.55, [0xf0, 0xe0, 0x9a]),
            (0.8, [0xb0, 0x7a, 0x4a]),
            (1.0, [0xf4, 0xf0, 0xec]),
        ],
        t,
    )
}

/// A diverging map for signed errors: blue (negative), white (zero), red (positive).
fn diverging_colour(t: f64) -> RGBColor {
    lerp_stops(&[(0.0, [0x21, 0x66, 0xac]), (0.5, [0xf7, 0xf7, 0xf7]), (1.0, [0xb2, 0x18, 0x2b])], t)
}

fn lighten(c: RGBColor, amount: f64) -> RGBColor {
    let m = |a: u8| (a as f64 + (255.0 - a as f64) * amount).round() as u8;
    RGBColor(m(c.0), m(c.1), m(c.2))
}

// ---------------------------------------------------------------------------------------------
// Numbers

/// A "nice" step (1, 2, 2.5 or 5 × 10^k) giving about `n` intervals over `range`.
fn nice_step(range: f64, n: usize) -> f64 {
    if !(range.is_finite() && range > 0.0) {
        return 1.0;
    }
    let raw = range / n.max(1) as f64;
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let f = if m <= 1.0 {
        1.0
    } else if m <= 2.0 {
        2.0
    } else if m <= 2.5 {
        2.5
    } else if m <= 5.0 {
        5.0
    } else {
        10.0
    };
    f * p
}

/// Decimals that show a multiple of `step` exactly (0 for steps ≥ 1, up to 6).
fn decimals(step: f64) -> usize {
    let mut d = 0;
    while d < 6 && ((step * 10f64.powi(d as i32)).round() - step * 10f64.powi(d as i32)).abs() > 1e-6 {
        d += 1;
    }
    d
}

/// `v` with `d` decimals, never `-0`.
fn fmt_fixed(v: f64, d: usize) -> String {
    let s = format!("{v:.d$}");
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// Contour levels `l0 < l1 < … < ln` covering `[lo, hi]` with a nice step.
fn levels(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let (lo, hi) = if hi > lo { (lo, hi) } else { (lo - 0.5, lo + 0.5) };
    let step = nice_step(hi - lo, n);
    let start = (lo / step).floor() * step;
    let mut out = vec![start];
    while *out.last().unwrap_or(&hi) < hi && out.len() < 200 {
        out.push(start + step * out.len() as f64);
    }
    if out.len() < 2 {
        out.push(start + step);
    }
    out
}

fn finite_range(v: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    v.into_iter().filter(|x| x.is_finite()).fold(None, |acc, x| match acc {
        None => Some((x, x)),
        Some((a, b)) => Some((a.min(x), b.max(x))),
    })
}

/// `lo..hi` padded by `frac` of its width (at least ±`min_pad`).
fn padded(lo: f64, hi: f64, frac: f64, min_pad: f64) -> Range<f64> {
    let pad = ((hi - lo) * frac).max(min_pad);
    (lo - pad)..(hi + pad)
}

// ---------------------------------------------------------------------------------------------
// Terrain preview grids

/// A scalar field on the preview's nodes.
#[derive(Clone)]
struct Field<'a> {
    p: &'a TerrainPreview,
    v: &'a [f64],
}

impl Field<'_> {
    fn extent(&self) -> [f64; 4] {
        let p = self.p;
        [p.x0, p.y0, p.x0 + p.dx * (p.nx - 1) as f64, p.y0 + p.dy * (p.ny - 1) as f64]
    }
    /// Bilinear value at (x, y), clamped to the grid; `None` where a neighbouring node is not finite.
    fn at(&self, x: f64, y: f64) -> Option<f64> {
        let p = self.p;
        let fx = ((x - p.x0) / p.dx).clamp(0.0, (p.nx - 1) as f64);
        let fy = ((y - p.y0) / p.dy).clamp(0.0, (p.ny - 1) as f64);
        if !(fx.is_finite() && fy.is_finite()) {
            return None;
        }
        let i = (fx.floor() as usize).min(p.nx.saturating_sub(2));
        let j = (fy.floor() as usize).min(p.ny.saturating_sub(2));
        let (i1, j1) = ((i + 1).min(p.nx - 1), (j + 1).min(p.ny - 1));
        let (s, t) = (fx - i as f64, fy - j as f64);
        let g = |i: usize, j: usize| self.v[j * p.nx + i];
        let v =
            (1.0 - s) * (1.0 - t) * g(i, j) + s * (1.0 - t) * g(i1, j) + (1.0 - s) * t * g(i, j1) + s * t * g(i1, j1);
        v.is_finite().then_some(v)
    }
}

/// Checks the preview's shape so that drawing can index it freely.
fn validate_preview(p: &TerrainPreview, path: &Path) -> Result<()> {
    let bad = |m: String| Err(Error::parse(path, m));
    if p.nx == 0 || p.ny == 0 {
        return bad(format!("empty grid {} × {}", p.nx, p.ny));
    }
    if !(p.dx.is_finite() && p.dx > 0.0 && p.dy.is_finite() && p.dy > 0.0 && p.x0.is_finite() && p.y0.is_finite()) {
        return bad(format!(
            "grid spacing ({}, {}) and origin ({}, {}) must be finite, spacing > 0",
            p.dx, p.dy, p.x0, p.y0
        ));
    }
    if p.z.len() != p.nx * p.ny {
        return bad(format!("z has {} values, expected nx·ny = {}", p.z.len(), p.nx * p.ny));
    }
    if let Some(e) = &p.fit_error
        && e.len() != p.nx * p.ny
    {
        return bad(format!("fit_error has {} values, expected nx·ny = {}", e.len(), p.nx * p.ny));
    }
    Ok(())
}

/// Filled contour bands of `field` over `ext`, as rectangles `(x0, y0, x1, y1, band)` of a
/// raster of about `res` cells along the longer side, runs of one band merged along x.
fn band_rects(field: &Field, ext: [f64; 4], lv: &[f64], res: usize) -> Vec<([f64; 4], usize)> {
    let (w, h) = (ext[2] - ext[0], ext[3] - ext[1]);
    if !(w > 0.0 || h > 0.0) {
        return Vec::new();
    }
    let cell = w.max(h) / res as f64;
    let (nc, nr) = (((w / cell).ceil() as usize).max(1), ((h / cell).ceil() as usize).max(1));
    let (cw, ch) = (w.max(cell) / nc as f64, h.max(cell) / nr as f64);
    let band = |v: f64| lv.partition_point(|l| *l <= v).saturating_sub(1).min(lv.len().saturating_sub(2));
    let mut out = Vec::new();
    for r in 0..nr {
        let y0 = ext[1] + ch * r as f64;
        let mut run: Option<(usize, usize)> = None; // (start column, band)
        for c in 0..=nc {
            let b = (c < nc).then(|| field.at(ext[0] + cw * (c as f64 + 0.5), y0 + 0.5 * ch)).flatten().map(band);
            match (run, b) {
                (Some((_, rb)), Some(b)) if rb == b => {}
                _ => {
                    if let Some((s, rb)) = run {
                        // A little overlap hides anti-aliasing seams between neighbours.
                        let x1 = (ext[0] + cw * (c as f64 + 0.3)).min(ext[2]);
                        let y1 = (y0 + ch * 1.3).min(ext[3]);
                        out.push(([ext[0] + cw * s as f64, y0, x1, y1], rb));
                    }
                    run = b.map(|b| (c, b));
                }
            }
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Map figures

#[derive(Clone, Copy, PartialEq)]
enum MapField {
    Height,
    Error,
    /// A point cloud's DSM above its DTM (trees, buildings).
    Canopy,
}

struct RouteLine {
    label: String,
    colour: RGBColor,
    xy: Vec<(f64, f64)>,
}

/// A top view: a filled-contour background, optional cells, AOI, knot lines, routes and depot.
struct MapFig<'a> {
    title: String,
    preview: Option<&'a TerrainPreview>,
    field: MapField,
    /// How much the background is lightened (0 = full colour) so overlays stand out.
    lighten: f64,
    cells: bool,
    knots: bool,
    routes: Vec<RouteLine>,
    depot: Option<(f64, f64)>,
}

impl MapFig<'_> {
    fn values(&self) -> Option<Field<'_>> {
        let p = self.preview?;
        let v = match self.field {
            MapField::Height => &p.z,
            MapField::Error => p.fit_error.as_ref()?,
            MapField::Canopy => p.dsm_above_dtm.as_ref()?,
        };
        Some(Field { p, v })
    }

    fn data_extent(&self) -> [f64; 4] {
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        if let Some(p) = self.preview {
            let e = Field { p, v: &p.z }.extent();
            xs.extend([e[0], e[2], p.aoi[0], p.aoi[2]]);
            ys.extend([e[1], e[3], p.aoi[1], p.aoi[3]]);
        }
        for r in &self.routes {
            xs.extend(r.xy.iter().map(|q| q.0));
            ys.extend(r.xy.iter().map(|q| q.1));
        }
        if let Some(d) = self.depot {
            xs.push(d.0);
            ys.push(d.1);
        }
        let (x0, x1) = finite_range(xs).unwrap_or((0.0, 1.0));
        let (y0, y1) = finite_range(ys).unwrap_or((0.0, 1.0));
        [x0, y0, x1, y1]
    }

    /// Contour levels and their colours.
    fn legend_levels(&self, f: &Field) -> (Vec<f64>, Vec<RGBColor>) {
        let (lo, hi) = finite_range(f.v.iter().copied()).unwrap_or((0.0, 1.0));
        let lv = match self.field {
            MapField::Height | MapField::Canopy => levels(lo, hi, 14),
            MapField::Error => {
                let a = lo.abs().max(hi.abs()).max(1e-9);
                let step = nice_step(2.0 * a, 11);
                let k = (a / step).ceil() as i64;
                (-k..=k).map(|i| i as f64 * step).collect()
            }
        };
        let nb = lv.len() - 1;
        let colours = (0..nb)
            .map(|b| {
                let t = (b as f64 + 0.5) / nb as f64;
                let c = if self.field == MapField::Error { diverging_colour(t) } else { terrain_colour(t) };
                lighten(c, self.lighten)
            })
            .collect();
        (lv, colours)
    }
}

/// Builds a chart on `area` whose axes have equal scale, covering at least `ext`.
fn equal_aspect_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    ext: [f64; 4],
    top_px: u32,
) -> std::result::Result<Chart2d<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let xr = padded(ext[0], ext[2], 0.03, 1.0);
    let yr = padded(ext[1], ext[3], 0.03, 1.0);
    let build = |xr: Range<f64>, yr: Range<f64>| {
        ChartBuilder::on(area).margin(12).x_label_area_size(50).y_label_area_size(80).build_cartesian_2d(xr, yr)
    };
    let (pw, ph) = build(xr.clone(), yr.clone())?.plotting_area().dim_in_pixel();
    // The data go below a free strip of `top_px` pixels (room for the legend).
    let top = top_px.min(ph / 3);
    let (w, h) = (xr.end - xr.start, yr.end - yr.start);
    let s = (w / pw.max(1) as f64).max(h / (ph - top).max(1) as f64);
    let cx = (xr.start + xr.end) / 2.0;
    let hw = s * pw as f64 / 2.0;
    let y0 = yr.start - (s * (ph - top) as f64 - h) / 2.0;
    build((cx - hw)..(cx + hw), y0..(y0 + s * ph as f64))
}

fn mesh<DB: DrawingBackend>(chart: &mut Chart2d<DB>, x: &str, y: &str) -> DrawResult<DB> {
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x)
        .y_desc(y)
        .x_labels(8)
        .y_labels(8)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .draw()
}

/// The series legend at `pos`, on a translucent white box with a black border.
fn series_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB>,
    pos: SeriesLabelPosition,
    font_px: u32,
) -> DrawResult<DB> {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, font_px))
        .draw()
}

/// A labelled line through `pts` in `colour`, `(width, radius)` in pixels, with a dot at each
/// point; the first and last are left bare when `bare_ends` (the depot, marked apart).
fn marked_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB>,
    pts: &[(f64, f64)],
    colour: RGBColor,
    (width, radius): (u32, i32),
    label: &str,
    bare_ends: bool,
) -> DrawResult<DB> {
    chart
        .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(width)))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(width)));
    let dots = if bare_ends { pts.get(1..pts.len().saturating_sub(1)).unwrap_or(&[]) } else { pts };
    chart.draw_series(dots.iter().map(|q| Circle::new(*q, radius, colour.filled())))?;
    Ok(())
}

/// A vertical colour bar of `lv` bands with `colours`, labelled `desc`.
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    lv: &[f64],
    colours: &[RGBColor],
    desc: &str,
) -> DrawResult<DB> {
    let (lo, hi) = (lv[0], lv[lv.len() - 1]);
    let d = decimals(lv.get(1).map(|l1| l1 - lo).unwrap_or(1.0));
    let mut bar = ChartBuilder::on(area)
        .margin_top(40)
        .margin_bottom(62)
        .margin_right(8)
        .right_y_label_area_size(64)
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(desc)
        .y_labels(10)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .y_label_formatter(&|v: &f64| fmt_fixed(*v, d))
        .draw()?;
    bar.draw_series(lv.windows(2).zip(colours).map(|(w, c)| Rectangle::new([(0.0, w[0]), (1.0, w[1])], c.filled())))?;
    bar.draw_series(std::iter::once(Rectangle::new([(0.0, lo), (1.0, hi)], BLACK.stroke_width(1))))?;
    Ok(())
}

impl MapFig<'_> {
    /// Over the background: the cells (and those left out), the AOI polygon, the no-fly zones,
    /// the knot lines and the AOI rectangle, with their legend entries.
    fn draw_overlays<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart2d<'a, DB>,
        p: &TerrainPreview,
    ) -> DrawResult<DB> {
        if self.cells {
            let grey = RGBColor(0x70, 0x70, 0x70);
            chart.draw_series(
                p.cells.iter().map(|c| Rectangle::new([(c[0], c[1]), (c[2], c[3])], grey.mix(0.8).stroke_width(1))),
            )?;
            let red = RGBColor(0xc0, 0x20, 0x20);
            for c in p.dropped.iter().filter_map(|&k| p.cells.get(k)) {
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(c[0], c[1]), (c[2], c[3])],
                    red.stroke_width(1),
                )))?;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(c[0], c[3]), (c[2], c[1])],
                    red.stroke_width(1),
                )))?;
            }
            if !p.dropped.is_empty() {
                chart
                    .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
                    .label(format!("cells left out ({})", p.dropped.len()))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y - 6), (x + 18, y + 6)], red.stroke_width(1)));
            }
        }
        for ring in &p.polygon {
            let mut pts: Vec<(f64, f64)> = ring.iter().map(|q| (q[0], q[1])).collect();
            if let Some(f) = pts.first().copied() {
                pts.push(f);
            }
            chart.draw_series(std::iter::once(PathElement::new(pts, BLUE.stroke_width(2))))?;
        }
        let red = RGBColor(0xd0, 0x10, 0x10);
        for ring in &p.no_fly {
            let pts: Vec<(f64, f64)> = ring.iter().map(|q| (q[0], q[1])).collect();
            chart.draw_series(std::iter::once(Polygon::new(pts, red.mix(0.35).filled())))?;
        }
        if !p.no_fly.is_empty() {
            chart
                .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
                .label(format!("no-fly zones ({})", p.no_fly.len()))
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 18, y + 6)], red.mix(0.35).filled()));
        }
        if self.knots {
            let e = Field { p, v: &p.z }.extent();
            let style = BLACK.mix(0.75).stroke_width(1);
            for &kx in p.knots_x.iter().flatten() {
                chart.draw_series(std::iter::once(PathElement::new(vec![(kx, e[1]), (kx, e[3])], style)))?;
            }
            for &ky in p.knots_y.iter().flatten() {
                chart.draw_series(std::iter::once(PathElement::new(vec![(e[0], ky), (e[2], ky)], style)))?;
            }
        }
        let a = p.aoi;
        chart
            .draw_series(std::iter::once(Rectangle::new([(a[0], a[1]), (a[2], a[3])], BLACK.stroke_width(2))))?
            .label("AOI")
            .legend(|(x, y)| Rectangle::new([(x, y - 6), (x + 18, y + 6)], BLACK.stroke_width(2)));
        if self.cells {
            let grey = RGBColor(0x70, 0x70, 0x70);
            chart
                .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
                .label(format!("cells ({})", p.cells.len()))
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 18, y + 6)], grey.stroke_width(1)));
        }
        if self.knots {
            chart
                .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
                .label("knot lines")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(1)));
        }
        Ok(())
    }
}

impl Figure for MapFig<'_> {
    fn size(&self) -> (u32, u32) {
        MAP_SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.titled(&self.title, (FONT, 22))?;
        let field = self.values();
        let (main, bar) = area.split_horizontally(area.dim_in_pixel().0.saturating_sub(130));
        let entries = self.preview.map(|_| 1 + self.cells as usize + self.knots as usize).unwrap_or(0)
            + self.routes.len()
            + self.depot.is_some() as usize;
        let mut chart = equal_aspect_chart(&main, self.data_extent(), 20 * entries as u32 + 24)?;
        mesh(&mut chart, "east (m)", "north (m)")?;
        if let Some(f) = &field {
            let (lv, colours) = self.legend_levels(f);
            let rects = band_rects(f, f.extent(), &lv, 260);
            chart.draw_series(
                rects.iter().map(|(r, b)| Rectangle::new([(r[0], r[1]), (r[2], r[3])], colours[*b].filled())),
            )?;
            let desc = match self.field {
                MapField::Height => "height (m)",
                MapField::Error => "surface − data (m)",
                MapField::Canopy => "DSM − DTM (m)",
            };
            colour_bar(&bar, &lv, &colours, desc)?;
        }
        if let Some(p) = self.preview {
            self.draw_overlays(&mut chart, p)?;
        }
        for r in &self.routes {
            let c = r.colour;
            marked_line(&mut chart, &r.xy, c, (3, 4), &r.label, true)?;
        }
        if let Some(d) = self.depot {
            chart
                .draw_series(std::iter::once(TriangleMarker::new(d, 9, BLACK.filled())))?
                .label("depot")
                .legend(|(x, y)| TriangleMarker::new((x + 9, y), 6, BLACK.filled()));
        }
        series_legend(&mut chart, SeriesLabelPosition::UpperRight, 14)?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Altitude profiles

/// One UAV's profile: (distance flown, altitude) at the depot and waypoints, and the ground
/// beneath sampled along the track.
struct Profile {
    uav: usize,
    title: String,
    flight: Vec<(f64, f64)>,
    ground: Vec<(f64, f64)>,
    /// From the raw terrain (`flight_<variant>.json`): the highest sample within the safety
    /// radius under every leg, and that plus the minimum clearance.
    obstacle: Vec<(f64, f64)>,
    clearance: Vec<(f64, f64)>,
}

struct ProfileFig {
    title: String,
    panels: Vec<Profile>,
}

/// The 3D polyline depot → waypoints → depot as a profile; the ground is bilinear in the preview.
fn profile(uav: usize, title: String, pts: &[[f64; 3]], ground: Option<&Field>) -> Profile {
    let mut flight = Vec::with_capacity(pts.len());
    let mut gr = Vec::new();
    let mut s = 0.0;
    let step = ground.map(|g| 0.5 * g.p.dx.min(g.p.dy)).unwrap_or(f64::INFINITY);
    for (k, p) in pts.iter().enumerate() {
        if k > 0 {
            let a = pts[k - 1];
            let d3 = ((p[0] - a[0]).powi(2) + (p[1] - a[1]).powi(2) + (p[2] - a[2]).powi(2)).sqrt();
            if let Some(g) = ground {
                let dh = ((p[0] - a[0]).powi(2) + (p[1] - a[1]).powi(2)).sqrt();
                let n = ((dh / step).ceil() as usize).clamp(1, 10_000);
                for i in 1..=n {
                    let t = i as f64 / n as f64;
                    if let Some(z) = g.at(a[0] + (p[0] - a[0]) * t, a[1] + (p[1] - a[1]) * t) {
                        gr.push((s + d3 * t, z));
                    }
                }
            }
            s += d3;
        } else if let Some(z) = ground.and_then(|g| g.at(p[0], p[1])) {
            gr.push((0.0, z));
        }
        flight.push((s, p[2]));
    }
    Profile { uav, title, flight, ground: gr, obstacle: Vec::new(), clearance: Vec::new() }
}

/// A profile of a route as flown, with the raw terrain under it (from `flight_<variant>.json`):
/// ground, the highest sample within the safety radius, and the clearance line above it.
fn flown_profile(title: String, f: &crate::mission::flight::FlownRoute, min_clearance: f64) -> Profile {
    let body = if f.takeoff_column && f.path.len() >= 2 { &f.path[1..f.path.len() - 1] } else { &f.path[..] };
    let mut p = profile(f.uav, title, body, None);
    p.ground = f.profile.iter().filter_map(|q| q.1.map(|g| (q.0, g))).collect();
    p.obstacle = f.profile.iter().filter_map(|q| q.2.map(|o| (q.0, o))).collect();
    p.clearance = p.obstacle.iter().map(|&(s, o)| (s, o + min_clearance)).collect();
    p
}

impl Figure for ProfileFig {
    fn size(&self) -> (u32, u32) {
        profile_size(self.panels.len())
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.titled(&self.title, (FONT, 22))?;
        let smax = self.panels.iter().flat_map(|p| p.flight.last().map(|q| q.0)).fold(1.0, f64::max);
        let all = self.panels.iter().flat_map(|p| p.flight.iter().chain(&p.ground).chain(&p.clearance).map(|q| q.1));
        let (zlo, zhi) = finite_range(all).unwrap_or((0.0, 1.0));
        let yr = padded(zlo, zhi, 0.08, 5.0);
        let ground_colour = RGBColor(0x9c, 0x6b, 0x3c);
        for (panel, area) in self.panels.iter().zip(area.split_evenly((self.panels.len().max(1), 1))) {
            let c = uav_colour(panel.uav);
            let mut chart = ChartBuilder::on(&area)
                .caption(&panel.title, (FONT, 16).into_font().color(&c))
                .margin(10)
                .x_label_area_size(42)
                .y_label_area_size(80)
                .build_cartesian_2d(0.0..smax * 1.01, yr.clone())?;
            chart
                .configure_mesh()
                .light_line_style(WHITE.mix(0.0))
                .bold_line_style(BLACK.mix(0.08))
                .x_desc("distance along route (m)")
                .y_desc("altitude (m)")
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_label_formatter(&|v| format!("{v:.0}"))
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 14))
                .draw()?;
            if !panel.ground.is_empty() {
                chart
                    .draw_series(
                        AreaSeries::new(panel.ground.iter().copied(), yr.start, ground_colour.mix(0.45))
                            .border_style(ground_colour.stroke_width(2)),
                    )?
                    .label("ground")
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 6), (x + 18, y + 6)], ground_colour.mix(0.45).filled())
                    });
            }
            if !panel.obstacle.is_empty() {
                let red = RGBColor(0xc0, 0x20, 0x20);
                chart
                    .draw_series(LineSeries::new(panel.obstacle.iter().copied(), BLACK.mix(0.6).stroke_width(1)))?
                    .label("highest raw sample within the safety radius")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.mix(0.6).stroke_width(1)));
                chart
                    .draw_series(DashedLineSeries::new(panel.clearance.iter().copied(), 6, 4, red.stroke_width(1)))?
                    .label("minimum clearance")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], red.stroke_width(1)));
            }
            marked_line(&mut chart, &panel.flight, c, (2, 3), &format!("UAV-{} altitude", panel.uav), true)?;
            let ends = [panel.flight.first(), panel.flight.last()];
            chart.draw_series(ends.into_iter().flatten().map(|q| TriangleMarker::new(*q, 6, BLACK.filled())))?;
            series_legend(&mut chart, SeriesLabelPosition::LowerRight, 13)?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Bar charts and line plots

/// Per-UAV times grouped per variant, with the endurance line.
struct TimesFig {
    title: String,
    variants: Vec<String>,
    /// `times[c]`: `(uav, seconds)` of column c.
    times: Vec<Vec<(usize, f64)>>,
    uavs: usize,
    endurance_s: f64,
}

impl Figure for TimesFig {
    fn size(&self) -> (u32, u32) {
        CHART_SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.titled(&self.title, (FONT, 22))?;
        let n = self.variants.len().max(1);
        let tmax = self
            .times
            .iter()
            .flatten()
            .map(|t| t.1)
            .chain([self.endurance_s])
            .filter(|x| x.is_finite())
            .fold(1.0, f64::max);
        let mut chart = ChartBuilder::on(&area)
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(-0.5..(n as f64 - 0.5), 0.0..tmax * 1.3)?;
        let names = &self.variants;
        let fmt = move |x: &f64| {
            let k = x.round();
            if (x - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < names.len() {
                names[k as usize].clone()
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_x_mesh()
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.1))
            .x_labels(4 * n + 1)
            .x_label_formatter(&fmt)
            .y_label_formatter(&|v| format!("{v:.0}"))
            .x_desc("variant")
            .y_desc("scanning time (s)")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 16))
            .draw()?;
        let m = self.uavs.max(1);
        let w = 0.8 / m as f64;
        for uav in 1..=m {
            let c = uav_colour(uav);
            let bars = self.times.iter().enumerate().flat_map(|(col, ts)| {
                ts.iter().filter(|t| t.0 == uav).map(move |t| {
                    let x0 = col as f64 - 0.4 + w * (uav - 1) as f64;
                    Rectangle::new([(x0 + 0.05 * w, 0.0), (x0 + 0.95 * w, t.1)], c.filled())
                })
            });
            chart
                .draw_series(bars)?
                .label(format!("UAV-{uav}"))
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], c.filled()));
        }
        if self.endurance_s.is_finite() {
            let e = self.endurance_s;
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(-0.5, e), (n as f64 - 0.5, e)],
                    10,
                    6,
                    RGBColor(0xd0, 0x10, 0x10).stroke_width(2),
                ))?
                .label(format!("endurance {e:.0} s"))
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], RGBColor(0xd0, 0x10, 0x10).stroke_width(2))
                });
        }
        // Values above the bars, drawn last so that the endurance line does not hide them.
        let style = TextStyle::from((FONT, 12).into_font()).pos(Pos::new(HPos::Center, VPos::Bottom));
        let values = self.times.iter().enumerate().flat_map(|(col, ts)| {
            let style = style.clone();
            ts.iter().filter(|t| t.0 >= 1 && t.0 <= m).map(move |t| {
                let x = col as f64 - 0.4 + w * (t.0 as f64 - 0.5);
                EmptyElement::at((x, t.1)) + Text::new(format!("{:.1}", t.1), (0, -3), style.clone())
            })
        });
        chart.draw_series(values)?;
        series_legend(&mut chart, SeriesLabelPosition::UpperRight, 14)?;
        Ok(())
    }
}

/// The fit error histogram: `(lo, hi, count)` bins.
struct HistFig {
    title: String,
    bins: Vec<(f64, f64, usize)>,
}

impl Figure for HistFig {
    fn size(&self) -> (u32, u32) {
        CHART_SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.titled(&self.title, (FONT, 22))?;
        let bins: Vec<_> = self.bins.iter().filter(|b| b.0.is_finite() && b.1.is_finite()).collect();
        let (lo, hi) = finite_range(bins.iter().flat_map(|b| [b.0, b.1])).unwrap_or((-1.0, 1.0));
        let cmax = bins.iter().map(|b| b.2).max().unwrap_or(1).max(1) as f64;
        let xd = decimals(nice_step(hi - lo, 10));
        let mut chart = ChartBuilder::on(&area)
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(padded(lo, hi, 0.02, 1e-3), 0.0..cmax * 1.08)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.1))
            .x_desc("signed vertical error, surface − data (m)")
            .x_label_formatter(&|v: &f64| fmt_fixed(*v, xd))
            .y_desc("points")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()?;
        let a = lo.abs().max(hi.abs()).max(1e-12);
        chart.draw_series(bins.iter().map(|b| {
            let c = diverging_colour(0.5 + 0.5 * (0.5 * (b.0 + b.1)) / a);
            Rectangle::new([(b.0, 0.0), (b.1, b.2 as f64)], ShapeStyle::from(&c).filled())
        }))?;
        chart.draw_series(
            bins.iter().map(|b| Rectangle::new([(b.0, 0.0), (b.1, b.2 as f64)], BLACK.mix(0.5).stroke_width(1))),
        )?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (0.0, cmax * 1.08)],
            BLACK.stroke_width(1),
        )))?;
        Ok(())
    }
}

struct LineFig<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    series: &'a [(String, Vec<(f64, f64)>)],
}

impl Figure for LineFig<'_> {
    fn size(&self) -> (u32, u32) {
        CHART_SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.titled(self.title, (FONT, 22))?;
        let pts = || self.series.iter().flat_map(|s| s.1.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
        let (x0, x1) = finite_range(pts().map(|p| p.0)).unwrap_or((0.0, 1.0));
        let (y0, y1) = finite_range(pts().map(|p| p.1)).unwrap_or((0.0, 1.0));
        let pad = |lo: f64, hi: f64| padded(lo, hi, 0.05, if hi > lo { 0.0 } else { lo.abs().max(1.0) * 0.05 });
        let mut chart = ChartBuilder::on(&area)
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(pad(x0, x1), pad(y0, y1))?;
        chart
            .configure_mesh()
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.1))
            .x_desc(self.x_label)
            .y_desc(self.y_label)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()?;
        for (k, (name, points)) in self.series.iter().enumerate() {
            let c = uav_colour(k + 1);
            let mut p: Vec<(f64, f64)> =
                points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
            p.sort_by(|a, b| a.0.total_cmp(&b.0));
            marked_line(&mut chart, &p, c, (2, 4), name, false)?;
        }
        if self.series.iter().any(|s| !s.0.is_empty()) {
            series_legend(&mut chart, SeriesLabelPosition::UpperRight, 14)?;
        }
        Ok(())
    }
}

/// A sweep plot: one line (with point markers, points sorted by x) per series, saved as
/// `out_stem.png` and `out_stem.svg`. Non-finite points are left out; an error if no series has
/// a finite point.
pub fn line_plot(
    out_stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<Vec<PathBuf>> {
    if !series.iter().flat_map(|s| &s.1).any(|p| p.0.is_finite() && p.1.is_finite()) {
        return Err(Error::input(format!("line plot {}", out_stem.display()), "no series has a finite point"));
    }
    save(&LineFig { title, x_label, y_label, series }, out_stem)
}

// ---------------------------------------------------------------------------------------------
// The results folder

/// A file-name-safe form of a variant name.
fn file_stem(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

/// Reads `terrain_preview.json` when present (an error if present but unreadable or inconsistent).
fn load_preview(dir: &Path) -> Result<Option<TerrainPreview>> {
    let path = dir.join("terrain_preview.json");
    if !path.exists() {
        return Ok(None);
    }
    let p = TerrainPreview::load(dir)?;
    validate_preview(&p, &path)?;
    Ok(Some(p))
}

/// Renders every plot of the results folder `dir` into `dir/plots/` (PNG and SVG each) and
/// returns the files written. See the module documentation for the list.
pub fn render_all(dir: &Path) -> Result<Vec<PathBuf>> {
    let summary = Summary::load(dir)?;
    let preview = load_preview(dir)?;
    let out = dir.join("plots");
    let mut files = Vec::new();
    if let Some(p) = &preview {
        files.extend(terrain_figures(&summary, p, &out)?);
    }
    let mut waypoints: BTreeMap<String, BTreeMap<usize, WaypointRow>> = BTreeMap::new();
    for v in ordered_variants(&summary) {
        if v.routes.is_empty() {
            continue;
        }
        if !waypoints.contains_key(&v.view) {
            let rows = load_waypoints(dir, &v.view)?;
            waypoints.insert(v.view.clone(), rows.into_iter().map(|w| (w.id, w)).collect());
        }
        files.extend(variant_figures(dir, &summary, preview.as_ref(), v, &waypoints[&v.view], &out)?);
    }
    files.extend(times_figure(&summary, &out)?);
    Ok(files)
}

/// A map of the preview's heights with nothing drawn over it.
fn bare_map(title: String, preview: Option<&TerrainPreview>) -> MapFig<'_> {
    MapFig {
        title,
        preview,
        field: MapField::Height,
        lighten: 0.0,
        cells: false,
        knots: false,
        routes: Vec::new(),
        depot: None,
    }
}

/// The figures of the terrain preview: terrain with cells, DSM above DTM, fit error, its
/// histogram and the knot grid (each when the preview holds it).
fn terrain_figures(summary: &Summary, p: &TerrainPreview, out: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    let name = &summary.scenario;
    let map = |title: String| bare_map(title, Some(p));
    let depot = Some((summary.depot[0], summary.depot[1]));
    let title = format!("{name}: terrain, AOI and {} cells ({} flown)", p.cells.len(), p.cells.len() - p.dropped.len());
    let fig = MapFig { cells: true, depot, ..map(title) };
    files.extend(save(&fig, &out.join("terrain"))?);
    if p.dsm_above_dtm.is_some() {
        let fig = MapFig {
            field: MapField::Canopy,
            ..map(format!("{name}: DSM above DTM (highest returns above the ground)"))
        };
        files.extend(save(&fig, &out.join("dsm_above_dtm"))?);
    }
    if p.fit_error.is_some() {
        let fig = MapFig { field: MapField::Error, ..map(format!("{name}: fit error (surface − data)")) };
        files.extend(save(&fig, &out.join("fit_error"))?);
    }
    if let Some(h) = &p.fit_error_histogram
        && !h.is_empty()
    {
        let stats = summary
            .fit
            .as_ref()
            .map(|f| format!(": RMSE {:.3} m, max {:.3} m", f.rmse_vertical_m, f.max_error_m))
            .unwrap_or_default();
        let fig = HistFig { title: format!("{name}: fit error histogram{stats}"), bins: h.clone() };
        files.extend(save(&fig, &out.join("fit_error_hist"))?);
    }
    if p.knots_x.is_some() || p.knots_y.is_some() {
        let n = |k: &Option<Vec<f64>>| k.as_ref().map(|k| k.len().to_string()).unwrap_or_else(|| "?".into());
        let cp = summary
            .fit
            .as_ref()
            .map(|f| format!(", {} × {} control points", f.control_points[0], f.control_points[1]))
            .unwrap_or_default();
        let title = format!("{name}: knot grid ({} × {} knots{cp})", n(&p.knots_x), n(&p.knots_y));
        let fig = MapFig { knots: true, lighten: 0.2, ..map(title) };
        files.extend(save(&fig, &out.join("knots"))?);
    }
    Ok(files)
}

/// The route map and the altitude profiles of one variant with routes; `wps` are its view's
/// waypoints by id.
fn variant_figures(
    dir: &Path,
    summary: &Summary,
    preview: Option<&TerrainPreview>,
    v: &VariantResult,
    wps: &BTreeMap<usize, WaypointRow>,
    out: &Path,
) -> Result<Vec<PathBuf>> {
    let name = &summary.scenario;
    let ground = preview.map(|p| Field { p, v: &p.z });
    let fp = dir.join(format!("flight_{}.json", v.row.variant));
    let flights: Option<crate::experiment::run::FlightFile> =
        if fp.is_file() { Some(crate::io::read_json(&fp)?) } else { None };
    let mut routes = Vec::new();
    let mut panels = Vec::new();
    let mut sorted: Vec<_> = v.routes.iter().collect();
    sorted.sort_by_key(|r| r.uav);
    for r in sorted {
        let mut pts = vec![summary.depot];
        for id in &r.waypoint_ids {
            let w = wps.get(id).ok_or_else(|| {
                Error::parse(
                    dir.join(format!("waypoints_{}.csv", v.view)),
                    format!("variant {} UAV-{} visits waypoint {id}, which is not in the file", v.row.variant, r.uav),
                )
            })?;
            pts.push([w.x, w.y, w.z]);
        }
        pts.push(summary.depot);
        let label = format!("UAV-{}: {:.0} m, {:.1} s, {} wp", r.uav, r.length_m, r.time_s, r.waypoint_ids.len());
        let flown = flights.as_ref().and_then(|f| f.routes.iter().find(|q| q.uav == r.uav));
        let xy = match flown {
            Some(f) => f.path.iter().map(|p| (p[0], p[1])).collect(),
            None => pts.iter().map(|p| (p[0], p[1])).collect(),
        };
        routes.push(RouteLine { label: label.clone(), colour: uav_colour(r.uav), xy });
        panels.push(match (flown, &summary.safety) {
            (Some(f), Some(s)) => flown_profile(label, f, s.settings.min_clearance_m),
            _ => profile(r.uav, label, &pts, ground.as_ref()),
        });
    }
    let mut files = Vec::new();
    let stem = file_stem(&v.row.variant);
    let title = format!("{name}: {} routes ({}, gap {})", v.row.variant, v.row.status, gap_text(v.row.gap));
    let depot = Some((summary.depot[0], summary.depot[1]));
    let fig = MapFig { routes, depot, cells: true, lighten: 0.55, ..bare_map(title, preview) };
    files.extend(save(&fig, &out.join(format!("routes_{stem}")))?);
    let fig = ProfileFig { title: format!("{name}: {} altitude profiles", v.row.variant), panels };
    files.extend(save(&fig, &out.join(format!("profile_{stem}")))?);
    Ok(files)
}

/// Per-UAV scanning time of every variant against the endurance line.
fn times_figure(summary: &Summary, out: &Path) -> Result<Vec<PathBuf>> {
    let vs = ordered_variants(summary);
    let fig = TimesFig {
        title: format!("{}: scanning time per UAV", summary.scenario),
        variants: vs
            .iter()
            .map(|v| if v.routes.is_empty() { format!("{} (none)", v.row.variant) } else { v.row.variant.clone() })
            .collect(),
        times: vs.iter().map(|v| v.routes.iter().map(|r| (r.uav, r.time_s)).collect()).collect(),
        uavs: vs.iter().flat_map(|v| v.routes.iter().map(|r| r.uav)).max().unwrap_or(0).max(summary.uavs),
        endurance_s: summary.endurance_s,
    };
    save(&fig, &out.join("times"))
}

fn gap_text(gap: Option<f64>) -> String {
    gap.map(|g| format!("{:.2} %", 100.0 * g)).unwrap_or_else(|| "n/a".into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::tables::tests::synthetic_results;

    /// Width and height from a PNG's IHDR chunk, after checking the signature.
    fn png_size(path: &Path) -> (u32, u32) {
        let b = std::fs::read(path).unwrap();
        assert!(b.len() > 33, "{} too short", path.display());
        assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", path.display());
        assert_eq!(&b[12..16], b"IHDR");
        let be = |s: &[u8]| u32::from_be_bytes([s[0], s[1], s[2], s[3]]);
        (be(&b[16..20]), be(&b[20..24]))
    }

    fn check_svg(path: &Path) {
        let s = std::fs::read_to_string(path).unwrap();
        assert!(s.contains("<svg"), "{} is not an SVG", path.display());
    }

    #[test]
    fn render_all_writes_every_plot_at_its_size() {
        let tmp = tempfile::tempdir().unwrap();
        synthetic_results(tmp.path());
        let files = render_all(tmp.path()).unwrap();
        let plots = tmp.path().join("plots");
        let mut expected: Vec<(String, (u32, u32))> = vec![
            ("terrain".into(), MAP_SIZE),
            ("fit_error".into(), MAP_SIZE),
            ("fit_error_hist".into(), CHART_SIZE),
            ("knots".into(), MAP_SIZE),
            ("times".into(), CHART_SIZE),
        ];
        for v in ["minsum-vertical", "minsum-normal", "minmax-vertical"] {
            expected.push((format!("routes_{v}"), MAP_SIZE));
            expected.push((format!("profile_{v}"), profile_size(3)));
        }
        expected.push(("routes_minmax-x-vertical".into(), MAP_SIZE));
        expected.push(("profile_minmax-x-vertical".into(), profile_size(1)));
        for (stem, size) in &expected {
            let png = plots.join(format!("{stem}.png"));
            let svg = plots.join(format!("{stem}.svg"));
            assert!(files.contains(&png) && files.contains(&svg), "{stem} not reported");
            assert_eq!(png_size(&png), *size, "{stem}.png");
            check_svg(&svg);
        }
        assert_eq!(files.len(), 2 * expected.len(), "{files:?}");
        // The variant without routes has no route figure; no temporary files are left.
        assert!(!plots.join("routes_minmax-normal.png").exists());
        for e in std::fs::read_dir(&plots).unwrap() {
            let n = e.unwrap().file_name().to_string_lossy().into_owned();
            assert!(!n.starts_with('.'), "left over {n}");
        }
    }

    #[test]
    fn optional_parts_are_skipped() {
        let tmp = tempfile::tempdir().unwrap();
        synthetic_results(tmp.path());
        // No preview at all: only routes, profiles and times.
        std::fs::remove_file(tmp.path().join("terrain_preview.json")).unwrap();
        let files = render_all(tmp.path()).unwrap();
        let names: Vec<String> = files.iter().map(|f| f.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert!(!names.iter().any(|n| n.starts_with("terrain") || n.starts_with("fit_") || n.starts_with("knots")));
        assert!(names.contains(&"routes_minsum-vertical.png".to_string()));
        assert!(names.contains(&"times.svg".to_string()));
        for f in &files {
            assert!(std::fs::metadata(f).unwrap().len() > 0);
        }
    }

    #[test]
    fn preview_without_fit_has_no_fit_figures() {
        let tmp = tempfile::tempdir().unwrap();
        synthetic_results(tmp.path());
        let mut p = TerrainPreview::load(tmp.path()).unwrap();
        p.fit_error = None;
        p.fit_error_histogram = None;
        p.knots_x = None;
        p.knots_y = None;
        std::fs::write(tmp.path().join("terrain_preview.json"), serde_json::to_string(&p).unwrap()).unwrap();
        let mut s = Summary::load(tmp.path()).unwrap();
        s.variants.retain(|v| v.routes.is_empty());
        std::fs::write(tmp.path().join("summary.json"), serde_json::to_string(&s).unwrap()).unwrap();
        let files = render_all(tmp.path()).unwrap();
        let names: Vec<String> = files.iter().map(|f| f.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(names, ["terrain.png", "terrain.svg", "times.png", "times.svg"]);
    }

    #[test]
    fn missing_summary_or_bad_inputs_are_errors_naming_the_file() {
        let tmp = tempfile::tempdir().unwrap();
        let e = render_all(tmp.path()).unwrap_err().to_string();
        assert!(e.contains("summary.json"), "{e}");

        synthetic_results(tmp.path());
        std::fs::write(tmp.path().join("terrain_preview.json"), r#"{"nx": 3}"#).unwrap();
        let e = render_all(tmp.path()).unwrap_err().to_string();
        assert!(e.contains("terrain_preview.json"), "{e}");

        synthetic_results(tmp.path());
        let mut p = TerrainPreview::load(tmp.path()).unwrap();
        p.z.pop();
        std::fs::write(tmp.path().join("terrain_preview.json"), serde_json::to_string(&p).unwrap()).unwrap();
        let e = render_all(tmp.path()).unwrap_err().to_string();
        assert!(e.contains("terrain_preview.json") && e.contains("nx·ny"), "{e}");

        synthetic_results(tmp.path());
        std::fs::remove_file(tmp.path().join("waypoints_normal.csv")).unwrap();
        let e = render_all(tmp.path()).unwrap_err().to_string();
        assert!(e.contains("waypoints_normal.csv"), "{e}");

        synthetic_results(tmp.path());
        let mut s = Summary::load(tmp.path()).unwrap();
        s.variants[2].routes[0].waypoint_ids.push(999);
        std::fs::write(tmp.path().join("summary.json"), serde_json::to_string(&s).unwrap()).unwrap();
        let e = render_all(tmp.path()).unwrap_err().to_string();
        assert!(e.contains("waypoints_normal.csv") && e.contains("999"), "{e}");
    }

    #[test]
    fn line_plot_writes_png_and_svg() {
        let tmp = tempfile::tempdir().unwrap();
        let stem = tmp.path().join("sweeps").join("endurance");
        let series = vec![
            ("minsum total (s)".to_string(), vec![(600.0, 1700.0), (500.0, 1800.0), (700.0, 1650.0)]),
            ("minmax max (s)".to_string(), vec![(500.0, 590.0), (600.0, 556.0), (700.0, f64::NAN)]),
        ];
        let files = line_plot(&stem, "endurance sweep", "endurance (s)", "time (s)", &series).unwrap();
        assert_eq!(files, [stem.with_extension("png"), stem.with_extension("svg")]);
        assert_eq!(png_size(&files[0]), CHART_SIZE);
        check_svg(&files[1]);
        // One point, and no finite point at all.
        line_plot(&stem, "one", "x", "y", &[("a".into(), vec![(1.0, 2.0)])]).unwrap();
        let e = line_plot(&stem, "none", "x", "y", &[("a".into(), vec![(f64::NAN, 1.0)])]).unwrap_err();
        assert!(e.to_string().contains("endurance"), "{e}");
    }

    #[test]
    fn band_rects_cover_the_extent_once_per_row_run() {
        let p = TerrainPreview {
            nx: 3,
            ny: 2,
            x0: 0.0,
            y0: 0.0,
            dx: 10.0,
            dy: 10.0,
            z: vec![0.0, 5.0, 10.0, 0.0, 5.0, 10.0],
            fit_error: None,
            fit_error_histogram: None,
            knots_x: None,
            knots_y: None,
            aoi: [0.0, 0.0, 20.0, 10.0],
            cells: vec![],
            dropped: vec![],
            dsm_above_dtm: None,
            polygon: vec![],
            no_fly: vec![],
        };
        let f = Field { p: &p, v: &p.z };
        assert_eq!(f.at(5.0, 5.0), Some(2.5));
        assert_eq!(f.at(-100.0, 0.0), Some(0.0));
        let lv = levels(0.0, 10.0, 2);
        assert_eq!(lv, [0.0, 5.0, 10.0]);
        let rects = band_rects(&f, f.extent(), &lv, 20);
        // Constant along y, two bands along x: one run per band per row.
        let rows = 10;
        assert_eq!(rects.len(), 2 * rows, "{rects:?}");
        assert!(rects.iter().all(|(r, b)| *b < 2 && r[0] < r[2] && r[1] < r[3]));
    }

    #[test]
    fn axis_labels_have_the_decimals_of_their_step_and_no_negative_zero() {
        assert_eq!(decimals(10.0), 0);
        assert_eq!(decimals(2.5), 1);
        assert_eq!(decimals(0.05), 2);
        assert_eq!(fmt_fixed(-1e-9, 1), "0.0");
        assert_eq!(fmt_fixed(-0.25, 2), "-0.25");
        assert_eq!(fmt_fixed(90.0, 0), "90");
    }
}
