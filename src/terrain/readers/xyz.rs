//! XYZ / CSV point files through polars: comma- or semicolon-separated, or whitespace (spaces,
//! tabs)-separated, with or
//! without a header, `#` comments allowed. Columns: by name when there is a header (x/e/east/
//! easting/lon/longitude, y/n/north/northing/lat/latitude, z/elev/elevation/height/h/alt/
//! altitude), else the first three. Coordinates are geographic when the header says lon/lat or
//! `read.crs` is geographic (projected then to a local transverse Mercator frame about the
//! points' centre), projected when `read.crs` names a projected CRS, else local metres.

use std::path::Path;

use polars::prelude::*;

use super::{ReadOptions, ReadReport, TerrainData, check_holes, fill_holes};
use crate::geo::{CrsKind, GeoRef, VerticalDatum, parse_user_crs};
use crate::terrain::GridCloud;
use crate::{Error, Result};

const X_NAMES: [&str; 7] = ["x", "e", "east", "easting", "lon", "long", "longitude"];
const Y_NAMES: [&str; 6] = ["y", "n", "north", "northing", "lat", "latitude"];
const Z_NAMES: [&str; 7] = ["z", "elev", "elevation", "height", "h", "alt", "altitude"];

/// Reads the file into polars, normalising whitespace-separated text to commas.
fn frame(path: &Path) -> Result<(DataFrame, bool)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let first = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .ok_or_else(|| Error::parse(path, "no data lines"))?;
    // ';' when it splits the line into x, y, z (it is the separator of files with decimal
    // commas), else ',', else whitespace.
    let sep = if first.split(';').count() >= 3 {
        b';'
    } else if first.contains(',') {
        b','
    } else {
        b' '
    };
    let split = |l: &str| -> Vec<String> {
        if sep == b' ' {
            l.split_whitespace().map(str::to_string).collect()
        } else {
            l.split(sep as char).map(|s| s.trim().to_string()).collect()
        }
    };
    // A header has a token that is text; an empty field or NaN in a data row is not one (a
    // headerless file whose first row has a blank z keeps that row as data).
    let has_header = split(first).iter().any(|t| {
        let t = t.trim_matches('"').trim();
        !t.is_empty() && t.parse::<f64>().is_err() && !t.eq_ignore_ascii_case("nan")
    });
    // Whitespace (runs of it) becomes commas; other separators are kept.
    let (bytes, sep) = if sep == b' ' {
        let mut out = String::with_capacity(text.len());
        for l in text.lines() {
            let t = l.trim();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            out.push_str(&split(t).join(","));
            out.push('\n');
        }
        (out.into_bytes(), b',')
    } else {
        (text.into_bytes(), sep)
    };
    let df = CsvReadOptions::default()
        .with_has_header(has_header)
        .with_infer_schema_length(Some(1000))
        .with_parse_options(
            CsvParseOptions::default()
                .with_separator(sep)
                .with_comment_prefix(Some("#"))
                .with_truncate_ragged_lines(false),
        )
        .into_reader_with_file_handle(std::io::Cursor::new(bytes))
        .finish()
        .map_err(|e| Error::parse(path, format!("not a readable XYZ/CSV file: {e}")))?;
    Ok((df, has_header))
}

/// A hint when the file's values look like decimal commas (`637176,34` with `;` separators).
fn decimal_comma_hint(df: &DataFrame) -> &'static str {
    let looks = df.columns().iter().take(3).any(|c| {
        c.as_materialized_series()
            .str()
            .ok()
            .and_then(|s| {
                s.iter().flatten().next().map(|v| v.contains(',') && v.replace(',', ".").parse::<f64>().is_ok())
            })
            .unwrap_or(false)
    });
    if looks { ": the values use a decimal comma (e.g. 637176,34)" } else { "" }
}

fn column(df: &DataFrame, name: &str, path: &Path) -> Result<Vec<Option<f64>>> {
    let c = df.column(name).map_err(|e| Error::parse(path, format!("column {name}: {e}")))?;
    let c = c.cast(&DataType::Float64).map_err(|e| Error::parse(path, format!("column {name} is not numeric: {e}")))?;
    let ca = c.f64().map_err(|e| Error::parse(path, format!("column {name} is not numeric: {e}")))?;
    Ok(ca.iter().collect())
}

/// How the XYZ coordinates are read.
enum XyzCrs {
    Local,
    Geographic { name: String },
    Projected(crate::geo::Crs),
}

/// CRS stage: how the coordinates are read (`read.crs`, else lon/lat header columns, else local).
fn xyz_crs(opts: &ReadOptions, header_geographic: bool, notes: &mut Vec<String>) -> Result<XyzCrs> {
    if header_geographic
        && let Some(s) = &opts.crs
        && let Some(c) = parse_user_crs(s)?
        && c.kind == CrsKind::Projected
    {
        return Err(Error::input(
            "read.crs",
            format!(
                "`{s}` is a projected CRS, but the columns are named longitude and latitude: drop read.crs (they are \
                 read as WGS 84 degrees) or rename the columns if they are eastings and northings"
            ),
        ));
    }
    let crs = match &opts.crs {
        Some(s) => match parse_user_crs(s)? {
            Some(c) => match c.kind {
                CrsKind::Geographic => {
                    if c.epsg != Some(4326) {
                        notes.push(format!(
                            "geographic CRS {} taken as WGS 84 for the points (a datum shift of a metre or two is ignored)",
                            c.describe()
                        ));
                    }
                    XyzCrs::Geographic { name: c.describe() }
                }
                CrsKind::Projected => XyzCrs::Projected(c),
            },
            None => XyzCrs::Local,
        },
        None if header_geographic => XyzCrs::Geographic { name: "WGS 84 longitude/latitude columns".into() },
        None => {
            notes.push("no CRS given (read.crs): coordinates read as local metres, no georeference".into());
            XyzCrs::Local
        }
    };
    Ok(crs)
}

/// Placement stage: the complete rows to local metres (cut to `read.window`), with the
/// georeference and the horizontal unit.
fn to_local(
    path: &Path,
    opts: &ReadOptions,
    crs: XyzCrs,
    raw: Vec<[f64; 3]>,
    vd: &VerticalDatum,
) -> Result<(Vec<[f64; 3]>, Option<GeoRef>, f64)> {
    let placed = match crs {
        XyzCrs::Geographic { name } => {
            // x = lon, y = lat.
            let pts: Vec<[f64; 3]> = raw
                .into_iter()
                .filter(|p| {
                    opts.window.is_none_or(|w| {
                        p[1] >= w.lat_min && p[1] <= w.lat_max && p[0] >= w.lon_min && p[0] <= w.lon_max
                    })
                })
                .collect();
            if pts.is_empty() {
                return Err(Error::parse(
                    path,
                    format!("window {:?} is outside the data: no points in it", opts.window),
                ));
            }
            if let Some(p) = pts.iter().find(|p| p[1].abs() > 90.0 || p[0].abs() > 360.0) {
                let hint = if p[0].abs() <= 90.0 && p[1].abs() <= 360.0 {
                    "the columns look like latitude, longitude: x, y are read as longitude, latitude, so swap them \
                     or name them lat and lon in a header"
                } else {
                    "is the CRS right?"
                };
                return Err(Error::parse(
                    path,
                    format!(
                        "geographic coordinates out of range: longitude {} and latitude {} (must be within ±360 and \
                         ±90); {hint}",
                        p[0], p[1]
                    ),
                ));
            }
            let (la0, la1, lo0, lo1) = pts
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY), |(a, b, c, d), p| {
                    (a.min(p[1]), b.max(p[1]), c.min(p[0]), d.max(p[0]))
                });
            let mut g = GeoRef::local_tm(0.5 * (la0 + la1), 0.5 * (lo0 + lo1), vd.clone())?;
            g.crs = format!("{}; source {name}", g.crs);
            let mut local = Vec::with_capacity(pts.len());
            for p in &pts {
                let (x, y) = g.try_to_local(p[1], p[0])?;
                local.push([x, y, p[2]]);
            }
            (local, Some(g), 1.0)
        }
        XyzCrs::Projected(c) => {
            let u = opts.xy_unit_m.unwrap_or(c.unit_m);
            let e0 = raw.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
            let n0 = raw.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
            let g = GeoRef::projected(&c.definition, c.epsg, &c.name, e0, n0, vd.clone())?;
            let mut local: Vec<[f64; 3]> = raw.iter().map(|p| [(p[0] - e0) * u, (p[1] - n0) * u, p[2]]).collect();
            if let Some(w) = &opts.window {
                let r = g.window_to_local(w)?;
                local.retain(|p| p[0] >= r.x_min && p[0] <= r.x_max && p[1] >= r.y_min && p[1] <= r.y_max);
                if local.is_empty() {
                    return Err(Error::parse(path, "window is outside the data: no points in it"));
                }
            }
            (local, Some(g), u)
        }
        XyzCrs::Local => {
            if opts.window.is_some() {
                return Err(Error::parse(path, "a lat/lon window needs a georeferenced source; set read.crs"));
            }
            if opts.crs.is_none() && opts.xy_unit_m.is_none() {
                let range = |k: usize| {
                    raw.iter().fold([f64::INFINITY, f64::NEG_INFINITY], |[a, b], p| [a.min(p[k]), b.max(p[k])])
                };
                let (xr, yr) = (range(0), range(1));
                let spacing = (xr[1] - xr[0]).max(yr[1] - yr[0]) / (raw.len() as f64).sqrt();
                super::refuse_degrees_as_metres(path, spacing, xr, yr)?;
            }
            let u = opts.xy_unit_m.unwrap_or(1.0);
            (raw.into_iter().map(|p| [p[0] * u, p[1] * u, p[2]]).collect(), None, u)
        }
    };
    Ok(placed)
}

/// Reads an XYZ/CSV file of points.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<TerrainData> {
    let (df, has_header) = frame(path)?;
    let names: Vec<String> = df.get_column_names().iter().map(|s| s.to_string()).collect();
    if names.len() < 3 {
        return Err(Error::parse(path, format!("{} columns; x, y and z are needed", names.len())));
    }
    let pick = |cands: &[&str], fallback: usize| -> String {
        if has_header && let Some(n) = names.iter().find(|n| cands.contains(&n.trim().to_ascii_lowercase().as_str())) {
            return n.clone();
        }
        names[fallback].clone()
    };
    let (xn, yn, zn) = (pick(&X_NAMES, 0), pick(&Y_NAMES, 1), pick(&Z_NAMES, 2));
    let lower = |s: &str| s.trim().to_ascii_lowercase();
    let header_geographic = has_header && lower(&xn).starts_with("lon") && lower(&yn).starts_with("lat");
    let (xs, ys, zs) = (column(&df, &xn, path)?, column(&df, &yn, path)?, column(&df, &zn, path)?);
    let mut notes = Vec::new();
    let crs = xyz_crs(opts, header_geographic, &mut notes)?;
    // Heights: read.z_unit_m, else a compound CRS's vertical unit, else the horizontal unit of a
    // projected CRS (feet with feet, as LAS/LiDAR convention has it), with a note when not metres.
    let z_u = match (&crs, opts.z_unit_m) {
        (_, Some(u)) => u,
        (XyzCrs::Projected(c), None) => match c.vertical_unit_m {
            Some(u) => u,
            None => {
                let u = opts.xy_unit_m.unwrap_or(c.unit_m);
                if (u - 1.0).abs() > 1e-12 {
                    notes.push(format!(
                        "no vertical unit given: heights taken in the horizontal unit ({u} m), as for LiDAR in feet; \
                         set read.z_unit_m = 1 if they are metres"
                    ));
                }
                u
            }
        },
        _ => 1.0,
    };
    let mut read_n = 0u64;
    let mut raw = Vec::with_capacity(xs.len());
    for ((x, y), z) in xs.iter().zip(&ys).zip(&zs) {
        read_n += 1;
        if let (Some(x), Some(y), Some(z)) = (x, y, z)
            && x.is_finite()
            && y.is_finite()
            && z.is_finite()
            && opts.nodata.is_none_or(|nd| *z != nd)
        {
            raw.push([*x, *y, *z * z_u]);
        }
    }
    let dropped = read_n - raw.len() as u64;
    if raw.is_empty() {
        let decimal_comma = decimal_comma_hint(&df);
        return Err(Error::parse(
            path,
            format!(
                "no complete numeric x, y, z rows among {read_n} (columns {xn}, {yn}, {zn}){decimal_comma}; a row \
                 needs three numbers with '.' as the decimal mark, separated by ',', ';', tabs or spaces"
            ),
        ));
    }
    if dropped > 0 {
        notes.push(format!(
            "{dropped} of {read_n} rows skipped: a blank, non-numeric or non-finite x, y or z{}",
            if opts.nodata.is_some() { ", or z equal to read.nodata" } else { "" }
        ));
    }
    let vd = opts.vertical_datum.clone().unwrap_or(VerticalDatum::Unknown);
    let (local, georef, xy_u) = to_local(path, opts, crs, raw, &vd)?;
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
    // The mean height per bin is the terrain; the highest point of each bin is the surface model
    // that clearance is checked against (a bin of ground and canopy points averages to neither).
    let (grid, measured, top) = bin_points(path, &local, opts.cell_m, opts, &mut report)?;
    report.crs =
        georef.as_ref().map(|g| g.crs.clone()).unwrap_or_else(|| "none: local metres (no georeference)".into());
    report.vertical_datum = vd.describe();
    Ok(TerrainData { grid, georef, report, measured, dsm: Some(top) })
}

/// Bins local-metre points `[x, y, z]` into a grid of `cell`-metre cells (mean height per
/// cell, node at the cell centre), filling empty cells from their neighbours; also returns the
/// highest point of each bin (`NaN` where empty).
///
/// Hand-written: GDAL's `gdal_grid` algorithms (`GDALGridCreate`) are not wrapped by the
/// `gdal` crate, and the per-cell `measured` flags and counts the hole policy needs are ours.
pub(crate) fn bin_points(
    path: &Path,
    pts: &[[f64; 3]],
    cell: Option<f64>,
    opts: &ReadOptions,
    report: &mut ReadReport,
) -> Result<(GridCloud, Vec<bool>, Vec<f64>)> {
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
    let mut top = vec![f64::NAN; nx * ny];
    for p in pts {
        let i = (((p[0] - x_lo) / c).floor() as usize).min(nx - 1);
        let j = (((p[1] - y_lo) / c).floor() as usize).min(ny - 1);
        sum[j * nx + i] += p[2];
        cnt[j * nx + i] += 1;
        let t = &mut top[j * nx + i];
        *t = if t.is_nan() { p[2] } else { t.max(p[2]) };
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
    Ok((grid, measured, top))
}
