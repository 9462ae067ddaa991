"""External thrusters and crane: the paper's PD law computed by the master from the outputs
and held between communication points converges to the internal run with the step (first
order, as the zero-order hold predicts)."""

import numpy as np

from conftest import reference
from helpers import Crane

GAINS = dict(kpA=200.0, kvA=200.0, kpT=200.0, kvT=150.0, kpD=200.0, kvD=150.0, kpC=100.0, kvC=100.0)
STATE = ["airship.x", "airship.v", "cuboid.x", "cuboid.v", "cable.theta", "cable.omega",
         "cable.delta", "cable.deltaDot"]


def theta_trace(fmu_path, h, external):
    c = Crane(fmu_path)
    if external:
        c.start(ctrl__airshipInternal=False, ctrl__craneInternal=False)
    else:
        c.start()
    n = round(100.0 / h)
    every = round(0.04 / h)
    thetas = []
    vr_in = [c.vr("in.FA"), c.vr("in.FC")]
    for k in range(n):
        if external:
            xa, va, xc, vc, th, om, de, dd = c.get(STATE)
            g = GAINS
            fa = -g["kpA"] * xa - g["kvA"] * va
            fc = (g["kpT"] * th + g["kvT"] * om + g["kpD"] * de + g["kvD"] * dd) - g["kpC"] * xc - g["kvC"] * vc
            c.fmu.setReal(vr_in, [fa, fc])
        c.step(h)
        if (k + 1) % every == 0:
            thetas.append(c.get(["cable.theta"])[0])
    c.free()
    return np.array(thetas)


def test_external_pd_converges_to_the_internal_law_at_first_order(fmu_path):
    steps = [0.04, 0.02, 0.01, 0.005]
    internal = theta_trace(fmu_path, 0.005, external=False)
    errors = [np.max(np.abs(theta_trace(fmu_path, h, external=True) - internal)) for h in steps]
    order = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    print("max |theta error| per step:", dict(zip(steps, errors)), "fitted order", order)
    assert all(e > 0 for e in errors)
    assert order >= 0.8, (errors, order)
    # And the error is of the size of the hold's delay: the hold delays the forces by h/2 on
    # average and the trajectory lags by up to about h (measured: 0.98 h), and a trajectory that
    # lags by tau differs from itself by at most tau max|theta'|. The bound is 1.5 h max|theta'|,
    # max|theta'| = 0.0212 rad/s from the reference: 3.2e-4 rad at 10 ms (the error is 2.1e-4).
    omega = np.max(np.abs(reference("default_reduced.csv")["theta_dot"]))
    for h, e in zip(steps, errors):
        assert e <= 1.5 * h * omega, (h, e, 1.5 * h * omega)
