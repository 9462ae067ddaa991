#!/usr/bin/env bash
# The project's test command (README): installs what the tests need and runs every test.
#   0. checks formatting (rustfmt) and lints (clippy, warnings are errors);
#   1. packages the FMU (release build for glibc 2.17, with the toolchain
#      bridge/portable-toolchain.sh installs) into target/fmu/CraneAirship.fmu;
#   2. the Rust tests of every crate (model, FMI layer, modelDescription, FMU host, commands,
#      the MAVLink bridge with its stand-in autopilot over loopback);
#   3. the system tests: real masters (fmpy, libcosim, fmutool) driving the packaged FMU,
#      pymavlink, MAVProxy and MAVSDK driving crane-bridge, a real PX4 SITL flying beside the
#      bridge (from $CRANE_PX4_SITL, default ../shared/px4-sitl; skipped with a message without
#      one), and crane-sweep on a Dask LocalCluster, from a Python venv this script makes in
#      tests/.venv with the pinned tests/requirements.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
# Every stage's heading carries the time since the start, so a CI log shows where the time goes.
start=$SECONDS
stage() { printf '== [%2dm%02ds] %s\n' $(((SECONDS - start) / 60)) $(((SECONDS - start) % 60)) "$*"; }

# binutils (nm, readelf) check the FMU binary's symbols and libraries.
if ! command -v readelf >/dev/null || ! command -v nm >/dev/null; then
  apt-get update -qq && apt-get install -y -qq binutils
fi
# valgrind (memcheck) runs the FMU binary under a native host (tests/native/valgrind.sh).
if ! command -v valgrind >/dev/null; then
  apt-get update -qq && apt-get install -y -qq valgrind
fi
if ! python3 -c 'import venv, ensurepip' 2>/dev/null; then
  apt-get update -qq && apt-get install -y -qq python3-venv
fi

stage "formatting and lints (rustfmt, clippy with warnings as errors)"
cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -q -- -D warnings

stage "portable toolchain (zig from PyPI, cargo-zigbuild from crates.io) into target/"
bash bridge/portable-toolchain.sh

stage "packaging the FMU (binary for glibc 2.17; --portable: no silent native fallback)"
# The packager itself in the dev profile: it only drives cargo-zigbuild and writes the zip. (A
# release packager would be a second, fat-LTO build of the whole bridge for nothing; the FMU binary
# is always built in release.) The whole workspace is built, not `-p bridge`: cargo resolves
# features over the packages a command selects, and `cargo test --workspace` below, the oscillator
# FMU of the system tests and this build then share one build of every crate (the serde and
# zerocopy lines of the manifests keep `build` and `test` on one feature set).
cargo build --workspace --locked -q
target/debug/crane-package --portable
export CRANE_FMU="$PWD/target/fmu/CraneAirship.fmu"

# The native build test_portable_binary.py compares the portable one with, in the background from
# here: a release build of its own (target/release, not the debug or fuzz directories the stages
# below lock) whose fat-LTO link runs on one core, beside the single-threaded valgrind and fuzz
# runs. In the foreground at the end of the pipeline it cost 2.5 min of the CI machine.
mkdir -p target/fmu-native
native_log=target/fmu-native/build.log
# setsid: its own process group (cargo and its rustc jobs with it), so that a stage failing below
# stops the whole build instead of leaving it running.
setsid target/debug/crane-package --native target/fmu-native/CraneAirship.fmu >"$native_log" 2>&1 &
native_pid=$!
trap 'kill -- -"$native_pid" 2>/dev/null || true' EXIT

stage "the FMU binary under valgrind: 1000 instance cycles, Model Exchange, FMI 3.0, 100 s run, stale handles"
bash tests/native/valgrind.sh --stale-handles

stage "fuzz smoke run: every cargo-fuzz target 10 s (nightly; docs/reliability.md)"
# Keeps the targets building and running; the long runs are `bash fuzz/run.sh 1800` by hand.
# The smoke run builds in the dev profile (CRANE_FUZZ_PROFILE=dev): unoptimised, a cheaper build,
# and 10 s per target is about building and starting, not about executions per second.
CRANE_FUZZ_SANITIZER=none CRANE_FUZZ_PROFILE=dev bash fuzz/run.sh 10

stage "Rust tests"
cargo test --workspace --locked

stage "the native FMU build (started after packaging) finishes"
if ! wait "$native_pid"; then
  echo "the native FMU build failed:" >&2
  cat "$native_log" >&2
  exit 1
fi
grep -q "native build" "$native_log" || { cat "$native_log" >&2; exit 1; }
export CRANE_NATIVE_FMU="$PWD/target/fmu-native/CraneAirship.fmu"

stage "system tests (fmpy, libcosim, fmutool, pymavlink, MAVProxy, MAVSDK, PX4 SITL, crane-sweep on Dask)"
# The bridge binary `cargo test` built (debug: the FMU it hosts is the release build).
export CRANE_BRIDGE="$PWD/target/debug/crane-bridge"
if [ ! -x tests/.venv/bin/python ]; then
  python3 -m venv tests/.venv
fi
tests/.venv/bin/python -m pip install -q --disable-pip-version-check -r tests/requirements.txt
# MAVProxy headless: without --no-deps pip would pull opencv and vtk (~650 MB) for its map and
# camera modules, which the tests never load.
tests/.venv/bin/python -m pip install -q --disable-pip-version-check --no-deps MAVProxy==1.8.75
# The sweep tool as users install it (its dependencies are pinned above).
tests/.venv/bin/python -m pip install -q --disable-pip-version-check --force-reinstall --no-deps ./sweep
# --durations: the slowest tests in the log, to see where the run's time goes.
tests/.venv/bin/python -m pytest -q --durations=25 tests/system

stage "done"
