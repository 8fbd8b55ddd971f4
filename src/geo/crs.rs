//! Coordinate reference systems, resolved by GDAL's `OGRSpatialReference` (WKT 1/2, EPSG codes
//! from PROJ's database, PROJ strings, ESRI `.prj` WKT, GeoTIFF keys and LAS VLRs as GDAL reads
//! them), and coordinate transformations through GDAL/PROJ (`OCTTransform`), which apply datum
//! shifts where PROJ has them (NAD83 → WGS 84 and the like; grids from `proj-data`).
//!
//! Nothing is parsed by hand here: a [`Crs`] keeps the horizontal CRS as WKT 2 exported by GDAL,
//! which GDAL reads back exactly, plus the few facts the readers need (kind, EPSG code, name,
//! metres per unit, vertical datum of a compound CRS).

use std::ffi::{CStr, CString};
use std::sync::Once;

use gdal::spatial_ref::{AxisMappingStrategy, CoordTransform, SpatialRef};

use super::georef::VerticalDatum;
use crate::{Error, Result};

/// GDAL settings this crate relies on, applied once before the first GDAL call: GeoTIFF
/// vertical CRS keys are reported as a compound CRS (`GTIFF_REPORT_COMPD_CS`), so the vertical
/// datum of a DEM is not dropped.
pub(crate) fn init_gdal() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Only fails on an interior NUL, which these literals do not have.
        let _ = gdal::config::set_config_option("GTIFF_REPORT_COMPD_CS", "YES");
    });
}

/// A GDAL spatial reference with x = easting/longitude, y = northing/latitude whatever the
/// authority's axis order (EPSG:4326 is latitude first).
pub(crate) fn gis_order(mut srs: SpatialRef) -> SpatialRef {
    srs.set_axis_mapping_strategy(AxisMappingStrategy::TraditionalGisOrder);
    srs
}

/// A spatial reference from a definition GDAL accepts (`EPSG:<n>`, PROJ string, WKT, PROJJSON).
pub(crate) fn srs_from_definition(def: &str) -> std::result::Result<SpatialRef, String> {
    init_gdal();
    SpatialRef::from_definition(def).map(gis_order).map_err(|e| e.to_string())
}

/// WGS 84 longitude/latitude (EPSG:4326, x = longitude).
pub(crate) fn wgs84() -> std::result::Result<SpatialRef, String> {
    init_gdal();
    SpatialRef::from_epsg(4326).map(gis_order).map_err(|e| format!("EPSG:4326 (WGS 84): {e}"))
}

/// The kind of a georeferenced horizontal CRS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CrsKind {
    /// Latitude/longitude in degrees.
    Geographic,
    /// Projected easting/northing in a linear unit.
    Projected,
}

/// A horizontal CRS as GDAL resolved it.
#[derive(Debug, Clone, PartialEq)]
pub struct Crs {
    /// Geographic or projected.
    pub kind: CrsKind,
    /// The horizontal CRS as GDAL reads it back exactly (WKT 2 exported by GDAL, or the user's
    /// `EPSG:<n>`).
    pub definition: String,
    /// EPSG code of the horizontal CRS, when it has one (or GDAL identified one).
    pub epsg: Option<u32>,
    /// The CRS's name, e.g. `WGS 84 / UTM zone 11N`.
    pub name: String,
    /// Metres per linear unit (projected; 0.3048 for feet, 1200/3937 for US survey feet), 1 for
    /// geographic.
    pub unit_m: f64,
    /// The vertical datum a compound CRS (or a geographic 3D CRS) names, if any.
    pub vertical: Option<VerticalDatum>,
    /// Metres per unit of the vertical CRS of a compound CRS, if it names one.
    pub vertical_unit_m: Option<f64>,
}

impl Crs {
    /// Resolves a GDAL spatial reference: `Ok(None)` for a local/engineering CRS (plain
    /// coordinates, no georeference), an error for geocentric or otherwise unusable ones.
    pub fn from_srs(srs: &SpatialRef) -> std::result::Result<Option<Crs>, String> {
        init_gdal();
        if srs.is_local() {
            return Ok(None);
        }
        if srs.is_geocentric() {
            return Err("a geocentric CRS is not a map CRS; reproject the data".into());
        }
        let mut vertical = None;
        let mut vertical_unit_m = None;
        let horiz = srs.clone();
        if srs.is_compound() {
            vertical_unit_m = srs
                .get_attr_value("VERT_CS|UNIT", 1)
                .ok()
                .flatten()
                .and_then(|u| u.trim().parse::<f64>().ok())
                .filter(|u| *u > 0.0 && u.is_finite());
            let code = srs.get_attr_value("VERT_CS|AUTHORITY", 1).ok().flatten();
            let name = srs.get_attr_value("VERT_CS", 0).ok().flatten().unwrap_or_else(|| "vertical CRS".into());
            vertical = Some(match code.as_deref() {
                Some("5773") => VerticalDatum::Egm96,
                Some("5703") => VerticalDatum::Orthometric { name: "NAVD88 (EPSG:5703)".into() },
                Some("5714") => VerticalDatum::Orthometric { name: "mean sea level (EPSG:5714)".into() },
                Some(c) => VerticalDatum::Orthometric { name: format!("{name} (EPSG:{c})") },
                None => VerticalDatum::Orthometric { name },
            });
            // SAFETY: `horiz` owns a valid OGRSpatialReferenceH (a clone); OSRStripVertical
            // edits it in place and leaves it valid.
            let err = unsafe { gdal_sys::OSRStripVertical(horiz.to_c_hsrs()) };
            if err != gdal_sys::OGRErr::OGRERR_NONE {
                return Err("cannot separate the horizontal CRS from the compound CRS".into());
            }
        }
        // A 3D CRS (geographic, or projected on a 3D base: e.g. PROJ's promotion to 3D) gives
        // ellipsoidal heights, in its third axis's unit
        if horiz.axes_count() == 3 && vertical.is_none() && (horiz.is_projected() || horiz.is_geographic()) {
            vertical = Some(VerticalDatum::Ellipsoid);
            vertical_unit_m = wkt2(&horiz).ok().as_deref().and_then(third_axis_unit_m);
        }
        let kind = if horiz.is_projected() {
            CrsKind::Projected
        } else if horiz.is_geographic() {
            let a = horiz.angular_units();
            if (a - 1f64.to_radians()).abs() > 1e-12 {
                return Err(format!(
                    "geographic CRS `{}` is in {} ({a} rad per unit); only degrees are supported",
                    horiz.name().unwrap_or_default(),
                    horiz.angular_units_name().unwrap_or_default()
                ));
            }
            CrsKind::Geographic
        } else {
            return Ok(None);
        };
        let mut epsg = match horiz.auth_name().as_deref() {
            Some(a) if a.eq_ignore_ascii_case("EPSG") => horiz.auth_code().ok().and_then(|c| u32::try_from(c).ok()),
            _ => None,
        };
        if epsg.is_none() {
            epsg = identify_epsg(&horiz);
        }
        let unit_m = match kind {
            CrsKind::Projected => horiz.linear_units(),
            CrsKind::Geographic => 1.0,
        };
        if !(unit_m > 0.0 && unit_m.is_finite()) {
            return Err(format!("the CRS's linear unit is {unit_m} m"));
        }
        Ok(Some(Crs {
            kind,
            definition: wkt2(&horiz)?,
            epsg,
            name: horiz.name().unwrap_or_else(|| "unnamed CRS".into()),
            unit_m,
            vertical,
            vertical_unit_m,
        }))
    }

    /// A one-line description: `EPSG:32611 WGS 84 / UTM zone 11N` or the name.
    pub fn describe(&self) -> String {
        match self.epsg {
            Some(c) => format!("EPSG:{c} {}", self.name),
            None => self.name.clone(),
        }
    }
}

/// The EPSG code PROJ identifies a CRS as with full confidence (`OSRFindMatches`, e.g. an ESRI
/// `.prj` of a UTM zone), if any. Informative only: the CRS itself stays as the file gives it.
fn identify_epsg(srs: &SpatialRef) -> Option<u32> {
    let mut n: std::ffi::c_int = 0;
    let mut conf: *mut std::ffi::c_int = std::ptr::null_mut();
    // SAFETY: a valid SRS handle and out-pointers; the returned array and confidences are freed
    // with OSRFreeSRSArray / CPLFree, the matches are only read before that.
    unsafe {
        let matches = gdal_sys::OSRFindMatches(srs.to_c_hsrs(), std::ptr::null_mut(), &mut n, &mut conf);
        let mut code = None;
        if !matches.is_null() && n > 0 && !conf.is_null() && *conf >= 100 {
            let m = *matches;
            let name = gdal_sys::OSRGetAuthorityName(m, std::ptr::null());
            let c = gdal_sys::OSRGetAuthorityCode(m, std::ptr::null());
            if !name.is_null() && !c.is_null() && CStr::from_ptr(name).to_string_lossy().eq_ignore_ascii_case("EPSG") {
                code = CStr::from_ptr(c).to_string_lossy().parse().ok();
            }
        }
        if !matches.is_null() {
            gdal_sys::OSRFreeSRSArray(matches);
        }
        if !conf.is_null() {
            gdal_sys::VSIFree(conf.cast());
        }
        code
    }
}

/// Metres per unit of the third axis of a WKT 2 CRS (its `LENGTHUNIT`, or the one given for the
/// whole coordinate system after the axes), if one is given and positive. Of a `BOUNDCRS` (a CRS
/// with a datum shift to WGS 84), the source CRS's axis.
fn third_axis_unit_m(wkt: &str) -> Option<f64> {
    let wkt = match (wkt.find("SOURCECRS["), wkt.find("TARGETCRS[")) {
        (Some(a), Some(b)) if a < b => &wkt[a..b],
        _ => wkt,
    };
    let cs = &wkt[wkt.rfind("CS[")?..];
    let mut axes = cs.match_indices("AXIS[").map(|(i, _)| i);
    let third = &cs[axes.nth(2)?..];
    let unit = &third[third.find("LENGTHUNIT[")? + "LENGTHUNIT[".len()..];
    // LENGTHUNIT["name",factor,…]
    let after_name = &unit[unit.find('"')? + 1..];
    let after_name = &after_name[after_name.find('"')? + 1..];
    let factor = after_name.trim_start_matches([',', ' ']);
    let end = factor.find([',', ']']).unwrap_or(factor.len());
    factor[..end].trim().parse::<f64>().ok().filter(|u| *u > 0.0 && u.is_finite())
}

/// The WKT 2 (2018) text of a spatial reference, as GDAL exports it.
fn wkt2(srs: &SpatialRef) -> std::result::Result<String, String> {
    let opt = CString::new("FORMAT=WKT2_2018").map_err(|e| e.to_string())?;
    let mut opts = [opt.as_ptr(), std::ptr::null()];
    let mut out: *mut std::ffi::c_char = std::ptr::null_mut();
    // SAFETY: a valid SRS handle, a NULL-terminated option list that outlives the call, and an
    // out-pointer GDAL fills with a string we free with VSIFree.
    let err = unsafe { gdal_sys::OSRExportToWktEx(srs.to_c_hsrs(), &mut out, opts.as_mut_ptr()) };
    if out.is_null() {
        return Err("GDAL could not export the CRS as WKT".into());
    }
    // SAFETY: `out` is a NUL-terminated string allocated by GDAL.
    let s = unsafe { CStr::from_ptr(out) }.to_string_lossy().into_owned();
    unsafe { gdal_sys::VSIFree(out.cast()) };
    if err != gdal_sys::OGRErr::OGRERR_NONE || s.is_empty() {
        return Err("GDAL could not export the CRS as WKT 2".into());
    }
    Ok(s)
}

/// Prefixes of the CRS definitions accepted from users (so that GDAL never reads a file or a
/// URL named in `read.crs`).
const DEFINITION_PREFIXES: [&str; 14] = [
    "EPSG:",
    "ESRI:",
    "IAU_2015:",
    "+",
    "PROJCS[",
    "GEOGCS[",
    "COMPD_CS[",
    "PROJCRS[",
    "GEOGCRS[",
    "COMPOUNDCRS[",
    "BOUNDCRS[",
    "GEODCRS[",
    "VERT_CS[",
    "{",
];

/// Resolves a user CRS string (`read.crs`): `local` (plain metres, no georeference) gives
/// `None`; `EPSG:<code>`, a PROJ string (`+proj=…`), WKT or PROJJSON go through GDAL's
/// `SetFromUserInput`. Errors name the key and the value.
pub fn parse_user_crs(s: &str) -> Result<Option<Crs>> {
    let t = s.trim();
    if t.eq_ignore_ascii_case("local") {
        return Ok(None);
    }
    let upper = t.to_ascii_uppercase();
    if !DEFINITION_PREFIXES.iter().any(|p| upper.starts_with(p)) {
        return Err(Error::input(
            "read.crs",
            format!("`{s}` is not EPSG:<code>, a PROJ string (+proj=…), WKT or `local`"),
        ));
    }
    let srs = srs_from_definition(t).map_err(|e| {
        Error::input(
            "read.crs",
            format!(
                "unknown CRS `{t}`: GDAL/PROJ cannot resolve it ({e}); give EPSG:<code> from the EPSG \
                 database, a PROJ string (+proj=…), WKT or `local`"
            ),
        )
    })?;
    let mut c = Crs::from_srs(&srs).map_err(|e| Error::input("read.crs", format!("CRS `{t}`: {e}")))?;
    if let Some(c) = c.as_mut()
        && upper.starts_with("EPSG:")
        && c.vertical.is_none()
    {
        // Keep the user's short form: GDAL reads it back to the same CRS.
        c.definition = t.to_string();
    }
    Ok(c)
}

/// Resolves an EPSG code to a definition (`EPSG:<code>`) and the CRS's name, or `None` when
/// PROJ's EPSG database lacks it.
pub fn epsg_definition(code: u32) -> Option<(String, String)> {
    init_gdal();
    let srs = SpatialRef::from_epsg(code).ok()?;
    Some((format!("EPSG:{code}"), srs.name().unwrap_or_default()))
}

/// Metres per linear unit of a CRS definition, as GDAL resolves it; 1 for geographic CRSs and
/// definitions GDAL cannot resolve.
pub fn proj_unit_m(definition: &str) -> f64 {
    match srs_from_definition(definition) {
        Ok(s) if s.is_projected() => s.linear_units(),
        _ => 1.0,
    }
}

/// A coordinate transformation between two CRSs through GDAL/PROJ (x = easting/longitude,
/// y = northing/latitude on both sides). PROJ chooses the operation (datum shifts included).
/// Not `Send`: build one per thread.
pub struct Transformer {
    forward: CoordTransform,
    from: String,
    to: String,
}

impl Transformer {
    /// A transformation from the CRS `from` to the CRS `to` (definitions GDAL accepts).
    pub fn new(from: &str, to: &str) -> std::result::Result<Self, String> {
        let a = srs_from_definition(from)?;
        let b = srs_from_definition(to)?;
        Self::between(&a, &b, from, to)
    }

    /// A transformation from `from` to WGS 84 longitude/latitude.
    pub fn to_wgs84(from: &str) -> std::result::Result<Self, String> {
        let a = srs_from_definition(from)?;
        Self::between(&a, &wgs84()?, from, "EPSG:4326")
    }

    /// A transformation from WGS 84 longitude/latitude to `to`.
    pub fn from_wgs84(to: &str) -> std::result::Result<Self, String> {
        let b = srs_from_definition(to)?;
        Self::between(&wgs84()?, &b, "EPSG:4326", to)
    }

    fn between(a: &SpatialRef, b: &SpatialRef, from: &str, to: &str) -> std::result::Result<Self, String> {
        let forward =
            CoordTransform::new(a, b).map_err(|e| format!("no transformation from the CRS to the other: {e}"))?;
        Ok(Transformer { forward, from: short(from), to: short(to) })
    }

    /// Transforms the points in place; an error (naming the first point) if any has no image.
    pub fn transform(&self, xs: &mut [f64], ys: &mut [f64]) -> std::result::Result<(), String> {
        if xs.len() != ys.len() {
            return Err(format!("{} x but {} y coordinates", xs.len(), ys.len()));
        }
        if xs.is_empty() {
            return Ok(());
        }
        let (x0, y0) = (xs[0], ys[0]);
        self.forward
            .transform_coords(xs, ys, &mut [])
            .map_err(|e| format!("({x0}, {y0}) from {} to {}: {e}", self.from, self.to))?;
        if let Some(k) = (0..xs.len()).find(|&k| !(xs[k].is_finite() && ys[k].is_finite())) {
            return Err(format!("point {k} has no coordinates in {}", self.to));
        }
        Ok(())
    }

    /// Transforms one point.
    pub fn point(&self, x: f64, y: f64) -> std::result::Result<(f64, f64), String> {
        let (mut xs, mut ys) = ([x], [y]);
        self.transform(&mut xs, &mut ys)?;
        Ok((xs[0], ys[0]))
    }
}

/// The first 60 characters of a definition, for messages.
fn short(def: &str) -> String {
    let mut s: String = def.chars().take(60).collect();
    if def.chars().count() > 60 {
        s.push('…');
    }
    s
}
