#!/usr/bin/env bash
# Runs every fuzz target for SECONDS each, one after another (libFuzzer, one process: the
# machine is shared), from the committed seeds (fuzz/corpus/<target>, read only) plus a work
# corpus in fuzz/target/work-corpus/<target> that grows across runs. Fails if any target finds
# a crash (a panic, a failed check, a sanitizer report, a timeout); the input is then in
# fuzz/artifacts/<target>/. Prints per target: executions, exec/s, coverage edges (cov:) and
# corpus size. docs/reliability.md, "Coverage-guided fuzzing".
#   bash fuzz/run.sh 20              # every target 20 s
#   bash fuzz/run.sh 600 framer      # one target
#   CRANE_FUZZ_SANITIZER=none CRANE_FUZZ_PROFILE=dev bash fuzz/run.sh 10
#                                    # the test command's smoke run: coverage instrumentation
#                                    # only (no ASan), the dev profile (unoptimised, a cheaper
#                                    # build; the long runs use the default, release)
set -euo pipefail
cd "$(dirname "$0")"
seconds="${1:?usage: fuzz/run.sh SECONDS [TARGET...]}"
shift
CARGO_FUZZ_VERSION=0.13.1

if ! cargo +nightly --version >/dev/null 2>&1; then
  rustup toolchain install nightly --profile minimal
fi
if [ "$(cargo fuzz --version 2>/dev/null)" != "cargo-fuzz $CARGO_FUZZ_VERSION" ]; then
  # --debug: cargo-fuzz only drives cargo; an optimised build of it costs a minute for nothing.
  cargo install cargo-fuzz --version "$CARGO_FUZZ_VERSION" --locked --debug
fi

targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cargo +nightly fuzz list)
fi

# One cargo invocation builds every target (ASan unless CRANE_FUZZ_SANITIZER says otherwise;
# debug assertions and overflow checks on).
sanitizer="${CRANE_FUZZ_SANITIZER:-address}"
profile=()
case "${CRANE_FUZZ_PROFILE:-release}" in
  release) ;;
  dev) profile=(--dev) ;;
  *) echo "CRANE_FUZZ_PROFILE must be release or dev" >&2; exit 2 ;;
esac
cargo +nightly fuzz build "${profile[@]}" --sanitizer "$sanitizer"

failed=()
printf '%-18s %12s %8s %8s %8s\n' target executions exec/s cov corpus
for t in "${targets[@]}"; do
  work="target/work-corpus/$t"
  mkdir -p "$work" "corpus/$t"
  log="target/fuzz-$t.log"
  status=0
  cargo +nightly fuzz run "${profile[@]}" --sanitizer "$sanitizer" "$t" "$work" "corpus/$t" -- \
    -max_total_time="$seconds" -timeout=10 -print_final_stats=1 >"$log" 2>&1 || status=$?
  runs=$(sed -n 's/^Done \([0-9]*\) runs in.*/\1/p' "$log" | tail -1)
  last=$(grep -E '^#[0-9]+' "$log" | tail -1 || true)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  corp=$(sed -n 's/.* corp: \([0-9]*\)\/.*/\1/p' <<<"$last")
  eps=$(sed -n 's/.* exec\/s: \([0-9]*\).*/\1/p' <<<"$last")
  printf '%-18s %12s %8s %8s %8s\n' "$t" "${runs:-?}" "${eps:-?}" "${cov:-?}" "${corp:-?}"
  if [ "$status" -ne 0 ]; then
    failed+=("$t")
    echo "== $t failed (exit $status); the end of $log:" >&2
    tail -40 "$log" >&2
  fi
done
if [ ${#failed[@]} -ne 0 ]; then
  echo "fuzz targets with findings: ${failed[*]} (inputs in fuzz/artifacts/)" >&2
  exit 1
fi
