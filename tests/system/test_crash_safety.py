"""Crash safety of what crane-bridge writes (docs/reliability.md, "Crash safety"): the real bridge,
recording short lockstep runs beside the stand-in autopilot (`--output`), with a parameter file
(`gcs.param_file`) and a signing key, while a signed pymavlink ground station keeps sending
PARAM_SET so that the file is saved all the time, is killed with SIGKILL at random moments (100
trials, seeded). After each kill:

- the parameter file parses whole, and each value in it is one the station had set and seen
  acknowledged, or the one it had in flight (the bridge saves before it acknowledges);
- the signing timestamp file parses, and never goes back;
- the output folder holds only complete run CSVs (the header's width on every row, every step of
  the run, time k·step) or files marked incomplete by their name (`*.tmp`);
- the next start succeeds, serves exactly the values of the file (PARAM_REQUEST_LIST), and signs
  beyond the saved timestamp.
"""

import os
import random
import re
import signal
import threading
import time
import tomllib

os.environ["MAVLINK20"] = "1"  # before importing mavutil: MAVLink 2 framing
os.environ["MAVLINK_DIALECT"] = "common"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from bridge_process import Autopilot, Bridge  # noqa: E402

TRIALS = 100
SEED = 20261224
CRANE = 169
STEP = 0.004
DURATION = 0.2  # s per run: 50 steps, so that runs end (and their CSVs are written) often
RUN_ROWS = round(DURATION / STEP)
KEY = bytes(range(100, 132))
HEADER = "# Crane parameters set from a ground station (crane-bridge)."


def value(name, n):
    """The n-th value the station sets `name` to: inside its range, exact in float32 (the
    PARAM_SET's type), different from the one before. None of them disturbs the run: the gust
    stays far away, there is no wind to drag, the set point stays inside the stroke."""
    return {"GUST_T0": 1000.0 + n % 9000,
            "WX_RHO": 0.5 + (n % 64) / 64,
            "WX_AREA": 1.0 + n % 499,
            "CTRL_XC_SP": ((n % 128) - 64) / 128}[name]


NAMES = ["GUST_T0", "WX_RHO", "WX_AREA", "CTRL_XC_SP"]


def config(tmp_path, state):
    path = tmp_path / "bridge.toml"
    path.write_text(f"""
[sim]
duration = {DURATION}
[autopilot]
listen = "127.0.0.1:0"
[gcs]
param_file = "{state / 'params.toml'}"
[gcs.rates]
winch_status = 0.0
named_values = 0.0
debug_arrays = 0.0
[gcs.signing]
key_file = "{state / 'key'}"
link_id = 5
[[gcs.endpoints]]
listen = "127.0.0.1:0"
send_to = []
""")
    return path


class Station:
    """A signed pymavlink ground station on one socket for every trial; it talks to the
    address of the bridge of the moment."""

    def __init__(self):
        self.m = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
        self.m.setup_signing(KEY, sign_outgoing=True, allow_unsigned_callback=None, link_id=2)

    def talk_to(self, address):
        # What the killed bridge sent is of no use: only the new one's messages count.
        while self.m.recv_match(blocking=False) is not None:
            pass
        # pymavlink's udpin sends to the addresses it has heard from: this one only.
        self.m.clients = {address}
        self.m.clients_last_alive = {address: time.time()}

    def recv(self, kind, timeout, where=lambda m: True, stop=lambda: False):
        end = time.monotonic() + timeout
        while time.monotonic() < end and not stop():
            m = self.m.recv_match(type=kind, blocking=True, timeout=0.05)
            if m is not None and m.get_srcComponent() == CRANE and where(m):
                return m
        return None

    def all_params(self, timeout=10.0):
        """name -> value of every parameter, by PARAM_REQUEST_LIST (asked again for what is
        missing: UDP)."""
        got, count, first = {}, None, None
        end = time.monotonic() + timeout
        while time.monotonic() < end and (count is None or len(got) < count):
            self.m.mav.param_request_list_send(1, CRANE)
            while True:
                p = self.recv("PARAM_VALUE", 0.3)
                if p is None:
                    break
                assert p._signed, p
                first = first or p
                got[p.param_id] = p.param_value
                count = p.param_count
                if len(got) == count:
                    break
        assert count is not None and len(got) == count, got
        return got, first


def read_params(path):
    """The parameter file, parsed whole (None: there is none yet)."""
    if not path.exists():
        return None
    text = path.read_text()
    assert text.startswith(HEADER + "\n") and text.endswith("\n"), repr(text)
    values = tomllib.loads(text)
    assert set(values) <= set(NAMES), values
    return values


def check_output(out):
    """Every file in the output folder: a complete run CSV, or marked incomplete by its name.
    Returns (complete, incomplete)."""
    complete, incomplete = 0, 0
    for f in sorted(out.iterdir()):
        if re.fullmatch(r"run_\d+\.csv\.tmp", f.name):
            incomplete += 1
            continue
        assert re.fullmatch(r"run_\d+\.csv", f.name), f
        text = f.read_text()
        assert text.endswith("\n"), f"{f}: cut off"
        lines = text.splitlines()
        header = lines[0].split(",")
        assert header[0] == "time" and len(header) > 10, header
        rows = [[float(v) for v in line.split(",")] for line in lines[1:]]
        assert all(len(r) == len(header) for r in rows), f
        # The whole run: the start and every step of it, on the step grid.
        assert len(rows) == RUN_ROWS + 1, (f, len(rows))
        assert all(abs(r[0] - k * STEP) < 1e-9 for k, r in enumerate(rows)), f
        complete += 1
    return complete, incomplete


def setter(station, log, stop):
    """Sets the parameters one after the other, each waiting for its acknowledgement, until
    `stop`; `log[name]` = (last acknowledged value, value in flight or None)."""
    n = 0
    while not stop():
        name = NAMES[n % len(NAMES)]
        v = value(name, n // len(NAMES) * 7 + n)
        acked, _ = log.get(name, (None, None))
        log[name] = (acked, v)
        station.m.mav.param_set_send(1, CRANE, name.encode(), v, mavlink2.MAV_PARAM_TYPE_REAL32)
        p = station.recv("PARAM_VALUE", 1.0, lambda p: p.param_id == name, stop)
        if p is None:
            return n  # the bridge is gone: this one stays in flight
        assert p.param_value == v, (name, v, p.param_value)
        log[name] = (v, None)
        n += 1
    return n


def signed_stamp(m):
    return int.from_bytes(m.get_msgbuf()[-12:-6], "little")


def test_kill_9_at_random_moments_leaves_complete_files_and_the_next_start_serves_them(fmu_path, tmp_path):
    rng = random.Random(SEED)
    state = tmp_path / "state"
    state.mkdir()
    (state / "key").write_bytes(KEY)
    cfg = config(tmp_path, state)
    station = Station()
    stamp_file = state / "key.timestamp"
    tally = {"sets": 0, "csv": 0, "csv_tmp": 0, "param_tmp": 0, "stamp_tmp": 0, "in_flight_saved": 0}
    started = time.monotonic()
    for trial in range(TRIALS + 1):
        saved = read_params(state / "params.toml")
        stamp_before = int(stamp_file.read_text()) if stamp_file.exists() else 0
        out = tmp_path / f"out_{trial}"
        bridge = Bridge(["--fmu", fmu_path, "--config", str(cfg), "--output", str(out)])
        station.talk_to(bridge.gcs_address())
        # The start succeeds, serves the file's values, signed beyond the saved timestamp.
        served, first = station.all_params()
        assert signed_stamp(first) > stamp_before
        for name in NAMES:
            if saved and name in saved:
                assert served[name] == saved[name], (trial, name, served[name], saved)
        if trial == TRIALS:
            code, log = bridge.stop()
            assert code == 0, log
            break
        # A run beside the stand-in (one run after the other, reconnecting), the station
        # setting parameters, and a SIGKILL at a random moment.
        pilot = Autopilot(bridge, cfg, "--runs", "1000000", "--connect-for", "5")
        log = {}
        done = threading.Event()
        count = []
        t = threading.Thread(target=lambda: count.append(setter(station, log, done.is_set)))
        t.start()
        time.sleep(rng.uniform(0.02, 0.5))  # the random moment of the kill, not a wait for an event
        bridge.proc.send_signal(signal.SIGKILL)
        bridge.proc.wait()
        done.set()
        t.join()
        pilot.proc.kill()
        pilot.proc.wait()
        tally["sets"] += count[0]

        after = read_params(state / "params.toml")
        for name in NAMES:
            acked, in_flight = log.get(name, (None, None))
            before = saved.get(name) if saved else None
            allowed = {acked if acked is not None else before, in_flight}
            got = after.get(name) if after else None
            assert got in allowed, (trial, name, got, allowed)
            tally["in_flight_saved"] += in_flight is not None and got == in_flight
        stamp = int(stamp_file.read_text())
        assert stamp >= stamp_before
        tally["param_tmp"] += (state / "params.toml.tmp").exists()
        tally["stamp_tmp"] += (state / "key.timestamp.tmp").exists()
        if out.exists():
            c, i = check_output(out)
            tally["csv"] += c
            tally["csv_tmp"] += i
    wall = time.monotonic() - started
    print(f"\ncrash safety: {TRIALS} kills in {wall:.1f} s; {tally}")
    # Every kind of moment was hit: saves acknowledged, runs written whole.
    assert tally["sets"] > TRIALS and tally["csv"] > TRIALS, tally
