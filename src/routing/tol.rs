//! Tolerances of the routing, each named once for one purpose.

/// Relative margin by which a length may exceed a route bound and still count as within it (rounding
/// in sums of distances): `length > bound · (1 + LENGTH_REL)` is over the bound.
pub const LENGTH_REL: f64 = 1e-9;

/// Relative room for rounding when counting routes as `⌈(total / bound) · (1 − CEIL_REL)⌉`.
pub const CEIL_REL: f64 = 1e-9;

/// Floor of the denominator `|objective|` of a relative gap.
pub const GAP_DENOM_MIN: f64 = 1e-12;

/// The least decrease of the heuristic's objective that counts as an improvement.
pub const IMPROVEMENT: f64 = 1e-9;

/// The least gain of a local-search move of the heuristic worth applying.
pub const MOVE_GAIN: f64 = 1e-7;
