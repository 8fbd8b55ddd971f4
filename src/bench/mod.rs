//! The benchmarks, in one place: speed and quality are measured here (CSV files under
//! `results/bench/`, each with its rerun command in `benches/README.md`), never in timed tests.
//!
//! * [`fit`]: the NURBS fit on synthetic and real terrain (`terraplan bench fit`);
//! * [`routing`]: formulations × objectives on scenario or generated instances
//!   (`terraplan bench routing`).
//!
//! The Python side (FITPACK, PyVRP, the scale bench) is in `scripts/`; the `#[ignore]`d test
//! drivers are `tests/bench.rs`.

pub mod fit;
pub mod routing;
