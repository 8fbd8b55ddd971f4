//! Terrain readers on the real data in ../shared/data (skipped, visibly, when it is absent) and
//! on small files written here; bad input must give a clear error naming the file and problem.

use std::path::{Path, PathBuf};

use terraplan::export::geo::VerticalDatum;
use terraplan::terrain::readers::{GeoWindow, ReadOptions, TerrainFormat, read_terrain};

fn data(rel: &str) -> Option<PathBuf> {
    let p = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")).join(rel);
    if p.exists() {
        Some(p)
    } else {
        println!("SKIPPED: {} not found", p.display());
        None
    }
}

const POINT_LOMA: GeoWindow = GeoWindow { lat_min: 32.66, lat_max: 32.76, lon_min: -117.26, lon_max: -117.22 };

#[test]
fn point_loma_ridge_in_the_srtm_zip() {
    let Some(p) = data("srtm/N32W118.hgt.zip") else { return };
    let opts = ReadOptions { window: Some(POINT_LOMA), ..Default::default() };
    let t = read_terrain(&p, &opts).unwrap();
    let r = &t.report;
    println!("{r:#?}");
    // 360 × 144 cells = 361 × 145 samples, no voids, −31..127 m.
    assert_eq!(r.points_read, 361 * 145);
    assert_eq!(r.voids_in_source, 0);
    assert_eq!(r.holes_filled, 0);
    assert_eq!(t.grid.filled, 0);
    assert_eq!(r.source_z_range, [-31.0, 127.0]);
    let (lo, hi) = t.grid.z_range();
    println!("grid {} × {} at {:.2} × {:.2} m, z {lo:.2}..{hi:.2}", t.grid.nx, t.grid.ny, t.grid.dx, t.grid.dy);
    assert!((hi - 127.0).abs() < 5.0, "ridge {hi}");
    assert!(lo > -32.0 && lo < -20.0, "low {lo}");
    // Native spacing ≈ 26 m E-W × 31 m N-S; the grid is the window in metres.
    assert!((r.native_spacing_m[0] - 26.0).abs() < 1.0 && (r.native_spacing_m[1] - 30.8).abs() < 0.5);
    assert!((t.grid.extent().width() - 3750.0).abs() < 60.0 && (t.grid.extent().height() - 11_090.0).abs() < 60.0);
    assert!(t.measured.iter().all(|m| *m));
    let g = t.georef.as_ref().unwrap();
    assert_eq!(g.vertical_datum, VerticalDatum::Egm96);
    assert!(
        r.crs.contains("transverse Mercator") && r.vertical_datum.contains("EGM96"),
        "{} / {}",
        r.crs,
        r.vertical_datum
    );
    // The local origin is the window centre; corners map back inside the window.
    assert!((g.origin_lat - 32.71).abs() < 1e-9 && (g.origin_lon + 117.24).abs() < 1e-9);
    let e = t.grid.extent();
    for (x, y) in [(e.x_min, e.y_min), (e.x_max, e.y_max)] {
        let (lat, lon) = g.to_geographic(x, y);
        assert!((32.66 - 1e-9..=32.76 + 1e-9).contains(&lat) && (-117.26 - 1e-9..=-117.22 + 1e-9).contains(&lon));
    }
    // Round trip lat/lon ↔ local within 1 cm.
    for (lat, lon) in [(32.6724, -117.2413), (32.75, -117.23), (32.665, -117.255)] {
        let (x, y) = g.to_local(lat, lon);
        let (la, lo) = g.to_geographic(x, y);
        let (x2, y2) = g.to_local(la, lo);
        assert!((x - x2).abs() < 0.01 && (y - y2).abs() < 0.01);
        assert!((la - lat).abs() * 111_000.0 < 0.01 && (lo - lon).abs() * 93_000.0 < 0.01);
    }
    // A coarser resampling keeps the ridge within a few metres.
    let t50 = read_terrain(&p, &ReadOptions { cell_m: Some(50.0), ..opts }).unwrap();
    assert_eq!(t50.grid.dx, 50.0);
    assert!((t50.grid.z_range().1 - 127.0).abs() < 10.0);
}

#[test]
fn srtm_tile_too_void_and_window_outside() {
    let Some(p) = data("srtm/N32W118.hgt.zip") else { return };
    // The whole tile: Mexico and the sea beyond are void.
    let e = read_terrain(&p, &ReadOptions::default()).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("N32W118.hgt.zip") && e.contains("void"), "{e}");
    // A window outside the tile.
    let w = GeoWindow { lat_min: 40.0, lat_max: 40.1, lon_min: -117.3, lon_max: -117.2 };
    let e = read_terrain(&p, &ReadOptions { window: Some(w), ..Default::default() }).unwrap_err().to_string();
    assert!(e.contains("N32W118.hgt.zip") && e.contains("not inside the data"), "{e}");
    // Fill off: a window in the void part is refused even under the void fraction limit.
    let w = GeoWindow { lat_min: 32.40, lat_max: 32.55, lon_min: -117.10, lon_max: -117.00 };
    let opts = ReadOptions { window: Some(w), fill_holes: false, max_void_fraction: 1.0, ..Default::default() };
    match read_terrain(&p, &opts) {
        Ok(t) => assert_eq!(t.report.voids_in_source, 0, "voids must not pass with fill_holes off"),
        Err(e) => assert!(e.to_string().contains("fill_holes"), "{e}"),
    }
}

/// Height of the terrain at (lat, lon), through the bicubic grid sampler.
fn height_at(t: &terraplan::terrain::readers::TerrainData, lat: f64, lon: f64) -> f64 {
    use terraplan::terrain::Surface;
    let (x, y) = t.georef.as_ref().unwrap().to_local(lat, lon);
    terraplan::terrain::GridSampler::new(t.grid.clone()).height(x, y)
}

#[test]
fn badwater_and_dantes_view_in_the_death_valley_tile() {
    let Some(p) = data("srtm/N36W117_sub6.hgt") else { return };
    let w = GeoWindow { lat_min: 36.20, lat_max: 36.30, lon_min: -116.88, lon_max: -116.70 };
    let t = read_terrain(&p, &ReadOptions { window: Some(w), ..Default::default() }).unwrap();
    println!("{:#?}", t.report);
    assert_eq!(t.report.voids_in_source, 0);
    assert!((t.report.native_spacing_m[0] - 150.0).abs() < 2.0 && (t.report.native_spacing_m[1] - 185.0).abs() < 2.0);
    // Badwater basin, the lowest point of North America (−86 m; SRTM's 6″ samples read ≈ −78 to −80).
    let badwater = height_at(&t, 36.2503, -116.8253);
    println!("Badwater basin {badwater:.1} m");
    assert!((badwater + 78.0).abs() < 4.0, "Badwater {badwater}");
    // Dantes View, 1669 m on the Black Mountains crest (≈ 1656 m in this file's 150 m cells).
    let dantes = height_at(&t, 36.2206, -116.7261);
    println!("Dantes View {dantes:.1} m");
    assert!((dantes - 1656.0).abs() < 50.0, "Dantes View {dantes}");
    // The whole 601² tile resamples to ≈ 150 × 185 m cells, no voids.
    let t = read_terrain(&p, &ReadOptions::default()).unwrap();
    println!(
        "whole tile: {} × {} grid, {:?}, voids {}",
        t.grid.nx, t.grid.ny, t.report.source_z_range, t.report.voids_in_source
    );
    assert_eq!(t.report.points_read, 601 * 601);
    assert!(t.grid.nx > 590 && t.grid.ny > 590);
}

#[test]
fn autzen_laz_counts_and_units() {
    let Some(p) = data("las/autzen_trim.laz") else { return };
    let all = read_terrain(&p, &ReadOptions { cell_m: Some(10.0), ..Default::default() }).unwrap();
    println!("{:#?}", all.report);
    assert_eq!(all.report.points_read, 110_000);
    // The DTM is made of the ground returns (class 2) whatever ground_only says; every other
    // non-noise return goes into the DSM (a handful beyond the ground points' box fall off it).
    assert_eq!(all.report.points_kept, 26_107);
    assert!(all.report.dsm_points > 109_900 && all.report.dsm_points <= 110_000, "{}", all.report.dsm_points);
    assert!(all.dsm.is_some());
    let ground =
        read_terrain(&p, &ReadOptions { ground_only: true, cell_m: Some(10.0), ..Default::default() }).unwrap();
    println!("{:#?}", ground.report);
    assert_eq!(ground.report.points_read, 110_000);
    assert_eq!(ground.report.points_kept, 26_107);
    // Feet (the GeoKeys say EPSG 9002, the international foot) → metres: the trimmed cloud is
    // 1177 × 563 ft = 359 × 171 m, ground heights 406–434 ft = 124–132 m.
    let r = &ground.report;
    assert!((r.xy_unit_m - 0.3048).abs() < 1e-3, "unit {}", r.xy_unit_m);
    let e = ground.grid.extent();
    println!("extent {:.1} × {:.1} m, z {:?}", e.width(), e.height(), ground.grid.z_range());
    assert!((e.width() - 359.0).abs() < 15.0 && (e.height() - 171.0).abs() < 15.0);
    let (zlo, zhi) = ground.grid.z_range();
    assert!(zlo > 123.0 && zhi < 133.0, "{zlo} {zhi}");
    let g = ground.georef.as_ref().expect("autzen has a CRS");
    // The south-west corner of the ground points, by an independent Lambert 2SP inverse (Snyder
    // 1987, eqs 15-1..15-11, GRS 80): 44.04990° N, 123.07338° W, by Autzen Stadium, Eugene.
    println!("origin {} {}", g.origin_lat, g.origin_lon);
    assert!((g.origin_lat - 44.04990).abs() < 2e-5 && (g.origin_lon + 123.07338).abs() < 2e-5);
    assert_eq!(ground.grid.filled as u64, r.holes_filled);
    assert_eq!(ground.measured.iter().filter(|m| !**m).count() as u64, r.holes_filled);
    // Round trip through the Lambert projection within 1 cm.
    let (lat, lon) = g.to_geographic(123.4, 567.8);
    let (x, y) = g.to_local(lat, lon);
    assert!((x - 123.4).abs() < 0.01 && (y - 567.8).abs() < 0.01);
    // simple.las: 1,065 points of the same survey.
    if let Some(s) = data("las/simple.las") {
        let t = read_terrain(&s, &ReadOptions { max_void_fraction: 0.95, ..Default::default() }).unwrap();
        println!("{:#?}", t.report);
        assert_eq!(t.report.points_read, 1065);
    }
}

#[test]
fn bad_srtm_files_are_refused_with_the_file_and_problem() {
    let dir = tempfile::tempdir().unwrap();
    // Wrong size.
    let p = dir.path().join("N10E010.hgt");
    std::fs::write(&p, vec![0u8; 1000]).unwrap();
    let e = read_terrain(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("N10E010.hgt") && e.contains("not a known SRTM tile size"), "{e}");
    // The size says the spacing: 1201² is a 3″ tile (≈ 93 × 92 m at 10° N).
    let p3 = dir.path().join("N10E010.hgt");
    let raw3: Vec<u8> = (0..1201 * 1201).flat_map(|k| (50 + (k % 1201) as i16 / 20).to_be_bytes()).collect();
    std::fs::write(&p3, &raw3).unwrap();
    let w3 = GeoWindow { lat_min: 10.1, lat_max: 10.2, lon_min: 10.1, lon_max: 10.2 };
    let t3 = read_terrain(&p3, &ReadOptions { window: Some(w3), ..Default::default() }).unwrap();
    assert!(t3.report.crs.contains("3″"), "{}", t3.report.crs);
    assert!(
        (t3.report.native_spacing_m[0] - 91.3).abs() < 1.0 && (t3.report.native_spacing_m[1] - 92.2).abs() < 1.0,
        "{:?}",
        t3.report.native_spacing_m
    );
    // A 601² file named badly.
    let q = dir.path().join("tile.hgt");
    std::fs::write(&q, vec![0u8; 601 * 601 * 2]).unwrap();
    let e = read_terrain(&q, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("tile.hgt") && e.contains("corner"), "{e}");
    // A corrupt zip.
    let z = dir.path().join("N10E010.hgt.zip");
    std::fs::write(&z, b"PK\x03\x04 this is not a zip").unwrap();
    let e = read_terrain(&z, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("N10E010.hgt.zip") && e.contains("zip"), "{e}");
    // A truncated copy of the real zip.
    if let Some(real) = data("srtm/N32W118.hgt.zip") {
        let bytes = std::fs::read(real).unwrap();
        let t = dir.path().join("N32W118.hgt.zip");
        std::fs::write(&t, &bytes[..bytes.len() / 2]).unwrap();
        let e = read_terrain(&t, &ReadOptions::default()).unwrap_err().to_string();
        println!("{e}");
        assert!(e.contains("N32W118.hgt.zip"), "{e}");
    }
    // A missing file and an unknown extension.
    let e = read_terrain(&dir.path().join("N00E000.hgt"), &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("N00E000.hgt") && e.contains("not found"), "{e}");
    // (an existing file: a missing one is "not found" whatever its name, and a directory "is a
    // directory")
    let dem = dir.path().join("terrain.dem");
    std::fs::write(&dem, b"0 0 0\n").unwrap();
    let e = read_terrain(&dem, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("terrain.dem") && e.contains("format"), "{e}");
    let e = read_terrain(Path::new("terrain.dem"), &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("terrain.dem") && e.contains("not found"), "{e}");
    let folder = dir.path().join("tiles");
    std::fs::create_dir(&folder).unwrap();
    let e = read_terrain(&folder, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("tiles") && e.contains("is a directory"), "{e}");
    // Void: a 601² tile, all void but one corner, is refused; a few voids are filled and counted.
    let mut raw = vec![0u8; 601 * 601 * 2];
    for k in 0..601 * 601 {
        let v: i16 = if k % 1000 == 7 { -32768 } else { 100 + (k % 601) as i16 / 10 };
        raw[2 * k..2 * k + 2].copy_from_slice(&v.to_be_bytes());
    }
    let f = dir.path().join("N10E010_sub6.hgt");
    std::fs::write(&f, &raw).unwrap();
    let w = GeoWindow { lat_min: 10.2, lat_max: 10.4, lon_min: 10.2, lon_max: 10.4 };
    let t = read_terrain(&f, &ReadOptions { window: Some(w), ..Default::default() }).unwrap();
    assert!(t.report.voids_in_source > 0 && t.grid.filled > 0, "{:?}", t.report);
    assert!(t.grid.z.iter().all(|z| z.is_finite() && *z >= 100.0 && *z <= 161.0));
    let e = read_terrain(&f, &ReadOptions { window: Some(w), fill_holes: false, ..Default::default() }).unwrap_err();
    assert!(e.to_string().contains("fill_holes"), "{e}");
    let all_void: Vec<u8> = (0..601 * 601).flat_map(|_| (-32768i16).to_be_bytes()).collect();
    std::fs::write(&f, &all_void).unwrap();
    let e = read_terrain(&f, &ReadOptions { window: Some(w), ..Default::default() }).unwrap_err().to_string();
    assert!(e.contains("N10E010_sub6.hgt") && e.contains("void"), "{e}");
}

#[test]
fn bad_las_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("broken.las");
    std::fs::write(&p, b"LASF but nothing else").unwrap();
    let e = read_terrain(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("broken.las") && e.contains("LAS"), "{e}");
    if let Some(real) = data("las/autzen_trim.laz") {
        let bytes = std::fs::read(&real).unwrap();
        let t = dir.path().join("autzen_cut.laz");
        std::fs::write(&t, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let e = read_terrain(&t, &ReadOptions::default()).unwrap_err().to_string();
        println!("{e}");
        assert!(e.contains("autzen_cut.laz"), "{e}");
        // Bytes garbled in the middle of the compressed points (the LAZ decoder panics on some
        // such streams; the reader must turn every case into an error naming the file).
        for frac in [0.3, 0.5, 0.8] {
            let mut b = bytes.clone();
            let at = (b.len() as f64 * frac) as usize;
            b[at..at + 2000].iter_mut().for_each(|x| *x = x.wrapping_mul(31).wrapping_add(7));
            let t = dir.path().join("autzen_garbled.laz");
            std::fs::write(&t, &b).unwrap();
            let e =
                read_terrain(&t, &ReadOptions { cell_m: Some(10.0), ..Default::default() }).unwrap_err().to_string();
            println!("{frac}: {e}");
            assert!(e.contains("autzen_garbled.laz") && e.contains("corrupt"), "{e}");
        }
        // A window far from Oregon.
        let w = GeoWindow { lat_min: 32.0, lat_max: 32.1, lon_min: -117.3, lon_max: -117.2 };
        let e = read_terrain(real.as_path(), &ReadOptions { window: Some(w), ..Default::default() })
            .unwrap_err()
            .to_string();
        assert!(e.contains("autzen_trim.laz") && e.contains("outside the data"), "{e}");
        // An unknown CRS given by the user.
        let e = read_terrain(real.as_path(), &ReadOptions { crs: Some("EPSG:1".into()), ..Default::default() })
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown CRS") && e.contains("EPSG:1"), "{e}");
    }
}

#[test]
fn format_names_and_options_validate() {
    let f: TerrainFormat = serde_json::from_str("\"geotiff\"").unwrap();
    assert_eq!(f, TerrainFormat::GeoTiff);
    let f: TerrainFormat = serde_json::from_str("\"ascii_grid\"").unwrap();
    assert_eq!(f, TerrainFormat::AsciiGrid);
    let o: ReadOptions = serde_json::from_str(
        r#"{"format": "srtm", "cell_m": 30, "window": {"lat_min": 1, "lat_max": 2, "lon_min": 3, "lon_max": 4}}"#,
    )
    .unwrap();
    assert!(o.fill_holes && o.cell_m == Some(30.0));
    assert!(serde_json::from_str::<ReadOptions>(r#"{"cellsize": 3}"#).is_err());
    let bad = ReadOptions { cell_m: Some(-1.0), ..Default::default() };
    assert!(read_terrain(Path::new("x.hgt"), &bad).unwrap_err().to_string().contains("cell_m"));
    let bad = ReadOptions {
        window: Some(GeoWindow { lat_min: 2.0, lat_max: 1.0, lon_min: 0.0, lon_max: 1.0 }),
        ..Default::default()
    };
    assert!(read_terrain(Path::new("x.hgt"), &bad).unwrap_err().to_string().contains("window"));
}
