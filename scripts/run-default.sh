#!/usr/bin/env bash
# The main job on the built-in default scenario: installs what the build needs, builds terraplan
# and runs experiments/quick.toml (synthetic coastal terrain) end to end into results/quick/.
# Extra arguments replace the default: scripts/run-default.sh run experiments/san_diego.toml
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-system.sh
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/cache/terraplan/target}"
if [ $# -eq 0 ]; then set -- run experiments/quick.toml; fi
exec cargo run --quiet -- "$@"
