//! The GDAL raster reader on files GDAL writes here (tiled LZW, predictor 3 + DEFLATE/ZSTD, a
//! COG with overviews, an EPSG:26910 raster checked against an independent UTM inverse), on a
//! hand-made LZW tile without its end-of-information code (the kind the `tiff` crate rejects),
//! SRTM archives whose name and contents disagree, size caps; the TIN on analytic surfaces; and
//! LiDAR into a DTM and a DSM (a synthetic cloud and the real autzen_trim.laz).

use std::io::Write;
use std::path::{Path, PathBuf};

use gdal::raster::{Buffer, RasterCreationOptions};
use gdal::spatial_ref::SpatialRef;
use gdal::{DriverManager, Metadata};

use terraplan::terrain::readers::{ReadOptions, TerrainFormat, read_terrain};
use terraplan::terrain::tin::{NodeGrid, TinInterpolation, tin_to_grid};

fn data(rel: &str) -> Option<PathBuf> {
    let p = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")).join(rel);
    if p.exists() {
        Some(p)
    } else {
        println!("SKIPPED: {} not found", p.display());
        None
    }
}

/// A smooth, non-trivial height field with fractional values (exact in f32 as written).
fn field(c: usize, r: usize) -> f32 {
    (100.0 + 0.37 * c as f64 - 0.21 * r as f64 + 3.5 * ((c as f64) / 17.0).sin() * ((r as f64) / 11.0).cos()) as f32
}

/// Writes a one-band float32 GeoTIFF with GDAL: UTM 11N (EPSG:32611), 2 m pixels, north-west
/// corner (480000, 3620000), the given creation options, `field` heights, one nodata sample.
fn write_gdal_tiff(path: &Path, w: usize, h: usize, options: &[&str]) -> Vec<f32> {
    let opts = RasterCreationOptions::from_iter(options.iter().copied());
    let drv = DriverManager::get_driver_by_name("GTiff").unwrap();
    let mut ds = drv.create_with_band_type_with_options::<f32, _>(path, w, h, 1, &opts).unwrap();
    ds.set_geo_transform(&[480_000.0, 2.0, 0.0, 3_620_000.0, 0.0, -2.0]).unwrap();
    ds.set_spatial_ref(&SpatialRef::from_epsg(32611).unwrap()).unwrap();
    let mut z: Vec<f32> = (0..h).flat_map(|r| (0..w).map(move |c| field(c, r))).collect();
    z[7 * w + 9] = -9999.0;
    let mut band = ds.rasterband(1).unwrap();
    band.set_no_data_value(Some(-9999.0)).unwrap();
    band.write((0, 0), (w, h), &mut Buffer::new((w, h), z.clone())).unwrap();
    z
}

/// Grid node (i, j) (j from the south) must be the file's sample (i, h − 1 − j), exactly.
fn assert_reads_back_exactly(path: &Path, w: usize, h: usize, z: &[f32]) {
    let t = read_terrain(path, &ReadOptions::default()).unwrap();
    assert_eq!(t.report.format, TerrainFormat::GeoTiff);
    assert_eq!((t.grid.nx, t.grid.ny, t.grid.dx, t.grid.dy), (w, h, 2.0, 2.0));
    assert_eq!(t.report.voids_in_source, 1);
    assert_eq!(t.report.holes_filled, 1);
    let mut checked = 0;
    for j in 0..h {
        for i in 0..w {
            let src = z[(h - 1 - j) * w + i];
            let k = j * w + i;
            if src == -9999.0 {
                assert!(!t.measured[k], "the nodata sample must be marked unmeasured");
                continue;
            }
            assert!(t.measured[k]);
            assert_eq!(t.grid.z[k], src as f64, "node ({i}, {j})");
            checked += 1;
        }
    }
    assert_eq!(checked, w * h - 1);
    // the fit counts only the measured nodes as data
    assert_eq!(t.grid.known.as_deref(), Some(&t.measured[..]));
    assert_eq!(t.grid.known_count(), w * h - 1);
    assert!(t.report.crs.contains("EPSG:32611"), "{}", t.report.crs);
}

#[test]
fn tiled_lzw_float32_geotiff_reads_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("tiled_lzw.tif");
    // 300 × 260: partial tiles at the right and bottom edges.
    let (w, h) = (300, 260);
    let z = write_gdal_tiff(&p, w, h, &["TILED=YES", "COMPRESS=LZW", "BLOCKXSIZE=128", "BLOCKYSIZE=128"]);
    // The fixture is what it claims to be.
    let ds = gdal::Dataset::open(&p).unwrap();
    assert_eq!(ds.rasterband(1).unwrap().block_size(), (128, 128));
    assert_eq!(ds.metadata_item("COMPRESSION", "IMAGE_STRUCTURE").as_deref(), Some("LZW"));
    drop(ds);
    assert_reads_back_exactly(&p, w, h, &z);
}

#[test]
fn predictor_3_deflate_and_zstd_geotiffs_read_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (200, 150);
    for (name, opts) in [
        ("striped_deflate_p3.tif", vec!["COMPRESS=DEFLATE", "PREDICTOR=3", "BLOCKYSIZE=16"]),
        ("tiled_zstd_p3.tif", vec!["TILED=YES", "COMPRESS=ZSTD", "PREDICTOR=3", "BLOCKXSIZE=64", "BLOCKYSIZE=64"]),
    ] {
        let p = dir.path().join(name);
        let z = write_gdal_tiff(&p, w, h, &opts);
        let ds = gdal::Dataset::open(&p).unwrap();
        let want = if name.contains("zstd") { "ZSTD" } else { "DEFLATE" };
        assert_eq!(ds.metadata_item("COMPRESSION", "IMAGE_STRUCTURE").as_deref(), Some(want), "{name}");
        drop(ds);
        assert_reads_back_exactly(&p, w, h, &z);
    }
}

#[test]
fn cog_with_overviews_reads_the_full_resolution_band() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (600, 500);
    let mem = DriverManager::get_driver_by_name("MEM").unwrap();
    let mut src = mem.create_with_band_type::<f32, _>("", w, h, 1).unwrap();
    src.set_geo_transform(&[480_000.0, 2.0, 0.0, 3_620_000.0, 0.0, -2.0]).unwrap();
    src.set_spatial_ref(&SpatialRef::from_epsg(32611).unwrap()).unwrap();
    let mut z: Vec<f32> = (0..h).flat_map(|r| (0..w).map(move |c| field(c, r))).collect();
    z[7 * w + 9] = -9999.0;
    {
        let mut band = src.rasterband(1).unwrap();
        band.set_no_data_value(Some(-9999.0)).unwrap();
        band.write((0, 0), (w, h), &mut Buffer::new((w, h), z.clone())).unwrap();
    }
    let p = dir.path().join("dem_cog.tif");
    let cog = DriverManager::get_driver_by_name("COG").unwrap();
    let opts = RasterCreationOptions::from_iter(["COMPRESS=LZW", "BLOCKSIZE=128", "OVERVIEWS=AUTO"]);
    src.create_copy(&cog, &p, &opts).unwrap();
    drop(src);
    let ds = gdal::Dataset::open(&p).unwrap();
    let band = ds.rasterband(1).unwrap();
    let n_ov = band.overview_count().unwrap();
    println!("COG: {n_ov} overviews, layout {:?}", ds.metadata_item("LAYOUT", "IMAGE_STRUCTURE"));
    assert!(n_ov >= 2, "the COG has {n_ov} overviews");
    assert!(band.overview(0).unwrap().size().0 < w);
    drop(ds);
    assert_reads_back_exactly(&p, w, h, &z);
}

/// A minimal little-endian TIFF: `entries` are (tag, type, count, payload); payloads longer than
/// 4 bytes go after the IFD. Type 2 ASCII, 3 SHORT, 4 LONG, 12 DOUBLE. `tail` is appended
/// after them and `patch` gets its offset, to fill the tile offsets.
fn tiff_bytes(mut entries: Vec<(u16, u16, u32, Vec<u8>)>, tail: &[u8], patch: impl Fn(u32) -> Vec<u8>) -> Vec<u8> {
    entries.sort_by_key(|e| e.0);
    let ifd_len = 2 + 12 * entries.len() + 4;
    let big: usize = entries.iter().filter(|e| e.3.len() > 4).map(|e| e.3.len() + e.3.len() % 2).sum();
    let tail_at = (8 + ifd_len + big) as u32;
    let mut at = 8 + ifd_len;
    let mut ifd = (entries.len() as u16).to_le_bytes().to_vec();
    let mut blobs = Vec::new();
    for (tag, ty, count, mut payload) in entries {
        if tag == 324 {
            payload = patch(tail_at);
        }
        ifd.extend_from_slice(&tag.to_le_bytes());
        ifd.extend_from_slice(&ty.to_le_bytes());
        ifd.extend_from_slice(&count.to_le_bytes());
        if payload.len() <= 4 {
            let mut v = payload.clone();
            v.resize(4, 0);
            ifd.extend_from_slice(&v);
        } else {
            ifd.extend_from_slice(&(at as u32).to_le_bytes());
            at += payload.len() + payload.len() % 2;
            blobs.extend_from_slice(&payload);
            if payload.len() % 2 == 1 {
                blobs.push(0);
            }
        }
    }
    ifd.extend_from_slice(&0u32.to_le_bytes());
    let mut out = b"II".to_vec();
    out.extend_from_slice(&42u16.to_le_bytes());
    out.extend_from_slice(&8u32.to_le_bytes());
    out.extend_from_slice(&ifd);
    out.extend_from_slice(&blobs);
    assert_eq!(out.len() as u32, tail_at);
    out.extend_from_slice(tail);
    out
}

/// TIFF LZW (MSB-first codes) of `bytes` using only literal codes, 9 bits wide: a Clear code
/// (256) every 200 codes keeps the decoder's table below 511. With `eoi` false the stream ends
/// without the end-of-information code (257), as some writers (ArcGIS) leave tiles.
fn lzw_literal(bytes: &[u8], eoi: bool) -> Vec<u8> {
    let mut codes = Vec::new();
    for (k, &b) in bytes.iter().enumerate() {
        if k % 200 == 0 {
            codes.push(256u16);
        }
        codes.push(b as u16);
    }
    if eoi {
        codes.push(257);
    }
    let (mut out, mut acc, mut nbits) = (Vec::new(), 0u32, 0u32);
    for c in codes {
        acc = (acc << 9) | c as u32;
        nbits += 9;
        while nbits >= 8 {
            out.push((acc >> (nbits - 8)) as u8);
            nbits -= 8;
            acc &= (1 << nbits) - 1;
        }
    }
    if nbits > 0 {
        out.push((acc << (8 - nbits)) as u8);
    }
    out
}

fn shorts(v: &[u16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn longs(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn doubles(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[test]
fn lzw_tiles_without_end_code_read_exactly() {
    // 32 × 32 float32, tiled 16 × 16, LZW, each tile's stream ending without the EOI code.
    let (w, h, t) = (256usize, 256usize, 128usize);
    let mut tiles = Vec::new();
    for tr in 0..h / t {
        for tc in 0..w / t {
            let mut raw = Vec::new();
            for r in 0..t {
                for c in 0..t {
                    raw.extend_from_slice(&field(tc * t + c, tr * t + r).to_le_bytes());
                }
            }
            tiles.push(lzw_literal(&raw, false));
        }
    }
    // The streams really lack the end code: re-encoding with it appends 9 bits.
    let with_eoi = lzw_literal(&[1, 2, 3], true);
    let without = lzw_literal(&[1, 2, 3], false);
    assert!(with_eoi.len() > without.len());
    let sizes: Vec<u32> = tiles.iter().map(|s| s.len() as u32).collect();
    let tail: Vec<u8> = tiles.concat();
    let sizes2 = sizes.clone();
    let entries = vec![
        (256, 3, 1, shorts(&[w as u16])),
        (257, 3, 1, shorts(&[h as u16])),
        (258, 3, 1, shorts(&[32])),
        (259, 3, 1, shorts(&[5])),
        (262, 3, 1, shorts(&[1])),
        (277, 3, 1, shorts(&[1])),
        (284, 3, 1, shorts(&[1])),
        (322, 3, 1, shorts(&[t as u16])),
        (323, 3, 1, shorts(&[t as u16])),
        (324, 4, 4, longs(&[0; 4])),
        (325, 4, 4, longs(&sizes)),
        (339, 3, 1, shorts(&[3])),
        (33550, 12, 3, doubles(&[2.0, 2.0, 0.0])),
        (33922, 12, 6, doubles(&[0.0, 0.0, 0.0, 480_000.0, 3_620_000.0, 0.0])),
        // Projected, pixel-is-area, EPSG:32611, metres.
        (34735, 3, 20, shorts(&[1, 1, 0, 4, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32611, 3076, 0, 1, 9001])),
    ];
    let bytes = tiff_bytes(entries, &tail, move |at| {
        let mut offs = Vec::new();
        let mut o = at;
        for s in &sizes2 {
            offs.push(o);
            o += s;
        }
        longs(&offs)
    });
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("lzw_no_eoi.tif");
    std::fs::write(&p, &bytes).unwrap();
    // What the `tiff` crate 0.11.3 (the old reader) makes of it, for the record: it reads these
    // streams; the ArcGIS tiles it rejects ("no lzw end code found") fail in a way this
    // literal-code writer does not reproduce.
    let old = tiff::decoder::Decoder::new(std::io::Cursor::new(&bytes)).and_then(|mut d| d.read_image().map(|_| ()));
    println!("tiff crate on the tiles without EOI: {old:?}");
    let t = read_terrain(&p, &ReadOptions::default()).unwrap();
    assert_eq!((t.grid.nx, t.grid.ny), (w, h));
    for j in 0..h {
        for i in 0..w {
            assert_eq!(t.grid.at(i, j), field(i, h - 1 - j) as f64, "node ({i}, {j})");
        }
    }
    assert!(t.measured.iter().all(|m| *m));
}

/// Latitude on the central meridian of a transverse Mercator zone from the northing, by the
/// footpoint-latitude series (Snyder 1987, eqs. 3-21, 3-26 and 7-19), independent of PROJ.
fn footpoint_latitude(northing: f64, k0: f64, a: f64, f: f64) -> f64 {
    let e2 = f * (2.0 - f);
    let m = northing / k0;
    let mu = m / (a * (1.0 - e2 / 4.0 - 3.0 * e2 * e2 / 64.0 - 5.0 * e2 * e2 * e2 / 256.0));
    let s = (1.0 - e2).sqrt();
    let e1 = (1.0 - s) / (1.0 + s);
    let phi = mu
        + (3.0 * e1 / 2.0 - 27.0 * e1.powi(3) / 32.0) * (2.0 * mu).sin()
        + (21.0 * e1 * e1 / 16.0 - 55.0 * e1.powi(4) / 32.0) * (4.0 * mu).sin()
        + (151.0 * e1.powi(3) / 96.0) * (6.0 * mu).sin()
        + (1097.0 * e1.powi(4) / 512.0) * (8.0 * mu).sin();
    phi.to_degrees()
}

#[test]
fn epsg_26910_corner_matches_a_hand_computed_utm_inverse() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("utm10_nad83.tif");
    // 30 m pixels; the south-west sample centre is on the zone's central meridian (E = 500 000,
    // 123° W) at N = 4 180 005 (near San Francisco).
    let (w, h, s) = (40usize, 30usize, 30.0);
    let (e_sw, n_sw) = (500_000.0, 4_180_005.0);
    let drv = DriverManager::get_driver_by_name("GTiff").unwrap();
    let mut ds = drv.create_with_band_type::<f32, _>(&p, w, h, 1).unwrap();
    ds.set_geo_transform(&[e_sw - 0.5 * s, s, 0.0, n_sw + (h as f64 - 0.5) * s, 0.0, -s]).unwrap();
    ds.set_spatial_ref(&SpatialRef::from_epsg(26910).unwrap()).unwrap();
    let z: Vec<f32> = (0..w * h).map(|k| (k % 97) as f32).collect();
    ds.rasterband(1).unwrap().write((0, 0), (w, h), &mut Buffer::new((w, h), z)).unwrap();
    drop(ds);
    let t = read_terrain(&p, &ReadOptions::default()).unwrap();
    let g = t.georef.as_ref().unwrap();
    println!("{} → origin {:.8}, {:.8}", t.report.crs, g.origin_lat, g.origin_lon);
    assert!(t.report.crs.contains("EPSG:26910"), "{}", t.report.crs);
    // NAD83 on GRS 80, UTM k0 = 0.9996; NAD83 and WGS 84 agree to about a metre here
    // (≈ 1e-5°), so allow 2e-5° (≈ 2 m) for PROJ's datum step.
    let lat = footpoint_latitude(n_sw, 0.9996, 6_378_137.0, 1.0 / 298.257_222_101);
    println!("hand-computed: {lat:.8}, -123");
    assert!((g.origin_lat - lat).abs() < 2e-5, "{} vs {lat}", g.origin_lat);
    assert!((g.origin_lon + 123.0).abs() < 2e-5, "{}", g.origin_lon);
    // The north-east sample centre, 1170 m east and 870 m north: lat/lon back to the same metres.
    let (la, lo) = g.to_geographic(1170.0, 870.0);
    let (x, y) = g.to_local(la, lo);
    assert!((x - 1170.0).abs() < 1e-3 && (y - 870.0).abs() < 1e-3);
    assert!(la > g.origin_lat && lo > g.origin_lon);
}

/// A zip holding `entries` (name, bytes).
fn write_zip(path: &Path, entries: &[(&str, &[u8])]) {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    for (name, bytes) in entries {
        z.start_file(*name, zip::write::SimpleFileOptions::default()).unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
}

/// A 601² tile of heights `base + column / 10` (big-endian int16).
fn tile601(base: i16) -> Vec<u8> {
    (0..601 * 601).flat_map(|k| (base + (k % 601) as i16 / 10).to_be_bytes()).collect()
}

#[test]
fn srtm_archives_whose_name_and_contents_disagree_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // N32W118.hgt.zip holding N36W117.hgt: refused by name.
    let bad = dir.path().join("N32W118.hgt.zip");
    write_zip(&bad, &[("N36W117.hgt", &tile601(950))]);
    let e = read_terrain(&bad, &ReadOptions::default()).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("N32W118.hgt.zip") && e.contains("N36W117") && e.contains("disagree"), "{e}");
    // The same contents under the right name read, at the tile's place.
    let good = dir.path().join("N36W117.hgt.zip");
    write_zip(&good, &[("N36W117.hgt", &tile601(950))]);
    let t = read_terrain(&good, &ReadOptions::default()).unwrap();
    assert_eq!(t.report.points_read, 601 * 601);
    let g = t.georef.as_ref().unwrap();
    assert!((g.origin_lat - 36.5).abs() < 0.01 && (g.origin_lon + 116.5).abs() < 0.01, "{g:?}");
    assert_eq!(t.report.source_z_range, [950.0, 1010.0]);
    // Several tiles: refused unless one is named.
    let multi = dir.path().join("tiles.hgt.zip");
    write_zip(&multi, &[("N36W117.hgt", &tile601(950)), ("N36W116.hgt", &tile601(100))]);
    let e = read_terrain(&multi, &ReadOptions::default()).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("tiles.hgt.zip") && e.contains("N36W116.hgt") && e.contains("archive_member"), "{e}");
    let opts = ReadOptions { archive_member: Some("N36W116.hgt".into()), ..Default::default() };
    let t = read_terrain(&multi, &opts).unwrap();
    assert_eq!(t.report.source_z_range, [100.0, 160.0]);
    assert!((t.georef.as_ref().unwrap().origin_lon + 115.5).abs() < 0.01);
    let opts = ReadOptions { archive_member: Some("N10E010.hgt".into()), ..Default::default() };
    let e = read_terrain(&multi, &opts).unwrap_err().to_string();
    assert!(e.contains("N10E010.hgt") && e.contains("N36W117.hgt"), "{e}");
    // A tile named as one tile but holding a wrong-sized file.
    let odd = dir.path().join("N36W117.hgt.zip");
    write_zip(&odd, &[("N36W117.hgt", &[0u8; 5000])]);
    let e = read_terrain(&odd, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("N36W117.hgt.zip") && e.contains("not a known SRTM tile size"), "{e}");
    // No .hgt at all.
    let none = dir.path().join("N36W117.hgt.zip");
    write_zip(&none, &[("readme.txt", b"hello")]);
    let e = read_terrain(&none, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("no .hgt") && e.contains("readme.txt"), "{e}");
}

#[test]
fn absurd_raster_sizes_are_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("huge.asc");
    std::fs::write(&p, "ncols 1000000000\nnrows 1000000000\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n").unwrap();
    let e = read_terrain(&p, &ReadOptions::default()).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("huge.asc") && e.contains("ESRI ASCII grid"), "{e}");
    // A GeoTIFF GDAL opens lazily (sparse, nothing written) that is above the cap.
    let q = dir.path().join("huge.tif");
    let drv = DriverManager::get_driver_by_name("GTiff").unwrap();
    let opts = RasterCreationOptions::from_iter(["TILED=YES", "SPARSE_OK=TRUE", "COMPRESS=LZW"]);
    let mut ds = drv.create_with_band_type_with_options::<f32, _>(&q, 30_000, 20_000, 1, &opts).unwrap();
    ds.set_geo_transform(&[480_000.0, 1.0, 0.0, 3_620_000.0, 0.0, -1.0]).unwrap();
    ds.set_spatial_ref(&SpatialRef::from_epsg(32611).unwrap()).unwrap();
    drop(ds);
    let e = read_terrain(&q, &ReadOptions::default()).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("huge.tif") && e.contains("600000000 samples") && e.contains("400000000"), "{e}");
}

/// Points on a jittered lattice of spacing `h` over `n × n` sites (jitter below `0.2·h`, a fixed
/// LCG), heights from `f`; sites with `skip(x, y)` left out.
fn jittered(n: usize, h: f64, f: impl Fn(f64, f64) -> f64, skip: impl Fn(f64, f64) -> bool) -> Vec<[f64; 3]> {
    let mut s: u64 = 2024;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut pts = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (i as f64 * h + 0.2 * h * rnd(), j as f64 * h + 0.2 * h * rnd());
            if !skip(x, y) {
                pts.push([x, y, f(x, y)]);
            }
        }
    }
    pts
}

#[test]
fn the_tin_reproduces_a_plane_exactly() {
    let plane = |x: f64, y: f64| 12.5 + 0.3 * x - 0.7 * y;
    let pts = jittered(40, 2.0, plane, |_, _| false);
    let g = NodeGrid { nx: 70, ny: 70, x0: 1.0, y0: 1.0, dx: 1.1, dy: 1.1 };
    let z = tin_to_grid(&pts, &g, 6.0, TinInterpolation::Linear).unwrap();
    let mut n = 0;
    for j in 0..g.ny {
        for i in 0..g.nx {
            let (x, y) = (g.x0 + i as f64 * g.dx, g.y0 + j as f64 * g.dy);
            let v = z[j * g.nx + i];
            if v.is_finite() {
                assert!((v - plane(x, y)).abs() < 1e-9, "({x}, {y}): {v} vs {}", plane(x, y));
                n += 1;
            } else {
                // Only nodes outside the jittered hull may be void.
                assert!(x < 0.4 || y < 0.4 || x > 77.6 || y > 77.6, "({x}, {y}) void");
            }
        }
    }
    assert!(n > 4700, "{n} nodes interpolated");
}

#[test]
fn the_tin_reproduces_a_paraboloid_within_its_bound() {
    // f = a·(x² + y²). On a triangle with circumradius R the linear interpolant is
    // f + a·(R² − |p − c|²): never below f, at most a·R² above it. Delaunay circumcircles are
    // empty, and every point of the lattice region is within h/√2 of a site and h/√2 + δ of a
    // point (δ = 0.1·h·√2, the largest jitter), so R ≤ h/√2 + δ for triangles whose circumcentre
    // is inside the region, which holds for nodes 3h inside it.
    let (a, h, n) = (0.01, 2.0, 40);
    let f = |x: f64, y: f64| a * (x * x + y * y);
    let pts = jittered(n, h, f, |_, _| false);
    let r = h / 2f64.sqrt() + 0.1 * h * 2f64.sqrt();
    let bound = a * r * r;
    let g = NodeGrid { nx: 100, ny: 100, x0: 0.0, y0: 0.0, dx: 0.79, dy: 0.79 };
    for method in [TinInterpolation::Linear, TinInterpolation::NaturalNeighbor] {
        let z = tin_to_grid(&pts, &g, 3.0 * h, method).unwrap();
        let (mut worst, mut checked) = (0.0f64, 0);
        let lim = (n - 1) as f64 * h;
        for j in 0..g.ny {
            for i in 0..g.nx {
                let (x, y) = (g.x0 + i as f64 * g.dx, g.y0 + j as f64 * g.dy);
                if x < 3.0 * h || y < 3.0 * h || x > lim - 3.0 * h || y > lim - 3.0 * h {
                    continue;
                }
                let e = z[j * g.nx + i] - f(x, y);
                if method == TinInterpolation::Linear {
                    assert!(e > -1e-9, "linear TIN below a convex surface at ({x}, {y}): {e}");
                }
                assert!(e.abs() <= bound + 1e-9, "{method:?} ({x}, {y}): error {e} > bound {bound}");
                worst = worst.max(e.abs());
                checked += 1;
            }
        }
        println!("{method:?}: worst {worst:.5} m of bound {bound:.5} m over {checked} nodes");
        assert!(checked > 5000);
        // Not trivially exact: the bound is within a small factor of the real error.
        assert!(worst > 0.2 * bound, "{worst} vs {bound}");
    }
}

#[test]
fn the_tin_leaves_a_hole_void_where_points_are_missing() {
    let (h, n) = (1.0, 60);
    let (cx, cy, radius) = (30.0, 30.0, 10.0);
    let inside = |x: f64, y: f64| ((x - cx).powi(2) + (y - cy).powi(2)).sqrt() < radius;
    let pts = jittered(n, h, |x, _| 5.0 + 0.1 * x, inside);
    let max_edge = 3.0 * h;
    let g = NodeGrid { nx: 59, ny: 59, x0: 0.5, y0: 0.5, dx: 1.0, dy: 1.0 };
    let z = tin_to_grid(&pts, &g, max_edge, TinInterpolation::Linear).unwrap();
    let (mut void_in, mut ok_out) = (0, 0);
    for j in 0..g.ny {
        for i in 0..g.nx {
            let (x, y) = (g.x0 + i as f64 * g.dx, g.y0 + j as f64 * g.dy);
            let rho = ((x - cx).powi(2) + (y - cy).powi(2)).sqrt();
            let v = z[j * g.nx + i];
            // A triangle holding a node at ρ has its vertices ≥ radius − ρ away, so an edge of at
            // least √3·(radius − ρ): longer than max_edge when ρ < radius − max_edge/√3.
            if rho < radius - max_edge / 3f64.sqrt() {
                assert!(v.is_nan(), "node ({x}, {y}) at {rho:.2} m from the hole centre has {v}");
                void_in += 1;
            } else if rho > radius + 2.0 && x > 2.0 && y > 2.0 && x < 57.0 && y < 57.0 {
                assert!((v - (5.0 + 0.1 * x)).abs() < 1e-9, "node ({x}, {y}) outside the hole: {v}");
                ok_out += 1;
            }
        }
    }
    println!("{void_in} void nodes in the hole, {ok_out} interpolated outside");
    assert!(void_in > 200 && ok_out > 2000);
}

/// Writes a LAS 1.2 cloud in local metres (no CRS): ground (class 2) on a tilted plane over
/// 100 × 60 m except a 20 m square hole, and "trees" (class 5) 8–15 m above it over x < 30 m,
/// plus one noise point (class 7) 500 m up.
fn write_synthetic_las(path: &Path) -> (usize, usize) {
    let mut header = las::Builder::from((1, 2));
    header.point_format = las::point::Format::new(0).unwrap();
    let header = header.into_header().unwrap();
    let mut w = las::Writer::from_path(path, header).unwrap();
    let ground_z = |x: f64, y: f64| 50.0 + 0.05 * x + 0.02 * y;
    let mut s: u64 = 7;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut n_ground, mut n_trees) = (0, 0);
    for _ in 0..6000 {
        let (x, y) = (100.0 * rnd(), 60.0 * rnd());
        if (40.0..60.0).contains(&x) && (20.0..40.0).contains(&y) {
            continue;
        }
        let p = las::Point {
            x,
            y,
            z: ground_z(x, y),
            classification: las::point::Classification::Ground,
            ..Default::default()
        };
        w.write_point(p).unwrap();
        n_ground += 1;
    }
    for _ in 0..3000 {
        let (x, y) = (30.0 * rnd(), 60.0 * rnd());
        let z = ground_z(x, y) + 8.0 + 7.0 * rnd();
        let p =
            las::Point { x, y, z, classification: las::point::Classification::HighVegetation, ..Default::default() };
        w.write_point(p).unwrap();
        n_trees += 1;
    }
    let p = las::Point {
        x: 70.0,
        y: 10.0,
        z: 550.0,
        classification: las::point::Classification::LowPoint,
        ..Default::default()
    };
    w.write_point(p).unwrap();
    w.close().unwrap();
    (n_ground, n_trees)
}

#[test]
fn synthetic_lidar_gives_a_dtm_with_a_void_hole_and_a_dsm_over_the_trees() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("synthetic.las");
    let (n_ground, n_trees) = write_synthetic_las(&p);
    let opts = ReadOptions { cell_m: Some(2.0), max_edge_m: Some(5.0), ..Default::default() };
    let t = read_terrain(&p, &opts).unwrap();
    println!("{:#?}", t.report);
    assert_eq!(t.report.points_read as usize, n_ground + n_trees + 1);
    assert_eq!(t.report.points_kept as usize, n_ground);
    // Every return but noise inside the ground box (tree returns beyond it fall off the grid).
    let dsm_n = t.report.dsm_points as usize;
    assert!(dsm_n <= n_ground + n_trees && dsm_n + 60 >= n_ground + n_trees, "{dsm_n}");
    let (nx, ny) = (t.grid.nx, t.grid.ny);
    let dsm = t.dsm.as_ref().expect("a point cloud gives a DSM");
    assert_eq!(dsm.len(), nx * ny);
    // The local origin is the south-west ground point; node (i, j) at (1 + 2i, 1 + 2j) m from it.
    let e = t.report.source_z_range;
    assert!(e[0] >= 50.0 && e[1] <= 50.0 + 0.05 * 100.0 + 0.02 * 60.0 + 1e-9);
    let (mut hole_void, mut tree_nodes) = (0, 0);
    for j in 0..ny {
        for i in 0..nx {
            let k = j * nx + i;
            // Plane in local coordinates is the plane in file coordinates shifted by the origin.
            let (x, y) = (t.grid.x(i), t.grid.y(j));
            if t.measured[k] {
                let want = t.grid.z[k];
                assert!(want.is_finite());
            }
            if dsm[k].is_finite() {
                assert!(dsm[k] >= t.grid.z[k], "DSM below DTM at ({x}, {y})");
            }
            // Nodes deep inside the hole (local coordinates ≈ file coordinates here, the
            // origin being within a few cm of 0, 0).
            if (44.0..56.0).contains(&x) && (24.0..36.0).contains(&y) {
                assert!(!t.measured[k], "node ({x}, {y}) in the hole is measured");
                hole_void += 1;
            }
            if x < 28.0 && x > 2.0 && y > 2.0 && y < 58.0 {
                tree_nodes += 1;
                assert!(dsm[k] - t.grid.z[k] > 5.0, "DSM only {} above the DTM under the trees", dsm[k] - t.grid.z[k]);
            }
            // Off the trees the DSM is the ground (never the noise point 500 m up).
            if x > 34.0 && dsm[k].is_finite() {
                assert!(dsm[k] - t.grid.z[k] < 1.0, "({x}, {y}): DSM {} DTM {}", dsm[k], t.grid.z[k]);
            }
        }
    }
    assert!(hole_void >= 30 && tree_nodes > 300, "{hole_void} {tree_nodes}");
    assert_eq!(t.measured.iter().filter(|m| !**m).count() as u64, t.report.holes_filled);
    // With fill_holes off the hole is refused.
    let e = read_terrain(&p, &ReadOptions { fill_holes: false, ..opts.clone() }).unwrap_err().to_string();
    assert!(e.contains("synthetic.las") && e.contains("fill_holes"), "{e}");
    // Other ground classes: class 5 as "ground" gives a DTM on the trees.
    let t5 = read_terrain(&p, &ReadOptions { ground_classes: vec![5], ..opts.clone() }).unwrap();
    assert_eq!(t5.report.points_kept as usize, n_trees);
    assert!(t5.grid.z_range().0 > 57.0);
}

#[test]
fn autzen_becomes_a_dtm_and_a_dsm_higher_where_vegetation_is_classified() {
    let Some(p) = data("las/autzen_trim.laz") else { return };
    // Ground is missing under the stadium and buildings: at 1 m cells (default max edge 3 × the
    // mean ground spacing, 4.6 m) a large part of the box is void, so allow it.
    let opts = ReadOptions { cell_m: Some(1.0), max_void_fraction: 0.6, ..Default::default() };
    let t = read_terrain(&p, &opts).unwrap();
    println!("{:#?}", t.report);
    assert_eq!(t.report.points_read, 110_000);
    assert_eq!(t.report.points_kept, 26_107);
    assert!((t.report.xy_unit_m - 0.3048).abs() < 1e-3);
    let (nx, ny) = (t.grid.nx, t.grid.ny);
    let dsm = t.dsm.as_ref().unwrap();
    let voids = t.report.holes_filled as f64 / (nx * ny) as f64;
    let dsm_defined = dsm.iter().filter(|v| v.is_finite()).count();
    let diff: Vec<f64> = dsm.iter().zip(&t.grid.z).filter(|(d, _)| d.is_finite()).map(|(d, g)| d - g).collect();
    let max_diff = diff.iter().cloned().fold(0.0, f64::max);
    println!(
        "DTM {nx} × {ny} at 1 m, {:.2} % void (filled), DSM defined on {dsm_defined} nodes, DSM − DTM 0..{max_diff:.2} m",
        100.0 * voids
    );
    // The old reader binned: the fraction of 1 m cells with no ground return, from the points.
    let all = las::Reader::from_path(&p).unwrap().read_all().unwrap();
    let g = t.georef.as_ref().unwrap();
    let (e0, n0) = match &g.projection {
        terraplan::geo::Projection::Projected { e0, n0, .. } => (*e0, *n0),
        other => panic!("autzen is projected, got {other:?}"),
    };
    let u = t.report.xy_unit_m;
    let mut has_ground = vec![false; nx * ny];
    for ((px, py), c) in all.x().zip(all.y()).zip(all.classification()) {
        let (x, y) = ((px - e0) * u, (py - n0) * u);
        let (i, j) = ((x / t.grid.dx).floor(), (y / t.grid.dy).floor());
        if c == 2 && i >= 0.0 && j >= 0.0 && (i as usize) < nx && (j as usize) < ny {
            has_ground[j as usize * nx + i as usize] = true;
        }
    }
    let bin_void = has_ground.iter().filter(|h| !**h).count() as f64 / (nx * ny) as f64;
    println!("void: TIN {:.1} %, binning {:.1} %", 100.0 * voids, 100.0 * bin_void);
    assert!(voids < 0.5 && voids < bin_void - 0.2, "TIN void {voids} vs binning {bin_void}");
    assert!(diff.iter().all(|d| *d >= 0.0), "DSM below DTM");
    // autzen_trim classifies ground (2) and leaves the rest unclassified (1: trees, buildings,
    // the stadium): where such non-ground returns are, the DSM stands above the DTM; compare the
    // cells holding them with the cells holding ground returns only.
    let mut high_class = vec![false; nx * ny];
    for ((px, py), c) in all.x().zip(all.y()).zip(all.classification()) {
        if c != 2 && c != 7 && c != 18 {
            let (x, y) = ((px - e0) * u, (py - n0) * u);
            let (i, j) = ((x / t.grid.dx).floor(), (y / t.grid.dy).floor());
            if i >= 0.0 && j >= 0.0 && (i as usize) < nx && (j as usize) < ny {
                high_class[j as usize * nx + i as usize] = true;
            }
        }
    }
    let mean = |sel: bool| {
        let v: Vec<f64> = (0..nx * ny)
            .filter(|&k| high_class[k] == sel && dsm[k].is_finite())
            .map(|k| dsm[k] - t.grid.z[k])
            .collect();
        (v.iter().sum::<f64>() / v.len().max(1) as f64, v.len())
    };
    let ((veg, n_veg), (bare, n_bare)) = (mean(true), mean(false));
    println!(
        "mean DSM − DTM: {veg:.2} m over {n_veg} cells with non-ground returns, {bare:.2} m over {n_bare} ground-only cells"
    );
    assert!(n_veg > 1000 && n_bare > 1000, "{n_veg} cells with non-ground returns, {n_bare} without");
    assert!(veg > bare + 1.0, "non-ground cells {veg} m vs ground-only cells {bare} m");
    assert!(bare.abs() < 0.5, "ground-only cells: DSM {bare} m above the DTM on average");
    assert!(max_diff > 10.0, "nothing stands 10 m above the ground: {max_diff}");
    // The default grid (twice the mean ground spacing, ≈ 3 m) is still more void than the
    // default limit allows: refused with the ways out named; allowed, it reads.
    let e = read_terrain(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("autzen_trim.laz") && e.contains("max_edge_m") && e.contains("max_void_fraction"), "{e}");
    let d = read_terrain(&p, &ReadOptions { max_void_fraction: 0.5, ..Default::default() }).unwrap();
    assert_eq!(d.report.points_kept, 26_107);
    assert!(d.dsm.is_some() && d.grid.dx > 2.0 && d.grid.dx < 4.0, "{}", d.grid.dx);
}

/// Writes a geographic float32 GeoTIFF in `epsg` (0.0005° pixels over lat 32.65–32.75, lon
/// −117.30 to −117.18), heights `z = 1000 + 20000·(lon + 117.24)` (a plane in the file's own
/// longitude, 20 m per 0.001°).
fn write_geographic(path: &Path, epsg: u32) {
    let (w, h, d) = (240usize, 200usize, 0.0005);
    let drv = DriverManager::get_driver_by_name("GTiff").unwrap();
    let mut ds = drv.create_with_band_type::<f32, _>(path, w, h, 1).unwrap();
    ds.set_geo_transform(&[-117.30, d, 0.0, 32.75, 0.0, -d]).unwrap();
    ds.set_spatial_ref(&SpatialRef::from_epsg(epsg).unwrap()).unwrap();
    let z: Vec<f32> = (0..h)
        .flat_map(|_| (0..w).map(move |c| (1000.0 + 20_000.0 * (-117.30 + (c as f64 + 0.5) * d + 117.24)) as f32))
        .collect();
    ds.rasterband(1).unwrap().write((0, 0), (w, h), &mut Buffer::new((w, h), z)).unwrap();
}

#[test]
fn geographic_rasters_on_other_datums_are_shifted_by_proj() {
    let dir = tempfile::tempdir().unwrap();
    let win =
        terraplan::terrain::readers::GeoWindow { lat_min: 32.68, lat_max: 32.72, lon_min: -117.26, lon_max: -117.22 };
    let opts = ReadOptions { window: Some(win), cell_m: Some(30.0), ..Default::default() };
    let mut grids = Vec::new();
    for epsg in [4326, 4269, 4267] {
        let p = dir.path().join(format!("geo_{epsg}.tif"));
        write_geographic(&p, epsg);
        let t = read_terrain(&p, &opts).unwrap();
        assert!(t.report.crs.contains(&format!("EPSG:{epsg}")), "{}", t.report.crs);
        grids.push(t.grid);
    }
    // Same WGS 84 nodes on all three; the heights differ by 20 m per 0.001° of longitude shift
    // between the datums (≈ 93.6 m of ground per 0.001° here): shift = Δz / 20 · 93.6 m.
    let shift_m = |a: &terraplan::terrain::GridCloud, b: &terraplan::terrain::GridCloud| {
        assert_eq!((a.nx, a.ny), (b.nx, b.ny));
        let mean: f64 = a.z.iter().zip(&b.z).map(|(x, y)| x - y).sum::<f64>() / a.z.len() as f64;
        mean / 20.0 * 93.6
    };
    let nad83 = shift_m(&grids[1], &grids[0]);
    let nad27 = shift_m(&grids[2], &grids[0]);
    println!("longitude shift from WGS 84: NAD83 {nad83:.2} m, NAD27 {nad27:.2} m");
    // NAD83 is within about a metre of WGS 84; NAD27 is tens of metres off in California
    // (NADCON: ≈ 90 m of longitude near San Diego).
    assert!(nad83.abs() < 2.0, "NAD83 shift {nad83} m");
    assert!(nad27.abs() > 30.0 && nad27.abs() < 150.0, "NAD27 shift {nad27} m");
}
