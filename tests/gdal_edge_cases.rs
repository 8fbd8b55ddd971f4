//! DEMs as real tools write them that once read wrong without a word (a run over unseen terrain
//! found each): a band scale and offset, rows stored from the south, float32 voids without a
//! nodata tag, an XYZ export whose voids are −32768, a degree grid without a `.prj`, and a Web
//! Mercator raster whose metres are not ground metres. Each is read right or refused by name.

use std::path::Path;

use gdal::DriverManager;
use gdal::raster::Buffer;
use gdal::spatial_ref::SpatialRef;

use terraplan::terrain::readers::{GeoWindow, ReadOptions, read_terrain};

/// A smooth height field, metres, exact in float32.
fn field(c: usize, r: usize) -> f64 {
    (40.0 + 0.5 * c as f64 - 0.25 * r as f64 + 6.0 * ((c as f64) / 9.0).sin()).round()
}

/// A float32 GeoTIFF in `epsg` with pixel `d` and north-west corner (e0, n0); `z(c, r)` with
/// row 0 the northernmost; `south_up` stores the rows from the south with a positive north pixel
/// size instead.
fn write_f32(
    path: &Path,
    epsg: u32,
    (e0, n0, d): (f64, f64, f64),
    (w, h): (usize, usize),
    south_up: bool,
    z: impl Fn(usize, usize) -> f32,
) {
    let drv = DriverManager::get_driver_by_name("GTiff").unwrap();
    let mut ds = drv.create_with_band_type::<f32, _>(path, w, h, 1).unwrap();
    let gt = if south_up { [e0, d, 0.0, n0 - h as f64 * d, 0.0, d] } else { [e0, d, 0.0, n0, 0.0, -d] };
    ds.set_geo_transform(&gt).unwrap();
    ds.set_spatial_ref(&SpatialRef::from_epsg(epsg).unwrap()).unwrap();
    let rows: Vec<usize> = if south_up { (0..h).rev().collect() } else { (0..h).collect() };
    let data: Vec<f32> = rows.iter().flat_map(|&r| (0..w).map(move |c| (c, r))).map(|(c, r)| z(c, r)).collect();
    ds.rasterband(1).unwrap().write((0, 0), (w, h), &mut Buffer::new((w, h), data)).unwrap();
}

const UTM: (f64, f64, f64) = (480_000.0, 3_620_000.0, 5.0);

#[test]
fn a_band_scale_and_offset_are_applied() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("scaled.tif");
    let (w, h) = (60, 40);
    // Stored as UInt16 decimetres above −100 m, as `gdal_translate -ot UInt16 -a_scale 0.1
    // -a_offset -100` writes them; 0 is the nodata value.
    let drv = DriverManager::get_driver_by_name("GTiff").unwrap();
    let mut ds = drv.create_with_band_type::<u16, _>(&p, w, h, 1).unwrap();
    ds.set_geo_transform(&[UTM.0, UTM.2, 0.0, UTM.1, 0.0, -UTM.2]).unwrap();
    ds.set_spatial_ref(&SpatialRef::from_epsg(32611).unwrap()).unwrap();
    let mut stored: Vec<u16> =
        (0..h).flat_map(|r| (0..w).map(move |c| ((field(c, r) + 100.0) * 10.0).round() as u16)).collect();
    stored[5 * w + 7] = 0;
    let mut band = ds.rasterband(1).unwrap();
    band.set_no_data_value(Some(0.0)).unwrap();
    band.set_scale(0.1).unwrap();
    band.set_offset(-100.0).unwrap();
    band.write((0, 0), (w, h), &mut Buffer::new((w, h), stored.clone())).unwrap();
    drop(band);
    drop(ds);
    let t = read_terrain(&p, &ReadOptions::default()).unwrap();
    assert_eq!(t.report.voids_in_source, 1);
    let mut checked = 0;
    for j in 0..h {
        for i in 0..w {
            let (k, r) = (j * w + i, h - 1 - j);
            if stored[r * w + i] == 0 {
                assert!(!t.measured[k]);
                continue;
            }
            let want = stored[r * w + i] as f64 * 0.1 - 100.0;
            assert!((t.grid.z[k] - want).abs() < 1e-9, "node ({i}, {j}): {} against {want}", t.grid.z[k]);
            checked += 1;
        }
    }
    assert_eq!(checked, w * h - 1);
    assert!(
        t.report.notes.iter().any(|n| n.contains("scale 0.1") && n.contains("offset -100")),
        "{:?}",
        t.report.notes
    );
}

#[test]
fn rows_stored_from_the_south_read_as_the_same_terrain() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (50, 37);
    let z = |c: usize, r: usize| field(c, r) as f32;
    let (a, b) = (dir.path().join("north_up.tif"), dir.path().join("south_up.tif"));
    write_f32(&a, 32611, UTM, (w, h), false, z);
    write_f32(&b, 32611, UTM, (w, h), true, z);
    let (ta, tb) =
        (read_terrain(&a, &ReadOptions::default()).unwrap(), read_terrain(&b, &ReadOptions::default()).unwrap());
    assert_eq!((tb.grid.nx, tb.grid.ny, tb.grid.dx, tb.grid.dy), (ta.grid.nx, ta.grid.ny, ta.grid.dx, ta.grid.dy));
    assert_eq!(tb.grid.z, ta.grid.z);
    let (ga, gb) = (ta.georef.unwrap(), tb.georef.unwrap());
    let (pa, pb) = (ga.to_geographic(10.0, 20.0), gb.to_geographic(10.0, 20.0));
    assert!((pa.0 - pb.0).abs() < 1e-12 && (pa.1 - pb.1).abs() < 1e-12, "{pa:?} against {pb:?}");
    // North is up: the northern row (r = 0) is the grid's last.
    assert_eq!(tb.grid.z[(h - 1) * w + 3], field(3, 0));
    assert!(tb.report.notes.iter().any(|n| n.contains("from the south")), "{:?}", tb.report.notes);
    // The same for a geographic raster (resampled to metres).
    let (c, d) = (dir.path().join("geo_n.tif"), dir.path().join("geo_s.tif"));
    write_f32(&c, 4326, (-117.30, 32.75, 0.0005), (w, h), false, z);
    write_f32(&d, 4326, (-117.30, 32.75, 0.0005), (w, h), true, z);
    let (tc, td) =
        (read_terrain(&c, &ReadOptions::default()).unwrap(), read_terrain(&d, &ReadOptions::default()).unwrap());
    assert_eq!(td.grid.z, tc.grid.z);
}

#[test]
fn float32_extremes_without_a_nodata_tag_are_voids() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (40, 30);
    let hole = |c: usize, r: usize| (10..14).contains(&c) && (8..11).contains(&r);
    let p = dir.path().join("fmin.tif");
    write_f32(&p, 32611, UTM, (w, h), false, |c, r| if hole(c, r) { f32::MIN } else { field(c, r) as f32 });
    let t = read_terrain(&p, &ReadOptions::default()).unwrap();
    assert_eq!(t.report.voids_in_source, 12);
    assert_eq!(t.measured.iter().filter(|m| !**m).count(), 12);
    let (lo, hi) = t.grid.z.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| (a.min(*z), b.max(*z)));
    assert!(lo > 0.0 && hi < 100.0, "{lo} … {hi}");
    // read.nodata names another value as stored: −9999 becomes a void too.
    let q = dir.path().join("nd.tif");
    write_f32(&q, 32611, UTM, (w, h), false, |c, r| if hole(c, r) { -9999.0 } else { field(c, r) as f32 });
    let e = read_terrain(&q, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("nd.tif") && e.contains("-9999") && e.contains("read.nodata"), "{e}");
    let t = read_terrain(&q, &ReadOptions { nodata: Some(-9999.0), ..Default::default() }).unwrap();
    assert_eq!(t.report.voids_in_source, 12);
}

#[test]
fn an_xyz_export_with_sentinel_voids_is_refused_until_its_nodata_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("dem.xyz");
    let mut text = String::new();
    for r in 0..30 {
        for c in 0..30 {
            let z = if (12..15).contains(&c) && (12..15).contains(&r) { -32768.0 } else { field(c, r) };
            text.push_str(&format!("{} {} {z}\n", 500_000.0 + 10.0 * c as f64, 3_600_000.0 + 10.0 * r as f64));
        }
    }
    std::fs::write(&p, text).unwrap();
    let opts = ReadOptions { crs: Some("EPSG:32611".into()), cell_m: Some(10.0), ..Default::default() };
    let e = read_terrain(&p, &opts).unwrap_err().to_string();
    assert!(
        e.contains("dem.xyz") && e.contains("-32768") && e.contains("read.nodata") && e.contains("z_limits_m"),
        "{e}"
    );
    let t = read_terrain(&p, &ReadOptions { nodata: Some(-32768.0), ..opts.clone() }).unwrap();
    assert_eq!(t.report.points_kept, 900 - 9);
    assert_eq!(t.measured.iter().filter(|m| !**m).count(), 9);
    assert!(t.grid.z.iter().all(|z| (0.0..100.0).contains(z)));
    // Real heights beyond the default limits (bathymetry) read once the limits are widened.
    let deep = dir.path().join("deep.xyz");
    std::fs::write(&deep, "0 0 -2500\n10 0 -2490\n0 10 -2480\n10 10 -2470\n20 0 -2460\n20 10 -2450\n0 20 -2440\n10 20 -2430\n20 20 -2420\n")
        .unwrap();
    let local = ReadOptions { crs: Some("local".into()), cell_m: Some(10.0), ..Default::default() };
    assert!(read_terrain(&deep, &local).unwrap_err().to_string().contains("-2500"));
    assert!(read_terrain(&deep, &ReadOptions { z_limits_m: [-11_000.0, 9000.0], ..local }).is_ok());
}

#[test]
fn a_degree_grid_without_a_crs_is_refused_not_read_as_metres() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("noprj.asc");
    let mut text = String::from("ncols 20\nnrows 15\nxllcorner -117.27\nyllcorner 32.66\ncellsize 0.000277777778\n");
    for r in 0..15 {
        let row: Vec<String> = (0..20).map(|c| format!("{}", field(c, r))).collect();
        text.push_str(&row.join(" "));
        text.push('\n');
    }
    std::fs::write(&p, text).unwrap();
    let e = read_terrain(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("noprj.asc") && e.contains("degrees") && e.contains("EPSG:4326"), "{e}");
    let t = read_terrain(&p, &ReadOptions { crs: Some("EPSG:4326".into()), ..Default::default() }).unwrap();
    assert!(t.georef.is_some() && t.grid.dx > 20.0 && t.grid.dx < 35.0, "{}", t.grid.dx);
    // The same points as XYZ without a CRS.
    let q = dir.path().join("lonlat.xyz");
    let pts: String = (0..100)
        .map(|k| format!("{} {} 5\n", -117.27 + 0.0003 * (k % 10) as f64, 32.66 + 0.0003 * (k / 10) as f64))
        .collect();
    std::fs::write(&q, pts).unwrap();
    let e = read_terrain(&q, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("lonlat.xyz") && e.contains("degrees"), "{e}");
}

#[test]
fn a_web_mercator_raster_is_refused_for_its_scale_and_utm_is_not() {
    let dir = tempfile::tempdir().unwrap();
    // Point Loma in EPSG:3857 (x −13,053,000, y 3,852,000: lat 32.7°) and in UTM 11N.
    let merc = dir.path().join("merc.tif");
    write_f32(&merc, 3857, (-13_053_000.0, 3_852_000.0, 12.0), (40, 30), false, |c, r| field(c, r) as f32);
    let e = read_terrain(&merc, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("merc.tif") && e.contains("3857") && e.contains("1.18") && e.contains("UTM"), "{e}");
    let utm = dir.path().join("utm.tif");
    write_f32(&utm, 32611, UTM, (40, 30), false, |c, r| field(c, r) as f32);
    assert!(read_terrain(&utm, &ReadOptions::default()).is_ok());
}

#[test]
fn a_point_cloud_in_degrees_without_a_crs_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("lonlat.las");
    let mut b = las::Builder::from((1, 2));
    b.point_format = las::point::Format::new(0).unwrap();
    b.transforms = las::Vector {
        x: las::Transform { scale: 1e-7, offset: -117.0 },
        y: las::Transform { scale: 1e-7, offset: 32.0 },
        z: las::Transform { scale: 0.01, offset: 0.0 },
    };
    let mut w = las::Writer::from_path(&p, b.into_header().unwrap()).unwrap();
    for k in 0..400 {
        let (x, y) = (-117.25 + 0.00005 * (k % 20) as f64, 32.69 + 0.00005 * (k / 20) as f64);
        let pt = las::Point { x, y, z: 20.0, classification: las::point::Classification::Ground, ..Default::default() };
        w.write_point(pt).unwrap();
    }
    w.close().unwrap();
    let e = read_terrain(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("lonlat.las") && e.contains("degrees") && e.contains("read.crs"), "{e}");
}

/// An XYZ cloud of ground and canopy points: the grid is the mean per bin, and the surface model
/// clearance is checked against is the highest point of each bin (not the mean, which is neither).
#[test]
fn an_xyz_cloud_keeps_the_highest_point_of_each_bin_for_clearance() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("canopy.xyz");
    let mut text = String::new();
    for r in 0..40 {
        for c in 0..40 {
            let (x, y) = (500_000.0 + 2.0 * c as f64 + 0.5, 3_600_000.0 + 2.0 * r as f64 + 0.5);
            text.push_str(&format!("{x} {y} 10\n"));
            if c < 20 {
                text.push_str(&format!("{} {} {}\n", x + 0.5, y + 0.5, 35.0 + (r % 3) as f64));
            }
        }
    }
    std::fs::write(&p, text).unwrap();
    let opts = ReadOptions { crs: Some("EPSG:32611".into()), cell_m: Some(4.0), ..Default::default() };
    let t = read_terrain(&p, &opts).unwrap();
    let dsm = t.dsm.as_ref().expect("a surface model");
    let (nx, ny) = (t.grid.nx, t.grid.ny);
    assert_eq!((nx, ny), (20, 20));
    for j in 0..ny {
        for i in 0..nx {
            let k = j * nx + i;
            if i < 10 {
                // 4 ground points at 10 m and 4 canopy points at 35–37 m in each bin
                assert!(t.grid.z[k] > 20.0 && t.grid.z[k] < 25.0, "mean {}", t.grid.z[k]);
                assert!(dsm[k] >= 36.0, "top {} at ({i}, {j})", dsm[k]);
            } else {
                assert_eq!((t.grid.z[k], dsm[k]), (10.0, 10.0));
            }
        }
    }
}

#[test]
fn xyz_heights_in_a_feet_crs_are_feet_and_column_mixups_are_named() {
    let dir = tempfile::tempdir().unwrap();
    // Oregon State Plane North, international feet (EPSG:2994, as autzen): heights in feet too.
    let p = dir.path().join("ft.xyz");
    let pts: String = (0..400)
        .map(|k| format!("{} {} 328.084\n", 637_000.0 + 10.0 * (k % 20) as f64, 851_000.0 + 10.0 * (k / 20) as f64))
        .collect();
    std::fs::write(&p, pts).unwrap();
    let t = read_terrain(&p, &ReadOptions { crs: Some("EPSG:2994".into()), ..Default::default() }).unwrap();
    assert!((t.report.z_unit_m - 0.3048).abs() < 1e-9, "{}", t.report.z_unit_m);
    assert!((t.grid.z[0] - 100.0).abs() < 1e-3, "{}", t.grid.z[0]);
    assert!(t.report.notes.iter().any(|n| n.contains("horizontal unit")), "{:?}", t.report.notes);
    let t = read_terrain(&p, &ReadOptions { crs: Some("EPSG:2994".into()), z_unit_m: Some(1.0), ..Default::default() })
        .unwrap();
    assert!((t.grid.z[0] - 328.084).abs() < 1e-9);
    // Latitude, longitude in that order, without a header.
    let q = dir.path().join("latlon.csv");
    let pts: String = (0..100)
        .map(|k| format!("{},{},5\n", 44.05 + 0.0003 * (k / 10) as f64, -123.07 + 0.0003 * (k % 10) as f64))
        .collect();
    std::fs::write(&q, pts).unwrap();
    let e = read_terrain(&q, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("latlon.csv") && e.contains("latitude, longitude") && e.contains("swap"), "{e}");
    let e =
        read_terrain(&q, &ReadOptions { crs: Some("EPSG:4326".into()), ..Default::default() }).unwrap_err().to_string();
    assert!(e.contains("latitude, longitude") && e.contains("swap"), "{e}");
    // Columns named lon/lat with a projected read.crs.
    let r = dir.path().join("named.csv");
    let mut text = String::from("lon,lat,z\n");
    for k in 0..100 {
        text.push_str(&format!("{},{},5\n", -123.07 + 0.0003 * (k % 10) as f64, 44.05 + 0.0003 * (k / 10) as f64));
    }
    std::fs::write(&r, text).unwrap();
    let e =
        read_terrain(&r, &ReadOptions { crs: Some("EPSG:2994".into()), ..Default::default() }).unwrap_err().to_string();
    assert!(e.contains("read.crs") && e.contains("longitude and latitude"), "{e}");
    assert!(read_terrain(&r, &ReadOptions::default()).is_ok());
}

/// A lone return far above its neighbours (an unclassified bird) is named in the read notes.
#[test]
fn a_lone_return_far_above_the_ground_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, bird: bool| {
        let p = dir.path().join(name);
        let mut b = las::Builder::from((1, 2));
        b.point_format = las::point::Format::new(0).unwrap();
        let mut w = las::Writer::from_path(&p, b.into_header().unwrap()).unwrap();
        for k in 0..3600 {
            let (x, y) = ((k % 60) as f64 + 0.3, (k / 60) as f64 + 0.6);
            let pt =
                las::Point { x, y, z: 20.0, classification: las::point::Classification::Ground, ..Default::default() };
            w.write_point(pt).unwrap();
            if k % 7 == 0 {
                let tree = las::Point {
                    x,
                    y,
                    z: 35.0,
                    classification: las::point::Classification::HighVegetation,
                    ..Default::default()
                };
                w.write_point(tree).unwrap();
            }
        }
        if bird {
            let pt = las::Point { x: 30.2, y: 30.4, z: 520.0, ..Default::default() };
            w.write_point(pt).unwrap();
        }
        w.close().unwrap();
        p
    };
    let opts = ReadOptions { cell_m: Some(2.0), ..Default::default() };
    let t = read_terrain(&write("bird.las", true), &opts).unwrap();
    let note = t
        .report
        .notes
        .iter()
        .find(|n| n.contains("surface-model cell"))
        .unwrap_or_else(|| panic!("{:?}", t.report.notes));
    assert!(note.contains("500.0 m up") && note.contains("7 or 18"), "{note}");
    let t = read_terrain(&write("trees.las", false), &opts).unwrap();
    assert!(!t.report.notes.iter().any(|n| n.contains("surface-model cell")), "{:?}", t.report.notes);
}

#[test]
fn csv_rows_are_kept_counted_or_explained() {
    let dir = tempfile::tempdir().unwrap();
    let local = ReadOptions { crs: Some("local".into()), cell_m: Some(10.0), ..Default::default() };
    // Headerless, the first row's z blank: the row is data (skipped, and counted), not a header.
    let p = dir.path().join("blank.csv");
    let mut text = String::from("0,0,\n");
    for k in 1..100 {
        text.push_str(&format!("{},{},{}\n", 10 * (k % 10), 10 * (k / 10), 5 + k % 3));
    }
    std::fs::write(&p, text).unwrap();
    let t = read_terrain(&p, &local).unwrap();
    assert_eq!((t.report.points_read, t.report.points_kept), (100, 99));
    assert!(t.report.notes.iter().any(|n| n.contains("1 of 100 rows skipped")), "{:?}", t.report.notes);
    // Decimal commas: named.
    let q = dir.path().join("decomma.csv");
    let text: String = (0..50).map(|k| format!("{},5;{},25;7,5\n", 10 * (k % 10), 10 * (k / 10))).collect();
    std::fs::write(&q, text).unwrap();
    let e = read_terrain(&q, &local).unwrap_err().to_string();
    assert!(e.contains("decimal comma"), "{e}");
}

#[test]
fn a_cloud_of_noise_only_is_refused_as_such() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("noise.las");
    let mut b = las::Builder::from((1, 2));
    b.point_format = las::point::Format::new(0).unwrap();
    let mut w = las::Writer::from_path(&p, b.into_header().unwrap()).unwrap();
    for k in 0..200 {
        let pt = las::Point {
            x: (k % 20) as f64,
            y: (k / 20) as f64,
            z: 3.0,
            classification: las::point::Classification::LowPoint,
            ..Default::default()
        };
        w.write_point(pt).unwrap();
    }
    w.close().unwrap();
    let e = read_terrain(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("noise.las") && e.contains("every one is noise") && !e.contains("None"), "{e}");
    assert!(!e.contains("))"), "{e}");
    // a file of no points at all is no "noise"
    let empty = dir.path().join("empty.las");
    let mut b = las::Builder::from((1, 2));
    b.point_format = las::point::Format::new(0).unwrap();
    las::Writer::from_path(&empty, b.into_header().unwrap()).unwrap().close().unwrap();
    let e = read_terrain(&empty, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("empty.las") && e.contains("no points") && !e.contains("noise"), "{e}");
}

/// A UTM 11N LAS (metres) of 400 ground points whose projection is only in GeoKeys: `keys` as
/// (id, value) short keys, the directory's count from `count` (None: the keys given), and
/// `null_pad` appending the null key (0, 0, 0, 0) that libLAS and laspy add.
fn las_with_geokeys(path: &Path, keys: &[(u16, u16)], null_pad: bool, count: Option<u16>) {
    las_with_geokeys_and_wkt(path, keys, null_pad, count, None)
}

/// [`las_with_geokeys`], with an OGC WKT VLR (record 2112) beside the keys, not flagged in the
/// header (as LAS 1.2 writers leave it).
fn las_with_geokeys_and_wkt(path: &Path, keys: &[(u16, u16)], null_pad: bool, count: Option<u16>, wkt: Option<&str>) {
    let mut words: Vec<u16> = vec![1, 1, 0, 0];
    for &(id, v) in keys {
        words.extend_from_slice(&[id, 0, 1, v]);
    }
    if null_pad {
        words.extend_from_slice(&[0, 0, 0, 0]);
    }
    words[3] = count.unwrap_or(keys.len() as u16 + u16::from(null_pad));
    let mut b = las::Builder::from((1, 2));
    b.point_format = las::point::Format::new(0).unwrap();
    b.transforms = las::Vector {
        x: las::Transform { scale: 0.01, offset: 480_000.0 },
        y: las::Transform { scale: 0.01, offset: 3_620_000.0 },
        z: las::Transform { scale: 0.01, offset: 0.0 },
    };
    b.vlrs.push(las::Vlr {
        user_id: "LASF_Projection".into(),
        record_id: 34735,
        description: String::new(),
        data: words.iter().flat_map(|w| w.to_le_bytes()).collect(),
    });
    if let Some(wkt) = wkt {
        b.vlrs.push(las::Vlr {
            user_id: "LASF_Projection".into(),
            record_id: 2112,
            description: String::new(),
            data: [wkt.as_bytes(), &[0]].concat(),
        });
    }
    let mut w = las::Writer::from_path(path, b.into_header().unwrap()).unwrap();
    for k in 0..400 {
        let (x, y) = (480_000.0 + 2.0 * (k % 20) as f64, 3_620_000.0 + 2.0 * (k / 20) as f64);
        let pt = las::Point { x, y, z: 20.0, classification: las::point::Classification::Ground, ..Default::default() };
        w.write_point(pt).unwrap();
    }
    w.close().unwrap();
}

/// laspy writes the GeoKey directory with libLAS's null padding key counted in it, which makes
/// GDAL refuse the whole directory: such a cloud in feet was read as local metres (a mission at a
/// third of its height). The null key is now left out; keys GDAL makes no CRS of are refused by
/// name instead of read as metres.
#[test]
fn las_geokeys_padded_with_a_null_key_are_read_and_unreadable_ones_refused() {
    let dir = tempfile::tempdir().unwrap();
    // Projected, EPSG:32611 (UTM 11N), metres.
    let utm = [(1024, 1), (1025, 1), (3072, 32611), (3076, 9001)];
    let opts = ReadOptions { cell_m: Some(4.0), ..Default::default() };
    for (name, pad, count) in
        [("plain.las", false, None), ("padded.las", true, None), ("overcounted.las", false, Some(6))]
    {
        let p = dir.path().join(name);
        las_with_geokeys(&p, &utm, pad, count);
        let t = read_terrain(&p, &opts).unwrap_or_else(|e| panic!("{name}: {e}"));
        let g = t.georef.as_ref().unwrap_or_else(|| panic!("{name}: read without a georeference"));
        let (lat, lon) = g.to_geographic(20.0, 20.0);
        assert!((lat - 32.72).abs() < 0.01 && (lon + 117.21).abs() < 0.01, "{name}: ({lat}, {lon})");
        assert!(!t.report.notes.iter().any(|n| n.contains("no CRS")), "{name}: {:?}", t.report.notes);
    }
    // Keys GDAL makes no CRS of (a projected model with a user-defined projection and nothing
    // to define it): refused, naming the file and read.crs, not read as local metres.
    let p = dir.path().join("undefined.las");
    las_with_geokeys(&p, &[(1024, 1), (3072, 32767), (3074, 32767)], true, None);
    match read_terrain(&p, &opts) {
        Err(e) => {
            let e = e.to_string();
            assert!(e.contains("undefined.las") && e.contains("read.crs"), "{e}");
        }
        Ok(t) => panic!("read with {:?}, notes {:?}", t.georef.is_some(), t.report.notes),
    }
    // The same keys beside an unflagged WKT VLR: the WKT is read.
    let p = dir.path().join("undefined_wkt.las");
    let wkt = SpatialRef::from_epsg(32611).unwrap().to_wkt().unwrap();
    las_with_geokeys_and_wkt(&p, &[(1024, 1), (3072, 32767), (3074, 32767)], true, None, Some(&wkt));
    let t = read_terrain(&p, &opts).unwrap();
    assert!(t.georef.is_some(), "{:?}", t.report.notes);
    // Keys past a count of 0: refused, not read as local metres.
    let p = dir.path().join("count0.las");
    las_with_geokeys(&p, &utm, false, Some(0));
    let e = read_terrain(&p, &opts).unwrap_err().to_string();
    assert!(e.contains("count0.las") && e.contains("counts 0 keys") && e.contains("read.crs"), "{e}");
    // Only null keys: no CRS in the file (local metres, with the note), as before.
    let p = dir.path().join("nullonly.las");
    las_with_geokeys(&p, &[], true, None);
    let t = read_terrain(&p, &opts).unwrap();
    assert!(t.georef.is_none() && t.report.notes.iter().any(|n| n.contains("no CRS")), "{:?}", t.report.notes);
}

/// A DEM in a state plane in US survey feet whose band states no unit: its heights may be metres
/// (a DEM warped into the plane) or feet (one delivered in it), and either guess puts the terrain
/// 3.3 times too high or too low, so the user has to say; a band unit terraplan does not know is
/// refused too, not read as metres.
#[test]
fn heights_under_a_feet_crs_need_their_unit_and_unknown_band_units_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // EPSG:2230, NAD83 / California zone 6 (ftUS), near San Diego; 30 ft pixels.
    let sp = (6_250_000.0, 1_850_000.0, 30.0);
    let p = dir.path().join("sp_ft.tif");
    write_f32(&p, 2230, sp, (40, 30), false, |c, r| field(c, r) as f32);
    let e = read_terrain(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("sp_ft.tif") && e.contains("read.z_unit_m") && e.contains("feet"), "{e}");
    let ft = 1200.0 / 3937.0;
    let t = read_terrain(&p, &ReadOptions { z_unit_m: Some(ft), ..Default::default() }).unwrap();
    assert!((t.report.z_unit_m - ft).abs() < 1e-12);
    let (lo, hi) = t.grid.z_range();
    let (flo, fhi) = (0..40 * 30)
        .map(|k| field(k % 40, k / 40))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| (a.min(z), b.max(z)));
    assert!((lo - flo * ft).abs() < 0.05 && (hi - fhi * ft).abs() < 0.05, "{lo}..{hi} against {flo}..{fhi} ft");
    // The band's unit decides when it is stated: one we know, and one we do not.
    let set_unit = |path: &Path, unit: &str| {
        let ds = gdal::Dataset::open_ex(
            path,
            gdal::DatasetOptions { open_flags: gdal::GdalOpenFlags::GDAL_OF_UPDATE, ..Default::default() },
        )
        .unwrap();
        let band = ds.rasterband(1).unwrap();
        let u = std::ffi::CString::new(unit).unwrap();
        // SAFETY: a valid band of a dataset opened for update, and a NUL-terminated string.
        let err = unsafe { gdal_sys::GDALSetRasterUnitType(band.c_rasterband(), u.as_ptr()) };
        assert_eq!(err, gdal_sys::CPLErr::CE_None);
    };
    let q = dir.path().join("sp_usft.tif");
    write_f32(&q, 2230, sp, (40, 30), false, |c, r| field(c, r) as f32);
    set_unit(&q, "US survey foot");
    let t = read_terrain(&q, &ReadOptions::default()).unwrap();
    assert!((t.report.z_unit_m - ft).abs() < 1e-12, "{}", t.report.z_unit_m);
    let w = dir.path().join("utm_furlong.tif");
    write_f32(&w, 32611, UTM, (40, 30), false, |c, r| field(c, r) as f32);
    set_unit(&w, "furlong");
    let e = read_terrain(&w, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("utm_furlong.tif") && e.contains("furlong") && e.contains("read.z_unit_m"), "{e}");
    // A metre CRS without a band unit stays metres.
    let m = dir.path().join("utm_m.tif");
    write_f32(&m, 32611, UTM, (40, 30), false, |c, r| field(c, r) as f32);
    assert_eq!(read_terrain(&m, &ReadOptions::default()).unwrap().report.z_unit_m, 1.0);
}

/// A projected CRS promoted to 3D (a LAS 1.4 WKT from PROJ's `to_3d()`) gives ellipsoidal heights
/// in its third axis's unit, which need not be the horizontal one; they were taken as EGM96 heights
/// (a mission 22 m too low at Autzen).
#[test]
fn a_projected_3d_crs_gives_ellipsoidal_heights_in_its_third_axis_unit() {
    use terraplan::geo::{Crs, VerticalDatum};
    let promoted = |epsg: u32| {
        let srs = SpatialRef::from_epsg(epsg).unwrap();
        // SAFETY: a valid SRS handle; a null name keeps the CRS's own.
        let err = unsafe { gdal_sys::OSRPromoteTo3D(srs.to_c_hsrs(), std::ptr::null()) };
        assert_eq!(err, gdal_sys::OGRErr::OGRERR_NONE);
        srs
    };
    let utm = Crs::from_srs(&promoted(32610)).unwrap().unwrap();
    assert_eq!(utm.vertical, Some(VerticalDatum::Ellipsoid));
    assert_eq!(utm.vertical_unit_m, Some(1.0));
    // A state plane in US feet, its ellipsoidal heights in metres (as PROJ promotes it).
    let sp = Crs::from_srs(&promoted(2230)).unwrap().unwrap();
    assert_eq!(sp.vertical, Some(VerticalDatum::Ellipsoid));
    assert_eq!(sp.vertical_unit_m, Some(1.0));
    assert!((sp.unit_m - 1200.0 / 3937.0).abs() < 1e-12);
    // The same with the heights in US feet.
    let opt = std::ffi::CString::new("FORMAT=WKT2_2018").unwrap();
    let wkt2 = {
        let srs = promoted(2230);
        let mut opts = [opt.as_ptr(), std::ptr::null()];
        let mut out: *mut std::ffi::c_char = std::ptr::null_mut();
        // SAFETY: a valid SRS, a NULL-terminated option list, an out-pointer freed below.
        unsafe { gdal_sys::OSRExportToWktEx(srs.to_c_hsrs(), &mut out, opts.as_mut_ptr()) };
        let s = unsafe { std::ffi::CStr::from_ptr(out) }.to_string_lossy().into_owned();
        unsafe { gdal_sys::VSIFree(out.cast()) };
        s
    };
    let metre_h = wkt2.find("ellipsoidal height").expect("a height axis");
    let (head, tail) = wkt2.split_at(metre_h);
    let tail = tail.replacen("LENGTHUNIT[\"metre\",1", "LENGTHUNIT[\"US survey foot\",0.304800609601219", 1);
    let srs = SpatialRef::from_wkt(&format!("{head}{tail}")).unwrap();
    let ft = Crs::from_srs(&srs).unwrap().unwrap();
    assert_eq!(ft.vertical, Some(VerticalDatum::Ellipsoid));
    assert!((ft.vertical_unit_m.unwrap() - 0.304800609601219).abs() < 1e-12, "{:?}", ft.vertical_unit_m);
    // 2D CRSs keep no vertical datum.
    assert_eq!(Crs::from_srs(&SpatialRef::from_epsg(32610).unwrap()).unwrap().unwrap().vertical, None);
}

/// A grid coarser than its source (`read.cell_m` above the source spacing) still shows every
/// source sample to the clearance check, and every void: masts one sample wide between the
/// nodes of a 15 m grid on a 5 m UTM DEM, and spikes between the nodes of a 60 m grid on a 1″
/// geographic one, are the obstacle of every point within the safety radius of them; a void
/// sample makes the ground around it unknown. (A node's surface model was its bilinear corners
/// only: a mission flew 26 m into a mast at cell_m = 10.)
#[test]
fn a_grid_coarser_than_its_source_sees_every_mast_and_void_of_it() {
    use terraplan::mission::clearance::RawTerrain;
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (160usize, 140usize);
    // masts at samples (c, r) = (7 + 11 a, 5 + 13 b): most fall between the 15 m nodes
    let mast = |c: usize, r: usize| c >= 7 && (c - 7) % 11 == 0 && r >= 5 && (r - 5) % 13 == 0;
    let void = (71usize, 64usize);
    let p = dir.path().join("masts.tif");
    write_f32(&p, 32611, UTM, (w, h), false, |c, r| {
        if (c, r) == void {
            f32::NAN
        } else if mast(c, r) {
            150.0
        } else {
            10.0
        }
    });
    let r_safety = 10.0;
    let cases = [("utm", p.clone(), ReadOptions { cell_m: Some(15.0), ..Default::default() })];
    for (what, path, opts) in cases {
        let t = read_terrain(&path, &opts).unwrap();
        let raw = RawTerrain::new(&t.grid, &t.measured, t.dsm.as_deref()).unwrap();
        let (mut seen, mut masts) = (0, 0);
        for r in 0..h {
            for c in 0..w {
                if !mast(c, r) {
                    continue;
                }
                // the mast in local metres (origin at the south-west sample), and a point 9 m off it
                let (x, y) = (c as f64 * 5.0, (h - 1 - r) as f64 * 5.0);
                for (px, py) in [(x, y), (x + 9.0, y), (x - 6.0, y + 6.0)] {
                    let inside = px - r_safety > t.grid.x0
                        && py - r_safety > t.grid.y0
                        && px + r_safety < t.grid.x0 + (t.grid.nx - 1) as f64 * t.grid.dx
                        && py + r_safety < t.grid.y0 + (t.grid.ny - 1) as f64 * t.grid.dy;
                    if !inside {
                        continue;
                    }
                    masts += 1;
                    if let Some(o) = raw.highest_within(px, py, r_safety) {
                        assert!(o >= 150.0, "{what}: the mast at ({x}, {y}) is not the obstacle at ({px}, {py}): {o}");
                        seen += 1;
                    }
                }
            }
        }
        assert!(masts > 100 && seen + 20 > masts, "{what}: {seen} of {masts} points checked");
        let (vx, vy) = (void.0 as f64 * 5.0, (h - 1 - void.1) as f64 * 5.0);
        assert_eq!(raw.highest_within(vx, vy, r_safety), None, "{what}: the void is unknown ground");
        assert_eq!(raw.highest_within(vx + 8.0, vy - 3.0, r_safety), None, "{what}: within the radius of the void");
    }
    // a 1″ geographic raster (about 31 × 26 m) resampled to 60 m: spikes between the nodes
    let d = 1.0 / 3600.0;
    let (lon0, lat0) = (-117.25, 32.72);
    let spike = |c: usize, r: usize| c >= 4 && (c - 4) % 7 == 0 && r >= 3 && (r - 3) % 5 == 0;
    let g = dir.path().join("spikes.tif");
    write_f32(&g, 4326, (lon0, lat0, d), (120, 120), false, |c, r| if spike(c, r) { 160.0 } else { 10.0 });
    let win = GeoWindow {
        lat_min: lat0 - 110.0 * d,
        lat_max: lat0 - 10.0 * d,
        lon_min: lon0 + 10.0 * d,
        lon_max: lon0 + 110.0 * d,
    };
    let t = read_terrain(&g, &ReadOptions { cell_m: Some(60.0), window: Some(win), ..Default::default() }).unwrap();
    let geo = t.georef.clone().unwrap();
    let raw = RawTerrain::new(&t.grid, &t.measured, t.dsm.as_deref()).unwrap();
    let (mut seen, mut spikes) = (0, 0);
    for r in 15..105 {
        for c in 15..105 {
            if spike(c, r) {
                let (x, y) = geo.to_local(lat0 - r as f64 * d, lon0 + c as f64 * d);
                spikes += 1;
                if let Some(o) = raw.highest_within(x + 7.0, y - 4.0, r_safety) {
                    assert!(o >= 160.0, "the spike at sample ({c}, {r}) is not the obstacle beside it: {o}");
                    seen += 1;
                }
            }
        }
    }
    assert!(spikes > 150 && seen + 10 > spikes, "geographic: {seen} of {spikes} spikes checked");
}

/// A cloud whose points are all repeated (overlapping strips) gets the grid of the same cloud
/// without repeats, with a note: the repeats shrank the spacing estimate, the grid and the
/// longest TIN edge kept, and a run over a real LAZ tripled this way was refused for unknown
/// ground at its take-off.
#[test]
fn repeated_points_do_not_shrink_a_clouds_grid() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, copies: usize| {
        let p = dir.path().join(name);
        let mut b = las::Builder::from((1, 2));
        b.point_format = las::point::Format::new(0).unwrap();
        let mut w = las::Writer::from_path(&p, b.into_header().unwrap()).unwrap();
        for k in 0..1600 {
            for _ in 0..copies {
                let (x, y) = ((k % 40) as f64 * 1.5, (k / 40) as f64 * 1.5);
                let pt = las::Point {
                    x,
                    y,
                    z: 10.0 + 0.1 * x,
                    classification: las::point::Classification::Ground,
                    ..Default::default()
                };
                w.write_point(pt).unwrap();
            }
        }
        w.close().unwrap();
        p
    };
    let (once, thrice) = (write("once.las", 1), write("thrice.las", 3));
    let a = read_terrain(&once, &ReadOptions::default()).unwrap();
    let b = read_terrain(&thrice, &ReadOptions::default()).unwrap();
    assert_eq!((a.grid.nx, a.grid.ny, a.grid.dx), (b.grid.nx, b.grid.ny, b.grid.dx));
    assert!(b.report.notes.iter().any(|n| n.contains("3200 ground points repeat")), "{:?}", b.report.notes);
}

/// On a grid resampled coarser than its source, a void anywhere under a node's footprint makes the
/// node unknown ground for clearance, but its height (bilinear between data samples) is still data
/// for the fit: with 1 sample in 37 void, nearly every node was a filled height to the fit, which
/// then set its control cap from the few left (a reviewer's case: 484 data points of 2,304).
#[test]
fn a_coarse_grid_counts_nodes_on_data_as_data_though_voids_lie_under_their_footprint() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (120, 120);
    let void = |c: usize, r: usize| (c * 7 + r * 13) % 37 == 0;
    let p = dir.path().join("sparse_voids.tif");
    write_f32(&p, 32611, UTM, (w, h), false, |c, r| if void(c, r) { f32::MIN } else { field(c, r) as f32 });
    let t = read_terrain(&p, &ReadOptions { cell_m: Some(12.5), ..ReadOptions::default() }).unwrap();
    let (n, measured) = (t.grid.len(), t.measured.iter().filter(|m| **m).count());
    let data = t.grid.known_count();
    assert!(measured < n / 2, "{measured} of {n} nodes have no void under their footprint");
    assert!(data > 3 * n / 4 && data > measured, "{data} data nodes of {n} ({measured} measured)");
    // a measured node is always data
    assert!((0..n).all(|k| !t.measured[k] || t.grid.is_known(k)));
    let (_, r) = terraplan::nurbs::fit_grid(
        &t.grid,
        &terraplan::nurbs::FitOptions { tolerance_m: 1.0, ..terraplan::nurbs::FitOptions::default() },
    )
    .unwrap();
    assert_eq!((r.points, r.filled_nodes), (data, n - data));
    assert_eq!(r.control_cap, Some(data / 4));
}

/// A `cell_m` finer than the source interpolates it, and the fit takes every node as a data point:
/// said in the read notes (a user read a 30 m tile at 1 m: 41 million "points", 93 s, silently).
#[test]
fn a_grid_finer_than_its_source_is_named_in_the_notes() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("five_m.tif");
    write_f32(&p, 32611, UTM, (40, 30), false, |c, r| field(c, r) as f32);
    let fine = |t: &terraplan::terrain::readers::TerrainData| {
        t.report.notes.iter().any(|n| n.contains("finer than the source"))
    };
    assert!(!fine(&read_terrain(&p, &ReadOptions::default()).unwrap()));
    assert!(!fine(&read_terrain(&p, &ReadOptions { cell_m: Some(10.0), ..ReadOptions::default() }).unwrap()));
    let t = read_terrain(&p, &ReadOptions { cell_m: Some(2.5), ..ReadOptions::default() }).unwrap();
    assert!(fine(&t), "{:?}", t.report.notes);
}
