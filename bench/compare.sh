#!/usr/bin/env bash
# One PPO-CMA iteration at the paper's sizes, burn (agvuav bench learn, release) against
# PyTorch on the CPU (bench/ppo_cma_iteration.py), side by side:
#   bench/compare.sh [--hidden 512 512 512] [--activation leaky-relu]
# PYTHON=/path/to/python-with-torch picks the interpreter. Without it, a Python that
# imports torch is used, else torch is installed once into a virtual environment at
# ~/.cache/agvuav/venv-torch (pip install torch numpy: on Linux the PyPI wheel is the CUDA
# build, about 3 GB downloaded with its nvidia libraries, a few minutes; it runs on the CPU).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/agvuav/target}"
if [ -z "${PYTHON:-}" ]; then
  venv="$HOME/.cache/agvuav/venv-torch"
  if python3 -c "import torch" 2>/dev/null; then
    PYTHON=python3
  else
    if ! "$venv/bin/python" -c "import torch" 2>/dev/null; then
      echo "installing torch into $venv (about 3 GB, once)" >&2
      python3 -m venv "$venv"
      "$venv/bin/pip" install --quiet --disable-pip-version-check torch numpy
    fi
    PYTHON="$venv/bin/python"
  fi
fi
cargo build --release --locked --quiet --no-default-features
burn=$("$CARGO_TARGET_DIR/release/agvuav" bench learn --json "$@")
torch=$("$PYTHON" bench/ppo_cma_iteration.py "$@")
python3 - "$burn" "$torch" <<'PY'
import json, sys
b, t = json.loads(sys.argv[1]), json.loads(sys.argv[2])
print(f"{'':24}{'burn (flex)':>14}{t['framework']:>16}")
for key in ["policy_update_s", "variance_update_s", "mean_update_s", "value_update_s", "inference_s", "samples_per_s"]:
    print(f"{key:24}{b[key]:14.3f}{t[key]:16.3f}")
print(f"ratio burn / torch (samples_per_s): {b['samples_per_s'] / t['samples_per_s']:.2f}x")
PY
