//! # terraplan
//!
//! A workbench for planning multi-UAV aerial-imaging missions over irregular terrain, after
//! Choi, Chen, Choi, Briceno & Mavris (J. Intell. Robot. Syst., 2019): a NURBS terrain model
//! fitted to a point cloud ([`nurbs`]), scanning waypoints from a camera model ([`mission`]),
//! and routes for a fleet of UAVs from a mixed-integer program ([`routing`]), run as
//! reproducible experiments ([`experiment`]) and exported for ground stations ([`export`]).
//!
//! Frames: everything inside is a right-handed east-north-up (ENU) frame in metres, with
//! heights in metres above the terrain source's vertical datum.

pub mod bench;
pub mod error;
pub mod experiment;
pub mod export;
pub mod geo;
pub mod io;
pub mod mission;
pub mod nurbs;
pub mod routing;
pub mod terrain;

pub use error::{Error, Result};
