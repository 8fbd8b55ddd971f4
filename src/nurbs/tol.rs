//! Tolerances of the NURBS code, each named once for one purpose.

/// Relative margin for rounding when two computed values are compared: `a > b · (1 + ROUND_REL)`
/// means that `a` exceeds `b` by more than rounding.
pub const ROUND_REL: f64 = 1e-12;

/// Absolute margin added to a [`ROUND_REL`] comparison so that it also holds at zero.
pub const ROUND_ABS: f64 = 1e-300;
