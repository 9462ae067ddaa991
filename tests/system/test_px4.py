"""crane-bridge as the simulator of a real PX4 SITL (px4_sitl.py): PX4's airship (2507) and a
quadrotor (10016) boot on the bridge's sensors in lockstep, a test pilot arms them over MAVLink and
holds the airship's position with MANUAL_CONTROL from PX4's own estimate while the scenario's gust
hits, and the bridge's runs follow PX4's arming.

Skipped without a PX4 build (CRANE_PX4_SITL, default ../shared/px4-sitl). The bridge runs with its
preset bridge/presets/px4-cloudship.toml (sim.start = "armed", thrust from MAIN1 + MAIN2) at
sim.speed = 5; every PX4 runs in a fresh working directory and is stopped by its PID.
"""

import os
import re
import time

import numpy as np
import pytest

from bridge_process import Autopilot, Bridge
from conftest import ROOT
from px4_sitl import AIRSHIP, MANUAL_CENTRE, QUADROTOR, free_instance, lock_held, px4_bin, px4_factory, px4_instance, pilot_factory  # noqa: F401

PRESET = ROOT / "bridge" / "presets" / "px4-cloudship.toml"
SPEED = 5.0         # sim.speed of the paced tests: PX4's clock runs at 5x the wall clock
DURATION = 60.0     # sim.duration, simulated s per run
F_MAX = 500.0       # N, total thrust of MAIN1 + MAIN2 at u = 1 in the preset
GPS_SIGMA = 0.3     # m
KP, KV = 200.0, 200.0  # N/m, N s/m: the pilot's position hold, the paper's airship law (as the stand-in)
GUST_T0 = 20.0      # s, the scenario's Ricker gust peak (200 N)

def start_paced(fmu_path, tmp_path, n, *extra):
    """The preset bridge at SPEED x real time, runs of DURATION starting at arming."""
    if not PRESET.is_file():
        pytest.fail(f"{PRESET} does not exist")
    out = tmp_path / "runs"
    return Bridge(["--fmu", fmu_path, "--config", str(PRESET), "--set", f"sim.speed={SPEED:g}",
                   "--set", f"sim.duration={DURATION:g}", "--listen", f"127.0.0.1:{4560 + n}",
                   "--output", str(out), *extra]), out


class Flight:
    """A paced preset bridge, a PX4 of `airframe` on it (booted: connected, lockstep, its
    heartbeat seen by the pilot) and the test pilot; `out` holds the bridge's run records."""

    def __init__(self, bridge, out, px4, pilot):
        self.bridge, self.out, self.px4, self.pilot = bridge, out, px4, pilot

    def record(self, run, timeout=10):
        """run_<n>.csv once the bridge has written it."""
        self.bridge.wait_for(f"run_{run}.csv", timeout)
        return read_run(self.out, run)


@pytest.fixture
def flight(fmu_path, tmp_path, px4_instance, px4_factory, pilot_factory):
    """start(airframe=AIRSHIP) -> Flight; at the end the pilot lands and the bridge stops (PX4 and
    the pilot are stopped by their own fixtures), also when the test fails."""
    started = []

    def start(airframe=AIRSHIP):
        n = px4_instance.n
        bridge, out = start_paced(fmu_path, tmp_path, n)
        started.append(bridge)
        bridge.autopilot_address()
        pilot = pilot_factory(n)
        started.append(pilot)
        px4 = px4_factory(airframe, instance=px4_instance)
        boot(bridge, px4, pilot)
        return Flight(bridge, out, px4, pilot)

    yield start
    for thing in reversed(started):
        if isinstance(thing, Bridge):
            thing.stop()
        else:
            thing.land()


def boot(bridge, px4, pilot, timeout=60):
    """PX4 connected to the bridge, lockstep running, its heartbeat seen by the pilot; returns the
    wall seconds after PX4's start of (first heartbeat, startup script done)."""
    px4.wait_for("Simulator connected", timeout)
    bridge.wait_for("autopilot connected", timeout)
    t_hb, *_ = pilot.wait_heartbeat(timeout)
    px4.wait_for("Startup script returned successfully", timeout)
    return t_hb - px4.started, px4.times["Startup script returned successfully"]


def arm_when_ready(px4, pilot, timeout=60):
    """Arm as soon as the preflight checks pass; (wall s after PX4's start, PX4's clock s)."""
    end = time.monotonic() + timeout
    last = None
    while time.monotonic() < end:
        check = px4.preflight(settle=0.2)
        if "Preflight Fail" not in check and "FAILED" not in check:
            result, texts = pilot.arm()
            if result == 0:
                t = pilot.wait_armed(True, 10)
                return t - px4.started, pilot.px4_time()
            last = (result, texts)
        else:
            last = check
        time.sleep(0.5)
    pytest.fail(f"PX4 did not arm within {timeout} s: {last}\n{px4.log()[-4000:]}")


def run_start_usec(bridge, run, timeout=10):
    line = bridge.wait_for(f"run {run} started at time_usec ", timeout)
    return int(re.search(rf"run {run} started at time_usec (\d+)", line).group(1))


def read_run(out, run):
    data = np.genfromtxt(out / f"run_{run}.csv", delimiter=",", names=True, deletechars="")
    assert len(data) > 100, f"run_{run}.csv has {len(data)} rows"
    return data


def test_harness_stops_a_px4_that_waits_for_its_simulator_and_a_killed_one_does_not_block_the_next(
        px4_instance, px4_factory):
    """PX4 blocked in its startup script (no simulator on 4560+N) ignores SIGTERM: the harness
    kills it; the lock file and socket a SIGKILL leaves behind do not stop the next start."""
    n = px4_instance.n
    px4 = px4_factory(AIRSHIP, instance=px4_instance)
    px4.wait_for(f"Waiting for simulator to accept connection on TCP port {4560 + n}", 20)
    start = time.monotonic()
    px4.stop(term_timeout=1.0)
    assert time.monotonic() - start < 5
    assert px4.proc.returncode == -9  # SIGKILL: SIGTERM is not enough while rcS runs
    assert os.path.exists(f"/tmp/px4_lock-{n}") and not lock_held(f"/tmp/px4_lock-{n}")
    again = px4_factory(AIRSHIP, instance=free_instance(n, n))
    again.wait_for("Waiting for simulator", 20)
    assert "already running" not in again.log()
    assert again.client("param", "show", "-q", "SDLOG_MODE").strip() == "-1"


def test_px4_airship_passes_preflight_and_arms_by_command(flight):
    f = flight()
    px4, pilot, bridge, n = f.px4, f.pilot, f.bridge, f.px4.n
    # What the harness relies on: its boot parameters, the lock and socket under /tmp.
    assert px4.param("MAV_SYS_ID") == "1" and px4.param("SDLOG_MODE") == "-1"
    assert px4.param("COM_RC_IN_MODE") == "1"
    assert lock_held(f"/tmp/px4_lock-{n}") and os.path.exists(f"/tmp/px4-sock-{n}")
    # The plant rests until PX4 arms: lockstep goes on at the pace, no run has started.
    rate = pilot.clock_rate(2.0)
    assert abs(rate / SPEED - 1) < 0.05, rate
    assert "run 1 started" not in bridge.log()
    pilot.fly()  # centred sticks: PX4 needs a manual input to arm in manual mode
    wall, simulated = arm_when_ready(px4, pilot, timeout=60)
    check = px4.preflight()
    assert "Preflight Fail" not in check, check
    sensors = px4.client("sensors", "status")
    assert "STALE" not in sensors, sensors
    print(f"\nPX4 armed {wall:.1f} wall s after its start, at PX4 time {simulated:.1f} s; "
          f"PX4 clock / wall clock = {rate:.3f} (sim.speed {SPEED:g})")
    t0 = run_start_usec(bridge, 1)
    # The run starts at PX4's arming (its clock is the link's time_usec): before the pilot read
    # PX4's clock after seeing the armed heartbeat (1 Hz of PX4's clock), and not long before.
    assert 0 <= simulated - t0 * 1e-6 < 3.0, (t0, simulated)
    result, texts = pilot.disarm(force=True)
    assert result == 0, texts
    pilot.wait_armed(False, 10)
    bridge.wait_for("run 1 ended: disarmed", 10)


def hold_position(kp=KP, kv=KV):
    """z for MANUAL_CONTROL from PX4's own estimate: F = -(kp x + kv vx), z = 500 + F 500/F_MAX."""
    def z(pilot):
        if not pilot.positions:
            return MANUAL_CENTRE
        _, _, x, vx = pilot.positions[-1]
        force = -(kp * x + kv * vx)
        return MANUAL_CENTRE + max(-F_MAX, min(F_MAX, force)) * 500.0 / F_MAX
    return z


def test_pilot_holds_the_airship_through_the_gust_from_px4s_estimate(flight, fmu_path, tmp_path):
    f = flight()
    bridge, pilot = f.bridge, f.pilot
    pilot.fly(hold_position(), rate=50.0)  # 10 Hz of PX4's clock at 5x
    arm_when_ready(f.px4, pilot)
    t0_usec = run_start_usec(bridge, 1)
    # The run: DURATION simulated s at SPEED x, plus margin.
    bridge.wait_for("run 1 completed", DURATION / SPEED + 30)
    # The pace over the whole run (the bridge's own figure: simulated over wall seconds). The
    # pacer must never run ahead of sim.speed (5 % for the log's rounding and the run's ends);
    # behind it is the machine, not the bridge: PX4 SITL, the bridge and the pilot share two
    # cores in CI, where 4.75-5.0 was measured, so only a run that fell far behind (below 0.8 of
    # the speed, a stall) fails.
    line = bridge.wait_for("run 1: ", 5)
    pace = float(re.search(r"real-time factor ([0-9.]+)", line).group(1))
    assert 0.8 < pace / SPEED < 1.05, line
    assert not [text for _, _, text in pilot.texts if "RC" in text and "lost" in text.lower()], pilot.texts
    data = f.record(1)
    pilot.land()
    t, x, fa, theta = data["time"], data["airship.x"], data["force.FA"], data["cable.theta"]
    assert t[-1] >= DURATION - 0.1

    # The thrust is PX4's: its airship passes the throttle stick through to MAIN1/MAIN2 (u = z/1000,
    # thrust 2u - 1 each, 250 N each), so F_A = z - 500 N for the pilot's whole-number z; any other
    # source (the FMU's own law, a wrong channel map) would not give whole newtons.
    assert np.max(np.abs(fa - np.round(fa))) < 1e-3, np.max(np.abs(fa - np.round(fa)))
    gust = (t > GUST_T0 - 5) & (t < GUST_T0 + 15)
    assert np.max(np.abs(fa[gust])) > 20.0, np.max(np.abs(fa[gust]))
    assert len(np.unique(fa)) > 50
    law = -(KP * x + KV * data["airship.v"])
    late = t > 1.0
    assert np.corrcoef(fa[late], np.clip(law[late], -F_MAX, F_MAX))[0, 1] > 0.8
    # The position hold holds: the airship stays within a few m and comes back.
    assert np.max(np.abs(x)) < 5.0, np.max(np.abs(x))
    assert np.max(np.abs(x[t > DURATION - 10])) < 1.0
    # The swing decays (crane stabiliser on). Less than with the stand-in: the pilot's thrust,
    # from PX4's noisy estimate, keeps shaking the airship by tens of newtons.
    peak = np.max(np.abs(theta[gust]))
    assert np.max(np.abs(theta[t > DURATION - 10])) < 0.5 * peak

    # PX4's estimate vs the plant: PX4's clock is the bridge's time_usec, the run starts at t0_usec.
    est = np.array([(tb * 1e-3 - t0_usec * 1e-6, px) for _, tb, px, _ in pilot.positions])
    est = est[(est[:, 0] > 1.0) & (est[:, 0] < t[-1])]
    assert len(est) > 100, len(est)
    plant = np.interp(est[:, 0], t, x)
    err = np.abs(est[:, 1] - plant)
    assert np.percentile(err, 95) < 3 * GPS_SIGMA, (np.percentile(err, 95), np.max(err))

    # The same scenario with the stand-in autopilot flying the same law on ground truth at 250 Hz.
    standin = standin_run(fmu_path, tmp_path)
    ref_peak = np.max(np.abs(standin["cable.theta"]))
    peak_all = np.max(np.abs(theta))
    print(f"\nPX4 run at pace {pace:.3f} (sim.speed {SPEED:g}): peak |theta| {peak_all:.4f} rad (stand-in "
          f"{ref_peak:.4f} rad, ratio {peak_all / ref_peak:.2f}), peak |x_A| {np.max(np.abs(x)):.2f} m "
          f"(stand-in {np.max(np.abs(standin['airship.x'])):.2f} m), peak |F_A| {np.max(np.abs(fa)):.0f} N; "
          f"PX4's x estimate - x_A: median {np.median(err):.3f} m, p95 {np.percentile(err, 95):.3f} m, "
          f"max {np.max(err):.3f} m over {len(err)} samples")
    # The crane damps the swing the same way: the airship's small extra motion under PX4 (its law
    # at 10 Hz on an estimate, a few tenths of a second behind) changes the peak by a few tens of %.
    assert 0.7 < peak_all / ref_peak < 1.5, (peak_all, ref_peak)


def standin_run(fmu_path, tmp_path):
    """DURATION s of the scenario: crane-bridge with the stand-in autopilot (the paper's law on
    ground truth), as fast as it goes; the run's record."""
    cfg = tmp_path / "standin.toml"
    cfg.write_text(f"""
[sim]
duration = {DURATION}
startup_wait = 2.0
[autopilot]
listen = "127.0.0.1:0"
[gcs]
enabled = false
""")
    out = tmp_path / "standin"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--exit-when-done", "--output", str(out)])
    pilot = Autopilot(bridge, cfg, "--kp", str(KP), "--kv", str(KV))
    code, log = pilot.wait(120)
    assert code == 0, log
    code, log = bridge.wait(30)
    assert code == 0, log
    return read_run(out, 1)


def test_paced_px4_clock_disarm_ends_the_run_and_a_second_arming_starts_run_2(flight):
    f = flight()
    px4, pilot, bridge = f.px4, f.pilot, f.bridge
    pilot.fly()
    rate = pilot.clock_rate(3.0)
    assert abs(rate / SPEED - 1) < 0.05, rate

    arm_when_ready(px4, pilot)
    run_start_usec(bridge, 1)
    time.sleep(2.0)
    assert pilot.disarm(force=True)[0] == 0
    pilot.wait_armed(False, 10)
    bridge.wait_for("run 1 ended: disarmed", 10)
    assert len(f.record(1)) > 100
    # PX4 runs on (the bridge serves a resting plant on the same link).
    before = pilot.px4_time()
    time.sleep(1.0)
    after = pilot.px4_time()
    assert before is not None and after is not None and after > before + 0.5 * SPEED, (before, after)
    assert px4.alive()

    arm_when_ready(px4, pilot)
    run_start_usec(bridge, 2)
    time.sleep(1.0)
    assert pilot.disarm(force=True)[0] == 0
    bridge.wait_for("run 2 ended: disarmed", 10)
    assert len(f.record(2)) > 100
    assert px4.alive()
    assert px4.log().count("Simulator connected") == 1  # one link for both runs


def test_mavsdk_sees_px4_and_the_crane_and_switches_the_crane_while_armed(flight):
    from test_gcs import ground_station_port
    port = ground_station_port()
    if port != 14550:
        pytest.skip("UDP 14550 is in use: PX4's GCS link sends only there")
    pytest.importorskip("mavsdk")
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.winch import Winch, WinchError

    f = flight()
    px4, pilot, bridge = f.px4, f.pilot, f.bridge
    with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        assert m.add_any_connection(f"udpin://127.0.0.1:{port}") == ConnectionResult.SUCCESS
        end, system = time.monotonic() + 20, None
        while time.monotonic() < end:
            found = [s for s in m.get_systems() if s.get_system_id() == 1]
            if found and found[0].has_autopilot() and 169 in found[0].component_ids():
                system = found[0]
                break
            time.sleep(0.1)
        assert system is not None, [(s.get_system_id(), s.component_ids()) for s in m.get_systems()]
        assert 1 in system.component_ids()
        pilot.fly()
        arm_when_ready(px4, pilot)
        winch = Winch(system)
        # The crane's hoist: RELAXED is denied (a freewheeling drum drops the load), HOLD and a
        # small pay-out are its to do (docs/gcs.md, "The winch").
        with pytest.raises(WinchError):
            winch.relax(1)
        since = bridge.mark()
        winch.relative_length_control(1, 0.5, 0.25)
        bridge.wait_for("winch RelativeLength", 5, since=since)
        winch.hold(1)
        assert pilot.armed()
        assert pilot.disarm(force=True)[0] == 0


def test_px4_quadrotor_boots_arms_and_runs_in_lockstep(flight):
    f = flight(QUADROTOR)
    pilot, bridge = f.pilot, f.bridge
    pilot.fly()
    rate = pilot.clock_rate(2.0)
    assert abs(rate / SPEED - 1) < 0.05, rate
    arm_when_ready(f.px4, pilot)
    run_start_usec(bridge, 1)
    assert pilot.disarm(force=True)[0] == 0
    pilot.wait_armed(False, 10)
    bridge.wait_for("run 1 ended: disarmed", 10)
