#!/usr/bin/env bash
# The FMU binary under valgrind's memcheck (docs/reliability.md, "Memory: valgrind and
# AddressSanitizer"): builds the native host (tests/native/host.c) with cc, extracts the packaged
# binary and modelDescription.xml from the FMI 2.0 archive (and the FMI 3.0 archive's
# modelDescription.xml, whose binary is the same file), runs the host once without valgrind and
# once under it, and exits non-zero on any memcheck error, on any definitely or indirectly lost
# byte, on a failed check of the host, or if the two runs' scenario values differ in one bit.
#
#   tests/native/valgrind.sh [HOST FLAGS...]     e.g. --cycles 10, --stale-handles
#
# The archives: $CRANE_FMU (default target/fmu/CraneAirship.fmu) and $CRANE_FMU3 (default
# target/fmu/CraneAirship-fmi3.fmu; the FMI 3.0 cycle is skipped with a message without it).
set -euo pipefail
cd "$(dirname "$0")/../.."
root=$PWD
fmu=${CRANE_FMU:-$root/target/fmu/CraneAirship.fmu}
fmu3=${CRANE_FMU3:-$(dirname "$fmu")/CraneAirship-fmi3.fmu}
[ -f "$fmu" ] || { echo "valgrind.sh: no FMU at $fmu (package it first)" >&2; exit 2; }
command -v valgrind >/dev/null || { echo "valgrind.sh: valgrind is not installed" >&2; exit 2; }

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cc -std=c11 -O1 -g -Wall -Wextra -Werror -o "$tmp/host" tests/native/host.c -ldl -lm
# python3's zipfile: unzip is not on every machine the test command runs on.
python3 -m zipfile -e "$fmu" "$tmp/fmu"
# The host unloads the binary (dlclose) at the end, and --reloads 2 loads, runs one cycle of
# and unloads it twice before the main run, as fmpy does in every freeInstance: the FMU must
# free its process-wide tables at each unload (docs/reliability.md, Memory), so a byte lost
# there counts like one an instance lost. VALGRIND_KEEP_LOADED=1 keeps the binary loaded
# instead (no dlclose, no reloads): then the tables and whatever an instance still holds are
# in use at exit, not lost.
args=("$tmp/fmu" --reference "$root/tests/data/default_reduced.csv")
if [ -n "${VALGRIND_KEEP_LOADED:-}" ]; then
  args+=(--keep-loaded)
else
  args+=(--reloads "${VALGRIND_RELOADS:-2}")
fi
if [ -f "$fmu3" ]; then
  python3 -m zipfile -e "$fmu3" "$tmp/fmu3"
  args+=(--fmi3 "$tmp/fmu3")
else
  echo "valgrind.sh: no FMI 3.0 archive at $fmu3: its cycle is skipped" >&2
fi
args+=("$@")

echo "valgrind.sh: native run"
"$tmp/host" "${args[@]}" >"$tmp/native.out"

# --errors-for-leak-kinds makes definite and indirect leaks errors, so that --error-exitcode
# fails the run on them (possible and still-reachable blocks are listed by neither).
echo "valgrind.sh: memcheck run ($(valgrind --version))"
start=$(date +%s)
status=0
valgrind --error-exitcode=1 --leak-check=full \
  --errors-for-leak-kinds=definite,indirect --show-leak-kinds=definite,indirect \
  --suppressions=tests/native/valgrind.supp --num-callers=30 \
  --log-file="$tmp/memcheck.log" \
  "$tmp/host" "${args[@]}" >"$tmp/memcheck.out" || status=$?
end=$(date +%s)
# The log's summary: errors, bytes lost, heap use.
grep -E 'ERROR SUMMARY|definitely lost|indirectly lost|possibly lost|still reachable|total heap usage' \
  "$tmp/memcheck.log" | sed 's/^==[0-9]*== */  /'
echo "valgrind.sh: memcheck took $((end - start)) s, exit status $status"
if [ "$status" -ne 0 ]; then
  # The errors themselves, for whoever reads the CI log.
  grep -vE '^==[0-9]+== *$' "$tmp/memcheck.log" | head -200 >&2
  echo "valgrind.sh: FAILED (memcheck error, leak or failed host check)" >&2
  exit 1
fi
if ! diff <(grep '^scenario' "$tmp/native.out") <(grep '^scenario' "$tmp/memcheck.out") >&2; then
  echo "valgrind.sh: FAILED: the scenario under valgrind differs from the native run" >&2
  exit 1
fi
[ "$(grep -c '^scenario' "$tmp/native.out")" -gt 0 ] || { echo "valgrind.sh: FAILED: no scenario output" >&2; exit 1; }
echo "valgrind.sh: ok ($(grep -c '^scenario' "$tmp/native.out") scenario rows bit-identical to the native run)"
