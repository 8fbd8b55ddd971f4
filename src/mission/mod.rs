//! Camera model and scanning waypoints (§2.2).

pub mod area;
pub mod camera;
pub mod clearance;
pub mod endurance;
pub mod flight;
pub mod waypoints;

pub use camera::{Camera, Footprint};
pub use waypoints::{CellGrid, NormalMode, View, Waypoint, depot, scanning_waypoints, scanning_waypoints_with};
