//! QGroundControl `.plan` files (JSON, plan version 1, mission version 2), with the items of
//! `mission_items` (take-off, DO_CHANGE_SPEED, per waypoint NAV_WAYPOINT with a hold,
//! gimbal pitch/yaw with the lock flags, NAV_DELAY and one image capture, then RTL). Unset
//! parameters (NaN in MAVLink, such as the NAV_WAYPOINT yaw that keeps the heading mode) are
//! written as `null`, as QGroundControl itself does: JSON has no NaN, and QGroundControl reads
//! `null` back as NaN.

use serde_json::{Value, json};

use super::{GeoWaypoint, Item, Prepared, check_items, cmd};

fn item(jump: u32, it: &Item) -> Value {
    json!({
        "type": "SimpleItem",
        "command": it.command,
        "frame": it.frame,
        "params": it.params.iter().map(|p| p.map_or(Value::Null, |v| json!(v))).collect::<Vec<_>>(),
        "autoContinue": true,
        "doJumpId": jump,
    })
}

/// The `.plan` document of one UAV.
pub(crate) fn plan(p: &Prepared, wps: &[GeoWaypoint]) -> Value {
    let items: Vec<Value> =
        super::mission_items(p, wps).iter().enumerate().map(|(k, it)| item(k as u32 + 1, it)).collect();
    let h = p.home;
    json!({
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "terraplan": p.meta("AMSL: EGM96 orthometric metres (MAV_FRAME_GLOBAL, frame 0); plannedHomePosition too"),
        "mission": {
            "version": 2,
            "firmwareType": p.opts.firmware.mav_autopilot(),
            "vehicleType": p.opts.vehicle_type,
            "cruiseSpeed": p.opts.cruise_speed(),
            "hoverSpeed": p.opts.hover_speed(),
            "items": items,
            "plannedHomePosition": [h.lat, h.lon, h.amsl],
        },
        "geoFence": { "circles": [], "polygons": [], "version": 2 },
        "rallyPoints": { "points": [], "version": 2 },
    })
}

/// Checks a `.plan` document against QGroundControl's loader rules (PlanMasterController,
/// MissionController and SimpleMissionItem loaders): `fileType` "Plan", `version` 1,
/// `groundStation`, `geoFence` and `rallyPoints` objects; a `mission` object with `version` 2,
/// numeric `firmwareType`, `vehicleType`, `cruiseSpeed`, `hoverSpeed`, a `plannedHomePosition`
/// of [lat, lon, alt] and `items` each of type "SimpleItem" with `command`, `frame`, exactly 7
/// `params` (numbers or null), boolean `autoContinue` and `doJumpId`; coordinates of navigation
/// items in range. Then what terraplan's missions need to be flown as planned
/// (`check_items`, `null` read as NaN): the DO_CHANGE_SPEED after take-off, gimbal
/// commands with PITCH_LOCK and YAW_LOCK, and each capture after its waypoint's gimbal command
/// and NAV_DELAY.
pub fn check_qgc_plan(v: &Value) -> Result<(), String> {
    let s = |k: &str| v.get(k).ok_or_else(|| format!("missing top-level key `{k}`"));
    if s("fileType")? != "Plan" {
        return Err("fileType must be \"Plan\"".into());
    }
    if s("version")?.as_u64() != Some(1) {
        return Err("version must be 1".into());
    }
    if !s("groundStation")?.is_string() {
        return Err("groundStation must be a string".into());
    }
    for k in ["geoFence", "rallyPoints", "mission"] {
        if !s(k)?.is_object() {
            return Err(format!("{k} must be an object"));
        }
    }
    let m = &v["mission"];
    if m["version"].as_u64() != Some(2) {
        return Err("mission.version must be 2".into());
    }
    for k in ["firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed"] {
        if !m[k].is_number() {
            return Err(format!("mission.{k} must be a number"));
        }
    }
    let home = m["plannedHomePosition"].as_array().ok_or("mission.plannedHomePosition must be an array")?;
    if home.len() != 3 || !home.iter().all(Value::is_number) {
        return Err("plannedHomePosition must be [lat, lon, alt]".into());
    }
    check_latlon(home[0].as_f64().unwrap_or(f64::NAN), home[1].as_f64().unwrap_or(f64::NAN), "plannedHomePosition")?;
    let items = m["items"].as_array().ok_or("mission.items must be an array")?;
    if items.is_empty() {
        return Err("mission.items is empty".into());
    }
    let mut last_jump = 0;
    let mut seq = Vec::with_capacity(items.len());
    for (k, it) in items.iter().enumerate() {
        if it["type"] != "SimpleItem" {
            return Err(format!("item {k}: type must be \"SimpleItem\""));
        }
        let command = it["command"].as_u64().ok_or(format!("item {k}: command must be an integer"))?;
        if it["frame"].as_u64().is_none() {
            return Err(format!("item {k}: frame must be an integer"));
        }
        let params = it["params"].as_array().ok_or(format!("item {k}: params must be an array"))?;
        if params.len() != 7 {
            return Err(format!("item {k}: params has {} entries, exactly 7 are required", params.len()));
        }
        if !params.iter().all(|p| p.is_number() || p.is_null()) {
            return Err(format!("item {k}: params must be numbers or null"));
        }
        if !it["autoContinue"].is_boolean() {
            return Err(format!("item {k}: autoContinue must be a boolean"));
        }
        let jump = it["doJumpId"].as_u64().ok_or(format!("item {k}: doJumpId must be an integer"))?;
        if jump <= last_jump {
            return Err(format!("item {k}: doJumpId {jump} does not increase"));
        }
        last_jump = jump;
        if matches!(command as u32, cmd::NAV_WAYPOINT | cmd::NAV_TAKEOFF) {
            let lat = params[4].as_f64().unwrap_or(f64::NAN);
            let lon = params[5].as_f64().unwrap_or(f64::NAN);
            check_latlon(lat, lon, &format!("item {k}"))?;
            if !params[6].as_f64().is_some_and(f64::is_finite) {
                return Err(format!("item {k}: altitude must be a number"));
            }
        }
        let mut p = [f64::NAN; 7];
        for (x, v) in p.iter_mut().zip(params) {
            *x = v.as_f64().unwrap_or(f64::NAN);
        }
        seq.push((command, p));
    }
    check_items(&seq).map_err(|(k, m)| format!("item {k}: {m}"))
}

fn check_latlon(lat: f64, lon: f64, what: &str) -> Result<(), String> {
    if lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0 {
        Ok(())
    } else {
        Err(format!("{what}: ({lat}, {lon}) is not a latitude/longitude"))
    }
}
