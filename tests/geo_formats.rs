//! GeoTIFF, XYZ/CSV and ESRI ASCII grid readers on files written here (analytic heights, so the
//! grid can be checked node by node), plus a GeoTIFF copy of the real Point Loma window.

use std::io::Read;
use std::path::{Path, PathBuf};

use tiff::encoder::{TiffEncoder, colortype};
use tiff::tags::Tag;

use terraplan::terrain::readers::{GeoWindow, ReadOptions, TerrainFormat, read_terrain};

/// GeoKey directory entries (id, value) of short keys.
fn geokeys(keys: &[(u16, u16)]) -> Vec<u16> {
    let mut v = vec![1, 1, 0, keys.len() as u16];
    for &(id, val) in keys {
        v.extend_from_slice(&[id, 0, 1, val]);
    }
    v
}

enum Samples<'a> {
    I16(&'a [i16]),
    F32(&'a [f32]),
}

/// Writes a one-band GeoTIFF.
#[allow(clippy::too_many_arguments)]
fn write_geotiff(
    path: &Path,
    w: u32,
    h: u32,
    data: Samples,
    scale: [f64; 2],
    tie: [f64; 2],
    keys: &[(u16, u16)],
    nodata: Option<&str>,
) {
    let f = std::fs::File::create(path).unwrap();
    let mut enc = TiffEncoder::new(std::io::BufWriter::new(f)).unwrap();
    let dir = geokeys(keys);
    macro_rules! tags {
        ($img:expr) => {{
            $img.encoder().write_tag(Tag::ModelPixelScaleTag, &[scale[0], scale[1], 0.0][..]).unwrap();
            $img.encoder().write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, tie[0], tie[1], 0.0][..]).unwrap();
            if !keys.is_empty() {
                $img.encoder().write_tag(Tag::GeoKeyDirectoryTag, &dir[..]).unwrap();
            }
            if let Some(nd) = nodata {
                $img.encoder().write_tag(Tag::GdalNodata, nd).unwrap();
            }
        }};
    }
    match data {
        Samples::I16(d) => {
            let mut img = enc.new_image::<colortype::GrayI16>(w, h).unwrap();
            tags!(img);
            img.write_data(d).unwrap();
        }
        Samples::F32(d) => {
            let mut img = enc.new_image::<colortype::Gray32Float>(w, h).unwrap();
            tags!(img);
            img.write_data(d).unwrap();
        }
    }
}

/// An analytic height field in degrees: a tilted plane, exact under bilinear resampling.
fn plane_deg(lat: f64, lon: f64) -> f64 {
    100.0 + 2000.0 * (lat - 32.7) + 1000.0 * (lon + 117.24)
}

#[test]
fn geographic_int16_geotiff_with_nodata() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("dem_geo.tif");
    // 0.001° pixels (pixel-is-area) over 32.65..32.75 N, −117.30..−117.18 E.
    let (w, h, d) = (120u32, 100u32, 0.001);
    let (lon_w, lat_n) = (-117.30, 32.75);
    let mut z = Vec::new();
    for r in 0..h {
        for c in 0..w {
            let lat = lat_n - (r as f64 + 0.5) * d;
            let lon = lon_w + (c as f64 + 0.5) * d;
            z.push(if (r, c) == (50, 60) { -9999 } else { plane_deg(lat, lon).round() as i16 });
        }
    }
    write_geotiff(
        &p,
        w,
        h,
        Samples::I16(&z),
        [d, d],
        [lon_w, lat_n],
        &[(1024, 2), (1025, 1), (2048, 4326)],
        Some("-9999"),
    );
    let win = GeoWindow { lat_min: 32.66, lat_max: 32.74, lon_min: -117.28, lon_max: -117.20 };
    let t = read_terrain(&p, &ReadOptions { window: Some(win), cell_m: Some(40.0), ..Default::default() }).unwrap();
    println!("{:#?}", t.report);
    assert_eq!(t.report.format, TerrainFormat::GeoTiff);
    assert_eq!(t.report.voids_in_source, 1);
    // One void pixel (≈ 93 × 111 m) touches the bilinear stencils of ≈ 5 × 5 nodes at 40 m.
    assert!(t.grid.filled > 0 && t.grid.filled < 40, "filled {}", t.grid.filled);
    assert_eq!(t.grid.dx, 40.0);
    let g = t.georef.as_ref().unwrap();
    let mut worst: f64 = 0.0;
    for j in 0..t.grid.ny {
        for i in 0..t.grid.nx {
            if !t.measured[j * t.grid.nx + i] {
                continue;
            }
            let (lat, lon) = g.to_geographic(t.grid.x(i), t.grid.y(j));
            worst = worst.max((t.grid.at(i, j) - plane_deg(lat, lon)).abs());
        }
    }
    println!("worst |Δz| on measured nodes: {worst:.3} m");
    assert!(worst < 0.6, "{worst}");
    // Unknown CRS: an EPSG code the tables lack, and no GeoKeys at all.
    let q = dir.path().join("dem_unknown.tif");
    write_geotiff(&q, w, h, Samples::I16(&z), [d, d], [lon_w, lat_n], &[(1024, 1), (3072, 1025)], None);
    let e = read_terrain(&q, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("dem_unknown.tif") && e.contains("unknown CRS") && e.contains("1025"), "{e}");
    write_geotiff(&q, w, h, Samples::I16(&z), [d, d], [lon_w, lat_n], &[], None);
    let e = read_terrain(&q, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("dem_unknown.tif") && e.contains("unknown CRS"), "{e}");
    // …unless the user names it. This file has no nodata tag, so its −9999 sample is refused as a
    // height (outside read.z_limits_m) until read.nodata names it.
    let named = ReadOptions { crs: Some("EPSG:4326".into()), window: Some(win), ..Default::default() };
    let e = read_terrain(&q, &named).unwrap_err().to_string();
    assert!(e.contains("-9999") && e.contains("read.nodata"), "{e}");
    let t2 = read_terrain(&q, &ReadOptions { nodata: Some(-9999.0), ..named }).unwrap();
    assert!(t2.georef.is_some());
    assert_eq!(t2.report.voids_in_source, 1);
    // Window outside the raster.
    let far = GeoWindow { lat_min: 10.0, lat_max: 10.1, lon_min: 10.0, lon_max: 10.1 };
    let e = read_terrain(&p, &ReadOptions { window: Some(far), ..Default::default() }).unwrap_err().to_string();
    assert!(e.contains("dem_geo.tif") && e.contains("not inside the data"), "{e}");
    // Truncated and corrupt files.
    let bytes = std::fs::read(&p).unwrap();
    let cut = dir.path().join("dem_cut.tif");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let e = read_terrain(&cut, &ReadOptions::default()).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("dem_cut.tif"), "{e}");
    std::fs::write(&cut, b"not a tiff at all").unwrap();
    let e = read_terrain(&cut, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("dem_cut.tif") && e.contains("TIFF"), "{e}");
}

#[test]
fn projected_float32_geotiff_keeps_its_grid() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("dem_utm.tif");
    // UTM 11N (EPSG:32611), 30 m pixels, z = 0.01·E' + 0.02·N' in metres from the SW pixel centre.
    let (w, h, s) = (50u32, 40u32, 30.0);
    let (e_w, n_n) = (480_000.0, 3_620_000.0);
    let mut z = Vec::new();
    for r in 0..h {
        for c in 0..w {
            let (x, y) = (c as f64 * s, (h - 1 - r) as f64 * s);
            z.push((10.0 + 0.01 * x + 0.02 * y) as f32);
        }
    }
    z[5] = f32::NAN;
    write_geotiff(
        &p,
        w,
        h,
        Samples::F32(&z),
        [s, s],
        [e_w, n_n],
        &[(1024, 1), (1025, 1), (3072, 32611), (3076, 9001)],
        None,
    );
    let t = read_terrain(&p, &ReadOptions::default()).unwrap();
    println!("{:#?}", t.report);
    assert_eq!((t.grid.nx, t.grid.ny, t.grid.dx, t.grid.dy), (50, 40, 30.0, 30.0));
    assert_eq!(t.report.voids_in_source, 1);
    assert_eq!(t.grid.filled, 1);
    assert!(!t.measured[(h as usize - 1) * 50 + 5]);
    for j in 0..t.grid.ny {
        for i in 0..t.grid.nx {
            if t.measured[j * 50 + i] {
                let want = 10.0 + 0.01 * t.grid.x(i) + 0.02 * t.grid.y(j);
                assert!((t.grid.at(i, j) - want).abs() < 1e-3);
            }
        }
    }
    let g = t.georef.as_ref().unwrap();
    assert!(t.report.crs.contains("EPSG:32611"), "{}", t.report.crs);
    // The SW pixel centre (480015, 3618845) in UTM 11N is about 32.705° N, 117.213° W.
    println!("origin {} {}", g.origin_lat, g.origin_lon);
    assert!((g.origin_lat - 32.705).abs() < 0.01 && (g.origin_lon + 117.213).abs() < 0.01);
    let (lat, lon) = g.to_geographic(700.0, 900.0);
    let (x, y) = g.to_local(lat, lon);
    assert!((x - 700.0).abs() < 0.01 && (y - 900.0).abs() < 0.01);
    // A lat/lon window cuts the projected grid.
    let win = GeoWindow {
        lat_min: g.origin_lat + 0.002,
        lat_max: g.origin_lat + 0.008,
        lon_min: g.origin_lon + 0.002,
        lon_max: g.origin_lon + 0.01,
    };
    let c = read_terrain(&p, &ReadOptions { window: Some(win), ..Default::default() }).unwrap();
    assert!(c.grid.nx < 50 && c.grid.ny < 40 && c.grid.nx > 5, "{} × {}", c.grid.nx, c.grid.ny);
}

#[test]
fn point_loma_geotiff_copy_reads_like_the_srtm_tile() {
    let src = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/srtm/N32W118.hgt.zip"));
    if !src.exists() {
        println!("SKIPPED: {} not found", src.display());
        return;
    }
    let mut zip = zip::ZipArchive::new(std::fs::File::open(src).unwrap()).unwrap();
    let mut raw = Vec::new();
    zip.by_index(0).unwrap().read_to_end(&mut raw).unwrap();
    // Samples of rows/cols covering lat 32.65..32.77, lon −117.27..−117.21 (pixel-is-point).
    let n = 3601usize;
    let (r0, c0, rows, cols) = ((33.0f64 - 32.77) * 3600.0, (118.0f64 - 117.27) * 3600.0, 433usize, 217usize);
    let (r0, c0) = (r0.round() as usize, c0.round() as usize);
    let mut z = Vec::with_capacity(rows * cols);
    for r in r0..r0 + rows {
        for c in c0..c0 + cols {
            let k = 2 * (r * n + c);
            z.push(i16::from_be_bytes([raw[k], raw[k + 1]]) as f32);
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let p: PathBuf = dir.path().join("point_loma.tif");
    let d = 1.0 / 3600.0;
    let lon_w = -118.0 + c0 as f64 * d;
    let lat_n = 33.0 - r0 as f64 * d;
    write_geotiff(
        &p,
        cols as u32,
        rows as u32,
        Samples::F32(&z),
        [d, d],
        [lon_w, lat_n],
        &[(1024, 2), (1025, 2), (2048, 4326), (4096, 5773)],
        Some("-32768"),
    );
    let win = GeoWindow { lat_min: 32.66, lat_max: 32.76, lon_min: -117.26, lon_max: -117.22 };
    let tif = read_terrain(&p, &ReadOptions { window: Some(win), ..Default::default() }).unwrap();
    let hgt = read_terrain(src, &ReadOptions { window: Some(win), ..Default::default() }).unwrap();
    assert_eq!(tif.report.source_z_range, [-31.0, 127.0]);
    assert_eq!(tif.report.points_read, hgt.report.points_read);
    assert_eq!((tif.grid.nx, tif.grid.ny), (hgt.grid.nx, hgt.grid.ny));
    let worst = tif.grid.z.iter().zip(&hgt.grid.z).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-6, "GeoTIFF and SRTM differ by {worst} m");
    assert!(tif.report.vertical_datum.contains("EGM96"));
}

#[test]
fn xyz_and_csv_points_are_binned() {
    let dir = tempfile::tempdir().unwrap();
    // Scattered points (a fixed LCG) on z = 5 + 0.1 x − 0.05 y over 0..200 × 0..100 m, with a
    // hole where 120 < x < 150 and 40 < y < 70.
    let mut s: u64 = 12345;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    // Two corner points pin the bins to 0..200 × 0..100, so the hole is whole bins.
    let mut txt = String::from("# local metres\n0 0 5\n199.999 99.999 19.00005\n");
    let mut n = 2;
    while n < 4000 {
        let (x, y) = (200.0 * rnd(), 100.0 * rnd());
        if x > 120.0 && x < 150.0 && y > 40.0 && y < 70.0 {
            continue;
        }
        txt.push_str(&format!("{x:.3}   {y:.3}\t{:.4}\n", 5.0 + 0.1 * x - 0.05 * y));
        n += 1;
    }
    let p = dir.path().join("points.xyz");
    std::fs::write(&p, &txt).unwrap();
    let t = read_terrain(&p, &ReadOptions { cell_m: Some(10.0), ..Default::default() }).unwrap();
    println!("{:#?}", t.report);
    assert_eq!((t.report.points_read, t.report.points_kept), (4000, 4000));
    assert!(t.georef.is_none());
    assert_eq!((t.grid.nx, t.grid.ny), (20, 10));
    assert!(t.report.holes_filled >= 2, "holes {}", t.report.holes_filled);
    assert_eq!(t.grid.filled as u64, t.report.holes_filled);
    for j in 0..t.grid.ny {
        for i in 0..t.grid.nx {
            let want = 5.0 + 0.1 * t.grid.x(i) - 0.05 * t.grid.y(j);
            let tol = if t.measured[j * 20 + i] { 0.4 } else { 2.0 };
            assert!((t.grid.at(i, j) - want).abs() < tol, "node ({i}, {j}) {} vs {want}", t.grid.at(i, j));
        }
    }
    let e = read_terrain(&p, &ReadOptions { cell_m: Some(10.0), fill_holes: false, ..Default::default() }).unwrap_err();
    assert!(e.to_string().contains("points.xyz") && e.to_string().contains("fill_holes"), "{e}");
    let e = read_terrain(&p, &ReadOptions { cell_m: Some(0.5), ..Default::default() }).unwrap_err();
    assert!(e.to_string().contains("larger cell_m"), "{e}");
    // CSV with a lon/lat header: geographic, projected about the points' centre.
    let mut csv = String::from("lon,lat,elevation\n");
    for _ in 0..3000 {
        let (lat, lon) = (32.70 + 0.01 * rnd(), -117.25 + 0.01 * rnd());
        csv.push_str(&format!("{lon:.7},{lat:.7},{:.3}\n", plane_deg(lat, lon)));
    }
    let c = dir.path().join("points.csv");
    std::fs::write(&c, &csv).unwrap();
    let t = read_terrain(&c, &ReadOptions { cell_m: Some(50.0), ..Default::default() }).unwrap();
    let g = t.georef.as_ref().unwrap();
    assert!((g.origin_lat - 32.705).abs() < 0.001 && (g.origin_lon + 117.245).abs() < 0.001);
    assert!((t.grid.extent().width() - 850.0).abs() < 100.0, "{}", t.grid.extent().width());
    // Bad rows.
    let b = dir.path().join("bad.csv");
    std::fs::write(&b, "x,y,z\n1,2,oops\n3,4,5\n").unwrap();
    let e = read_terrain(&b, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("bad.csv"), "{e}");
}

#[test]
fn esri_ascii_grid_with_nodata_and_prj() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("dem.asc");
    let mut s =
        String::from("ncols 6\nnrows 4\nxllcorner 480000\nyllcorner 3618000\ncellsize 25\nNODATA_value -9999\n");
    for r in 0..4 {
        let row: Vec<String> =
            (0..6).map(|c| if (r, c) == (1, 2) { "-9999".into() } else { format!("{}", 100 + 10 * r + c) }).collect();
        s.push_str(&row.join(" "));
        s.push('\n');
    }
    std::fs::write(&p, &s).unwrap();
    let t = read_terrain(&p, &ReadOptions::default()).unwrap();
    assert_eq!((t.grid.nx, t.grid.ny, t.grid.dx), (6, 4, 25.0));
    assert_eq!((t.report.voids_in_source, t.grid.filled), (1, 1));
    // Row 0 of the file is the north edge: local row 3. Node (0, 3) = 100, (0, 0) = 130.
    assert_eq!(t.grid.at(0, 3), 100.0);
    assert_eq!(t.grid.at(0, 0), 130.0);
    assert!(!t.measured[2 * 6 + 2]);
    assert!(t.georef.is_none(), "no CRS without .prj");
    // A .prj sidecar that is not a CRS (a PROJCS without its projection) is refused by name, not
    // silently dropped.
    std::fs::write(dir.path().join("dem.prj"), r#"PROJCS["WGS 84 / UTM zone 11N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]]],UNIT["metre",1],AUTHORITY["EPSG","32611"]]"#).unwrap();
    let e = read_terrain(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("dem.prj") && e.contains("unknown CRS"), "{e}");
    // The ESRI .prj of UTM zone 11N (as ArcGIS writes it, no EPSG code): GDAL identifies 32611.
    std::fs::write(dir.path().join("dem.prj"), r#"PROJCS["WGS_1984_UTM_Zone_11N",GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137.0,298.257223563]],PRIMEM["Greenwich",0.0],UNIT["Degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],PARAMETER["False_Easting",500000.0],PARAMETER["False_Northing",0.0],PARAMETER["Central_Meridian",-117.0],PARAMETER["Scale_Factor",0.9996],PARAMETER["Latitude_Of_Origin",0.0],UNIT["Meter",1.0]]"#).unwrap();
    let t = read_terrain(&p, &ReadOptions::default()).unwrap();
    assert!(t.georef.is_some() && t.report.crs.contains("32611"), "{}", t.report.crs);
    // The sample centre of the south-west cell (480012.5, 3618012.5) in UTM 11N.
    let g = t.georef.as_ref().unwrap();
    assert!((g.origin_lat - 32.697).abs() < 0.01 && (g.origin_lon + 117.213).abs() < 0.01, "{g:?}");
    // Truncated data.
    let cut = dir.path().join("cut.asc");
    std::fs::write(&cut, &s[..s.len() - 20]).unwrap();
    let e = read_terrain(&cut, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("cut.asc") && e.contains("truncated"), "{e}");
    let junk = dir.path().join("junk.asc");
    std::fs::write(&junk, "hello world\n").unwrap();
    let e = read_terrain(&junk, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("junk.asc"), "{e}");
}

/// Garbled bytes anywhere in a file give a result or an error, never a panic.
#[test]
fn garbled_files_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("g.tif");
    let z: Vec<i16> = (0..64 * 48).map(|k| (k % 300) as i16).collect();
    write_geotiff(&p, 64, 48, Samples::I16(&z), [0.001, 0.001], [-117.3, 32.75], &[(1024, 2), (2048, 4326)], None);
    let good = std::fs::read(&p).unwrap();
    let mut s: u64 = 99;
    for trial in 0..40 {
        let mut b = good.clone();
        for _ in 0..8 {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let at = (s >> 33) as usize % b.len();
            b[at] ^= (s >> 20) as u8 | 1;
        }
        let q = dir.path().join(format!("g{trial}.tif"));
        std::fs::write(&q, &b).unwrap();
        let r = std::panic::catch_unwind(|| read_terrain(&q, &ReadOptions::default()).map(|_| ()));
        assert!(r.is_ok(), "trial {trial}: the GeoTIFF reader panicked");
        if let Ok(Err(e)) = r {
            assert!(e.to_string().contains(&format!("g{trial}.tif")), "{e}");
        }
    }
    let src = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/srtm/N36W117_sub6.hgt"));
    if src.exists() {
        // A zipped copy of the 601² tile, garbled inside the deflate stream.
        let zp = dir.path().join("N36W117_sub6.hgt.zip");
        let mut w = zip::ZipWriter::new(std::fs::File::create(&zp).unwrap());
        w.start_file("N36W117_sub6.hgt", zip::write::SimpleFileOptions::default()).unwrap();
        std::io::Write::write_all(&mut w, &std::fs::read(src).unwrap()).unwrap();
        w.finish().unwrap();
        let t = read_terrain(&zp, &ReadOptions::default()).unwrap();
        assert_eq!(t.report.points_read, 601 * 601);
        let mut b = std::fs::read(&zp).unwrap();
        let mid = b.len() / 2;
        b[mid..mid + 64].iter_mut().for_each(|x| *x ^= 0x5a);
        std::fs::write(&zp, &b).unwrap();
        let r = std::panic::catch_unwind(|| read_terrain(&zp, &ReadOptions::default()).map(|_| ()));
        let e = r.expect("no panic").unwrap_err().to_string();
        println!("{e}");
        assert!(e.contains("N36W117_sub6.hgt.zip"), "{e}");
    } else {
        println!("SKIPPED: {} not found", src.display());
    }
}
