//! The georeference of a local frame: how the local east-north metre frame maps to WGS 84
//! latitude/longitude, and which vertical datum the heights are in.
//!
//! Two kinds of local frame:
//! - [`Projection::LocalTransverseMercator`]: a transverse Mercator projection on the WGS 84
//!   ellipsoid whose central meridian and latitude of origin pass through the local origin, scale
//!   factor 1, no false easting/northing. At the origin grid north is true north and the scale is
//!   exactly 1; within 10 km of it the scale error is below 1.3 ppm and the grid convergence
//!   below sin(lat)·Δλ (under 0.1° for 10 km). Used for geographic DEMs (SRTM, geographic
//!   GeoTIFF, lat/lon XYZ), so the grid is in true ground metres.
//! - [`Projection::Projected`]: a projected CRS given by a definition GDAL reads (WKT 2 from the
//!   file, `EPSG:<code>`, a PROJ string), with the local frame `(E − e0, N − n0)·unit_m`: used
//!   for LiDAR and projected rasters, which stay on their own grid. Projected metres are grid
//!   metres, off true ground metres by the projection's scale factor (for Lambert or UTM zones at
//!   most a few parts in 10⁴).
//!
//! Every coordinate goes through GDAL/PROJ ([`super::crs::Transformer`]): PROJ picks the
//! operation from the source datum to WGS 84, with the datum shift where it has one (e.g. NAD83
//! to WGS 84). Transformations are built once per thread and definition and cached, so a
//! `GeoRef` stays plain, serialisable data. Geoid heights come from `egm96` (the EGM96
//! spherical-harmonic model to degree 360, coefficients embedded in the crate, no grid file
//! needed): ellipsoidal height h = orthometric height H + N(lat, lon).

use std::cell::RefCell;
use std::collections::HashMap;
use std::rc::Rc;

use serde::{Deserialize, Serialize};

use super::crs::{Transformer, proj_unit_m};
use crate::{Error, Result};

/// The documented placeholder origin of synthetic terrains: 1° N, 1° E, open sea in the Gulf of
/// Guinea (not 0°/0°, which ground stations read as "no position"). It is not a real site: it
/// only lets a synthetic mission be viewed and checked in ground-station software. Every export
/// of a synthetic mission says so.
pub const SYNTHETIC_ORIGIN: (f64, f64) = (1.0, 1.0);

/// How [`GeoRef::unreferenced_default`] names its placeholder.
pub const UNREFERENCED: &str = "NOT GEOREFERENCED terrain: the file has no CRS";

/// Largest departure of a projected CRS's scale factor from 1 that is read as ground metres
/// (0.5 %: UTM is within 0.1 % in its zone, state plane and national grids within 0.05 %).
pub const MAX_SCALE_ERROR: f64 = 0.005;

/// How local (x, y) metres map onto a map projection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum Projection {
    /// Transverse Mercator on WGS 84 centred on the origin (scale 1): x east, y north, metres.
    LocalTransverseMercator,
    /// A projected CRS: local `(x, y) = ((E − e0)·unit_m, (N − n0)·unit_m)` with `(E, N)` in
    /// the CRS's own units (`unit_m` metres each).
    Projected {
        /// Definition of the CRS as GDAL reads it: WKT 2 (from a file), `EPSG:<code>` or a PROJ
        /// string.
        proj: String,
        /// EPSG code, when the CRS came from one.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        epsg: Option<u32>,
        /// Projected coordinates of the local origin, CRS units.
        e0: f64,
        n0: f64,
        /// Metres per CRS unit (0.3048 for feet, 1200/3937 for US survey feet).
        unit_m: f64,
    },
}

/// What the heights are measured from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum VerticalDatum {
    /// Orthometric heights above the EGM96 geoid (SRTM): ≈ above mean sea level.
    Egm96,
    /// Orthometric heights above another geoid or levelling datum (e.g. NAVD88), taken as
    /// ≈ above mean sea level; treated like EGM96 where an ellipsoidal height is needed (error
    /// of the order of a metre).
    Orthometric { name: String },
    /// Heights above the WGS 84 ellipsoid.
    Ellipsoid,
    /// Not stated by the source; taken as above mean sea level (EGM96).
    Unknown,
}

impl VerticalDatum {
    /// A one-line description for output metadata.
    pub fn describe(&self) -> String {
        match self {
            VerticalDatum::Egm96 => "EGM96 geoid (orthometric, ≈ mean sea level)".into(),
            VerticalDatum::Orthometric { name } => format!("{name} (orthometric, taken as ≈ EGM96 mean sea level)"),
            VerticalDatum::Ellipsoid => "WGS 84 ellipsoid".into(),
            VerticalDatum::Unknown => "not stated by the source; taken as EGM96 mean sea level".into(),
        }
    }
}

/// The georeference of a local ENU frame.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeoRef {
    /// WGS 84 latitude of the local origin (x = y = 0), degrees.
    pub origin_lat: f64,
    /// WGS 84 longitude of the local origin, degrees east.
    pub origin_lon: f64,
    /// How local metres map onto a map projection.
    pub projection: Projection,
    /// Human-readable horizontal CRS, e.g. `local transverse Mercator (WGS 84) at 32.71000° N ...`.
    pub crs: String,
    /// What the local heights are measured from.
    pub vertical_datum: VerticalDatum,
    /// True for [`GeoRef::synthetic_default`]: the location is a placeholder.
    #[serde(default)]
    pub synthetic: bool,
}

/// The two transformations of a local frame (to and from WGS 84).
struct Pair {
    to_wgs84: Transformer,
    from_wgs84: Transformer,
}

thread_local! {
    /// Transformations per CRS definition, built on first use in each thread (GDAL's
    /// transformation objects are not `Send`).
    static TRANSFORMS: RefCell<HashMap<String, Rc<Pair>>> = RefCell::new(HashMap::new());
}

/// The cached transformations of the CRS `def`.
fn transforms(def: &str) -> std::result::Result<Rc<Pair>, String> {
    if let Some(p) = TRANSFORMS.with(|t| t.borrow().get(def).cloned()) {
        return Ok(p);
    }
    let p = Rc::new(Pair { to_wgs84: Transformer::to_wgs84(def)?, from_wgs84: Transformer::from_wgs84(def)? });
    TRANSFORMS.with(|t| {
        let mut t = t.borrow_mut();
        if t.len() >= 64 {
            t.clear();
        }
        t.insert(def.to_string(), p.clone());
    });
    Ok(p)
}

impl GeoRef {
    /// A local transverse Mercator frame with its origin at `(lat, lon)`.
    pub fn local_tm(lat: f64, lon: f64, vertical_datum: VerticalDatum) -> Result<Self> {
        if !(lat.is_finite() && lon.is_finite() && lat.abs() < 89.0 && lon.abs() <= 360.0) {
            return Err(Error::input(
                "georeference",
                format!("origin ({lat}, {lon}) is not a usable latitude/longitude"),
            ));
        }
        let g = GeoRef {
            origin_lat: lat,
            origin_lon: lon,
            projection: Projection::LocalTransverseMercator,
            crs: format!(
                "local transverse Mercator on WGS 84 (EPSG:4326 datum), origin {lat:.6}° N {lon:.6}° E, scale 1, x east y north metres"
            ),
            vertical_datum,
            synthetic: false,
        };
        g.projs()?;
        Ok(g)
    }

    /// A frame on a projected CRS (`proj`: any definition GDAL reads, e.g. WKT 2, `EPSG:<code>`
    /// or a PROJ string) with its origin at projected `(e0, n0)` in CRS units; metres per unit
    /// from GDAL.
    pub fn projected(
        proj: &str,
        epsg: Option<u32>,
        name: &str,
        e0: f64,
        n0: f64,
        vertical_datum: VerticalDatum,
    ) -> Result<Self> {
        let unit_m = proj_unit_m(proj);
        let mut g = GeoRef {
            origin_lat: 0.0,
            origin_lon: 0.0,
            projection: Projection::Projected { proj: proj.to_string(), epsg, e0, n0, unit_m },
            crs: match epsg {
                Some(c) => format!("EPSG:{c} {name}; local x, y = projected minus origin, metres"),
                None if proj.trim_start().starts_with('+') => {
                    format!("{name} ({proj}); local x, y = projected minus origin, metres")
                }
                None => format!("{name}; local x, y = projected minus origin, metres"),
            },
            vertical_datum,
            synthetic: false,
        };
        let (lat, lon) = g.try_to_geographic(0.0, 0.0)?;
        g.origin_lat = lat;
        g.origin_lon = lon;
        // Everything downstream (cells, footprints, clearance radii, route lengths, endurance)
        // takes local metres as ground metres; a CRS whose metres are not (Web Mercator is
        // 1/cos(lat) of them) is refused rather than planned in the wrong scale.
        let k = g.scale_factors(0.0, 0.0)?;
        let worst = if (k[0] - 1.0).abs() > (k[1] - 1.0).abs() { k[0] } else { k[1] };
        if (worst - 1.0).abs() > MAX_SCALE_ERROR {
            return Err(Error::input(
                "terrain CRS",
                format!(
                    "{}: one of its metres is {worst:.4} ground metres' worth at ({lat:.4}°, {lon:.4}°) (scale factors \
                     {:.4} east, {:.4} north), so distances, cells and clearance radii would be off by {:.1} %; \
                     reproject the data to a CRS that keeps scale there (UTM: gdalwarp -t_srs EPSG:326NN, or \
                     EPSG:4326 and let terraplan resample it)",
                    g.crs,
                    k[0],
                    k[1],
                    100.0 * (worst - 1.0).abs()
                ),
            ));
        }
        Ok(g)
    }

    /// Projected units (local metres) per ground metre at local `(x, y)`, east and north: 100 m
    /// steps each way measured on the ellipsoid (geodesic distance). 1 for the local transverse
    /// Mercator frame at its origin, 0.9996–1.001 for UTM, 1/cos(lat) for Web Mercator.
    pub fn scale_factors(&self, x: f64, y: f64) -> Result<[f64; 2]> {
        let (la0, lo0) = self.try_to_geographic(x - 50.0, y)?;
        let (la1, lo1) = self.try_to_geographic(x + 50.0, y)?;
        let (la2, lo2) = self.try_to_geographic(x, y - 50.0)?;
        let (la3, lo3) = self.try_to_geographic(x, y + 50.0)?;
        Ok([100.0 / geodesic_distance_m(la0, lo0, la1, lo1), 100.0 / geodesic_distance_m(la2, lo2, la3, lo3)])
    }

    /// The georeference of synthetic terrains: a local transverse Mercator frame at the
    /// placeholder [`SYNTHETIC_ORIGIN`] (1° N, 1° E), heights taken as EGM96 metres. Exports
    /// mark the location as synthetic.
    pub fn synthetic_default() -> Self {
        let (lat, lon) = SYNTHETIC_ORIGIN;
        let mut g = GeoRef::local_tm(lat, lon, VerticalDatum::Egm96).expect("the synthetic origin is valid");
        g.synthetic = true;
        g.crs = format!("{} [SYNTHETIC terrain: placeholder location, not a real site]", g.crs);
        g
    }

    /// The same placeholder frame for a terrain file that has no CRS (local metres, no
    /// georeference): its exports are marked as not georeferenced, not as synthetic.
    pub fn unreferenced_default() -> Self {
        let mut g = GeoRef::synthetic_default();
        g.crs = g.crs.replace(
            "[SYNTHETIC terrain: placeholder location, not a real site]",
            &format!("[{UNREFERENCED}: placeholder location, not the real site]"),
        );
        g
    }

    /// The definition of the local frame's CRS, as GDAL reads it.
    pub fn definition(&self) -> String {
        match &self.projection {
            Projection::LocalTransverseMercator => format!(
                "+proj=tmerc +lat_0={} +lon_0={} +k=1 +x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs +type=crs",
                self.origin_lat, self.origin_lon
            ),
            Projection::Projected { proj, .. } => proj.clone(),
        }
    }

    fn projs(&self) -> Result<Rc<Pair>> {
        transforms(&self.definition()).map_err(|m| Error::input("georeference", m))
    }

    /// Local (x, y) metres → WGS 84 (lat, lon) degrees, or an error naming the point.
    pub fn try_to_geographic(&self, x: f64, y: f64) -> Result<(f64, f64)> {
        let mut v = self.try_to_geographic_many(&[[x, y]])?;
        Ok(v.pop().unwrap_or((f64::NAN, f64::NAN)))
    }

    /// Local points → WGS 84 (lat, lon) degrees in one GDAL call, or an error naming a point.
    pub fn try_to_geographic_many(&self, xy: &[[f64; 2]]) -> Result<Vec<(f64, f64)>> {
        let p = self.projs()?;
        let (mut es, mut ns): (Vec<f64>, Vec<f64>) = xy
            .iter()
            .map(|&[x, y]| match &self.projection {
                Projection::LocalTransverseMercator => (x, y),
                Projection::Projected { e0, n0, unit_m, .. } => (e0 + x / unit_m, n0 + y / unit_m),
            })
            .unzip();
        p.to_wgs84.transform(&mut es, &mut ns).map_err(|err| {
            let [x, y] = xy.first().copied().unwrap_or([f64::NAN; 2]);
            Error::input("georeference", format!("local ({x:.3}, {y:.3}) m to lat/lon: {err}"))
        })?;
        Ok(ns.into_iter().zip(es).collect())
    }

    /// WGS 84 (lat, lon) degrees → local (x, y) metres, or an error naming the point.
    pub fn try_to_local(&self, lat: f64, lon: f64) -> Result<(f64, f64)> {
        let p = self.projs()?;
        let (e, n) = p
            .from_wgs84
            .point(lon, lat)
            .map_err(|err| Error::input("georeference", format!("({lat}, {lon}) to local metres: {err}")))?;
        let (x, y) = match &self.projection {
            Projection::LocalTransverseMercator => (e, n),
            Projection::Projected { e0, n0, unit_m, .. } => ((e - e0) * unit_m, (n - n0) * unit_m),
        };
        if !(x.is_finite() && y.is_finite()) {
            return Err(Error::input("georeference", format!("({lat}, {lon}) has no local coordinates")));
        }
        Ok((x, y))
    }

    /// Local (x, y) metres → (lat, lon) degrees; `(NaN, NaN)` where the projection has no
    /// answer (use [`GeoRef::try_to_geographic`] to get the reason).
    pub fn to_geographic(&self, x: f64, y: f64) -> (f64, f64) {
        self.try_to_geographic(x, y).unwrap_or((f64::NAN, f64::NAN))
    }

    /// (lat, lon) degrees → local (x, y) metres; `(NaN, NaN)` where the projection has no
    /// answer (use [`GeoRef::try_to_local`] to get the reason).
    pub fn to_local(&self, lat: f64, lon: f64) -> (f64, f64) {
        self.try_to_local(lat, lon).unwrap_or((f64::NAN, f64::NAN))
    }

    /// The local rectangle spanned by a latitude/longitude box (the bounding box of its
    /// projected edges), e.g. an AOI given in degrees.
    pub fn window_to_local(&self, w: &crate::terrain::readers::GeoWindow) -> Result<crate::terrain::Rect> {
        w.validate()?;
        let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for k in 0..=8 {
            let t = k as f64 / 8.0;
            for (lat, lon) in [
                (w.lat_min, w.lon_min + t * (w.lon_max - w.lon_min)),
                (w.lat_max, w.lon_min + t * (w.lon_max - w.lon_min)),
                (w.lat_min + t * (w.lat_max - w.lat_min), w.lon_min),
                (w.lat_min + t * (w.lat_max - w.lat_min), w.lon_max),
            ] {
                let (x, y) = self.try_to_local(lat, lon)?;
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x);
                y1 = y1.max(y);
            }
        }
        crate::terrain::Rect::new(x0, y0, x1, y1)
    }

    /// Angle from true north to the local +y axis at (x, y), degrees clockwise (the grid
    /// convergence with its sign): a grid heading h is the true heading h + γ.
    pub fn grid_convergence_deg(&self, x: f64, y: f64) -> Result<f64> {
        let (la0, lo0) = self.try_to_geographic(x, y)?;
        let (la1, lo1) = self.try_to_geographic(x, y + 10.0)?;
        let (m, n) = wgs84_radii(la0);
        let dn = (la1 - la0).to_radians() * m;
        let de = (lo1 - lo0).to_radians() * n * la0.to_radians().cos();
        Ok(de.atan2(dn).to_degrees())
    }

    /// A grid (local) compass heading converted to a true heading in [0, 360).
    pub fn true_heading_deg(&self, x: f64, y: f64, grid_heading_deg: f64) -> Result<f64> {
        Ok((grid_heading_deg + self.grid_convergence_deg(x, y)?).rem_euclid(360.0))
    }

    /// Height above mean sea level (EGM96) of a height `z` in this frame's vertical datum.
    pub fn amsl(&self, lat: f64, lon: f64, z: f64) -> f64 {
        match self.vertical_datum {
            VerticalDatum::Ellipsoid => z - geoid_undulation(lat, lon),
            _ => z,
        }
    }

    /// Height above the WGS 84 ellipsoid of a height `z` in this frame's vertical datum.
    pub fn ellipsoidal(&self, lat: f64, lon: f64, z: f64) -> f64 {
        match self.vertical_datum {
            VerticalDatum::Ellipsoid => z,
            _ => z + geoid_undulation(lat, lon),
        }
    }
}

/// EGM96 geoid undulation N (metres, geoid above the WGS 84 ellipsoid) at (lat, lon): the
/// ellipsoidal height is h = H + N. About −35 m at San Diego.
pub fn geoid_undulation(lat: f64, lon: f64) -> f64 {
    egm96::egm96_compute_altitude_offset(lat, lon)
}

/// Meridional and prime-vertical radii of curvature of WGS 84 at `lat_deg`.
fn wgs84_radii(lat_deg: f64) -> (f64, f64) {
    let a = 6_378_137.0_f64;
    let f = 1.0 / 298.257_223_563;
    let e2 = f * (2.0 - f);
    let s = lat_deg.to_radians().sin();
    let w = (1.0 - e2 * s * s).sqrt();
    (a * (1.0 - e2) / (w * w * w), a / w)
}

/// Geodesic distance in metres between two WGS 84 points (for checks and reports).
pub fn geodesic_distance_m(lat1: f64, lon1: f64, lat2: f64, lon2: f64) -> f64 {
    // Equirectangular on local radii is ample for the short distances checked here.
    let (m, n) = wgs84_radii(0.5 * (lat1 + lat2));
    let dn = (lat2 - lat1).to_radians() * m;
    let de = (lon2 - lon1).to_radians() * n * (0.5 * (lat1 + lat2)).to_radians().cos();
    (dn * dn + de * de).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::crs::epsg_definition;

    #[test]
    fn local_tm_round_trip_within_a_centimetre() {
        let g = GeoRef::local_tm(32.71, -117.24, VerticalDatum::Egm96).unwrap();
        let (lat, lon) = g.to_geographic(0.0, 0.0);
        assert!((lat - 32.71).abs() < 1e-12 && (lon + 117.24).abs() < 1e-12);
        for &(x, y) in &[(0.0, 0.0), (1234.5, -876.25), (-5000.0, 5000.0), (10_000.0, 8_000.0)] {
            let (lat, lon) = g.to_geographic(x, y);
            let (x2, y2) = g.to_local(lat, lon);
            assert!((x - x2).abs() < 0.01 && (y - y2).abs() < 0.01, "({x}, {y}) -> ({x2}, {y2})");
        }
        // 1 km north is about 1 km of latitude arc.
        let (lat, lon) = g.to_geographic(0.0, 1000.0);
        assert!((geodesic_distance_m(32.71, -117.24, lat, lon) - 1000.0).abs() < 0.5);
        // Grid north is true north on the central meridian.
        assert!(g.grid_convergence_deg(0.0, 500.0).unwrap().abs() < 1e-6);
    }

    #[test]
    fn projected_crs_from_epsg() {
        let (proj, name) = epsg_definition(2992).unwrap();
        assert!(name.contains("Oregon"), "{name}");
        assert!((proj_unit_m(&proj) - 0.3048).abs() < 1e-12);
        let g = GeoRef::projected(&proj, Some(2992), &name, 637_000.0, 851_000.0, VerticalDatum::Unknown).unwrap();
        // Autzen stadium, Eugene, Oregon.
        assert!((g.origin_lat - 44.06).abs() < 0.05 && (g.origin_lon + 123.07).abs() < 0.05, "{g:?}");
        let (lat, lon) = g.to_geographic(300.0, -200.0);
        let (x, y) = g.to_local(lat, lon);
        assert!((x - 300.0).abs() < 0.01 && (y + 200.0).abs() < 0.01);
        assert!(epsg_definition(1).is_none());
    }

    #[test]
    fn geoid_and_synthetic_default() {
        let n = geoid_undulation(32.71, -117.24);
        assert!((-38.0..-32.0).contains(&n), "N = {n}");
        let g = GeoRef::synthetic_default();
        assert!(g.synthetic && g.crs.contains("SYNTHETIC"));
        assert!((g.ellipsoidal(32.71, -117.24, 100.0) - (100.0 + n)).abs() < 1e-9);
        let json = serde_json::to_string(&g).unwrap();
        let back: GeoRef = serde_json::from_str(&json).unwrap();
        let (lat, lon) = back.to_geographic(100.0, 100.0);
        assert!(lat > 1.0 && lon > 1.0 && lat < 1.01 && lon < 1.01);
    }
}
