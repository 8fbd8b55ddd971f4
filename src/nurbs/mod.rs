//! NURBS terrain model (§2.1). Filled in by the NURBS issue.
