#!/usr/bin/env bash
# One PPO-CMA iteration at the paper's sizes, burn (agvuav bench learn, release) against
# PyTorch on the CPU (bench/ppo_cma_iteration.py), side by side:
#   [ROUNDS=5] bench/compare.sh [--hidden 512 512 512] [--activation leaky-relu]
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
# Alternated rounds (ROUNDS, default 5): a shared 2-core VM drifts ±25 % between minutes,
# so one pair says little; the median ratio of alternated pairs is the figure to quote.
rounds="${ROUNDS:-5}"
results=()
for _ in $(seq "$rounds"); do
  results+=("$("$CARGO_TARGET_DIR/release/agvuav" bench learn --json "$@")")
  results+=("$("$PYTHON" bench/ppo_cma_iteration.py "$@")")
done
python3 - "${results[@]}" <<'PY'
import json, statistics, sys
runs = [json.loads(r) for r in sys.argv[1:]]
pairs = list(zip(runs[0::2], runs[1::2]))
keys = ["policy_update_s", "variance_update_s", "mean_update_s", "value_update_s", "inference_s", "samples_per_s"]
ratios = []
for i, (b, t) in enumerate(pairs, 1):
    print(f"round {i}{'':16}{'burn (flex)':>14}{t['framework']:>16}")
    for key in keys:
        print(f"  {key:22}{b[key]:14.3f}{t[key]:16.3f}")
    ratios.append(b["samples_per_s"] / t["samples_per_s"])
    print(f"  ratio burn / torch (samples_per_s): {ratios[-1]:.2f}x")
print("ratios: " + ", ".join(f"{r:.2f}" for r in ratios))
print(f"median ratio burn / torch over {len(ratios)} alternated rounds: {statistics.median(ratios):.2f}x")
PY
