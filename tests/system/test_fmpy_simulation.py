"""fmpy simulates the FMU and matches the reference trajectories within the model's bounds."""

import numpy as np
from fmpy import simulate_fmu

from conftest import assert_within_bounds, reference
from helpers import Crane, OUTPUTS


def test_simulate_fmu_matches_the_paper_reduced_reference(fmu_path):
    # output_interval is the communication step: without it fmpy widens the step to keep
    # 1000 output points.
    r = simulate_fmu(fmu_path, output_interval=0.01, stop_time=100.0, output=OUTPUTS)
    assert len(r) == 10001
    assert_within_bounds(r["time"], {n: r[n] for n in OUTPUTS}, reference("default_reduced.csv"))


def test_simulate_fmu_full_model_matches_its_reference(fmu_path):
    r = simulate_fmu(fmu_path, output_interval=0.01, stop_time=100.0, start_values={"model": 2},
                     output=OUTPUTS)
    assert_within_bounds(r["time"], {n: r[n] for n in OUTPUTS}, reference("default_full.csv"))


def test_variable_communication_steps_with_rounding_noise_give_the_same_trajectory(fmu_path):
    """Steps from 1e-4 s to 10 s, changing every step, with communication points accumulated
    naively (as masters do, with their rounding noise); compared at whole seconds."""
    rng = np.random.default_rng(2026)
    crane = Crane(fmu_path)
    crane.start()
    times, rows = [0.0], [crane.get()]
    second = 0
    while second < 100:
        if second % 20 == 10:
            parts = [10.0]
        else:
            # A random partition of one second, slivers dropped, rescaled to sum to 1 (in
            # floating point: the communication points carry rounding noise).
            edges = np.concatenate([[0.0], np.sort(rng.uniform(0, 1, rng.integers(0, 12))), [1.0]])
            parts = [h for h in np.diff(edges) if h >= 2e-3]
            parts = [h / sum(parts) for h in parts]
            if rng.random() < 0.3:
                # Ten of the smallest steps first.
                parts = [1e-4] * 10 + [parts[0] - 1e-3] + parts[1:]
        for h in parts:
            crane.step(h)
        second += round(sum(parts))
        times.append(crane.t)
        rows.append(crane.get())
    times = np.array(times)
    assert np.max(np.abs(times - np.round(times))) < 1e-9, "landed on whole seconds"
    rows = np.array(rows)
    ref = reference("default_reduced.csv")
    ref = ref[np.isin(np.round(ref["time"], 6), np.round(times))]
    values = {n: rows[:, k] for k, n in enumerate(OUTPUTS)}
    assert_within_bounds(np.round(times), values, ref)
    crane.free()


def test_reset_reruns_bit_identically(fmu_path):
    crane = Crane(fmu_path)
    crane.start(gust__A=350.0, model=2)
    first = crane.run(0.01, 3000)
    crane.fmu.reset()
    # Reset returns every variable to its start value: set the same parameters again.
    crane.start(gust__A=350.0, model=2)
    second = crane.run(0.01, 3000)
    assert np.array_equal(first, second)
    crane.fmu.reset()
    crane.start()
    assert not np.array_equal(first, crane.run(0.01, 3000)), "reset restored the start values"
    crane.free()


def test_fmu_state_get_set_continues_bit_identically(fmu_path):
    crane = Crane(fmu_path)
    crane.start(model=3)
    crane.run(0.01, 2000)
    state = crane.fmu.getFMUstate()
    t_saved = crane.t
    first = crane.run(0.01, 1000)
    crane.fmu.setFMUstate(state)
    crane.t = t_saved
    second = crane.run(0.01, 1000)
    assert np.array_equal(first, second)
    # A tunable parameter changed after the save is restored too.
    crane.set(ctrl__kvTheta=0.0)
    crane.fmu.setFMUstate(state)
    crane.t = t_saved
    assert np.array_equal(first, crane.run(0.01, 1000))
    crane.fmu.freeFMUstate(state)
    crane.free()
