"""The committed check data of the hoisting terms is what the derivation writes: reruns
fmu/model/derivation/hoisting.py (sympy: it derives T, V and Lagrange's equations of the closed
system, asserts the code's closed forms against them, then evaluates those forms at 400 random
states in 30-digit arithmetic) and compares its file with tests/data/hoisting/terms.csv, which
fmu/model/tests/hoisting.rs holds the Rust closed forms to. Takes about 40 s (needs no FMU)."""

import subprocess
import sys

import numpy as np

from conftest import DATA, ROOT

SCRIPT = ROOT / "fmu" / "model" / "derivation" / "hoisting.py"
COMMITTED = DATA / "hoisting" / "terms.csv"


def test_the_derivation_reproduces_the_committed_terms(tmp_path):
    out = tmp_path / "terms.csv"
    done = subprocess.run([sys.executable, str(SCRIPT), str(out)], capture_output=True, text=True,
                          timeout=900, cwd=tmp_path)
    # A failed symbolic assertion of the script (a closed form that is not Lagrange's) ends here.
    assert done.returncode == 0, (done.stdout + done.stderr)[-4000:]
    ours, theirs = out.read_text(), COMMITTED.read_text()
    if ours == theirs:
        return
    # Not byte-identical (another sympy or mpmath printing the same numbers differently): the
    # same table, every number to 1e-12 relative.
    a, b = ([line.split(",") for line in text.splitlines()] for text in (ours, theirs))
    assert a[0] == b[0], "the header"
    assert len(a) == len(b) == 401, (len(a), len(b))
    assert [r[0] for r in a] == [r[0] for r in b], "the conventions"
    x, y = (np.array([[float(v) for v in r[1:]] for r in t[1:]]) for t in (a, b))
    rel = np.abs(x - y) / np.maximum(np.abs(y), 1e-300)
    worst = np.unravel_index(np.argmax(rel), rel.shape)
    assert np.max(rel) <= 1e-12, f"row {worst[0] + 1}, {a[0][worst[1] + 1]}: {x[worst]!r} vs {y[worst]!r}"


SPATIAL_SCRIPT = ROOT / "fmu" / "model" / "derivation" / "spatial.py"
SPATIAL_COMMITTED = DATA / "spatial" / "terms.csv"


def test_the_spatial_derivation_reproduces_the_committed_terms(tmp_path):
    """fmu/model/derivation/spatial.py (docs/spatial.md §4): its symbolic assertions (the code's
    closed forms of T, V, F_R against the 3-D kinematics truncated to degree 2, the planar
    reduction of Lagrange's equations), then its 200 states in 30-digit arithmetic against
    tests/data/spatial/terms.csv, which fmu/model/tests/spatial.rs holds the Rust terms to.
    About 70 s of CPU."""
    out = tmp_path / "terms.csv"
    done = subprocess.run([sys.executable, str(SPATIAL_SCRIPT), str(out)], capture_output=True,
                          text=True, timeout=3600, cwd=tmp_path)
    assert done.returncode == 0, (done.stdout + done.stderr)[-4000:]
    ours, theirs = out.read_text(), SPATIAL_COMMITTED.read_text()
    if ours == theirs:
        return
    a, b = ([line.split(",") for line in text.splitlines()] for text in (ours, theirs))
    assert a[0] == b[0], "the header"
    assert len(a) == len(b) == 201, (len(a), len(b))
    assert [r[0] for r in a] == [r[0] for r in b], "the conventions"
    x, y = (np.array([[float(v) for v in r[1:]] for r in t[1:]]) for t in (a, b))
    scale = np.maximum(np.abs(y).max(axis=0), 1e-300)
    assert np.max(np.abs(x - y) / scale) <= 1e-12
