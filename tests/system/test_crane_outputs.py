"""The crane's cable outputs of the FMU over the paper's gust scenario, read by fmpy."""

import numpy as np
from fmpy import simulate_fmu


def test_tensions_stay_feasible_and_winches_follow_the_cuboid(fmu_path):
    names = (["cdpm.status", "cdpm.residual", "cdpm.minTensionMargin", "cuboid.a", "cable.tension"]
             + [f"winch[{i}].qDdot" for i in range(1, 9)] + [f"winch[{i}].tension" for i in range(1, 9)])
    r = simulate_fmu(fmu_path, output_interval=0.01, stop_time=100.0, output=names)
    assert np.all(r["cdpm.status"] == 0)
    assert np.max(r["cdpm.residual"]) <= 1e-9
    assert np.min(r["cdpm.minTensionMargin"]) > 0
    tensions = np.array([r[f"winch[{i}].tension"] for i in range(1, 9)])
    assert np.all((tensions >= 10.0 - 1e-6) & (tensions <= 5000.0 + 1e-6))
    # CDPM.md 7: accelerating forward, rear winches (1-4) pay out and front ones (5-8) reel in.
    a = r["cuboid.a"]
    moving = np.abs(a) > 0.05
    assert moving.sum() > 50
    qdd = np.array([r[f"winch[{i}].qDdot"] for i in range(1, 9)])[:, moving]
    forward = a[moving] > 0
    for i in range(8):
        rear = i < 4
        assert np.all((qdd[i] > 0) == (forward == rear)), f"winch {i + 1}"
    # The hoisting cable carries about the hanging weight (40 kg load, 22.5 kg of cable).
    assert np.allclose(r["cable.tension"], 62.5 * 9.81, rtol=0.05)
