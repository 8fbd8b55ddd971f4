//! Camera model and scanning waypoints (§2.2).

pub mod camera;
pub mod waypoints;

pub use camera::{Camera, Footprint};
pub use waypoints::{CellGrid, View, Waypoint, depot, scanning_waypoints};
