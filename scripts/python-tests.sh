#!/usr/bin/env bash
# The Python package's tests: a virtual environment with python/requirements-test.txt, the
# extension built into it with maturin (dev profile, the same target folder as the Rust
# tests), then pytest over python/tests. The trajectory and demo tests run the CLI from the
# dev build (`cargo build --no-default-features` makes it; scripts/test.sh has by then).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/agvuav/target}"
venv="${AGVUAV_VENV:-$HOME/.cache/agvuav/venv}"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r python/requirements-test.txt
export VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH"
(cd python && maturin develop --locked --quiet)
cargo build --locked --quiet --no-default-features --bin agvuav
export AGVUAV_BIN="${AGVUAV_BIN:-$CARGO_TARGET_DIR/debug/agvuav}"
MINARI_DATASETS_PATH="$(mktemp -d)" python -m pytest -q -p no:cacheprovider python/tests
