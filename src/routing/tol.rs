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

/// Relative slack on "gap ≤ mip_rel_gap" before a solve may be called optimal: HiGHS accepts binaries
/// within 1e-6 of integral, so the objective recomputed from the rounded routes can sit a few 1e-7
/// above HiGHS's own (seen: 7.3e-7 on a min-max optimum proven at mip_rel_gap = 0).
pub const CLAIM_REL: f64 = 5e-6;
