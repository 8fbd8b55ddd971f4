//! The area to survey as a polygon (with holes), as survey teams draw it: which cells of the grid
//! over its bounding box are kept, and why the others are not.
//!
//! A cell is kept when its footprint overlaps the polygon (less its holes) by at least
//! `min_cell_coverage` of its area, and no more than `max_cell_void` of the raw terrain nodes
//! under it are unknown (nodata, filled holes). Overlap is measured on a 24 × 24 sample grid per
//! cell (±0.2 % of the area: far finer than any threshold a user sets).
//!
//! Polygon files: GeoJSON (a Polygon or MultiPolygon geometry, Feature or FeatureCollection; the
//! first polygon is used, positions are `[lon, lat]`) and KML (the first `<Polygon>`'s
//! `<outerBoundaryIs>` and `<innerBoundaryIs>` rings, `lon,lat[,alt]`). KML is read by scanning
//! for those elements rather than with an XML library: only the coordinates of one polygon are
//! needed, and the project has no XML dependency.

use serde_json::Value;

use crate::terrain::Rect;
use crate::{Error, Result};

/// A polygon with holes in local metres (rings not closed: the last vertex joins the first).
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    pub outer: Vec<[f64; 2]>,
    pub holes: Vec<Vec<[f64; 2]>>,
}

/// Whether segments `a–b` and `c–d` cross (touching at shared end points does not count).
fn segments_cross(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
    let (d1, d2) = (orient(c, d, a), orient(c, d, b));
    let (d3, d4) = (orient(a, b, c), orient(a, b, d));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// Drops a closing vertex equal to the first.
fn open_ring(mut r: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    if r.len() > 1 && r.first() == r.last() {
        r.pop();
    }
    r
}

fn ring_area(r: &[[f64; 2]]) -> f64 {
    let n = r.len();
    0.5 * (0..n).map(|k| r[k][0] * r[(k + 1) % n][1] - r[(k + 1) % n][0] * r[k][1]).sum::<f64>()
}

/// Even-odd point-in-ring test.
fn in_ring(r: &[[f64; 2]], x: f64, y: f64) -> bool {
    let mut inside = false;
    let n = r.len();
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (r[i], r[j]);
        if (a[1] > y) != (b[1] > y) && x < (b[0] - a[0]) * (y - a[1]) / (b[1] - a[1]) + a[0] {
            inside = !inside;
        }
        j = i;
    }
    inside
}

impl Polygon {
    /// A polygon, checked: every ring has at least 3 distinct vertices, a non-zero area, finite
    /// coordinates and no self-intersection. `key` names the config key in errors.
    pub fn new(outer: Vec<[f64; 2]>, holes: Vec<Vec<[f64; 2]>>, key: &str) -> Result<Self> {
        let outer = open_ring(outer);
        let holes: Vec<_> = holes.into_iter().map(open_ring).collect();
        for (k, r) in std::iter::once(&outer).chain(&holes).enumerate() {
            let what = if k == 0 { "the outer ring".to_string() } else { format!("hole {k}") };
            if r.len() < 3 {
                return Err(Error::input(key, format!("{what} has {} vertices; a polygon needs at least 3", r.len())));
            }
            if let Some(p) = r.iter().find(|p| !(p[0].is_finite() && p[1].is_finite())) {
                return Err(Error::input(key, format!("{what}: vertex {p:?} is not finite")));
            }
            let n = r.len();
            for i in 0..n {
                for j in i + 1..n {
                    if (j + 1) % n == i || j == i + 1 {
                        continue;
                    }
                    if segments_cross(r[i], r[(i + 1) % n], r[j], r[(j + 1) % n]) {
                        return Err(Error::input(
                            key,
                            format!(
                                "{what} intersects itself: edge {i} ({:?} → {:?}) crosses edge {j} ({:?} → {:?})",
                                r[i],
                                r[(i + 1) % n],
                                r[j],
                                r[(j + 1) % n]
                            ),
                        ));
                    }
                }
            }
            if ring_area(r).abs() < 1e-6 {
                return Err(Error::input(
                    key,
                    format!("{what} encloses no area (its vertices are collinear or repeated)"),
                ));
            }
        }
        // a hole outside the outer ring takes nothing out of the area: most likely a ring in the
        // wrong place (another polygon's, or lat/lon swapped)
        for (k, h) in holes.iter().enumerate() {
            if let Some(p) = h.iter().find(|p| !in_ring(&outer, p[0], p[1])) {
                return Err(Error::input(
                    key,
                    format!("hole {}: vertex {p:?} lies outside the outer ring; a hole must lie inside it", k + 1),
                ));
            }
        }
        Ok(Polygon { outer, holes })
    }

    /// Whether `(x, y)` is inside the outer ring and outside every hole.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        in_ring(&self.outer, x, y) && !self.holes.iter().any(|h| in_ring(h, x, y))
    }

    /// The bounding rectangle of the outer ring.
    pub fn bbox(&self) -> Rect {
        let f = |k: usize, hi: bool| {
            self.outer
                .iter()
                .map(|p| p[k])
                .fold(if hi { f64::NEG_INFINITY } else { f64::INFINITY }, |a, b| if hi { a.max(b) } else { a.min(b) })
        };
        Rect { x_min: f(0, false), y_min: f(1, false), x_max: f(0, true), y_max: f(1, true) }
    }

    /// Share of `cell` inside the polygon, on a 24 × 24 sample grid.
    pub fn coverage(&self, cell: &Rect) -> f64 {
        const K: usize = 24;
        let mut inside = 0;
        for j in 0..K {
            let y = cell.y_min + (j as f64 + 0.5) / K as f64 * cell.height();
            for i in 0..K {
                let x = cell.x_min + (i as f64 + 0.5) / K as f64 * cell.width();
                inside += self.contains(x, y) as usize;
            }
        }
        inside as f64 / (K * K) as f64
    }
}

/// Distance from point `p` to segment `a–b`.
fn point_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

impl Polygon {
    /// Whether the segment `a–b` stays at least `r` away from the polygon (outer ring): it neither
    /// enters it nor comes within `r` of an edge. With `r = 0`, whether it keeps out of it.
    pub fn segment_clear(&self, a: [f64; 2], b: [f64; 2], r: f64) -> bool {
        if in_ring(&self.outer, a[0], a[1]) || in_ring(&self.outer, b[0], b[1]) {
            return false;
        }
        let n = self.outer.len();
        (0..n).all(|k| {
            let (c, d) = (self.outer[k], self.outer[(k + 1) % n]);
            if segments_cross(a, b, c, d) {
                return false;
            }
            let dist = point_segment(a, c, d)
                .min(point_segment(b, c, d))
                .min(point_segment(c, a, b))
                .min(point_segment(d, a, b));
            dist >= r
        })
    }

    /// Points just outside each vertex of the outer ring, `r + 1` m from both adjacent edges'
    /// lines (along the vertex's outward bisector): the corners a shortest path around the
    /// polygon turns at, kept clear by the safety radius.
    pub fn corner_points(&self, r: f64) -> Vec<[f64; 2]> {
        let o = &self.outer;
        let n = o.len();
        let ccw = ring_area(o) > 0.0;
        let normal = |p: [f64; 2], q: [f64; 2]| {
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            let l = dx.hypot(dy).max(1e-12);
            if ccw { [dy / l, -dx / l] } else { [-dy / l, dx / l] }
        };
        (0..n)
            .map(|k| {
                let (prev, v, next) = (o[(k + n - 1) % n], o[k], o[(k + 1) % n]);
                let (n1, n2) = (normal(prev, v), normal(v, next));
                let m = [n1[0] + n2[0], n1[1] + n2[1]];
                let ml = m[0].hypot(m[1]).max(1e-12);
                let m = [m[0] / ml, m[1] / ml];
                let t = (r + 1.0) / (m[0] * n1[0] + m[1] * n1[1]).max(0.2);
                [v[0] + t * m[0], v[1] + t * m[1]]
            })
            .collect()
    }
}

/// Rings read from a polygon file, as `[lon, lat]` pairs: the outer ring, then the holes.
pub fn read_polygon_file(path: &std::path::Path) -> Result<(Vec<[f64; 2]>, Vec<Vec<[f64; 2]>>)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let name = path.to_string_lossy().to_ascii_lowercase();
    if name.ends_with(".kml") {
        return kml_rings(&text).map_err(|m| Error::parse(path, m));
    }
    if name.ends_with(".geojson") || name.ends_with(".json") {
        let v: Value = serde_json::from_str(&text).map_err(|e| Error::parse(path, format!("not JSON: {e}")))?;
        return geojson_rings(&v).map_err(|m| Error::parse(path, m));
    }
    Err(Error::parse(path, "a polygon file must be GeoJSON (.geojson, .json) or KML (.kml)"))
}

fn geojson_rings(v: &Value) -> std::result::Result<(Vec<[f64; 2]>, Vec<Vec<[f64; 2]>>), String> {
    let geom = match v["type"].as_str() {
        Some("FeatureCollection") => {
            let fs = v["features"].as_array().ok_or("FeatureCollection without features")?;
            let mut polys = Vec::new();
            for f in fs {
                match geojson_rings(f) {
                    Ok(p) => polys.push(p),
                    // a feature of several polygons is refused as a file of them is
                    Err(e) if e.contains(ONE_A_FILE) => return Err(e),
                    Err(_) => {}
                }
            }
            if polys.len() > 1 {
                return Err(more_than_one(polys.len()));
            }
            return polys.into_iter().next().ok_or_else(|| "no feature holds a Polygon or MultiPolygon".to_string());
        }
        Some("Feature") => &v["geometry"],
        _ => v,
    };
    let rings = match geom["type"].as_str() {
        Some("Polygon") => &geom["coordinates"],
        Some("MultiPolygon") => {
            let parts = geom["coordinates"].as_array().map_or(0, Vec::len);
            if parts > 1 {
                return Err(more_than_one(parts));
            }
            &geom["coordinates"][0]
        }
        Some(t) => return Err(format!("geometry type {t}: expected Polygon or MultiPolygon")),
        None => return Err("no geometry type".into()),
    };
    let rings = rings.as_array().ok_or("polygon coordinates are not an array of rings")?;
    let parse = |r: &Value| -> std::result::Result<Vec<[f64; 2]>, String> {
        r.as_array()
            .ok_or("a ring is not an array of positions")?
            .iter()
            .map(|p| match (p[0].as_f64(), p[1].as_f64()) {
                (Some(lon), Some(lat)) => Ok([lon, lat]),
                _ => Err(format!("position {p} is not [lon, lat]")),
            })
            .collect()
    };
    let mut it = rings.iter();
    let outer = parse(it.next().ok_or("a polygon without rings")?)?;
    let holes = it.map(parse).collect::<std::result::Result<_, _>>()?;
    Ok((outer, holes))
}

/// A file of several polygons: only one was read, and the others were dropped without a word (an
/// AOI part not surveyed, or a no-fly zone flown through).
fn more_than_one(n: usize) -> String {
    format!(
        "it holds {n} polygons, and {ONE_A_FILE}: split it (for no-fly zones, one [[no_fly]] entry per polygon; for \
         the AOI, one run per area, or one polygon around them)"
    )
}

const ONE_A_FILE: &str = "terraplan reads one polygon a file";

fn kml_rings(text: &str) -> std::result::Result<(Vec<[f64; 2]>, Vec<Vec<[f64; 2]>>), String> {
    let count = text.matches("<Polygon").count();
    if count > 1 {
        return Err(more_than_one(count));
    }
    let start = text.find("<Polygon").ok_or("no <Polygon> element")?;
    let end = text[start..].find("</Polygon>").map(|e| start + e).ok_or("<Polygon> is not closed")?;
    let poly = &text[start..end];
    let coords_in = |block: &str| -> std::result::Result<Vec<[f64; 2]>, String> {
        let a = block.find("<coordinates>").ok_or("a boundary without <coordinates>")? + "<coordinates>".len();
        let b = block[a..].find("</coordinates>").ok_or("<coordinates> is not closed")? + a;
        block[a..b]
            .split_whitespace()
            .map(|t| {
                let mut f = t.split(',').map(str::parse::<f64>);
                match (f.next(), f.next()) {
                    (Some(Ok(lon)), Some(Ok(lat))) => Ok([lon, lat]),
                    _ => Err(format!("coordinate `{t}` is not lon,lat[,alt]")),
                }
            })
            .collect()
    };
    let blocks = |tag: &str| -> Vec<&str> {
        let open = format!("<{tag}>");
        let close = format!("</{tag}>");
        let mut out = Vec::new();
        let mut rest = poly;
        while let Some(a) = rest.find(&open) {
            let Some(b) = rest[a..].find(&close) else { break };
            out.push(&rest[a..a + b]);
            rest = &rest[a + b..];
        }
        out
    };
    let outer = blocks("outerBoundaryIs").first().map(|b| coords_in(b)).ok_or("no <outerBoundaryIs>")??;
    let holes = blocks("innerBoundaryIs").iter().map(|b| coords_in(b)).collect::<std::result::Result<_, _>>()?;
    Ok((outer, holes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, s: f64) -> Vec<[f64; 2]> {
        vec![[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]]
    }

    #[test]
    fn coverage_and_holes() {
        let p = Polygon::new(square(0.0, 0.0, 100.0), vec![square(40.0, 40.0, 20.0)], "aoi.polygon").unwrap();
        assert!(p.contains(10.0, 10.0) && !p.contains(50.0, 50.0) && !p.contains(150.0, 10.0));
        let full = Rect { x_min: 0.0, y_min: 0.0, x_max: 30.0, y_max: 30.0 };
        assert!((p.coverage(&full) - 1.0).abs() < 1e-12);
        let half = Rect { x_min: 80.0, y_min: 0.0, x_max: 120.0, y_max: 40.0 };
        assert!((p.coverage(&half) - 0.5).abs() < 1e-12);
        let hole = Rect { x_min: 40.0, y_min: 40.0, x_max: 60.0, y_max: 60.0 };
        assert_eq!(p.coverage(&hole), 0.0);
    }

    #[test]
    fn segments_around_a_zone_and_its_corners() {
        let z = Polygon::new(square(100.0, 100.0, 100.0), vec![], "no_fly").unwrap();
        assert!(!z.segment_clear([0.0, 150.0], [300.0, 150.0], 0.0), "straight through");
        assert!(z.segment_clear([0.0, 50.0], [300.0, 50.0], 10.0), "50 m south of it");
        assert!(!z.segment_clear([0.0, 95.0], [300.0, 95.0], 10.0), "within the radius");
        assert!(z.segment_clear([0.0, 95.0], [300.0, 95.0], 0.0));
        let c = z.corner_points(10.0);
        assert_eq!(c.len(), 4);
        for p in &c {
            assert!(!z.contains(p[0], p[1]));
            // 11 m from both edge lines at a right-angled corner
            let dx = (p[0] - 100.0).abs().min((p[0] - 200.0).abs());
            let dy = (p[1] - 100.0).abs().min((p[1] - 200.0).abs());
            assert!((dx - 11.0).abs() < 1e-9 && (dy - 11.0).abs() < 1e-9, "{p:?}");
        }
        // a path around it through two corners keeps the radius
        assert!(z.segment_clear([0.0, 150.0], c[0], 10.0) || z.segment_clear([0.0, 150.0], c[3], 10.0));
    }

    #[test]
    fn bad_polygons_are_refused_naming_the_key() {
        let bow = vec![[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]];
        let e = Polygon::new(bow, vec![], "aoi.polygon").unwrap_err().to_string();
        assert!(e.contains("aoi.polygon") && e.contains("intersects itself"), "{e}");
        let e = Polygon::new(vec![[0.0, 0.0], [1.0, 1.0]], vec![], "aoi.polygon").unwrap_err().to_string();
        assert!(e.contains("at least 3"), "{e}");
        let e = Polygon::new(vec![[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], vec![], "aoi.polygon").unwrap_err().to_string();
        assert!(e.contains("no area"), "{e}");
        // a closed ring (first vertex repeated) is fine
        assert!(Polygon::new(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0]], vec![], "k").is_ok());
        // a hole inside is fine; one outside, or across the outer ring, is refused
        let sq = |x0: f64, y0: f64, s: f64| vec![[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]];
        assert!(Polygon::new(sq(0.0, 0.0, 10.0), vec![sq(2.0, 2.0, 3.0)], "aoi.holes").is_ok());
        for hole in [sq(20.0, 20.0, 3.0), sq(8.0, 8.0, 5.0)] {
            let e = Polygon::new(sq(0.0, 0.0, 10.0), vec![hole], "aoi.holes").unwrap_err().to_string();
            assert!(e.contains("aoi.holes") && e.contains("hole 1") && e.contains("outside the outer ring"), "{e}");
        }
    }

    /// A file of several polygons was read as its first alone (an AOI part not surveyed, a no-fly
    /// zone flown through): it is refused, with what to do.
    #[test]
    fn files_of_several_polygons_are_refused() {
        let sq = |x: f64| serde_json::json!([[[x, 32.69], [x + 0.01, 32.69], [x + 0.01, 32.70], [x, 32.69]]]);
        let multi = serde_json::json!({"type": "MultiPolygon", "coordinates": [sq(-117.25), sq(-117.27)]});
        let two = serde_json::json!({"type": "FeatureCollection", "features": [
            {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": sq(-117.25)}},
            {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": sq(-117.27)}}]});
        let feature = serde_json::json!({"type": "FeatureCollection", "features": [
            {"type": "Feature", "geometry": multi.clone()}]});
        for v in [multi, two, feature] {
            let e = geojson_rings(&v).unwrap_err();
            assert!(e.contains("2 polygons") && e.contains("[[no_fly]]"), "{e}");
        }
        let one = serde_json::json!({"type": "MultiPolygon", "coordinates": [sq(-117.25)]});
        assert!(geojson_rings(&one).is_ok());
        let ring = "<outerBoundaryIs><LinearRing><coordinates>-117.25,32.69 -117.24,32.69 -117.24,32.70 \
                    -117.25,32.69</coordinates></LinearRing></outerBoundaryIs>";
        let kml =
            format!("<kml><MultiGeometry><Polygon>{ring}</Polygon><Polygon>{ring}</Polygon></MultiGeometry></kml>");
        assert!(kml_rings(&kml).unwrap_err().contains("2 polygons"));
        assert!(kml_rings(&format!("<kml><Polygon>{ring}</Polygon></kml>")).is_ok());
    }

    #[test]
    fn geojson_and_kml_rings() {
        let gj: Value = serde_json::json!({"type": "FeatureCollection", "features": [
            {"type": "Feature", "geometry": {"type": "Point", "coordinates": [1, 2]}},
            {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [
                [[-117.25, 32.69], [-117.24, 32.69], [-117.24, 32.70], [-117.25, 32.69]],
                [[-117.245, 32.692], [-117.244, 32.692], [-117.244, 32.693], [-117.245, 32.692]]]}}]});
        let (o, h) = geojson_rings(&gj).unwrap();
        assert_eq!(o.len(), 4);
        assert_eq!(h.len(), 1);
        assert_eq!(o[1], [-117.24, 32.69]);
        let kml = "<kml><Placemark><Polygon><outerBoundaryIs><LinearRing><coordinates>-117.25,32.69,0 -117.24,32.69,0 \
                   -117.24,32.70,0 -117.25,32.69,0</coordinates></LinearRing></outerBoundaryIs><innerBoundaryIs><LinearRing>\
                   <coordinates>-117.245,32.692 -117.244,32.692 -117.244,32.693</coordinates></LinearRing></innerBoundaryIs>\
                   </Polygon></Placemark></kml>";
        let (o2, h2) = kml_rings(kml).unwrap();
        assert_eq!(o2, o);
        assert_eq!(h2[0].len(), 3);
        assert!(kml_rings("<kml/>").unwrap_err().contains("Polygon"));
    }
}
