//! GeoJSON (RFC 7946) for viewing: a FeatureCollection of cells (Polygon), each UAV's route
//! (LineString depot → waypoints → depot), the depot and the waypoints (Point). Positions are
//! `[lon, lat, h]` with h above the WGS 84 ellipsoid as RFC 7946 §4 specifies (EGM96 height +
//! geoid undulation); each waypoint's properties also carry its AMSL height. A `terraplan`
//! foreign member states CRS and datum.

use serde_json::{Value, json};

use super::{GeoPoint, GeoWaypoint, Prepared};

fn pos(p: &GeoPoint) -> Value {
    json!([p.lon, p.lat, (p.ell * 1000.0).round() / 1000.0])
}

/// The FeatureCollection with the given routes and cells (indices into `p.cells`).
pub(crate) fn collection(p: &Prepared, routes: &[(usize, &Vec<GeoWaypoint>)], cells: &[usize]) -> Value {
    let mut features = Vec::new();
    for &k in cells {
        let ring: Vec<Value> = p.cells[k].iter().map(|(lon, lat)| json!([lon, lat])).collect();
        features.push(json!({
            "type": "Feature",
            "geometry": { "type": "Polygon", "coordinates": [ring] },
            "properties": { "kind": "cell", "cell": k },
        }));
    }
    let d = &p.depot;
    for (uav, wps) in routes {
        let mut line = vec![pos(d)];
        line.extend(wps.iter().map(|w| pos(&w.at)));
        line.push(pos(d));
        features.push(json!({
            "type": "Feature",
            "geometry": { "type": "LineString", "coordinates": line },
            "properties": { "kind": "route", "uav": uav, "waypoints": wps.iter().filter(|w| !w.transit).count() },
        }));
        features.push(json!({
            "type": "Feature",
            "geometry": { "type": "Point", "coordinates": pos(d) },
            "properties": { "kind": "depot", "uav": uav, "amsl_m": d.amsl, "ellipsoidal_m": d.ell },
        }));
        for (k, w) in wps.iter().filter(|w| !w.transit).enumerate() {
            features.push(json!({
                "type": "Feature",
                "geometry": { "type": "Point", "coordinates": pos(&w.at) },
                "properties": {
                    "kind": "waypoint", "uav": uav, "order": k + 1, "cell": w.wp.id, "view": w.wp.view,
                    "amsl_m": w.at.amsl, "ellipsoidal_m": w.at.ell,
                    "gimbal_pitch_deg": w.pitch_deg, "heading_true_deg": w.heading_true_deg,
                },
            }));
        }
    }
    json!({
        "type": "FeatureCollection",
        "terraplan": p.meta("GeoJSON positions: metres above the WGS 84 ellipsoid (RFC 7946) = EGM96 height + geoid undulation; amsl_m properties: EGM96"),
        "features": features,
    })
}
