"""motion = spatial through the FMU, driven by fmpy (docs/spatial.md §7): an oblique gust's
path is the axial gust's rotated, the planar case is the planar model, a saved state goes on
bit for bit, and what 3-D does not support is refused with a message that says why."""

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from helpers import Crane

SPATIAL = {"motion": 2, "model": 2}
# Positions of the three bodies, absolute (the cuboid's is the airship's plus its own).
PATH = ["airship.x", "airship.y", "cuboid.x", "cuboid.y", "load.x", "load.y"]


def bodies(r):
    """(x, y) of the airship, the cuboid and the load per sample: shape (n, 3, 2)."""
    a = np.stack([r["airship.x"], r["airship.y"]], axis=-1)
    c = a + np.stack([r["cuboid.x"], r["cuboid.y"]], axis=-1)
    l = np.stack([r["load.x"], r["load.y"]], axis=-1)
    return np.stack([a, c, l], axis=1)


def run(**start):
    return simulate_fmu(_fmu[0], output_interval=0.01, stop_time=60.0,
                        start_values={**SPATIAL, **start}, output=PATH + ["cable.phi", "cable.theta"])


_fmu = []


@pytest.fixture(autouse=True)
def _path(fmu_path):
    _fmu[:] = [fmu_path]


# ctrl.law: the paper's PD law (1), continuous, and the LQR (2), sampled at ctrl.period and
# held, per axis (docs/spatial.md §5, eq. 5.3).
LAWS = [1, 2]


@pytest.mark.parametrize("law", LAWS)
def test_a_40_degree_gust_gives_the_axial_path_rotated_by_40_degrees(law):
    """§7.3 through fmpy: with the sway mass equal to the surge mass and the stabiliser on, the
    40° run's positions are the 0° run's rotated by 40°, to 1e-9 of each body's peak distance
    (the fixed internal step makes both runs the same computation up to rounding)."""
    axial_run = run(**{"ctrl.law": law})
    axial = bodies(axial_run)
    psi = math.radians(40.0)
    oblique_run = run(**{"gust.direction": psi, "ctrl.law": law})
    oblique = bodies(oblique_run)
    c, s = math.cos(psi), math.sin(psi)
    rotated = np.stack([c * axial[..., 0] - s * axial[..., 1],
                        s * axial[..., 0] + c * axial[..., 1]], axis=-1)
    for k, body in enumerate(["airship", "cuboid", "load"]):
        peak = np.max(np.hypot(axial[:, k, 0], axial[:, k, 1]))
        err = np.max(np.hypot(*(oblique[:, k] - rotated[:, k]).T))
        assert peak > 0.1, body                # the gust moved it: the comparison means something
        assert err <= 1e-9 * peak, (body, err, peak)
    # The axial run stays in the plane exactly; the oblique one swings out of it by about
    # sin 40° of the axial swing (small angles: φ ≈ α sin 40°; tens of milliradians under the
    # PD law, about one under the LQR, which damps the swing harder).
    assert np.all(axial[..., 1] == 0.0)
    swing = np.max(np.abs(axial_run["cable.theta"]))
    phi = np.max(np.abs(oblique_run["cable.phi"]))
    assert abs(phi / (swing * s) - 1.0) < 0.01, (phi, swing)


def test_the_3d_run_statistics_are_the_magnitudes_of_the_sampled_path():
    """docs/spatial.md §8 through fmpy: a 40° gust, 100 s. The 3-D model observes its state at
    every 10 ms internal step, the same instants as these 10 ms output samples, so each
    statistic is computed here from the samples independently and must agree to rounding
    (1e-12 of its size): the peaks of |r_A|, |r_C|, |F_C| and of α = atan2(|a_h|, −a_z) from
    cable.theta and cable.phi, and the settling time, the band's last exit with the crossing
    interpolated linearly between the two samples around it."""
    names = ["airship.x", "airship.y", "cuboid.x", "cuboid.y", "force.FC", "force.FCy",
             "cable.theta", "cable.phi", "cable.swing", "stats.swingPeak", "stats.thetaPeak",
             "stats.xAPeak", "stats.xCPeak", "stats.FCPeak", "stats.settlingTime",
             "stats.tensionSamples", "stats.tensionMin"]
    r = simulate_fmu(_fmu[0], output_interval=0.01, stop_time=100.0,
                     start_values={**SPATIAL, "gust.direction": math.radians(40.0)}, output=names)
    end = r[-1]
    th, ph = r["cable.theta"], r["cable.phi"]
    # a = (sin θ cos φ, sin φ, −cos θ cos φ): the chord's direction (docs/spatial.md §1).
    alpha = np.arctan2(np.hypot(np.sin(th) * np.cos(ph), np.sin(ph)), np.cos(th) * np.cos(ph))
    assert np.max(np.abs(alpha - r["cable.swing"])) <= 1e-15
    expected = {
        "stats.swingPeak": np.max(alpha),
        "stats.thetaPeak": np.max(alpha),
        "stats.xAPeak": np.max(np.hypot(r["airship.x"], r["airship.y"])),
        "stats.xCPeak": np.max(np.hypot(r["cuboid.x"], r["cuboid.y"])),
        "stats.FCPeak": np.max(np.hypot(r["force.FC"], r["force.FCy"])),
    }
    for name, want in expected.items():
        assert want > 0.0 and abs(end[name] - want) <= 1e-12 * want, (name, end[name], want)
    band = math.radians(0.5)
    last = np.nonzero(alpha > band)[0][-1]
    assert 0 < last < len(alpha) - 1, "the swing leaves the band and settles"
    t = r["time"]
    f = (alpha[last] - band) / (alpha[last] - alpha[last + 1])
    settle = t[last] + f * (t[last + 1] - t[last])
    assert abs(end["stats.settlingTime"] - settle) <= 1e-9, (end["stats.settlingTime"], settle)
    # The crane's tension distribution every 0.05 s from t = 0 to 100 s, both ends included.
    assert end["stats.tensionSamples"] == 2001
    assert 400.0 < end["stats.tensionMin"] < 500.0


@pytest.mark.parametrize("law", LAWS)
def test_the_axial_gust_in_3d_is_the_planar_full_model(law):
    """§7.1 through fmpy: ψ_g = 0 with no out-of-plane state gives the planar full model's
    trajectory (its adaptive stepper held to 1e-13 with 10 ms steps at most) to 1e-9 of each
    output's peak; the 3-D model's own accuracy at its 10 ms step is about 3e-11 of the peaks.
    With the LQR both models sample at the same instants and hold F_C between them: the same
    number of updates, and the same F_C."""
    names = ["airship.x", "cuboid.x", "cable.theta", "load.x", "force.FC"]
    spatial = simulate_fmu(_fmu[0], output_interval=0.01, stop_time=100.0,
                           start_values={**SPATIAL, "ctrl.law": law},
                           output=names + ["force.FCy", "ctrl.updates"])
    planar = simulate_fmu(_fmu[0], output_interval=0.01, stop_time=100.0,
                          start_values={"model": 2, "solver.tolerance": 1e-13,
                                        "solver.maxStep": 0.01, "ctrl.law": law},
                          output=names + ["ctrl.updates"])
    for n in names:
        peak = np.max(np.abs(planar[n]))
        assert peak > 0.0, n
        assert np.max(np.abs(spatial[n] - planar[n])) <= 1e-9 * peak, n
    assert np.all(spatial["force.FCy"] == 0.0)
    assert np.array_equal(spatial["ctrl.updates"], planar["ctrl.updates"])
    assert spatial["ctrl.updates"][-1] == (10001 if law == 2 else 0)


def test_a_spatial_state_restores_and_goes_on_bit_for_bit(fmu_path):
    """fmi2GetFMUstate / serialize / deserialize / fmi2SetFMUstate with motion = spatial: the
    restored instance goes on exactly as the one it was taken from, y motion included."""
    names = ["airship.y", "cuboid.y", "cable.phi", "cable.delta2", "load.y", "cable.theta"]
    a = Crane(fmu_path, name="a")
    a.start(motion=2, model=2, gust__direction=0.6)
    for _ in range(2500):
        a.step(0.01)
    blob = a.fmu.serializeFMUstate(a.fmu.getFMUstate())
    b = Crane(fmu_path, name="b")
    b.start(motion=2, model=2, gust__direction=0.6)
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
    b.t = a.t
    for _ in range(500):
        a.step(0.01)
        b.step(0.01)
    ya, yb = a.get(names), b.get(names)
    assert np.abs(ya[0]) > 1e-3                # the gust moved the airship sideways
    assert ya.tobytes() == yb.tobytes()
    a.fmu.terminate(); a.fmu.freeInstance()
    b.fmu.terminate(); b.fmu.freeInstance()


@pytest.mark.parametrize("start, words", [
    ({"motion": 2}, ["model = full", "3-D analogue"]),
    ({**SPATIAL, "ctrl.law": 4}, ["ctrl.law = pd, lqr or lqr_scheduled", "MPC"]),
    ({**SPATIAL, "hoist.target": 12.0}, ["hoist.target = cable.length"]),
])
def test_what_3d_does_not_support_is_refused_with_the_reason(fmu_path, start, words):
    """The paper's reduced model has no unique 3-D analogue (§4), and the MPC and the hoist are
    planar in this release: initialisation fails with fmi2Error and the log says why."""
    log = []
    crane = Crane(fmu_path, log=log)
    with pytest.raises(Exception):
        crane.start(**{k.replace(".", "__"): v for k, v in start.items()})
    text = " ".join(m for _, _, m in log)
    for w in words:
        assert w in text, text
    assert any(status == 3 for status, _, _ in log)   # fmi2Error, not fmi2Fatal

