"""The stabilisers (docs/control.md) checked by tools that share no code with them: scipy solves
the same Riccati equations for the design model crane-design prints, numpy computes the closed
loops (also between the scheduled law's grid points, from the printed gains), and fmpy drives
the packaged FMU to show that the sampled laws apply -K y at their instants and hold it between
(zero-order hold), and that every internal law keeps the force and stroke limits."""

import json
import subprocess

import numpy as np
import pytest
import scipy.linalg

from bridge_process import binary
from helpers import Crane

LENGTHS = [2.0, 5.0, 8.0, 15.0, 25.0]   # hoist.lMin ... cable.length + cable.stored


def design(*args):
    out = subprocess.run([binary("crane-design"), *args], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.fixture(scope="module")
def designs():
    args = [a for l in LENGTHS for a in ("--length", str(l))]
    return design(*args)


def arrays(d):
    return [np.array(d[k], dtype=float) for k in ("A", "B", "Q", "R", "P", "K")]


def test_riccati_solutions_and_gains_are_scipys(designs):
    for d in designs["designs"]:
        a, b, q, r, p, k = arrays(d)
        p_ref = scipy.linalg.solve_continuous_are(a, b, q, r)
        k_ref = np.linalg.solve(r, b.T @ p_ref)
        # P spans ~7 orders of magnitude (δ ~ 1e-5): each entry against the scale of its row
        # and column, sqrt(|P_ii P_jj|).
        scale = np.sqrt(np.outer(np.abs(np.diag(p_ref)), np.abs(np.diag(p_ref)))) + 1e-300
        assert np.max(np.abs(p - p_ref) / scale) < 1e-7, d["length"]
        assert np.max(np.abs(k - k_ref) / np.abs(k_ref).max()) < 1e-7, d["length"]
        ev_ref = np.linalg.eigvals(a - b @ k_ref)
        ev = np.array([complex(re, im) for re, im in d["closed_loop"]])
        assert np.all(ev_ref.real < 0) and np.all(ev.real < 0), d["length"]
        key = lambda z: (round(z.real, 6), round(z.imag, 6))
        assert np.allclose(sorted(ev, key=key), sorted(ev_ref, key=key), rtol=1e-6, atol=1e-9)


def test_the_schedule_is_stable_between_its_grid_points(designs):
    """The scheduled law's interpolated gain is stable at every midpoint of its grid, where it is
    furthest from a design (numpy, from the printed A, B and gains), and no less damped there than
    the start-up design at 15 m, which with the default weights is unstable at the short lengths
    the hoist reaches (docs/control.md §5)."""
    sched = designs["schedule"]
    grid, gains = np.array(sched["lengths"]), np.array(sched["gains"])
    mids = 0.5 * (grid[1:] + grid[:-1])
    at = design(*[a for l in mids for a in ("--length", repr(float(l)))])["designs"]
    k15 = next(np.array(d["K"]) for d in designs["designs"] if d["length"] == 15.0)
    worst_fixed, worst_sched = -np.inf, -np.inf
    for l, d in zip(mids, at):
        a, b = np.array(d["A"]), np.array(d["B"])
        i = np.searchsorted(grid, l)
        w = (l - grid[i - 1]) / (grid[i] - grid[i - 1])
        k = (1 - w) * gains[i - 1] + w * gains[i]
        worst_sched = max(worst_sched, np.linalg.eigvals(a - b @ k[None, :]).real.max())
        worst_fixed = max(worst_fixed, np.linalg.eigvals(a - b @ k15).real.max())
    assert worst_sched < 0, worst_sched
    # The schedule is at least as well damped as the fixed design over the range.
    assert worst_sched <= worst_fixed + 1e-12, (worst_sched, worst_fixed)
    assert worst_fixed > 0, worst_fixed
    print(f"slowest closed-loop real part over 2-25 m: scheduled {worst_sched:.4f}, fixed {worst_fixed:.4f}")


def start(fmu_path, **values):
    c = Crane(fmu_path)
    c.start(**values)
    return c


def test_a_sampled_lqr_applies_minus_k_y_and_holds_it(fmu_path):
    y0 = {"init.xC": 0.05, "init.theta": 0.01, "init.omega": -0.002}
    k = np.array(design()["designs"][0]["K"])[0]
    y = np.zeros(8)
    y[1], y[2], y[6] = 0.05, 0.01, -0.002
    c = start(fmu_path, ctrl__law=2, gust__A=0.0, **{n.replace(".", "__"): v for n, v in y0.items()})
    demand, force = c.get(["ctrl.demand", "force.FC"])
    # The first sample is taken at t = 0 from the initial state: F_C = -K y0.
    assert abs(demand - (-k @ y)) <= 1e-9 * abs(k @ y)
    assert force == demand and 10.0 < abs(force) < 300.0
    # 2.5 ms steps, four per 10 ms control period: F_C is constant between instants, and at
    # each instant t_k = k 10 ms the outputs report the new sample, -K y(t_k) from the state
    # the FMU reports there.
    names = ["force.FC", "ctrl.demand", "ctrl.updates", "airship.x", "cuboid.x", "cable.theta",
             "cable.delta", "airship.v", "cuboid.v", "cable.omega", "cable.deltaDot"]
    rows = c.run(0.0025, 400, names)
    c.free()
    fc, dem, updates, ys = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3:]
    for m in range(99):
        j = 4 * m + 3                       # t = (m + 1) 10 ms
        assert fc[j] == fc[j + 1] == fc[j + 2] == fc[j + 3], j
        assert fc[j] != fc[j - 1], j
        assert abs(dem[j] - (-k @ ys[j])) <= 1e-9 * max(abs(dem[j]), 1.0), j
    assert updates[-1] == 101     # t = 0 and every 10 ms up to 1 s


def test_every_internal_law_keeps_the_force_limit(fmu_path):
    for law in (1, 2, 3, 4):
        c = start(fmu_path, ctrl__law=law, ctrl__fcMax=20.0, model=2, gust__A=400.0,
                  gust__f=0.08, gust__t0=15.0)
        rows = c.run(0.01, 3000, ["force.FC", "ctrl.demand", "ctrl.saturated", "ctrl.saturations"])
        c.free()
        fc, demand, sat = rows[:, 0], rows[:, 1], rows[:, 2]
        assert np.max(np.abs(fc)) <= 20.0 + 1e-12, law
        assert np.all((sat == 1) == (np.abs(fc) == 20.0)), law
        if law == 4:
            # The MPC plans within the limit (a constraint of its QP) and uses all of it.
            assert 20.0 - 1e-6 < np.max(np.abs(demand)) <= 20.0 + 1e-6
            continue
        assert np.max(np.abs(demand)) > 20.0, law          # the limit was needed
        if law > 1:
            assert rows[-1, 3] > 0, law                     # counted per sample


def test_every_internal_law_keeps_the_stroke(fmu_path):
    """The gust that drives the paper's PD furthest (800 N, 0.08 Hz: 2.6 m without a limit):
    with the stroke guard every law stays within ctrl.xcMax = 1.5 m but for the guard's
    braking overshoot, and the MPC never falls back."""
    peaks = {}
    for law in (1, 2, 3, 4):
        c = start(fmu_path, ctrl__law=law, model=2, gust__A=800.0, gust__f=0.08, gust__t0=60.0)
        rows = c.run(0.01, 14000, ["cuboid.x", "force.FC", "ctrl.guarded"])
        fallbacks = c.get(["ctrl.fallbacks"])[0]
        c.free()
        peaks[law] = np.max(np.abs(rows[:, 0]))
        assert peaks[law] <= 1.5 + 0.1, (law, peaks[law])
        assert np.max(np.abs(rows[:, 1])) <= 300.0 + 1e-9
        assert np.any(rows[:, 2] == 1), law                # the guard acted
        assert fallbacks == 0, law
    print("peak |x_C| by law:", peaks)
