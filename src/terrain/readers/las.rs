//! LAS/LAZ point clouds through the `las` crate (LAZ through its `laz` feature). The crate
//! applies each file's scale and offset; this reader applies units, the optional ground-class
//! filter (ASPRS class 2) and a lat/lon window, then bins the points into a metre grid.
//!
//! CRS and units: from the GeoTIFF-key VLRs (ProjectedCSTypeGeoKey → EPSG, ProjLinearUnitsGeoKey,
//! VerticalUnitsGeoKey) or a WKT VLR (its PROJCS `AUTHORITY["EPSG", …]` and `UNIT`), else
//! `read.crs` / `read.xy_unit_m`. Heights use VerticalUnitsGeoKey when present; otherwise they
//! are taken in the horizontal unit (the US convention for LiDAR in feet), which the report notes.
//! A file with no CRS at all is read as local coordinates (times `xy_unit_m`, default metres)
//! without a georeference.

use std::path::Path;

use super::geotiff::{GeoKeys, key, linear_unit_m, xy_unit};
use super::raster::bin_points;
use super::{Crs, ReadOptions, ReadReport, TerrainData, crs_from_epsg, parse_user_crs};
use crate::export::geo::GeoRef;
use crate::{Error, Result};

/// ASPRS class code of ground points.
pub const GROUND: u8 = 2;

/// The bracketed body of the first `NAME[` in `wkt`, brackets matched.
fn wkt_section<'a>(wkt: &'a str, name: &str) -> Option<&'a str> {
    let start = wkt.find(&format!("{name}["))?;
    let body = &wkt[start..];
    let mut depth = 0;
    for (i, c) in body.char_indices() {
        match c {
            '[' | '(' => depth += 1,
            ']' | ')' => {
                depth -= 1;
                if depth == 0 {
                    return Some(&body[..=i]);
                }
            }
            _ => {}
        }
    }
    None
}

/// EPSG code and linear unit (metres per unit) of the projected CRS in a WKT 1 string.
pub(crate) fn wkt_projcs(wkt: &str) -> (Option<u32>, Option<f64>, Option<String>) {
    let Some(p) = wkt_section(wkt, "PROJCS").or_else(|| wkt_section(wkt, "PROJCRS")) else {
        return (None, None, None);
    };
    let name = p.split('"').nth(1).map(str::to_string);
    // The last AUTHORITY/ID at the PROJCS's own level is its code: the last one in its body.
    let code = p
        .rmatch_indices("AUTHORITY[\"EPSG\",\"")
        .next()
        .and_then(|(i, m)| p[i + m.len()..].split('"').next())
        .or_else(|| {
            p.rmatch_indices("ID[\"EPSG\",").next().and_then(|(i, m)| p[i + m.len()..].split([']', ',']).next())
        })
        .and_then(|s| s.trim().parse().ok());
    // The projected CRS's own unit: the last UNIT outside its GEOGCS.
    let outer = match wkt_section(p, "GEOGCS").or_else(|| wkt_section(p, "BASEGEOGCRS")) {
        Some(g) => p.replacen(g, "", 1),
        None => p.to_string(),
    };
    let unit = outer
        .rmatch_indices("UNIT[")
        .next()
        .and_then(|(i, _)| outer[i..].split(',').nth(1))
        .and_then(|s| s.trim_end_matches(']').trim().parse::<f64>().ok());
    (code, unit, name)
}

/// Reads a LAS/LAZ file.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<TerrainData> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut reader = las::Reader::new(std::io::BufReader::new(f))
        .map_err(|e| Error::parse(path, format!("not a readable LAS/LAZ file: {e}")))?;
    let header = reader.header().clone();
    let mut notes = Vec::new();
    let keys = match header.get_geotiff_crs() {
        Ok(Some(g)) => {
            let mut k = GeoKeys::default();
            for e in &g.entries {
                match &e.data {
                    las::crs::GeoTiffData::U16(v) => k.shorts.push((e.id, *v)),
                    las::crs::GeoTiffData::Doubles(v) if !v.is_empty() => k.doubles.push((e.id, v[0])),
                    _ => {}
                }
            }
            k
        }
        Ok(None) => GeoKeys::default(),
        Err(e) => return Err(Error::parse(path, format!("unreadable GeoTIFF CRS VLR: {e}"))),
    };
    let wkt = header.get_wkt_crs_bytes().map(|b| String::from_utf8_lossy(b).trim_end_matches('\0').to_string());
    // CRS: user > GeoKeys > WKT > none.
    let mut wkt_unit = None;
    let crs = match keys.crs(path, opts)? {
        Some(c) => c,
        None => match &wkt {
            Some(w) => {
                let (code, unit, name) = wkt_projcs(w);
                wkt_unit = unit;
                match code {
                    Some(c) => crs_from_epsg(c, path)?,
                    None => {
                        return Err(Error::parse(
                            path,
                            format!(
                                "unknown CRS: the WKT VLR names no EPSG code ({}); give read.crs",
                                name.unwrap_or_else(|| w.chars().take(60).collect())
                            ),
                        ));
                    }
                }
            }
            None => {
                notes.push("no CRS in the file: coordinates read as local metres, no georeference".into());
                match &opts.crs {
                    Some(s) => parse_user_crs(s, path)?,
                    None => Crs::Local,
                }
            }
        },
    };
    if matches!(crs, Crs::Geographic { .. }) {
        return Err(Error::parse(
            path,
            "point clouds in geographic degrees are not supported; reproject to a projected CRS",
        ));
    }
    let xy_u = match (opts.xy_unit_m, wkt_unit) {
        (None, Some(u)) if keys.is_empty() => u,
        _ => xy_unit(&keys, &crs, opts, &mut notes),
    };
    let z_u = match (opts.z_unit_m, keys.get(key::VERTICAL_UNITS).and_then(linear_unit_m)) {
        (Some(u), _) => u,
        (None, Some(u)) => u,
        (None, None) => {
            if (xy_u - 1.0).abs() > 1e-12 {
                notes.push(format!("no vertical unit in the file: heights taken in the horizontal unit ({xy_u} m)"));
            }
            xy_u
        }
    };
    // The LAZ decoder panics on some corrupt streams: turn that into an error too.
    let data = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| reader.read_all()))
        .map_err(|payload| {
            let why = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "decoder failure".into());
            Error::parse(path, format!("corrupt compressed point data (the LAZ decoder failed: {why})"))
        })?
        .map_err(|e| Error::parse(path, format!("corrupt or truncated point data: {e}")))?;
    let n_header = header.number_of_points();
    if (data.len() as u64) < n_header {
        return Err(Error::parse(path, format!("truncated: header lists {n_header} points, {} read", data.len())));
    }
    let (proj, epsg, name) = match &crs {
        Crs::Projected { proj, epsg, name } => (Some(proj.clone()), *epsg, name.clone()),
        _ => (None, None, String::new()),
    };
    let vd = opts.vertical_datum.clone().unwrap_or_else(|| keys.vertical_datum());
    // Window: a box in CRS units through a provisional georeference at the data's corner.
    let b = header.bounds();
    let window_box = match (&opts.window, &proj) {
        (Some(w), Some(p)) => {
            let g = GeoRef::projected(p, epsg, &name, b.min.x, b.min.y, vd.clone())
                .map_err(|e| Error::parse(path, e.to_string()))?;
            let r = g.window_to_local(w)?;
            let bx = [
                b.min.x + r.x_min / xy_u,
                b.min.y + r.y_min / xy_u,
                b.min.x + r.x_max / xy_u,
                b.min.y + r.y_max / xy_u,
            ];
            if bx[0] > b.max.x || bx[2] < b.min.x || bx[1] > b.max.y || bx[3] < b.min.y {
                let (la0, lo0) = g.to_geographic(0.0, 0.0);
                let (la1, lo1) = g.to_geographic((b.max.x - b.min.x) * xy_u, (b.max.y - b.min.y) * xy_u);
                return Err(Error::parse(
                    path,
                    format!(
                        "window lat {}..{}, lon {}..{} is outside the data (about lat {la0:.5}..{la1:.5}, lon {lo0:.5}..{lo1:.5})",
                        w.lat_min, w.lat_max, w.lon_min, w.lon_max
                    ),
                ));
            }
            Some(bx)
        }
        (Some(_), None) => {
            return Err(Error::parse(
                path,
                "a lat/lon window needs a georeferenced source; this one has no CRS (set read.crs)",
            ));
        }
        _ => None,
    };
    let mut kept = Vec::with_capacity(data.len());
    let mut read_n = 0u64;
    for (((x, y), z), c) in data.x().zip(data.y()).zip(data.z()).zip(data.classification()) {
        read_n += 1;
        if opts.ground_only && c != GROUND {
            continue;
        }
        if let Some(bx) = window_box
            && (x < bx[0] || x > bx[2] || y < bx[1] || y > bx[3])
        {
            continue;
        }
        if x.is_finite() && y.is_finite() && z.is_finite() {
            kept.push([x, y, z]);
        }
    }
    if kept.is_empty() {
        return Err(Error::parse(
            path,
            format!("no points kept of {read_n} (ground_only = {}, window = {:?})", opts.ground_only, opts.window),
        ));
    }
    let e0 = kept.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
    let n0 = kept.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    let local: Vec<[f64; 3]> = kept.iter().map(|p| [(p[0] - e0) * xy_u, (p[1] - n0) * xy_u, p[2] * z_u]).collect();
    let (lo, hi) = local.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[2]), b.max(p[2])));
    let mut report = ReadReport {
        points_read: read_n,
        points_kept: local.len() as u64,
        xy_unit_m: xy_u,
        z_unit_m: z_u,
        source_z_range: [lo, hi],
        notes,
        ..Default::default()
    };
    let (grid, measured) = bin_points(path, &local, opts.cell_m, opts, &mut report)?;
    let georef = match proj {
        Some(p) => Some(
            GeoRef::projected(&p, epsg, &name, e0, n0, vd.clone()).map_err(|e| Error::parse(path, e.to_string()))?,
        ),
        None => None,
    };
    report.crs =
        georef.as_ref().map(|g| g.crs.clone()).unwrap_or_else(|| "none: local metres (no georeference)".into());
    report.vertical_datum = vd.describe();
    Ok(TerrainData { grid, georef, report, measured })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wkt_code_and_unit() {
        let wkt = r#"PROJCS["NAD83 / Oregon GIC Lambert (ft)",GEOGCS["NAD83",DATUM["North_American_Datum_1983",SPHEROID["GRS 1980",6378137,298.257222101,AUTHORITY["EPSG","7019"]],AUTHORITY["EPSG","6269"]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433,AUTHORITY["EPSG","9122"]],AUTHORITY["EPSG","4269"]],PROJECTION["Lambert_Conformal_Conic_2SP"],UNIT["foot",0.3048,AUTHORITY["EPSG","9002"]],AXIS["X",EAST],AUTHORITY["EPSG","2992"]]"#;
        let (code, unit, name) = wkt_projcs(wkt);
        assert_eq!(code, Some(2992));
        assert_eq!(unit, Some(0.3048));
        assert!(name.unwrap().contains("Oregon"));
        let compd =
            format!("COMPD_CS[\"x\",{wkt},VERT_CS[\"NAVD88\",AUTHORITY[\"EPSG\",\"5703\"]],AUTHORITY[\"EPSG\",\"1\"]]");
        assert_eq!(wkt_projcs(&compd).0, Some(2992));
        assert_eq!(wkt_projcs("GEOGCS[\"WGS 84\"]"), (None, None, None));
    }
}
