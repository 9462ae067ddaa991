#!/usr/bin/env bash
# Mutation testing, the project's measure of test strength (docs/testing.md "Mutation testing").
# Slow, so not part of tests/run.sh.
#
#   tests/mutants.sh                         the modules the project measures (MODULES below)
#   tests/mutants.sh bridge/src/gust.rs ...  these files (of the bridge, crane-model or fmi2 crate:
#                                            the package follows from the path)
#
# Installs cargo-mutants (pinned, from crates.io) into target/tools, mutates each file in a copy
# of the tree (dev profile: opt-level 1, dependencies at 3) and prints caught / missed /
# unviable / timeout per file and the wall time. Output: target/mutants/mutants.out (missed.txt
# lists the mutants no test caught, log/ the build and test output of each).
#
# Environment:
#   MUTANTS_TESTS=lib   (default) run only the package's lib unit tests for each mutant: fast, and
#                       what the unit-level modules are measured with;
#   MUTANTS_TESTS=lib+NAME[+NAME...]  the lib's unit tests and these integration test targets
#                       (e.g. lib+hoisting for fmu/model/tests/hoisting.rs);
#   MUTANTS_TESTS=all   run every test of the bridge crate, integration tests included: these
#                       start real processes and host the packaged FMU ($CRANE_FMU, packaged here
#                       into target/fmu/CraneAirship.fmu if missing);
#   MUTANTS_TEST_PACKAGE="P ..."  run the tests of these packages instead of the mutated file's
#                       (the fmi2 layer is tested through the crane FMU too:
#                       MUTANTS_TEST_PACKAGE="fmi2 fmu" MUTANTS_TESTS=lib+fmu_state
#                       tests/mutants.sh fmu/fmi2/src/state.rs);
#   MUTANTS_JOBS=N      parallel build/test jobs (default 2);
#   MUTANTS_TIMEOUT=S   test timeout per mutant, s (default: cargo-mutants' own, from the
#                       baseline; 300 with MUTANTS_TEST_PACKAGE, which runs no baseline);
#   MUTANTS_ARGS="..."  more cargo-mutants arguments, e.g. MUTANTS_ARGS="--re log_event" to rerun
#                       only the mutants of some functions after adding tests for them.
set -euo pipefail
cd "$(dirname "$0")/.."

VERSION=27.1.0
TOOL=target/tools/bin/cargo-mutants
# The modules whose score docs/testing.md records.
MODULES=(bridge/src/thrust.rs bridge/src/gust.rs bridge/src/noise.rs bridge/src/sensors.rs bridge/src/gcs/params.rs)

# The package a file belongs to.
package_of() {
  case "$1" in
    bridge/*) echo bridge ;;
    fmu/model/*) echo crane-model ;;
    fmu/fmi2/*) echo fmi2 ;;
    *) echo "no package is measured for $1" >&2; exit 2 ;;
  esac
}

if [ "$("$TOOL" mutants --version 2>/dev/null || true)" != "cargo-mutants $VERSION" ]; then
  echo "== installing cargo-mutants $VERSION into target/tools"
  cargo install --locked --root target/tools "cargo-mutants@$VERSION"
fi

files=("$@")
[ ${#files[@]} -gt 0 ] || files=("${MODULES[@]}")
file_args=()
packages=()
for f in "${files[@]}"; do
  [ -f "$f" ] || { echo "no such file: $f" >&2; exit 2; }
  file_args+=(--file "$f")
  packages+=("$(package_of "$f")")
done
# Each package once: cargo-mutants lists a file's mutants once per --package given, so two
# files of one crate with --package twice would test every mutant twice.
while read -r p; do file_args+=(--package "$p"); done < <(printf '%s\n' "${packages[@]}" | sort -u)

test_args=()
case "${MUTANTS_TESTS:-lib}" in
  lib) test_args=(--cargo-arg=--lib) ;; # build and test the lib target only
  lib+*)
    test_args=(--cargo-arg=--lib)
    IFS=+ read -ra names <<<"${MUTANTS_TESTS#lib+}"
    for n in "${names[@]}"; do test_args+=("--cargo-arg=--test=$n"); done
    ;;
  all)
    if [ -z "${CRANE_FMU:-}" ]; then
      if [ ! -f target/fmu/CraneAirship.fmu ]; then
        echo "== packaging the FMU for the integration tests"
        cargo run --release --locked -q -p bridge --bin crane-package -- --native
      fi
      export CRANE_FMU="$PWD/target/fmu/CraneAirship.fmu"
    fi
    ;;
  *) echo "MUTANTS_TESTS must be lib, lib+NAME... or all" >&2; exit 2 ;;
esac
timeout_args=()
[ -z "${MUTANTS_TIMEOUT:-}" ] || timeout_args=(--timeout "$MUTANTS_TIMEOUT")
if [ -n "${MUTANTS_TEST_PACKAGE:-}" ]; then
  for p in $MUTANTS_TEST_PACKAGE; do test_args+=(--test-package "$p"); done
  # cargo-mutants 27.1 runs the unmutated baseline with the mutated package's tests only, which
  # refuses a --test target of another package: no baseline (the test command passes on main),
  # so the test timeout must be given.
  test_args+=(--baseline skip)
  [ -n "${MUTANTS_TIMEOUT:-}" ] || timeout_args=(--timeout 300)
fi

# MUTANTS_ARGS as the shell would split it, quotes included (a regex in quotes stays one word and
# is not globbed): the developer's own command line, so eval is what it means.
eval "extra_args=(${MUTANTS_ARGS:-})"

mkdir -p target/mutants
echo "== cargo mutants over ${files[*]} (tests: ${MUTANTS_TESTS:-lib} of ${MUTANTS_TEST_PACKAGE:-its own package}, jobs: ${MUTANTS_JOBS:-2})"
# Each run builds the dependencies once in its scratch copy (about 4 min on 2 cores): copying
# target/ (--copy-target) does not help, the copies' new mtimes make cargo rebuild them anyway.
start=$(date +%s)
status=0
# Exit 2 means some mutants were missed, 3 timeouts: the table below says which; other codes
# (a failing baseline, a usage error) stop the script.
"$TOOL" mutants "${file_args[@]}" --profile dev --jobs "${MUTANTS_JOBS:-2}" \
  --output target/mutants --no-shuffle "${timeout_args[@]}" "${test_args[@]}" "${extra_args[@]}" ||
  status=$?
wall=$(($(date +%s) - start))
case $status in 0 | 2 | 3) ;; *) echo "cargo mutants failed ($status)" >&2; exit "$status" ;; esac

out=target/mutants/mutants.out
count() { grep -c "^$2:" "$out/$1.txt" 2>/dev/null || true; }
printf '\n%-28s %7s %7s %7s %8s %7s\n' file mutants caught missed unviable timeout
for f in "${files[@]}"; do
  c=$(count caught "$f") m=$(count missed "$f") u=$(count unviable "$f") t=$(count timeout "$f")
  printf '%-28s %7d %7d %7d %8d %7d\n' "$f" $((c + m + u + t)) "$c" "$m" "$u" "$t"
done
echo "wall time: ${wall} s (output: $out)"
if [ -s "$out/missed.txt" ]; then
  echo "missed:"
  sed 's/^/  /' "$out/missed.txt"
fi
