#!/usr/bin/env bash
# The FMU under AddressSanitizer from fmpy (docs/reliability.md, "Memory: valgrind and
# AddressSanitizer"): builds the cdylib with nightly's -Zsanitizer=address into target/asan,
# puts it into a copy of the packaged FMI 2.0 archive, and runs tests/native/asan_fmpy.py (the
# sequence of tests/native/host.c through fmpy) with the ASan runtime preloaded into CPython.
# Exits non-zero on any ASan report or failed check.
#
#   tests/native/asan.sh [--cycles N] [--overflow]   (--overflow: a deliberate defect it must fail on)
#
# $CRANE_FMU: the archive to copy (default target/fmu/CraneAirship.fmu); $PYTHON: a Python with
# fmpy (default tests/.venv/bin/python, else python3).
set -euo pipefail
cd "$(dirname "$0")/../.."
root=$PWD
fmu=${CRANE_FMU:-$root/target/fmu/CraneAirship.fmu}
[ -f "$fmu" ] || { echo "asan.sh: no FMU at $fmu (package it first)" >&2; exit 2; }
python=${PYTHON:-$root/tests/.venv/bin/python}
[ -x "$python" ] || python=python3

# --target: the build scripts and proc-macros are built for the host without the sanitizer;
# only the FMU's code (and its dependencies) is instrumented. std is not rebuilt, so std's own
# code is not instrumented (its allocations still go through ASan's malloc).
echo "asan.sh: building the cdylib with -Zsanitizer=address (target/asan)"
RUSTFLAGS="-Zsanitizer=address" cargo +nightly build -q --locked -p fmu \
  --target x86_64-unknown-linux-gnu --target-dir target/asan
so=target/asan/x86_64-unknown-linux-gnu/debug/libcrane_fmu.so

# The runtime: gcc's libasan (the one `cc` links; Rust ships its runtime only as a static
# archive, which a cdylib loaded by CPython cannot use). It must come first in the process,
# hence LD_PRELOAD.
runtime=$(cc -print-file-name=libasan.so)
[ -f "$runtime" ] || { echo "asan.sh: no libasan.so for cc ($runtime)" >&2; exit 2; }
runtime=$(readlink -f "$runtime")

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# The packaged archive with the instrumented binary in place of the packaged one.
"$python" - "$fmu" "$so" "$tmp/CraneAirship-asan.fmu" <<'EOF'
import sys, zipfile
src, so, dst = sys.argv[1:]
with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
    names = [n for n in zin.namelist() if n.startswith("binaries/linux64/") and n.endswith(".so")]
    assert len(names) == 1, names
    for item in zin.infolist():
        if item.filename == names[0]:
            zout.write(so, item.filename)
        else:
            zout.writestr(item, zin.read(item.filename))
EOF

# detect_leaks=0: LeakSanitizer would report CPython's own allocations, which it keeps until
# exit by design, and the FMU's leaks would share their stacks' CPython frames, so no
# suppression could tell them apart. Leaks are valgrind.sh's part; ASan looks for memory
# errors: out of bounds, use after free, double free, mismatched frees.
echo "asan.sh: fmpy with $runtime preloaded"
start=$(date +%s)
status=0
ASAN_OPTIONS=detect_leaks=0:abort_on_error=0:halt_on_error=1:exitcode=99:detect_stack_use_after_return=1:log_path="$tmp/asan" \
  LD_PRELOAD="$runtime" "$python" tests/native/asan_fmpy.py "$tmp/CraneAirship-asan.fmu" \
  tests/data/default_reduced.csv "$@" >"$tmp/out" 2>"$tmp/err" || status=$?
end=$(date +%s)
grep '^asan_fmpy:' "$tmp/out" || true
echo "asan.sh: took $((end - start)) s, exit status $status"
if [ "$status" -ne 0 ] || compgen -G "$tmp/asan.*" >/dev/null; then
  cat "$tmp"/asan.* "$tmp/err" >&2 2>/dev/null || true
  echo "asan.sh: FAILED" >&2
  exit 1
fi
echo "asan.sh: ok (no AddressSanitizer report)"
