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

/// The direct children of a WKT node `NAME[...]` (text of each child at depth 1).
fn wkt_children(node: &str) -> Vec<&str> {
    let Some(open) = node.find('[') else { return Vec::new() };
    let mut out = Vec::new();
    let (mut depth, mut start, mut in_str) = (0, open + 1, false);
    for (i, c) in node.char_indices().skip(open) {
        match c {
            '"' => in_str = !in_str,
            '[' | '(' if !in_str => depth += 1,
            ']' | ')' if !in_str => {
                depth -= 1;
                if depth == 0 {
                    out.push(node[start..i].trim());
                    break;
                }
            }
            ',' if !in_str && depth == 1 => {
                out.push(node[start..i].trim());
                start = i + 1;
            }
            _ => {}
        }
    }
    out
}

/// EPSG code, linear unit (metres per unit) and name of the projected CRS in a WKT string
/// (its own `AUTHORITY`/`ID` and `UNIT`, the direct children of PROJCS, not those of its parts).
pub(crate) fn wkt_projcs(wkt: &str) -> (Option<u32>, Option<f64>, Option<String>) {
    let Some(p) = wkt_section(wkt, "PROJCS").or_else(|| wkt_section(wkt, "PROJCRS")) else {
        return (None, None, None);
    };
    let kids = wkt_children(p);
    let name = kids.first().map(|n| n.trim_matches('"').to_string());
    let mut code = None;
    let mut unit = None;
    for k in &kids {
        let args = wkt_children(k);
        if k.starts_with("AUTHORITY[") || k.starts_with("ID[") {
            if args.first().is_some_and(|a| a.trim_matches('"').eq_ignore_ascii_case("EPSG")) {
                code = args.get(1).and_then(|c| c.trim_matches('"').trim().parse().ok());
            }
        } else if k.starts_with("UNIT[") || k.starts_with("LENGTHUNIT[") {
            unit = args.get(1).and_then(|u| u.trim().parse::<f64>().ok());
        }
    }
    (code, unit, name)
}

/// The numeric value of `PARAMETER["name", v]` in a WKT 1 body.
fn wkt_param(p: &str, name: &str) -> Option<f64> {
    let key = format!("PARAMETER[\"{name}\",");
    let i = p.to_ascii_lowercase().find(&key.to_ascii_lowercase())?;
    p[i + key.len()..].split(']').next()?.trim().parse().ok()
}

/// A PROJ.4 string for a WKT 1 PROJCS without an EPSG code: Lambert conformal conic (1SP, 2SP)
/// and transverse Mercator on the SPHEROID it names (no datum shift: taken as WGS 84-compatible).
pub(crate) fn wkt_proj_string(wkt: &str) -> Option<String> {
    let p = wkt_section(wkt, "PROJCS")?;
    let (_, unit, _) = wkt_projcs(wkt);
    let unit = unit.unwrap_or(1.0);
    let units = if (unit - 0.3048).abs() < 1e-9 {
        "ft"
    } else if (unit - 1200.0 / 3937.0).abs() < 1e-9 {
        "us-ft"
    } else if (unit - 1.0).abs() < 1e-12 {
        "m"
    } else {
        return None;
    };
    let sph = wkt_section(p, "SPHEROID")?;
    let mut it = sph.split(',').skip(1);
    let a: f64 = it.next()?.trim().parse().ok()?;
    let rf: f64 = it.next()?.trim_end_matches(']').trim().parse().ok()?;
    let projection = p.split("PROJECTION[\"").nth(1)?.split('"').next()?.to_ascii_lowercase();
    let q = |n: &str| wkt_param(p, n);
    let (fe, fn_) = (q("false_easting").unwrap_or(0.0) * unit, q("false_northing").unwrap_or(0.0) * unit);
    let lat0 = q("latitude_of_origin").unwrap_or(0.0);
    let lon0 = q("central_meridian").or_else(|| q("longitude_of_center"))?;
    let core = match projection.as_str() {
        "lambert_conformal_conic_2sp" | "lambert_conformal_conic" if q("standard_parallel_2").is_some() => format!(
            "+proj=lcc +lat_1={} +lat_2={} +lat_0={lat0} +lon_0={lon0} +x_0={fe} +y_0={fn_}",
            q("standard_parallel_1")?,
            q("standard_parallel_2")?
        ),
        "lambert_conformal_conic_1sp" | "lambert_conformal_conic" => format!(
            "+proj=lcc +lat_1={lat0} +lat_0={lat0} +lon_0={lon0} +k_0={} +x_0={fe} +y_0={fn_}",
            q("scale_factor").unwrap_or(1.0)
        ),
        "transverse_mercator" => {
            format!(
                "+proj=tmerc +lat_0={lat0} +lon_0={lon0} +k_0={} +x_0={fe} +y_0={fn_}",
                q("scale_factor").unwrap_or(1.0)
            )
        }
        _ => return None,
    };
    Some(format!("{core} +a={a} +rf={rf} +towgs84=0,0,0 +units={units} +no_defs"))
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
                match (code, wkt_proj_string(w)) {
                    (Some(c), _) => crs_from_epsg(c, path)?,
                    (None, Some(proj)) => {
                        proj4rs::Proj::from_proj_string(&proj).map_err(|e| {
                            Error::parse(path, format!("CRS `{proj}` from the WKT VLR is not usable: {e}"))
                        })?;
                        Crs::Projected { proj, epsg: None, name: name.unwrap_or_else(|| "WKT CRS".into()) }
                    }
                    (None, None) => {
                        return Err(Error::parse(
                            path,
                            format!(
                                "unknown CRS: the WKT VLR names no EPSG code and no supported projection ({}); give read.crs",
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
    Ok(TerrainData { grid, georef, report, measured, dsm: None })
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

    #[test]
    fn wkt_without_code_gives_the_same_frame_as_the_geokeys() {
        // The WKT VLR of autzen_trim.laz (no EPSG code), and the PROJ string its GeoKeys give.
        let wkt = r#"PROJCS["NAD_1983_HARN_Lambert_Conformal_Conic",GEOGCS["GCS_North_American_1983_HARN",DATUM["NAD83_High_Accuracy_Regional_Network",SPHEROID["GRS_1980",6378137,298.257222101,AUTHORITY["EPSG","7019"]],AUTHORITY["EPSG","6152"]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Lambert_Conformal_Conic_2SP"],PARAMETER["standard_parallel_1",43],PARAMETER["standard_parallel_2",45.5],PARAMETER["latitude_of_origin",41.75],PARAMETER["central_meridian",-120.5],PARAMETER["false_easting",1312335.958005249],PARAMETER["false_northing",0],UNIT["foot",0.3048,AUTHORITY["EPSG","9002"]]]"#;
        assert_eq!(wkt_projcs(wkt).0, None);
        let proj = wkt_proj_string(wkt).unwrap();
        assert!(proj.starts_with("+proj=lcc") && proj.contains("+units=ft"), "{proj}");
        let a =
            GeoRef::projected(&proj, None, "wkt", 636_001.76, 848_935.2, crate::export::geo::VerticalDatum::Unknown)
                .unwrap();
        let keys = "+proj=lcc +lat_1=43 +lat_2=45.5 +lat_0=41.75 +lon_0=-120.5 +x_0=400000 +y_0=0 +ellps=GRS80 +towgs84=0,0,0 +units=ft +no_defs";
        let b =
            GeoRef::projected(keys, None, "keys", 636_001.76, 848_935.2, crate::export::geo::VerticalDatum::Unknown)
                .unwrap();
        assert!((a.origin_lat - b.origin_lat).abs() < 1e-8 && (a.origin_lon - b.origin_lon).abs() < 1e-8);
        // Snyder's inverse (independent): 44.049900° N, 123.073381° W.
        assert!((a.origin_lat - 44.049900).abs() < 1e-6 && (a.origin_lon + 123.073381).abs() < 1e-6);
        assert!(wkt_proj_string(r#"PROJCS["x",GEOGCS["g",SPHEROID["s",6378137,298.3]],PROJECTION["Mollweide"],PARAMETER["central_meridian",0],UNIT["metre",1]]"#).is_none());
    }
}
