"""Resource bounds of crane-bridge under a busy ground station (docs/reliability.md, "Resource
bounds"; the hour-long figures come from tests/bench_resources.py). No wall-clock assertion:
what is asserted follows from counts."""

import pytest

import resources

# Simulated seconds of the lockstep run: 25 000 steps of 4 ms.
LOCKSTEP_SECONDS = 100.0


def test_memory_stays_flat_over_a_lockstep_run_with_a_busy_ground_station(fmu_path, tmp_path):
    r = resources.lockstep_run(fmu_path, tmp_path, LOCKSTEP_SECONDS)
    print(f"\nlockstep {r['steps']} steps in {r['wall_s']:.1f} s: VmRSS {r['rss_start_kb']} -> "
          f"{r['rss_end_kb']} kB, VmHWM {r['hwm_kb']} kB; received {r['received']}")
    assert r["steps"] == round(LOCKSTEP_SECONDS / 0.004)
    # The station was answered throughout: parameters and every stream it asked for.
    got = r["received"]
    assert got.get("PARAM_VALUE", 0) > 1000, got
    for kind in ("WINCH_STATUS", "NAMED_VALUE_FLOAT", "DEBUG_FLOAT_ARRAY", "LOCAL_POSITION_NED",
                 "GLOBAL_POSITION_INT", "ATTITUDE", "COMMAND_ACK"):
        assert got.get(kind, 0) > 0, (kind, got)
    # Flat: a leak of one allocation per step (at least 32 bytes, malloc's smallest chunk) would
    # add 25 000 x 32 B = 800 kB, 9 % of the start (about 8.8 MB, docs/reliability.md): more
    # than the 5 % allowed for the allocator's own growth.
    assert r["rss_end_kb"] - r["rss_start_kb"] < 0.05 * r["rss_start_kb"], r


@pytest.mark.parametrize("busy", [False, True])
def test_real_time_steps_all_run_and_the_worst_step_agrees_with_the_overruns(fmu_path, tmp_path, busy):
    """A ground station asking for every stream at 1 kHz: every step still runs, and the worst
    step (the figure the bench reports) is consistent with the overrun count: a step is an
    overrun exactly when it ended more than one period after its scheduled start."""
    r = resources.realtime_run(fmu_path, tmp_path, 3.0, 100.0, busy)
    print(f"\nreal time, busy={busy}: {r['steps']} steps, {r['overruns']} overruns, worst step "
          f"{r['worst_step_ms']:.3f} ms; received {sum(r['received'].values())}")
    assert r["steps"] == 300
    assert r["worst_step_ms"] > 0
    assert (r["overruns"] > 0) == (r["worst_step_ms"] > 10.0), r
    if busy:
        for kind in ("WINCH_STATUS", "DEBUG_FLOAT_ARRAY", "ATTITUDE"):
            assert r["received"].get(kind, 0) > 0, r["received"]
