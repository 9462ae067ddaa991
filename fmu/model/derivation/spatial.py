"""Derivation of the spatial (3-D) model (docs/spatial.md) with sympy, and the check data of the code.

Coordinates X = (x_A, y_A, x_C, y_C, theta, phi, delta1, delta2) at a fixed hanging length l.

This script
1. builds the kinematics of docs/spatial.md §1-§2 directly: the chord a(theta, phi), the transverse
   frame b1, b2, the deflection w = z^2 (delta1 b1 + delta2 b2), the foreshortening, the cable
   points, the load centre p(l) + r_L p_z(l) and the load's rotation 1/2 I_L |t'|^2 with the end
   tangent t; T is truncated to total degree <= 2 in (delta1, delta2, delta1', delta2'); V and the
   Rayleigh function F_R = 1/2 k_e EI int |(w_zz')_perp|^2 follow;
2. checks that the closed forms the code uses (fmu/model/src/spatial/mod.rs, docs/spatial.md §3,
   written with the coefficients a0 ... a11, K_ff, G_ff, G_rf, G_rr, B44 of docs/model-equations.md
   §4) are T, V, F_R
   exactly (symbolically, by exact reduction modulo sin^2 + cos^2 = 1; and at random states in
   30-digit arithmetic, a guard on that reduction), and that T is exactly quadratic in X';
   being the same functions, they give the same Lagrange equations, so steps 3 and 4 work on the
   code's forms (far smaller than the kinematics' expansion, and what the Rust code evaluates);
3. checks the planar reduction: at phi = delta2 = y_A = y_C = 0 (with their rates and accelerations)
   the rows of y_A, y_C, phi, delta2 of Lagrange's equations vanish identically, and the rows of
   x_A, x_C, theta, delta1 are the planar full model's (docs/model-equations.md §5: its M, V and
   B44), symbolically;
4. writes the check data: `python3 spatial.py OUT.csv` evaluates M(X), T, V, F_R and the bias
   b = d/dt(dT/dX')|_{X''=0} - dT/dX + dV/dX + dF_R/dX' (so M X'' = tau - b) at 100 random states
   per cuboid-energy convention with 30-digit arithmetic, for fmu/model/tests/spatial.rs (the
   Rust right-hand side against these numbers, <= 1e-12 relative).

Run with sympy 1.14 (and its mpmath). tests/system/test_derivation.py reruns it and compares the
file it writes with the committed tests/data/spatial/terms.csv.
"""

import functools
import random
import sys

import mpmath
import sympy as sp

xA, yA, xC, yC = sp.symbols("x_A y_A x_C y_C", real=True)
th, ph, d1, d2 = sp.symbols("theta phi delta1 delta2", real=True)
uAx, uAy, uCx, uCy = sp.symbols("u_Ax u_Ay u_Cx u_Cy", real=True)
td, pd, dd1, dd2 = sp.symbols("thetadot phidot delta1dot delta2dot", real=True)
acc = sp.symbols("acc0:8", real=True)
mAx, mAy, mC, mL, rL, rho, EI, ke, g, l, IL = sp.symbols(
    "m_Ax m_Ay m_C m_L r_L rho EI k_e g l I_L", positive=True
)
z, eps = sp.symbols("z epsilon", positive=True)

Q = [xA, yA, xC, yC, th, ph, d1, d2]
QD = [uAx, uAy, uCx, uCy, td, pd, dd1, dd2]
QDD = list(acc)
SMALL = {d1: eps * d1, d2: eps * d2, dd1: eps * dd1, dd2: eps * dd2}


def truncate(expr, order=2):
    """Keeps total degree <= order in (delta1, delta2, delta1', delta2') (docs/spatial.md §2)."""
    e = sp.expand(expr.subs(SMALL, simultaneous=True))
    poly = sp.Poly(e, eps)
    return sp.expand(sum(poly.coeff_monomial(eps**k) for k in range(order + 1)))


ST, CT, SP, CP = sp.symbols("S_theta C_theta S_phi C_phi", real=True)


def is_zero(expr):
    """Exact zero test of a polynomial in sin/cos of theta and phi: with S, C for sin and cos,
    the remainder modulo S^2 + C^2 - 1 for both angles (sympy's simplify does not always find
    these identities)."""
    e = sp.expand(sp.expand_trig(expr)).subs(
        {sp.sin(th): ST, sp.cos(th): CT, sp.sin(ph): SP, sp.cos(ph): CP}
    )
    e = sp.rem(sp.expand(e), ST**2 + CT**2 - 1, ST)
    e = sp.rem(sp.expand(e), SP**2 + CP**2 - 1, SP)
    return sp.expand(e) == 0


def ddt(e):
    """Total time derivative along X' (fixed length)."""
    return sum(sp.diff(e, q) * qd for q, qd in zip(Q, QD))


def energies(convention):
    """T, V and F_R from the kinematics (step 1) for a cuboid-energy convention."""
    T, V, F_R = cable_and_load()
    uA = sp.Matrix([uAx, uAy, 0])
    uC = sp.Matrix([uCx, uCy, 0])
    vc = uC if convention == "paper" else uA + uC
    return sp.expand(T + sp.Rational(1, 2) * mC * vc.dot(vc)), V, F_R


@functools.cache
def cable_and_load():
    """T (all but the cuboid's, the only part that depends on the convention), V and F_R."""
    a = sp.Matrix([sp.sin(th) * sp.cos(ph), sp.sin(ph), -sp.cos(th) * sp.cos(ph)])
    b1 = sp.Matrix([sp.cos(th), 0, sp.sin(th)])
    b2 = a.diff(ph)
    # (b1, b2, -a) orthonormal.
    for u, v in [(a, b1), (a, b2), (b1, b2)]:
        assert is_zero(u.dot(v))
    for u in (a, b1, b2):
        assert is_zero(u.dot(u) - 1)
    d = d1 * b1 + d2 * b2
    D = d1**2 + d2**2
    s = z - sp.Rational(1, 2) * sp.integrate(4 * z**2 * D, (z, 0, z))  # |w_s|^2 = 4 s^2 |d|^2
    G = sp.Matrix([xA + xC, yA + yC, 0])
    p = G + s * a + z**2 * d
    v = p.applyfunc(ddt)
    t_cable = sp.Rational(1, 2) * rho * sp.integrate(truncate(v.dot(v)), (z, 0, l))
    pz = p.diff(z)
    # |p_z(l)|^2 = 1 + 4 l^4 |d|^4: the end tangent needs no normalisation to degree 2.
    assert is_zero(pz.dot(pz).subs(z, l) - (1 + 4 * l**4 * D**2))
    p_l = (p + rL * pz).subs(z, l)
    v_l = p_l.applyfunc(ddt)
    t_load = sp.Rational(1, 2) * mL * truncate(v_l.dot(v_l))
    tdot = pz.subs(z, l).applyfunc(ddt)
    t_rot = sp.Rational(1, 2) * IL * truncate(tdot.dot(tdot))
    T = sp.expand(sp.Rational(1, 2) * (mAx * uAx**2 + mAy * uAy**2) + t_cable + t_load + t_rot)
    wzz = sp.diff(z**2 * d, z, 2)
    V = sp.expand(
        sp.Rational(1, 2) * EI * sp.integrate(wzz.dot(wzz), (z, 0, l))
        + rho * g * sp.integrate(p[2], (z, 0, l))
        + mL * g * p_l[2]
    )
    wzz_dot = wzz.applyfunc(ddt)
    perp = wzz_dot - a * a.dot(wzz_dot)
    F_R = sp.Rational(1, 2) * ke * EI * sp.integrate(sp.expand(perp.dot(perp)), (z, 0, l))
    return T, V, F_R


def coefficients(convention):
    """docs/model-equations.md §4 at l (as fmu/model/src/coefficients.rs), surge mass m_Ax."""
    m_abs = 0 if convention == "paper" else mC
    P = l * (l + 2 * rL)
    Qq = sp.Rational(4, 3) * l**2 * (l + 3 * rL)
    return {
        "a0": mAx + mL + rho * l + m_abs,
        "a1": mC + mL + rho * l,
        "a2": 2 * (rho * l + mL + m_abs),
        "a3": IL + mL * (l + rL) ** 2 + rho * l**3 / 3,
        "a4": -rho * l**5 / 15 + mL * P**2 - mL * (l + rL) * Qq,
        "a5": 2 * rho * l**3 / 3 + 2 * mL * P,
        "a6": -2 * (rho * l**4 / 3 + mL * Qq),
        "a7": rho * l**4 / 2 + 2 * mL * (l + rL) * P + 4 * IL * l,
        "a8": rho * l**2 + 2 * mL * (l + rL),
        "a9": -(rho * l**4 / 3 + mL * Qq),
        "a10": -(2 * rho * l**3 / 3 + 2 * mL * P),
        "a11": rho * l**5 / 5 + 4 * IL * l**2 + mL * P**2,
        "Kff": 4 * EI * l,
        "Gff": g * (rho * l**3 / 3 + mL * P),
        "Grf": g * (rho * l**4 / 3 + mL * Qq),
        "Grr": -g * (rho * l**2 / 2 + mL * (l + rL)),
        "B44": ke * 4 * EI * l,
    }


def code_forms(convention):
    """The closed forms of the code (docs/spatial.md §3): with Omega1 = theta' cos phi,
    Omega2 = phi', Omega3 = theta' sin phi the chord frame's rates, c = (delta1' - delta2 Omega3,
    delta2' + delta1 Omega3) the deflection's rate within the frame, e = delta1 Omega1 + delta2 Omega2
    its rate along the chord, D = |d|^2 and U = u_A + u_C:
      T = T_trans + U.a (a9 D' - a5 e)/2 + U.b_i ((a8 + a9 D) Omega_i + a5 c_i)/2
          + (a3 - (a11 - a4) D) |Omega|^2/2 + a11 (e^2 + |c|^2)/2 + a7 Omega.c/2,
      V = K_ff D/2 + cos theta cos phi (G_rr + G_rf D/2) + G_ff d_z,
      F_R = B44 |c|^2 / 2."""
    c = coefficients(convention)
    a = sp.Matrix([sp.sin(th) * sp.cos(ph), sp.sin(ph), -sp.cos(th) * sp.cos(ph)])
    b1 = sp.Matrix([sp.cos(th), 0, sp.sin(th)])
    b2 = sp.Matrix([-sp.sin(th) * sp.sin(ph), sp.cos(ph), sp.cos(th) * sp.sin(ph)])
    D = d1**2 + d2**2
    Dd = 2 * (d1 * dd1 + d2 * dd2)
    O1, O2, O3 = td * sp.cos(ph), pd, td * sp.sin(ph)
    c1, c2 = dd1 - d2 * O3, dd2 + d1 * O3
    e = d1 * O1 + d2 * O2
    U = sp.Matrix([uAx + uCx, uAy + uCy, 0])
    a0y = c["a0"] - mAx + mAy
    t_trans = (
        (c["a0"] * uAx**2 + a0y * uAy**2) / 2
        + c["a2"] / 2 * (uAx * uCx + uAy * uCy)
        + c["a1"] * (uCx**2 + uCy**2) / 2
    )
    t_cross = (
        U.dot(a) * (c["a9"] * Dd - c["a5"] * e) / 2
        + U.dot(b1) * ((c["a8"] + c["a9"] * D) * O1 + c["a5"] * c1) / 2
        + U.dot(b2) * ((c["a8"] + c["a9"] * D) * O2 + c["a5"] * c2) / 2
    )
    t_rel = (
        (c["a3"] - (c["a11"] - c["a4"]) * D) * (O1**2 + O2**2) / 2
        + c["a11"] * (e**2 + c1**2 + c2**2) / 2
        + c["a7"] * (O1 * c1 + O2 * c2) / 2
    )
    T = t_trans + t_cross + t_rel
    dz = d1 * sp.sin(th) + d2 * sp.cos(th) * sp.sin(ph)
    V = c["Kff"] * D / 2 + sp.cos(th) * sp.cos(ph) * (c["Grr"] + c["Grf"] * D / 2) + c["Gff"] * dz
    F_R = c["B44"] * (c1**2 + c2**2) / 2
    return T, V, F_R


def planar_forms(convention):
    """The planar full model (docs/model-equations.md §5) in (x_A, x_C, theta, delta1)."""
    c = coefficients(convention)
    s, co = sp.sin(th), sp.cos(th)
    m13 = ((c["a8"] + c["a9"] * d1**2) * co + c["a10"] * d1 * s) / 2
    m14 = (c["a5"] * co + c["a6"] * d1 * s) / 2
    m33 = c["a3"] + c["a4"] * d1**2
    M4 = sp.Matrix(
        [
            [c["a0"], c["a2"] / 2, m13, m14],
            [c["a2"] / 2, c["a1"], m13, m14],
            [m13, m13, m33, c["a7"] / 2],
            [m14, m14, c["a7"] / 2, c["a11"]],
        ]
    )
    xd = sp.Matrix([uAx, uCx, td, dd1])
    T = (xd.T * M4 * xd)[0] / 2
    V = c["Kff"] * d1**2 / 2 + c["Grr"] * co + c["Grf"] * d1**2 * co / 2 + c["Gff"] * d1 * s
    F_R = c["B44"] * dd1**2 / 2
    return T, V, F_R


def lagrange(T, V, F_R, q, qd, qdd):
    """d/dt dT/dq' - dT/dq + dV/dq + dF_R/dq' for the coordinates q."""
    rows = []
    for i in range(len(q)):
        p = sp.diff(T, qd[i])
        dt = sum(sp.diff(p, q[j]) * qd[j] + sp.diff(p, qd[j]) * qdd[j] for j in range(len(q)))
        rows.append(sp.expand(dt - sp.diff(T, q[i]) + sp.diff(V, q[i]) + sp.diff(F_R, qd[i])))
    return rows


PARAMS = {mAx: 500, mAy: 650, mC: 50, mL: 40, rL: sp.Rational(1, 2), rho: sp.Rational(3, 2),
          EI: 20000, ke: sp.Rational(1, 10), g: sp.Rational(981, 100), l: 15}
PARAMS[IL] = sp.Rational(2, 5) * PARAMS[mL] * PARAMS[rL] ** 2

# Random states: (symbol, half-range); positions do not enter T, V, F_R but are part of X.
RANGES = [(xA, 5.0), (yA, 5.0), (xC, 1.0), (yC, 1.0), (th, 0.5), (ph, 0.5), (d1, 1e-3), (d2, 1e-3),
          (uAx, 1.0), (uAy, 1.0), (uCx, 1.0), (uCy, 1.0), (td, 0.5), (pd, 0.5), (dd1, 1e-3),
          (dd2, 1e-3)]
ARGS = [sym for sym, _ in RANGES]
M_NAMES = ["M%d%d" % (i, j) for i in range(8) for j in range(i, 8)]
OUTPUTS = ["T", "V", "F_R"] + ["b%d" % i for i in range(8)] + M_NAMES


def states(n, seed):
    rnd = random.Random(seed)
    for _ in range(n):
        yield {sym: sp.Rational(rnd.uniform(-r, r)) for sym, r in RANGES}


def evaluator(exprs):
    mpmath.mp.dps = 30
    f = sp.lambdify(ARGS, exprs, modules="mpmath")
    return lambda st: f(*[mpmath.mpf(st[a].p) / st[a].q for a in ARGS])


def outputs(T, V, F_R, rows):
    """T, V, F_R, the bias b (the Lagrange rows at X'' = 0) and M's upper triangle."""
    bias = [r.subs({a: 0 for a in QDD}) for r in rows]
    M = [sp.diff(T, QD[i], QD[j]) for i in range(8) for j in range(i, 8)]
    return [T, V, F_R] + bias + M


def check(convention):
    """Steps 2 and 3; returns the outputs (step 4) of the code's forms."""
    T, V, F_R = energies(convention)
    Tc, Vc, Fc = code_forms(convention)
    qd = sp.Matrix(QD)
    M = sp.Matrix(8, 8, lambda i, j: sp.diff(T, QD[i], QD[j]))
    # T is exactly quadratic in X' (so T = 1/2 X'^T M X').
    assert sp.expand(T - (qd.T * M * qd)[0] / 2) == 0
    for name, ea, eb in [("T", T, Tc), ("V", V, Vc), ("F_R", F_R, Fc)]:
        assert is_zero(ea - eb), (convention, name)
    # And numerically, a guard on is_zero itself. The two forms are then the same functions, so
    # everything derived from them (Lagrange's rows, M, the bias) is too: the rest works on the
    # code's forms, which are far smaller than the kinematics' expansion.
    fa, fb = (evaluator([e.subs(PARAMS) for e in forms]) for forms in ((T, V, F_R), (Tc, Vc, Fc)))
    for st in states(20, 1):
        for name, va, vb in zip(OUTPUTS, fa(st), fb(st)):
            assert abs(va - vb) <= 1e-25 * (abs(va) + 1), (convention, name, va, vb)
    # Planar reduction (step 3).
    plane = {yA: 0, yC: 0, ph: 0, d2: 0, uAy: 0, uCy: 0, pd: 0, dd2: 0,
             acc[1]: 0, acc[3]: 0, acc[5]: 0, acc[7]: 0}
    rows = lagrange(Tc, Vc, Fc, Q, QD, QDD)
    for i in (1, 3, 5, 7):
        assert is_zero(rows[i].subs(plane)), (convention, "out-of-plane row", i)
    Tp, Vp, Fp = planar_forms(convention)
    qp, qdp, qddp = [xA, xC, th, d1], [uAx, uCx, td, dd1], [acc[0], acc[2], acc[4], acc[6]]
    planar = lagrange(Tp, Vp, Fp, qp, qdp, qddp)
    for k, i in enumerate((0, 2, 4, 6)):
        assert is_zero(rows[i].subs(plane) - planar[k]), (convention, "planar row", i)
    return outputs(Tc, Vc, Fc, rows)


def main(out):
    lines = ["convention," + ",".join([str(a) for a in ARGS] + OUTPUTS)]
    for k, convention in enumerate(["paper", "consistent"]):
        f = evaluator([e.subs(PARAMS) for e in check(convention)])
        for st in states(100, 2 + k):
            res = f(st)
            lines.append(
                convention + ","
                + ",".join("%.17e" % float(st[a]) for a in ARGS) + ","
                + ",".join(mpmath.nstr(r, 20, min_fixed=1, max_fixed=0) for r in res)
            )
    with open(out, "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "spatial_terms.csv")
