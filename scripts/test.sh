#!/usr/bin/env bash
# The whole test suite, as CI runs it: system packages, formatting, then the headless build
# (`--no-default-features`) with its tests, the Python package with its tests, and the
# windowed build (default features) with its tests.
# The window tests open a real window under Xvfb with Mesa's software Vulkan.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh
# One target folder outside the clone, so CI can cache it between runs.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/agvuav/target}"
export VK_ICD_FILENAMES="${VK_ICD_FILENAMES:-/usr/share/vulkan/icd.d/lvp_icd.x86_64.json}"
start=$(date +%s)
# Each phase says when it starts (seconds since the suite began), so a CI log shows where
# the time goes.
phase() { echo "== [$(( $(date +%s) - start )) s] $*"; }
cargo fmt --all --check
# Both builds compile the crates they share once (shared-features/Cargo.toml).
scripts/shared-features.sh
phase "headless build and tests (--no-default-features)"
cargo test --locked --no-default-features
phase "the kernels crate"
cargo test --locked -p agvuav-kernels
phase "Python package (maturin) and its tests"
scripts/python-tests.sh
phase "windowed build and tests (default features)"
cargo test --locked
phase "all tests passed in $(( $(date +%s) - start )) s"
