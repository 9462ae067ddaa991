"""The crane's hoist as the MAVLink winch (docs/gcs.md, "The winch"), driven by a pymavlink ground
station with MAV_CMD_DO_WINCH during a lockstep run of the bridge (stand-in autopilot, packaged
FMU): WINCH_STATUS follows the hanging length l(t), which the run's record shows on the drive's
time-optimal profile with its analytic switching times; HOLD stops at the drive's acceleration;
clipped rates are accepted with a STATUSTEXT; what the crane cannot do is denied with its reason;
the heartbeat's custom_mode is the drive's mode. MAVSDK's Winch plugin: test_gcs.py.
"""

import os

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
os.environ["MAVLINK_DIALECT"] = "common"
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from bridge_process import Autopilot, Bridge  # noqa: E402
from test_gcs import CRANE, DO_WINCH, F32, STEP, Record, Station, assert_as_recorded, config  # noqa: E402

# The FMU's hoist defaults: l0 = cable.length, s0 = cable.stored, hoist.lMin, vMax, aMax.
L0, S0, L_MIN, V_MAX, A_MAX = 15.0, 10.0, 2.0, 0.5, 0.25
L_MAX = L0 + S0
# WINCH_ACTIONS
RELAXED, RELATIVE, RATE, LOCK, DELIVER, HOLD, RETRACT, LOAD_LINE, ABANDON_LINE, LOAD_PAYLOAD = range(10)
# MAV_WINCH_STATUS_FLAG (common.xml; pymavlink's copy lacks the newer ones).
FLAG = {name: 1 << i for i, name in enumerate((
    "HEALTHY", "FULLY_RETRACTED", "MOVING", "CLUTCH_ENGAGED", "LOCKED", "DROPPING", "ARRESTING",
    "GROUND_SENSE", "RETRACTING", "REDELIVER", "ABANDON_LINE", "LOCKING", "LOAD_LINE", "LOAD_PAYLOAD"))}
NEVER = sum(FLAG[n] for n in ("DROPPING", "GROUND_SENSE", "REDELIVER", "ABANDON_LINE", "LOCKING",
                              "LOAD_LINE", "LOAD_PAYLOAD"))
EXACT = 1e-9  # the drive's profile in the record against its closed form, m and m/s


def profile(t, t_c, l_c, delta, v):
    """The time-optimal profile from rest at (t_c, l_c) over `delta` (> 0) cruising at v with the
    drive's acceleration (delta >= v^2 / a: a cruise phase): l, l-dot at times t."""
    ramp = v / A_MAX
    cruise = delta / v - ramp
    tau = np.asarray(t) - t_c
    t1, t2, t3 = ramp, ramp + cruise, 2 * ramp + cruise
    l = np.select(
        [tau < 0, tau < t1, tau < t2, tau < t3],
        [0 * tau, 0.5 * A_MAX * tau**2, 0.5 * v * ramp + v * (tau - t1),
         delta - 0.5 * A_MAX * (t3 - tau) ** 2], delta)
    ldot = np.select([tau < 0, tau < t1, tau < t2, tau < t3],
                     [0 * tau, A_MAX * tau, v + 0 * tau, A_MAX * (t3 - tau)], 0 * tau)
    return l_c + l, ldot, t3


def took_effect(record, column, after, where):
    """The communication point at which a command took effect: the step before the first row
    after `after` that satisfies `where` (the row at t is sampled before what is set at t acts)."""
    t = record.d["time"]
    k = np.flatnonzero((t > after) & where(record.d[column]))[0]
    return t[k - 1]


@pytest.fixture
def loop(fmu_path, tmp_path):
    station = Station()
    cfg = config(tmp_path, station.port)
    stats, out = tmp_path / "stats.json", tmp_path / "out"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--stats", str(stats), "--output", str(out)])
    pilot = Autopilot(bridge, cfg, "--speed", "10")
    yield station, bridge, out
    pilot.proc.kill()
    bridge.stop()


def winch(station, action, length=0.0, rate=0.0, instance=1):
    """DO_WINCH; its one ACK's result (the crane's STATUSTEXTs came before it)."""
    station.command(DO_WINCH, instance, action, length, rate)
    acks = station.acks(DO_WINCH)
    assert len(acks) == 1, acks
    return acks[0].result


def status_until(station, done, timeout=60):
    return station.until("WINCH_STATUS", done, timeout)[-1]


def test_do_winch_drives_the_hoist_and_winch_status_follows_it(loop):
    station, bridge, out = loop
    hb = station.recv("HEARTBEAT")
    assert hb is not None, bridge.log()
    assert hb.custom_mode == HOLD and hb.system_status == mavlink2.MAV_STATE_ACTIVE
    first = station.recv("WINCH_STATUS", 10)
    assert (first.line_length, first.speed) == (L0, 0.0), first
    assert first.status & FLAG["CLUTCH_ENGAGED"] and not first.status & FLAG["MOVING"]

    # What the crane cannot do: DENIED, exactly one ACK each, and a STATUSTEXT says why.
    denied = [((RELAXED,), "Winch RELAXED denied: freewheeling drops the load"),
              ((LOAD_LINE,), "Winch LOAD_LINE denied: line fixed to its load"),
              ((ABANDON_LINE,), "Winch ABANDON_LINE denied: line fixed to its load"),
              ((LOAD_PAYLOAD,), "Winch LOAD_PAYLOAD denied: line fixed to its load"),
              ((LOCK,), "Winch LOCK denied: l = 15 m, not at rest at 2 m"),
              ((RELATIVE, float("nan"), 0.1), "Winch length NaN denied: not a number"),
              ((RATE, 0.0, float("inf")), "Winch rate inf denied: not a number"),
              ((12,), "Winch action 12 denied: no WINCH_ACTIONS"),
              ((2.5,), "Winch action 2.5 denied: no WINCH_ACTIONS")]
    for params, why in denied:
        assert winch(station, *params) == mavlink2.MAV_RESULT_DENIED, params
        assert station.text(why, 0.5) is not None, (why, [m.text for m in station.received("STATUSTEXT")])
    station.command(DO_WINCH, 3, HOLD)
    assert [a.result for a in station.acks(DO_WINCH)] == [mavlink2.MAV_RESULT_DENIED]
    assert station.text("Winch instance 3 denied: one winch, 0 or 1", 0.5) is not None
    # Every parameter NaN: denied, the bridge goes on.
    station.command(DO_WINCH, *[float("nan")] * 7)
    assert [a.result for a in station.acks(DO_WINCH)] == [mavlink2.MAV_RESULT_DENIED]
    assert station.text("Winch instance NaN denied", 0.5) is not None

    # RELATIVE_LENGTH_CONTROL: pay out 2 m at 0.25 m/s; the heartbeat shows the mode at once.
    assert winch(station, RELATIVE, 2.0, 0.25) == mavlink2.MAV_RESULT_ACCEPTED
    assert station.recv("HEARTBEAT", 2).custom_mode == RELATIVE
    moving = status_until(station, lambda m: m.status & FLAG["MOVING"])
    assert moving.speed > 0  # paying out: positive, MAVLink's "released"
    at = status_until(station, lambda m: m.line_length == L0 + 2.0 and m.speed == 0.0)
    t_arrived = at.time_usec * 1e-6
    assert station.recv("HEARTBEAT", 3, lambda h: h.custom_mode == HOLD) is not None

    # RATE_CONTROL beyond the drive's speed: clipped, ACCEPTED, and said so; then HOLD.
    assert winch(station, RATE, 0.0, 2.0) == mavlink2.MAV_RESULT_ACCEPTED
    assert station.text("Winch rate clipped to 0.5 m/s (asked 2 m/s)", 0.5) is not None
    assert station.recv("HEARTBEAT", 2).custom_mode == RATE
    cruising = status_until(station, lambda m: m.speed == V_MAX)
    assert winch(station, HOLD) == mavlink2.MAV_RESULT_ACCEPTED
    held = status_until(station, lambda m: m.time_usec > cruising.time_usec and m.speed == 0.0)
    assert held.status & FLAG["MOVING"] == 0

    # RETRACT to the shortest length; at it, RETRACT again is fine, winding further is denied,
    # and LOCK is accepted.
    assert winch(station, RETRACT) == mavlink2.MAV_RESULT_ACCEPTED
    assert station.recv("HEARTBEAT", 2).custom_mode == RETRACT
    retracted = status_until(station, lambda m: m.status & FLAG["FULLY_RETRACTED"] and m.speed == 0.0, 120)
    assert retracted.line_length == L_MIN
    assert station.recv("HEARTBEAT", 3, lambda h: h.custom_mode == HOLD) is not None
    assert winch(station, RETRACT) == mavlink2.MAV_RESULT_ACCEPTED
    assert winch(station, RATE, 0.0, -0.1) == mavlink2.MAV_RESULT_DENIED
    assert station.text("Winch denied: already at the shortest 2 m", 0.5) is not None
    assert winch(station, LOCK) == mavlink2.MAV_RESULT_ACCEPTED
    assert station.recv("HEARTBEAT", 2).custom_mode == LOCK
    locked = status_until(station, lambda m: m.status & FLAG["LOCKED"])
    assert locked.status & FLAG["FULLY_RETRACTED"] and locked.line_length == L_MIN

    code, log = bridge.stop()
    assert code == 0, log
    record = Record(out)
    ws = station.received("WINCH_STATUS")
    # Every WINCH_STATUS is the record's drive at its time: line_length = cable.l, speed =
    # cable.lDot (float32), the tension in kg; flags as the drive's state.
    t, _ = assert_as_recorded(ws, "line_length", "cablel", record)
    assert_as_recorded(ws, "speed", "cablelDot", record)
    flags = np.array([m.status for m in ws])
    ldot, lddot = record.at("cablelDot", t), record.at("cablelDdot", t)
    l = record.at("cablel", t)
    assert np.array_equal((flags & FLAG["MOVING"]) != 0, (ldot != 0) | (lddot != 0))
    assert np.array_equal((flags & FLAG["FULLY_RETRACTED"]) != 0, l <= L_MIN + 1e-9)
    assert np.array_equal((flags & FLAG["ARRESTING"]) != 0, (ldot > 0) & (lddot < 0))
    assert np.all(flags & FLAG["CLUTCH_ENGAGED"]) and not np.any(flags & NEVER)
    assert np.any(flags & FLAG["RETRACTING"]) and np.all((flags & FLAG["RETRACTING"] == 0) | (ldot < 0))
    speeds = np.array([m.speed for m in ws])
    assert np.max(np.abs(speeds)) <= V_MAX * (1 + F32)

    # The record: +2 m at 0.25 m/s on the closed-form profile, the analytic switching times
    # (1 s ramp, 7 s cruise, 1 s ramp: arrival 9 s after the command took effect).
    d = record.d
    t_c = took_effect(record, "cablelDot", 0.0, lambda v: v > 0)
    rows = (d["time"] >= t_c) & (d["time"] < t_c + 12.0)
    want_l, want_ldot, duration = profile(d["time"][rows], t_c, L0, 2.0, 0.25)
    assert duration == 9.0
    assert np.max(np.abs(d["cablel"][rows] - want_l)) < EXACT
    assert np.max(np.abs(d["cablelDot"][rows] - want_ldot)) < EXACT
    assert np.max(d["cablelDot"][rows]) == pytest.approx(0.25, abs=EXACT)
    # WINCH_STATUS's peak speed over the move is the cruise speed, its arrival not before 9 s.
    during = (t > t_c) & (t <= t_c + 9.0)
    assert np.max(speeds[during]) == pytest.approx(0.25, rel=F32)
    assert t_arrived >= t_c + 9.0 - 1e-9
    # HOLD: from the cruise at 0.5 m/s the drive brakes at 0.25 m/s^2: at rest 2 s later,
    # 0.5 m further on.
    t_h = took_effect(record, "cablelDdot", cruising.time_usec * 1e-6 - STEP, lambda a: a < 0)
    l_h = record.at("cablel", t_h)
    assert record.at("cablelDot", t_h) == pytest.approx(V_MAX, abs=EXACT)
    stop = record.at("cablel", np.round((t_h + 2.0) / STEP) * STEP)
    assert stop == pytest.approx(l_h + V_MAX**2 / (2 * A_MAX), abs=EXACT)
    # At the sample nearest the switch l̇ is 0 to the profile's rounding (the switch instant is
    # t_h + 2 computed in floating point, and may fall an ulp after the sample); one step later
    # the drive holds, and the hold is exactly 0.
    t_stop = np.round((t_h + 2.0) / STEP) * STEP
    assert record.at("cablelDot", t_stop) == pytest.approx(0.0, abs=EXACT)
    assert record.at("cablelDot", t_stop + STEP) == 0.0
    assert held.line_length == pytest.approx(stop, rel=F32)
    # RETRACT: at the drive's speed down to lMin, and held there.
    assert np.min(d["cablelDot"]) == pytest.approx(-V_MAX, abs=EXACT)
    assert d["cablel"][-1] == L_MIN
