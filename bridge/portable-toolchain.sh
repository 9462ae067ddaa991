#!/usr/bin/env bash
# Installs the toolchain crane-package uses to build the FMU binary for glibc 2.17
# (manylinux2014), so that CraneAirship.fmu loads on any x86-64 Linux with glibc >= 2.17:
#   zig            from PyPI (`ziglang`, pinned) into target/zig-venv/
#   cargo-zigbuild from crates.io (pinned, --locked) into target/tools/bin/
# Both stay inside the workspace's target/ folder; nothing is installed system-wide and no
# prebuilt binary is downloaded except zig's PyPI wheel. Re-running is a no-op when both are
# present at the pinned versions. crane-package finds them there by itself (or through
# CRANE_ZIGBUILD / CRANE_ZIG).
set -euo pipefail
cd "$(dirname "$0")/.."

ZIGLANG_VERSION=0.17.1
CARGO_ZIGBUILD_VERSION=0.25.0
TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
VENV="$TARGET_DIR/zig-venv"
TOOLS="$TARGET_DIR/tools"

if ! "$VENV/bin/python" -c "import importlib.metadata as m, sys; sys.exit(m.version('ziglang') != '$ZIGLANG_VERSION')" 2>/dev/null; then
  echo "== zig $ZIGLANG_VERSION (PyPI ziglang) into $VENV"
  if ! python3 -c 'import venv, ensurepip' 2>/dev/null; then
    apt-get update -qq && apt-get install -y -qq python3-venv
  fi
  python3 -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check "ziglang==$ZIGLANG_VERSION"
fi

if ! "$TOOLS/bin/cargo-zigbuild" --version 2>/dev/null | grep -qx "cargo-zigbuild $CARGO_ZIGBUILD_VERSION"; then
  echo "== cargo-zigbuild $CARGO_ZIGBUILD_VERSION (crates.io) into $TOOLS"
  # --debug: it only drives cargo and zig; an optimised build of it is CPU spent for nothing.
  cargo install -q --locked --debug --root "$TOOLS" "cargo-zigbuild@$CARGO_ZIGBUILD_VERSION"
fi

echo "portable toolchain: $("$VENV/bin/python" -m ziglang version | sed 's/^/zig /'), $("$TOOLS/bin/cargo-zigbuild" --version)"
