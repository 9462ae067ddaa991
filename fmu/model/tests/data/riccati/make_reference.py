#!/usr/bin/env python3
"""Reference solutions for fmu/model/tests/riccati.rs (docs/control-riccati.md).

Reads problems.json (written by the Rust test `export_problems`: the crane's A, B at 15 m and 5 m
and a small generic problem) and writes, for each problem NAME, with scipy:

  NAME.care_p.csv, NAME.care_k.csv  solve_continuous_are(A, B, Q, R), K = R^-1 B^T P
  NAME.zoh_ad.csv, NAME.zoh_bd.csv  cont2discrete((A, B, I, 0), dt, method='zoh')
  NAME.dare_p.csv, NAME.dare_k.csv  solve_discrete_are(Ad, Bd, Q, R), K = (R + Bd^T P Bd)^-1 Bd^T P Ad

Values are written with 17 significant digits (round trip). Run from anywhere:

  python3 -m venv venv && venv/bin/pip install numpy scipy
  venv/bin/python fmu/model/tests/data/riccati/make_reference.py
"""

import json
import pathlib

import numpy as np
import scipy
import scipy.linalg as sl
import scipy.signal as ss

HERE = pathlib.Path(__file__).resolve().parent


def write(name, m, what):
    m = np.atleast_2d(m)
    header = f"# {what}; numpy {np.__version__}, scipy {scipy.__version__}\n"
    body = "\n".join(",".join(f"{v:.17g}" for v in row) for row in m)
    (HERE / name).write_text(header + body + "\n")


def main():
    problems = json.loads((HERE / "problems.json").read_text())
    for p in problems:
        n = p["name"]
        a, b, q, r = (np.array(p[k], dtype=float) for k in "abqr")
        dt = float(p["dt"])

        pc = sl.solve_continuous_are(a, b, q, r)
        kc = np.linalg.solve(r, b.T @ pc)
        write(f"{n}.care_p.csv", pc, "scipy.linalg.solve_continuous_are P")
        write(f"{n}.care_k.csv", kc, "K = R^-1 B^T P")

        ad, bd, *_ = ss.cont2discrete((a, b, np.eye(a.shape[0]), np.zeros(b.shape)), dt, method="zoh")
        write(f"{n}.zoh_ad.csv", ad, f"scipy.signal.cont2discrete zoh Ad, dt = {dt}")
        write(f"{n}.zoh_bd.csv", bd, f"scipy.signal.cont2discrete zoh Bd, dt = {dt}")

        pd = sl.solve_discrete_are(ad, bd, q, r)
        kd = np.linalg.solve(r + bd.T @ pd @ bd, bd.T @ pd @ ad)
        write(f"{n}.dare_p.csv", pd, "scipy.linalg.solve_discrete_are P (on the Ad, Bd above)")
        write(f"{n}.dare_k.csv", kd, "K = (R + Bd^T P Bd)^-1 Bd^T P Ad")
        print(n, "done")


if __name__ == "__main__":
    main()
