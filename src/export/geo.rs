//! Georeferencing for the exports: a re-export of [`crate::geo`], where the CRS handling and
//! [`GeoRef`] live (shared with the terrain readers), so that `crate::export::geo::…` paths keep
//! working.

pub use crate::geo::*;
