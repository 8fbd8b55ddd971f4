//! A fuzz harness for every reader: SRTM `.hgt` and `.hgt.zip`, GeoTIFF (GDAL), ESRI ASCII
//! grids, LAS and LAZ, XYZ, instance JSON and config TOML. Each case is a seed file mutated by a
//! seeded RNG (ChaCha8, seed = reader index and case number): a truncation, random bit flips, or
//! random values written into the format's header fields. Every case must end in `Ok` or a clean
//! `Err`: no panic, no abort, no case over [`HANG_S`], and no single Rust allocation above
//! [`ALLOC_CAP`] (a counting `#[global_allocator]` records the largest one).
//!
//! Seeds: the real files in `../shared/data` where they are small enough to read per case
//! (`N36W117_sub6.hgt`, `simple.las`; `N32W118.hgt.zip` and `autzen_trim.laz` for a share of the
//! cases), and seeds derived at test time from them (a 601² `.hgt.zip` of the Death Valley tile, a
//! GeoTIFF written by GDAL from it, an ASCII grid and an XYZ file written here, a LAZ written by
//! the `las` crate from `simple.las`, an instance built by `Instance::new`, `experiments/quick.toml`).
//! Nothing is copied into the repository.
//!
//! Each reader's cases run in a child process (this test binary, `fuzz_child`) under
//! `ulimit -v` ([`ADDRESS_SPACE_KB`]): GDAL and the LAZ decoder allocate outside Rust's
//! allocator, and an allocation they cannot get aborts the child, which the parent reports with
//! the case that did it. The default run does [`CI_CASES`] cases per reader; the big run:
//!
//! ```sh
//! TERRAPLAN_FUZZ_CASES=10000 cargo test --test fuzz_readers -- --ignored --nocapture
//! ```
//!
//! prints one line per reader: cases, Ok, clean Err, panics, hangs, wrong results (an `Ok` whose
//! grid is inconsistent or not finite), the largest Rust allocation and the wall time.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use terraplan::experiment::Config;
use terraplan::routing::{Fleet, Instance};
use terraplan::terrain::readers::{GeoWindow, ReadOptions, read_terrain};

/// Counts the largest single allocation (and reallocation) made through Rust's allocator.
struct Counting;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Largest single Rust allocation a case may make. The seeds need a few MB; a header that
/// makes a reader ask for more than this was trusted before it was checked.
const ALLOC_CAP: usize = 256 << 20;
/// Largest resident-memory peak a case may reach (GDAL's and the decoders' own allocations
/// included), measured per case through `/proc/self/clear_refs` and `VmHWM`.
const RSS_CAP_KB: u64 = 1 << 20;
/// The child's address-space limit (KiB) for what GDAL and the decoders allocate themselves.
const ADDRESS_SPACE_KB: u64 = 4 << 20;
/// A case slower than this is a hang.
const HANG_S: f64 = 10.0;
/// Cases per reader in the default run.
const CI_CASES: usize = 150;

/// The case number that reads the unmutated seed (checked to read `Ok` before the cases).
const SEED: usize = usize::MAX;

const READERS: [&str; 9] = ["hgt", "hgt_zip", "geotiff", "ascii", "las", "laz", "xyz", "instance", "config"];

fn data(rel: &str) -> Option<PathBuf> {
    let p = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")).join(rel);
    p.exists().then_some(p)
}

/// What a reader's cases came to.
#[derive(Debug, Default)]
struct Stats {
    cases: usize,
    ok: usize,
    err: usize,
    panics: usize,
    hangs: usize,
    wrong: usize,
    largest_alloc: usize,
    largest_rss_kb: u64,
    over_cap: usize,
    seconds: f64,
    notes: Vec<String>,
}

impl Stats {
    fn line(&self, reader: &str) -> String {
        format!(
            "FUZZ {reader}: cases {} ok {} err {} panics {} hangs {} wrong {} over_cap {} largest_alloc_MiB {:.1} peak_rss_MiB {} wall_s {:.1}",
            self.cases,
            self.ok,
            self.err,
            self.panics,
            self.hangs,
            self.wrong,
            self.over_cap,
            self.largest_alloc as f64 / (1 << 20) as f64,
            self.largest_rss_kb >> 10,
            self.seconds
        )
    }
    fn parse(line: &str) -> Option<Stats> {
        let w: Vec<&str> = line.split_whitespace().collect();
        let num = |k: &str| -> Option<f64> { w.iter().position(|x| *x == k).and_then(|i| w.get(i + 1)?.parse().ok()) };
        Some(Stats {
            cases: num("cases")? as usize,
            ok: num("ok")? as usize,
            err: num("err")? as usize,
            panics: num("panics")? as usize,
            hangs: num("hangs")? as usize,
            wrong: num("wrong")? as usize,
            over_cap: num("over_cap")? as usize,
            largest_alloc: (num("largest_alloc_MiB")? * (1 << 20) as f64) as usize,
            largest_rss_kb: num("peak_rss_MiB")? as u64 * 1024,
            seconds: num("wall_s")?,
            notes: Vec::new(),
        })
    }
}

// ---------------------------------------------------------------- mutations

/// Values that break readers that trust a header field.
fn interesting_u32(rng: &mut ChaCha8Rng) -> u32 {
    const V: [u32; 12] =
        [0, 1, 2, 0x7F, 0xFF, 0x7FFF, 0xFFFF, 0x10000, 0x7FFF_FFFF, 0x8000_0000, 0xFFFF_FFFE, 0xFFFF_FFFF];
    if rng.random_bool(0.7) { V[rng.random_range(0..V.len())] } else { rng.random() }
}

/// Numbers for text formats.
fn interesting_number(rng: &mut ChaCha8Rng) -> String {
    const V: [&str; 18] = [
        "0",
        "-1",
        "1",
        "1e300",
        "-1e300",
        "1e-300",
        "nan",
        "inf",
        "-inf",
        "NaN",
        "1000000000",
        "4294967296",
        "18446744073709551616",
        "-0",
        "2.5",
        "0.02",
        "1e-6",
        "99999999999999999999",
    ];
    if rng.random_bool(0.8) { V[rng.random_range(0..V.len())].to_string() } else { format!("{}", rng.random::<i32>()) }
}

fn truncate(bytes: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let n = if rng.random_bool(0.3) {
        rng.random_range(0..bytes.len().min(1024))
    } else {
        rng.random_range(0..bytes.len())
    };
    bytes[..n].to_vec()
}

fn flip_bits(bytes: &[u8], rng: &mut ChaCha8Rng, head: usize) -> Vec<u8> {
    let mut b = bytes.to_vec();
    let flips = rng.random_range(1..=16);
    for _ in 0..flips {
        // Half the flips in the first `head` bytes, where the header lives.
        let at =
            if rng.random_bool(0.5) { rng.random_range(0..head.min(b.len())) } else { rng.random_range(0..b.len()) };
        b[at] ^= 1 << rng.random_range(0..8);
    }
    b
}

fn put_u32(b: &mut [u8], at: usize, v: u32, big_endian: bool) {
    let bytes = if big_endian { v.to_be_bytes() } else { v.to_le_bytes() };
    for (k, x) in bytes.iter().enumerate() {
        if let Some(slot) = b.get_mut(at + k) {
            *slot = *x;
        }
    }
}

/// Random numbers in place of the numeric tokens of a text format (a header field, a value).
fn replace_numbers(text: &str, rng: &mut ChaCha8Rng, only_first_lines: Option<usize>) -> String {
    let mut out = String::with_capacity(text.len() + 64);
    for (k, line) in text.split_inclusive('\n').enumerate() {
        let eligible = only_first_lines.is_none_or(|n| k < n);
        if eligible && rng.random_bool(0.4) {
            let mut done = false;
            let words: Vec<&str> = line.split_inclusive([' ', ',', '=', '\t', '[', ']']).collect();
            for w in words {
                let core = w.trim_end_matches([' ', ',', '=', '\t', '[', ']', '\n']);
                if !done && core.parse::<f64>().is_ok() && rng.random_bool(0.5) {
                    out.push_str(&interesting_number(rng));
                    out.push_str(&w[core.len()..]);
                    done = true;
                } else {
                    out.push_str(w);
                }
            }
        } else {
            out.push_str(line);
        }
    }
    out
}

/// One mutation of a binary seed: a truncation, bit flips, or `header` rewriting fields.
fn mutate_binary(
    seed: &[u8],
    rng: &mut ChaCha8Rng,
    head: usize,
    header: &dyn Fn(&mut Vec<u8>, &mut ChaCha8Rng),
) -> Vec<u8> {
    match rng.random_range(0..3) {
        0 => truncate(seed, rng),
        1 => flip_bits(seed, rng, head),
        _ => {
            let mut b = seed.to_vec();
            for _ in 0..rng.random_range(1..=3) {
                header(&mut b, rng);
            }
            b
        }
    }
}

/// One mutation of a text seed: a truncation, bit flips, or numbers replaced.
fn mutate_text(seed: &str, rng: &mut ChaCha8Rng, head_lines: Option<usize>) -> Vec<u8> {
    match rng.random_range(0..3) {
        0 => truncate(seed.as_bytes(), rng),
        1 => flip_bits(seed.as_bytes(), rng, 256),
        _ => replace_numbers(seed, rng, head_lines).into_bytes(),
    }
}

// ---------------------------------------------------------------- seeds

/// The Death Valley 601² tile, or a synthetic one of the same shape when the data is absent.
fn sub6_bytes() -> Vec<u8> {
    match data("srtm/N36W117_sub6.hgt") {
        Some(p) => std::fs::read(p).unwrap(),
        None => (0..601 * 601).flat_map(|k| ((k % 601) as i16 - 80).to_be_bytes()).collect(),
    }
}

fn sub6_height(b: &[u8], c: usize, r: usize) -> i16 {
    let k = 2 * (r * 601 + c);
    i16::from_be_bytes([b[k], b[k + 1]])
}

fn dv_window() -> ReadOptions {
    ReadOptions {
        window: Some(GeoWindow { lat_min: 36.20, lat_max: 36.26, lon_min: -116.85, lon_max: -116.78 }),
        ..Default::default()
    }
}

fn write_zip(path: &Path, name: &str, bytes: &[u8]) {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    z.start_file(name, zip::write::SimpleFileOptions::default()).unwrap();
    z.write_all(bytes).unwrap();
    z.finish().unwrap();
}

/// A 48 × 40 GeoTIFF (EPSG:4326, int16, nodata −32768) of part of the Death Valley tile,
/// written by GDAL.
fn geotiff_seed(dir: &Path) -> Vec<u8> {
    use gdal::raster::{Buffer, RasterCreationOptions};
    let b = sub6_bytes();
    let (w, h) = (48usize, 40usize);
    let z: Vec<i16> = (0..w * h).map(|k| sub6_height(&b, 200 + k % w, 300 + k / w)).collect();
    let p = dir.join("seed.tif");
    let drv = gdal::DriverManager::get_driver_by_name("GTiff").unwrap();
    let opts = RasterCreationOptions::from_iter(["TILED=YES", "BLOCKXSIZE=16", "BLOCKYSIZE=16", "COMPRESS=DEFLATE"]);
    let mut ds = drv.create_with_band_type_with_options::<i16, _>(&p, w, h, 1, &opts).unwrap();
    let d = 6.0 / 3600.0;
    ds.set_geo_transform(&[-117.0 + 200.0 * d, d, 0.0, 37.0 - 300.0 * d, 0.0, -d]).unwrap();
    ds.set_spatial_ref(&gdal::spatial_ref::SpatialRef::from_epsg(4326).unwrap()).unwrap();
    let mut band = ds.rasterband(1).unwrap();
    band.set_no_data_value(Some(-32768.0)).unwrap();
    band.write((0, 0), (w, h), &mut Buffer::new((w, h), z)).unwrap();
    drop(band);
    drop(ds);
    std::fs::read(&p).unwrap()
}

/// An ESRI ASCII grid (local metres) of part of the Death Valley tile.
fn ascii_seed() -> String {
    let b = sub6_bytes();
    let (w, h) = (30, 24);
    let mut s =
        format!("ncols {w}\nnrows {h}\nxllcorner 1000.0\nyllcorner 2000.0\ncellsize 150.0\nNODATA_value -9999\n");
    for r in 0..h {
        let row: Vec<String> = (0..w).map(|c| sub6_height(&b, 100 + c, 400 + r).to_string()).collect();
        s.push_str(&row.join(" "));
        s.push('\n');
    }
    s
}

/// XYZ points (local metres, with a header row) on a jittered lattice over the tile.
fn xyz_seed() -> String {
    let b = sub6_bytes();
    let mut s = String::from("x,y,z\n");
    for k in 0..(26 * 26) {
        let (c, r) = (k % 26, k / 26);
        let jx = ((k * 7919) % 13) as f64;
        s.push_str(&format!(
            "{:.2},{:.2},{}\n",
            c as f64 * 150.0 + jx,
            r as f64 * 150.0 - jx,
            sub6_height(&b, 300 + c, 100 + r)
        ));
    }
    s
}

/// `simple.las` rewritten as LAZ by the `las` crate (in `dir`).
fn laz_seed(las_bytes: &[u8], dir: &Path) -> Vec<u8> {
    let mut reader = las::Reader::new(std::io::Cursor::new(las_bytes.to_vec())).unwrap();
    let mut b = las::Builder::from(reader.header().clone());
    b.point_format.is_compressed = true;
    let header = b.into_header().unwrap();
    let pd = reader.read_all().unwrap();
    let p = dir.join("seed.laz");
    let mut w = las::Writer::new(std::io::BufWriter::new(std::fs::File::create(&p).unwrap()), header).unwrap();
    for pt in pd.points() {
        w.write_point(pt.unwrap()).unwrap();
    }
    w.close().unwrap();
    drop(w);
    std::fs::read(&p).unwrap()
}

fn instance_seed() -> String {
    let wps: Vec<[f64; 3]> = (0..9).map(|k| [100.0 * (k % 3) as f64, 120.0 * (k / 3) as f64, 150.0]).collect();
    let fleet = Fleet { uavs: 2, route_bound_m: 2400.0, speed_mps: 8.0 };
    let inst = Instance::new("fuzz", [100.0, 120.0, 150.0], wps, (1..=9).collect(), fleet).unwrap();
    serde_json::to_string_pretty(&inst).unwrap()
}

fn quick_toml() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/experiments/quick.toml")).unwrap()
}

// ---------------------------------------------------------------- header fields

/// TIFF: rewrite a field (count or value) of a random entry of the first IFD.
fn tiff_header(b: &mut Vec<u8>, rng: &mut ChaCha8Rng) {
    if b.len() < 16 {
        return;
    }
    let le = b[0] == b'I';
    let rd32 = |b: &[u8], at: usize| {
        let x = [b[at], b[at + 1], b[at + 2], b[at + 3]];
        if le { u32::from_le_bytes(x) } else { u32::from_be_bytes(x) }
    };
    let ifd = rd32(b, 4) as usize;
    if ifd + 2 > b.len() {
        put_u32(b, 4, interesting_u32(rng), !le);
        return;
    }
    let n =
        if le { u16::from_le_bytes([b[ifd], b[ifd + 1]]) } else { u16::from_be_bytes([b[ifd], b[ifd + 1]]) } as usize;
    let entry = ifd + 2 + 12 * rng.random_range(0..n.max(1));
    let field = [4, 8][rng.random_range(0..2)];
    if entry + 12 <= b.len() {
        let v = interesting_u32(rng);
        if field == 8 && rng.random_bool(0.5) {
            // a SHORT value sits in the first two bytes
            let s = (v & 0xFFFF) as u16;
            let x = if le { s.to_le_bytes() } else { s.to_be_bytes() };
            b[entry + 8] = x[0];
            b[entry + 9] = x[1];
        } else {
            put_u32(b, entry + field, v, !le);
        }
    }
}

/// LAS 1.2 header fields: offset to points, VLR count, format, record length, point counts,
/// scales, offsets, bounds.
fn las_header(b: &mut Vec<u8>, rng: &mut ChaCha8Rng) {
    const U32_AT: [usize; 6] = [96, 100, 107, 111, 115, 94];
    match rng.random_range(0..4) {
        0 => put_u32(b, U32_AT[rng.random_range(0..U32_AT.len())], interesting_u32(rng), false),
        1 => {
            if b.len() > 106 {
                b[104] = [0u8, 1, 2, 3, 6, 10, 128, 131, 255][rng.random_range(0..9)];
                let len = [0u16, 1, 20, 28, 34, 0xFFFF][rng.random_range(0..6)];
                b[105..107].copy_from_slice(&len.to_le_bytes());
            }
        }
        _ => {
            // a double among scale (131..155), offset (155..179) and bounds (179..227)
            let at = 131 + 8 * rng.random_range(0..12);
            let v = [0.0f64, -0.0, 1e-300, 1e300, f64::NAN, f64::INFINITY, -1e9, 1e-12][rng.random_range(0..8)];
            if at + 8 <= b.len() {
                b[at..at + 8].copy_from_slice(&v.to_le_bytes());
            }
        }
    }
}

/// Zip: the local header's sizes and name length, the central directory's entry count,
/// size and offset.
fn zip_header(b: &mut Vec<u8>, rng: &mut ChaCha8Rng) {
    let eocd = b.windows(4).rposition(|w| w == [0x50, 0x4b, 0x05, 0x06]);
    match (rng.random_range(0..2), eocd) {
        (0, Some(e)) => {
            let at = e + [8, 10, 12, 16][rng.random_range(0..4)];
            put_u32(b, at, interesting_u32(rng), false);
        }
        _ => {
            let at = [18usize, 22, 26, 28][rng.random_range(0..4)];
            put_u32(b, at, interesting_u32(rng), false);
        }
    }
}

/// `.hgt`: random heights (void, extremes) over random runs of samples.
fn hgt_header(b: &mut Vec<u8>, rng: &mut ChaCha8Rng) {
    let v: i16 = [i16::MIN, i16::MAX, -32767, 0, 9000, -500][rng.random_range(0..6)];
    let start = rng.random_range(0..b.len() / 2);
    let run = rng.random_range(1..4000).min(b.len() / 2 - start);
    for k in start..start + run {
        b[2 * k..2 * k + 2].copy_from_slice(&v.to_be_bytes());
    }
}

// ---------------------------------------------------------------- one reader's cases

enum Outcome {
    Ok(Option<String>),
    Err,
}

/// Checks an `Ok` terrain: consistent lengths and finite heights (else a wrong result).
fn check_terrain(t: &terraplan::terrain::readers::TerrainData) -> Option<String> {
    let g = &t.grid;
    if g.z.len() != g.nx * g.ny || t.measured.len() != g.z.len() {
        return Some(format!("{} × {} grid with {} heights, {} flags", g.nx, g.ny, g.z.len(), t.measured.len()));
    }
    if let Some(v) = g.z.iter().find(|v| !v.is_finite()) {
        return Some(format!("height {v} in the grid"));
    }
    if t.dsm.as_ref().is_some_and(|d| d.len() != g.z.len()) {
        return Some("DSM length differs from the grid's".into());
    }
    // the fit's mask of data nodes: every measured node is data (a resampled node can be data with
    // a void under its footprint, which makes it unknown ground but not a filled height)
    if let Some(k) = &g.known {
        if k.len() != g.z.len() || !k.contains(&false) {
            return Some("the grid's data-node mask has the wrong length or marks no filled node".into());
        }
        if t.measured.iter().zip(k).any(|(&m, &d)| m && !d) {
            return Some("a measured node is not a data point in the grid's mask".into());
        }
    }
    None
}

fn read_case(path: &Path, opts: &ReadOptions) -> Outcome {
    match read_terrain(path, opts) {
        Ok(t) => Outcome::Ok(check_terrain(&t)),
        Err(_) => Outcome::Err,
    }
}

/// The seed files and mutation of one reader: returns a closure that writes case `k`'s input
/// into `dir` and reads it.
fn case_runner(reader: &str, dir: &Path) -> Box<dyn Fn(&mut ChaCha8Rng, usize) -> Outcome> {
    let dir = dir.to_path_buf();
    match reader {
        "hgt" => {
            let seed = sub6_bytes();
            Box::new(move |rng, k| {
                let p = dir.join("N36W117_sub6.hgt");
                std::fs::write(&p, if k == SEED { seed.clone() } else { mutate_binary(&seed, rng, 4096, &hgt_header) })
                    .unwrap();
                read_case(&p, &dv_window())
            })
        }
        "hgt_zip" => {
            let sub6 = sub6_bytes();
            let small = dir.join("seed.zip");
            write_zip(&small, "N36W117.hgt", &sub6);
            let small = std::fs::read(&small).unwrap();
            let real = data("srtm/N32W118.hgt.zip").map(|p| std::fs::read(p).unwrap());
            Box::new(move |rng, k| {
                // one case in 25 on the real 1.5 MB archive (its CRC check inflates 26 MB)
                let (seed, name, opts) = match &real {
                    Some(r) if k % 25 == 0 && k != SEED => (
                        r,
                        "N32W118.hgt.zip",
                        ReadOptions {
                            window: Some(GeoWindow {
                                lat_min: 32.70,
                                lat_max: 32.72,
                                lon_min: -117.25,
                                lon_max: -117.23,
                            }),
                            ..Default::default()
                        },
                    ),
                    _ => (&small, "N36W117.hgt.zip", dv_window()),
                };
                let p = dir.join(name);
                std::fs::write(&p, if k == SEED { seed.clone() } else { mutate_binary(seed, rng, 128, &zip_header) })
                    .unwrap();
                read_case(&p, &opts)
            })
        }
        "geotiff" => {
            let seed = geotiff_seed(&dir);
            Box::new(move |rng, k| {
                let p = dir.join("case.tif");
                let b = if k == SEED { seed.clone() } else { mutate_binary(&seed, rng, 1024, &tiff_header) };
                std::fs::write(&p, b).unwrap();
                read_case(&p, &ReadOptions::default())
            })
        }
        "ascii" => {
            let seed = ascii_seed();
            Box::new(move |rng, k| {
                let p = dir.join("case.asc");
                let b = if k == SEED { seed.clone().into_bytes() } else { mutate_text(&seed, rng, Some(6)) };
                std::fs::write(&p, b).unwrap();
                read_case(&p, &ReadOptions::default())
            })
        }
        "las" => {
            let seed = std::fs::read(data("las/simple.las").expect("../shared/data/las/simple.las")).unwrap();
            Box::new(move |rng, k| {
                let p = dir.join("case.las");
                let b = if k == SEED { seed.clone() } else { mutate_binary(&seed, rng, 400, &las_header) };
                std::fs::write(&p, b).unwrap();
                read_case(&p, &ReadOptions::default())
            })
        }
        "laz" => {
            let las = std::fs::read(data("las/simple.las").expect("../shared/data/las/simple.las")).unwrap();
            let small = laz_seed(&las, &dir);
            let real = data("las/autzen_trim.laz").map(|p| std::fs::read(p).unwrap());
            Box::new(move |rng, k| {
                // one case in 50 on the real 600 kB autzen_trim.laz
                let seed = match &real {
                    Some(r) if k % 50 == 0 && k != SEED => r,
                    _ => &small,
                };
                let p = dir.join("case.laz");
                let b = if k == SEED { seed.clone() } else { mutate_binary(seed, rng, 1200, &las_header) };
                std::fs::write(&p, b).unwrap();
                read_case(&p, &ReadOptions::default())
            })
        }
        "xyz" => {
            let seed = xyz_seed();
            Box::new(move |rng, k| {
                let p = dir.join("case.xyz");
                let b = if k == SEED { seed.clone().into_bytes() } else { mutate_text(&seed, rng, None) };
                std::fs::write(&p, b).unwrap();
                read_case(&p, &ReadOptions::default())
            })
        }
        "instance" => {
            let seed = instance_seed();
            Box::new(move |rng, k| {
                let p = dir.join("instance_vertical.json");
                let b = if k == SEED { seed.clone().into_bytes() } else { mutate_text(&seed, rng, None) };
                std::fs::write(&p, b).unwrap();
                match Instance::load_json(&p) {
                    Ok(i) if i.dist.data.len() != (i.n() + 1) * (i.n() + 1) => {
                        Outcome::Ok(Some("matrix size differs from the waypoints'".into()))
                    }
                    Ok(_) => Outcome::Ok(None),
                    Err(_) => Outcome::Err,
                }
            })
        }
        "config" => {
            let seed = quick_toml();
            Box::new(move |rng, k| {
                let p = dir.join("case.toml");
                let b = if k == SEED { seed.clone().into_bytes() } else { mutate_text(&seed, rng, None) };
                std::fs::write(&p, b).unwrap();
                match Config::load(&p) {
                    Ok(c) => Outcome::Ok(c.resolve().err().map(|e| format!("valid config fails to resolve: {e}"))),
                    Err(_) => Outcome::Err,
                }
            })
        }
        other => panic!("unknown reader {other}"),
    }
}

/// Runs cases `from..cases` of `reader` in this process (the child's job). With
/// `TERRAPLAN_FUZZ_KEEP=DIR` the case files are written to DIR and kept (to replay a case:
/// `TERRAPLAN_FUZZ_CHILD=geotiff TERRAPLAN_FUZZ_CHILD_FROM=574 TERRAPLAN_FUZZ_CHILD_CASES=575
/// TERRAPLAN_FUZZ_KEEP=/tmp/case cargo test --test fuzz_readers fuzz_child -- --ignored`).
fn run_cases(reader: &str, from: usize, cases: usize) -> Stats {
    let tmp = tempfile::tempdir().unwrap();
    let keep = std::env::var_os("TERRAPLAN_FUZZ_KEEP").map(PathBuf::from);
    let dir = keep.as_deref().unwrap_or(tmp.path());
    std::fs::create_dir_all(dir).unwrap();
    let runner = case_runner(reader, dir);
    let index = READERS.iter().position(|r| *r == reader).unwrap() as u64;
    let mut st = Stats::default();
    let t0 = Instant::now();
    match runner(&mut ChaCha8Rng::seed_from_u64(0), SEED) {
        Outcome::Ok(None) => {}
        Outcome::Ok(Some(why)) => panic!("{reader}: the unmutated seed reads wrong: {why}"),
        Outcome::Err => panic!("{reader}: the unmutated seed does not read"),
    }
    std::panic::set_hook(Box::new(|_| {})); // panics are counted, their messages recorded below
    for k in from..cases {
        let mut rng = ChaCha8Rng::seed_from_u64(index << 32 | k as u64);
        eprintln!("CASE {reader} {k}");
        LARGEST.store(0, Ordering::Relaxed);
        let _ = std::fs::write("/proc/self/clear_refs", "5"); // resets VmHWM to the current RSS
        let t = Instant::now();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| runner(&mut rng, k)));
        let secs = t.elapsed().as_secs_f64();
        let big = LARGEST.load(Ordering::Relaxed);
        st.largest_alloc = st.largest_alloc.max(big);
        let rss = peak_rss_kb();
        st.largest_rss_kb = st.largest_rss_kb.max(rss);
        if rss > RSS_CAP_KB {
            st.over_cap += 1;
            st.notes.push(format!("case {k}: resident memory peaked at {} MiB", rss >> 10));
        }
        if big > ALLOC_CAP {
            st.over_cap += 1;
            st.notes.push(format!("case {k}: a {} MiB allocation", big >> 20));
        }
        st.cases += 1;
        if secs > HANG_S {
            st.hangs += 1;
            st.notes.push(format!("case {k}: {secs:.1} s"));
        }
        match r {
            Ok(Outcome::Ok(None)) => st.ok += 1,
            Ok(Outcome::Ok(Some(why))) => {
                st.wrong += 1;
                st.notes.push(format!("case {k}: wrong result: {why}"));
            }
            Ok(Outcome::Err) => st.err += 1,
            Err(p) => {
                st.panics += 1;
                let msg = p
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_default();
                st.notes.push(format!("case {k}: panic: {msg}"));
            }
        }
    }
    let _ = std::panic::take_hook();
    st.seconds = t0.elapsed().as_secs_f64();
    st
}

/// This process's resident-memory peak (VmHWM), KiB; 0 where /proc is not there.
fn peak_rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|t| t.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok())
        .unwrap_or(0)
}

/// Runs `reader`'s cases in a child process under the address-space limit.
fn run_child(reader: &str, cases: usize) -> Stats {
    let exe = std::env::current_exe().unwrap();
    let t0 = Instant::now();
    let out = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {ADDRESS_SPACE_KB} && exec \"$0\" \"$@\""))
        .arg(&exe)
        .args(["fuzz_child", "--exact", "--ignored", "--nocapture", "--test-threads=1"])
        .env("TERRAPLAN_FUZZ_CHILD", reader)
        .env("TERRAPLAN_FUZZ_CHILD_CASES", cases.to_string())
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let tag = format!("FUZZ {reader}:");
    let line = stdout.lines().find_map(|l| l.find(&tag).map(|i| &l[i..]));
    let mut st = match (out.status.success(), line.and_then(Stats::parse)) {
        (true, Some(s)) => s,
        _ => {
            let last = stderr.lines().filter(|l| l.starts_with("CASE ")).last().unwrap_or("before the first case");
            panic!(
                "{reader}: the child process died ({:?}) at {last}; stdout:\n{stdout}\nstderr tail:\n{}",
                out.status,
                stderr.lines().rev().take(15).collect::<Vec<_>>().into_iter().rev().collect::<Vec<_>>().join("\n")
            );
        }
    };
    st.notes = stdout.lines().filter_map(|l| l.find("NOTE ").map(|i| l[i..].to_string())).collect();
    st.seconds = t0.elapsed().as_secs_f64();
    st
}

fn check_all(cases: usize) {
    let mut failures = Vec::new();
    for reader in READERS {
        let st = run_child(reader, cases);
        println!("{}", st.line(reader));
        for n in st.notes.iter().take(20) {
            println!("  {n}");
        }
        if st.panics + st.hangs + st.wrong + st.over_cap > 0 || st.ok + st.err != st.cases || st.cases != cases {
            failures.push(st.line(reader));
        }
    }
    assert!(
        failures.is_empty(),
        "readers that panicked, hung, answered wrong or over-allocated:\n{}",
        failures.join("\n")
    );
}

/// The child's entry point: runs the cases `TERRAPLAN_FUZZ_CHILD` names (nothing when unset,
/// e.g. in a plain `--ignored` run, where `fuzz_many_cases_per_reader` starts the children).
#[test]
#[ignore = "the child process of the fuzz tests, started by them"]
fn fuzz_child() {
    let Ok(reader) = std::env::var("TERRAPLAN_FUZZ_CHILD") else { return };
    let cases: usize = std::env::var("TERRAPLAN_FUZZ_CHILD_CASES").unwrap().parse().unwrap();
    let from: usize = std::env::var("TERRAPLAN_FUZZ_CHILD_FROM").ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    let st = run_cases(&reader, from, cases);
    println!("{}", st.line(&reader));
    for n in &st.notes {
        println!("NOTE {n}");
    }
}

/// A few hundred cases per reader (CI).
#[test]
fn fuzz_every_reader_briefly() {
    check_all(CI_CASES);
}

/// The big run: `TERRAPLAN_FUZZ_CASES` (default 10,000) cases per reader.
#[test]
#[ignore = "slow: TERRAPLAN_FUZZ_CASES=10000 cargo test --test fuzz_readers -- --ignored --nocapture"]
fn fuzz_many_cases_per_reader() {
    let n = std::env::var("TERRAPLAN_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(10_000);
    check_all(n);
}

/// The harness itself: a case that panics, one that allocates past the cap and one that
/// returns an error are each counted as such.
#[test]
fn the_harness_counts_panics_allocations_and_errors() {
    std::panic::set_hook(Box::new(|_| {}));
    let r = std::panic::catch_unwind(|| -> Outcome { panic!("boom") });
    let _ = std::panic::take_hook();
    assert!(r.is_err());
    LARGEST.store(0, Ordering::Relaxed);
    let v: Vec<u8> = Vec::with_capacity(ALLOC_CAP + 1);
    assert!(LARGEST.load(Ordering::Relaxed) > ALLOC_CAP, "the counting allocator saw the allocation");
    drop(v);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("N36W117_sub6.hgt");
    std::fs::write(&p, b"short").unwrap();
    assert!(matches!(read_case(&p, &dv_window()), Outcome::Err));
}
