"""The bridge's links over a bad network: the fault-injecting proxy of faulty_link.py (20 % loss,
duplication, reordering, 0-50 ms jitter, 1 % corrupted bytes, a 3 s outage) between the
real-time autopilot and the bridge, and between a ground station and the crane; and, in
lockstep, TCP peers that stall mid-frame or flood garbage.

Every wait is for an event (a message, a log line, the bridge's exit); phases are placed on the
bridge's simulated time (HIL_SENSOR time_usec, the log's "t = ... s"). Figures measured here
are printed (pytest -s) and recorded in docs/reliability.md, "Network faults".
"""

import json
import os
import signal
import socket
import struct
import time

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"  # before importing mavutil: MAVLink 2 framing
os.environ["MAVLINK_DIALECT"] = "common"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

import flood  # noqa: E402
from bridge_process import Autopilot, Bridge  # noqa: E402
from faulty_link import BAD, BAD_BYTES, FaultyLink, Faults  # noqa: E402

CLOCK_START_US = 1_000_000
RATE = 100.0
NEWTONS = 500.0          # thrust.channels[0].newtons
KP, KV = 200.0, 200.0    # the stand-in's airship law (crane_model Params: kpA, kvA), set point 0
CRANE = 169

REALTIME = """
mode = "realtime"
[sim]
duration = {duration}
[realtime]
listen = "127.0.0.1:0"
rate = {rate}
[sensors]
odometry_rate = {rate}
[thrust]
stale_after = 0.5
[fmu.parameters]
"ctrl.airshipInternal" = false
"gust.t0" = 4.0
"gust.f" = 0.15
[[gcs.endpoints]]
listen = "127.0.0.1:0"
send_to = ["127.0.0.1:{station}"]
"""


def sim_time(time_usec):
    return (time_usec - CLOCK_START_US) * 1e-6


class RealtimePilot:
    """The stand-in's airship law F_A = -kpA x_A - kvA v_A on the real-time link (the
    airship-autopilot binary speaks only PX4's lockstep TCP protocol): one ACTUATOR_OUTPUT_STATUS
    (one frame per datagram) per HIL_SENSOR, from the latest ODOMETRY (float position and
    velocity; heading 0: x_A is north)."""

    def __init__(self, address):
        self.m = mavutil.mavlink_connection(f"udpout:{address[0]}:{address[1]}", source_system=1,
                                            source_component=1, robust_parsing=True)
        self.state = None
        self.sent = 0
        self.sensors = 0
        self.t = None

    def command(self):
        x, v = self.state or (0.0, 0.0)
        act = [0.0] * 32
        act[0] = max(-1.0, min(1.0, (-KP * x - KV * v) / NEWTONS))
        self.m.mav.actuator_output_status_send(0, 8, act)
        self.sent += 1

    def poll(self, timeout):
        """One message from the bridge (None after `timeout`); a HIL_SENSOR is answered."""
        m = self.m.recv_match(blocking=True, timeout=timeout)
        if m is None:
            return None
        kind = m.get_type()
        if kind == "ODOMETRY":
            self.state = (m.x, m.vx)
        elif kind == "HIL_SENSOR":
            self.sensors += 1
            self.t = sim_time(m.time_usec)
        return m


def watch(station, seen):
    while (s := station.recv_match(blocking=False)) is not None:
        if s.get_type() != "BAD_DATA":
            seen.append(s)


def fly_realtime(fmu_path, tmp_path, name, faults=None, duration=14.0, outage_at=None, outage=3.0, seed=7):
    """One real-time run with the pilot behind the proxy (`faults`: None = a clean proxy);
    a ground station watches the crane directly. The pilot goes quiet 0.3 s before the end
    (before the commands could go stale), so every datagram it sent is delivered and read
    before the bridge exits. Returns what the test needs."""
    d = tmp_path / name
    d.mkdir()
    station = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
    config = d / "bridge.toml"
    config.write_text(REALTIME.format(duration=duration, rate=RATE, station=station.port.getsockname()[1]))
    out, stats = d / "out", d / "stats.json"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(config), "--output", str(out), "--stats", str(stats)])
    rt = bridge.address("real-time link listening on udp ")
    f = Faults(**faults) if faults else Faults()
    link = FaultyLink(rt, up=f, down=f, seed=seed, keep=True)
    pilot = RealtimePilot(link.address)
    seen = []
    outage_t = None
    rt_drops = None
    try:
        # The bridge answers the last sender: until the first sensors come back (a lost first
        # command would leave it without a peer), the pilot keeps announcing itself.
        while pilot.sensors == 0:
            pilot.command()
            pilot.poll(0.1)
            assert bridge.proc.poll() is None, bridge.log()
        quiet = None
        while bridge.proc.poll() is None:
            m = pilot.poll(0.05)
            watch(station, seen)
            if quiet is not None and time.monotonic() - quiet > 2.5 * link.up.f.jitter:
                # The kernel's drop count while the bridge's socket still exists (the pilot's
                # last datagrams were delivered by now: at most two jitters after it).
                rt_drops = flood.udp_drops(rt[1]) if flood.udp_drops(rt[1]) is not None else rt_drops
            if m is None or m.get_type() != "HIL_SENSOR":
                continue
            if outage_at is not None and outage_t is None and pilot.t >= outage_at:
                link.outage(outage)
                outage_t = pilot.t
            if quiet is None and pilot.t >= duration - 0.3:
                quiet = time.monotonic()
            if quiet is None:
                pilot.command()
        code, log = bridge.wait()
        watch(station, seen)
    finally:
        link.close()
    assert code == 0, log
    data = np.genfromtxt(out / "run_1.csv", delimiter=",", names=True)
    return dict(stats=json.loads(stats.read_text()), log=log, data=data, link=link, pilot=pilot,
                seen=seen, outage_t=outage_t, rt_drops=rt_drops)


@pytest.fixture(scope="module")
def clean_run(fmu_path, tmp_path_factory):
    return fly_realtime(fmu_path, tmp_path_factory.mktemp("clean"), "clean")


def peak_theta(data):
    return float(np.max(np.abs(data["cabletheta"])))


def assert_counted(run):
    """The counters. The pilot sends one ACTUATOR_OUTPUT_STATUS per datagram, so each datagram
    the proxy forwarded to the bridge is either a decoded command or, corrupted (any byte
    changed: its CRC fails, bar a 2^-16 chance per datagram), a bad datagram. A lost datagram
    (or one dropped by an outage) never reaches the bridge: the bridge's count is compared
    with the proxy's forwarded one, not with what the pilot sent."""
    link, s = run["link"], run["stats"]
    up = link.counts()["up"]
    delivered_corrupted = sum(c for _, c in link.up.delivered)
    assert run["rt_drops"] == 0, "the kernel dropped datagrams at the bridge's socket"
    assert up["received"] == run["pilot"].sent
    assert up["forwarded"] == up["received"] - up["lost"] - up["outage"] + up["duplicated"]
    assert up["lost"] > 0 and up["duplicated"] > 0 and up["corrupted"] > 0 and up["reordered"] > 0, up
    assert s["bad_datagrams"] == delivered_corrupted, (s, up)
    assert s["messages_in"]["ACTUATOR_OUTPUT_STATUS"] == up["forwarded"] - delivered_corrupted, (s, up)
    assert s["bad_crc"] + s["unknown_ids"] >= 1 and s["skipped_bytes"] > 0
    print(f"proxy up {up}; down {link.counts()['down']}; bridge: bad_datagrams {s['bad_datagrams']}, "
          f"bad_crc {s['bad_crc']}, unknown_ids {s['unknown_ids']}, skipped_bytes {s['skipped_bytes']}")


def test_the_real_time_run_flies_the_airship_law_through_a_bad_network_and_every_corrupted_datagram_is_counted(
        fmu_path, tmp_path, clean_run):
    bad = fly_realtime(fmu_path, tmp_path, "bad", faults=BAD)
    clean = clean_run
    for run in (clean, bad):
        s = run["stats"]
        assert s["steps"] == 1400 and len(run["data"]) == 1401
        # No stale commands: at 100 commands/s, 20 % loss never leaves 0.5 s without one.
        assert s["stale_commands"] == 0, run["log"]
        # The law flew: thrust follows the airship (not 0), the airship is held near home.
        fa = run["data"]["forceFA"]
        assert np.count_nonzero(fa) > 500 and np.max(np.abs(run["data"]["airshipx"])) < 2.0
    p_clean, p_bad = peak_theta(clean["data"]), peak_theta(bad["data"])
    print(f"\npeak |theta|: clean {p_clean:.5f} rad, bad network {p_bad:.5f} rad ({p_bad / p_clean:.3f})")
    assert p_clean > 1e-3, "the gust swung the load"
    assert abs(p_bad - p_clean) <= 0.10 * p_clean, (p_clean, p_bad)

    assert_counted(bad)


def test_the_stale_thrust_failsafe_fires_during_an_outage_and_clears_after_it(fmu_path, tmp_path):
    run = fly_realtime(fmu_path, tmp_path, "outage", faults=BAD_BYTES, duration=7.0, outage_at=2.5, outage=3.0)
    s, log, seen = run["stats"], run["log"], run["seen"]
    assert_counted(run)
    assert run["outage_t"] is not None
    # One stale event: the outage's (none from the loss around it).
    assert s["stale_commands"] == 1, log
    stale = [line for line in log.splitlines() if "no thruster command for" in line]
    back = [line for line in log.splitlines() if "thruster commands back" in line]
    assert len(stale) == 1 and len(back) == 1, log

    def t_of(line):
        return float(line.split("t = ")[1].split(" s")[0])

    t_stale, t_back = t_of(stale[0]), t_of(back[0])
    texts = [m.text for m in seen if m.get_type() == "STATUSTEXT"]
    assert "Thrust commands stale: thrust 0" in texts and "Thrust commands back" in texts, texts
    assert texts.index("Thrust commands stale: thrust 0") < texts.index("Thrust commands back")
    status = [m.system_status for m in seen if m.get_type() == "HEARTBEAT"]
    critical = status.index(mavlink2.MAV_STATE_CRITICAL)
    assert mavlink2.MAV_STATE_ACTIVE in status[critical:], status
    # On simulated time: fired after the outage began, cleared after it fired; thrust zero in
    # the record between the two, and the law flying again after.
    assert run["outage_t"] < t_stale < t_back
    data = run["data"]
    t, fa = data["time"], data["forceFA"]
    assert np.all(fa[(t > t_stale + 0.02) & (t < t_back - 0.02)] == 0.0)
    assert np.count_nonzero(fa[t > t_back + 0.02]) > 0
    print(f"\noutage from t = {run['outage_t']:.2f} s (3 s wall): stale at t = {t_stale:.2f} s "
          f"({t_stale - run['outage_t']:.2f} s in), back at t = {t_back:.2f} s "
          f"({t_back - run['outage_t']:.2f} s after the outage began)")


# --- The ground station through the bad network -------------------------------------------

DO_WINCH = 42600
RELATIVE_LENGTH_CONTROL = 1
WINCH_MOVING = 4         # MAV_WINCH_STATUS_MOVING
L0 = 15.0                # cable.length: the hanging length a run starts with
SETS = {"CTRL_KP_THETA": 210.0, "CTRL_KV_THETA": 155.0, "CTRL_KP_DELTA": 190.0, "CTRL_KV_DELTA": 140.0,
        "CTRL_KP_XC": 110.0, "CTRL_KV_XC": 95.0, "GUST_FREQ": 0.07, "WX_CD": 0.35}

LOCKSTEP_GCS = """
[sim]
duration = 2000.0
startup_wait = 2.0
[autopilot]
listen = "127.0.0.1:0"
[fmu.parameters]
"ctrl.airshipInternal" = false
"gust.t0" = 10000.0
[[gcs.endpoints]]
listen = "127.0.0.1:0"
send_to = []
{extra}
"""


def gcs_loop(fmu_path, d, extra=""):
    """Bridge (recording) + the stand-in autopilot at 10x real time, a run in progress."""
    cfg = d / "bridge.toml"
    cfg.write_text(LOCKSTEP_GCS.format(extra=extra))
    stats, out = d / "stats.json", d / "out"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--stats", str(stats), "--output", str(out)])
    pilot = Autopilot(bridge, cfg, "--speed", "10")
    bridge.wait_for("run 1 started")
    return bridge, pilot, stats, out


class RetryingStation:
    """A pymavlink ground station that retries as QGroundControl and MAVProxy do: a PARAM_SET
    until the PARAM_VALUE echo carries the value, a COMMAND_LONG (confirmation counting the
    retransmissions) until its COMMAND_ACK."""

    def __init__(self, address, key=None, link_id=0):
        self.m = mavutil.mavlink_connection(f"udpout:{address[0]}:{address[1]}", source_system=255,
                                            source_component=190, robust_parsing=True)
        if key is not None:
            self.m.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None, link_id=link_id)
        self.tries = {}
        self.seen = []

    def recv(self, kind, where, timeout):
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            m = self.m.recv_match(blocking=True, timeout=left)
            if m is None or m.get_type() == "BAD_DATA":
                continue
            self.seen.append(m)
            if m.get_type() == kind and where(m):
                return m
        return None

    def set(self, name, value, wait=0.3, tries=60):
        want = float(np.float32(value))
        for n in range(1, tries + 1):
            self.m.mav.param_set_send(1, CRANE, name.encode(), value, mavlink2.MAV_PARAM_TYPE_REAL32)
            if self.recv("PARAM_VALUE", lambda p: p.param_id == name and p.param_value == want, wait):
                self.tries[name] = n
                return n
        pytest.fail(f"PARAM_SET {name} = {value}: no echo in {tries} tries")

    def read(self, name, wait=0.3, tries=60):
        for _ in range(tries):
            self.m.mav.param_request_read_send(1, CRANE, name.encode(), -1)
            p = self.recv("PARAM_VALUE", lambda p: p.param_id == name, wait)
            if p is not None:
                return p.param_value
        pytest.fail(f"PARAM_REQUEST_READ {name}: no answer")

    def command(self, cmd, *params, wait=0.3, tries=60):
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(tries):
            self.m.mav.command_long_send(1, CRANE, cmd, confirmation, *p)
            ack = self.recv("COMMAND_ACK", lambda a: a.command == cmd, wait)
            if ack is not None:
                return ack, confirmation + 1
        pytest.fail(f"command {cmd}: no ACK in {tries} tries")

    def at_rest_at(self, length, timeout=30):
        """Waits for a WINCH_STATUS of the drive at rest at `length` (float32)."""
        m = self.recv("WINCH_STATUS", lambda w: not w.status & WINCH_MOVING and abs(w.line_length - length) < 1e-4,
                      timeout)
        last = [(w.line_length, w.status) for w in self.seen if w.get_type() == "WINCH_STATUS"][-3:]
        assert m is not None, f"the drive never rested at {length} m; last WINCH_STATUS {last}"
        return m


def final_length(out):
    data = np.genfromtxt(out / "run_1.csv", delimiter=",", names=True)
    return float(data["cablel"][-1])


def test_a_copy_of_a_hoisting_command_is_acked_again_but_not_applied_again(fmu_path, tmp_path):
    """The deterministic regression: the same COMMAND_LONG datagram twice (a duplicating
    network) and its retransmission with confirmation 1 (a ground station that missed the ACK)
    move the load once; the same command sent again later with confirmation 0 and a new
    sequence number is a new command and moves it again."""
    bridge, pilot, stats, out = gcs_loop(fmu_path, tmp_path)
    gcs = bridge.gcs_address()
    station = RetryingStation(gcs)
    msg = station.m.mav.command_long_encode(1, CRANE, DO_WINCH, 0, 1, RELATIVE_LENGTH_CONTROL, 0.5, 0.25, 0, 0, 0)
    station.m.mav.send(msg)  # numbered: the next sequence number
    station.m.write(bytes(msg.get_msgbuf()))  # the same datagram again
    retry = station.m.mav.command_long_encode(1, CRANE, DO_WINCH, 1, 1, RELATIVE_LENGTH_CONTROL, 0.5, 0.25, 0, 0, 0)
    station.m.mav.send(retry)
    acks = []
    while len(acks) < 3:
        a = station.recv("COMMAND_ACK", lambda a: a.command == DO_WINCH, 5)
        assert a is not None, bridge.log()
        acks.append(a.result)
    assert acks == [mavlink2.MAV_RESULT_ACCEPTED] * 3
    station.at_rest_at(L0 + 0.5)
    # A new command (confirmation 0, the next sequence number): applied.
    ack, _ = station.command(DO_WINCH, 1, RELATIVE_LENGTH_CONTROL, 0.5, 0.25)
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    station.at_rest_at(L0 + 1.0)
    pilot.proc.kill()
    code, log = bridge.stop()
    assert code == 0, log
    assert abs(final_length(out) - (L0 + 1.0)) < 1e-9
    g = json.loads(stats.read_text())["gcs"][0]
    assert g["duplicate_commands"] == 2 and g["messages_in"]["COMMAND_LONG"] == 4, g
    assert log.count("not applied") == 2


def test_parameter_and_command_retries_through_a_bad_network_converge_and_apply_once(fmu_path, tmp_path):
    bridge, pilot, stats, out = gcs_loop(fmu_path, tmp_path)
    link = FaultyLink(bridge.gcs_address(), up=Faults(**BAD), down=Faults(**BAD), seed=11)
    station = RetryingStation(link.address)
    try:
        for name, value in SETS.items():
            station.set(name, value)
        tries = dict(station.tries)
        # A PARAM_SET of the value in force, sent again until it is echoed: it is not applied
        # again (the log count below). The network alone may not have delivered a repeat: a
        # PARAM_SET lost on its way up reaches the bridge once however often it is sent.
        first = next(iter(SETS))
        station.set(first, SETS[first])
        # Read back over the same network: every value in force.
        for name, value in SETS.items():
            assert station.read(name) == np.float32(value), name
        # Hoisting is not idempotent: each +0.25 m from where the drive rests; a copy applied
        # again would move the target on from wherever the drive then is.
        steps = 6
        confirmations = []
        # Each command differs from the one before (0.20, 0.25, 0.20, ...): the crane cannot
        # tell the retransmission of a command from the same command sent anew whose first
        # transmission was lost (docs/reliability.md).
        length = L0
        for k in range(steps):
            delta = 0.2 + 0.05 * (k % 2)
            ack, n = station.command(DO_WINCH, 1, RELATIVE_LENGTH_CONTROL, delta, 0.25)
            assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
            confirmations.append(n)
            length += float(np.float32(delta))
            station.at_rest_at(length)
        # Copies still in flight (at most two jitters) land before the count.
        up_before = link.counts()["up"]["received"]
        station.read("CTRL_KP_THETA")
        assert link.counts()["up"]["received"] > up_before
    finally:
        link.close()
    pilot.proc.kill()
    code, log = bridge.stop()
    assert code == 0, log
    counts = link.counts()
    assert abs(final_length(out) - length) < 1e-9, (final_length(out), length)
    # Each value was set once (a PARAM_SET of the value in force is only echoed), however
    # many PARAM_SETs reached the bridge.
    g = json.loads(stats.read_text())["gcs"][0]
    for name, value in SETS.items():
        assert log.count(f"parameter {name} = ") == 1, name
    assert log.count("winch RelativeLength") == steps
    print(f"\nPARAM_SET tries per value {tries}; DO_WINCH sends per command {confirmations}; "
          f"bridge got {g['messages_in'].get('PARAM_SET')} PARAM_SET, {g['messages_in'].get('COMMAND_LONG')} "
          f"COMMAND_LONG, {g['duplicate_commands']} copies refused; proxy {counts}")
    # The network did its worst: the station had to send again (p ~ 4e-4 that 14 exchanges
    # through these losses all get through at the first try). And the bridge saw more PARAM_SETs
    # than values: the repeat above reached it (its echo could also have been a late copy of an
    # earlier one, so this is checked, not assumed).
    assert sum(tries.values()) + sum(confirmations) > len(SETS) + steps, (tries, confirmations)
    assert g["messages_in"]["PARAM_SET"] > len(SETS)


def signed_frames(datagram):
    """(frame bytes, link id, timestamp, system, component) of each signed MAVLink 2 frame at
    the start of a datagram (the station sends one frame per datagram)."""
    if len(datagram) < 12 or datagram[0] != 0xFD or not datagram[2] & 1:
        return None
    n = 10 + datagram[1] + 2 + 13
    if len(datagram) != n:
        return None
    sig = datagram[n - 13:]
    return sig[0], int.from_bytes(sig[1:7], "little"), datagram[5], datagram[6]


def test_with_signing_every_replayed_duplicate_is_refused_and_counted(fmu_path, tmp_path):
    """Signed frames through the duplicating, reordering network: a copy carries its original's
    timestamp, and a frame overtaken by a later one an older timestamp than the stream's last;
    both are replays. From the datagrams the proxy delivered (uncorrupted ones: a corrupted
    signed frame fails its CRC or its signature, which is checked before freshness) the test
    replays the freshness rule per stream and expects exactly that count of refusals."""
    key = bytes(range(32))
    (tmp_path / "key").write_bytes(key)
    extra = f'[gcs.signing]\nkey_file = "{tmp_path / "key"}"\nlink_id = 7\n'
    bridge, pilot, stats, out = gcs_loop(fmu_path, tmp_path, extra)
    faults = Faults(**{**BAD, "duplicate": 0.3})
    # Back to the station without corruption: pymavlink records a signed frame's timestamp for
    # its stream before it checks the signature, so one frame from the crane with a corrupted
    # (higher) timestamp makes it refuse the crane's genuine frames from then on.
    down = Faults(**{**BAD, "corrupt": 0.0})
    link = FaultyLink(bridge.gcs_address(), up=faults, down=down, seed=5, keep=True)
    station = RetryingStation(link.address, key=key, link_id=3)
    try:
        for name, value in list(SETS.items())[:4]:
            station.set(name, value)
        for _ in range(200):
            station.m.mav.param_request_read_send(1, CRANE, b"CTRL_KP_THETA", -1)
            station.recv("PARAM_VALUE", lambda p: True, 0.005)
        # The last copies (at most two jitters behind) delivered: wait for the proxy's queue.
        end = time.monotonic() + 5
        while link.queue and time.monotonic() < end:
            time.sleep(0.01)
    finally:
        link.close()
    pilot.proc.kill()
    code, log = bridge.stop()
    assert code == 0, log
    g = json.loads(stats.read_text())["gcs"][0]
    last, replayed, fresh, duplicates, seen = {}, 0, 0, 0, set()
    for data, corrupted in link.up.delivered:
        if corrupted:
            continue
        sig = signed_frames(data)
        assert sig is not None
        link_id, stamp, system, component = sig
        stream = (link_id, system, component)
        if data in seen:
            duplicates += 1
        seen.add(data)
        if stream in last and stamp <= last[stream]:
            replayed += 1
        else:
            fresh += 1
            last[stream] = stamp
    print(f"\nsigned frames delivered intact {fresh + replayed}: {fresh} fresh, {replayed} replays "
          f"({duplicates} of them duplicates); bridge refused {g['refused']}")
    assert duplicates > 0
    assert g["refused"]["replayed"] == replayed, (g["refused"], replayed)
    assert g["refused"]["unsigned"] == 0
    assert sum(g["messages_in"].values()) == fresh, g["messages_in"]


# --- Lockstep: a TCP peer that stalls mid-frame, or floods -----------------------------------

LOCKSTEP = """
[sim]
duration = 1000.0
startup_wait = 0.004
lockstep_timeout = 1.0
link_timeout = 10.0
[autopilot]
listen = "127.0.0.1:0"
[gcs]
enabled = false
"""


def heartbeat_frame():
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    return mav.heartbeat_encode(mavlink2.MAV_TYPE_AIRSHIP, mavlink2.MAV_AUTOPILOT_PX4, 129, 0, 4).pack(mav)


def controls_frame(mav, time_usec):
    return mav.hil_actuator_controls_encode(time_usec, [0.1] + [0.0] * 15, 129, 1).pack(mav)


def assert_csv_whole(path, steps):
    """Every row as long as the header and every field a finite number; one row per step and
    the initial one."""
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    assert all(len(r) == len(header) for r in rows)
    values = np.array([[float(x) for x in r] for r in rows])
    assert np.isfinite(values).all()
    assert len(rows) == steps + 1, (len(rows), steps)
    assert np.allclose(np.diff(values[:, 0]), 0.004, atol=1e-9)


def start_lockstep(fmu_path, tmp_path):
    cfg = tmp_path / "bridge.toml"
    cfg.write_text(LOCKSTEP)
    out, stats = tmp_path / "out", tmp_path / "stats.json"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--output", str(out), "--stats", str(stats)])
    host, port = bridge.autopilot_address()
    s = socket.create_connection((host, port))
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    s.settimeout(20)
    return bridge, s, out, stats


def test_a_lockstep_peer_that_stalls_in_the_middle_of_a_frame_does_not_block_sigterm_or_the_record(fmu_path, tmp_path):
    bridge, s, out, stats = start_lockstep(fmu_path, tmp_path)
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    s.sendall(heartbeat_frame())
    answered = 0
    while answered < 100:
        data = s.recv(65536)
        assert data, bridge.log()
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "HIL_SENSOR" and answered < 100:
                s.sendall(controls_frame(mav, m.time_usec))
                answered += 1
    # Half of the next reply, then nothing: the bridge's reader holds a candidate that never
    # completes, and each step waits out the lockstep timeout.
    mark = bridge.mark()
    half = controls_frame(mav, 0)
    s.sendall(half[: len(half) // 2])
    bridge.wait_for("no HIL_ACTUATOR_CONTROLS within", since=mark)
    code, log = bridge.stop(timeout=15)
    s.close()
    assert code == 0, log
    st = json.loads(stats.read_text())
    assert st["lockstep_timeouts"] >= 1 and st["messages_in"]["HIL_ACTUATOR_CONTROLS"] == 100
    assert_csv_whole(out / "run_1.csv", st["steps"])


def test_a_lockstep_peer_that_floods_garbage_does_not_block_sigterm_or_the_record(fmu_path, tmp_path):
    bridge, s, out, stats = start_lockstep(fmu_path, tmp_path)
    s.sendall(heartbeat_frame())
    bridge.wait_for("run 1 started")
    rng = flood.new_rng(3)
    sent = 0
    # 4 MB of garbage with MAVLink start bytes in it (candidate headers of every length),
    # without a single reply: the bridge steps at its start-up pace, reading all of it.
    chunk = bytes(b if b % 7 else 0xFD for b in rng.randbytes(1 << 16))
    s.settimeout(30)
    for _ in range(64):
        s.sendall(chunk)
        sent += len(chunk)
    mark = bridge.mark()
    os.kill(bridge.proc.pid, signal.SIGUSR1)
    bridge.wait_for("stats:", since=mark)
    code, log = bridge.stop(timeout=15)
    s.close()
    assert code == 0, log
    st = json.loads(stats.read_text())
    assert st["startup_steps"] == st["steps"] > 0
    # Every byte that reached the bridge's reader before its exit was garbage: skipped.
    assert 0 < st["skipped_bytes"] <= sent and st.get("messages_in", {}).get("HIL_ACTUATOR_CONTROLS", 0) == 0
    assert_csv_whole(out / "run_1.csv", st["steps"])
