"""crane-bridge in real-time mode, driven by pymavlink over UDP loopback.

A small pymavlink "autopilot" sends ACTUATOR_OUTPUT_STATUS (two command levels, then silence)
to the bridge's real-time port and WIND_COV to its weather endpoint, and listens to the sensor
messages the bridge sends back. The bridge must track the commands step by step, turn the wind
into the drag-law force, and fall back to zero thrust once the commands are stale.
"""

import json
import os
import time

import numpy as np

os.environ["MAVLINK20"] = "1"  # before importing mavutil: MAVLink 2 framing
os.environ["MAVLINK_DIALECT"] = "common"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from bridge_process import Bridge  # noqa: E402

CONFIG = """
mode = "realtime"
[sim]
duration = 5.0
[realtime]
listen = "127.0.0.1:0"
rate = 100.0
[weather]
listen = "127.0.0.1:0"
[thrust]
stale_after = 0.5
"""

# The drag law's defaults (bridge.toml): F = 0.5 rho C_d A |v| v.
RHO, CD, AREA = 1.225, 0.3, 60.0


def test_real_time_mode_tracks_actuator_commands_and_falls_back_when_they_go_stale(fmu_path, tmp_path):
    # A ground station watches: the stale commands are a failsafe it must see.
    station = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
    gcs_port = station.port.getsockname()[1]
    config = tmp_path / "realtime.toml"
    config.write_text(CONFIG + f'[[gcs.endpoints]]\nlisten = "127.0.0.1:0"\nsend_to = ["127.0.0.1:{gcs_port}"]\n')
    out, stats = tmp_path / "out", tmp_path / "stats.json"
    bridge = Bridge(["--fmu", fmu_path, "--config", str(config), "--output", str(out), "--stats", str(stats)])
    rt = bridge.address("real-time link listening on udp ")
    wx = bridge.address("weather endpoint listening on udp ")

    pilot = mavutil.mavlink_connection(f"udpout:{rt[0]}:{rt[1]}", source_system=1, source_component=1)
    weather = mavutil.mavlink_connection(f"udpout:{wx[0]}:{wx[1]}", source_system=1, source_component=158)
    plan = [(1.2, 0.3), (2.5, -0.2)]  # until wall time s since start: actuator[0]
    start = time.monotonic()
    sensors, seen = [], []
    while True:
        now = time.monotonic() - start
        if now >= plan[-1][0]:
            break
        level = next(u for until, u in plan if now < until)
        act = [0.0] * 32
        act[0] = level
        t_us = int(now * 1e6)
        pilot.mav.actuator_output_status_send(t_us, 8, act)  # PX4: `active` = outputs in use
        weather.mav.wind_cov_send(t_us, 3.0, 0.0, 0.0, 0.1, 0.1, 488.0, 0.3, 0.3)
        while (m := pilot.recv_match(blocking=False)) is not None:
            if m.get_type() == "HIL_SENSOR":
                sensors.append(m)
        while (m := station.recv_match(blocking=False)) is not None:
            seen.append(m)
        time.sleep(0.02)
    # Silence: the bridge goes on alone until its 5 s are up.
    end = time.monotonic() + 30
    while bridge.proc.poll() is None and time.monotonic() < end:
        while (m := station.recv_match(blocking=False)) is not None:
            seen.append(m)
        time.sleep(0.02)
    code, log = bridge.wait()
    assert code == 0, log
    while (m := station.recv_match(blocking=False)) is not None:
        seen.append(m)
    texts = [m.text for m in seen if m.get_type() == "STATUSTEXT"]
    assert "Thrust commands stale: thrust 0" in texts, texts
    assert any(m.get_type() == "HEARTBEAT" and m.system_status == mavlink2.MAV_STATE_CRITICAL for m in seen)

    # The bridge answered with PX4's sensor stream, to the sender's address.
    assert len(sensors) > 100, f"only {len(sensors)} HIL_SENSOR"
    # The accelerometer reads -g plus the default sensor noise ([sensors] noise = true): per
    # sample white sigma 1.7e-3 m/s^2/sqrt(Hz) * sqrt(100 Hz) = 0.017 plus a bias of sigma 0.01,
    # together 0.020 m/s^2. 6 sigma = 0.12 bounds every sample (a chance failure 2e-9 per
    # sample); the mean of n samples within 6 * 0.020 / sqrt(n) of -g - bias, and the bias
    # within 5 sigma: |mean + 9.81| < 0.05 + 0.12 / sqrt(n). And the samples are not all equal.
    zacc = [m.zacc for m in sensors]
    assert all(abs(z + 9.81) < 0.12 for z in zacc), (min(zacc), max(zacc))
    assert abs(sum(zacc) / len(zacc) + 9.81) < 0.05 + 0.12 / len(zacc) ** 0.5
    assert len(set(zacc)) > len(zacc) // 2
    stamps = [m.time_usec for m in sensors]
    assert stamps == sorted(stamps) and stamps[-1] > stamps[0]

    data = np.genfromtxt(out / "run_1.csv", delimiter=",", names=True)
    t, fa, gust = data["time"], data["forceFA"], data["forcegust"]
    assert len(t) == 501
    levels = {round(500 * u, 3) for _, u in plan}  # 150 N and -100 N
    seen = [round(float(f), 3) for f in fa]
    # Each command level appears, in order, for about as long as it was sent.
    first = [i for i, f in enumerate(seen) if f == 150.0]
    second = [i for i, f in enumerate(seen) if f == -100.0]
    assert first and second and max(first) < min(second), sorted(set(seen))
    assert abs(len(first) / 100 - 1.2) < 0.4, len(first)
    assert set(seen) <= levels | {0.0}, sorted(set(seen))
    # The last command is held for stale_after = 0.5 s, then thrust is zero to the end.
    assert abs(len(second) / 100 - (1.3 + 0.5)) < 0.4, len(second)
    stale_from = t[max(second)]
    assert abs(stale_from - (2.5 + 0.5)) < 0.4, stale_from
    assert np.all(fa[t > stale_from] == 0.0) and (t > stale_from).sum() > 100
    # The wind became the drag-law force (held after the source stopped).
    want = 0.5 * RHO * CD * AREA * 3.0 * 3.0
    assert abs(gust[-1] - want) < 1e-9 * want, (gust[-1], want)

    s = json.loads(stats.read_text())
    assert s["stale_commands"] == 1
    assert s["steps"] == 500
    assert "overruns" in s
    assert "no thruster command" in log
    assert s["messages_in"]["ACTUATOR_OUTPUT_STATUS"] > 50
    assert s["messages_in"]["WIND_COV"] > 50
