#!/usr/bin/env bash
# Builds agvuav (release) and runs the simulator on the bundled paper scene,
# scenes/warehouse.ron. Extra arguments go to agvuav, e.g. `scripts/run.sh bench env`.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/agvuav/target}"
exec cargo run --locked --release -- "$@"
