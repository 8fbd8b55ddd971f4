//! Georeferencing shared by the terrain readers and the exports: coordinate reference systems
//! resolved by GDAL ([`crs`]) and the map between the local east-north metre frame and WGS 84
//! latitude/longitude ([`georef`]), with every coordinate going through GDAL/PROJ (datum shifts
//! where PROJ has them, e.g. from Debian's `proj-data` grids).
//!
//! Nothing here depends on the exports or the experiments: both use this module.

pub mod crs;
pub mod georef;

pub use crs::{Crs, CrsKind, Transformer, epsg_definition, parse_user_crs, proj_unit_m};
pub use georef::{GeoRef, Projection, SYNTHETIC_ORIGIN, VerticalDatum, geodesic_distance_m, geoid_undulation};
