//! From a raster's samples (read by GDAL) to the local metre grid: a geographic raster is
//! resampled onto a local transverse Mercator grid, a projected raster keeps its own grid (or is
//! resampled to `cell_m`), with our void accounting.
//!
//! Why this stays hand-written rather than GDAL's warper (`GDALReprojectImage`, reachable from
//! the crate as `gdal::raster::reproject`, or a warped VRT): the readers must know, node by
//! node, whether a height rests on data (`measured`) or on a filled void, and must count voids
//! in the window before anything is filled; GDAL's bilinear warp renormalises its weights over
//! the valid samples and returns a number (or nodata) without saying which nodes touched a void.
//! So GDAL reads the samples (any format, any layout, only the window's block) and does every
//! coordinate transformation (the node positions go through GDAL/PROJ in one batch); the
//! bilinear weights and the void bookkeeping are ours.

use std::path::Path;

use super::{ReadOptions, ReadReport, TerrainData, check_holes, fill_holes};
use crate::geo::{Crs, GeoRef, Transformer, VerticalDatum};
use crate::terrain::GridCloud;
use crate::terrain::tin::NodeGrid;
use crate::{Error, Result};

/// Largest output grid, nodes: a finer `cell_m` is refused before anything is allocated.
pub const MAX_GRID_NODES: usize = 50_000_000;

/// Reads the block of `w × h` samples whose north-west sample is column `c0`, row `r0`, as
/// metres, row-major from the north edge, `NaN` for voids.
pub(crate) type BlockReader<'a> = dyn Fn(usize, usize, usize, usize) -> Result<Vec<f64>> + 'a;

/// One resampled node at fractional source position `(fx, fy)` (clamped to the `w × h` block):
/// the bilinear height, whether every corner with weight is data (`valid`), and the highest
/// source sample among those corners (`NaN` when one is void). A bilinear node can sit below a
/// source peak it lies beside, and clearance is proven against the source samples, so the last
/// is given as the node's surface model ([`TerrainData::dsm`]).
fn sample_node(src: &[f64], valid: &[bool], w: usize, h: usize, fx: f64, fy: f64) -> (f64, bool, f64) {
    let (ic, jc) = ((fx.floor() as usize).min(w - 2), (fy.floor() as usize).min(h - 2));
    let (tx, ty) = (fx - ic as f64, fy - jc as f64);
    let k = jc * w + ic;
    let corners =
        [(k, (1.0 - tx) * (1.0 - ty)), (k + 1, tx * (1.0 - ty)), (k + w, (1.0 - tx) * ty), (k + w + 1, tx * ty)];
    let v = corners.iter().map(|&(q, wt)| wt * src[q]).sum();
    let ok = corners.iter().all(|&(q, wt)| wt < 1e-12 || valid[q]);
    let top = if ok {
        corners.iter().filter(|c| c.1 >= 1e-12).map(|&(q, _)| src[q]).fold(f64::NEG_INFINITY, f64::max)
    } else {
        f64::NAN
    };
    (v, ok, top)
}

fn grid_too_big(path: &Path, nx: usize, ny: usize, dx: f64, dy: f64) -> Result<()> {
    if nx.saturating_mul(ny) > MAX_GRID_NODES {
        return Err(Error::parse(
            path,
            format!(
                "a {dx:.3} × {dy:.3} m grid over this area is {nx} × {ny} nodes, more than {MAX_GRID_NODES}; \
                 give a larger read.cell_m or a smaller window"
            ),
        ));
    }
    Ok(())
}

/// A raster regular in degrees. Sample `(c, r)` (column east, row south) sits at longitude
/// `lon_w + c·dlon`, latitude `lat_n − r·dlat` in the source's geographic CRS.
pub(crate) struct GeoRaster {
    pub ncols: usize,
    pub nrows: usize,
    pub lon_w: f64,
    pub lat_n: f64,
    pub dlon: f64,
    pub dlat: f64,
    /// Description of the source CRS, for the report.
    pub crs: String,
    /// The source's geographic CRS when it is not WGS 84 (e.g. NAD83): WGS 84 positions are
    /// transformed into it by GDAL/PROJ, datum shift included. `None`: WGS 84.
    pub datum: Option<String>,
    pub vertical_datum: VerticalDatum,
}

/// A raster regular in a projected (or local) CRS. Sample `(c, r)` sits at
/// `(e_w + c·de, n_n − r·dn)` in CRS units.
pub(crate) struct ProjRaster {
    pub ncols: usize,
    pub nrows: usize,
    pub e_w: f64,
    pub n_n: f64,
    pub de: f64,
    pub dn: f64,
    /// Metres per CRS unit.
    pub unit_m: f64,
    /// `None`: plain local coordinates without a georeference.
    pub crs: Option<Crs>,
    pub vertical_datum: VerticalDatum,
}

/// Meridional and parallel metres per degree at `lat`.
fn metres_per_degree(lat: f64) -> (f64, f64) {
    let a = 6_378_137.0_f64;
    let f = 1.0 / 298.257_223_563;
    let e2 = f * (2.0 - f);
    let s = lat.to_radians().sin();
    let w = (1.0 - e2 * s * s).sqrt();
    let m = a * (1.0 - e2) / (w * w * w);
    let n = a / w;
    (m.to_radians(), (n * lat.to_radians().cos()).to_radians())
}

/// A block of source samples: `nx × ny` from column `c0`, row `r0` of the source grid.
struct Block {
    c0: usize,
    r0: usize,
    nx: usize,
    ny: usize,
}

/// A block's samples (row-major, voids filled) with which of them are data.
struct Samples {
    block: Block,
    z: Vec<f64>,
    valid: Vec<bool>,
}

impl Samples {
    /// The node at fractional block position `(fx, fy)` ([`sample_node`]); with `foot`, for a
    /// grid coarser than the source, its surface model and measured flag take in every source
    /// sample within `foot` samples of it too ([`Self::footprint`]).
    ///
    /// Returns the height, the measured flag (clearance: no void under the node's footprint),
    /// whether the height itself rests on data (the node's bilinear corners are all data: what
    /// the fit counts as a data point, [`GridCloud::known`]) and the surface model.
    fn at(&self, fx: f64, fy: f64, foot: Option<(f64, f64)>) -> (f64, bool, bool, f64) {
        let (v, ok, top) = sample_node(&self.z, &self.valid, self.block.nx, self.block.ny, fx, fy);
        match foot {
            None => (v, ok, ok, top),
            Some((hx, hy)) => {
                let (hi, all) = self.footprint(fx, fy, hx, hy);
                let measured = ok && all;
                (v, measured, ok, if measured { top.max(hi) } else { f64::NAN })
            }
        }
    }

    /// The highest source sample within `hx` × `hy` samples of `(fx, fy)` (clamped to the
    /// block), and whether every one of them is data.
    fn footprint(&self, fx: f64, fy: f64, hx: f64, hy: f64) -> (f64, bool) {
        let (w, h) = (self.block.nx, self.block.ny);
        let lo = |f: f64, r: f64| (f - r).ceil().max(0.0) as usize;
        let hi = |f: f64, r: f64, n: usize| ((f + r).floor().max(0.0) as usize).min(n - 1);
        let (i0, i1, j0, j1) = (lo(fx, hx), hi(fx, hx, w), lo(fy, hy), hi(fy, hy, h));
        let (mut top, mut all) = (f64::NEG_INFINITY, true);
        for j in j0..=j1 {
            for i in i0..=i1.max(i0) {
                let q = j * w + i.min(w - 1);
                all &= self.valid[q];
                top = top.max(self.z[q]);
            }
        }
        (top, all)
    }
}

/// For a grid coarser than its source (`read.cell_m` above the source spacing), how far around
/// each node, in source samples east and north, the node's surface model and measured flag
/// reach: the output cell's diagonal (2 % over, for a geographic source's metres per sample,
/// which vary across the window). Every source sample then lies within that reach
/// of a node no farther from any point than the sample is, so the clearance check (the highest
/// node within the safety radius, and the corners of the point's cell) sees every source sample
/// within the safety radius, and every void: between the nodes of a coarse grid, a mast or a
/// hole of the source was seen by no node (a mission flew 26 m into a mast at cell_m = 10 on a
/// 5 m DEM). `None` when the grid is as fine as the source or finer: each node's bilinear corners
/// hold every source sample near it.
fn footprint_reach(dx: f64, dy: f64, sdx: f64, sdy: f64) -> Option<(f64, f64)> {
    if dx <= sdx * (1.0 + 1e-6) && dy <= sdy * (1.0 + 1e-6) {
        return None;
    }
    let diag = 1.02 * dx.hypot(dy);
    Some((diag / sdx, diag / sdy))
}

/// Lowest and highest finite value of `v`.
fn finite_range(v: impl Iterator<Item = f64>) -> [f64; 2] {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in v.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    [lo, hi]
}

/// Output stage: the node heights as a grid, the non-measured nodes counted as filled (in the
/// report too).
///
/// `data` marks the nodes whose height rests on data (bilinear corners all data) for the fit
/// ([`GridCloud::known`]); on a grid coarser than its source it can be true where `measured` (no
/// void under the node's footprint, for clearance) is not.
fn finish_grid(
    path: &Path,
    g: &NodeGrid,
    z: Vec<f64>,
    measured: &[bool],
    data: Vec<bool>,
    report: &mut ReadReport,
) -> Result<GridCloud> {
    let filled = measured.iter().filter(|m| !**m).count();
    let mut grid =
        GridCloud::new(g.nx, g.ny, g.x0, g.y0, g.dx, g.dy, z).map_err(|e| Error::parse(path, e.to_string()))?;
    grid.filled = filled;
    grid.known = data.contains(&false).then_some(data);
    report.holes_filled = filled as u64;
    Ok(grid)
}

impl GeoRaster {
    fn lat_s(&self) -> f64 {
        self.lat_n - (self.nrows - 1) as f64 * self.dlat
    }
    fn lon_e(&self) -> f64 {
        self.lon_w + (self.ncols - 1) as f64 * self.dlon
    }
    /// Tolerances, degrees of latitude and longitude, for lying on the data's edge.
    fn tols(&self) -> (f64, f64) {
        (1e-9 + 1e-6 * self.dlat, 1e-9 + 1e-6 * self.dlon)
    }

    /// Cuts the window, fills voids, and resamples bilinearly onto a local transverse Mercator
    /// metre grid centred on the window (WGS 84).
    pub fn into_terrain(
        self,
        path: &Path,
        opts: &ReadOptions,
        mut report: ReadReport,
        read: &BlockReader,
    ) -> Result<TerrainData> {
        let to_source = match &self.datum {
            Some(d) => Some(Transformer::from_wgs84(d).map_err(|e| Error::parse(path, e))?),
            None => None,
        };
        let from_source = match &self.datum {
            Some(d) => Some(Transformer::to_wgs84(d).map_err(|e| Error::parse(path, e))?),
            None => None,
        };
        let (w, sw) = self.windows(path, opts, &to_source, &from_source)?;
        let block = self.block_for(path, &w, &sw)?;
        let mut sub = self.read_samples(path, opts, &mut report, read, &block)?;
        let valid: Vec<bool> = sub.iter().map(|v| v.is_finite()).collect();
        report.source_z_range = self.z_range(&sub, &block, &sw);
        fill_holes(&mut sub, block.nx, block.ny).map_err(|e| Error::parse(path, e.to_string()))?;
        let samples = Samples { block, z: sub, valid };

        let (lat_c, lon_c) = w.centre();
        let vd = opts.vertical_datum.clone().unwrap_or(self.vertical_datum.clone());
        let mut georef = GeoRef::local_tm(lat_c, lon_c, vd.clone()).map_err(|e| Error::parse(path, e.to_string()))?;
        georef.crs = format!("{}; source {}", georef.crs, self.crs);
        let g = self.node_grid(path, opts, &georef, &w, &mut report)?;
        let (z, measured, data, top) = self.sample_nodes(path, &georef, &to_source, &g, &samples)?;
        let grid = finish_grid(path, &g, z, &measured, data, &mut report)?;
        report.crs = georef.crs.clone();
        report.vertical_datum = vd.describe();
        Ok(TerrainData { grid, georef: Some(georef), report, measured, dsm: Some(top) })
    }

    /// Window stage: the window in WGS 84 (`w`) and in the source's own degrees (`sw`); without
    /// `read.window`, the whole data (shrunk to lie inside it when a datum shift moves it).
    fn windows(
        &self,
        path: &Path,
        opts: &ReadOptions,
        to_source: &Option<Transformer>,
        from_source: &Option<Transformer>,
    ) -> Result<(super::GeoWindow, super::GeoWindow)> {
        let (lat_s, lon_e) = (self.lat_s(), self.lon_e());
        let windows = match (opts.window, to_source) {
            (Some(w), None) => (w, w),
            (Some(w), Some(t)) => (w, bbox_through(&w, t).map_err(|e| Error::parse(path, e))?),
            (None, None) => {
                let b = super::GeoWindow { lat_min: lat_s, lat_max: self.lat_n, lon_min: self.lon_w, lon_max: lon_e };
                (b, b)
            }
            (None, Some(_)) => {
                let b = super::GeoWindow { lat_min: lat_s, lat_max: self.lat_n, lon_min: self.lon_w, lon_max: lon_e };
                let t = from_source.as_ref().ok_or_else(|| Error::parse(path, "no datum transformation"))?;
                // The data box in WGS 84, shrunk to lie inside the data: the inner box of the
                // transformed corners.
                let c =
                    [(b.lon_min, b.lat_min), (b.lon_max, b.lat_min), (b.lon_min, b.lat_max), (b.lon_max, b.lat_max)];
                let mut p = Vec::new();
                for (x, y) in c {
                    p.push(t.point(x, y).map_err(|e| Error::parse(path, e))?);
                }
                let shrink = 1e-6 * (self.dlon + self.dlat) + 1e-5;
                let wgs = super::GeoWindow {
                    lat_min: p[0].1.max(p[1].1) + shrink,
                    lat_max: p[2].1.min(p[3].1) - shrink,
                    lon_min: p[0].0.max(p[2].0) + shrink,
                    lon_max: p[1].0.min(p[3].0) - shrink,
                };
                wgs.validate()?;
                (
                    wgs,
                    bbox_through(&wgs, to_source.as_ref().ok_or_else(|| Error::parse(path, "no datum"))?)
                        .map_err(|e| Error::parse(path, e))?,
                )
            }
        };
        Ok(windows)
    }

    /// Range stage: refuses a window (`w` in WGS 84, `sw` in source degrees) that is not inside
    /// the data, and gives the block of samples covering it (at least 2 × 2).
    fn block_for(&self, path: &Path, w: &super::GeoWindow, sw: &super::GeoWindow) -> Result<Block> {
        let (lat_s, lon_e) = (self.lat_s(), self.lon_e());
        let data_box = format!("lat {:.5}..{:.5}, lon {:.5}..{:.5}", lat_s, self.lat_n, self.lon_w, lon_e);
        let (tol_lat, tol_lon) = self.tols();
        if sw.lat_min < lat_s - tol_lat
            || sw.lat_max > self.lat_n + tol_lat
            || sw.lon_min < self.lon_w - tol_lon
            || sw.lon_max > lon_e + tol_lon
        {
            return Err(Error::parse(
                path,
                format!(
                    "window lat {}..{}, lon {}..{} is not inside the data ({data_box})",
                    w.lat_min, w.lat_max, w.lon_min, w.lon_max
                ),
            ));
        }
        // Sample index range covering the window.
        let c0 = (((sw.lon_min - self.lon_w) / self.dlon) + 1e-9).floor().max(0.0) as usize;
        let c1 = ((((sw.lon_max - self.lon_w) / self.dlon) - 1e-9).ceil().max(0.0) as usize).min(self.ncols - 1);
        let r0 = (((self.lat_n - sw.lat_max) / self.dlat) + 1e-9).floor().max(0.0) as usize;
        let r1 = ((((self.lat_n - sw.lat_min) / self.dlat) - 1e-9).ceil().max(0.0) as usize).min(self.nrows - 1);
        if c1 < c0 + 1 || r1 < r0 + 1 {
            return Err(Error::parse(path, "window is narrower than two samples"));
        }
        Ok(Block { c0, r0, nx: c1 - c0 + 1, ny: r1 - r0 + 1 })
    }

    /// Read stage: the block's samples (north row first like the source), its voids counted into
    /// the report and checked against the hole policy.
    fn read_samples(
        &self,
        path: &Path,
        opts: &ReadOptions,
        report: &mut ReadReport,
        read: &BlockReader,
        b: &Block,
    ) -> Result<Vec<f64>> {
        let sub = read(b.c0, b.r0, b.nx, b.ny)?;
        let voids = sub.iter().filter(|v| !v.is_finite()).count() as u64;
        report.points_read = sub.len() as u64;
        report.points_kept = sub.len() as u64 - voids;
        report.voids_in_source = voids;
        check_holes(path, voids, sub.len() as u64, opts, "samples in the window")?;
        Ok(sub)
    }

    /// Source range stage: the lowest and highest data sample inside the window proper (`sw`).
    fn z_range(&self, sub: &[f64], b: &Block, sw: &super::GeoWindow) -> [f64; 2] {
        let (tol_lat, tol_lon) = self.tols();
        let inside = (0..b.ny).flat_map(|jr| (0..b.nx).map(move |ic| (jr, ic))).filter(|&(jr, ic)| {
            let lat = self.lat_n - (b.r0 + jr) as f64 * self.dlat;
            let lon = self.lon_w + (b.c0 + ic) as f64 * self.dlon;
            !(lat < sw.lat_min - tol_lat
                || lat > sw.lat_max + tol_lat
                || lon < sw.lon_min - tol_lon
                || lon > sw.lon_max + tol_lon)
        });
        finite_range(inside.map(|(jr, ic)| sub[jr * b.nx + ic]))
    }

    /// Grid stage: the largest local rectangle inside the window's projected outline, at
    /// `read.cell_m` or the native spacing (given to the report); refused when degenerate or too large.
    fn node_grid(
        &self,
        path: &Path,
        opts: &ReadOptions,
        georef: &GeoRef,
        w: &super::GeoWindow,
        report: &mut ReadReport,
    ) -> Result<NodeGrid> {
        let (mut x_min, mut x_max, mut y_min, mut y_max) =
            (f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
        for k in 0..=16 {
            let t = k as f64 / 16.0;
            let lat = w.lat_min + t * (w.lat_max - w.lat_min);
            let lon = w.lon_min + t * (w.lon_max - w.lon_min);
            x_min = x_min.max(georef.try_to_local(lat, w.lon_min)?.0);
            x_max = x_max.min(georef.try_to_local(lat, w.lon_max)?.0);
            y_min = y_min.max(georef.try_to_local(w.lat_min, lon)?.1);
            y_max = y_max.min(georef.try_to_local(w.lat_max, lon)?.1);
        }
        let (m_lat, m_lon) = metres_per_degree(w.centre().0);
        let native = [self.dlon * m_lon, self.dlat * m_lat];
        report.native_spacing_m = native;
        let (dx, dy) = match opts.cell_m {
            Some(c) => (c, c),
            None => (native[0], native[1]),
        };
        let nx = ((x_max - x_min) / dx + 1e-9).floor() as usize + 1;
        let ny = ((y_max - y_min) / dy + 1e-9).floor() as usize + 1;
        if nx < 2 || ny < 2 {
            return Err(Error::parse(
                path,
                format!("window gives a {nx} × {ny} grid at {dx:.1} × {dy:.1} m; make it larger or cell_m smaller"),
            ));
        }
        grid_too_big(path, nx, ny, dx, dy)?;
        let x0 = x_min + 0.5 * ((x_max - x_min) - (nx - 1) as f64 * dx);
        let y0 = y_min + 0.5 * ((y_max - y_min) - (ny - 1) as f64 * dy);
        Ok(NodeGrid { nx, ny, x0, y0, dx, dy })
    }

    /// Node stage: every node to source degrees in one batch through GDAL/PROJ, then sampled
    /// bilinearly in the block: heights, measured flags, surface model.
    fn sample_nodes(
        &self,
        path: &Path,
        georef: &GeoRef,
        to_source: &Option<Transformer>,
        g: &NodeGrid,
        s: &Samples,
    ) -> Result<(Vec<f64>, Vec<bool>, Vec<bool>, Vec<f64>)> {
        let (nx, ny, x0, y0, dx, dy) = (g.nx, g.ny, g.x0, g.y0, g.dx, g.dy);
        let b = &s.block;
        let mut z = Vec::with_capacity(nx * ny);
        let mut measured = Vec::with_capacity(nx * ny);
        let mut data = Vec::with_capacity(nx * ny);
        let mut top = Vec::with_capacity(nx * ny);
        let nodes: Vec<[f64; 2]> =
            (0..ny).flat_map(|j| (0..nx).map(move |i| [x0 + i as f64 * dx, y0 + j as f64 * dy])).collect();
        let mut geo = georef.try_to_geographic_many(&nodes)?;
        drop(nodes);
        if let Some(t) = to_source {
            let (mut lons, mut lats): (Vec<f64>, Vec<f64>) = geo.iter().map(|&(la, lo)| (lo, la)).unzip();
            t.transform(&mut lons, &mut lats).map_err(|e| Error::parse(path, e))?;
            geo = lats.into_iter().zip(lons).collect();
        }
        // metres per sample where they are fewest (the block's poleward edge: the most samples
        // per metre), so the reach holds across the whole window; the same test as the native
        // spacing at the centre for whether the grid is coarser than the source
        let (m_lat, m_lon) = metres_per_degree(georef.origin_lat);
        let lat_edges = [self.lat_n - b.r0 as f64 * self.dlat, self.lat_n - (b.r0 + b.ny - 1) as f64 * self.dlat];
        let poleward = lat_edges[0].abs().max(lat_edges[1].abs()).min(89.0);
        let m_lon_min = metres_per_degree(poleward).1;
        let foot =
            footprint_reach(dx, dy, self.dlon * m_lon, self.dlat * m_lat).map(|(hx, hy)| (hx * m_lon / m_lon_min, hy));
        for j in 0..ny {
            for i in 0..nx {
                let (lat, lon) = geo[j * nx + i];
                let fc = ((lon - self.lon_w) / self.dlon - b.c0 as f64).clamp(0.0, (b.nx - 1) as f64);
                let fr = ((self.lat_n - lat) / self.dlat - b.r0 as f64).clamp(0.0, (b.ny - 1) as f64);
                // (block rows run from the north: the reach is the same either way)
                let (v, ok, d, t) = s.at(fc, fr, foot);
                z.push(v);
                measured.push(ok);
                data.push(d);
                top.push(t);
            }
        }
        Ok((z, measured, data, top))
    }
}

impl ProjRaster {
    /// Source spacing in metres, east and north.
    fn spacing_m(&self) -> (f64, f64) {
        (self.de * self.unit_m, self.dn * self.unit_m)
    }

    /// The raster on its own grid (or resampled to `cell_m`), local origin at the south-west
    /// sample; a lat/lon window is cut through the georeference.
    pub fn into_terrain(
        self,
        path: &Path,
        opts: &ReadOptions,
        mut report: ReadReport,
        read: &BlockReader,
    ) -> Result<TerrainData> {
        let u = self.unit_m;
        // South-west sample in CRS units.
        let e0 = self.e_w;
        let n0 = self.n_n - (self.nrows - 1) as f64 * self.dn;
        let vd = opts.vertical_datum.clone().unwrap_or(self.vertical_datum.clone());
        let georef = match &self.crs {
            Some(c) => Some(
                GeoRef::projected(&c.definition, c.epsg, &c.name, e0, n0, vd.clone())
                    .map_err(|e| Error::parse(path, e.to_string()))?,
            ),
            None => None,
        };
        let bx = self.local_box(path, opts, georef.as_ref())?;
        let g = self.node_grid(path, opts, bx, &mut report)?;
        let s = self.read_samples(path, opts, &mut report, read, &g)?;
        let (sdx, sdy) = self.spacing_m();
        let (b, n) = (&s.block, g.nx * g.ny);
        let (mut z, mut measured, mut top) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        let mut data = Vec::with_capacity(n);
        let foot = footprint_reach(g.dx, g.dy, sdx, sdy);
        for j in 0..g.ny {
            for i in 0..g.nx {
                let fx = ((g.x0 + i as f64 * g.dx) / sdx - b.c0 as f64).clamp(0.0, (b.nx - 1) as f64);
                let fy = ((g.y0 + j as f64 * g.dy) / sdy - b.r0 as f64).clamp(0.0, (b.ny - 1) as f64);
                let (v, ok, d, t) = s.at(fx, fy, foot);
                z.push(v);
                measured.push(ok);
                data.push(d);
                top.push(t);
            }
        }
        let grid = finish_grid(path, &g, z, &measured, data, &mut report)?;
        report.xy_unit_m = u;
        report.crs = match &georef {
            Some(g) => g.crs.clone(),
            None => "none: local metres (no georeference)".into(),
        };
        report.vertical_datum = vd.describe();
        Ok(TerrainData { grid, georef, report, measured, dsm: Some(top) })
    }

    /// Window stage: the local box `[x0, y0, x1, y1]` (metres from the south-west sample) to
    /// grid, the whole data or `read.window` cut through the georeference (refused outside it).
    fn local_box(&self, path: &Path, opts: &ReadOptions, georef: Option<&GeoRef>) -> Result<[f64; 4]> {
        let (sdx, sdy) = self.spacing_m();
        let ext = [0.0, 0.0, (self.ncols - 1) as f64 * sdx, (self.nrows - 1) as f64 * sdy];
        let (mut bx0, mut by0, mut bx1, mut by1) = (ext[0], ext[1], ext[2], ext[3]);
        if let Some(w) = &opts.window {
            let Some(g) = georef else {
                return Err(Error::parse(
                    path,
                    "a lat/lon window needs a georeferenced source; this one has no CRS (set read.crs)",
                ));
            };
            let r = g.window_to_local(w)?;
            if r.x_min < ext[0] - 1e-6 || r.y_min < ext[1] - 1e-6 || r.x_max > ext[2] + 1e-6 || r.y_max > ext[3] + 1e-6
            {
                let (la0, lo0) = g.to_geographic(ext[0], ext[1]);
                let (la1, lo1) = g.to_geographic(ext[2], ext[3]);
                return Err(Error::parse(
                    path,
                    format!(
                        "window lat {}..{}, lon {}..{} is not inside the data (about lat {la0:.5}..{la1:.5}, lon {lo0:.5}..{lo1:.5})",
                        w.lat_min, w.lat_max, w.lon_min, w.lon_max
                    ),
                ));
            }
            (bx0, by0, bx1, by1) = (r.x_min, r.y_min, r.x_max, r.y_max);
        }
        Ok([bx0, by0, bx1, by1])
    }

    /// Grid stage: the source nodes in the box, or with `read.cell_m` a fresh grid filling it;
    /// the native spacing goes to the report; refused when degenerate or too large.
    fn node_grid(&self, path: &Path, opts: &ReadOptions, bx: [f64; 4], report: &mut ReadReport) -> Result<NodeGrid> {
        let [bx0, by0, bx1, by1] = bx;
        let (snx, sny) = (self.ncols, self.nrows);
        let (sdx, sdy) = self.spacing_m();
        report.native_spacing_m = [sdx, sdy];
        let (dx, dy) = match opts.cell_m {
            Some(c) => (c, c),
            None => (sdx, sdy),
        };
        // Nodes: on the source grid when not resampling, else a fresh grid in the box.
        let resample = opts.cell_m.is_some();
        let (x0, y0, nx, ny) = if resample {
            let nx = ((bx1 - bx0) / dx + 1e-9).floor() as usize + 1;
            let ny = ((by1 - by0) / dy + 1e-9).floor() as usize + 1;
            (bx0, by0, nx, ny)
        } else {
            let i0 = ((bx0 / sdx) - 1e-9).ceil().max(0.0) as usize;
            let i1 = (((bx1 / sdx) + 1e-9).floor() as usize).min(snx - 1);
            let j0 = ((by0 / sdy) - 1e-9).ceil().max(0.0) as usize;
            let j1 = (((by1 / sdy) + 1e-9).floor() as usize).min(sny - 1);
            (i0 as f64 * sdx, j0 as f64 * sdy, (i1 + 1).saturating_sub(i0), (j1 + 1).saturating_sub(j0))
        };
        if nx < 2 || ny < 2 {
            return Err(Error::parse(path, format!("the window holds a {nx} × {ny} grid; at least 2 × 2 are needed")));
        }
        grid_too_big(path, nx, ny, dx, dy)?;
        Ok(NodeGrid { nx, ny, x0, y0, dx, dy })
    }

    /// Read stage: the source samples under the nodes (south-up block indices, at least 2 × 2),
    /// read by GDAL and stored south row first, voids counted into the report, checked against
    /// the hole policy, then filled.
    fn read_samples(
        &self,
        path: &Path,
        opts: &ReadOptions,
        report: &mut ReadReport,
        read: &BlockReader,
        g: &NodeGrid,
    ) -> Result<Samples> {
        let (snx, sny) = (self.ncols, self.nrows);
        let (sdx, sdy) = self.spacing_m();
        let (x0, y0, nx, ny, dx, dy) = (g.x0, g.y0, g.nx, g.ny, g.dx, g.dy);
        let si0 = (((x0 / sdx) + 1e-9).floor().max(0.0) as usize).min(snx - 2);
        let sj0 = (((y0 / sdy) + 1e-9).floor().max(0.0) as usize).min(sny - 2);
        let si1 = ((((x0 + (nx - 1) as f64 * dx) / sdx - 1e-9).ceil().max(0.0) as usize).min(snx - 1)).max(si0 + 1);
        let sj1 = ((((y0 + (ny - 1) as f64 * dy) / sdy - 1e-9).ceil().max(0.0) as usize).min(sny - 1)).max(sj0 + 1);
        // That block, read by GDAL (north row first), stored south row first.
        let (bw, bh) = (si1 - si0 + 1, sj1 - sj0 + 1);
        let block = read(si0, sny - 1 - sj1, bw, bh)?;
        let mut src = vec![f64::NAN; bw * bh];
        for r in 0..bh {
            let j = bh - 1 - r;
            src[j * bw..(j + 1) * bw].copy_from_slice(&block[r * bw..(r + 1) * bw]);
        }
        drop(block);
        let total = (bw * bh) as u64;
        let voids = src.iter().filter(|v| !v.is_finite()).count() as u64;
        report.points_read = total;
        report.points_kept = total - voids;
        report.voids_in_source = voids;
        report.source_z_range = finite_range(src.iter().copied());
        check_holes(path, voids, total, opts, "samples in the window")?;
        let valid: Vec<bool> = src.iter().map(|v| v.is_finite()).collect();
        fill_holes(&mut src, bw, bh).map_err(|e| Error::parse(path, e.to_string()))?;
        Ok(Samples { block: Block { c0: si0, r0: sj0, nx: bw, ny: bh }, z: src, valid })
    }
}

/// The box, in the target CRS of `t`, of a WGS 84 window's outline (9 points per edge).
fn bbox_through(w: &super::GeoWindow, t: &Transformer) -> std::result::Result<super::GeoWindow, String> {
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for k in 0..=8 {
        let f = k as f64 / 8.0;
        let (lat, lon) = (w.lat_min + f * (w.lat_max - w.lat_min), w.lon_min + f * (w.lon_max - w.lon_min));
        for (x, y) in [(w.lon_min, lat), (w.lon_max, lat), (lon, w.lat_min), (lon, w.lat_max)] {
            xs.push(x);
            ys.push(y);
        }
    }
    t.transform(&mut xs, &mut ys)?;
    let fold = |v: &[f64]| v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let ((x0, x1), (y0, y1)) = (fold(&xs), fold(&ys));
    Ok(super::GeoWindow { lat_min: y0, lat_max: y1, lon_min: x0, lon_max: x1 })
}
