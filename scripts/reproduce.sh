#!/usr/bin/env bash
# Regenerates every result: the paper-scale and real-terrain scenarios (with their SVG plots,
# surfaces and previews, which are not committed), the §2.1 fit example, the sweeps, the
# baselines of the regression check, and paper/REPRODUCTION.md. About an hour on 2 cores (four
# MILPs per scenario with 300 s limits).
#
#   bash scripts/reproduce.sh            # results and report
#   bash scripts/reproduce.sh --benches  # also the benches and their Python baselines
#                                        # (FITPACK, PyVRP; scripts/requirements.txt), hours more
set -euo pipefail
benches=0
[ "${1:-}" = "--benches" ] && benches=1
cd "$(dirname "$0")/.."
bash scripts/setup-system.sh
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/cache/terraplan/target}"
cargo build --quiet
tp() { "$CARGO_TARGET_DIR/debug/terraplan" "$@"; }
tp run experiments/quick.toml
tp run experiments/san_diego.toml
tp run experiments/death_valley.toml
for f in experiments/point_loma_srtm.toml experiments/death_valley_srtm.toml; do [ -f "$f" ] && tp run "$f"; done
tp fit --example --out results/fit_example
tp sweep experiments/sweeps/endurance.toml
tp sweep experiments/sweeps/overlap.toml
tp check --update experiments/quick.toml
tp report
if [ "$benches" = 1 ]; then
  python3 -m pip install -q -r scripts/requirements.txt
  tp bench fit
  python3 scripts/fitpack_compare.py results/bench/fit.csv
  python3 scripts/fit_timing_interleaved.py --rounds 15
  # the scenarios' own instances, two processes side by side (benches/README.md)
  tp bench routing results/san_diego/instance_vertical.json results/san_diego/instance_normal.json \
    --out results/bench/scenarios/routing_sd.csv --only heuristic,paper,two-index,two-commodity &
  tp bench routing results/death_valley/instance_vertical.json results/death_valley/instance_normal.json \
    --out results/bench/scenarios/routing_dv.csv --only heuristic,paper,two-index,two-commodity
  wait
  tp bench routing --append
  python3 scripts/pyvrp_compare.py results/{san_diego,death_valley}/instance_{vertical,normal}.json \
    --out results/bench/routing_pyvrp_scenarios.csv
fi
