#!/usr/bin/env bash
# One PPO-CMA iteration at the paper's sizes, burn (agvuav bench learn, release) against
# PyTorch on the CPU (bench/ppo_cma_iteration.py), side by side:
#   [ROUNDS=5] [COMPILED=1] bench/compare.sh [--hidden 512 512 512] [--activation leaky-relu]
# Each round times burn, PyTorch eager and PyTorch under torch.compile (COMPILED=0 leaves
# the compiled one out: it compiles for a minute or two a round, untimed), and prints the
# roofline beside the ratio: samples/s if the iteration's matrix products were all there
# were, at the rate the learner's shards multiply when that is all they do (bench learn).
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
compiled="${COMPILED:-1}"
results=()
for _ in $(seq "$rounds"); do
  results+=("$("$CARGO_TARGET_DIR/release/agvuav" bench learn --json "$@")")
  results+=("$("$PYTHON" bench/ppo_cma_iteration.py "$@")")
  if [ "$compiled" = 1 ]; then
    results+=("$("$PYTHON" bench/ppo_cma_iteration.py --compile "$@")")
  fi
done
python3 - "$compiled" "${results[@]}" <<'PY'
import json, statistics, sys
width = 3 if sys.argv[1] == "1" else 2
runs = [json.loads(r) for r in sys.argv[2:]]
rounds = [runs[i:i + width] for i in range(0, len(runs), width)]
keys = ["policy_update_s", "variance_update_s", "mean_update_s", "value_update_s", "inference_s", "samples_per_s"]
ratios, ceilings = {}, {}
for i, (b, *torch) in enumerate(rounds, 1):
    print(f"round {i}{'':16}{'burn (flex)':>14}" + "".join(f"{t['framework']:>24}" for t in torch))
    for key in keys:
        print(f"  {key:22}{b[key]:14.3f}" + "".join(f"{t[key]:24.3f}" for t in torch))
    print(f"  burn's products: {b['matmul_gflop']:.0f} GFLOP at {b['achieved_gflop_per_s']:.0f} GFLOP/s; "
          f"the shards' bare product {b['shard_product_gflop_per_s']:.0f} GFLOP/s, "
          f"roofline {b['roofline_samples_per_s']:.0f} samples/s")
    for t in torch:
        ratio = b["samples_per_s"] / t["samples_per_s"]
        ceiling = b["roofline_samples_per_s"] / t["samples_per_s"]
        kind = "compiled" if t["framework"].endswith("compiled") else "eager"
        ratios.setdefault(kind, []).append(ratio)
        ceilings.setdefault(kind, []).append(ceiling)
        print(f"  ratio burn / torch {kind} (samples_per_s): {ratio:.2f}x (roofline / torch {ceiling:.2f}x)")
for kind, values in ratios.items():
    print(f"ratios against torch {kind}: " + ", ".join(f"{r:.2f}" for r in values))
    print(f"median ratio burn / torch {kind} over {len(values)} alternated rounds: {statistics.median(values):.2f}x")
    # The most any learner doing this arithmetic on these cores' gemm could reach.
    print(f"median roofline / torch {kind}: {statistics.median(ceilings[kind]):.2f}x")
PY
