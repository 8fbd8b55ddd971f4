//! LAS/LAZ point clouds through the `las` crate (LAZ through its `laz` feature) into a DTM and a
//! DSM on one grid.
//!
//! - **DTM**: the ground returns (ASPRS classes `read.ground_classes`, default `[2]`) are
//!   triangulated (Delaunay, `spade`) and the TIN is sampled at the grid nodes, linearly or by
//!   natural neighbours ([`crate::terrain::tin`]), as PDAL and LAStools do. A node outside the
//!   ground points' hull or in a triangle with an edge longer than `read.max_edge_m` is void
//!   (`measured = false`) and goes through the hole policy (`fill_holes`, `max_void_fraction`).
//!   A cloud without any ground-class point is triangulated whole (with a note), unless
//!   `read.ground_only` asks to refuse it.
//! - **DSM**: the highest return of every class but noise (7, 18) in the cell centred on each
//!   node, `NaN` where a cell has none, never below the DTM at that node (a cell's highest
//!   return can sit lower than the TIN across the cell on a slope; the surface is never below the
//!   ground). It is [`TerrainData::dsm`].
//!
//! CRS: `read.crs`, else the file's WKT VLR (when the header's WKT bit is set, or when there are
//! no GeoTIFF keys) or its GeoTIFF-key VLRs, all resolved by GDAL: the keys are handed to GDAL's
//! GeoTIFF reader in a one-pixel TIFF in `/vsimem/` (GDAL has no other entry point for raw
//! GeoKeys), the WKT to `OSRSetFromUserInput`. Heights use the vertical unit of a compound CRS,
//! else the horizontal unit (the US convention for LiDAR in feet), which the report notes. A file
//! with no CRS at all is read as local coordinates (times `xy_unit_m`, default metres) without a
//! georeference.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use super::{ReadOptions, ReadReport, TerrainData, check_holes, fill_holes};
use crate::geo::{Crs, CrsKind, GeoRef, parse_user_crs};
use crate::terrain::GridCloud;
use crate::terrain::tin::{NodeGrid, tin_to_grid};
use crate::{Error, Result};

/// ASPRS class code of ground points.
pub const GROUND: u8 = 2;

/// ASPRS noise classes (low point, high noise), left out of the DSM.
pub const NOISE: [u8; 2] = [7, 18];

/// Largest grid built from a point cloud, nodes.
pub const MAX_NODES: usize = 50_000_000;

/// A little-endian TIFF of one 8-bit pixel carrying the GeoTIFF key VLRs (34735 directory,
/// 34736 doubles, 34737 ASCII) as tags, so that GDAL's GeoTIFF reader can interpret them.
fn geokey_tiff(dir: &[u8], doubles: Option<&[u8]>, ascii: Option<&[u8]>) -> Vec<u8> {
    // (tag, type, count, payload bytes) — type 2 ASCII, 3 SHORT, 4 LONG, 12 DOUBLE.
    let f64s = |v: &[f64]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let mut entries: Vec<(u16, u16, u32, Vec<u8>)> = vec![
        (256, 3, 1, 1u16.to_le_bytes().to_vec()),
        (257, 3, 1, 1u16.to_le_bytes().to_vec()),
        (258, 3, 1, 8u16.to_le_bytes().to_vec()),
        (259, 3, 1, 1u16.to_le_bytes().to_vec()),
        (262, 3, 1, 1u16.to_le_bytes().to_vec()),
        (273, 4, 1, vec![0; 4]), // strip offset, patched below
        (277, 3, 1, 1u16.to_le_bytes().to_vec()),
        (278, 3, 1, 1u16.to_le_bytes().to_vec()),
        (279, 4, 1, 1u32.to_le_bytes().to_vec()),
        (33550, 12, 3, f64s(&[1.0, 1.0, 0.0])),
        (33922, 12, 6, f64s(&[0.0; 6])),
        (34735, 3, (dir.len() / 2) as u32, dir[..dir.len() / 2 * 2].to_vec()),
    ];
    if let Some(d) = doubles {
        entries.push((34736, 12, (d.len() / 8) as u32, d[..d.len() / 8 * 8].to_vec()));
    }
    if let Some(a) = ascii {
        let mut a = a.to_vec();
        if a.last() != Some(&0) {
            a.push(0);
        }
        entries.push((34737, 2, a.len() as u32, a));
    }
    let ifd_len = 2 + 12 * entries.len() + 4;
    let mut blob_at = 8 + ifd_len;
    let mut ifd = (entries.len() as u16).to_le_bytes().to_vec();
    let mut blobs = Vec::new();
    let pixel_at = {
        let big: usize = entries.iter().filter(|e| e.3.len() > 4).map(|e| e.3.len() + e.3.len() % 2).sum();
        blob_at + big
    };
    for (tag, ty, count, mut payload) in entries {
        if tag == 273 {
            payload = (pixel_at as u32).to_le_bytes().to_vec();
        }
        ifd.extend_from_slice(&tag.to_le_bytes());
        ifd.extend_from_slice(&ty.to_le_bytes());
        ifd.extend_from_slice(&count.to_le_bytes());
        if payload.len() <= 4 {
            let mut v = payload.clone();
            v.resize(4, 0);
            ifd.extend_from_slice(&v);
        } else {
            ifd.extend_from_slice(&(blob_at as u32).to_le_bytes());
            blob_at += payload.len() + payload.len() % 2;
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
    out.push(0); // the pixel
    out
}

/// A GeoKeyDirectory (`u16` little-endian: version, revision, minor revision, key count, then four
/// `u16` per key) with its null keys (KeyID 0: libLAS and laspy pad the directory with one and count
/// it, which makes GDAL refuse the whole directory) and any keys beyond the VLR's end left out, and
/// the key count set to the keys kept; with that count (the bytes as they are when nothing is to be
/// left out, so SHORT values stored after the keys stay). `None` when no key is left; an error
/// message when real keys lie beyond the count (a count of 0, say), which GDAL would not read.
fn real_geokeys(dir: &[u8]) -> std::result::Result<Option<(Vec<u8>, usize)>, String> {
    let words: Vec<u16> = dir.chunks_exact(2).map(|w| u16::from_le_bytes([w[0], w[1]])).collect();
    let declared = usize::from(words[3]);
    let present: Vec<&[u16]> = words[4..].chunks_exact(4).collect();
    let keys: Vec<&[u16]> = present.iter().take(declared).copied().filter(|k| k[0] != 0).collect();
    if keys.is_empty() {
        // keys past a count of 0 are read by no one: refuse rather than read local metres
        let beyond = present.iter().skip(declared).filter(|k| k[0] != 0).count();
        return if beyond > 0 && declared == 0 {
            Err(format!("the GeoKeyDirectory counts 0 keys but holds {beyond}"))
        } else {
            Ok(None)
        };
    }
    if keys.len() == declared && declared <= present.len() {
        return Ok(Some((dir.to_vec(), declared)));
    }
    let mut out: Vec<u8> = words[..3].iter().flat_map(|w| w.to_le_bytes()).collect();
    out.extend_from_slice(&(keys.len() as u16).to_le_bytes());
    for k in &keys {
        out.extend(k.iter().flat_map(|w| w.to_le_bytes()));
    }
    Ok(Some((out, keys.len())))
}

/// The CRS GDAL makes of a LAS file's GeoTIFF key VLRs; `Ok(None)` when there are none (null keys
/// aside); an error, asking for `read.crs`, when GDAL makes no map CRS of them.
fn crs_from_geokeys(header: &las::Header, path: &Path) -> Result<Option<Crs>> {
    let find = |id: u16| {
        header
            .all_vlrs()
            .find(|v| v.user_id.trim_end_matches('\0') == "LASF_Projection" && v.record_id == id)
            .map(|v| v.data.as_slice())
    };
    let Some(dir) = find(34735) else { return Ok(None) };
    if dir.len() < 8 {
        return Err(Error::parse(path, "the GeoKeyDirectory VLR is shorter than its header"));
    }
    let Some((dir, keys)) = real_geokeys(dir)
        .map_err(|m| Error::parse(path, format!("{m}; give read.crs (EPSG:<code>, a PROJ string, WKT, or `local`)")))?
    else {
        return Ok(None);
    };
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name =
        format!("/vsimem/terraplan_geokeys_{}_{}.tif", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed));
    let tif = geokey_tiff(&dir, find(34736), find(34737));
    gdal::vsi::create_mem_file(&name, tif)
        .map_err(|e| Error::parse(path, format!("cannot stage the GeoTIFF keys for GDAL: {e}")))?;
    let result = (|| {
        let ds = gdal::Dataset::open(&name)
            .map_err(|e| Error::parse(path, format!("GDAL cannot read the GeoTIFF key VLRs: {e}")))?;
        // keys that GDAL makes no map CRS of: reading the coordinates as local metres could take
        // feet for metres, so the user says what they are
        let refuse = |why: String| {
            Error::parse(
                path,
                format!(
                    "the GeoTIFF key VLR holds {keys} GeoKeys, but GDAL makes no map CRS of them ({why}); give \
                     read.crs (EPSG:<code>, a PROJ string, WKT, or `local` with read.xy_unit_m and read.z_unit_m)"
                ),
            )
        };
        match ds.spatial_ref() {
            Ok(srs) => match Crs::from_srs(&srs) {
                Ok(Some(c)) => Ok(Some(c)),
                Ok(None) => Err(refuse(format!("a local or undefined CRS `{}`", srs.name().unwrap_or_default()))),
                Err(e) => Err(Error::parse(path, format!("unusable CRS in the GeoTIFF key VLRs: {e}"))),
            },
            Err(e) => Err(refuse(e.to_string())),
        }
    })();
    let _ = gdal::vsi::unlink_mem_file(&name);
    result
}

/// The CRS GDAL makes of a WKT VLR.
fn crs_from_wkt(wkt: &str, path: &Path) -> Result<Option<Crs>> {
    let srs = crate::geo::crs::srs_from_definition(wkt).map_err(|e| {
        Error::parse(
            path,
            format!(
                "unknown CRS: GDAL cannot read the WKT VLR ({e}): `{}…`; give read.crs",
                wkt.chars().take(60).collect::<String>()
            ),
        )
    })?;
    Crs::from_srs(&srs).map_err(|e| Error::parse(path, format!("unusable CRS in the WKT VLR: {e}")))
}

/// Checks the lengths and counts a LAS/LAZ header and its tables claim against the file's size,
/// before the `las` and `laz` crates allocate for them whole: an extended VLR's 64-bit length or
/// a LAZ chunk table's chunk count that is corrupt would otherwise be one allocation of up to
/// exabytes, and the process aborted.
fn check_sizes(path: &Path) -> Result<()> {
    use std::io::{Read, Seek, SeekFrom};
    let io = |e: std::io::Error| Error::io(path, e);
    let mut f = std::io::BufReader::new(std::fs::File::open(path).map_err(io)?);
    let len = f.get_ref().metadata().map_err(io)?.len();
    let raw = las::raw::Header::read_from(&mut f)
        .map_err(|e| Error::parse(path, format!("not a readable LAS/LAZ file: {e}")))?;
    let bad =
        |what: String| Error::parse(path, format!("corrupt LAS header: {what}, past the end of the {len}-byte file"));
    let start = u64::from(raw.offset_to_point_data);
    if start > len {
        return Err(bad(format!("the points start at byte {start}")));
    }
    if let Some(e) = &raw.evlr {
        let mut at = e.start_of_first_evlr;
        for k in 0..e.number_of_evlrs {
            if at.checked_add(60).is_none_or(|end| end > len) {
                return Err(bad(format!("extended VLR {k} starts at byte {at}")));
            }
            // reserved (2), user id (16), record id (2), then the u64 length
            f.seek(SeekFrom::Start(at + 20)).map_err(io)?;
            let mut b = [0u8; 8];
            f.read_exact(&mut b).map_err(io)?;
            let n = u64::from_le_bytes(b);
            at = match (at + 60).checked_add(n) {
                Some(end) if end <= len => end,
                _ => return Err(bad(format!("extended VLR {k} holds {n} bytes"))),
            };
        }
    }
    if raw.point_data_record_format & 0xC0 != 0 && start + 8 <= len {
        // LAZ: the chunk table's offset opens the point data (or closes the file when the writer
        // could not seek back), as the `laz` crate reads it.
        let mut read_i64 = |at: u64| -> Result<i64> {
            f.seek(SeekFrom::Start(at)).map_err(io)?;
            let mut b = [0u8; 8];
            f.read_exact(&mut b).map_err(io)?;
            Ok(i64::from_le_bytes(b))
        };
        let mut table = read_i64(start)?;
        if table <= start as i64 {
            table = read_i64(len - 8)?;
        }
        if table > start as i64 {
            let table = table as u64;
            if table.checked_add(8).is_none_or(|end| end > len) {
                return Err(bad(format!("the LAZ chunk table starts at byte {table}")));
            }
            let chunks = (read_i64(table)? as u64) >> 32;
            if chunks > len {
                return Err(bad(format!("the LAZ chunk table lists {chunks} chunks")));
            }
        }
    }
    Ok(())
}

/// Bytes of point records read per batch: memory follows the points actually in the file,
/// never the count a (possibly corrupt) header claims, which the `las` crate would allocate for
/// in one piece.
const BATCH_BYTES: u64 = 32 << 20;

/// Reads every point in batches of [`BATCH_BYTES`], handing each to `each`; errors on a truncated or
/// corrupt file (the LAZ decoder panics on some corrupt streams: that is an error too).
fn read_points(reader: &mut las::Reader, path: &Path, mut each: impl FnMut(&las::PointData)) -> Result<()> {
    let n_header = reader.header().number_of_points();
    let mut pd = las::PointDataBuilder::new().for_header(reader.header()).build();
    let per_batch = (BATCH_BYTES / pd.record_len().max(1) as u64).max(1);
    let mut total = 0u64;
    while total < n_header {
        let batch = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| reader.fill_points(per_batch, &mut pd)))
            .map_err(|payload| {
                let why = payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "decoder failure".into());
                Error::parse(path, format!("corrupt compressed point data (the LAZ decoder failed: {why})"))
            })?
            .map_err(|e| {
                Error::parse(path, format!("corrupt or truncated point data after {total} of {n_header} points: {e}"))
            })?;
        if batch == 0 {
            return Err(Error::parse(path, format!("truncated: header lists {n_header} points, {total} read")));
        }
        total += batch;
        each(&pd);
    }
    Ok(())
}

/// The cloud's CRS: `read.crs`, else the WKT VLR (when the header flags it), the GeoTIFF keys, an
/// unflagged WKT, or none (local metres, with a note).
fn cloud_crs(header: &las::Header, path: &Path, opts: &ReadOptions, notes: &mut Vec<String>) -> Result<Option<Crs>> {
    let wkt = header.get_wkt_crs_bytes().map(|b| String::from_utf8_lossy(b).trim_end_matches('\0').trim().to_string());
    // CRS: user > WKT (when flagged) > GeoTIFF keys > WKT > none.
    let crs = match &opts.crs {
        Some(s) => parse_user_crs(s)?,
        None => {
            let from_wkt = |w: &str| crs_from_wkt(w, path);
            let c = match (&wkt, header.has_wkt_crs()) {
                (Some(w), true) => from_wkt(w)?,
                // GeoKeys first; an unflagged WKT where they are absent or unreadable
                _ => match (crs_from_geokeys(&header, path), &wkt) {
                    (Ok(Some(c)), _) => Some(c),
                    (Ok(None) | Err(_), Some(w)) if !w.is_empty() => from_wkt(w)?,
                    (Ok(None), _) => None,
                    (Err(e), _) => return Err(e),
                },
            };
            if c.is_none() {
                notes.push("no CRS in the file: coordinates read as local metres, no georeference".into());
            }
            c
        }
    };
    Ok(crs)
}

/// The `read.window` as a box `[e_min, n_min, e_max, n_max]` in the cloud's CRS units, through a
/// provisional georeference at the data's corner; errors when it misses the data or there is no CRS.
fn window_box(
    header: &las::Header,
    path: &Path,
    opts: &ReadOptions,
    crs: Option<&Crs>,
    xy_u: f64,
    vd: &crate::geo::VerticalDatum,
) -> Result<Option<[f64; 4]>> {
    // Window: a box in CRS units through a provisional georeference at the data's corner.
    let b = header.bounds();
    let window_box = match (&opts.window, crs) {
        (Some(w), Some(c)) => {
            let g = GeoRef::projected(&c.definition, c.epsg, &c.name, b.min.x, b.min.y, vd.clone())
                .map_err(|e| Error::parse(path, e.to_string()))?;
            let r = g.window_to_local(w)?;
            let bx = [
                b.min.x + r.x_min / xy_u,
                b.min.y + r.y_min / xy_u,
                b.min.x + r.x_max / xy_u,
                b.min.y + r.y_max / xy_u,
            ];
            if bx[0] > b.max.x || bx[2] < b.min.x || bx[1] > b.max.y || bx[3] < b.min.y {
                let (la0, lo0) = g.to_geographic(0.0, 0.0);
                let (la1, lo1) = g.to_geographic((b.max.x - b.min.x) * xy_u, (b.max.y - b.min.y) * xy_u);
                return Err(Error::parse(
                    path,
                    format!(
                        "window lat {}..{}, lon {}..{} is outside the data (about lat {la0:.5}..{la1:.5}, lon {lo0:.5}..{lo1:.5})",
                        w.lat_min, w.lat_max, w.lon_min, w.lon_max
                    ),
                ));
            }
            Some(bx)
        }
        (Some(_), None) => {
            return Err(Error::parse(
                path,
                "a lat/lon window needs a georeferenced source; this one has no CRS (set read.crs)",
            ));
        }
        _ => None,
    };
    Ok(window_box)
}

/// How far a lone surface-model cell stands above every neighbour, and above the ground, before
/// it is named as probable noise (a bird, multipath): no tree or roof does that, a mast might.
pub const LONE_RETURN_M: f64 = 50.0;

/// A note naming the surface-model cells that stand more than [`LONE_RETURN_M`] above the ground
/// and above all their eight neighbours (the highest, where it is): they stay obstacles (a mast is
/// one), but an unclassified bird lifts waypoints and legs hundreds of metres.
fn lone_returns(dsm: &[f64], z: &[f64], nx: usize, ny: usize, x0: f64, y0: f64, c: f64) -> Option<String> {
    let mut worst: Option<(f64, usize)> = None;
    let mut count = 0usize;
    for j in 0..ny {
        for i in 0..nx {
            let k = j * nx + i;
            let v = dsm[k];
            if !(v.is_finite() && v - z[k] > LONE_RETURN_M) {
                continue;
            }
            let mut hi = f64::NEG_INFINITY;
            for b in j.saturating_sub(1)..(j + 2).min(ny) {
                for a in i.saturating_sub(1)..(i + 2).min(nx) {
                    let w = dsm[b * nx + a];
                    if (a, b) != (i, j) && w.is_finite() {
                        hi = hi.max(w);
                    }
                }
            }
            // Compared with the highest neighbour, or with the cell's own ground when its
            // neighbours are empty or lower (the DSM never goes below the DTM).
            let hi = hi.max(z[k]);
            if v - hi > LONE_RETURN_M {
                count += 1;
                if worst.is_none_or(|(w, _)| v - z[k] > w) {
                    worst = Some((v - z[k], k));
                }
            }
        }
    }
    let (h, k) = worst?;
    Some(format!(
        "{count} surface-model cell(s) stand more than {LONE_RETURN_M} m above the ground and all their neighbours, the \
         highest {h:.1} m up at local ({:.1}, {:.1}) m: likely unclassified noise (birds, multipath); they are kept as \
         obstacles, which lifts waypoints and legs near them (classify them 7 or 18 to drop them)",
        x0 + (k % nx) as f64 * c,
        y0 + (k / nx) as f64 * c
    ))
}

/// The DSM on the DTM's grid: the highest non-noise return per cell (cells `[i·c, (i + 1)·c)`),
/// never below the DTM, `NaN` where no return fell; and how many returns were binned.
fn dsm_over(surface: &[[f64; 3]], z: &[f64], grid: &NodeGrid, hi: [f64; 2]) -> (Vec<f64>, u64) {
    let (nx, ny, c) = (grid.nx, grid.ny, grid.dx);
    let [x_hi, y_hi] = hi;
    let mut dsm = vec![f64::NAN; nx * ny];
    let mut dsm_points = 0u64;
    for p in surface {
        // Cells are [i·c, (i + 1)·c); a return on the far edge of the ground box joins the last.
        let (fi, fj) = (p[0] / c, p[1] / c);
        if fi < 0.0 || fj < 0.0 || p[0] > x_hi || p[1] > y_hi {
            continue;
        }
        let (i, j) = ((fi as usize).min(nx - 1), (fj as usize).min(ny - 1));
        let k = j * nx + i;
        dsm_points += 1;
        if dsm[k].is_nan() || dsm[k] < p[2] {
            dsm[k] = p[2];
        }
    }
    for (d, g) in dsm.iter_mut().zip(z) {
        if d.is_finite() && *d < *g {
            *d = *g;
        }
    }
    (dsm, dsm_points)
}

/// Unit stage: metres per horizontal and per vertical unit (`read`, else the CRS's, the
/// vertical falling back to the horizontal with a note).
fn units(opts: &ReadOptions, crs: Option<&Crs>, notes: &mut Vec<String>) -> (f64, f64) {
    let xy_u = opts.xy_unit_m.or(crs.map(|c| c.unit_m)).unwrap_or(1.0);
    let z_u = match (opts.z_unit_m, crs.and_then(|c| c.vertical_unit_m)) {
        (Some(u), _) => u,
        (None, Some(u)) => u,
        (None, None) => {
            if (xy_u - 1.0).abs() > 1e-12 {
                notes.push(format!("no vertical unit in the file: heights taken in the horizontal unit ({xy_u} m)"));
            }
            xy_u
        }
    };
    (xy_u, z_u)
}

/// Points `[x, y, z]`.
type Points = Vec<[f64; 3]>;

/// Point stage: the finite non-noise returns in the window (`surface`) and the ground-class ones
/// among them (all of them, with a note, when there is none and `read.ground_only` is off), and
/// how many were read.
fn collect_points(
    reader: &mut las::Reader,
    path: &Path,
    opts: &ReadOptions,
    window_box: Option<[f64; 4]>,
    notes: &mut Vec<String>,
) -> Result<(Points, Points, u64)> {
    let (mut ground, mut surface) = (Vec::new(), Vec::new());
    let mut read_n = 0u64;
    let keep = |x: f64, y: f64| window_box.is_none_or(|bx| x >= bx[0] && x <= bx[2] && y >= bx[1] && y <= bx[3]);
    read_points(reader, path, |data| {
        for (((x, y), z), c) in data.x().zip(data.y()).zip(data.z()).zip(data.classification()) {
            read_n += 1;
            if !keep(x, y) || !(x.is_finite() && y.is_finite() && z.is_finite()) || NOISE.contains(&c) {
                continue;
            }
            surface.push([x, y, z]);
            if opts.ground_classes.contains(&c) {
                ground.push([x, y, z]);
            }
        }
    })?;
    if ground.is_empty() {
        let within = match &opts.window {
            Some(w) => {
                format!(" inside read.window (lat {}…{}, lon {}…{})", w.lat_min, w.lat_max, w.lon_min, w.lon_max)
            }
            None => String::new(),
        };
        if read_n == 0 {
            return Err(Error::parse(path, "the file holds no points: nothing to make a terrain of"));
        }
        if surface.is_empty() {
            return Err(Error::parse(
                path,
                format!(
                    "no point to make a terrain of among {read_n}{within}: every one is noise (ASPRS classes 7 and \
                     18){}, so there is no ground and no surface; reclassify the cloud{}",
                    if opts.window.is_some() { " or outside the window" } else { "" },
                    if opts.window.is_some() { " or widen read.window" } else { "" }
                ),
            ));
        }
        if opts.ground_only {
            return Err(Error::parse(
                path,
                format!(
                    "no point of the ground classes {:?} among the {} non-noise returns{within}; set \
                     read.ground_classes to the classes that are ground here, or turn read.ground_only off to \
                     triangulate every return",
                    opts.ground_classes,
                    surface.len()
                ),
            ));
        }
        notes.push(format!(
            "no point of the ground classes {:?}: the DTM is triangulated from all {} non-noise returns",
            opts.ground_classes,
            surface.len()
        ));
        ground = surface.clone();
    }
    if ground.len() < 3 {
        return Err(Error::parse(path, format!("{} ground points kept; at least 3 are needed", ground.len())));
    }
    Ok((ground, surface, read_n))
}

/// The grid a cloud is sampled on: cell size, ground-point spacing, longest TIN edge kept, nodes.
struct Layout {
    spacing: f64,
    c: f64,
    max_edge: f64,
    nx: usize,
    ny: usize,
}

/// Layout stage: the grid over the local ground box `[0, x_hi] × [0, y_hi]` (`read.cell_m`, else
/// twice the mean ground-point spacing, with a note), refused when degenerate or too large.
fn layout(
    path: &Path,
    opts: &ReadOptions,
    ground: &[[f64; 3]],
    hi: [f64; 2],
    notes: &mut Vec<String>,
) -> Result<Layout> {
    let [x_hi, y_hi] = hi;
    let area = x_hi * y_hi;
    if !(area > 0.0 && area.is_finite()) {
        return Err(Error::parse(path, "the ground points are collinear or not finite: no area to grid"));
    }
    // each ground position once: overlapping strips repeat points, which would shrink the
    // spacing, the grid and the longest TIN edge kept (and leave holes in the TIN)
    let distinct = {
        let mut keys: Vec<(i64, i64)> =
            ground.iter().map(|p| ((p[0] * 1000.0).round() as i64, (p[1] * 1000.0).round() as i64)).collect();
        keys.sort_unstable();
        keys.dedup();
        keys.len()
    };
    if distinct < ground.len() {
        notes.push(format!(
            "{} ground points repeat another's position (overlapping strips?): the ground spacing counts each \
             position once",
            ground.len() - distinct
        ));
    }
    let spacing = (area / distinct.max(1) as f64).sqrt();
    let c = match opts.cell_m {
        Some(c) => c,
        None => {
            let c = 2.0 * spacing;
            notes
                .push(format!("cell_m not given: a {c:.2} m grid, twice the mean ground-point spacing {spacing:.2} m"));
            c
        }
    };
    let max_edge = opts.max_edge_m.unwrap_or(3.0 * c.max(spacing));
    let nx = ((x_hi / c) - 1e-9).ceil().max(1.0) as usize;
    let ny = ((y_hi / c) - 1e-9).ceil().max(1.0) as usize;
    if nx < 2 || ny < 2 {
        return Err(Error::parse(path, format!("cell_m {c} m gives a {nx} × {ny} grid; make it smaller")));
    }
    if nx.saturating_mul(ny) > MAX_NODES {
        return Err(Error::parse(
            path,
            format!("cell_m {c} m gives a {nx} × {ny} grid, more than {MAX_NODES} nodes; make it larger"),
        ));
    }
    Ok(Layout { spacing, c, max_edge, nx, ny })
}

/// Reads a LAS/LAZ file into a DTM (the grid) and a DSM.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<TerrainData> {
    crate::geo::crs::init_gdal();
    check_sizes(path)?;
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut reader = las::Reader::new(std::io::BufReader::new(f))
        .map_err(|e| Error::parse(path, format!("not a readable LAS/LAZ file: {e}")))?;
    let header = reader.header().clone();
    let mut notes = Vec::new();
    let crs = cloud_crs(&header, path, opts, &mut notes)?;
    if crs.as_ref().is_some_and(|c| c.kind == CrsKind::Geographic) {
        return Err(Error::parse(
            path,
            "point clouds in geographic degrees are not supported; reproject to a projected CRS",
        ));
    }
    if header.number_of_points() == 0 {
        return Err(Error::parse(path, "the file holds no points: nothing to make a terrain of"));
    }
    if crs.is_none() && opts.crs.is_none() && opts.xy_unit_m.is_none() {
        let b = header.bounds();
        let n = (header.number_of_points() as f64).max(1.0);
        let spacing = (b.max.x - b.min.x).max(b.max.y - b.min.y) / n.sqrt();
        super::refuse_degrees_as_metres(path, spacing, [b.min.x, b.max.x], [b.min.y, b.max.y])?;
    }
    let (xy_u, z_u) = units(opts, crs.as_ref(), &mut notes);
    let vd = opts
        .vertical_datum
        .clone()
        .or_else(|| crs.as_ref().and_then(|c| c.vertical.clone()))
        .unwrap_or(crate::geo::VerticalDatum::Unknown);
    let window_box = window_box(&header, path, opts, crs.as_ref(), xy_u, &vd)?;
    let (ground, surface, read_n) = collect_points(&mut reader, path, opts, window_box, &mut notes)?;
    let e0 = ground.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
    let n0 = ground.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    let to_local = |p: &[f64; 3]| [(p[0] - e0) * xy_u, (p[1] - n0) * xy_u, p[2] * z_u];
    let ground: Vec<[f64; 3]> = ground.iter().map(to_local).collect();
    let surface: Vec<[f64; 3]> = surface.iter().map(to_local).collect();
    let (x_hi, y_hi) = ground.iter().fold((0.0f64, 0.0f64), |(a, b), p| (a.max(p[0]), b.max(p[1])));
    let (lo, hi) = ground.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[2]), b.max(p[2])));
    let Layout { spacing, c, max_edge, nx, ny } = layout(path, opts, &ground, [x_hi, y_hi], &mut notes)?;
    let grid = NodeGrid { nx, ny, x0: 0.5 * c, y0: 0.5 * c, dx: c, dy: c };
    let mut z =
        tin_to_grid(&ground, &grid, max_edge, opts.interpolation).map_err(|e| Error::parse(path, e.to_string()))?;
    let measured: Vec<bool> = z.iter().map(|v| v.is_finite()).collect();
    let holes = measured.iter().filter(|m| !**m).count() as u64;
    check_holes(
        path,
        holes,
        (nx * ny) as u64,
        opts,
        &format!("grid nodes (outside the ground TIN or under a TIN edge longer than max_edge_m = {max_edge:.2} m)"),
    )?;
    fill_holes(&mut z, nx, ny).map_err(|e| Error::parse(path, e.to_string()))?;
    let (dsm, dsm_points) = dsm_over(&surface, &z, &grid, [x_hi, y_hi]);
    let mut report = ReadReport {
        points_read: read_n,
        points_kept: ground.len() as u64,
        holes_filled: holes,
        xy_unit_m: xy_u,
        z_unit_m: z_u,
        native_spacing_m: [spacing, spacing],
        source_z_range: [lo, hi],
        notes,
        dsm_points,
        ..Default::default()
    };
    report.notes.push(format!(
        "DTM: TIN of {} ground points, {:?} interpolation, max edge {max_edge:.2} m; DSM: highest of {dsm_points} returns per cell",
        ground.len(),
        opts.interpolation
    ));
    if let Some(n) = lone_returns(&dsm, &z, nx, ny, grid.x0, grid.y0, c) {
        report.notes.push(n);
    }
    let mut g = GridCloud::new(nx, ny, grid.x0, grid.y0, c, c, z).map_err(|e| Error::parse(path, e.to_string()))?;
    g.filled = holes as usize;
    let georef = match &crs {
        Some(cr) => Some(
            GeoRef::projected(&cr.definition, cr.epsg, &cr.name, e0, n0, vd.clone())
                .map_err(|e| Error::parse(path, e.to_string()))?,
        ),
        None => None,
    };
    report.crs =
        georef.as_ref().map(|g| g.crs.clone()).unwrap_or_else(|| "none: local metres (no georeference)".into());
    report.vertical_datum = vd.describe();
    Ok(TerrainData { grid: g, georef, report, measured, dsm: Some(dsm) })
}
