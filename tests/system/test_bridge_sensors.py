"""The bridge's sensor messages while the airship moves, decoded by pymavlink and checked against
the run's own record (airship.a, airship.v, airship.x at every 4 ms step) through the formulas of
docs/bridge.md written out here, not through the bridge's inverse functions.

A small lockstep autopilot in Python connects to the bridge's `autopilot.listen` over TCP, sends
a HEARTBEAT and answers every HIL_SENSOR with HIL_ACTUATOR_CONTROLS (LOCKSTEP flag, mode 129 =
SAFETY_ARMED | CUSTOM_MODE_ENABLED) whose controls[0] follows a fixed schedule: full forward, then
full reverse, so the airship accelerates, moves forward, brakes and backs up. Sensor noise is off:
the messages are the exact values. The accelerometer's gravity is the FMU's `g`: its start value
from modelDescription.xml, or the one the config sets in `[fmu.parameters]`.
"""

import csv
import math
import os

os.environ["MAVLINK20"] = "1"  # before importing mavutil: MAVLink 2 framing
os.environ["MAVLINK_DIALECT"] = "common"
import pytest  # noqa: E402
from fmpy import read_model_description  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from bridge_process import Bridge  # noqa: E402

STEP_US = 4000
CLOCK_START_US = 1_000_000
STEPS = 1500                 # 6 s
FORWARD_STEPS = 625          # 2.5 s of controls[0] = +1, then -1
NEWTONS = 1000.0
HOME_LAT, HOME_LON, ALTITUDE = 47.397742, 8.545594, 488.0
R_EARTH = 6378137.0          # WGS-84 equatorial radius, m
F32_HALF_ULP = 2.0 ** -24    # relative rounding of a double to the nearest f32

CONFIG = f"""
[autopilot]
listen = "127.0.0.1:0"
[sim]
duration = {STEPS * STEP_US / 1e6}
startup_wait = 10.0
[site]
heading = {{heading}}
[fmu.parameters]
# A 1000 N bang-bang on the airship swings the load beyond what the crane's default 1.5 m stroke
# can hold (docs/control.md §3): this test is about the sensors, so the crane gets the stroke its
# workspace allows (6.3 m at 300 N).
"ctrl.xcMax" = 6.0
{{parameters}}
[sensors]
noise = false
gps_rate = 50.0
[thrust]
channels = [{{{{ index = 0, newtons = {NEWTONS}, zero = 0.0, full = 1.0 }}}}]
[gcs]
enabled = false
"""


def control(k):
    return 1.0 if k < FORWARD_STEPS else -1.0


def fly(bridge):
    """The lockstep client: answers each HIL_SENSOR; returns {time_usec: HIL_SENSOR} and
    {time_usec: HIL_GPS} as pymavlink decoded them, and the bridge's exit code and log."""
    host, port = bridge.autopilot_address()
    link = mavutil.mavlink_connection(f"tcp:{host}:{port}", source_system=1, source_component=1)
    link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_AIRSHIP, mavutil.mavlink.MAV_AUTOPILOT_PX4, 129, 0, 4)
    sensors, gps = {}, {}
    try:
        while len(sensors) < STEPS:
            m = link.recv_match(type=["HIL_SENSOR", "HIL_GPS"], blocking=True, timeout=20)
            assert m is not None, f"no sensor message after {len(sensors)} steps:\n{bridge.log()}"
            if m.get_type() == "HIL_GPS":
                gps[m.time_usec] = m
                continue
            k = (m.time_usec - CLOCK_START_US) // STEP_US
            sensors[m.time_usec] = m
            controls = [0.0] * 16
            controls[0] = control(k)
            link.mav.hil_actuator_controls_send(m.time_usec, controls, 129,
                                                mavutil.mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP)
        # The last reply ends the run: the bridge exits (--exit-when-done) with the link open.
        code, log = bridge.wait()
    finally:
        link.close()
    return sensors, gps, code, log


def record(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {name: [float(r[name]) for r in rows] for name in rows[0]}


def start_value(fmu_path, name):
    """A variable's start value in the FMU's modelDescription.xml."""
    v = next(v for v in read_model_description(fmu_path).modelVariables if v.name == name)
    return float(v.start)


# The FMU's own g, then one the config sets (a gravity other than the default).
@pytest.mark.parametrize("heading, g", [(0.0, None), (30.0, 9.5)])
def test_accelerometer_and_gps_while_moving_follow_the_recorded_state(fmu_path, tmp_path, heading, g):
    gravity = start_value(fmu_path, "g") if g is None else g
    config = tmp_path / "bridge.toml"
    config.write_text(CONFIG.format(heading=heading, parameters="" if g is None else f"g = {g}"))
    out = tmp_path / "out"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(config), "--output", str(out), "--exit-when-done"])
    sensors, gps, code, log = fly(bridge)
    assert code == 0, log
    assert "Lockstep from now on" in log, log
    rec = record(out / "run_1.csv")
    t, x, v, a, fa = (rec[n] for n in ("time", "airship.x", "airship.v", "airship.a", "force.FA"))
    assert len(t) == STEPS + 1
    # The record is this client's run: row k + 1 holds the thrust it sent for step k.
    assert all(fa[k + 1] == NEWTONS * control(k) for k in range(STEPS))
    # The airship really moved: forward, then backwards, accelerating both ways.
    assert max(v) > 4.0 and min(v) < -1.0 and max(x) > 10.0, (max(v), min(v), max(x))
    assert max(a) > 1.5 and min(a) < -1.5, (max(a), min(a))

    psi = math.radians(heading)
    # HIL_SENSOR at time_usec = 1 s + k step carries the state of row k (time k step).
    assert sorted(sensors) == [CLOCK_START_US + k * STEP_US for k in range(STEPS)]
    for stamp, m in sensors.items():
        k = (stamp - CLOCK_START_US) // STEP_US
        assert abs(t[k] - k * STEP_US * 1e-6) < 1e-9
        # Specific force in body FRD: level flight along the body x axis, whatever the heading.
        want = (a[k], 0.0, -gravity)
        got = (m.xacc, m.yacc, m.zacc)
        for g, w in zip(got, want):
            assert abs(g - w) <= abs(w) * F32_HALF_ULP, (k, got, want)
        assert (m.xgyro, m.ygyro, m.zgyro) == (0.0, 0.0, 0.0)

    # HIL_GPS at 50 Hz on the same clock: one fix every 5 steps, stamped like the HIL_SENSOR
    # it was sent with.
    assert len(gps) == STEPS // 5 and set(gps) <= set(sensors), (len(gps), sorted(gps)[:3])
    backwards = 0
    for stamp, m in gps.items():
        k = (stamp - CLOCK_START_US) // STEP_US
        north, east = x[k] * math.cos(psi), x[k] * math.sin(psi)
        vn, ve = v[k] * math.cos(psi), v[k] * math.sin(psi)
        # cm/s, rounded: within half a unit of the exact value.
        assert abs(m.vn - 100 * vn) <= 0.5 + 1e-9, (k, m.vn, vn)
        assert abs(m.ve - 100 * ve) <= 0.5 + 1e-9, (k, m.ve, ve)
        assert m.vd == 0
        assert abs(m.vel - 100 * abs(v[k])) <= 0.5 + 1e-9, (k, m.vel, v[k])
        # Course over ground, cdeg: the heading moving forward, its reverse backwards.
        course = heading + (180.0 if v[k] < 0 else 0.0)
        assert m.cog == round(100 * course) % 36000, (k, m.cog, v[k])
        backwards += v[k] < 0
        # 1e-7 deg, rounded; equirectangular about home on a sphere of the WGS-84 radius.
        lat = HOME_LAT + math.degrees(north / R_EARTH)
        lon = HOME_LON + math.degrees(east / (R_EARTH * math.cos(math.radians(HOME_LAT))))
        assert abs(m.lat - 1e7 * lat) <= 0.5 + 1e-6, (k, m.lat, 1e7 * lat)
        assert abs(m.lon - 1e7 * lon) <= 0.5 + 1e-6, (k, m.lon, 1e7 * lon)
        assert m.alt == round(ALTITUDE * 1000)
        assert m.fix_type == 3
    assert backwards > 20, "the course reversal was exercised"
