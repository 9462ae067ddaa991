"""What a user of an FMI master meets first, with fmpy: a start time other than 0, simulate_fmu
with its defaults and with an input signal, a tunable parameter changed during the run, and FMU
states that are no longer (or never were) this instance's."""

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2FMUstate

from conftest import reference
from helpers import OUTPUTS, Crane

H = 0.01
FMI2_ERROR = 3


def test_a_master_starting_at_5_s_sees_the_trajectory_of_a_start_at_0_shifted_by_5_s(fmu_path):
    # The model is time-invariant except for the gust, which is centred at gust.t0 on the FMU's
    # clock: starting at 5 s with t0 = 25 s must give the run from 0 with t0 = 20 s, 5 s later.
    n = 3000                                        # 30 s: through the gust and its response
    base = Crane(fmu_path, "from-0")
    base.start()
    want = base.run(H, n)
    base.free()
    late = Crane(fmu_path, "from-5")
    late.fmu.setupExperiment(startTime=5.0)
    late.set(gust__t0=25.0)
    late.fmu.enterInitializationMode()
    late.fmu.exitInitializationMode()
    rows = []
    for k in range(n):
        late.fmu.doStep(currentCommunicationPoint=5.0 + k * H, communicationStepSize=H)
        rows.append(late.get())
    got = np.array(rows)
    late.free()
    gust = OUTPUTS.index("force.gust")
    assert np.max(np.abs(want[:, gust])) > 150.0, "the gust happened in the window"
    # The clocks differ by 5 s: t - t0 rounds differently, by about 1e-15 s (2e-13 N of gust).
    peak = np.max(np.abs(want), axis=0)
    err = np.max(np.abs(got - want), axis=0)
    bad = {name: (e, p) for name, e, p in zip(OUTPUTS, err, peak) if e > 1e-9 * p + 1e-12}
    assert not bad, bad


def test_simulate_fmu_with_fmpys_defaults_runs_the_default_experiment(fmu_path):
    md = read_model_description(fmu_path)
    result = simulate_fmu(fmu_path)
    # fmpy's defaults: the model's DefaultExperiment (0 … 100 s) and every output.
    # The paper's scenario is the model's DefaultExperiment, so the defaults run it.
    assert md.defaultExperiment is not None and md.defaultExperiment.stopTime is not None
    stop = float(md.defaultExperiment.stopTime)
    assert stop == 100.0
    assert result["time"][0] == 0.0 and abs(result["time"][-1] - stop) < 1e-9, result["time"][[0, -1]]
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert outputs <= set(result.dtype.names), outputs - set(result.dtype.names)
    assert all(np.all(np.isfinite(result[name])) for name in outputs if result[name].dtype.kind == "f")
    # And they are the paper's scenario: the reference trajectory at the times both hold.
    ref = reference("default_reduced.csv")
    idx = np.searchsorted(ref["time"], result["time"] - 1e-9)
    idx = idx[idx < len(ref)]
    common = np.abs(ref["time"][idx][:, None] - result["time"][None, :]).min(axis=0) < 1e-9
    assert common.sum() > 100, common.sum()
    rows = np.searchsorted(ref["time"], result["time"][common] - 1e-9)
    for ours, theirs in [("airship.x", "x_A"), ("cable.theta", "theta"), ("force.gust", "F_gust")]:
        scale = np.max(np.abs(ref[theirs]))
        err = np.max(np.abs(result[ours][common] - ref[theirs][rows]))
        assert err <= 1e-8 * scale, (ours, err, scale)


def test_an_input_signal_drives_in_fa_as_newtons_law_predicts(fmu_path):
    # The airship's own law off and no gust: the airship rests until in.FA steps to 200 N at
    # t1 = 1 s (fmpy interpolates linearly; the ramp lies between two communication points, so
    # every step sees 0 N before t1 and 200 N from t1 on).
    md = read_model_description(fmu_path)
    start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None and v.type == "Real"}
    m_a = start["airship.m"]
    # Every body translates with the airship: M_11 is the whole mass.
    m_total = m_a + start["cuboid.m"] + start["load.m"] + start["cable.rho"] * start["cable.length"]
    force, t1 = 200.0, 1.0

    def run(f):
        signal = np.array([(0.0, 0.0), (t1 - H / 2, 0.0), (t1, f), (3.0, f)],
                          dtype=[("time", np.float64), ("in.FA", np.float64)])
        return simulate_fmu(fmu_path, start_values={"ctrl.airshipInternal": False, "gust.A": 0.0},
                            input=signal, stop_time=3.0, output_interval=H,
                            output=["airship.x", "force.FA", "momentum.pA"])

    rest, pushed = run(0.0), run(force)
    t = pushed["time"]
    assert np.all(pushed["force.FA"][t > t1 + 1e-9] == force)
    assert np.all(pushed["force.FA"][t < t1 - 1e-9] == 0.0)
    assert np.all(rest["airship.x"] == 0.0), "at rest without thrust or gust"
    tau = t - t1
    # x_A does not appear in the Lagrangian (translation): the generalised momentum p_A takes
    # the impulse of F_A exactly, whatever the crane and the load do.
    dp = pushed["momentum.pA"] - rest["momentum.pA"]
    assert np.max(np.abs(dp - force * np.clip(tau, 0.0, None))) < 1e-9 * force
    # At the step the extra thrust gives the airship an acceleration between F/M_11 (everything
    # moves with it) and F/m_A (it moves alone): (M^-1)_11 lies between 1/M_11 (Schur
    # complement) and 1/m_A (the airship's own kinetic energy). So over a short window
    # dx_A = F tau^2 / (2 m) with m between m_A and m_total, up to O(tau^3) from the crane's
    # response, here below 1 % at 0.1 s.
    dx = pushed["airship.x"] - rest["airship.x"]
    assert np.all(dx[tau < -1e-9] == 0.0), "nothing before the input changes"
    window = (tau > 1e-9) & (tau < 0.1 + 1e-9)
    assert window.sum() == 10
    low = force * tau[window] ** 2 / (2 * m_total)
    high = force * tau[window] ** 2 / (2 * m_a)
    assert np.all(dx[window] >= 0.99 * low) and np.all(dx[window] <= 1.01 * high), \
        np.c_[tau[window], low, dx[window], high]


def test_a_tunable_gain_set_between_steps_changes_the_trajectory_from_then_on(fmu_path):
    n, change = 4000, 2500                          # 40 s; the gain changes at 25 s, in the swing
    plain = Crane(fmu_path, "plain")
    plain.start()
    want = plain.run(H, n)
    plain.free()
    tuned = Crane(fmu_path, "tuned")
    tuned.start()
    before = tuned.run(H, change)
    tuned.set(ctrl__kvTheta=600.0)                 # 4x the default 150
    after = tuned.run(H, n - change)
    tuned.free()
    theta = OUTPUTS.index("cable.theta")
    # Before the change: the same run, bit for bit.
    assert np.array_equal(before, want[:change])
    # After it: the swing is damped harder, the trajectories part at once and stay apart.
    diff = np.abs(after[:, theta] - want[change:, theta])
    assert diff[0] > 0.0, "the first step after the change already differs"
    assert np.max(diff) > 0.05 * np.max(np.abs(want[:, theta])), np.max(diff)


def test_restoring_a_freed_state_or_another_instances_state_is_an_error(fmu_path):
    a, b = Crane(fmu_path, "a"), Crane(fmu_path, "b")
    a.start()
    b.start()
    a.run(H, 10)
    b.run(H, 20)
    # Another instance's state: a live state of the same FMU, but not a's.
    theirs = b.fmu.getFMUstate()
    with pytest.raises(FMICallException) as e:
        a.fmu.setFMUstate(theirs)
    assert e.value.status == FMI2_ERROR, e.value
    # A freed state: fmi2FreeFMUstate sets the master's pointer to NULL (FMI 2.0), so keep a
    # copy of the address, as a master holding it elsewhere would.
    freed = a.fmu.getFMUstate()
    address = freed.value
    a.fmu.freeFMUstate(freed)
    assert not freed.value, "the slot was set to NULL"
    with pytest.raises(FMICallException) as e:
        a.fmu.setFMUstate(fmi2FMUstate(address))
    assert e.value.status == FMI2_ERROR, e.value
    # Both instances live on, each where it was.
    want = a.get()
    a.fmu.doStep(currentCommunicationPoint=0.1, communicationStepSize=H)  # a is still at 0.1 s
    assert not np.array_equal(want, a.get())
    b.fmu.setFMUstate(theirs)                      # still b's own
    b.fmu.freeFMUstate(theirs)
    b.run(H, 5)
    a.free()
    b.free()
