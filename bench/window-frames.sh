#!/usr/bin/env bash
# The window's frame rate (`play --frame-rate SECONDS`: frames drawn without vsync after a
# 6 s warm-up) of one or more windowed binaries, alternated ROUNDS times (default 3), under
# Xvfb with Mesa's software Vulkan unless DISPLAY is set; the median frames/s of each.
# Under software Vulkan the frame is the rasteriser's work (lavapipe's JIT code and library
# ≈ 95 % of the CPU time, agvuav's binary 2 %: `perf record`), so there it shows little of
# what a build's frame code costs.
#   [ROUNDS=3] [FRAME_SECONDS=10] [SCENE=scenes/warehouse.ron] bench/window-frames.sh BIN [BIN…]
set -euo pipefail
cd "$(dirname "$0")/.."
[ "$#" -ge 1 ] || { echo "usage: bench/window-frames.sh BIN [BIN…]" >&2; exit 2; }
rounds="${ROUNDS:-3}"
seconds="${FRAME_SECONDS:-10}"
scene="${SCENE:-scenes/warehouse.ron}"
run() {
  if [ -n "${DISPLAY:-}" ]; then
    "$@"
  else
    VK_ICD_FILENAMES="${VK_ICD_FILENAMES:-/usr/share/vulkan/icd.d/lvp_icd.x86_64.json}" xvfb-run -a "$@"
  fi
}
results=()
for _ in $(seq "$rounds"); do
  for bin in "$@"; do
    line="$(run "$bin" play --scene "$scene" --frame-rate "$seconds" 2>/dev/null | grep 'frames/s' || true)"
    [ -n "$line" ] || { echo "error: $bin printed no frame rate" >&2; exit 1; }
    results+=("$bin|$line")
  done
done
python3 - "${results[@]}" <<'PY'
import re, statistics, sys
rates = {}
for r in sys.argv[1:]:
    binary, line = r.split("|", 1)
    rates.setdefault(binary, []).append(float(re.search(r"([0-9.]+) frames/s", line).group(1)))
for binary, values in rates.items():
    print(f"{binary}: median {statistics.median(values):.2f} frames/s ({', '.join(f'{v:.2f}' for v in values)})")
PY
