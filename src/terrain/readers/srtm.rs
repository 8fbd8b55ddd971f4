//! NASA SRTM tiles: `.hgt` (raw) and `.hgt.zip` (the standard distribution, a zip holding the
//! `.hgt`), opened by GDAL. A tile is n × n big-endian int16 heights in metres above the EGM96
//! geoid, row 0 at the north edge, void = −32768, covering 1° × 1° from the south-west corner its
//! name gives (`N32W118` → 32–33° N, 118–117° W). The size says the spacing: 3601² (1″), 1201²
//! (3″) or 601² (6″, a 1″ tile decimated to every 6th sample); any other size is refused.
//!
//! GDAL's SRTMHGT driver reads 3601² and 1201² tiles named `[NS]dd[EW]ddd.hgt`; other names
//! (`N36W117_sub6.hgt`) and the decimated 601² size it does not know are opened as a GDAL VRT
//! raw band over the same bytes, placed by the tile's name. Archives are read through GDAL's
//! `/vsizip/`. What stays ours is the check GDAL does not make: the tile in an archive must be
//! the one the archive's name says, and an archive of several tiles needs
//! `read.archive_member`.

use std::ffi::CString;
use std::path::Path;

use gdal::{Dataset, DatasetOptions};

use super::ReadOptions;
use crate::{Error, Result};

/// The SRTM void marker.
pub const VOID: i16 = -32768;

/// Tile sizes accepted (samples per side) and their spacing in arc-seconds.
pub const KNOWN_SIZES: [(usize, u32); 3] = [(3601, 1), (1201, 3), (601, 6)];

/// South-west corner (lat, lon) of a tile from its file name, e.g. `N36W117_sub6.hgt` → (36, −117).
pub fn tile_corner(path: &Path) -> Result<(i32, i32)> {
    let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    corner_of_name(&name).ok_or_else(|| {
        Error::parse(
            path,
            "cannot tell the tile's corner from its name: an SRTM file name starts with [NS]dd[EW]ddd, e.g. N32W118.hgt",
        )
    })
}

/// The corner a tile name gives, `None` if it does not start with `[NS]dd[EW]ddd`.
fn corner_of_name(name: &str) -> Option<(i32, i32)> {
    let name = name.to_ascii_uppercase();
    let b = name.as_bytes();
    if b.len() < 7 || !(b[0] == b'N' || b[0] == b'S') || !(b[3] == b'E' || b[3] == b'W') {
        return None;
    }
    let lat: i32 = name.get(1..3)?.parse().ok()?;
    let lon: i32 = name.get(4..7)?.parse().ok()?;
    let lat = if b[0] == b'S' { -lat } else { lat };
    let lon = if b[3] == b'W' { -lon } else { lon };
    if !(-90..90).contains(&lat) || !(-180..180).contains(&lon) {
        return None;
    }
    Some((lat, lon))
}

/// `N32W118` for a corner.
fn tile_name(lat: i32, lon: i32) -> String {
    format!("{}{:02}{}{:03}", if lat < 0 { 'S' } else { 'N' }, lat.abs(), if lon < 0 { 'W' } else { 'E' }, lon.abs())
}

/// An SRTM tile opened by GDAL.
pub(crate) struct Tile {
    pub dataset: Dataset,
    /// Samples per side.
    pub n: usize,
    /// Spacing, arc-seconds.
    pub arcsec: u32,
    /// The tile's name (the `.hgt`, inside the archive for a zip).
    pub name: String,
}

/// Size in bytes of a file GDAL can reach (`/vsizip/…` included).
fn vsi_size(gdal_path: &str) -> Option<u64> {
    let c = CString::new(gdal_path).ok()?;
    let mode = CString::new("rb").ok()?;
    // SAFETY: NUL-terminated arguments; the handle is checked and closed before returning.
    unsafe {
        let f = gdal_sys::VSIFOpenL(c.as_ptr(), mode.as_ptr());
        if f.is_null() {
            return None;
        }
        let ok = gdal_sys::VSIFSeekL(f, 0, 2) == 0; // SEEK_END
        let size = gdal_sys::VSIFTellL(f);
        gdal_sys::VSIFCloseL(f);
        ok.then_some(size)
    }
}

/// Decompresses the archive member once to check its CRC-32: GDAL's `/vsizip/` does not check
/// it, so a corrupt deflate stream could otherwise be read as heights. The `zip` crate does.
fn verify_crc(path: &Path, member: &str) -> Result<()> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(f))
        .map_err(|e| Error::parse(path, format!("not a readable zip archive: {e}")))?;
    let mut entry = zip.by_name(member).map_err(|e| Error::parse(path, format!("zip member {member}: {e}")))?;
    std::io::copy(&mut entry, &mut std::io::sink())
        .map_err(|e| Error::parse(path, format!("corrupt zip member {member}: {e}")))?;
    Ok(())
}

/// Escapes text for an XML attribute or element.
fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Open stage for an archive: the `.hgt` member to read (`read.archive_member` or the only one),
/// checked against the archive's name and its CRC; gives its GDAL path, name and corner.
fn zip_member(path: &Path, opts: &ReadOptions, abs_s: &str, file_name: &str) -> Result<(String, String, (i32, i32))> {
    let root = format!("/vsizip/{abs_s}");
    let entries: Vec<String> = gdal::vsi::read_dir(&root, true)
        .map_err(|e| Error::parse(path, format!("not a readable zip archive (GDAL /vsizip/: {e})")))?
        .into_iter()
        .map(|p| p.to_string_lossy().to_string())
        .collect();
    if entries.is_empty() {
        return Err(Error::parse(path, "not a readable zip archive, or an empty one (GDAL /vsizip/ lists nothing)"));
    }
    let tiles: Vec<&String> = entries.iter().filter(|e| e.to_ascii_lowercase().ends_with(".hgt")).collect();
    if tiles.is_empty() {
        return Err(Error::parse(path, format!("the zip holds no .hgt file; it holds {}", entries.join(", "))));
    }
    let base = |e: &str| e.rsplit('/').next().unwrap_or(e).to_string();
    let member = match &opts.archive_member {
        Some(m) => tiles.iter().find(|t| t.as_str() == m || base(t) == *m).copied().ok_or_else(|| {
            Error::parse(
                path,
                format!(
                    "read.archive_member = \"{m}\" is not in the archive; it holds {}",
                    tiles.iter().map(|t| t.as_str()).collect::<Vec<_>>().join(", ")
                ),
            )
        })?,
        None if tiles.len() == 1 => tiles[0],
        None => {
            return Err(Error::parse(
                path,
                format!(
                    "the archive holds {} tiles ({}); name the one to read with read.archive_member",
                    tiles.len(),
                    tiles.iter().map(|t| t.as_str()).collect::<Vec<_>>().join(", ")
                ),
            ));
        }
    };
    let member_name = base(member);
    let corner = corner_of_name(&member_name).ok_or_else(|| {
        Error::parse(
            path,
            format!("the archive's tile {member_name} is not named [NS]dd[EW]ddd.hgt, so its corner is unknown"),
        )
    })?;
    if let Some(zc) = corner_of_name(file_name)
        && zc != corner
    {
        return Err(Error::parse(
            path,
            format!(
                "the file name says tile {} but the archive holds {member_name} (tile {}): name and contents \
                 disagree; rename the archive to {}.hgt.zip if the contents are right",
                tile_name(zc.0, zc.1),
                tile_name(corner.0, corner.1),
                tile_name(corner.0, corner.1)
            ),
        ));
    }
    verify_crc(path, member)?;
    Ok((format!("{root}/{member}"), member_name, corner))
}

/// Dataset stage: GDAL's SRTMHGT driver, else a raw VRT band over the bytes, checked to sit
/// where the tile's name places it.
fn open_dataset(path: &Path, gdal_path: &str, name: &str, n: usize, corner: (i32, i32)) -> Result<Dataset> {
    let d = 1.0 / (n - 1) as f64;
    let (lat0, lon0) = corner;
    let srtm =
        Dataset::open_ex(gdal_path, DatasetOptions { allowed_drivers: Some(&["SRTMHGT"]), ..Default::default() });
    let dataset = match srtm {
        Ok(ds) => ds,
        Err(_) => {
            // Not a name or size GDAL's SRTMHGT driver knows: a raw VRT band over the bytes.
            let vrt = format!(
                "<VRTDataset rasterXSize=\"{n}\" rasterYSize=\"{n}\"><SRS>EPSG:4326</SRS>\
                 <GeoTransform>{:.17}, {d:.17}, 0, {:.17}, 0, {:.17}</GeoTransform>\
                 <VRTRasterBand dataType=\"Int16\" band=\"1\" subClass=\"VRTRawRasterBand\">\
                 <NoDataValue>{VOID}</NoDataValue><SourceFilename relativeToVRT=\"0\">{}</SourceFilename>\
                 <ImageOffset>0</ImageOffset><PixelOffset>2</PixelOffset><LineOffset>{}</LineOffset>\
                 <ByteOrder>MSB</ByteOrder></VRTRasterBand></VRTDataset>",
                lon0 as f64 - 0.5 * d,
                lat0 as f64 + 1.0 + 0.5 * d,
                -d,
                xml_escape(gdal_path),
                2 * n
            );
            Dataset::open(&vrt)
                .map_err(|e| Error::parse(path, format!("GDAL cannot open {name} as an SRTM tile: {e}")))?
        }
    };
    // The placement GDAL reports must be the one the name gives.
    let gt = dataset.geo_transform().map_err(|e| Error::parse(path, format!("{name}: no geotransform: {e}")))?;
    let ok = (gt[0] - (lon0 as f64 - 0.5 * d)).abs() < 1e-6 * d
        && (gt[3] - (lat0 as f64 + 1.0 + 0.5 * d)).abs() < 1e-6 * d
        && (gt[1] - d).abs() < 1e-9 * d
        && (gt[5] + d).abs() < 1e-9 * d;
    if !ok || dataset.raster_size() != (n, n) {
        return Err(Error::parse(
            path,
            format!(
                "{name}: GDAL places the tile at {gt:?}, not at the 1° tile {} its name gives",
                tile_name(lat0, lon0)
            ),
        ));
    }
    Ok(dataset)
}

/// Opens an SRTM tile (or the `.hgt` inside a `.hgt.zip`), checking the name against the
/// contents and the size against the known tile sizes.
pub(crate) fn open(path: &Path, opts: &ReadOptions) -> Result<Tile> {
    crate::geo::crs::init_gdal();
    let lower = path.to_string_lossy().to_ascii_lowercase();
    let abs = std::path::absolute(path).map_err(|e| Error::io(path, e))?;
    let abs_s = abs.to_string_lossy().to_string();
    let file_name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let (gdal_path, name, corner) = if lower.ends_with(".zip") {
        zip_member(path, opts, &abs_s, &file_name)?
    } else {
        (abs_s.clone(), file_name.clone(), tile_corner(path)?)
    };
    let size = vsi_size(&gdal_path).ok_or_else(|| Error::parse(path, format!("GDAL cannot read {name}")))?;
    let Some(&(n, arcsec)) = KNOWN_SIZES.iter().find(|(n, _)| (n * n * 2) as u64 == size) else {
        return Err(Error::parse(
            path,
            format!(
                "{name}: {size} bytes is not a known SRTM tile size (3601² × 2 = 25934402 for 1″, 1201² × 2 = \
                 2884802 for 3″, 601² × 2 = 722402 for 6″): truncated or not an SRTM tile"
            ),
        ));
    };
    let dataset = open_dataset(path, &gdal_path, &name, n, corner)?;
    Ok(Tile { dataset, n, arcsec, name })
}
