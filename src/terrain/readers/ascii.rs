//! ESRI ASCII grids (`.asc`): a header (`ncols`, `nrows`, `xllcorner`|`xllcenter`,
//! `yllcorner`|`yllcenter`, `cellsize` or `dx`/`dy`, optional `nodata_value`) then `nrows` rows
//! of `ncols` heights from the north edge. CRS: `read.crs`, else a `.prj` sidecar whose WKT
//! names an EPSG code, else local metres without a georeference.

use std::path::Path;

use super::{Crs, GeoRaster, ProjRaster, ReadOptions, ReadReport, TerrainData, crs_from_epsg, parse_user_crs};
use crate::export::geo::{VerticalDatum, proj_unit_m};
use crate::{Error, Result};

/// Reads an ESRI ASCII grid.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<TerrainData> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut tokens = text.split_whitespace().peekable();
    let (mut ncols, mut nrows, mut xll, mut yll, mut centre, mut dx, mut dy, mut nodata) =
        (None, None, None, None, false, None, None, None);
    while let Some(&t) = tokens.peek() {
        if t.parse::<f64>().is_ok() {
            break;
        }
        let k = t.to_ascii_lowercase();
        tokens.next();
        let v = tokens.next().ok_or_else(|| Error::parse(path, format!("header key {k} has no value")))?;
        let num: f64 = v.parse().map_err(|_| Error::parse(path, format!("header {k} = `{v}` is not a number")))?;
        match k.as_str() {
            "ncols" => ncols = Some(num as usize),
            "nrows" => nrows = Some(num as usize),
            "xllcorner" => xll = Some(num),
            "yllcorner" => yll = Some(num),
            "xllcenter" => {
                xll = Some(num);
                centre = true
            }
            "yllcenter" => {
                yll = Some(num);
                centre = true
            }
            "cellsize" => {
                dx = Some(num);
                dy = Some(num)
            }
            "dx" => dx = Some(num),
            "dy" => dy = Some(num),
            "nodata_value" => nodata = Some(num),
            _ => return Err(Error::parse(path, format!("unknown header key `{t}` (not an ESRI ASCII grid?)"))),
        }
    }
    let (Some(nc), Some(nr), Some(xll), Some(yll), Some(dx), Some(dy)) = (ncols, nrows, xll, yll, dx, dy) else {
        return Err(Error::parse(
            path,
            "header needs ncols, nrows, xllcorner/xllcenter, yllcorner/yllcenter and cellsize",
        ));
    };
    if nc < 2 || nr < 2 || !(dx > 0.0 && dy > 0.0) {
        return Err(Error::parse(
            path,
            format!("{nc} × {nr} cells of {dx} × {dy}: at least 2 × 2 positive cells needed"),
        ));
    }
    let mut z = Vec::with_capacity(nc * nr);
    for t in tokens {
        let v: f64 = t.parse().map_err(|_| Error::parse(path, format!("value `{t}` is not a number")))?;
        z.push(if nodata.is_some_and(|nd| v == nd) || !v.is_finite() { f64::NAN } else { v });
    }
    if z.len() != nc * nr {
        return Err(Error::parse(
            path,
            format!(
                "{} values for {nc} × {nr} cells: {}",
                z.len(),
                if z.len() < nc * nr { "truncated" } else { "too many" }
            ),
        ));
    }
    let z_u = opts.z_unit_m.unwrap_or(1.0);
    z.iter_mut().for_each(|v| *v *= z_u);
    let half = if centre { 0.0 } else { 0.5 };
    let (x_w, y_n) = (xll + half * dx, yll + half * dy + (nr - 1) as f64 * dy);
    let mut notes = Vec::new();
    let crs = match &opts.crs {
        Some(s) => parse_user_crs(s, path)?,
        None => {
            let prj = path.with_extension("prj");
            match std::fs::read_to_string(&prj) {
                Ok(wkt) => {
                    let (code, _, _) = super::las::wkt_projcs(&wkt);
                    let geog = wkt.trim_start().starts_with("GEOGCS");
                    match (code, super::las::wkt_proj_string(&wkt)) {
                        (Some(c), _) => crs_from_epsg(c, path)?,
                        (None, _) if geog => Crs::Geographic { name: "GEOGCS from .prj, taken as WGS 84".into() },
                        (None, Some(proj)) => {
                            Crs::Projected { proj, epsg: None, name: format!("WKT of {}", prj.display()) }
                        }
                        (None, None) => {
                            return Err(Error::parse(
                                path,
                                format!(
                                    "unknown CRS: {} names no EPSG code and no supported projection; give read.crs",
                                    prj.display()
                                ),
                            ));
                        }
                    }
                }
                Err(_) => {
                    notes.push("no CRS (read.crs or .prj): read as local metres, no georeference".into());
                    Crs::Local
                }
            }
        }
    };
    let vd = VerticalDatum::Unknown;
    let report = ReadReport { z_unit_m: z_u, notes, ..Default::default() };
    match crs {
        Crs::Geographic { name } => GeoRaster {
            ncols: nc,
            nrows: nr,
            lon_w: x_w,
            lat_n: y_n,
            dlon: dx,
            dlat: dy,
            z,
            crs: format!("ASCII grid {name}"),
            vertical_datum: vd,
        }
        .into_terrain(path, opts, ReadReport { xy_unit_m: 1.0, ..report }),
        Crs::Projected { proj, epsg, name } => {
            let u = opts.xy_unit_m.unwrap_or_else(|| proj_unit_m(&proj));
            ProjRaster {
                ncols: nc,
                nrows: nr,
                e_w: x_w,
                n_n: y_n,
                de: dx,
                dn: dy,
                z,
                unit_m: u,
                proj: Some((proj, epsg, name)),
                vertical_datum: vd,
            }
            .into_terrain(path, opts, report)
        }
        Crs::Local => {
            let u = opts.xy_unit_m.unwrap_or(1.0);
            ProjRaster {
                ncols: nc,
                nrows: nr,
                e_w: x_w,
                n_n: y_n,
                de: dx,
                dn: dy,
                z,
                unit_m: u,
                proj: None,
                vertical_datum: vd,
            }
            .into_terrain(path, opts, report)
        }
    }
}
