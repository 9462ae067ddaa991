#!/usr/bin/env bash
# The Python mutation pass (docs/testing.md "Mutation testing"): mutmut over the sweep's metrics
# and results file (sweep/crane_sweep/worker.py, runner.py), each mutant tested by
# tests/system/test_sweep_units.py. Slow-ish and separate from tests/run.sh, like tests/mutants.sh.
#
#   tests/mutmut.sh                 mutate worker.py and runner.py, print the score and survivors
#   tests/mutmut.sh FILE[,FILE...]  these files instead
#
# Makes its own venv in target/mutmut-venv (the pinned numpy, dask, pytest of
# tests/requirements.txt, and mutmut 2.5.1). mutmut 2 mutates the files in place, one mutant at a
# time, and puts each back; the tests import the package from sweep/ (PYTHONPATH), so they see the
# mutated file. Interrupted, it may leave a mutant in the tree: `git checkout sweep/` undoes it.
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=target/mutmut-venv
if [ ! -x "$VENV/bin/mutmut" ]; then
  python3 -m venv "$VENV"
  pins=$(grep -E '^(numpy|pytest|dask\[distributed\]|distributed|tqdm)==' tests/requirements.txt)
  # shellcheck disable=SC2086
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check $pins mutmut==2.5.1
fi
paths="${1:-sweep/crane_sweep/worker.py,sweep/crane_sweep/runner.py}"
rm -f .mutmut-cache
start=$(date +%s)
status=0
# mutmut 2 counts a mutant killed only when the tests exit with 1; a mutant that breaks the
# module's syntax makes pytest exit 2 (collection error), so the runner turns every failure into 1
# (mutmut splits the runner like a shell but runs no shell: hence bash -c).
# No bytecode cache: a mutant of the same size as the original, written within the second the
# cache was made, would be read from the stale .pyc and survive without having run.
PYTHONDONTWRITEBYTECODE=1 PYTHONPATH="$PWD/sweep" "$VENV/bin/mutmut" run --paths-to-mutate "$paths" \
  --runner "bash -c '$VENV/bin/python -m pytest -x -q -p no:cacheprovider tests/system/test_sweep_units.py || exit 1'" \
  --tests-dir tests/system --no-progress || status=$?
wall=$(($(date +%s) - start))
# mutmut's exit status is a bit field of the outcomes (survivors, timeouts, suspicious); a
# failing baseline is 1 and stops here.
[ "$status" -ne 1 ] || { echo "mutmut failed: the tests fail on the unmutated code" >&2; exit 1; }
"$VENV/bin/mutmut" results || true
echo "wall time: ${wall} s"
git diff --quiet -- sweep/ || { echo "a mutant is left in sweep/: git checkout sweep/" >&2; exit 1; }
