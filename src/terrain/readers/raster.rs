//! The shared back ends: a geographic raster resampled onto a local metre grid, a projected
//! raster on its own grid, and scattered points binned into a grid.

use std::path::Path;

use super::{ReadOptions, ReadReport, TerrainData, check_holes, fill_holes};
use crate::export::geo::{GeoRef, VerticalDatum};
use crate::terrain::GridCloud;
use crate::{Error, Result};

/// A raster regular in degrees. Sample `(c, r)` (column east, row south) sits at longitude
/// `lon_w + c·dlon`, latitude `lat_n − r·dlat`; `NaN` marks a void.
pub(crate) struct GeoRaster {
    pub ncols: usize,
    pub nrows: usize,
    pub lon_w: f64,
    pub lat_n: f64,
    pub dlon: f64,
    pub dlat: f64,
    /// Heights in metres, row-major from the north edge.
    pub z: Vec<f64>,
    pub crs: String,
    pub vertical_datum: VerticalDatum,
}

/// A raster regular in a projected (or local) CRS. Sample `(c, r)` sits at
/// `(e_w + c·de, n_n − r·dn)` in CRS units; `NaN` marks a void.
pub(crate) struct ProjRaster {
    pub ncols: usize,
    pub nrows: usize,
    pub e_w: f64,
    pub n_n: f64,
    pub de: f64,
    pub dn: f64,
    /// Heights in metres, row-major from the north edge.
    pub z: Vec<f64>,
    /// Metres per CRS unit.
    pub unit_m: f64,
    /// `None`: plain local coordinates without a georeference.
    pub proj: Option<(String, Option<u32>, String)>,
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

impl GeoRaster {
    fn lat_s(&self) -> f64 {
        self.lat_n - (self.nrows - 1) as f64 * self.dlat
    }
    fn lon_e(&self) -> f64 {
        self.lon_w + (self.ncols - 1) as f64 * self.dlon
    }

    /// Cuts the window, fills voids, and resamples bilinearly onto a local transverse Mercator
    /// metre grid centred on the window.
    pub fn into_terrain(self, path: &Path, opts: &ReadOptions, mut report: ReadReport) -> Result<TerrainData> {
        let (lat_s, lon_e) = (self.lat_s(), self.lon_e());
        let data_box = format!("lat {:.5}..{:.5}, lon {:.5}..{:.5}", lat_s, self.lat_n, self.lon_w, lon_e);
        let w = match opts.window {
            Some(w) => w,
            None => super::GeoWindow { lat_min: lat_s, lat_max: self.lat_n, lon_min: self.lon_w, lon_max: lon_e },
        };
        let tol_lat = 1e-9 + 1e-6 * self.dlat;
        let tol_lon = 1e-9 + 1e-6 * self.dlon;
        if w.lat_min < lat_s - tol_lat
            || w.lat_max > self.lat_n + tol_lat
            || w.lon_min < self.lon_w - tol_lon
            || w.lon_max > lon_e + tol_lon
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
        let c0 = (((w.lon_min - self.lon_w) / self.dlon) + 1e-9).floor().max(0.0) as usize;
        let c1 = ((((w.lon_max - self.lon_w) / self.dlon) - 1e-9).ceil() as usize).min(self.ncols - 1);
        let r0 = (((self.lat_n - w.lat_max) / self.dlat) + 1e-9).floor().max(0.0) as usize;
        let r1 = ((((self.lat_n - w.lat_min) / self.dlat) - 1e-9).ceil() as usize).min(self.nrows - 1);
        if c1 < c0 + 1 || r1 < r0 + 1 {
            return Err(Error::parse(path, "window is narrower than two samples"));
        }
        let (sub_nx, sub_ny) = (c1 - c0 + 1, r1 - r0 + 1);
        // Sub-raster, stored north row first like the source.
        let mut sub = Vec::with_capacity(sub_nx * sub_ny);
        for r in r0..=r1 {
            sub.extend_from_slice(&self.z[r * self.ncols + c0..=r * self.ncols + c1]);
        }
        let voids = sub.iter().filter(|v| !v.is_finite()).count() as u64;
        report.points_read = sub.len() as u64;
        report.points_kept = sub.len() as u64 - voids;
        report.voids_in_source = voids;
        check_holes(path, voids, sub.len() as u64, opts, "samples in the window")?;
        let valid: Vec<bool> = sub.iter().map(|v| v.is_finite()).collect();
        // Source range inside the window proper.
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for jr in 0..sub_ny {
            let lat = self.lat_n - (r0 + jr) as f64 * self.dlat;
            if lat < w.lat_min - tol_lat || lat > w.lat_max + tol_lat {
                continue;
            }
            for ic in 0..sub_nx {
                let lon = self.lon_w + (c0 + ic) as f64 * self.dlon;
                if lon < w.lon_min - tol_lon || lon > w.lon_max + tol_lon {
                    continue;
                }
                let v = sub[jr * sub_nx + ic];
                if v.is_finite() {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
        }
        report.source_z_range = [lo, hi];
        fill_holes(&mut sub, sub_nx, sub_ny).map_err(|e| Error::parse(path, e.to_string()))?;

        let (lat_c, lon_c) = w.centre();
        let vd = opts.vertical_datum.clone().unwrap_or(self.vertical_datum.clone());
        let mut georef = GeoRef::local_tm(lat_c, lon_c, vd.clone()).map_err(|e| Error::parse(path, e.to_string()))?;
        georef.crs = format!("{}; source {}", georef.crs, self.crs);
        // The largest local rectangle inside the window's projected outline.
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
        let (m_lat, m_lon) = metres_per_degree(lat_c);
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
        let x0 = x_min + 0.5 * ((x_max - x_min) - (nx - 1) as f64 * dx);
        let y0 = y_min + 0.5 * ((y_max - y_min) - (ny - 1) as f64 * dy);
        let mut z = Vec::with_capacity(nx * ny);
        let mut measured = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let (lat, lon) = georef.try_to_geographic(x0 + i as f64 * dx, y0 + j as f64 * dy)?;
                let fc = ((lon - self.lon_w) / self.dlon - c0 as f64).clamp(0.0, (sub_nx - 1) as f64);
                let fr = ((self.lat_n - lat) / self.dlat - r0 as f64).clamp(0.0, (sub_ny - 1) as f64);
                let (ic, jr) = ((fc.floor() as usize).min(sub_nx - 2), (fr.floor() as usize).min(sub_ny - 2));
                let (tc, tr) = (fc - ic as f64, fr - jr as f64);
                let k = jr * sub_nx + ic;
                let corners = [
                    (k, (1.0 - tc) * (1.0 - tr)),
                    (k + 1, tc * (1.0 - tr)),
                    (k + sub_nx, (1.0 - tc) * tr),
                    (k + sub_nx + 1, tc * tr),
                ];
                let v: f64 = corners.iter().map(|&(q, wt)| wt * sub[q]).sum();
                let ok = corners.iter().all(|&(q, wt)| wt < 1e-12 || valid[q]);
                z.push(v);
                measured.push(ok);
            }
        }
        let filled = measured.iter().filter(|m| !**m).count();
        let mut grid = GridCloud::new(nx, ny, x0, y0, dx, dy, z).map_err(|e| Error::parse(path, e.to_string()))?;
        grid.filled = filled;
        report.holes_filled = filled as u64;
        report.crs = georef.crs.clone();
        report.vertical_datum = vd.describe();
        Ok(TerrainData { grid, georef: Some(georef), report, measured, dsm: None })
    }
}

impl ProjRaster {
    /// The raster on its own grid (or resampled to `cell_m`), local origin at the south-west
    /// sample; a lat/lon window is cut through the georeference.
    pub fn into_terrain(self, path: &Path, opts: &ReadOptions, mut report: ReadReport) -> Result<TerrainData> {
        let u = self.unit_m;
        // South-west sample in CRS units.
        let e0 = self.e_w;
        let n0 = self.n_n - (self.nrows - 1) as f64 * self.dn;
        let vd = opts.vertical_datum.clone().unwrap_or(self.vertical_datum.clone());
        let georef = match &self.proj {
            Some((proj, epsg, name)) => Some(
                GeoRef::projected(proj, *epsg, name, e0, n0, vd.clone())
                    .map_err(|e| Error::parse(path, e.to_string()))?,
            ),
            None => None,
        };
        // Source grid in local metres, rows south → north.
        let (snx, sny) = (self.ncols, self.nrows);
        let (sdx, sdy) = (self.de * u, self.dn * u);
        let mut src = vec![f64::NAN; snx * sny];
        for r in 0..sny {
            let j = sny - 1 - r;
            src[j * snx..(j + 1) * snx].copy_from_slice(&self.z[r * snx..(r + 1) * snx]);
        }
        let ext = [0.0, 0.0, (snx - 1) as f64 * sdx, (sny - 1) as f64 * sdy];
        let (mut bx0, mut by0, mut bx1, mut by1) = (ext[0], ext[1], ext[2], ext[3]);
        if let Some(w) = &opts.window {
            let Some(g) = &georef else {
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
        // Voids among the source samples used.
        let si0 = ((x0 / sdx) + 1e-9).floor() as usize;
        let sj0 = ((y0 / sdy) + 1e-9).floor() as usize;
        let si1 = (((x0 + (nx - 1) as f64 * dx) / sdx - 1e-9).ceil() as usize).min(snx - 1);
        let sj1 = (((y0 + (ny - 1) as f64 * dy) / sdy - 1e-9).ceil() as usize).min(sny - 1);
        let mut voids = 0u64;
        let mut total = 0u64;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for j in sj0..=sj1 {
            for i in si0..=si1 {
                total += 1;
                let v = src[j * snx + i];
                if v.is_finite() {
                    lo = lo.min(v);
                    hi = hi.max(v);
                } else {
                    voids += 1;
                }
            }
        }
        report.points_read = total;
        report.points_kept = total - voids;
        report.voids_in_source = voids;
        report.source_z_range = [lo, hi];
        check_holes(path, voids, total, opts, "samples in the window")?;
        let valid: Vec<bool> = src.iter().map(|v| v.is_finite()).collect();
        fill_holes(&mut src, snx, sny).map_err(|e| Error::parse(path, e.to_string()))?;
        let mut z = Vec::with_capacity(nx * ny);
        let mut measured = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let fx = ((x0 + i as f64 * dx) / sdx).clamp(0.0, (snx - 1) as f64);
                let fy = ((y0 + j as f64 * dy) / sdy).clamp(0.0, (sny - 1) as f64);
                let (ic, jc) = ((fx.floor() as usize).min(snx - 2), (fy.floor() as usize).min(sny - 2));
                let (tx, ty) = (fx - ic as f64, fy - jc as f64);
                let k = jc * snx + ic;
                let corners = [
                    (k, (1.0 - tx) * (1.0 - ty)),
                    (k + 1, tx * (1.0 - ty)),
                    (k + snx, (1.0 - tx) * ty),
                    (k + snx + 1, tx * ty),
                ];
                z.push(corners.iter().map(|&(q, wt)| wt * src[q]).sum());
                measured.push(corners.iter().all(|&(q, wt)| wt < 1e-12 || valid[q]));
            }
        }
        let filled = measured.iter().filter(|m| !**m).count();
        let mut grid = GridCloud::new(nx, ny, x0, y0, dx, dy, z).map_err(|e| Error::parse(path, e.to_string()))?;
        grid.filled = filled;
        report.holes_filled = filled as u64;
        report.xy_unit_m = u;
        report.crs = match &georef {
            Some(g) => g.crs.clone(),
            None => "none: local metres (no georeference)".into(),
        };
        report.vertical_datum = vd.describe();
        Ok(TerrainData { grid, georef, report, measured, dsm: None })
    }
}

/// Bins local-metre points `[x, y, z]` into a grid of `cell`-metre cells (mean height per
/// cell, node at the cell centre), filling empty cells from their neighbours.
pub(crate) fn bin_points(
    path: &Path,
    pts: &[[f64; 3]],
    cell: Option<f64>,
    opts: &ReadOptions,
    report: &mut ReadReport,
) -> Result<(GridCloud, Vec<bool>)> {
    if pts.len() < 4 {
        return Err(Error::parse(path, format!("{} points kept; at least 4 are needed for a grid", pts.len())));
    }
    let (mut x_lo, mut y_lo, mut x_hi, mut y_hi) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in pts {
        x_lo = x_lo.min(p[0]);
        y_lo = y_lo.min(p[1]);
        x_hi = x_hi.max(p[0]);
        y_hi = y_hi.max(p[1]);
    }
    let area = (x_hi - x_lo) * (y_hi - y_lo);
    if !(area > 0.0 && area.is_finite()) {
        return Err(Error::parse(path, "the points are collinear or not finite: no area to grid"));
    }
    let spacing = (area / pts.len() as f64).sqrt();
    report.native_spacing_m = [spacing, spacing];
    let c = match cell {
        Some(c) => c,
        None => {
            let c = 2.0 * spacing;
            report
                .notes
                .push(format!("cell_m not given: binned at {c:.2} m, twice the mean point spacing {spacing:.2} m"));
            c
        }
    };
    let nx = (((x_hi - x_lo) / c) - 1e-9).ceil().max(1.0) as usize;
    let ny = (((y_hi - y_lo) / c) - 1e-9).ceil().max(1.0) as usize;
    if nx < 2 || ny < 2 {
        return Err(Error::parse(path, format!("cell_m {c} m gives a {nx} × {ny} grid; make it smaller")));
    }
    if nx.saturating_mul(ny) > 50_000_000 {
        return Err(Error::parse(path, format!("cell_m {c} m gives a {nx} × {ny} grid; make it larger")));
    }
    let mut sum = vec![0.0; nx * ny];
    let mut cnt = vec![0u32; nx * ny];
    for p in pts {
        let i = (((p[0] - x_lo) / c).floor() as usize).min(nx - 1);
        let j = (((p[1] - y_lo) / c).floor() as usize).min(ny - 1);
        sum[j * nx + i] += p[2];
        cnt[j * nx + i] += 1;
    }
    let mut z: Vec<f64> = sum.iter().zip(&cnt).map(|(s, &n)| if n > 0 { s / n as f64 } else { f64::NAN }).collect();
    let measured: Vec<bool> = cnt.iter().map(|&n| n > 0).collect();
    let holes = measured.iter().filter(|m| !**m).count() as u64;
    check_holes(path, holes, (nx * ny) as u64, opts, "bins")?;
    fill_holes(&mut z, nx, ny).map_err(|e| Error::parse(path, e.to_string()))?;
    report.holes_filled = holes;
    let mut grid = GridCloud::new(nx, ny, x_lo + 0.5 * c, y_lo + 0.5 * c, c, c, z)
        .map_err(|e| Error::parse(path, e.to_string()))?;
    grid.filled = holes as usize;
    Ok((grid, measured))
}
