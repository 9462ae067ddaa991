"""The crane as a MAVLink component for ground stations (crane-bridge's gcs side), driven by real
clients over loopback while the full loop of the bridge runs (stand-in autopilot in lockstep, the
packaged FMU): a pymavlink ground station, MAVProxy through its standard input, MAVSDK-Python's
Winch plugin, MAVLink 2 signing, and a flood of malformed datagrams.
"""

import json
import math
import os
import random
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest

os.environ["MAVLINK20"] = "1"  # before importing mavutil: MAVLink 2 framing
os.environ["MAVLINK_DIALECT"] = "common"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from bridge_process import Autopilot, Bridge, free_udp_port  # noqa: E402

CRANE = 169
DO_WINCH = 42600
UNKNOWN_COMMAND = 31999
G0 = 9.80665
# The FMU's defaults: load 40 kg, cable 15 m of 1.5 kg/m. At rest the winch holds both.
STATIC_TENSION_KG = 40.0 + 1.5 * 15.0
GAINS = ["CTRL_KP_THETA", "CTRL_KV_THETA", "CTRL_KP_DELTA", "CTRL_KV_DELTA", "CTRL_KP_XC", "CTRL_KV_XC"]


# The gust's peak, s: out of reach, so the load hangs at rest until a test moves the gust (by
# PARAM_SET GUST_T0) to a simulated time of its choosing.
GUST_T0 = 10000.0


def config(tmp_path, gcs_port, duration=2000.0, extra="", parameters=""):
    path = tmp_path / "bridge.toml"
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
send_to = ["127.0.0.1:{gcs_port}"]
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
    """A pymavlink ground station listening where the bridge sends (udpin)."""

    def __init__(self, port=0, system=255, component=190):
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=system,
                                            source_component=component)
        self.port = self.m.port.getsockname()[1]
        self.seen = []

    def messages(self, types, seconds):
        """The crane's messages of these types (None: all) as they come, for `seconds`; every
        message from the crane is kept in `seen`."""
        types = [types] if isinstance(types, str) else types
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            m = self.m.recv_match(blocking=True, timeout=0.1)
            if m is None or m.get_type() == "BAD_DATA" or source(m) != CRANE:
                continue
            self.seen.append(m)
            if types is None or m.get_type() in types:
                yield m

    def recv(self, types=None, timeout=5.0, where=lambda m: True):
        """The next message of these types from the crane that satisfies `where`."""
        return next((m for m in self.messages(types, timeout) if where(m)), None)

    def collect(self, types, seconds):
        """Every message of these types from the crane for `seconds`."""
        return list(self.messages(types, seconds))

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

    def acks(self, cmd, seconds=1.0):
        return [a for a in self.collect("COMMAND_ACK", seconds) if a.command == cmd]


@pytest.fixture
def loop(fmu_path, tmp_path):
    """Bridge + stand-in autopilot at 10x real time + a ground station; yields (station, bridge, stats)."""
    station = Station()
    cfg = config(tmp_path, station.port)
    stats = tmp_path / "stats.json"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--stats", str(stats)])
    pilot = Autopilot(bridge, cfg, "--speed", "10")
    yield station, bridge, stats
    pilot.proc.kill()
    bridge.stop()


def test_pymavlink_station_sees_fetches_tunes_and_commands_the_crane(loop):
    station, bridge, stats = loop
    hb = station.recv("HEARTBEAT")
    assert hb is not None, bridge.log()
    assert (hb.type, hb.autopilot, hb.get_srcSystem()) == (mavlink2.MAV_TYPE_WINCH, mavlink2.MAV_AUTOPILOT_INVALID, 1)
    assert hb.system_status == mavlink2.MAV_STATE_ACTIVE and hb.custom_mode == 5  # stabiliser on: HOLD
    assert "NOT signed" in bridge.log()

    # The complete list: consistent count, every index once, all REAL32, names <= 16 characters.
    station.m.mav.param_request_list_send(1, CRANE)
    values = station.collect("PARAM_VALUE", 2.0)
    count = values[0].param_count
    assert sorted(p.param_index for p in values) == list(range(count)), [p.param_index for p in values]
    assert {p.param_count for p in values} == {count}
    assert all(p.param_type == mavlink2.MAV_PARAM_TYPE_REAL32 and len(p.param_id) <= 16 for p in values)
    table = {p.param_id: p for p in values}
    assert len(table) == count
    assert table["CTRL_KP_THETA"].param_value == 200.0 and table["GUST_T0"].param_value == GUST_T0

    # By name and by index.
    station.m.mav.param_request_read_send(1, CRANE, b"GUST_FREQ", -1)
    assert abs(station.param("GUST_FREQ").param_value - 0.05) < 1e-7
    index = table["THR_STALE_S"].param_index
    station.m.mav.param_request_read_send(1, CRANE, b"", index)
    assert station.recv("PARAM_VALUE", 3, lambda p: p.param_index == index).param_id == "THR_STALE_S"

    # Out of range and non-finite: refused, the old value echoed, a STATUSTEXT says why.
    for bad in (1e6, -1.0, float("nan")):
        echo = station.set("CTRL_KP_THETA", bad)
        assert echo.param_value == 200.0, bad
    texts = [m.text for m in station.seen if m.get_type() == "STATUSTEXT"]
    texts += [m.text for m in station.collect("STATUSTEXT", 0.5)]
    assert any("Refused CTRL_KP_THETA" in t and "not in [0, 2000]" in t for t in texts), texts
    assert any("finite" in t for t in texts), texts

    # WINCH_STATUS: the hoisting cable, tension in kg. Without the gust the load hangs at rest,
    # and the winch holds load plus cable.
    ws = station.recv("WINCH_STATUS", 5)
    assert ws is not None
    assert abs(ws.tension - STATIC_TENSION_KG) < 1e-3 * STATIC_TENSION_KG, ws
    assert ws.line_length == 15.0 and ws.status & mavlink2.MAV_WINCH_STATUS_HEALTHY
    pos = station.recv("GLOBAL_POSITION_INT")
    assert abs(pos.lat - 473977420) < 1000 and abs(pos.lon - 85455940) < 1000
    arrays = station.collect("DEBUG_FLOAT_ARRAY", 0.5)
    assert {a.array_id for a in arrays} == {1, 2, 3}
    tensions = next(a for a in arrays if a.array_id == 3).data[:8]
    assert all(t > 0 for t in tensions), tensions

    # Commands: exactly one ACK each, also for an id the dialect does not know.
    cases = [((DO_WINCH, 1, 0), mavlink2.MAV_RESULT_ACCEPTED),   # RELAXED: stabiliser off
             ((DO_WINCH, 1, 5), mavlink2.MAV_RESULT_ACCEPTED),   # HOLD: on
             ((DO_WINCH, 1, 2, 0, 0), mavlink2.MAV_RESULT_ACCEPTED),  # RATE_CONTROL at 0 m/s
             ((DO_WINCH, 1, 2, 0, 0.5), mavlink2.MAV_RESULT_UNSUPPORTED),  # hoisting
             ((DO_WINCH, 1, 4), mavlink2.MAV_RESULT_UNSUPPORTED),  # DELIVER
             ((UNKNOWN_COMMAND, 1), mavlink2.MAV_RESULT_UNSUPPORTED),
             ((mavlink2.MAV_CMD_REQUEST_MESSAGE, 148), mavlink2.MAV_RESULT_ACCEPTED),
             ((mavlink2.MAV_CMD_REQUEST_MESSAGE, 300), mavlink2.MAV_RESULT_ACCEPTED),
             ((mavlink2.MAV_CMD_REQUEST_MESSAGE, 9005), mavlink2.MAV_RESULT_ACCEPTED),
             ((mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 9005, 20000), mavlink2.MAV_RESULT_ACCEPTED),
             ((mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 9005, 1e30), mavlink2.MAV_RESULT_DENIED)]
    for (cmd, *params), want in cases:
        station.command(cmd, *params)
        acks = station.acks(cmd, 0.6)
        assert [a.result for a in acks] == [want], (cmd, params, acks)
        assert (acks[0].target_system, acks[0].target_component) == (255, 190)
    # The messages asked for followed their ACKs.
    version = station.received("AUTOPILOT_VERSION")
    assert len(version) == 1 and version[0].capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    # PROTOCOL_VERSION (300) is no longer in pymavlink's common dialect: it arrives undecoded,
    # a MAVLink 2 frame whose payload starts with version 200.
    protocol = station.received("UNKNOWN_300")
    assert len(protocol) == 1 and protocol[0].get_msgbuf()[10:12] == struct.pack("<H", 200)
    # 50 Hz WINCH_STATUS from now on.
    rate = len(station.collect("WINCH_STATUS", 2.0)) / 2.0
    assert 30 < rate < 60, rate
    # COMMAND_INT is answered the same way; a command for another component is not the crane's.
    station.m.mav.command_int_send(1, CRANE, 0, DO_WINCH, 0, 0, 1, 5, 0, 0, 0, 0, 0)  # HOLD
    assert [a.result for a in station.acks(DO_WINCH, 0.6)] == [mavlink2.MAV_RESULT_ACCEPTED]
    station.command(DO_WINCH, 1, 0, target=(1, 170))
    station.command(DO_WINCH, 1, 0, target=(2, CRANE))
    assert station.acks(DO_WINCH, 0.6) == []
    # The last DO_WINCH left the stabiliser on (RATE_CONTROL at 0, then HOLD by COMMAND_INT).
    hb = station.recv("HEARTBEAT", 2)
    assert hb.system_status == mavlink2.MAV_STATE_ACTIVE and hb.custom_mode == 5, station.received("STATUSTEXT")

    # The stabiliser's force follows the gust, which PARAM_SET brings 30 s (simulated) ahead.
    now = station.recv("NAMED_VALUE_FLOAT").time_boot_ms / 1e3
    t0 = now + 30.0
    assert station.set("GUST_T0", t0).param_value == pytest.approx(t0, abs=0.01)
    assert station.recv("NAMED_VALUE_FLOAT", 30, lambda m: m.time_boot_ms > (t0 - 5) * 1e3)
    named = []
    while not named or named[-1].time_boot_ms < (t0 + 15) * 1e3:
        named += station.collect("NAMED_VALUE_FLOAT", 0.5)
    fc = [m.value for m in named if m.name == "CRANE_FC"]
    assert fc and max(abs(v) for v in fc) > 1.0, fc
    # ... and with every gain set to zero there is none, while the load still swings.
    for name in GAINS:
        assert station.set(name, 0.0).param_value == 0.0, name
    # Telemetry sent in the next 0.3 s may still come from a state read before the change.
    station.collect("NAMED_VALUE_FLOAT", 0.3)
    after = station.collect("NAMED_VALUE_FLOAT", 2.0)
    fc = [m.value for m in after if m.name == "CRANE_FC"]
    theta = [m.value for m in after if m.name == "THETA"]
    assert len(fc) > 5 and all(v == 0.0 for v in fc), fc
    assert max(abs(v) for v in theta) > 1e-4
    # Nothing holds the cuboid now: it drifts out of the crane's feasible workspace, and the
    # heartbeat says so.
    hb = station.recv("HEARTBEAT", 20, lambda h: h.system_status == mavlink2.MAV_STATE_CRITICAL)
    assert hb is not None
    assert station.text("no feasible cable tensions") is not None, [m.text for m in station.received("STATUSTEXT")]

    code, log = bridge.stop()
    assert code == 0, log
    s = json.loads(stats.read_text())["gcs"][0]
    assert s["messages_in"]["PARAM_SET"] == 10 and s["not_for_us"] == 2, s
    assert s["refused"] == {"unsigned": 0, "bad_signature": 0, "replayed": 0}
    assert any(m.text == "Crane bridge stopped" for m in station.collect("STATUSTEXT", 0.5))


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
    # A new bridge starts from the saved value.
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg)])
    station.m.mav.param_request_read_send(1, CRANE, b"CTRL_XC_SP", -1)
    deadline = time.monotonic() + 10
    got = None
    while got is None and time.monotonic() < deadline:
        station.m.mav.param_request_read_send(1, CRANE, b"CTRL_XC_SP", -1)
        got = station.param("CTRL_XC_SP", 0.5)
    assert got is not None and got.param_value == 0.25
    code, log = bridge.stop()
    assert code == 0, log


def mavproxy():
    return os.path.join(os.path.dirname(sys.executable), "mavproxy.py")


def test_mavproxy_fetches_sets_and_commands_the_crane(loop_on_14550):
    bridge, cwd, port = loop_on_14550
    proc = subprocess.Popen(
        [sys.executable, mavproxy(), f"--master=udpin:127.0.0.1:{port}", "--target-system=1",
         f"--target-component={CRANE}", "--source-system=255", "--source-component=230", "--no-state",
         "--default-modules=param,cmdlong", "--cmd=set param_ftp 0"],
        cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        bufsize=1, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    lines = []
    threading.Thread(target=lambda: [lines.append(l) for l in proc.stdout], daemon=True).start()

    def wait_for(text, timeout=20):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(text in l for l in lines):
                return True
            time.sleep(0.05)
        return False

    def send(command):
        lines.clear()
        proc.stdin.write(command + "\n")
        proc.stdin.flush()

    try:
        assert wait_for("Detected vehicle 1:169"), "".join(lines)
        assert wait_for("Received 18 parameters"), "".join(lines)
        send("param fetch")
        assert wait_for("Received 18 parameters"), "".join(lines)
        send("param set CTRL_KP_THETA 250")
        time.sleep(1.0)
        send("param fetch CTRL_KP_THETA")
        assert wait_for("CTRL_KP_THETA = 250.0"), "".join(lines)
        send("long DO_WINCH 1 5")
        assert wait_for("Got COMMAND_ACK: DO_WINCH: ACCEPTED"), "".join(lines)
    finally:
        proc.stdin.close()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    assert "parameter CTRL_KP_THETA = 250" in bridge.log()


def ground_station_port():
    """14550, where ground stations listen, unless something on this machine has it already."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 14550))
        return 14550
    except OSError:
        return free_udp_port()


@pytest.fixture
def loop_on_14550(fmu_path, tmp_path):
    """The bridge sending to 127.0.0.1:14550 (where MAVProxy and MAVSDK listen), its stand-in,
    and that port."""
    port = ground_station_port()
    cfg = config(tmp_path, port)
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg)])
    pilot = Autopilot(bridge, cfg, "--speed", "20")
    yield bridge, tmp_path, port
    pilot.proc.kill()
    code, log = bridge.stop()
    assert code == 0, log


def test_mavsdk_winch_plugin_holds_and_relaxes_the_crane(loop_on_14550):
    bridge, _, port = loop_on_14550
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.winch import Winch

    with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        assert m.add_any_connection(f"udpin://127.0.0.1:{port}") == ConnectionResult.SUCCESS
        systems, end = [], time.monotonic() + 10
        while not systems and time.monotonic() < end:
            systems = m.get_systems()
            time.sleep(0.1)
        assert systems, "MAVSDK saw no system"
        winch = Winch(systems[0])
        winch.relax(1)  # raises WinchError unless the result is SUCCESS
        bridge.wait_for("Crane STANDBY: stabiliser off", 5)
        winch.hold(1)
        bridge.wait_for("Crane ACTIVE: stabiliser on", 5)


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
    good.command(DO_WINCH, 1, 0)
    assert [a.result for a in good.acks(DO_WINCH)] == [mavlink2.MAV_RESULT_ACCEPTED]

    # Unsigned and wrong-key PARAM_SET and COMMAND_LONG: refused, nothing answers.
    plain = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=255, source_component=191)
    wrong = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=255, source_component=192)
    wrong.setup_signing(bytes(32), sign_outgoing=True, link_id=4)
    for conn in (plain, wrong):
        conn.mav.param_set_send(1, CRANE, b"CTRL_KP_XC", 10.0, mavlink2.MAV_PARAM_TYPE_REAL32)
        conn.mav.command_long_send(1, CRANE, DO_WINCH, 0, 1, 5, 0, 0, 0, 0, 0)
    # Replayed: the same signed COMMAND_LONG (HOLD) twice; only the first counts.
    msg = good.m.mav.command_long_encode(1, CRANE, DO_WINCH, 0, 1, 5, 0, 0, 0, 0, 0)
    good.m.mav.send(msg)
    frame = bytes(msg.get_msgbuf())
    time.sleep(0.2)
    good.m.write(frame)
    good.m.write(frame)
    acks = good.acks(DO_WINCH, 1.0)
    assert [a.result for a in acks] == [mavlink2.MAV_RESULT_ACCEPTED], acks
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
    good.collect(None, 0.5)  # the stopped bridge's last frames
    # Timestamps only move forward: a restart signs beyond the saved one, even one far ahead of
    # the clock (as after a clock that went back).
    stamp = int(time.time() - 1420070400) * 100_000 + 10**10
    (tmp_path / "key.timestamp").write_text(f"{stamp}\n")
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg)])
    hb = good.recv("HEARTBEAT")
    assert hb is not None and hb._signed
    ts = int.from_bytes(hb.get_msgbuf()[-12:-6], "little")
    assert ts > stamp
    code, log = bridge.stop()
    assert code == 0, log


def garbage(rng, valid):
    """A datagram that is no usable frame: random bytes, truncated or corrupted frames, bogus long
    headers, unknown ids, and one in a hundred oversize."""
    if rng.randrange(100) == 0:
        return rng.randbytes(60000)
    kind = rng.randrange(5)
    if kind == 0:
        return rng.randbytes(rng.randrange(1, 300))
    if kind == 1:
        return valid[: rng.randrange(1, len(valid))]
    if kind == 2:
        b = bytearray(valid)
        b[rng.randrange(len(b))] ^= 1 + rng.randrange(255)
        return bytes(b)
    if kind == 3:
        return b"\xfd\xff" + rng.randbytes(rng.randrange(0, 40))
    return b"\xfd\x01\x00\x00\x00\x01\x01\xef\xcd\xab\x00" + struct.pack("<H", rng.randrange(65536))


def lockstep_run(fmu_path, tmp_path, name, flood):
    """One 100 s lockstep run at 10x real time, recorded; `flood` datagrams at the GCS port meanwhile."""
    d = tmp_path / name
    d.mkdir()
    station = Station()
    cfg = config(d, station.port, duration=100.0)
    stats = d / "stats.json"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--output", str(d / "out"),
                     "--stats", str(stats), "--exit-when-done"])
    host, port = bridge.gcs_address()
    pilot = Autopilot(bridge, cfg, "--speed", "10")
    sent = 0
    if flood:
        bridge.wait_for("Lockstep from now on")
        rng = random.Random(42)
        hb = station.m.mav.heartbeat_encode(6, 8, 0, 0, 0)
        valid = hb.pack(station.m.mav)
        sock = station.m.port
        for _ in range(flood):
            try:
                sock.sendto(garbage(rng, valid), (host, port))
                sent += 1
            except (BlockingIOError, OSError):
                time.sleep(0.001)
        # The crane still answers (the request may be lost while the socket's buffer is full).
        answer = None
        for _ in range(20):
            request = station.m.mav.param_request_read_encode(1, CRANE, b"GUST_T0", -1)
            sock.sendto(request.pack(station.m.mav), (host, port))
            if (answer := station.param("GUST_T0", 0.5)) is not None:
                break
        assert answer is not None
        assert bridge.proc.poll() is None, "the run ended before the flood did"
    code, log = bridge.wait(120)
    pilot.wait(30)
    assert code == 0, log
    return (d / "out" / "run_1.csv").read_bytes(), json.loads(stats.read_text()), sent


def test_a_flood_of_malformed_datagrams_changes_nothing_in_the_lockstep_run(fmu_path, tmp_path):
    calm, calm_stats, _ = lockstep_run(fmu_path, tmp_path, "calm", 0)
    flooded, s, sent = lockstep_run(fmu_path, tmp_path, "flood", 100_000)
    assert sent == 100_000
    assert flooded == calm, "the run's result changed under the flood"
    assert s["lockstep_timeouts"] == 0 and s["steps"] == 25_000
    g = s["gcs"][0]
    assert g["datagrams"] > 50_000, g
    dropped = g["bad_datagrams"] + g["bad_crc"] + g["unknown_ids"]
    assert g["bad_datagrams"] > 30_000 and g["skipped_bytes"] > 1e6, g
    assert dropped > 30_000, g
    assert math.isfinite(s["real_time_factor"])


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
    acks = []
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        m = b.m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
        if m is not None:
            acks.append((m.get_srcComponent(), m.command, m.result))
    assert sorted(acks) == [(1, 512, mavlink2.MAV_RESULT_ACCEPTED), (CRANE, DO_WINCH, mavlink2.MAV_RESULT_ACCEPTED)], acks
    pilot.proc.kill()
    code, log = bridge.stop()
    assert code == 0, log
