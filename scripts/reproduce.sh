#!/usr/bin/env bash
# Regenerates every committed result: the paper-scale scenarios, the §2.1 fit example, the
# sweeps, the baselines of the regression check, and paper/REPRODUCTION.md.
# Takes about an hour on 2 cores (four MILPs per scenario with 300 s limits).
set -euo pipefail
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
