#!/usr/bin/env bash
# One PPO-CMA iteration at the paper's sizes, burn (agvuav bench learn, release) against
# PyTorch on the CPU (bench/ppo_cma_iteration.py), side by side. Needs torch:
# PYTHON=/path/to/python-with-torch bench/compare.sh [--hidden 512 512 512] [--activation leaky-relu]
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/agvuav/target}"
cargo build --release --locked --quiet --no-default-features
burn=$("$CARGO_TARGET_DIR/release/agvuav" bench learn --json "$@")
torch=$("${PYTHON:-python3}" bench/ppo_cma_iteration.py "$@")
python3 - "$burn" "$torch" <<'PY'
import json, sys
b, t = json.loads(sys.argv[1]), json.loads(sys.argv[2])
print(f"{'':24}{'burn (flex)':>14}{t['framework']:>16}")
for key in ["policy_update_s", "value_update_s", "inference_s", "samples_per_s"]:
    print(f"{key:24}{b[key]:14.3f}{t[key]:16.3f}")
print(f"ratio burn / torch (samples_per_s): {b['samples_per_s'] / t['samples_per_s']:.2f}x")
PY
