#!/usr/bin/env bash
# Lists the crates that the headless build (`--no-default-features`) and the windowed build
# both compile with different features: each such crate, and everything above it, compiles
# twice (CI builds both). Prints the lines to add to shared-features/Cargo.toml and exits 1
# when there are any; prints "shared crates: one feature set" and exits 0 otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."
tree() {
    cargo tree --locked -p agvuav -e normal,build,dev --prefix none -f '{p}|{f}' \
        --target x86_64-unknown-linux-gnu "$@" | sed 's/ (\*)$//' | sort -u
}
windowed=$(mktemp) headless=$(mktemp)
trap 'rm -f "$windowed" "$headless"' EXIT
tree >"$windowed"
tree --no-default-features >"$headless"
python3 - "$windowed" "$headless" <<'PY'
import sys

def features(path):
    rows = (line.strip().split("|", 1) for line in open(path) if "|" in line)
    return {crate: set(filter(None, f.split(","))) for crate, f in rows}

windowed, headless = features(sys.argv[1]), features(sys.argv[2])
# agvuav and bevy differ by design (the `window` feature and what it asks of bevy).
by_design = ("agvuav ", "bevy ", "bevy_internal ", "bevy_reflect_derive ")
lines = []
for crate in sorted(headless):
    if crate.startswith(by_design) or crate not in windowed:
        continue
    extra = windowed[crate] - headless[crate]
    if not extra:
        continue
    name, version = crate.split(" ")[:2]
    features = sorted(extra - {"default"})
    line = f'{name} = {{ version = "={version[1:]}"'
    if "default" not in windowed[crate]:
        line += ", default-features = false"
    if features:
        line += ", features = [" + ", ".join(f'"{f}"' for f in features) + "]"
    lines.append(line + " }")
if lines:
    print("crates both builds compile with different features; add to shared-features/Cargo.toml:")
    print("\n".join(lines))
    sys.exit(1)
print("shared crates: one feature set")
PY
