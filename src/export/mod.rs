//! Output: mission exports for ground stations and viewers (atomic writes and JSON are in
//! [`crate::io`], re-exported here for the exporters).

pub mod geo;
pub mod mission;
pub mod raster;

pub use crate::io::{read_json, write_atomic, write_json};
