"""Derivation of the hoisting terms (docs/hoisting.md) with sympy, and the check data of the code.

The closed system of docs/hoisting.md §1-§2 has the coordinates q = (x_A, x_C, theta, delta, l):
the hanging length l is a coordinate of the closed system, prescribed by the drive. Its kinetic
energy is T = 1/2 q'^T M5(q) q' with a 5x5 mass matrix whose 4x4 block is the fixed-length M(X; l)
of docs/model-equations.md §5.1 at the current l (with the cuboid mass m_C(t) = m_C - rho (l - l0)),
whose l column is n(theta, delta; l) and whose l-l entry is m_ll(delta).

This script
1. derives T, V and the Rayleigh function from the kinematics (Eulerian arc coordinate, material
   sliding along the cable at l', load at the moving end, stored cable on the drum with its spin),
   truncated to degree <= 2 in (delta, delta');
2. checks that the 4x4 block is the fixed-length M with the coefficients of docs/model-equations.md §4
   at l, and that n, m_ll are the closed forms the code uses (docs/hoisting.md §4);
3. forms Lagrange's equations of the closed system directly (d/dt dL/dq' - dL/dq + dF_R/dq' = Q)
   and checks, at random states, that the code's closed forms of H (the terms of the X rows that
   vanish at l' = l'' = 0) and of the drive force F_l (the l row) equal them;
4. writes the check data: `python3 hoisting.py OUT.csv` evaluates the closed forms at 200 random
   states per cuboid-energy convention with 30-digit arithmetic, for fmu/model/tests/hoisting.rs
   (the code's closed forms against these numbers, <= 1e-12 relative).

Run with sympy 1.14 (and its mpmath). tests/system/test_derivation.py reruns it and compares the
file it writes with the committed tests/data/hoisting/terms.csv.
"""

import random
import sys

import mpmath
import sympy as sp

th, de, l = sp.symbols("theta delta l", real=True)
uA, uC, td, dd, ld = sp.symbols("u_A u_C thetadot deltadot ldot", real=True)
aA, aC, tdd, ddd, ldd = sp.symbols("a_A a_C thetaddot deltaddot lddot", real=True)
mA, mC, mL, rL, rho, EI, ke, g, s0, l0, IL = sp.symbols(
    "m_A m_C m_L r_L rho EI k_e g s_0 l_0 I_L", positive=True
)
z, eps = sp.symbols("z epsilon", positive=True)

Q = [sp.Symbol("x_A"), sp.Symbol("x_C"), th, de, l]
QD = [uA, uC, td, dd, ld]
QDD = [aA, aC, tdd, ddd, ldd]


def truncate(expr):
    """Keeps total degree <= 2 in (delta, delta'), as docs/model-equations.md §3."""
    e = sp.expand(expr.subs({de: eps * de, dd: eps * dd}, simultaneous=True))
    poly = sp.Poly(e, eps)
    return sp.expand(sum(poly.coeff_monomial(eps**k) * 1 for k in range(3)))


def energies(convention):
    """T, V and F_R of the closed system (docs/hoisting.md §1-§2)."""
    a = sp.Matrix([sp.sin(th), -sp.cos(th)])
    b = sp.Matrix([sp.cos(th), sp.sin(th)])
    ex = sp.Matrix([1, 0])
    u = uA + uC
    # Hanging cable at the Eulerian arc coordinate z (mode Phi = z^2 and the foreshortening).
    s = z - sp.Rational(2, 3) * de**2 * z**3
    w = z**2 * de
    p = s * a + w * b  # relative to G' = (x_A + x_C, 0)

    def at_fixed_z(vec):
        return vec.diff(th) * td + vec.diff(de) * dd

    # A material point slides along the cable: dz/dt = l' (docs/hoisting.md §2.2).
    v = ex * u + at_fixed_z(p) + ld * p.diff(z)
    t_cable = sp.Rational(1, 2) * rho * sp.integrate(truncate((v.T * v)[0]), (z, 0, l))
    # The load at the moving end z = l(t): total time derivatives (§2.3).
    phi = 2 * l * de
    s_l = s.subs(z, l) + rL * (1 - phi**2 / 2)
    q_l = w.subs(z, l) + rL * phi
    p_l = s_l * a + q_l * b

    def total(e):
        return e.diff(th) * td + e.diff(de) * dd + e.diff(l) * ld

    v_l = ex * u + total(p_l)
    t_load = sp.Rational(1, 2) * mL * (v_l.T * v_l)[0]
    t_rot = sp.Rational(1, 2) * IL * (td + total(phi)) ** 2
    # The cuboid with the drum and its stored cable (§1.3-§1.4).
    m_ct = mC - rho * (l - l0)
    v_c = uC if convention == "paper" else u
    t_cuboid = sp.Rational(1, 2) * m_ct * v_c**2
    t_spin = sp.Rational(1, 2) * rho * (s0 - (l - l0)) * ld**2
    T = truncate(
        sp.Rational(1, 2) * mA * uA**2 + t_cuboid + t_cable + t_load + t_rot + t_spin
    )
    # Bending energy, the hanging cable's and the load's weight (the stored cable stays at the
    # height of G', z = 0), and the Rayleigh function (strain rate w_zz' = 2 delta').
    V = truncate(
        sp.Rational(1, 2) * EI * sp.integrate(sp.diff(w, z, 2) ** 2, (z, 0, l))
        + rho * g * sp.integrate(p[1], (z, 0, l))
        + mL * g * p_l[1]
    )
    F_R = sp.Rational(1, 2) * ke * EI * sp.integrate(sp.diff(w, z, 2).diff(de) ** 2 * dd**2, (z, 0, l))
    return T, V, F_R


def coefficients(convention):
    """docs/model-equations.md §4 at the current l, with m_C(t) (docs/hoisting.md §1.3)."""
    m_ct = mC - rho * (l - l0)
    m_abs = 0 if convention == "paper" else m_ct
    P = l * (l + 2 * rL)
    Qq = sp.Rational(4, 3) * l**2 * (l + 3 * rL)
    c = {
        "a0": mA + mL + rho * l + m_abs,
        "a1": m_ct + mL + rho * l,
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
    }
    return c


def code_forms(convention):
    """The closed forms the code uses (fmu/model/src/hoisting.rs, docs/hoisting.md §4-§5), written
    with the coefficients at l and the identities that make them short (checked in `check`)."""
    c = coefficients(convention)
    s, co = sp.sin(th), sp.cos(th)
    hanging = mL + rho * l  # m_L + rho l
    i_end = IL + mL * rL**2  # the load's moment of inertia about the cable end
    slip = rho if convention == "paper" else 0  # da0/dl = d(a2/2)/dl
    # The l column and the l-l entry of the 5x5 mass matrix (eq. 4.2).
    n1 = hanging * s + c["a8"] * de * co - c["a5"] * de**2 * s
    n3 = (c["a3"] + i_end) * de
    n4 = (c["a7"] + c["a9"]) * de
    mll = rho * (l0 + s0) + mL + 4 * i_end * de**2
    # H (eq. 4.3-4.6).
    n1_t = hanging * co - c["a8"] * de * s - c["a5"] * de**2 * co
    n1_d = c["a8"] * co - 2 * c["a5"] * de * s
    n1_l = rho * s + 2 * hanging * de * co - 2 * c["a8"] * de**2 * s
    common = n1 * ldd + ld * (2 * n1_t * td + 2 * n1_d * dd) + ld**2 * n1_l
    H1 = common + slip * ld * (uA + uC)
    H2 = common + slip * ld * uA
    H3 = n3 * ldd + ld * ((c["a8"] + c["a9"] * de**2) * td + 4 * c["a3"] * dd) + ld**2 * c["a8"] * de
    H4 = n4 * ldd + ld * (c["a5"] * td + 2 * c["a7"] * dd) + ld**2 * c["a5"] * de
    # The drive force (eq. 5.1).
    dv_dl = 2 * EI * de**2 - g * hanging * co + g * c["a5"] * de**2 * co + g * c["a8"] * de * s
    Fl = (
        n1 * (aA + aC) + n3 * tdd + n4 * ddd + mll * ldd
        - slip * uA * (uA + 2 * uC) / 2
        - (c["a8"] + c["a9"] * de**2) * td**2 / 2
        - c["a5"] * td * dd
        + c["a9"] * dd**2
        + 8 * i_end * de * dd * ld
        + dv_dl
    )
    # Energies and momenta (eq. 5.3-5.4) with the full model's M(X; l).
    m13 = ((c["a8"] + c["a9"] * de**2) * co + c["a10"] * de * s) / 2
    m14 = (c["a5"] * co + c["a6"] * de * s) / 2
    m33 = c["a3"] + c["a4"] * de**2
    V = c["Kff"] * de**2 / 2 + c["Grr"] * co + c["Grf"] * de**2 * co / 2 + c["Gff"] * de * s
    xd = sp.Matrix([uA, uC, td, dd])
    M4 = sp.Matrix(
        [
            [c["a0"], c["a2"] / 2, m13, m14],
            [c["a2"] / 2, c["a1"], m13, m14],
            [m13, m13, m33, c["a7"] / 2],
            [m14, m14, c["a7"] / 2, c["a11"]],
        ]
    )
    n = sp.Matrix([n1, n1, n3, n4])
    T = (xd.T * M4 * xd)[0] / 2 + ld * (n.T * xd)[0] + mll * ld**2 / 2
    pA = (M4 * xd)[0] + n1 * ld
    pC = (M4 * xd)[1] + n1 * ld
    return {
        "M4": M4, "n": n, "mll": mll, "H": [H1, H2, H3, H4], "Fl": Fl,
        "T": T, "V": V, "pA": pA, "pC": pC,
    }


def lagrange(T, V, F_R):
    """Left-hand sides of d/dt dT/dq' - dT/dq + dV/dq + dF_R/dq' for the five coordinates."""
    rows = []
    for i in range(5):
        p = sp.diff(T, QD[i])
        ddt = sum(sp.diff(p, Q[j]) * QD[j] + sp.diff(p, QD[j]) * QDD[j] for j in range(5))
        rows.append(ddt - sp.diff(T, Q[i]) + sp.diff(V, Q[i]) + sp.diff(F_R, QD[i]))
    return rows


PARAMS = {mA: 500, mC: 50, mL: 40, rL: sp.Rational(1, 2), rho: sp.Rational(3, 2), EI: 20000,
          ke: sp.Rational(1, 10), g: sp.Rational(981, 100), s0: 10, l0: 15}
PARAMS[IL] = sp.Rational(2, 5) * PARAMS[mL] * PARAMS[rL] ** 2

# Random states: (symbol, half-range) and l uniformly in [2, 25] (hoist.lMin .. l0 + s0).
RANGES = [(th, 0.5), (de, 1e-3), (uA, 1.0), (uC, 1.0), (td, 0.5), (dd, 1e-3), (ld, 0.5),
          (ldd, 0.25), (aA, 1.0), (aC, 1.0), (tdd, 0.5), (ddd, 1e-3)]
INPUTS = ["theta", "delta", "u_A", "u_C", "thetadot", "deltadot", "ldot", "lddot",
          "a_A", "a_C", "thetaddot", "deltaddot", "l"]
OUTPUTS = ["H1", "H2", "H3", "H4", "F_l", "T", "V", "p_A", "p_C"]


def states(n, seed):
    rnd = random.Random(seed)
    for _ in range(n):
        st = {sym: sp.Rational(rnd.uniform(-r, r)) for sym, r in RANGES}
        st[l] = sp.Rational(rnd.uniform(2.0, 25.0))
        yield st


ARGS = [th, de, uA, uC, td, dd, ld, ldd, aA, aC, tdd, ddd, l]


def evaluator(exprs):
    """The expressions as a function of a state, in 30-digit arithmetic (mpmath)."""
    mpmath.mp.dps = 30
    f = sp.lambdify(ARGS, exprs, modules="mpmath")
    return lambda st: f(*[mpmath.mpf(st[a].p) / st[a].q for a in ARGS])


def check(convention):
    """The code's closed forms against the directly derived Lagrangian (step 2 and 3)."""
    T, V, F_R = energies(convention)
    forms = code_forms(convention)
    qd = sp.Matrix(QD)
    M5 = sp.Matrix(5, 5, lambda i, j: sp.diff(T, QD[i], QD[j]))
    for i in range(4):
        for j in range(4):
            assert sp.simplify(sp.expand(M5[i, j] - forms["M4"][i, j])) == 0, (convention, i, j)
        assert sp.simplify(sp.expand(M5[i, 4] - forms["n"][i])) == 0, (convention, "n", i)
    assert sp.simplify(sp.expand(M5[4, 4] - forms["mll"])) == 0
    assert sp.expand(T - (qd.T * M5 * qd)[0] / 2) == 0
    assert sp.simplify(sp.expand(V - forms["V"])) == 0
    rows = lagrange(T, V, F_R)
    # H = the X rows minus their value at l' = l'' = 0.
    direct_H = [sp.expand(r - r.subs({ld: 0, ldd: 0})) for r in rows[:4]]
    direct = direct_H + [rows[4], T, V, sp.diff(T, uA), sp.diff(T, uC)]
    code = forms["H"] + [forms["Fl"], forms["T"], forms["V"], forms["pA"], forms["pC"]]
    fa, fb = (evaluator([e.subs(PARAMS) for e in exprs]) for exprs in (direct, code))
    for st in states(50, 1):
        for name, va, vb in zip(OUTPUTS, fa(st), fb(st)):
            assert abs(va - vb) <= 1e-25 * (abs(va) + 1), (convention, name, va, vb)
    # The reduced variants add the full model's H (docs/hoisting.md §4): nothing of H depends on
    # the variant, so the same numbers serve all three.
    return forms


def main(out):
    lines = ["convention," + ",".join(INPUTS + OUTPUTS)]
    for k, convention in enumerate(["paper", "consistent"]):
        forms = check(convention)
        exprs = forms["H"] + [forms["Fl"], forms["T"], forms["V"], forms["pA"], forms["pC"]]
        f = evaluator([e.subs(PARAMS) for e in exprs])
        for st in states(200, 2 + k):
            vals = [st[a] for a in ARGS]
            res = f(st)
            lines.append(
                convention
                + ","
                + ",".join("%.17e" % float(v) for v in vals)
                + ","
                + ",".join(mpmath.nstr(r, 20, min_fixed=1, max_fixed=0) for r in res)
            )
    with open(out, "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "hoisting_terms.csv")
