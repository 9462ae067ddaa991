"""The crane as a MAVLink component for ground stations (crane-bridge's gcs side), driven by real
clients over loopback while the full loop of the bridge runs (stand-in autopilot in lockstep, the
packaged FMU): a pymavlink ground station, MAVProxy through its standard input (with its default
MAVFTP parameter download, NAK'd), MAVSDK-Python's Winch plugin, MAVLink 2 signing, and a flood of
malformed datagrams.

Telemetry is checked against the run's own record (`--output`: the FMU's outputs at every step)
at the simulated time each message carries, and the record against the reference data; waits are
for events (an answer, a marker command's ACK, a value in telemetry), not for wall-clock time.
"""

import json
import os
import pathlib
import re
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"  # before importing mavutil: MAVLink 2 framing
os.environ["MAVLINK_DIALECT"] = "common"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

import flood  # noqa: E402
from bridge_process import Autopilot, Bridge  # noqa: E402
from conftest import reference  # noqa: E402
from test_crane_outputs import CRANE_WEIGHT, cdpm_reference  # noqa: E402

CRANE = 169
DO_WINCH = 42600
UNKNOWN_COMMAND = 31999
MARKER = 31998  # an unknown command too: its ACK closes a window of answers
G0 = 9.80665
STEP = 0.004    # sim.step
# The FMU's defaults: load 40 kg, cable 15 m of 1.5 kg/m. At rest the winch holds both.
STATIC_TENSION_KG = 40.0 + 1.5 * 15.0
GAINS = ["CTRL_KP_THETA", "CTRL_KV_THETA", "CTRL_KP_DELTA", "CTRL_KV_DELTA", "CTRL_KP_XC", "CTRL_KV_XC"]
F32 = 2.0 ** -24  # float32 rounding, relative


# The gust's peak, s: out of reach, so the load hangs at rest until a test moves the gust (by
# PARAM_SET GUST_T0) to a simulated time of its choosing.
GUST_T0 = 10000.0


def config(tmp_path, gcs_port=None, duration=2000.0, extra="", parameters=""):
    """gcs_port: where the endpoint sends (None: nowhere fixed; it answers its peers)."""
    path = tmp_path / "bridge.toml"
    send_to = f'["127.0.0.1:{gcs_port}"]' if gcs_port is not None else "[]"
    path.write_text(f"""
[sim]
duration = {duration}
startup_wait = 2.0
[autopilot]
listen = "127.0.0.1:0"
[fmu.parameters]
"ctrl.airshipInternal" = false
"gust.t0" = {GUST_T0}
{parameters}
[[gcs.endpoints]]
listen = "127.0.0.1:0"
send_to = {send_to}
[gcs.rates]
position = 10.0
{extra}
""")
    return path


def source(m):
    """The sending component; for a message the dialect does not know, from its raw header
    (pymavlink leaves the header empty then)."""
    if m.get_type().startswith("UNKNOWN_"):
        return m.get_msgbuf()[6]
    return m.get_srcComponent()


class Station:
    """A pymavlink ground station listening where the bridge sends (udpin: it sends to every
    address it has heard from)."""

    def __init__(self, port=0, system=255, component=190):
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=system,
                                            source_component=component)
        self.port = self.m.port.getsockname()[1]
        self.seen = []

    def messages(self, types, seconds, crane_only=True):
        """The crane's messages (with `crane_only` false: all the bridge's) of these types
        (None: all) as they come, for at most `seconds`; every message from the crane is kept
        in `seen`."""
        types = [types] if isinstance(types, str) else types
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            m = self.m.recv_match(blocking=True, timeout=0.1)
            if m is None or m.get_type() == "BAD_DATA":
                continue
            if source(m) != CRANE:
                if not crane_only and (types is None or m.get_type() in types):
                    yield m
                continue
            self.seen.append(m)
            if types is None or m.get_type() in types:
                yield m

    def recv(self, types=None, timeout=5.0, where=lambda m: True):
        """The next message of these types from the crane that satisfies `where`."""
        return next((m for m in self.messages(types, timeout) if where(m)), None)

    def until(self, types, done, timeout=60.0):
        """Every message of these types up to and with the first for which `done` holds; fails
        if that does not come within `timeout` (a bound for a stalled bridge, not a wait)."""
        out = []
        for m in self.messages(types, timeout):
            out.append(m)
            if done(m):
                return out
        pytest.fail(f"no {types} satisfying the condition within {timeout} s; last: {out[-3:]}")

    def text(self, part, timeout=3.0):
        """A STATUSTEXT containing `part`, already received or within `timeout`."""
        for m in self.received("STATUSTEXT"):
            if part in m.text:
                return m
        return self.recv("STATUSTEXT", timeout, lambda m: part in m.text)

    def received(self, kind):
        return [m for m in self.seen if m.get_type() == kind]

    def param(self, name, timeout=3.0):
        return self.recv("PARAM_VALUE", timeout, lambda p: p.param_id == name)

    def set(self, name, value):
        self.m.mav.param_set_send(1, CRANE, name.encode(), value, mavlink2.MAV_PARAM_TYPE_REAL32)
        return self.param(name)

    def command(self, cmd, *params, target=(1, CRANE)):
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(target[0], target[1], cmd, 0, *p)

    def acks_before_marker(self):
        """(component, command, result) of every COMMAND_ACK up to a marker command's ACK: the
        crane answers in order on one thread, so the answers to what was sent before are all in."""
        self.command(MARKER)
        acks = []
        for m in self.messages(None, 10, crane_only=False):
            if m.get_type() != "COMMAND_ACK":
                continue
            if m.command == MARKER:
                assert m.result == mavlink2.MAV_RESULT_UNSUPPORTED, m
                return acks
            acks.append((m.get_srcComponent(), m.command, m.result, m))
        pytest.fail(f"no ACK of the marker command; before it: {acks}")

    def acks(self, cmd):
        """The ACKs of `cmd` up to the marker's."""
        return [a[3] for a in self.acks_before_marker() if a[1] == cmd]


class Record:
    """The run's record (`--output`): every output of the FMU at every step."""

    def __init__(self, out_dir):
        self.d = np.genfromtxt(out_dir / "run_1.csv", delimiter=",", names=True)
        assert np.allclose(np.diff(self.d["time"]), STEP, rtol=0, atol=1e-9)

    def at(self, column, t):
        """`column` at simulated time(s) t, which must be step times."""
        k = np.rint(np.asarray(t) / STEP).astype(int)
        assert np.allclose(k * STEP, t, rtol=0, atol=1e-6), "not a step time"
        return self.d[column][k]


def assert_as_recorded(messages, field, column, record, name=None):
    """Each message's value equals the record's at the message's time, to float32 rounding."""
    msgs = [m for m in messages if name is None or m.name == name]
    assert msgs, (field, name)
    stamp = ("time_boot_ms", 1e-3) if hasattr(msgs[0], "time_boot_ms") else ("time_usec", 1e-6)
    t = np.array([getattr(m, stamp[0]) for m in msgs]) * stamp[1]
    got = np.array([getattr(m, field) for m in msgs])
    want = record.at(column, t)
    bad = np.abs(got - want) > F32 * np.abs(want) + 1e-38
    assert not bad.any(), [(t[i], got[i], want[i]) for i in np.flatnonzero(bad)[:5]]
    return t, got


@pytest.fixture
def loop(fmu_path, tmp_path):
    """Bridge (recording the run) + stand-in autopilot at 10x real time + a ground station;
    yields (station, bridge, stats path, output folder)."""
    station = Station()
    cfg = config(tmp_path, station.port)
    stats, out = tmp_path / "stats.json", tmp_path / "out"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--stats", str(stats), "--output", str(out)])
    pilot = Autopilot(bridge, cfg, "--speed", "10")
    yield station, bridge, stats, out
    pilot.proc.kill()
    bridge.stop()


def test_pymavlink_station_sees_fetches_tunes_and_commands_the_crane(loop):
    station, bridge, stats, out = loop
    hb = station.recv("HEARTBEAT")
    assert hb is not None, bridge.log()
    assert (hb.type, hb.autopilot, hb.get_srcSystem()) == (mavlink2.MAV_TYPE_WINCH, mavlink2.MAV_AUTOPILOT_INVALID, 1)
    assert hb.system_status == mavlink2.MAV_STATE_ACTIVE  # stabiliser on
    assert hb.custom_mode == 5  # the hoist holds (WINCH_HOLD)
    assert "NOT signed" in bridge.log()

    # The complete list: consistent count, every index once, all REAL32, names <= 16 characters.
    station.m.mav.param_request_list_send(1, CRANE)
    first = station.recv("PARAM_VALUE")
    count = first.param_count
    values = [first] + [station.recv("PARAM_VALUE") for _ in range(count - 1)]
    assert sorted(p.param_index for p in values) == list(range(count)), [p.param_index for p in values]
    assert {p.param_count for p in values} == {count}
    assert all(p.param_type == mavlink2.MAV_PARAM_TYPE_REAL32 and len(p.param_id) <= 16 for p in values)
    table = {p.param_id: p for p in values}
    assert len(table) == count
    assert table["CTRL_KP_THETA"].param_value == 200.0 and table["GUST_T0"].param_value == GUST_T0

    # By name and by index.
    station.m.mav.param_request_read_send(1, CRANE, b"GUST_FREQ", -1)
    assert station.param("GUST_FREQ").param_value == np.float32(0.05)
    index = table["THR_STALE_S"].param_index
    station.m.mav.param_request_read_send(1, CRANE, b"", index)
    assert station.recv("PARAM_VALUE", 3, lambda p: p.param_index == index).param_id == "THR_STALE_S"

    # Out of range and non-finite: refused, the old value echoed, a STATUSTEXT says why.
    for bad in (1e6, -1.0, float("nan")):
        echo = station.set("CTRL_KP_THETA", bad)
        assert echo.param_value == 200.0, bad
    assert station.text("Refused CTRL_KP_THETA: 1000000 not in [0, 2000]") is not None
    assert station.text("Refused CTRL_KP_THETA: -1 not in [0, 2000]") is not None
    assert station.text("finite") is not None

    # WINCH_STATUS: the hoisting cable, tension in kg. Without the gust the load hangs at rest,
    # and the winch holds load plus cable.
    ws = station.recv("WINCH_STATUS", 5)
    assert ws is not None
    assert abs(ws.tension - STATIC_TENSION_KG) < 1e-3 * STATIC_TENSION_KG, ws
    assert ws.line_length == 15.0 and ws.status & mavlink2.MAV_WINCH_STATUS_HEALTHY
    pos = station.recv("GLOBAL_POSITION_INT")
    assert abs(pos.lat - 473977420) < 1000 and abs(pos.lon - 85455940) < 1000
    arrays = [station.recv("DEBUG_FLOAT_ARRAY", 5, lambda a, i=i: a.array_id == i) for i in (1, 2, 3)]
    assert all(a is not None for a in arrays)
    tensions = np.array(arrays[2].data[:8])
    # At rest the eight cables carry the crane's weight (W from the reference, docs/crane-equations.md §8): to
    # 0.05 N, the rest motion (8e-4 N, measured) and float32 tensions (3e-5 N each) far inside.
    w_home = cdpm_reference("home", "W", (6, 8))
    assert np.max(np.abs(w_home @ tensions - [0, 0, CRANE_WEIGHT, 0, 0, 0])) < 0.05, w_home @ tensions

    # Commands: exactly one ACK each (all answers before the marker's), also for an id the
    # dialect does not know.
    # (The hoist's actions are test_winch.py's: here only ones that leave it at rest.)
    cases = [((DO_WINCH, 1, 0), mavlink2.MAV_RESULT_DENIED),   # RELAXED: would drop the load
             ((DO_WINCH, 1, 5), mavlink2.MAV_RESULT_ACCEPTED),   # HOLD
             ((DO_WINCH, 1, 2, 0, 0), mavlink2.MAV_RESULT_ACCEPTED),  # RATE_CONTROL at 0 m/s
             ((DO_WINCH, 1, 2, 0, float("nan")), mavlink2.MAV_RESULT_DENIED),  # a NaN rate
             ((DO_WINCH, 1, 7), mavlink2.MAV_RESULT_DENIED),  # LOAD_LINE
             ((UNKNOWN_COMMAND, 1), mavlink2.MAV_RESULT_UNSUPPORTED),
             ((mavlink2.MAV_CMD_REQUEST_MESSAGE, 148), mavlink2.MAV_RESULT_ACCEPTED),
             ((mavlink2.MAV_CMD_REQUEST_MESSAGE, 300), mavlink2.MAV_RESULT_ACCEPTED),
             ((mavlink2.MAV_CMD_REQUEST_MESSAGE, 9005), mavlink2.MAV_RESULT_ACCEPTED),
             ((mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 9005, 20000), mavlink2.MAV_RESULT_ACCEPTED),
             ((mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 9005, 1e30), mavlink2.MAV_RESULT_DENIED)]
    for (cmd, *params), want in cases:
        station.command(cmd, *params)
        acks = station.acks_before_marker()
        assert [(a[0], a[1], a[2]) for a in acks] == [(CRANE, cmd, want)], (cmd, params, acks)
        assert (acks[0][3].target_system, acks[0][3].target_component) == (255, 190)
    # The messages asked for followed their ACKs (they were sent before the marker's ACK).
    version = station.received("AUTOPILOT_VERSION")
    assert len(version) == 1 and version[0].capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    # PROTOCOL_VERSION (300) is no longer in pymavlink's common dialect: it arrives undecoded,
    # a MAVLink 2 frame whose payload starts with version 200.
    protocol = station.received("UNKNOWN_300")
    assert len(protocol) == 1 and protocol[0].get_msgbuf()[10:12] == struct.pack("<H", 200)
    # 50 Hz WINCH_STATUS from now on, against the crane's own 10 Hz NAMED_VALUE_FLOAT (its
    # default rate) as the clock: both streams are due on fixed grids of their intervals, so
    # between 21 successive THETA values (2 s) come 100 WINCH_STATUS, +-1 where the grids meet;
    # a stall of the thread longer than one 20 ms interval skips a slot (never a burst), and at
    # most 3 such stalls are allowed for.
    station.until("NAMED_VALUE_FLOAT", lambda m: m.name == "THETA", timeout=5)
    thetas = winch = 0
    for m in station.messages(["NAMED_VALUE_FLOAT", "WINCH_STATUS"], 10):
        if m.get_type() == "WINCH_STATUS":
            winch += 1
        elif m.name == "THETA":
            thetas += 1
            if thetas == 20:
                break
    assert thetas == 20 and 96 <= winch <= 101, (thetas, winch)
    # COMMAND_INT is answered the same way; a command for another component is not the crane's.
    station.m.mav.command_int_send(1, CRANE, 0, DO_WINCH, 0, 0, 1, 5, 0, 0, 0, 0, 0)  # HOLD
    assert [a.result for a in station.acks(DO_WINCH)] == [mavlink2.MAV_RESULT_ACCEPTED]
    station.command(DO_WINCH, 1, 0, target=(1, 170))
    station.command(DO_WINCH, 1, 0, target=(2, CRANE))
    assert station.acks_before_marker() == []
    # The stabiliser is a parameter: off and on again (the heartbeat's state follows).
    assert station.set("CTRL_CRANE_ON", 0.0).param_value == 0.0
    assert station.recv("HEARTBEAT", 2).system_status == mavlink2.MAV_STATE_STANDBY
    assert station.text("Crane STANDBY: stabiliser off") is not None
    assert station.set("CTRL_CRANE_ON", 0.5).param_value == 0.0  # 0 or 1 only
    assert station.set("CTRL_CRANE_ON", 1.0).param_value == 1.0
    # The drive holds (RATE_CONTROL at 0, then HOLD by COMMAND_INT), the stabiliser is on.
    hb = station.recv("HEARTBEAT", 2, lambda h: h.system_status == mavlink2.MAV_STATE_ACTIVE)
    assert hb.system_status == mavlink2.MAV_STATE_ACTIVE and hb.custom_mode == 5, station.received("STATUSTEXT")

    code, log = bridge.stop()
    assert code == 0, log
    s = json.loads(stats.read_text())["gcs"][0]
    assert s["messages_in"]["PARAM_SET"] == 6 and s["not_for_us"] == 2, s
    # Each case and its marker, two for others and the markers after COMMAND_INT and after them.
    assert s["messages_in"]["COMMAND_LONG"] == 2 * len(cases) + 4 and s["messages_in"]["COMMAND_INT"] == 1, s
    assert s["refused"] == {"unsigned": 0, "bad_signature": 0, "replayed": 0}
    assert any(m.text == "Crane bridge stopped" for m in station.messages("STATUSTEXT", 0.5))
    # Every WINCH_STATUS showed the record's hoisting-cable tension (N over g0, in kg) at its time.
    record = Record(out)
    ws = station.received("WINCH_STATUS")
    t = np.array([m.time_usec for m in ws]) * 1e-6
    got = np.array([m.tension for m in ws])
    want = record.at("cabletension", t) / G0
    assert np.all(np.abs(got - want) <= F32 * want), np.max(np.abs(got - want) / want)
    assert all(m.status & mavlink2.MAV_WINCH_STATUS_HEALTHY for m in ws)
    assert np.all(record.at("cdpmstatus", t) == 0)


def sim_time(m):
    return m.time_boot_ms * 1e-3 if hasattr(m, "time_boot_ms") else m.time_usec * 1e-6


def test_telemetry_follows_the_gust_and_the_stabiliser_and_a_cuboid_left_alone_goes_critical(loop):
    station, bridge, stats, out = loop
    # The gust, brought by PARAM_SET to 30 s (simulated) from now: the run from now on is the
    # reference scenario (default_reduced.csv: the same model and law, the gust centred at 20 s)
    # shifted by t0 - 20 s.
    now = sim_time(station.recv("NAMED_VALUE_FLOAT"))
    t0 = float(np.float32(now + 30.0))
    assert station.set("GUST_T0", t0).param_value == np.float32(t0)
    named = station.until("NAMED_VALUE_FLOAT", lambda m: sim_time(m) >= t0 + 15.0)
    # Then the cuboid's set point steps to -1 m; 1.5 s (simulated) into the step response,
    # while the cuboid moves at 0.2 to 0.5 m/s, every gain goes to zero, the cuboid's first, and
    # the stabiliser off: nothing holds it any more, it drifts out of the crane's feasible
    # workspace (x_C < -7.3 m).
    assert station.set("CTRL_XC_SP", -1.0).param_value == -1.0
    t_sp = sim_time(station.recv("NAMED_VALUE_FLOAT"))
    named += station.until("NAMED_VALUE_FLOAT", lambda m: sim_time(m) >= t_sp + 1.5)
    for name in reversed(GAINS):
        assert station.set(name, 0.0).param_value == 0.0, name
    # Zero gains still leave the stroke guard, which would stop the cuboid at ctrl.xcMax
    # (docs/control.md §3): with the stabiliser off nothing holds it.
    assert station.set("CTRL_CRANE_ON", 0.0).param_value == 0.0
    # The event: the first CRANE_FC of exactly 0; from then on there is no crane force.
    named += station.until("NAMED_VALUE_FLOAT", lambda m: m.name == "CRANE_FC" and m.value == 0.0)
    t_zero = sim_time(named[-1])
    hb = station.until("HEARTBEAT", lambda h: h.system_status == mavlink2.MAV_STATE_CRITICAL)[-1]
    assert hb is not None
    assert station.text("Crane CRITICAL: no feasible cable tensions (1)") is not None, \
        [m.text for m in station.received("STATUSTEXT")]
    named += station.until("NAMED_VALUE_FLOAT", lambda m: sim_time(m) >= t_zero + 10.0)
    code, log = bridge.stop()
    assert code == 0, log
    record = Record(out)
    named = station.received("NAMED_VALUE_FLOAT")

    # Every value the station saw is the run's, at the time it carries (float32 rounding).
    for name, column in (("CRANE_FC", "forceFC"), ("THETA", "cabletheta"), ("CUBOID_X", "cuboidx"),
                         ("DELTA", "cabledelta"), ("CABLE_TIP", "cabletip"), ("PHI", "cablephi"),
                         ("CUBOID_Y", "cuboidy")):
        assert_as_recorded(named, "value", column, record, name)
    # WINCH_STATUS is HEALTHY exactly where the record's distribution is feasible (status 0, 2).
    ws = station.received("WINCH_STATUS")
    t_ws = np.array([m.time_usec for m in ws]) * 1e-6
    healthy = np.array([bool(m.status & mavlink2.MAV_WINCH_STATUS_HEALTHY) for m in ws])
    feasible = np.isin(record.at("cdpmstatus", t_ws), [0, 2])
    assert np.array_equal(healthy, feasible) and healthy.any() and not healthy.all()

    # The stabiliser's force and the swing follow the reference's, shifted to t0, within 2 % of
    # the reference's peaks (28.6 N, 0.041 rad) over the gust: the stand-in flies the airship's
    # law on noisy sensors, one step late, which moves them by 0.7 % (measured).
    ref = reference("default_reduced.csv")
    shift = t0 - 20.0
    rows = ref["time"] <= t0 + 15.0 - shift
    for ours, theirs in (("forceFC", "F_C"), ("cabletheta", "theta")):
        peak = np.max(np.abs(ref[theirs]))
        k = np.rint((ref["time"][rows] + shift) / STEP).astype(int)
        err = np.max(np.abs(record.d[ours][k] - ref[theirs][rows]))
        assert err <= 0.02 * peak, (ours, err, peak)
    # After the gains went to zero the crane pushes no more, and the load swings on: over the
    # next 10 s (1.3 pendulum periods) at least half as wide as in the period before (nothing but
    # the cuboid, free on its rail, takes energy from the swing; measured: as wide, 0.03 rad).
    fc_after = [m.value for m in named if m.name == "CRANE_FC" and sim_time(m) >= t_zero]
    assert len(fc_after) > 5 and all(v == 0.0 for v in fc_after), fc_after
    t = record.d["time"]
    assert np.all(record.d["forceFC"][t >= t_zero] == 0.0)
    before = np.max(np.abs(record.d["cabletheta"][(t >= t_zero - 7.8) & (t < t_zero)]))
    after = np.max(np.abs(record.d["cabletheta"][(t >= t_zero) & (t < t_zero + 10.0)]))
    assert after >= 0.5 * before > 0, (before, after)
    # ... and the cuboid drifted out of the workspace: the first infeasible step is where x_C
    # had gone past -7 m, and a critical heartbeat followed.
    status = record.d["cdpmstatus"]
    first = np.flatnonzero(~np.isin(status, [0, 2]))[0]
    assert t[first] > t_zero and record.d["cuboidx"][first] < -7.0, (t[first], record.d["cuboidx"][first])

    s = json.loads(stats.read_text())["gcs"][0]
    assert s["messages_in"]["PARAM_SET"] == 3 + len(GAINS)   # GUST_T0, CTRL_XC_SP, CTRL_CRANE_ON


def test_an_enumeration_parameter_from_the_station_switches_the_tension_distribution(loop):
    """CDPM_METHOD sets the FMU's Enumeration `cdpm.method` between steps. At rest at the home
    pose the eight tensions carry w0 = (0, 0, m g, 0, 0, 0) with the reference's W (docs/crane-equations.md §8):
    minimum norm (3) is W+ w0, the closed form (1) t_m + W+ (w0 - W t_m) with t_m the mid-range
    tension (docs/crane-equations.md §5.1); the default barycentric (4) differs from both by 19 N and more. The
    bound, 0.01 N, is ten times the tensions' motion at rest (1.2e-3 N: the stand-in's thrust on
    noisy sensors) and the float32 telemetry (6e-5 N at 500 N)."""
    station, bridge, stats, out = loop
    w_home = cdpm_reference("home", "W", (6, 8))
    w0 = np.array([0.0, 0.0, CRANE_WEIGHT, 0.0, 0.0, 0.0])
    pinv = np.linalg.pinv(w_home)
    t_min, t_max = 10.0, 5000.0  # cdpm.tMin, cdpm.tMax: the FMU's defaults (docs/crane-equations.md §6)
    t_m = np.full(8, (t_min + t_max) / 2)
    expected = {3: pinv @ w0, 1: t_m + pinv @ (w0 - w_home @ t_m)}
    assert np.all((expected[1] > t_min) & (expected[1] < t_max)), "the closed form would fail here"

    def tensions(m):
        return np.array(m.data[:8], dtype=float)

    def tensions_array(timeout=5.0, where=lambda t: True):
        m = station.recv("DEBUG_FLOAT_ARRAY", timeout, lambda a: a.array_id == 3 and where(tensions(a)))
        assert m is not None, "no WINCH_T array as expected"
        return m

    assert station.recv("HEARTBEAT") is not None  # the station answers the last sender
    station.m.mav.param_request_read_send(1, CRANE, b"CDPM_METHOD", -1)
    assert station.param("CDPM_METHOD").param_value == 4.0
    barycentric = tensions(tensions_array())
    assert np.max(np.abs(w_home @ barycentric - w0)) < 0.05
    for method in (3, 1):
        assert np.max(np.abs(barycentric - expected[method])) > 10.0
    expected[4] = barycentric

    # Refused: not an enumeration code (the old value echoed, a STATUSTEXT says why).
    for bad, why in ((2.5, "Refused CDPM_METHOD: 2.5 must be a whole number"),
                     (5.0, "Refused CDPM_METHOD: 5 not in [1, 4]"), (0.0, "Refused CDPM_METHOD: 0 not in [1, 4]")):
        assert station.set("CDPM_METHOD", bad).param_value == 4.0, bad
        assert station.text(why) is not None, [m.text for m in station.received("STATUSTEXT")]
    # Each method in turn: echoed, then (the event) its tensions in telemetry, and they stay.
    for method in (3, 1, 4):
        assert station.set("CDPM_METHOD", float(method)).param_value == float(method)
        first = tensions_array(where=lambda t, e=expected[method]: np.max(np.abs(t - e)) < 0.01)
        for _ in range(3):
            later = tensions_array()
            assert later.time_usec > first.time_usec
            assert np.max(np.abs(tensions(later) - expected[method])) < 0.01, (method, tensions(later))
    code, log = bridge.stop()
    assert code == 0, log
    # The record agrees: the telemetry is the run's at its time, and the record goes through
    # the four distributions in the order set, each holding from its switch to the next.
    record = Record(out)
    arrays = [m for m in station.received("DEBUG_FLOAT_ARRAY") if m.array_id == 3]
    t = np.array([m.time_usec for m in arrays]) * 1e-6
    for i in range(8):
        want = record.at(f"winch{i + 1}tension", t)
        got = np.array([m.data[i] for m in arrays])
        assert np.all(np.abs(got - want) <= F32 * np.abs(want)), i
    rows = np.stack([record.d[f"winch{i}tension"] for i in range(1, 9)], axis=1)
    label = np.full(len(rows), -1)
    for method, e in expected.items():
        label[np.max(np.abs(rows - e), axis=1) < 0.01] = method
    start = np.rint(t[0] / STEP).astype(int)  # from the first array the station saw
    runs = [int(label[start])] + [int(b) for a, b in zip(label[start:-1], label[start + 1:]) if a != b]
    assert runs == [4, 3, 1, 4], runs
    s = json.loads(stats.read_text())["gcs"][0]
    assert s["messages_in"]["PARAM_SET"] == 6


def drain(station):
    """Reads what a stopped bridge left in the station's socket (it has exited: everything it
    sent is there), so that what comes next is from the next bridge."""
    while station.m.recv_match(blocking=False) is not None:
        pass


def test_a_lost_autopilot_link_shows_as_critical_and_changes_persist_across_runs(fmu_path, tmp_path):
    station = Station()
    params = tmp_path / "params.toml"
    cfg = config(tmp_path, station.port, extra=f'[gcs]\nparam_file = "{params}"\n')
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg)])
    assert station.recv("HEARTBEAT").system_status == mavlink2.MAV_STATE_ACTIVE
    pilot = Autopilot(bridge, cfg, "--speed", "20")
    assert station.recv("WINCH_STATUS", 10) is not None
    assert station.set("CTRL_XC_SP", 0.25).param_value == 0.25
    pilot.proc.kill()
    hb = station.recv("HEARTBEAT", 5, lambda h: h.system_status == mavlink2.MAV_STATE_CRITICAL)
    assert hb is not None, bridge.log()
    assert station.text("Autopilot link lost") is not None
    # A new run in the same bridge: the failsafe clears, and the value set during the last run
    # is in force from its start (the cuboid settles at the new set point, 0.25 m).
    pilot = Autopilot(bridge, cfg, "--speed", "20")
    assert station.text("Autopilot link back", 10) is not None
    settled = station.recv("NAMED_VALUE_FLOAT", 30, lambda m: m.name == "CUBOID_X" and m.time_boot_ms > 30e3)
    assert settled is not None and abs(settled.value - 0.25) < 0.01, settled.value
    pilot.proc.kill()
    code, log = bridge.stop()
    assert code == 0, log
    assert "CTRL_XC_SP = 0.25" in params.read_text()
    # A new bridge starts from the saved value. Its first heartbeat makes it a client of the
    # station (pymavlink's udpin sends to every address it heard from); then one request.
    drain(station)
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg)])
    assert station.recv("HEARTBEAT", 10) is not None
    station.m.mav.param_request_read_send(1, CRANE, b"CTRL_XC_SP", -1)
    got = station.param("CTRL_XC_SP")
    assert got is not None and got.param_value == 0.25
    code, log = bridge.stop()
    assert code == 0, log


def mavproxy():
    return os.path.join(os.path.dirname(sys.executable), "mavproxy.py")


class MavProxy:
    """MAVProxy connecting to the bridge's endpoint (udpout: no fixed port on this machine; its
    heartbeats make it a peer of the endpoint), with its default modules and settings, driven
    through its standard input. `ftp set debug 2` only prints each MAVFTP operation sent (`> OP
    ...`) and received (`< OP ...`)."""

    def __init__(self, address, cwd):
        self.proc = subprocess.Popen(
            [sys.executable, mavproxy(), f"--master=udpout:{address[0]}:{address[1]}", "--target-system=1",
             f"--target-component={CRANE}", "--source-system=255", "--source-component=230", "--no-state",
             "--cmd=ftp set debug 2"],
            cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            bufsize=1, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.lines = []
        threading.Thread(target=lambda: [self.lines.append(line) for line in self.proc.stdout], daemon=True).start()

    def mark(self):
        return len(self.lines)

    def wait_for(self, text, timeout=40, since=0):
        """The first output line from `since` on with `text` (the timeout bounds a stall)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in self.lines[since:]:
                if text in line:
                    return line
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        pytest.fail(f"no {text!r} from MAVProxy:\n" + "".join(self.lines))

    def send(self, command):
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def close(self):
        self.proc.stdin.close()
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


FTP_OP = re.compile(r"^([<>]) OP seq:(\d+) sess:(\d+) opcode:(\d+) req_opcode:(\d+) size:(\d+)"
                    r".*?(?: \[(\d+)\])? dt=")


def documented_parameter_count():
    """The rows of docs/gcs.md's parameter table (its section "## Parameters")."""
    text = (pathlib.Path(__file__).resolve().parents[2] / "docs" / "gcs.md").read_text()
    section = text.split("\n## Parameters", 1)[1].split("\n## ", 1)[0]
    return sum(line.startswith("| `") for line in section.splitlines())


def test_mavproxy_as_it_starts_gets_every_parameter_sets_one_and_commands_the_crane(fmu_path, tmp_path):
    """MAVProxy 1.8.75 first asks for the parameters by MAVFTP (its `param_ftp` default):
    OpenFileRO of `@PARAM/param.pck`. The crane has no files and answers with a NAK
    (FileNotFound), the request's sequence number plus one, its session and opcode; MAVProxy
    gives up the download on it, without a retry, and fetches with PARAM_REQUEST_LIST: every
    parameter of docs/gcs.md's table (one row each; a Rust test keeps that table the bridge's)."""
    count = documented_parameter_count()
    cfg = config(tmp_path)
    stats = tmp_path / "stats.json"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--stats", str(stats)])
    address = bridge.gcs_address()
    pilot = Autopilot(bridge, cfg, "--speed", "20")
    mp = MavProxy(address, tmp_path)
    try:
        mp.wait_for("Detected vehicle 1:169")
        received = mp.wait_for(f"Received {count} parameters")
        assert "(ftp)" not in received
        before = mp.lines[:mp.lines.index(received)]
        ops = [m.groups() for m in map(FTP_OP.match, before) if m]
        sent = [o for o in ops if o[0] == ">"]
        answers = [o for o in ops if o[0] == "<"]
        # The open request, once (no retry: no "request timed out"), and its NAK.
        assert [o[3] for o in sent][:1] == ["4"], ops
        assert sum(o[3] == "4" for o in sent) == 1, ops
        assert not any("timed out" in line for line in before), "".join(before)
        seq, session = int(sent[0][1]), sent[0][2]
        nak = (str((seq + 1) % 65536), session, "129", "4", "1", "10")
        assert any(a[1:7] == nak for a in answers), (nak, answers)
        # Every answer MAVProxy saw is a NAK of a request it had sent.
        for a in answers:
            assert a[3] == "129" and any(int(a[1]) == int(o[1]) + 1 and a[4] == o[3] for o in sent), (a, sent)
        assert any("ftp open failed" in line for line in before), "".join(before)
        since = mp.mark()
        mp.send("param fetch")
        mp.wait_for(f"Received {count} parameters", since=since)
        since = bridge.mark()
        mp.send("param set CTRL_KP_THETA 250")
        bridge.wait_for("parameter CTRL_KP_THETA = 250", 20, since=since)
        since = mp.mark()
        mp.send("param fetch CTRL_KP_THETA")
        mp.wait_for("CTRL_KP_THETA = 250.0", since=since)
        since = mp.mark()
        mp.send("long DO_WINCH 1 5")
        mp.wait_for("Got COMMAND_ACK: DO_WINCH: ACCEPTED", since=since)
    finally:
        mp.close()
    pilot.proc.kill()
    code, log = bridge.stop()
    assert code == 0, log
    s = json.loads(stats.read_text())["gcs"][0]["messages_in"]
    # Every MAVFTP request MAVProxy sent (the open, then the end of its session) reached the
    # crane; then the list: the fallback and `param fetch`.
    requests = [m.group(4) for m in map(FTP_OP.match, mp.lines) if m and m.group(1) == ">"]
    assert s["FILE_TRANSFER_PROTOCOL"] == len(requests) and s["PARAM_REQUEST_LIST"] >= 2, (s, requests)
    assert s["PARAM_SET"] == 1, s


def test_each_mavftp_request_to_the_crane_gets_one_nak_and_nothing_else_is_answered(fmu_path, tmp_path):
    """The MAVFTP payload as the spec (mavlink.io/en/services/ftp.html) lays it out: seq u16,
    session, opcode, size, req_opcode, burst_complete, padding, offset u32, data. Each request
    to the crane's component is answered with opcode 129 (NAK), its sequence number plus one, its
    session and opcode, size 1 and an error code: 10 FileNotFound for reading a file or folder,
    7 UnknownCommand for the rest. A broadcast request (component 0: beside a real autopilot a
    NAK would end its download), a request to another component and a response (ACK, 128) get
    none."""
    station = Station()
    cfg = config(tmp_path, station.port)
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg)])
    assert station.recv("HEARTBEAT") is not None  # the bridge now answers the station

    def ftp(seq, session, opcode, data=b"", target=CRANE):
        payload = struct.pack("<HBBBBBBI", seq, session, opcode, len(data), 0, 0, 0, 0) + data
        station.m.mav.file_transfer_protocol_send(0, 1, target, list(payload.ljust(251, b"\0")))

    # (seq, session, opcode, data, error): OpenFileRO, ListDirectory, ReadFile, TerminateSession,
    # ResetSessions, CreateFile; the sequence number wraps.
    requests = [(10, 3, 4, b"@PARAM/param.pck?withdefaults=1", 10), (11, 3, 3, b"/", 10),
                (12, 3, 5, b"", 7), (13, 3, 1, b"", 7), (14, 0, 2, b"", 7), (65535, 9, 6, b"/x", 7)]
    for seq, session, opcode, data, _ in requests:
        ftp(seq, session, opcode, data)
        ftp(seq, session, opcode, data, target=0)
        ftp(seq, session, opcode, data, target=1)
        ftp(seq, session, 128)
    marker = (500, 1, 4, b"marker", 10)
    ftp(*marker[:4])
    # The crane answers in order on one thread: the marker's NAK comes after all the others.
    naks = station.until("FILE_TRANSFER_PROTOCOL",
                         lambda m: struct.unpack("<H", bytes(m.payload[:2]))[0] == marker[0] + 1)
    got = []
    for m in naks:
        assert (m.target_system, m.target_component) == (255, 190), m
        seq, session, opcode, size, req_opcode = struct.unpack("<HBBBB", bytes(m.payload[:6]))
        got.append((seq, session, opcode, size, req_opcode, m.payload[12]))
    want = [((seq + 1) % 65536, session, 129, 1, opcode, error)
            for seq, session, opcode, _, error in requests + [marker]]
    assert got == want, got
    code, log = bridge.stop()
    assert code == 0, log


def ground_station_port():
    """14550 if nothing on this machine has it now, else None. For test_px4.py, whose PX4 sends
    its ground-station link only there (the tests here need no fixed port: their clients
    connect to the bridge)."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 14550))
        return 14550
    except OSError:
        return None


def test_mavsdk_winch_plugin_drives_the_hoist(fmu_path, tmp_path):
    """MAVSDK-Python's Winch plugin against the crane's hoist (docs/gcs.md, "The winch"): every
    action it has, each answered by the crane's ACK (SUCCESS, or an error for a DENIED one),
    and its status subscription (WINCH_STATUS) following the hanging length."""
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.winch import Winch, WinchError

    cfg = config(tmp_path)
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg)])
    host, port = bridge.gcs_address()
    pilot = Autopilot(bridge, cfg, "--speed", "20")
    statuses = []
    try:
        with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
            # MAVSDK connects to the endpoint (its heartbeats make it a peer): no fixed port.
            assert m.add_any_connection(f"udpout://{host}:{port}") == ConnectionResult.SUCCESS
            systems, end = [], time.monotonic() + 10
            while not systems and time.monotonic() < end:
                systems = m.get_systems()
                time.sleep(0.1)
            assert systems, "MAVSDK saw no system"
            winch = Winch(systems[0])
            winch.subscribe_status(lambda s, _: statuses.append(s))

            def until(done, timeout=30):
                end = time.monotonic() + timeout
                while time.monotonic() < end:
                    if statuses and done(statuses[-1]):
                        return statuses[-1]
                    time.sleep(0.02)
                pytest.fail(f"no such winch status; last: {statuses[-1:]}")

            until(lambda s: s.line_length_m == 15.0)
            # Denied by the crane: a freewheeling drum, line loading.
            for refused in (winch.relax, winch.load_line, winch.abandon_line, winch.load_payload):
                with pytest.raises(WinchError):
                    refused(1)
            winch.relative_length_control(1, 1.0, 0.5)  # raises WinchError unless SUCCESS
            until(lambda s: s.line_length_m == 16.0 and s.speed_m_s == 0.0)
            winch.rate_control(1, -0.25)
            until(lambda s: s.speed_m_s == -0.25)
            winch.hold(1)
            held = until(lambda s: s.speed_m_s == 0.0 and not s.status_flags.moving)
            assert 12.0 < held.line_length_m < 16.0, held
            winch.deliver(1)  # to gcs.deliver_length, 20 m
            until(lambda s: s.line_length_m == 20.0 and s.speed_m_s == 0.0)
            since = bridge.mark()
            winch.retract(1)
            bridge.wait_for("winch Retract", 5, since=since)
            retracted = until(lambda s: s.status_flags.fully_retracted and s.speed_m_s == 0.0, 60)
            assert retracted.line_length_m == 2.0
            winch.lock(1)
            locked = until(lambda s: s.status_flags.locked)
            assert locked.status_flags.clutch_engaged and not locked.status_flags.moving
            assert any(s.status_flags.retracting for s in statuses)
    finally:
        pilot.proc.kill()
        code, log = bridge.stop()
    assert code == 0, log


def signed_station(port, key, link_id):
    s = Station(port)
    s.m.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None, link_id=link_id)
    return s


def test_signing_right_key_works_both_ways_and_unsigned_wrong_key_or_replayed_changes_are_refused(fmu_path, tmp_path):
    key = bytes(range(32))
    (tmp_path / "key").write_bytes(key)
    good = signed_station(0, key, 3)
    cfg = config(tmp_path, good.port, extra=f'[gcs.signing]\nkey_file = "{tmp_path / "key"}"\nlink_id = 7\n')
    stats = tmp_path / "stats.json"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--stats", str(stats)])
    host, port = bridge.gcs_address()
    # What the crane sends is signed with the key (pymavlink checks it: `_signed`).
    hb = good.recv("HEARTBEAT")
    assert hb is not None and hb._signed and hb._link_id == 7
    assert good.set("CTRL_KP_XC", 150.0).param_value == 150.0
    good.command(DO_WINCH, 1, 0)  # RELAXED: denied, but answered
    assert [a.result for a in good.acks(DO_WINCH)] == [mavlink2.MAV_RESULT_DENIED]

    # Unsigned and wrong-key PARAM_SET and COMMAND_LONG: refused, nothing answers.
    plain = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=255, source_component=191)
    wrong = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=255, source_component=192)
    wrong.setup_signing(bytes(32), sign_outgoing=True, link_id=4)
    for conn in (plain, wrong):
        conn.mav.param_set_send(1, CRANE, b"CTRL_KP_XC", 10.0, mavlink2.MAV_PARAM_TYPE_REAL32)
        conn.mav.command_long_send(1, CRANE, DO_WINCH, 0, 1, 5, 0, 0, 0, 0, 0)
    # Replayed: a signed COMMAND_LONG (HOLD: no run here, so no drive to hold, and
    # TEMPORARILY_REJECTED), answered, then its frame twice more: refused.
    msg = good.m.mav.command_long_encode(1, CRANE, DO_WINCH, 0, 1, 5, 0, 0, 0, 0, 0)
    good.m.mav.send(msg)
    frame = bytes(msg.get_msgbuf())
    assert [a.result for a in good.acks(DO_WINCH)] == [mavlink2.MAV_RESULT_TEMPORARILY_REJECTED]
    assert good.text("Winch: no run, the hoist moves only in a run") is not None
    good.m.write(frame)
    good.m.write(frame)
    assert good.acks(DO_WINCH) == []
    # Read-only requests may come unsigned (the default policy) and get answers.
    reader = Station(0, component=193)
    request = reader.m.mav.param_request_read_encode(1, CRANE, b"CTRL_KP_XC", -1)
    reader.m.port.sendto(request.pack(reader.m.mav), (host, port))
    assert reader.param("CTRL_KP_XC").param_value == 150.0, "the unsigned and wrong-key sets were refused"

    code, log = bridge.stop()
    assert code == 0, log
    s = json.loads(stats.read_text())["gcs"][0]["refused"]
    assert s["unsigned"] == 2 and s["bad_signature"] == 2 and s["replayed"] == 2, s
    assert int((tmp_path / "key.timestamp").read_text()) > 0
    # Timestamps only move forward: a restart signs beyond the saved one, even one far ahead of
    # the clock (as after a clock that went back).
    stamp = int(time.time() - 1420070400) * 100_000 + 10**10
    (tmp_path / "key.timestamp").write_text(f"{stamp}\n")
    drain(good)
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg)])
    hb = good.recv("HEARTBEAT", 5)
    assert hb is not None and hb._signed
    ts = int.from_bytes(hb.get_msgbuf()[-12:-6], "little")
    assert ts > stamp
    code, log = bridge.stop()
    assert code == 0, log


def lockstep_run(fmu_path, tmp_path, name, rounds):
    """One 100 s lockstep run at 10x real time, recorded; meanwhile `rounds` bursts of 48
    malformed datagrams at the ground-station endpoint, each followed by a parameter request
    whose answer shows the endpoint read the burst. A burst fits the receive buffer (at most 300
    bytes a datagram, 1280 bytes in the kernel's accounting, and one of 60 kB, 60.8 kB: 122 kB
    against the default SO_RCVBUF of 208 kB; measured on loopback), so none is lost: the kernel's
    drop count for the socket says so, and then every counter must equal what was sent. Returns
    (record, stats, what was sent, requests, request length)."""
    d = tmp_path / name
    d.mkdir()
    station = Station()
    cfg = config(d, station.port, duration=100.0)
    stats = d / "stats.json"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--output", str(d / "out"),
                     "--stats", str(stats), "--exit-when-done"])
    host, port = bridge.gcs_address()
    pilot = Autopilot(bridge, cfg, "--speed", "10")
    sent = flood.Tally()
    request = station.m.mav.param_request_read_encode(1, CRANE, b"GUST_T0", -1).pack(station.m.mav)
    if rounds:
        bridge.wait_for("Lockstep from now on")
        rng = flood.new_rng(42)
        for r in range(rounds):
            for datagram in sent.burst(rng, 48, oversize=r % 4 == 0, gcs=True):
                station.m.port.sendto(datagram, (host, port))
            station.m.port.sendto(request, (host, port))
            assert station.param("GUST_T0", 5) is not None, f"round {r}: no answer"
        drops = flood.udp_drops(port)
        # The flood ended inside the run: telemetry after it is from before the run's end.
        m = station.recv("NAMED_VALUE_FLOAT", 5)
        assert m is not None and m.time_boot_ms < 100_000, "the run ended before the flood did"
        assert drops == 0, f"{drops} datagrams lost in the kernel"
    code, log = bridge.wait(120)
    pilot.wait(30)
    assert code == 0, log
    return (d / "out" / "run_1.csv").read_bytes(), json.loads(stats.read_text()), sent, rounds, len(request)


def test_a_flood_of_malformed_datagrams_is_counted_exactly_and_changes_nothing_in_the_lockstep_run(fmu_path, tmp_path):
    calm, _, _, _, _ = lockstep_run(fmu_path, tmp_path, "calm", 0)
    flooded, s, sent, requests, request_len = lockstep_run(fmu_path, tmp_path, "flood", 200)
    assert sent.datagrams == 9600
    assert flooded == calm, "the run's result changed under the flood"
    assert s["lockstep_timeouts"] == 0 and s["steps"] == 25_000
    g = s["gcs"][0]
    assert (g["datagrams"], g["bytes"]) == (sent.datagrams + requests, sent.bytes + requests * request_len), g
    assert g["frames"] == sent.counts["frames"] + requests
    dropped = [k for k in flood.COUNTERS if k != "frames"]
    assert {k: g[k] for k in dropped} == {k: sent.counts[k] for k in dropped}, (g, sent.counts)
    assert g["messages_in"] == {"PARAM_REQUEST_READ": requests} and g["internal_errors"] == 0, g


def test_an_fmu_failure_mid_run_is_an_emergency_for_the_ground_station(fmu_path, tmp_path):
    station = Station()
    # One internal step allowed per 4 ms step: the FMU refuses the first doStep.
    cfg = config(tmp_path, station.port, parameters='"solver.maxSteps" = 1')
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg)])
    assert station.recv("HEARTBEAT").system_status == mavlink2.MAV_STATE_ACTIVE
    pilot = Autopilot(bridge, cfg)
    code, log = bridge.wait(30)
    pilot.wait(30)
    assert code == 4, log
    hb = station.recv("HEARTBEAT", 2, lambda h: h.system_status == mavlink2.MAV_STATE_EMERGENCY)
    assert hb is not None, log
    assert station.text("Crane bridge stopped: CraneAirship: fmi2DoStep") is not None


def test_two_endpoints_and_the_airship_component_for_qgroundcontrol(fmu_path, tmp_path):
    a, b = Station(), Station()
    cfg = config(tmp_path, a.port, extra=f"""[[gcs.endpoints]]
listen = "127.0.0.1:0"
send_to = ["127.0.0.1:{b.port}"]
[gcs]
airship_component = true
""")
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg)])
    pilot = Autopilot(bridge, cfg, "--speed", "10")
    # Both endpoints send; the airship shows as component 1 (QGroundControl lists only those).
    for s in (a, b):
        assert s.recv("HEARTBEAT") is not None
    airship = []
    end = time.monotonic() + 5
    while time.monotonic() < end and not {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= {m.get_type() for m in airship}:
        m = b.m.recv_match(blocking=True, timeout=0.2)
        if m is not None and m.get_srcComponent() == 1:
            airship.append(m)
    hb = next(m for m in airship if m.get_type() == "HEARTBEAT")
    assert (hb.type, hb.autopilot) == (mavlink2.MAV_TYPE_AIRSHIP, mavlink2.MAV_AUTOPILOT_INVALID)
    assert any(m.get_type() == "GLOBAL_POSITION_INT" for m in airship)
    # The airship answers for its identity; a command to component 0 gets one ACK, the crane's.
    b.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 148, target=(1, 1))
    b.command(DO_WINCH, 1, 5, target=(1, 0))
    acks = sorted((component, command, result) for component, command, result, _ in b.acks_before_marker())
    assert acks == [(1, 512, mavlink2.MAV_RESULT_ACCEPTED), (CRANE, DO_WINCH, mavlink2.MAV_RESULT_ACCEPTED)], acks
    pilot.proc.kill()
    code, log = bridge.stop()
    assert code == 0, log
