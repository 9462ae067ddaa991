"""Writes the fuzz targets' seed corpora (fuzz/corpus/<target>/) from real traffic and real files.

    python fuzz/seeds/make_seeds.py   # needs pymavlink and fmpy, and target/fmu/*.fmu packaged

- framer: frames as pymavlink writes them (a ground station, the stand-in autopilot's messages),
  MAVLink 1 and 2, signed with the fuzz key, several per datagram, with garbage between;
- config: bridge/bridge.toml, the PX4 preset, `--set` lines as the docs give them, a saved
  parameter file as crane-bridge writes it;
- fmu_state: states fmpy serializes from the packaged FMU (t = 0, 25 s, while hoisting) and the
  release-before-hoisting state of fmu/tests/data;
- model_description: both packaged modelDescription.xml files, cut to their first variables
  (the whole files are ~100 KB; the readers' code is the same for every variable);
- geometry: G1, G2 and Table 2 as printed, in TOML and JSON;
- scenario: bridge/scenarios/*.toml and the same in JSON.
The structured targets (signing, gcs_requests) read the fuzzer's own encoding: their seeds are a
minimised corpus of a first run, not written here.
"""

import json
import os
import shutil
import sys
import tomllib
import zipfile
import xml.etree.ElementTree as ET

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mav2  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CORPUS = os.path.join(ROOT, "fuzz", "corpus")
KEY = bytes([0x5A] * 32)  # crane_fuzz::KEY


def out(target, name, data):
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


class Buf:
    def write(self, b):
        pass


def link(signed=False, v1=False, src=255, comp=190):
    m = mav2.MAVLink(Buf(), srcSystem=src, srcComponent=comp)
    if v1:
        m.WIRE_PROTOCOL_VERSION = "1.0"
    if signed:
        m.signing.secret_key = KEY
        m.signing.link_id = 0
        m.signing.timestamp = 400_000_000_000  # 2016: the crate's field is 48 bits of 10 µs
        m.signing.sign_outgoing = True
    return m


def frames():
    gs = link()
    ap = link(src=1, comp=1)
    msgs = {
        "heartbeat": gs.heartbeat_encode(6, 8, 0, 0, 4),
        "param_request_list": gs.param_request_list_encode(1, 169),
        "param_request_read": gs.param_request_read_encode(1, 169, b"CTRL_KP_THETA", -1),
        "param_set": gs.param_set_encode(1, 169, b"CTRL_KP_THETA", 1.5, 9),
        "command_long_winch": gs.command_long_encode(1, 169, 42600, 0, 1, 4, 2.0, 0.5, 0, 0, 0),
        "command_long_interval": gs.command_long_encode(1, 169, 511, 0, 245, 100000, 0, 0, 0, 0, 0),
        "command_long_request": gs.command_long_encode(1, 169, 512, 0, 148, 0, 0, 0, 0, 0, 0),
        "command_int": gs.command_int_encode(1, 169, 0, 42600, 0, 0, 1, 4, 0, 0, 0, 0, 0),
        "hil_actuator_controls": ap.hil_actuator_controls_encode(42, [0.1] * 16, 1, 0),
        "hil_sensor": ap.hil_sensor_encode(1000, 0.1, 0.2, -9.8, 0, 0, 0, 0.2, 0, 0.4, 1013, 0, 0, 20, 0x1FFF, 0),
        "hil_gps": ap.hil_gps_encode(1000, 3, 434000000, 53000000, 10000, 100, 100, 0, 0, 0, 0, 0, 10),
    }
    out_frames = {}
    for name, m in msgs.items():
        out_frames[name] = bytes(m.pack(gs if not name.startswith("hil") else ap))
    signer = link(signed=True)
    for name in ("heartbeat", "param_set", "command_long_winch"):
        out_frames[name + "_signed"] = bytes(msgs[name].pack(signer))
    v1 = link(v1=True)
    out_frames["heartbeat_v1"] = bytes(v1.heartbeat_encode(6, 8, 0, 0, 4).pack(v1))
    return out_frames


def framer_seeds():
    fs = frames()
    for name, b in fs.items():
        for flags in (0, 1, 2):
            out("framer", f"{name}_{flags}", bytes([flags, 255]) + b)
    # One datagram of several frames with garbage and a bogus long header between, read 7
    # bytes at a time.
    mix = b"\x01\x02" + fs["heartbeat"] + b"\xfd\xff\x00" + fs["param_set_signed"] + fs["heartbeat_v1"] + b"\x00"
    out("framer", "mixed_1", bytes([1, 7]) + mix)
    out("framer", "mixed_3", bytes([3, 1]) + mix)


def config_seeds():
    for path in ("bridge/bridge.toml", "bridge/presets/px4-cloudship.toml"):
        with open(os.path.join(ROOT, path), "rb") as f:
            out("config", "file_" + os.path.basename(path), b"\x00" + f.read())
    sets = [
        "mode=realtime\nrealtime.rate=250",
        'fmu.parameters."gust.A"=150\nsim.duration=20',
        "gcs.enabled=true\ngcs.system_id=1\ngcs.rates.winch_status=5",
        "thrust.channels=[{ index = 1, newtons = 9.0 }]",
        '[[gcs.endpoints]]\nlisten = "127.0.0.1:14600"',
    ]
    for i, s in enumerate(sets):
        out("config", f"set_{i}", b"\x01" + s.encode())
    saved = (
        "# Crane parameters set from a ground station (crane-bridge).\n"
        "CTRL_KP_THETA = 1.5\n"
        "CTRL_XC_SP = 0.25\n"
        "HOIST_V_MAX = 0.4\n"
    )
    out("config", "param_file", b"\x02" + saved.encode())
    out("config", "param_file_bad", b"\x02" + b"NO_SUCH = 1\nCTRL_KP_THETA = -1e300\n")


def fmu_state_seeds():
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    shutil.copy(os.path.join(ROOT, "fmu/tests/data/state_layout1.bin"), os.path.join(CORPUS, "fmu_state", "layout1"))
    path = os.path.join(ROOT, "target/fmu/CraneAirship.fmu")
    md = fmpy.read_model_description(path)
    unzipped = fmpy.extract(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="seeds")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()

    def save(name):
        s = fmu.getFMUState()
        out("fmu_state", name, bytes(fmu.serializeFMUState(s)))
        fmu.freeFMUState(s)

    save("t0")
    t = 0.0
    for _ in range(2500):
        fmu.doStep(t, 0.01)
        t += 0.01
    save("t25")
    fmu.setReal([vr["hoist.target"]], [20.0])
    for _ in range(300):
        fmu.doStep(t, 0.01)
        t += 0.01
    save("hoisting")
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)


def model_description_seeds():
    for fmu, name, keep in (("CraneAirship.fmu", "fmi2", 16), ("CraneAirship-fmi3.fmu", "fmi3", 16)):
        with zipfile.ZipFile(os.path.join(ROOT, "target/fmu", fmu)) as z:
            text = z.read("modelDescription.xml")
        root = ET.fromstring(text)
        units = root.find("UnitDefinitions")
        if units is not None:
            for u in list(units)[6:]:
                units.remove(u)
        variables = root.find("ModelVariables")
        kept = 0
        for v in list(variables):
            dims = v.find("Dimension") is not None
            causality = v.get("causality", "local")
            if causality in ("parameter", "input") and (kept < keep or dims and kept < keep + 3):
                kept += 1
            else:
                variables.remove(v)
        structure = root.find("ModelStructure")
        for e in list(structure):
            structure.remove(e)
        out("model_description", name, ET.tostring(root, encoding="UTF-8", xml_declaration=True))
    out("model_description", "no_version", b'<fmiModelDescription modelName="x"/>')


G1 = {
    "frame": [[-7.224, -5.359, 5.468], [-7.435, -5.058, 5.477], [-7.425, 5.196, 5.486], [-7.210, 5.497, 5.495],
              [7.139, 5.463, 5.481], [7.440, 5.158, 5.494], [7.415, -5.089, 5.481], [7.113, -5.388, 5.492]],
    "platform": [[0.500, -0.507, 0.555], [-0.488, 0.361, 0.554], [-0.500, -0.260, 0.555], [0.503, 0.342, 0.548],
                 [-0.500, 0.507, 0.555], [0.497, -0.353, 0.554], [0.499, 0.260, 0.549], [-0.503, -0.342, 0.548]],
    "drum_radius": [1.0] * 8,
    "inertia": [9.208333333333334, 9.208333333333334, 8.333333333333334],
    "t_min": 10.0,
    "t_max": 5000.0,
    "home": [0.0, 0.0, 2.5],
}


def to_toml(d):
    lines = []
    for k, v in d.items():
        lines.append(f"{k} = {json.dumps(v)}")
    return "\n".join(lines) + "\n"


def geometry_seeds():
    g2 = json.loads(json.dumps(G1))
    for i, z in ((0, -0.555), (2, -0.555), (4, -0.555), (6, -0.549)):
        g2["platform"][i][2] = z
    printed = json.loads(json.dumps(G1))
    printed["frame"][0][2] = -5.468
    printed["platform"][7] = [0.499, 0.260, 0.549]
    for name, g in (("g1", G1), ("g2", g2), ("as_printed", printed)):
        out("geometry", name + ".toml", b"\x00" + to_toml(g).encode())
        out("geometry", name + ".json", b"\x01" + json.dumps(g).encode())


def scenario_seeds():
    d = os.path.join(ROOT, "bridge/scenarios")
    for f in sorted(os.listdir(d)):
        with open(os.path.join(d, f), "rb") as fh:
            text = fh.read()
        out("scenario", f, b"\x00" + text)
        out("scenario", f.replace(".toml", ".json"), b"\x01" + json.dumps(tomllib.loads(text.decode())).encode())


if __name__ == "__main__":
    os.makedirs(os.path.join(CORPUS, "fmu_state"), exist_ok=True)
    framer_seeds()
    config_seeds()
    fmu_state_seeds()
    model_description_seeds()
    geometry_seeds()
    scenario_seeds()
    print("seeds written to", CORPUS, file=sys.stderr)
