//! NASA SRTM tiles: `.hgt` (raw) and `.hgt.zip` (the standard distribution, a zip holding the
//! `.hgt`). A tile is n × n big-endian int16 heights in metres above the EGM96 geoid, row 0 at
//! the north edge, void = −32768, covering 1° × 1° from the south-west corner its name gives
//! (`N32W118` → 32–33° N, 118–117° W). The size says the spacing: 3601² (1″), 1201² (3″) or 601²
//! (6″, a 1″ tile decimated to every 6th sample); any other size is refused.

use std::io::Read;
use std::path::Path;

use super::{GeoRaster, ReadOptions, ReadReport, TerrainData};
use crate::export::geo::VerticalDatum;
use crate::{Error, Result};

/// The SRTM void marker.
pub const VOID: i16 = -32768;

/// Tile sizes accepted (samples per side) and their spacing in arc-seconds.
pub const KNOWN_SIZES: [(usize, u32); 3] = [(3601, 1), (1201, 3), (601, 6)];

/// South-west corner (lat, lon) of a tile from its file name, e.g. `N36W117_sub6.hgt` → (36, −117).
pub fn tile_corner(path: &Path) -> Result<(i32, i32)> {
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_uppercase()).unwrap_or_default();
    let b = name.as_bytes();
    let bad = || {
        Error::parse(
            path,
            "cannot tell the tile's corner from its name: an SRTM file name starts with [NS]dd[EW]ddd, e.g. N32W118.hgt",
        )
    };
    if b.len() < 7 || !(b[0] == b'N' || b[0] == b'S') || !(b[3] == b'E' || b[3] == b'W') {
        return Err(bad());
    }
    let lat: i32 = name[1..3].parse().map_err(|_| bad())?;
    let lon: i32 = name[4..7].parse().map_err(|_| bad())?;
    let lat = if b[0] == b'S' { -lat } else { lat };
    let lon = if b[3] == b'W' { -lon } else { lon };
    if !(-90..90).contains(&lat) || !(-180..180).contains(&lon) {
        return Err(bad());
    }
    Ok((lat, lon))
}

/// The raw bytes of the tile: the file itself, or the `.hgt` inside a zip.
fn tile_bytes(path: &Path) -> Result<Vec<u8>> {
    let name = path.to_string_lossy().to_ascii_lowercase();
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    if name.ends_with(".zip") {
        let mut zip = zip::ZipArchive::new(std::io::BufReader::new(f))
            .map_err(|e| Error::parse(path, format!("not a readable zip archive: {e}")))?;
        let idx = (0..zip.len())
            .find(|&i| {
                zip.name_for_index(i).and_then(|n| n.ok()).is_some_and(|n| n.to_ascii_lowercase().ends_with(".hgt"))
            })
            .ok_or_else(|| Error::parse(path, "the zip holds no .hgt file"))?;
        let mut entry = zip.by_index(idx).map_err(|e| Error::parse(path, format!("zip entry: {e}")))?;
        let entry_name = entry.name().map(|n| n.to_string()).unwrap_or_default();
        let mut buf = Vec::with_capacity((entry.size() as usize).min(64 << 20));
        entry.read_to_end(&mut buf).map_err(|e| Error::parse(path, format!("corrupt zip entry {entry_name}: {e}")))?;
        Ok(buf)
    } else {
        std::fs::read(path).map_err(|e| Error::io(path, e))
    }
}

/// Reads a tile into a [`GeoRaster`] (voids as NaN).
pub(crate) fn read_raster(path: &Path) -> Result<GeoRaster> {
    let (lat0, lon0) = tile_corner(path)?;
    let bytes = tile_bytes(path)?;
    let Some(&(n, arcsec)) = KNOWN_SIZES.iter().find(|(n, _)| n * n * 2 == bytes.len()) else {
        return Err(Error::parse(
            path,
            format!(
                "{} bytes is not a known SRTM tile size (3601² × 2 = 25934402 for 1″, 1201² × 2 = 2884802 for 3″, \
                 601² × 2 = 722402 for 6″): truncated or not an SRTM tile",
                bytes.len()
            ),
        ));
    };
    let z = bytes
        .chunks_exact(2)
        .map(|c| {
            let v = i16::from_be_bytes([c[0], c[1]]);
            if v == VOID { f64::NAN } else { v as f64 }
        })
        .collect();
    let d = 1.0 / (n - 1) as f64;
    Ok(GeoRaster {
        ncols: n,
        nrows: n,
        lon_w: lon0 as f64,
        lat_n: lat0 as f64 + 1.0,
        dlon: d,
        dlat: d,
        z,
        crs: format!(
            "SRTM {arcsec}″ tile {} (WGS 84 geographic)",
            path.file_name().unwrap_or_default().to_string_lossy()
        ),
        vertical_datum: VerticalDatum::Egm96,
    })
}

/// Reads an SRTM tile, cuts `opts.window` and resamples it to local metres.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<TerrainData> {
    let r = read_raster(path)?;
    let report = ReadReport { xy_unit_m: 1.0, z_unit_m: 1.0, ..Default::default() };
    r.into_terrain(path, opts, report)
}
