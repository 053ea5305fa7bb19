#!/usr/bin/env bash
# Installs the Debian/Ubuntu packages agvuav needs and a fresh machine lacks:
#   build:        pkg-config libudev-dev (gilrs, for gamepads)
#   window tests: xvfb xauth mesa-vulkan-drivers libvulkan1 (a real window on software Vulkan)
#   rrd tests:    the Rerun CLI 0.36.3, from PyPI (rerun-sdk)
#   Python tests: python3-venv where Python's venv cannot bootstrap pip (Debian's python3)
# Uses sudo when not root. Does nothing when everything is there.
set -euo pipefail
packages=(pkg-config libudev-dev xvfb xauth mesa-vulkan-drivers libvulkan1)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
python3 -c "import ensurepip, venv" 2>/dev/null || missing+=(python3-venv)
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}"
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
# The Rerun CLI matching the SDK (tests check the .rrd files we write with `rerun rrd verify`).
if ! rerun --version 2>/dev/null | grep -q "rerun-cli 0.36.3"; then
  echo "installing the Rerun CLI: pip install rerun-sdk==0.36.3"
  python3 -m pip install --quiet --disable-pip-version-check rerun-sdk==0.36.3
fi
rerun analytics disable >/dev/null 2>&1 || true
if ! command -v cargo >/dev/null; then
  echo "cargo not found: install Rust 1.95 with rustup (https://rustup.rs), then run this again" >&2
  exit 1
fi
