#!/usr/bin/env bash
# The windowed binary (default features, what scripts/run.sh builds) against the headless
# one (--no-default-features), side by side: `bench env` and `bench train` of each,
# alternated ROUNDS times (default 3), then the median ratio windowed / headless of each
# figure (1.00: the same speed).
#   [ROUNDS=3] [SCENE=scenes/warehouse.ron] bench/window-vs-headless.sh
# Both builds write target/release/agvuav, so each is built and copied aside in turn;
# HEADLESS=PATH and WINDOWED=PATH use binaries built already instead.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/agvuav/target}"
keep="${TMPDIR:-/tmp}/agvuav-window-vs-headless"
mkdir -p "$keep"
if [ -z "${HEADLESS:-}" ]; then
  cargo build --release --locked --quiet --no-default-features
  cp "$CARGO_TARGET_DIR/release/agvuav" "$keep/headless"
  HEADLESS="$keep/headless"
fi
if [ -z "${WINDOWED:-}" ]; then
  cargo build --release --locked --quiet
  cp "$CARGO_TARGET_DIR/release/agvuav" "$keep/windowed"
  WINDOWED="$keep/windowed"
fi
scene="${SCENE:-scenes/warehouse.ron}"
rounds="${ROUNDS:-3}"
results=()
for _ in $(seq "$rounds"); do
  for bin in "$HEADLESS" "$WINDOWED"; do
    results+=("$("$bin" bench env --scene "$scene" --seconds 3 --json)")
    results+=("$("$bin" bench train --hidden 128 128 --json)")
  done
done
python3 - "${results[@]}" <<'PY'
import json, statistics, sys
runs = [json.loads(r) for r in sys.argv[1:]]
# Per round: headless env, headless train, windowed env, windowed train.
figures = [("bench env, one env", 0, "single_env_steps_per_s"),
           ("bench env, vectorised", 0, "vectorized_steps_per_s"),
           ("bench train, env steps/s", 1, "steps_per_s")]
print(f"{'figure':28} {'headless':>10} {'windowed':>10} {'ratio':>6}")
for name, kind, key in figures:
    head = [runs[i][key] for i in range(kind, len(runs), 4)]
    win = [runs[i][key] for i in range(kind + 2, len(runs), 4)]
    ratio = statistics.median(w / h for w, h in zip(win, head))
    print(f"{name:28} {statistics.median(head):10.0f} {statistics.median(win):10.0f} {ratio:6.2f}")
PY
