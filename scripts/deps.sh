#!/usr/bin/env bash
# Installs the Debian/Ubuntu packages agvuav needs and a fresh machine lacks:
#   build:        pkg-config libudev-dev (gilrs, for gamepads)
#   window tests: xvfb xauth mesa-vulkan-drivers libvulkan1 (a real window on software Vulkan)
# Uses sudo when not root. Does nothing when everything is there.
set -euo pipefail
packages=(pkg-config libudev-dev xvfb xauth mesa-vulkan-drivers libvulkan1)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}"
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
if ! command -v cargo >/dev/null; then
  echo "cargo not found: install Rust 1.95 with rustup (https://rustup.rs), then run this again" >&2
  exit 1
fi
