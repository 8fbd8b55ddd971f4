//! KML 2.2 for viewing: cells as ground-clamped polygons, each UAV's route as an `absolute`
//! line string (depot → waypoints → depot) and its waypoints as points. KML `absolute`
//! altitudes are metres above sea level as Google Earth renders them (EGM96), so they are the
//! AMSL heights, not ellipsoidal ones; the document description says so.
//!
//! Element order follows the sequences of OGC's `ogckml22.xsd` (KML 2.2), which an XML schema
//! validator enforces: the files validate against it (`tests/geo_export.rs` runs xmllint with the
//! schema vendored in `tests/data/kml-schema/`).

use super::{GeoWaypoint, Prepared};

/// Route colours (KML aabbggrr), cycled by UAV index.
const COLOURS: [&str; 6] = ["ff0000ff", "ffff0000", "ff00aa00", "ff00aaff", "ffff00ff", "ffffff00"];

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A KML document with the given routes and cells (indices into `p.cells`).
pub(crate) fn document(p: &Prepared, routes: &[(usize, &Vec<GeoWaypoint>)], cells: &[usize], title: &str) -> String {
    let meta = p.meta("KML absolute altitudes: metres above mean sea level (EGM96 orthometric)");
    let mut s = String::new();
    s.push_str(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n<Document>\n",
    );
    s.push_str(&format!("<name>terraplan mission: {}</name>\n", esc(title)));
    let desc = format!(
        "{}{}\nCRS: {}\nVertical datum of the terrain: {}\nAltitudes: {}\nLocal origin: {:.7} N, {:.7} E",
        meta.generator,
        if meta.note.is_empty() { String::new() } else { format!("\n{}", meta.note) },
        meta.crs,
        meta.vertical_datum,
        meta.altitude_reference,
        meta.origin_lat,
        meta.origin_lon
    );
    s.push_str(&format!("<description>{}</description>\n", esc(&desc)));
    s.push_str("<Style id=\"cell\"><LineStyle><color>ff00ffff</color><width>1</width></LineStyle><PolyStyle><color>3300ffff</color></PolyStyle></Style>\n");
    for (uav, _) in routes {
        s.push_str(&format!(
            "<Style id=\"uav{uav}\"><LineStyle><color>{}</color><width>3</width></LineStyle></Style>\n",
            COLOURS[uav % COLOURS.len()]
        ));
    }
    // ExtendedData after the styles: the schema's AbstractFeatureType sequence is name,
    // description, …, styleUrl, StyleSelector*, Region, ExtendedData, then the Document's features.
    s.push_str("<ExtendedData>\n");
    for (k, v) in [
        ("generator", meta.generator.clone()),
        ("crs", meta.crs.clone()),
        ("vertical_datum", meta.vertical_datum.clone()),
        ("altitude_reference", meta.altitude_reference.clone()),
        ("synthetic", meta.synthetic.to_string()),
    ] {
        s.push_str(&format!("<Data name=\"{k}\"><value>{}</value></Data>\n", esc(&v)));
    }
    s.push_str("</ExtendedData>\n");
    if !cells.is_empty() {
        s.push_str("<Folder><name>cells</name>\n");
        for &k in cells {
            let ring: Vec<String> = p.cells[k].iter().map(|(lon, lat)| format!("{lon:.8},{lat:.8},0")).collect();
            s.push_str(&format!(
                "<Placemark><name>cell {k}</name><styleUrl>#cell</styleUrl><Polygon><altitudeMode>clampToGround</altitudeMode>\
                 <outerBoundaryIs><LinearRing><coordinates>{}</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>\n",
                ring.join(" ")
            ));
        }
        s.push_str("</Folder>\n");
    }
    let d = p.depot;
    for (uav, wps) in routes {
        s.push_str(&format!("<Folder><name>UAV {uav}</name>\n"));
        let mut coords = vec![format!("{:.8},{:.8},{:.2}", d.lon, d.lat, d.amsl)];
        coords.extend(wps.iter().map(|w| format!("{:.8},{:.8},{:.2}", w.at.lon, w.at.lat, w.at.amsl)));
        coords.push(format!("{:.8},{:.8},{:.2}", d.lon, d.lat, d.amsl));
        s.push_str(&format!(
            "<Placemark><name>UAV {uav} route</name><styleUrl>#uav{uav}</styleUrl><LineString><altitudeMode>absolute</altitudeMode>\
             <coordinates>{}</coordinates></LineString></Placemark>\n",
            coords.join(" ")
        ));
        s.push_str(&format!(
            "<Placemark><name>UAV {uav} depot</name><Point><altitudeMode>absolute</altitudeMode><coordinates>{:.8},{:.8},{:.2}</coordinates></Point></Placemark>\n",
            d.lon, d.lat, d.amsl
        ));
        for (k, w) in wps.iter().filter(|w| !w.transit).enumerate() {
            s.push_str(&format!(
                "<Placemark><name>UAV {uav} #{} (cell {})</name><description>pitch {:.1}°, heading {:.1}° true, {:.1} m AMSL</description>\
                 <Point><altitudeMode>absolute</altitudeMode><coordinates>{:.8},{:.8},{:.2}</coordinates></Point></Placemark>\n",
                k + 1,
                w.wp.id,
                w.pitch_deg,
                w.heading_true_deg,
                w.at.amsl,
                w.at.lon,
                w.at.lat,
                w.at.amsl
            ));
        }
        s.push_str("</Folder>\n");
    }
    s.push_str("</Document>\n</kml>\n");
    s
}
