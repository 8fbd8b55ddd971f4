//! The raster reader: GDAL opens the file (GeoTIFF in every layout — tiled or striped, LZW,
//! DEFLATE or ZSTD, predictors, COG with overviews; SRTM `.hgt`/`.hgt.zip` through
//! [`super::srtm`]; ESRI ASCII grids with their `.prj`; ERDAS IMG, VRT and the rest), band 1 is
//! the height. The placement is GDAL's geotransform (north-up, no rotation), the CRS is GDAL's
//! spatial reference ([`crate::geo::Crs`]), nodata is the band's nodata value (without one, an
//! int16 band's −32768 is taken as void, as in SRTM-derived files), the vertical unit is the
//! band's unit. Only the block of samples the window needs is read, at full resolution (never
//! an overview).
//!
//! Geographic rasters are resampled to local metres like SRTM; projected rasters keep their grid
//! ([`super::resample`] says why that part is ours).

use std::path::Path;

use gdal::Dataset;
use gdal::raster::{GdalDataType, RasterBand};

use super::resample::{GeoRaster, ProjRaster};
use super::{ReadOptions, ReadReport, TerrainData, TerrainFormat, srtm};
use crate::geo::{Crs, CrsKind, VerticalDatum, parse_user_crs};
use crate::{Error, Result};

/// Largest raster read, in samples (width × height): anything larger is refused before a byte
/// of it is allocated (a 3601² SRTM tile is 13 M; 400 M is a 20,000² DEM).
pub const MAX_SAMPLES: u64 = 400_000_000;

/// Largest block (tile or strip, times the bands interleaved in it) GDAL may decode, in samples
/// (one band of 10,000²; real tiles are 256² to 2048², strips a few rows).
pub const MAX_BLOCK_SAMPLES: u64 = 100_000_000;

/// Samples read from GDAL at once (32 MB of `f64`).
const STRIP_SAMPLES: usize = 4 << 20;

/// Metres per unit of a band unit string (`m`, `metre`, `ft`, `US survey foot`, …), `None` when
/// unknown or empty.
pub fn unit_from_name(unit: &str) -> Option<f64> {
    let u = unit.trim().to_ascii_lowercase();
    match u.as_str() {
        "m" | "metre" | "meter" | "metres" | "meters" => Some(1.0),
        "ft" | "foot" | "feet" | "international foot" => Some(0.3048),
        "us-ft" | "us survey foot" | "us survey feet" | "ftus" | "us_survey_foot" | "foot_us" | "us_ft" | "usft"
        | "us feet" | "us foot" | "survey foot" | "survey feet" | "foot (us survey)" | "feet (us survey)" => {
            Some(1200.0 / 3937.0)
        }
        "km" | "kilometre" | "kilometer" => Some(1000.0),
        "cm" | "centimetre" | "centimeter" => Some(0.01),
        _ => None,
    }
}

fn kind_name(format: TerrainFormat) -> &'static str {
    match format {
        TerrainFormat::GeoTiff => "GeoTIFF",
        TerrainFormat::AsciiGrid => "ESRI ASCII grid",
        TerrainFormat::Srtm => "SRTM tile",
        _ => "raster",
    }
}

/// An SRTM tile's spacing (arc-seconds), name and samples per side.
type SrtmInfo = (u32, String, usize);

/// Open stage: the file through GDAL (an SRTM tile through [`srtm::open`], with its spacing,
/// name and size).
fn open_dataset(path: &Path, opts: &ReadOptions, format: TerrainFormat) -> Result<(Dataset, Option<SrtmInfo>)> {
    let opened = if format == TerrainFormat::Srtm {
        let t = srtm::open(path, opts)?;
        let info = (t.arcsec, t.name.clone(), t.n);
        (t.dataset, Some(info))
    } else {
        let ds = Dataset::open(path).map_err(|e| {
            let m = e.to_string();
            let detail = if m.ends_with("Error msg: ''") { String::new() } else { format!(" ({m})") };
            Error::parse(
                path,
                format!(
                    "GDAL cannot open it as a {}: not a file GDAL recognises, or corrupt, truncated or with an \
                     impossible header{detail}",
                    kind_name(format)
                ),
            )
        })?;
        (ds, None)
    };
    Ok(opened)
}

/// Shape stage: refuses a raster without a band, too large, smaller than 2 × 2, without a
/// geotransform, rotated or not north-up; gives its size and geotransform.
fn check_shape(ds: &Dataset, path: &Path, driver: &str, notes: &mut Vec<String>) -> Result<(usize, usize, [f64; 6])> {
    if ds.raster_count() < 1 {
        return Err(Error::parse(path, format!("the {driver} file has no raster band")));
    }
    if ds.raster_count() > 1 {
        notes.push(format!("{} bands: band 1 is read as the heights", ds.raster_count()));
    }
    let (w, h) = ds.raster_size();
    if (w as u64).saturating_mul(h as u64) > MAX_SAMPLES {
        return Err(Error::parse(
            path,
            format!(
                "the raster is {w} × {h} = {} samples, more than the {MAX_SAMPLES} read at once; cut it \
                 (gdal_translate -srcwin) or read a window of it",
                w as u64 * h as u64
            ),
        ));
    }
    if w < 2 || h < 2 {
        return Err(Error::parse(path, format!("the raster is {w} × {h}; at least 2 × 2 samples are needed")));
    }
    let gt = ds.geo_transform().map_err(|_| {
        Error::parse(path, "not georeferenced: GDAL finds no geotransform (no pixel scale / tiepoints / world file)")
    })?;
    if gt[2] != 0.0 || gt[4] != 0.0 {
        return Err(Error::parse(
            path,
            format!("the raster is rotated (geotransform {gt:?}); warp it north-up first (gdalwarp)"),
        ));
    }
    if !(gt[1] > 0.0 && gt[5] != 0.0 && gt.iter().all(|v| v.is_finite())) {
        return Err(Error::parse(
            path,
            format!(
                "the raster's geotransform {gt:?} is not axis-aligned with a positive east pixel size; warp it \
                 (gdalwarp)"
            ),
        ));
    }
    if gt[5] > 0.0 {
        notes.push("rows stored from the south (positive north pixel size): read flipped to north-up".into());
    }
    Ok((w, h, gt))
}

/// Band stage: refuses blocks too large to decode; gives the nodata value and whether int16
/// −32768 is taken as void (no nodata value on an int16 band, with a note).
fn check_band(ds: &Dataset, band: &RasterBand, path: &Path, notes: &mut Vec<String>) -> Result<(Option<f64>, bool)> {
    let band_type = band.band_type();
    let (bx, by) = band.block_size();
    let bands = ds.raster_count() as u64;
    let block = (bx as u64).saturating_mul(by as u64).saturating_mul(bands);
    if block > MAX_BLOCK_SAMPLES {
        // GDAL allocates (and zeroes) a whole block, of every band when they are interleaved, to
        // decode it: a corrupt TileWidth, RowsPerStrip or SamplesPerPixel would take gigabytes
        // for a file of a few kB.
        return Err(Error::parse(
            path,
            format!(
                "the raster's blocks (tiles or strips) are {bx} × {by} samples × {bands} band(s) = {block} samples \
                 ({} MB each), more than {MAX_BLOCK_SAMPLES}: a corrupt header, or re-tile it (gdal_translate -co \
                 TILED=YES) or keep only the height band (-b 1)",
                block.saturating_mul(u64::from(band_type.bytes())) >> 20
            ),
        ));
    }
    let nodata = band.no_data_value();
    let int16_void = nodata.is_none() && band_type == GdalDataType::Int16;
    if int16_void {
        notes.push("no nodata value: int16 −32768 taken as void".into());
    }
    Ok((nodata, int16_void))
}

/// Whether a stored sample is a void: not finite, the band's nodata value, `read.nodata`, int16
/// −32768 on an int16 band without a nodata value, or beyond ±10³⁸ (the float32 extremes
/// −3.4028235·10³⁸ that GIS packages write for voids, which no height is). Float32 values are
/// compared at float32 precision, so `nodata = -3.4028235e38` as written matches the stored one.
fn is_void(v: f64, nodata: Option<f64>, user: Option<f64>, int16_void: bool) -> bool {
    let same = |nd: f64| v == nd || (v as f32) == (nd as f32);
    !v.is_finite()
        || v.abs() >= 1e38
        || nodata.is_some_and(same)
        || user.is_some_and(same)
        || (int16_void && v == -32768.0)
}

/// Scale stage: the band's scale and offset (stored × scale + offset is the value in the band's
/// unit), with a note when they are not the identity.
fn scale_offset(band: &RasterBand, path: &Path, notes: &mut Vec<String>) -> Result<(f64, f64)> {
    let (scale, offset) = (band.scale().unwrap_or(1.0), band.offset().unwrap_or(0.0));
    if !(scale.is_finite() && scale != 0.0 && offset.is_finite()) {
        return Err(Error::parse(
            path,
            format!("band 1 has scale {scale} and offset {offset}; a finite, non-zero scale is needed"),
        ));
    }
    if scale != 1.0 || offset != 0.0 {
        notes.push(format!("band scale {scale} and offset {offset} applied (stored × scale + offset)"));
    }
    Ok((scale, offset))
}

/// Unit stage: metres per height unit: `read.z_unit_m`, else the band's unit (an error when it is
/// one we do not know), else a vertical CRS's unit, else metres, except under a projected CRS in
/// feet, where the heights could be either and the user has to say (an error naming the key).
fn z_unit(
    opts: &ReadOptions,
    band: &RasterBand,
    crs: Option<&Crs>,
    path: &Path,
    notes: &mut Vec<String>,
) -> Result<f64> {
    if let Some(u) = opts.z_unit_m {
        return Ok(u);
    }
    let unit = band.unit();
    if !unit.trim().is_empty() {
        // a unit we do not know could be feet, or anything: never read it as metres
        return unit_from_name(&unit).ok_or_else(|| {
            Error::parse(
                path,
                format!(
                    "band 1's unit `{unit}` is not one terraplan knows (m, ft, US survey foot, cm, km); give \
                     read.z_unit_m in a config's [terrain.read], the metres per height unit (1 for metres, 0.3048 \
                     for feet, 0.3048006096 for US survey feet)"
                ),
            )
        });
    }
    match crs {
        Some(Crs { vertical_unit_m: Some(u), .. }) => {
            if (u - 1.0).abs() > 1e-12 {
                notes.push(format!("no band unit: heights taken in the vertical CRS's unit ({u} m)"));
            }
            Ok(*u)
        }
        // heights in metres or in the CRS's feet: both are common (a DEM warped into a state plane
        // keeps metres; one delivered in it often has feet), and a wrong guess either way puts the
        // terrain 3.3 times too high or too low
        Some(c) if c.kind == CrsKind::Projected && (c.unit_m - 1.0).abs() > 1e-9 => Err(Error::parse(
            path,
            format!(
                "the heights' unit is not stated (no band unit, no vertical CRS) and the CRS {} is in units of {} \
                 m, so the heights may be metres or feet; give read.z_unit_m (1 for metres, {} for the CRS's unit) \
                 in the [terrain.read] table of a config (`terraplan fit CONFIG` reads a config's terrain)",
                c.describe(),
                c.unit_m,
                c.unit_m
            ),
        )),
        _ => Ok(1.0),
    }
}

/// Band 1 as heights in metres, voids `NaN`.
struct Heights<'a> {
    band: RasterBand<'a>,
    path: &'a Path,
    /// Raster width and height, samples.
    size: (usize, usize),
    nodata: Option<f64>,
    /// `read.nodata`, a stored value that marks voids besides the band's own.
    user_nodata: Option<f64>,
    int16_void: bool,
    /// The band's scale and offset (stored × scale + offset).
    scale_offset: (f64, f64),
    /// Metres per band unit.
    z_u: f64,
    /// Rows stored from the south: north-up row `r` is stored row `h − 1 − r`.
    flipped: bool,
}

impl Heights<'_> {
    /// Sample stage: the `bw × bh` block from column `c0`, row `r0`, in metres, `NaN` for voids
    /// ([`super::resample::BlockReader`]).
    fn block(&self, c0: usize, r0: usize, bw: usize, bh: usize) -> Result<Vec<f64>> {
        let Heights { band, path, size: (w, h), nodata, user_nodata, int16_void, scale_offset, z_u, flipped } = self;
        let (w, h, nodata, user, int16_void, z_u) = (*w, *h, *nodata, *user_nodata, *int16_void, *z_u);
        let (scale, offset) = *scale_offset;
        if c0 + bw > w || r0 + bh > h {
            return Err(Error::parse(
                path,
                format!("block {bw} × {bh} at ({c0}, {r0}) is outside the {w} × {h} raster"),
            ));
        }
        // In strips of at most STRIP_SAMPLES: memory grows with the data GDAL actually decodes, so
        // a header claiming a huge raster over a few bytes fails at its first strip instead of
        // allocating the whole block first.
        let rows = (STRIP_SAMPLES / bw.max(1)).max(1);
        // Stored rows of the block: the same rows, or for a south-up raster the mirrored ones,
        // whose order is reversed after the read.
        let s0 = if *flipped { h - r0 - bh } else { r0 };
        let mut out = Vec::new();
        for r in (s0..s0 + bh).step_by(rows) {
            let n = rows.min(s0 + bh - r);
            let buf = band
                .read_as::<f64>((c0 as isize, r as isize), (bw, n), (bw, n), None)
                .map_err(|e| Error::parse(path, format!("corrupt or truncated raster data (GDAL: {e})")))?;
            let (_, data) = buf.into_shape_and_vec();
            out.extend(
                data.into_iter()
                    .map(|v| if is_void(v, nodata, user, int16_void) { f64::NAN } else { (v * scale + offset) * z_u }),
            );
        }
        if *flipped {
            let mut rev = Vec::with_capacity(out.len());
            for row in out.chunks(bw).rev() {
                rev.extend_from_slice(row);
            }
            out = rev;
        }
        Ok(out)
    }
}

/// Reads a raster DEM through GDAL.
pub fn read(path: &Path, opts: &ReadOptions, format: TerrainFormat) -> Result<TerrainData> {
    crate::geo::crs::init_gdal();
    let mut notes = Vec::new();
    let (ds, srtm_tile) = open_dataset(path, opts, format)?;
    let driver = ds.driver().short_name();
    let (w, h, gt) = check_shape(&ds, path, &driver, &mut notes)?;
    let band = ds.rasterband(1).map_err(|e| Error::parse(path, format!("band 1: {e}")))?;
    let (nodata, int16_void) = check_band(&ds, &band, path, &mut notes)?;
    let scale_offset = scale_offset(&band, path, &mut notes)?;
    let crs = raster_crs(&ds, path, opts, format, &mut notes)?;
    let z_u = z_unit(opts, &band, crs.as_ref(), path, &mut notes)?;
    let default_vd = if srtm_tile.is_some() { VerticalDatum::Egm96 } else { VerticalDatum::Unknown };
    let vd = crs.as_ref().and_then(|c| c.vertical.clone()).unwrap_or(default_vd);
    let flipped = gt[5] > 0.0;
    // The centre of the northernmost stored row, and the north spacing, whichever way the rows run.
    let north = if flipped { gt[3] + (h as f64 - 0.5) * gt[5] } else { gt[3] + 0.5 * gt[5] };
    let dn = gt[5].abs();
    let heights =
        Heights { band, path, size: (w, h), nodata, user_nodata: opts.nodata, int16_void, scale_offset, z_u, flipped };
    let read_block = |c0: usize, r0: usize, bw: usize, bh: usize| heights.block(c0, r0, bw, bh);
    let report = ReadReport { z_unit_m: z_u, notes, ..Default::default() };
    match crs {
        Some(c) if c.kind == CrsKind::Geographic => {
            let name = match &srtm_tile {
                Some((arcsec, name, _)) => format!("SRTM {arcsec}″ tile {name} ({} geographic)", c.name),
                None => format!("{} {} (GDAL {driver})", kind_name(format), c.describe()),
            };
            let wgs84 = c.epsg == Some(4326) || srtm_tile.is_some();
            GeoRaster {
                ncols: w,
                nrows: h,
                lon_w: gt[0] + 0.5 * gt[1],
                lat_n: north,
                dlon: gt[1],
                dlat: dn,
                crs: name,
                datum: if wgs84 { None } else { Some(c.definition.clone()) },
                vertical_datum: opts.vertical_datum.clone().unwrap_or(vd),
            }
            .into_terrain(path, opts, ReadReport { xy_unit_m: 1.0, ..report }, &read_block)
        }
        crs => {
            if crs.is_none() && opts.crs.is_none() && opts.xy_unit_m.is_none() {
                let (west, east) = (gt[0], gt[0] + w as f64 * gt[1]);
                let (y0, y1) = (gt[3], gt[3] + h as f64 * gt[5]);
                super::refuse_degrees_as_metres(path, gt[1].min(gt[5].abs()), [west, east], [y0.min(y1), y0.max(y1)])?;
            }
            let u = opts.xy_unit_m.or(crs.as_ref().map(|c| c.unit_m)).unwrap_or(1.0);
            ProjRaster {
                ncols: w,
                nrows: h,
                e_w: gt[0] + 0.5 * gt[1],
                n_n: north,
                de: gt[1],
                dn,
                unit_m: u,
                crs,
                vertical_datum: opts.vertical_datum.clone().unwrap_or(vd),
            }
            .into_terrain(path, opts, report, &read_block)
        }
    }
}

/// The raster's CRS: `read.crs`, else the file's (refused when a GeoTIFF or SRTM tile has one
/// GDAL cannot resolve; other rasters without one are read as local metres, with a note).
fn raster_crs(
    ds: &Dataset,
    path: &Path,
    opts: &ReadOptions,
    format: TerrainFormat,
    notes: &mut Vec<String>,
) -> Result<Option<Crs>> {
    let crs = match &opts.crs {
        Some(s) => parse_user_crs(s)?,
        None => match ds.spatial_ref() {
            Ok(srs) => match check_authority(&srs, path)
                .and_then(|()| Crs::from_srs(&srs).map_err(|e| Error::parse(path, format!("unusable CRS: {e}"))))?
            {
                Some(c) => Some(c),
                // A GeoTIFF whose keys GDAL could only turn into a local CRS names a CRS it does
                // not know: refuse rather than read degrees or feet as metres.
                None if matches!(format, TerrainFormat::GeoTiff | TerrainFormat::Srtm) => {
                    return Err(Error::parse(
                        path,
                        format!(
                            "unknown CRS: GDAL cannot resolve the file's CRS (it reads `{}`){}; give read.crs \
                             (EPSG:<code>, a PROJ string, WKT or `local`)",
                            srs.name().unwrap_or_default(),
                            gdal_last_error().map(|m| format!(": {m}")).unwrap_or_default()
                        ),
                    ));
                }
                None => {
                    notes.push(format!(
                        "local CRS `{}`: read as local metres, no georeference",
                        srs.name().unwrap_or_default()
                    ));
                    None
                }
            },
            Err(_) if path.with_extension("prj").exists() => {
                return Err(Error::parse(
                    path,
                    format!(
                        "unknown CRS: GDAL cannot read the sidecar {}; fix it or give read.crs (EPSG:<code>, a PROJ \
                         string, WKT or `local`)",
                        path.with_extension("prj").display()
                    ),
                ));
            }
            Err(_) => match format {
                TerrainFormat::GeoTiff | TerrainFormat::Srtm => {
                    return Err(Error::parse(
                        path,
                        format!(
                            "unknown CRS: GDAL finds no usable CRS in the file{}; give read.crs (EPSG:<code>, a PROJ \
                             string, WKT or `local`)",
                            gdal_last_error().map(|m| format!(" ({m})")).unwrap_or_default()
                        ),
                    ));
                }
                _ => {
                    notes.push("no CRS (read.crs or .prj): read as local metres, no georeference".into());
                    None
                }
            },
        },
    };
    Ok(crs)
}

/// Refuses a CRS whose EPSG code names a CRS of another kind in the EPSG database (a corrupt
/// GeoTIFF whose GeographicTypeGeoKey is 4342, a geocentric CRS, gives GDAL a geographic CRS
/// carrying that code): PROJ 9.1 dereferences a null pointer (SIGSEGV) building a
/// transformation to it, so it is refused before any is built.
fn check_authority(srs: &gdal::spatial_ref::SpatialRef, path: &Path) -> Result<()> {
    let (Some(auth), Ok(code)) = (srs.auth_name(), srs.auth_code()) else { return Ok(()) };
    if !auth.eq_ignore_ascii_case("EPSG") || code <= 0 {
        return Ok(());
    }
    let Ok(db) = gdal::spatial_ref::SpatialRef::from_epsg(code as u32) else { return Ok(()) };
    let kind = |s: &gdal::spatial_ref::SpatialRef| (s.is_geocentric(), s.is_projected(), s.is_geographic());
    if kind(&db) != kind(srs) {
        return Err(Error::parse(
            path,
            format!(
                "corrupt CRS: the file's {} CRS carries the code EPSG:{code}, which is `{}`, a CRS of another kind \
                 (geocentric, projected or geographic); fix its GeoKeys or give read.crs",
                if srs.is_projected() {
                    "projected"
                } else if srs.is_geographic() {
                    "geographic"
                } else {
                    ""
                },
                db.name().unwrap_or_default()
            ),
        ));
    }
    Ok(())
}

/// GDAL's last error or warning message, if any (e.g. why a CRS could not be built).
fn gdal_last_error() -> Option<String> {
    // SAFETY: CPLGetLastErrorMsg returns a pointer to a thread-local, NUL-terminated string.
    let p = unsafe { gdal_sys::CPLGetLastErrorMsg() };
    if p.is_null() {
        return None;
    }
    let s = unsafe { std::ffi::CStr::from_ptr(p) }.to_string_lossy().trim().to_string();
    (!s.is_empty()).then_some(s)
}
