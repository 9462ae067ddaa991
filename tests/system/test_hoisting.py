"""Hoisting through real masters: fmpy (step loop and simulate_fmu with an input signal) and
libcosim drive the packaged FMU through the cases of the independent reference
(docs/hoisting-reference.md: a sympy derivation and drive that share no code with the model), and
the FMU's own contract while the hoist moves: commands take effect at the communication point they
are set at, the drive keeps its limits when re-targeted mid-motion, FMU states taken mid-profile
continue bit-identically, the outputs obey their defining identities, bad hoist parameters are
fmi2Error with the reason logged, and the modelDescription declares the variables and their
direct dependencies."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from conftest import reference
from helpers import Crane

H = 0.05                     # the reference's output interval: one communication step per row
N = 1200                     # 0 ... 60 s, the reference's 1201 rows
FMI2_ERROR = 3

# Output, reference column, bound relative to the column's peak. The trajectory bounds of
# conftest.BOUNDS (1e-8 for the rigid coordinates, their rates and the forces, 1e-7 for delta and
# its rate; fmu/model/tests/hoisting.rs holds the model to the same); the drive is an exact
# piecewise quadratic in both, so l, l', l'' agree to rounding (the reference's 15 digits).
COLUMNS = [("airship.x", "x_A", 1e-8), ("cuboid.x", "x_C", 1e-8), ("cable.theta", "theta", 1e-8),
           ("cable.delta", "delta", 1e-7), ("airship.v", "x_A_dot", 1e-8), ("cuboid.v", "x_C_dot", 1e-8),
           ("cable.omega", "theta_dot", 1e-8), ("cable.deltaDot", "delta_dot", 1e-7),
           ("cable.l", "l", 1e-12), ("cable.lDot", "l_dot", 1e-12), ("cable.lDdot", "l_ddot", 1e-12),
           ("force.FA", "F_A", 1e-8), ("force.FC", "F_C", 1e-8), ("hoist.force", "hoist_force", 1e-8),
           ("energy.T", "T", 1e-8), ("energy.V", "V", 1e-8), ("momentum.pA", "p_A", 1e-8),
           ("momentum.pC", "p_C", 1e-8)]
EXTRA = ["cable.tension", "hoist.power", "cuboid.mass"]
NAMES = [o for o, _, _ in COLUMNS] + EXTRA
COL = {n: k for k, n in enumerate(NAMES)}

# The cases of docs/hoisting-reference.md: start values and the commands, by communication step
# (t = k H; 100 H is exactly 5.0 in floating point, as are 500 H and 800 H).
CASES = {
    "lower": ({}, {100: {"hoist.target": 25.0}}),
    "raise": ({}, {100: {"hoist.target": 8.0}}),
    "limit": ({"cable.stored": 5.0, "hoist.internal": False}, {100: {"in.hoistRate": 0.5}}),
    "rate": ({"hoist.internal": False}, {100: {"in.hoistRate": 0.3}, 500: {"in.hoistRate": -0.4},
                                         800: {"in.hoistRate": 0.0}}),
}


def start_values(fmu_path):
    md = read_model_description(fmu_path)
    return {v.name: float(v.start) for v in md.modelVariables if v.start is not None and v.type == "Real"}


def run(fmu_path, start, commands, n=N, h=H, name="hoist", log=None):
    """n communication steps of h with fmpy's low-level API, the commands set at the
    communication points they are keyed by (after the step that ends there, before the next).
    Returns (rows, before, read): the outputs at every point, read after that point's command (a
    switching instant's row is the value just after it, as the reference's); at each command's
    point, the outputs read just before it; at every point, the outputs read after the step and
    before any command."""
    crane = Crane(fmu_path, name, log=log)
    crane.start(**start)
    rows, before = [crane.get(NAMES)], {}
    if 0 in commands:
        crane.set(**commands[0])
        rows[0] = crane.get(NAMES)
    for k in range(1, n + 1):
        step(crane, k, h)
        before[k] = crane.get(NAMES)
        if k in commands:
            crane.set(**commands[k])
            rows.append(crane.get(NAMES))
        else:
            rows.append(before[k])
    crane.free()
    return np.array(rows), {k: before[k] for k in commands if 0 < k <= n}, before


def step(crane, k, h=H):
    """The k-th communication step, from (k - 1) h to k h, as fmpy's loop makes them: the points
    are multiples of h and the step is their difference (not always h in floating point)."""
    crane.fmu.doStep(currentCommunicationPoint=(k - 1) * h, communicationStepSize=k * h - (k - 1) * h)


def errors(rows, ref):
    """Each column's largest error over every reference row, relative to the column's peak."""
    assert len(rows) == len(ref)
    return {ours: (np.max(np.abs(rows[:, COL[ours]] - ref[theirs])) / np.max(np.abs(ref[theirs])), bound)
            for ours, theirs, bound in COLUMNS}


def assert_matches(rows, ref, what):
    rel = errors(rows, ref)
    print(what, {n: f"{e:.1e}" for n, (e, _) in rel.items()})
    bad = {n: f"{e:.2e} > {b:g}" for n, (e, b) in rel.items() if not e <= b}
    assert not bad, f"{what}: {bad}"


@pytest.mark.parametrize("case", ["lower", "raise"])
def test_a_target_set_mid_run_follows_the_independent_reference(fmu_path, case):
    """hoist.target = 25 (lower) or 8 (raise) set at the communication point t = 5 s: every
    output of the reference at every row, the row at t = 5 s already with the drive's new l''."""
    start, commands = CASES[case]
    rows, before, _ = run(fmu_path, start, commands)
    ref = reference(f"hoisting/{case}_reduced.csv")
    assert np.allclose(ref["time"], np.arange(N + 1) * H, atol=1e-9, rtol=0)
    assert_matches(rows, ref, case)
    # The command takes effect at the point it is set at, not one step later: l'' jumps there.
    assert before[100][COL["cable.lDdot"]] == 0.0
    assert rows[100][COL["cable.lDdot"]] == (0.25 if case == "lower" else -0.25)
    assert rows[-1][COL["cable.l"]] == (25.0 if case == "lower" else 8.0)


def test_a_target_changed_mid_motion_arrives_exactly_within_the_drive_limits(fmu_path):
    """25 m at t = 5 s, then 18 m at t = 12 s, when l is 18 m at full speed: the drive cannot stop
    there (v^2 / 2a = 0.5 m), so it brakes at once to rest at 18.5 m (t = 14 s) and comes back on a
    triangle (peak speed sqrt(a 0.5) < vMax) to rest at 18 m at t = 14 + 2 sqrt(2) s. Compared with
    that profile written out; |l'| <= vMax, l'' in {-aMax, 0, aMax}; and until 12 s the run is the
    lowering run, bit for bit."""
    sv = start_values(fmu_path)
    v_max, a_max = sv["hoist.vMax"], sv["hoist.aMax"]
    assert (v_max, a_max) == (0.5, 0.25)
    h = 0.01
    twice, _, _ = run(fmu_path, {}, {500: {"hoist.target": 25.0}, 1200: {"hoist.target": 18.0}}, n=3000, h=h)
    once, _, _ = run(fmu_path, {}, {500: {"hoist.target": 25.0}}, n=1200, h=h)
    assert np.array_equal(twice[:1200], once[:1200])
    t = np.arange(3001) * h
    l, ld, ldd = (twice[:, COL[n]] for n in ("cable.l", "cable.lDot", "cable.lDdot"))
    assert np.all(np.abs(ld) <= v_max), np.max(np.abs(ld))
    assert set(np.unique(ldd)) <= {-a_max, 0.0, a_max}, np.unique(ldd)
    assert np.max(l) <= 18.5 + 1e-12 and abs(np.max(l) - 18.5) < 1e-4, np.max(l)
    # The profile, piece by piece (t1: at rest at 18.5; t2: the triangle's apex; t3: at rest).
    a = a_max
    t1, t2 = 14.0, 14.0 + np.sqrt(0.5 / a)
    t3 = 2 * t2 - t1
    want = np.select(
        [t < 5, t < 7, t < 12, t < t1, t < t2, t < t3, t >= t3],
        [15.0 + 0 * t, 15.0 + a * (t - 5) ** 2 / 2, 15.5 + v_max * (t - 7),
         18.0 + v_max * (t - 12) - a * (t - 12) ** 2 / 2, 18.5 - a * (t - t1) ** 2 / 2,
         18.0 + a * (t3 - t) ** 2 / 2, 18.0 + 0 * t])
    assert np.max(np.abs(l - want)) <= 1e-12 * 18.5, np.max(np.abs(l - want))
    want_ld = np.select([t < 5, t < 7, t < 12, t < t1, t < t2, t < t3, t >= t3],
                        [0 * t, a * (t - 5), v_max + 0 * t, v_max - a * (t - 12), -a * (t - t1),
                         -a * (t3 - t), 0 * t])
    assert np.max(np.abs(ld - want_ld)) <= 1e-12 * v_max, np.max(np.abs(ld - want_ld))
    arrived = t >= t3 + h
    assert np.all(l[arrived] == 18.0) and np.all(ld[arrived] == 0.0) and np.all(ldd[arrived] == 0.0)


def rate_signal(commands, stop=60.0):
    """A piecewise-constant in.hoistRate for fmpy's input=: duplicate time stamps at each change.
    fmpy 0.3 makes a duplicate time stamp an input event, applies the value after it there
    (`after_event=True` in its co-simulation loop) and interpolates linearly between samples, so
    the signal holds each value exactly from its change to the next one."""
    rows, rate = [(0.0, 0.0)], 0.0
    for k, cmd in sorted(commands.items()):
        t = k * H
        rows += [(t, rate), (t, cmd["in.hoistRate"])]
        rate = cmd["in.hoistRate"]
    rows.append((stop, rate))
    return np.array(rows, dtype=[("time", np.float64), ("in.hoistRate", np.float64)])


@pytest.mark.parametrize("case", ["rate", "limit"])
def test_the_rate_input_as_an_fmpy_signal_follows_the_independent_reference(fmu_path, case):
    """in.hoistRate as an input signal of simulate_fmu with hoist.internal = false (rate: 0.3,
    then -0.4 at 25 s, 0 at 40 s; limit: cable.stored = 5 and 0.5 from 5 s, braked onto 20 m).
    The step loop with the commands set at their points matches the reference at every row.
    fmpy sets the input at the start of each step and records at its end, before the next
    point's input: its run equals, bit for bit, a loop that sets the values fmpy's interpolation
    gives (which are off the signal's by an ulp at some points: 0.3 w0 + 0.3 w1 is not always
    0.3) and reads before each set. So at a change the outputs that depend directly on
    in.hoistRate (l'', hoist.force) are fmpy's values just before it; every other row matches the
    reference."""
    from fmpy.simulation import Input
    start, commands = CASES[case]
    loop, _, _ = run(fmu_path, start, commands)
    ref = reference(f"hoisting/{case}_reduced.csv")
    assert_matches(loop, ref, case)
    signal = rate_signal(commands)
    r = simulate_fmu(fmu_path, start_values=start, input=signal, stop_time=60.0, output_interval=H,
                     output=NAMES)
    assert len(r) == N + 1 and np.allclose(r["time"], ref["time"], atol=1e-9, rtol=0)
    got = np.array([r[n] for n in NAMES]).T
    table = np.array([signal["in.hoistRate"]])
    fed = [float(Input.interpolate(time=k * H, t=signal["time"], table=table, after_event=True)[0][0])
           for k in range(N + 1)]
    clean = [0.0] + [next((c["in.hoistRate"] for j, c in sorted(commands.items(), reverse=True) if j <= k), 0.0)
                     for k in range(1, N + 1)]
    print(f"{case}: {sum(a != b for a, b in zip(fed, clean))} of fmpy's {N + 1} input values are off the signal's")
    assert np.max(np.abs(np.array(fed) - clean)) <= 1e-15
    _, _, read = run(fmu_path, start, {k: {"in.hoistRate": v} for k, v in enumerate(fed)})
    want = np.array([got[0]] + [read[k] for k in range(1, N + 1)])
    assert np.array_equal(got, want), {n: np.max(np.abs(got[:, j] - want[:, j])) for j, n in enumerate(NAMES)}
    changes = sorted(commands)
    keep = np.ones(N + 1, bool)
    keep[changes] = False
    assert_matches(got[keep], ref[keep], f"{case} (simulate_fmu)")
    for k in changes:
        assert got[k, COL["cable.lDdot"]] == 0.0 != ref["l_ddot"][k], "the value before the change"
    if case == "limit":
        assert np.all(r["cable.l"][r["time"] >= 17.0 - 1e-9] == 20.0), "braked onto l0 + s0 = 20 m"
        assert np.max(r["cable.l"]) == 20.0


def test_a_master_that_sets_the_rate_at_every_step_gets_the_same_run(fmu_path):
    """A master with the input connected sets in.hoistRate before every step, mostly to the value
    in force: a re-issued identical rate is no new command (the ramp is not restarted)."""
    start, commands = CASES["rate"]
    want, _, _ = run(fmu_path, start, commands)
    every = {k: {"in.hoistRate": 0.0 if k < 100 else 0.3 if k < 500 else -0.4 if k < 800 else 0.0}
             for k in range(N + 1)}
    got, _, _ = run(fmu_path, start, every)
    assert np.array_equal(got, want)


@pytest.mark.parametrize("case,at", [("lower", 126), ("rate", 110)])
def test_fmu_state_saved_mid_profile_continues_bit_identically(fmu_path, case, at):
    """At t = 6.3 s (lowering: on the ramp, 5 ... 7 s) or 5.5 s (rate: on the ramp to 0.3 m/s):
    fmi2GetFMUstate / SetFMUstate and the serialized bytes in a fresh instance continue exactly as
    the uninterrupted run, also after the master set another command in between."""
    start, commands = CASES[case]
    want, _, _ = run(fmu_path, start, commands, n=600)
    crane = Crane(fmu_path, "saving")
    crane.start(**start)
    for k in range(1, at + 1):
        step(crane, k)
        if k in commands:
            crane.set(**commands[k])
    ldd = crane.get(["cable.lDdot"])[0]
    assert ldd != 0.0, "saved while the drive accelerates"
    state = crane.fmu.getFMUstate()
    blob = bytes(crane.fmu.serializeFMUstate(state))

    def rest(c):
        rows = []
        for k in range(at + 1, 601):
            step(c, k)
            if k in commands:
                c.set(**commands[k])
            rows.append(c.get(NAMES))
        return np.array(rows)

    assert np.array_equal(rest(crane), want[at + 1:])
    crane.fmu.setFMUstate(state)
    assert np.array_equal(rest(crane), want[at + 1:])
    # Another command after the save: restoring the state restores the one in force then.
    crane.fmu.setFMUstate(state)
    crane.set(**({"hoist.target": 9.0} if case == "lower" else {"in.hoistRate": -0.5}))
    assert crane.get(["cable.lDdot"])[0] != ldd
    crane.fmu.setFMUstate(state)
    assert np.array_equal(rest(crane), want[at + 1:])
    crane.fmu.freeFMUstate(state)
    crane.free()
    fresh = Crane(fmu_path, "fresh")
    s = fresh.fmu.deSerializeFMUstate(blob)
    fresh.fmu.setFMUstate(s)
    fresh.fmu.freeFMUstate(s)
    assert np.array_equal(rest(fresh), want[at + 1:])
    fresh.free()


@pytest.mark.parametrize("case", ["lower", "raise", "rate"])
def test_the_hoisting_outputs_obey_their_identities_at_every_step(fmu_path, case):
    """cable.tension = hoist.force + rho (s0 - (l - l0)) l'' (the stored cable's spin inertia),
    hoist.power = -hoist.force l', and cuboid.mass + rho l = m_C + rho l0 (the cable only moves
    between drum and span), at every communication point, to rounding."""
    sv = start_values(fmu_path)
    rho, s0, l0, m_c = sv["cable.rho"], sv["cable.stored"], sv["cable.length"], sv["cuboid.m"]
    start, commands = CASES[case]
    rows, before, _ = run(fmu_path, start, commands)
    rows = np.vstack([rows] + list(before.values()))
    tension, force, power = rows[:, COL["cable.tension"]], rows[:, COL["hoist.force"]], rows[:, COL["hoist.power"]]
    l, ld, ldd = rows[:, COL["cable.l"]], rows[:, COL["cable.lDot"]], rows[:, COL["cable.lDdot"]]
    assert np.any(ldd != 0) and np.any(ld != 0)
    spin = rho * (s0 - (l - l0)) * ldd
    assert np.any(np.abs(spin) > 1.0), "the spin term is exercised"
    scale = np.max(np.abs(force))
    assert np.max(np.abs(tension - (force + spin))) <= 1e-13 * scale, np.max(np.abs(tension - (force + spin)))
    assert np.max(np.abs(power + force * ld)) <= 1e-13 * scale * np.max(np.abs(ld))
    mass = rows[:, COL["cuboid.mass"]] + rho * l
    assert np.max(np.abs(mass - (m_c + rho * l0))) <= 1e-13 * (m_c + rho * l0)
    assert np.any(rows[:, COL["cuboid.mass"]] != m_c), "the cuboid's mass changes"


def test_bad_hoist_parameters_are_fmi2error_with_the_reason_logged(fmu_path):
    """Stored cable whose mass rho s0 reaches the cuboid's (which includes it), hoist.lMin above
    the start length: refused by the setter that makes them so, whichever of the pair it is, with
    fmi2Error and the reason in the log; the instance keeps its values and runs."""
    sv = start_values(fmu_path)
    rho = sv["cable.rho"]
    log = []
    crane = Crane(fmu_path, "refusals", log=log)
    crane.fmu.setupExperiment(startTime=0.0)
    refused = [
        ({"cable.stored": 40.0}, "parameter cable.stored = 40: the stored cable's mass "
         f"rho * cable.stored = {rho * 40.0:g} kg must be less than cuboid.m = {sv['cuboid.m']:g} kg"),
        # rho s0 = 15 kg = cuboid.m exactly: not less.
        ({"cuboid.m": rho * sv["cable.stored"]}, "parameter cable.stored = 10: the stored cable's mass "
         f"rho * cable.stored = {rho * 10.0:g} kg must be less than cuboid.m = {rho * 10.0:g} kg"),
        ({"hoist.lMin": 16.0}, "parameter hoist.lMin = 16: must be at most cable.length = 15"),
        ({"cable.length": 1.5}, "parameter hoist.lMin = 2: must be at most cable.length = 1.5"),
    ]
    for values, message in refused:
        del log[:]
        with pytest.raises(FMICallException) as e:
            crane.set(**values)
        assert e.value.status == FMI2_ERROR, (values, e.value)
        assert any(status == FMI2_ERROR and message in m for status, _, m in log), (message, log)
    # Just inside: rho s0 just below cuboid.m, lMin = cable.length.
    crane.set(**{"cable.stored": 50.0 / rho * (1 - 1e-9), "hoist.lMin": 15.0})
    crane.fmu.enterInitializationMode()
    crane.fmu.exitInitializationMode()
    for values in ({"hoist.target": float("nan")}, {"in.hoistRate": float("inf")}):
        with pytest.raises(FMICallException) as e:
            crane.set(**values)
        assert e.value.status == FMI2_ERROR, values
    crane.set(**{"hoist.target": 40.0})       # clipped to l0 + s0
    for k in range(400):
        crane.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    l, mass = crane.get(["cable.l", "cuboid.mass"])
    assert 15.0 < l < 15.0 + 50.0 / rho and 0.0 < mass < 50.0
    crane.free()


def test_the_model_description_declares_the_hoisting_variables_and_their_dependencies(fmu_path):
    md = read_model_description(fmu_path)
    v = {x.name: x for x in md.modelVariables}
    declared = {
        "cable.stored": ("parameter", "fixed", "m"), "hoist.lMin": ("parameter", "fixed", "m"),
        "hoist.vMax": ("parameter", "fixed", "m/s"), "hoist.aMax": ("parameter", "fixed", "m/s2"),
        "hoist.target": ("parameter", "tunable", "m"), "hoist.internal": ("parameter", "tunable", None),
        "in.hoistRate": ("input", "continuous", "m/s"),
        "cable.l": ("output", "continuous", "m"), "cable.lDot": ("output", "continuous", "m/s"),
        "cable.lDdot": ("output", "continuous", "m/s2"), "cuboid.mass": ("output", "continuous", "kg"),
        "hoist.force": ("output", "continuous", "N"), "hoist.power": ("output", "continuous", "W"),
        "cable.tension": ("output", "continuous", "N"), "energy.T": ("output", "continuous", "J"),
        "energy.V": ("output", "continuous", "J"), "momentum.pA": ("output", "continuous", "N.s"),
        "momentum.pC": ("output", "continuous", "N.s"),
    }
    for name, (causality, variability, unit) in declared.items():
        assert name in v, name
        x = v[name]
        got_unit = x.unit or (x.declaredType.unit if x.declaredType is not None else None)
        got = (x.causality, x.variability, got_unit)
        assert got == (causality, variability, unit), (name, got)
    assert v["hoist.internal"].type == "Boolean" and v["hoist.internal"].start in ("true", True, "1")
    assert float(v["hoist.target"].start) == float(v["cable.length"].start) == 15.0
    limits = [float(v[n].start) for n in ("cable.stored", "hoist.lMin", "hoist.vMax", "hoist.aMax")]
    assert limits == [10.0, 2.0, 0.5, 0.25], limits
    deps = {u.variable.name: {d.name for d in (u.dependencies or [])} for u in md.outputs}
    for name in ("cable.lDdot", "hoist.force", "cable.tension", "hoist.power"):
        assert "in.hoistRate" in deps[name], (name, deps[name])
    for name in ("cable.l", "cable.lDot", "cuboid.mass"):
        assert "in.hoistRate" not in deps[name], (name, deps[name])


def test_a_rate_set_changes_exactly_the_outputs_that_declare_it(fmu_path):
    """Numerical probe through fmpy: in.hoistRate set at a communication point in rate mode (and,
    mid-motion, a second time) changes at once only outputs whose dependencies list it, and among
    them l'' and hoist.force."""
    md = read_model_description(fmu_path)
    outputs = [u.variable.name for u in md.outputs if u.variable.type == "Real"]
    deps = {u.variable.name: {d.name for d in (u.dependencies or [])} for u in md.outputs}
    crane = Crane(fmu_path, "probe")
    crane.start(**{"hoist.internal": False, "gust.A": 0.0, "init.theta": 0.02})
    for rate, steps in ((0.3, 20), (-0.2, 30)):
        for _ in range(steps):
            crane.step(H)
        a = crane.get(outputs)
        crane.set(**{"in.hoistRate": rate})
        b = crane.get(outputs)
        changed = {n for n, x, y in zip(outputs, a, b) if x != y}
        assert {"cable.lDdot", "hoist.force"} <= changed, changed
        undeclared = {n for n in changed if "in.hoistRate" not in deps[n]}
        assert not undeclared, undeclared
    crane.free()


def test_libcosim_hoists_like_fmpy(fmu_path, tmp_path):
    """DNV libcosim: hoist.target = 25 set through an override manipulator when the execution
    stands at t = 5 s; the run equals the fmpy step loop's to 1e-12 of each peak (the value at
5 s: the one before the command, which libcosim's observer has sampled by then)."""
    names = ["airship.x", "cable.theta", "cable.delta", "cable.l", "cable.lDot", "hoist.force"]
    script = textwrap.dedent(f"""
        import numpy as np
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimSlave import CosimLocalSlave
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy.CosimManipulator import CosimManipulator
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimLogging import log_output_level, CosimLogLevel
        log_output_level(CosimLogLevel.INFO)
        ex = CosimExecution.from_step_size(step_size=50_000_000)   # 50 ms in ns
        idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path={fmu_path!r}, instance_name="crane"))
        refs = {{v.name.decode(): v.reference for v in ex.slave_variables(idx)}}
        obs = CosimObserver.create_time_series()
        ex.add_observer(observer=obs)
        manipulator = CosimManipulator.create_override()
        ex.add_manipulator(manipulator=manipulator)
        for n in {names!r}:
            obs.start_time_series(idx, value_reference=refs[n], variable_type=CosimVariableType.REAL)
        assert ex.simulate_until(target_time=5_000_000_000)
        assert manipulator.slave_real_values(idx, [refs["hoist.target"]], [25.0])
        assert ex.simulate_until(target_time=60_000_000_000)
        out = []
        for n in {names!r}:
            t, steps, v = obs.time_series_real_samples(slave_index=idx, value_reference=refs[n],
                                                       from_step=1, sample_count={N})
            out.append(v)
        np.save({str(tmp_path / 'cosim.npy')!r}, np.array(out))
        print("DONE", np.array(t)[0], np.array(t)[-1])
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-4000:]
    assert "DONE" in log
    assert "[error]" not in log, [line for line in log.splitlines() if "[error]" in line]
    cosim = np.load(tmp_path / "cosim.npy")
    assert cosim.shape == (len(names), N)
    rows, before, _ = run(fmu_path, *CASES["lower"])
    # libcosim's observer samples t = 5 s before the manipulator acts (at the next step's start):
    # there hoist.force is the value before the command.
    rows[100] = before[100]
    worst = {}
    for k, n in enumerate(names):
        ours = rows[1:, COL[n]]
        worst[n] = np.max(np.abs(cosim[k] - ours)) / np.max(np.abs(ours))
    print("libcosim vs fmpy", worst)
    assert all(e <= 1e-12 for e in worst.values()), worst
    assert cosim[names.index("cable.l"), -1] == 25.0
