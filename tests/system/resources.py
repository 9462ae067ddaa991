"""Measuring crane-bridge's resources while a ground station keeps it busy, shared by
tests/system/test_resources.py (short runs, generous bounds) and tests/bench_resources.py (the
hour-long run and the figures of docs/reliability.md, "Resource bounds")."""

import json
import os
import threading
import time

os.environ["MAVLINK20"] = "1"  # before importing mavutil: MAVLink 2 framing
os.environ["MAVLINK_DIALECT"] = "common"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from bridge_process import Autopilot, Bridge  # noqa: E402

CRANE = 169
# Every message the crane streams (bridge/src/gcs/telemetry.rs, `Stream`): WINCH_STATUS,
# NAMED_VALUE_FLOAT, DEBUG_FLOAT_ARRAY, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ATTITUDE.
STREAMS = [mavlink2.MAVLINK_MSG_ID_WINCH_STATUS, mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
           mavlink2.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
           mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink2.MAVLINK_MSG_ID_ATTITUDE]
# The shortest interval SET_MESSAGE_INTERVAL may ask for (telemetry.rs, MIN_INTERVAL_US): 1 kHz.
FASTEST_US = 1000


def memory(pid):
    """(VmRSS, VmHWM) of a process in kB, from /proc/PID/status; None once it is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            fields = dict(line.split(":", 1) for line in f if ":" in line)
        return int(fields["VmRSS"].split()[0]), int(fields["VmHWM"].split()[0])
    except (FileNotFoundError, ProcessLookupError, KeyError):
        return None


def config(tmp_path, mode="lockstep", duration=100.0, rate=100.0, rates="winch_status = 10.0"):
    path = tmp_path / "bridge.toml"
    path.write_text(f"""
mode = "{mode}"
[sim]
duration = {duration}
[autopilot]
listen = "127.0.0.1:0"
[realtime]
listen = "127.0.0.1:0"
rate = {rate}
[gcs.rates]
{rates}
[[gcs.endpoints]]
listen = "127.0.0.1:0"
send_to = []
""")
    return path


class BusyStation:
    """A pymavlink ground station that, until stopped, asks for every stream at `interval_us`
    (again every second: a ground station re-requesting after a reconnect) and for the whole
    parameter list and single parameters without pause, reading everything that comes back."""

    def __init__(self, address, interval_us):
        self.m = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
        # pymavlink's udpin sends to the addresses it has heard from: the bridge's.
        self.m.clients = {address}
        self.m.clients_last_alive = {address: time.time()}
        self.interval_us = interval_us
        self.received = {}
        self.stop = threading.Event()
        self.first_param = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _ask_streams(self):
        for msg_id in STREAMS:
            self.m.mav.command_long_send(1, CRANE, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                         msg_id, self.interval_us, 0, 0, 0, 0, 0)

    def _run(self):
        next_streams = 0.0
        k = 0
        while not self.stop.is_set():
            now = time.monotonic()
            if now >= next_streams:
                self._ask_streams()
                next_streams = now + 1.0
            if k % 8 == 0:
                self.m.mav.param_request_list_send(1, CRANE)
            else:
                self.m.mav.param_request_read_send(1, CRANE, b"", k % 30)
            k += 1
            end = time.monotonic() + 0.005
            while time.monotonic() < end:
                m = self.m.recv_match(blocking=True, timeout=0.002)
                if m is None:
                    continue
                t = m.get_type()
                self.received[t] = self.received.get(t, 0) + 1
                if t == "PARAM_VALUE":
                    self.first_param.set()

    def close(self):
        self.stop.set()
        self.thread.join()
        self.m.close()


def lockstep_run(fmu_path, tmp_path, duration, sample_every=0.5):
    """A lockstep run of `duration` simulated seconds (the stand-in autopilot as fast as it
    answers, no `--output`: a record grows with the run by design), the ground station busy
    throughout. Returns a dict of figures: RSS at the start (the first parameter answered
    during the run) and at the end (the last sample before the bridge exited), VmHWM, wall
    time, steps, and what the station received."""
    cfg = config(tmp_path, duration=duration)
    stats = tmp_path / "stats.json"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--exit-when-done", "--stats", str(stats)])
    station = BusyStation(bridge.gcs_address(), FASTEST_US)
    started = time.monotonic()
    pilot = Autopilot(bridge, cfg)
    bridge.wait_for("run 1 started")
    if not station.first_param.wait(30):
        raise AssertionError("no PARAM_VALUE: " + bridge.log())
    start = memory(bridge.proc.pid)
    samples = [start]
    while bridge.proc.poll() is None:
        m = memory(bridge.proc.pid)
        if m is not None:
            samples.append(m)
        time.sleep(sample_every)  # a sampling period, not a wait for an event
    code, log = bridge.wait()
    wall = time.monotonic() - started
    pilot.wait()
    station.close()
    assert code == 0, log
    s = json.loads(stats.read_text())
    end = samples[-1]
    return {"duration": duration, "steps": s["steps"], "wall_s": wall, "rss_start_kb": start[0],
            "rss_end_kb": end[0], "rss_max_kb": max(r for r, _ in samples), "hwm_kb": end[1],
            "samples": len(samples), "received": dict(station.received), "stats": s}


def realtime_run(fmu_path, tmp_path, duration, rate, busy):
    """A real-time run (`rate` steps per wall-clock second, no autopilot: thrust zero) with the
    ground station asking for every stream at 1 kHz (`busy`) or not at all. Returns the bridge's
    stats (steps, overruns, worst_step) and what the station received."""
    cfg = config(tmp_path, mode="realtime", duration=duration, rate=rate,
                 rates="winch_status = 0.0\nnamed_values = 0.0\ndebug_arrays = 0.0")
    stats = tmp_path / "stats.json"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--stats", str(stats)])
    station = BusyStation(bridge.gcs_address(), FASTEST_US) if busy else None
    code, log = bridge.wait(timeout=duration + 60)
    if station:
        station.close()
    assert code == 0, log
    s = json.loads(stats.read_text())
    return {"rate": rate, "duration": duration, "busy": busy, "steps": s["steps"],
            "overruns": s["overruns"], "worst_step_ms": s["worst_step"] * 1e3,
            "received": dict(station.received) if station else {}, "stats": s}
