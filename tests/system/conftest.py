"""Shared fixtures of the system tests: the packaged FMU and the reference data."""

import os
import pathlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"


@pytest.fixture(scope="session")
def fmu_path():
    """The FMU under test: $CRANE_FMU, else target/fmu/CraneAirship.fmu (tests/run.sh builds it)."""
    path = pathlib.Path(os.environ.get("CRANE_FMU", ROOT / "target" / "fmu" / "CraneAirship.fmu"))
    if not path.is_file():
        pytest.fail(f"{path} does not exist: run `cargo run --release -p bridge --bin crane-package` first")
    return str(path)


def reference(name):
    """A reference CSV of tests/data as a numpy structured array."""
    return np.genfromtxt(DATA / name, delimiter=",", names=True)


# Columns compared with the reference and their bounds relative to the reference's peak
# (the model issue's trajectory bounds).
BOUNDS = [("airship.x", "x_A", 1e-8), ("cuboid.x", "x_C", 1e-8), ("cable.theta", "theta", 1e-8),
          ("force.FA", "F_A", 1e-8), ("force.FC", "F_C", 1e-8), ("cable.delta", "delta", 1e-7)]


def assert_within_bounds(times, values, ref):
    """values: dict name -> array at `times`; compared at every reference row that `times` holds."""
    idx = np.searchsorted(times, ref["time"] - 1e-9)
    assert np.allclose(times[idx], ref["time"], atol=1e-9, rtol=0)
    for ours, theirs, bound in BOUNDS:
        if ours not in values:
            continue
        err = np.max(np.abs(values[ours][idx] - ref[theirs]))
        scale = np.max(np.abs(ref[theirs]))
        assert err <= bound * scale, f"{ours}: max error {err:.3e} > {bound:g} x {scale:.3e}"
