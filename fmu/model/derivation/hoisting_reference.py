#!/usr/bin/env python3
"""Independent reference for the hoisting model (variable hanging cable length l(t)).

What this is
------------
A self-contained derivation (sympy) and simulation (scipy) of the planar airship / on-board crane
model of docs/model-equations.md extended by hoisting as specified in docs/hoisting.md:
l(t) prescribed by the hoist drive, closed-system Lagrangian with the stored cable on a drum at
the suspension point G', Eulerian arc coordinate z in [0, l(t)], material sliding along the cable
at l', load fixed to the moving end, drum spin energy 1/2 rho (s0 - (l - l0)) l'^2 and cuboid mass
m_C(t) = m_C - rho (l - l0).  It is written from the kinematics only; it does not use any closed
form of the Rust implementation.  docs/hoisting-reference.md describes it.

    python hoisting_reference.py OUTDIR            regenerate the reference CSVs into OUTDIR
    python hoisting_reference.py OUTDIR --checks   also the energy / momentum / tension checks
    python hoisting_reference.py OUTDIR --accuracy also rerun every case at rtol 1e-13 and 1e-10
    python hoisting_reference.py --forms           only print the closed forms (no integration)

Written and run with Python 3.11.7, sympy 1.14.0, scipy 1.17.1, numpy 2.4.6 (a private venv:
python3 -m venv VENV && VENV/bin/pip install sympy scipy numpy).

Derivation (all exact, no numerics):
  * coordinates q = (x_A, x_C, theta, delta, l); theta enters through S = sin, C = cos, and
    every expression is kept in the normal form of the ideal S^2 + C^2 - 1 (S of degree <= 1),
    which makes equality tests exact;
  * T, V truncated to total degree <= 2 in (delta, delta'); theta, theta', u_A, u_C, l, l', l''
    exact;
  * Lagrange's equations of the closed system in all five coordinates; the four X rows with
    l, l', l'' prescribed are the equations of motion, the l row gives the drive force F_l;
  * asserted: at l' = l'' = 0 the X rows are docs/model-equations.md's M X'' + C + Q + B X' with
    its coefficients a0..a11, K_ff, G_ff, G_rf, G_rr, B44 written at the current l and m_C(t);
    T(l' = 0) = 1/2 X'^T M X'; H is linear in l'', at most quadratic in l', and free of u_A, u_C
    in rows 3 and 4; the point-mass limit of docs/hoisting.md section 7.4.
"""
import math
import sys
import time

import numpy as np
import sympy as sp

# --------------------------------------------------------------------------------------------
# 1. Symbols
# --------------------------------------------------------------------------------------------
xA, xC, th, de, l = sp.symbols("x_A x_C theta delta l", real=True)
uA, uC, thd, ded, ld = sp.symbols("u_A u_C thetad deltad ld", real=True)
aA, aC, thdd, dedd, ldd = sp.symbols("a_A a_C thetadd deltadd ldd", real=True)
S, C = sp.symbols("S C", real=True)            # sin(theta), cos(theta)
z, eps = sp.symbols("z epsilon", real=True)
mA, mC, mL, rL, rho, E, Iz, IL, ke, g, l0, s0 = sp.symbols(
    "m_A m_C m_L r_L rho E I_z3 I_L k_e g l0 s0", positive=True)

Q_ = [xA, xC, th, de, l]          # coordinates
QD = [uA, uC, thd, ded, ld]       # velocities
QDD = [aA, aC, thdd, dedd, ldd]   # accelerations
PARAMS = [mA, mC, mL, rL, rho, E, Iz, IL, ke, g, l0, s0]


def trig_nf(e):
    """Normal form modulo S^2 + C^2 = 1: polynomial with S-degree <= 1 (exact, unique)."""
    e = sp.expand(e)
    p = sp.Poly(e, S)
    out = 0
    for (k,), coef in p.terms():
        out += coef * S ** (k % 2) * (1 - C ** 2) ** (k // 2)
    return sp.expand(out)


def is_zero(e):
    return trig_nf(e) == 0


def d_dq(e, k):
    """Partial derivative with respect to coordinate k (theta through S, C)."""
    if k == 2:
        return sp.expand(sp.diff(e, S) * C - sp.diff(e, C) * S)
    return sp.diff(e, Q_[k])


def trunc2(e):
    """Keep total degree <= 2 in (delta, delta')."""
    e = sp.expand(e.subs({de: eps * de, ded: eps * ded}, simultaneous=True))
    return sp.expand(sum(e.coeff(eps, k) for k in range(3)))


# --------------------------------------------------------------------------------------------
# 2. Kinematics (docs/hoisting.md sections 1-2, docs/model-equations.md section 1)
#    Components in the rotating frame (a, b): a = (S, -C) axial, b = (C, S) transverse,
#    e_x = S a + C b.  da/dtheta = b, db/dtheta = -a.
# --------------------------------------------------------------------------------------------
u = uA + uC
w = z ** 2 * de                                   # w = Phi(z) delta, Phi = z^2
w_z = sp.diff(w, z)
s_ = z - sp.Rational(1, 2) * sp.integrate(sp.diff(w, z).subs(z, sp.Symbol("sig")) ** 2,
                                           (sp.Symbol("sig"), 0, z))  # z - (2/3) delta^2 z^3
s_z = sp.diff(s_, z)
s_t = sp.diff(s_, de) * ded                       # d s/dt at fixed z
w_t = sp.diff(w, de) * ded
# material velocity v = dp/dt|_z + l' dp/dz
va = u * S + s_t - w * thd + ld * s_z
vb = u * C + s_ * thd + w_t + ld * w_z

phi = w_z.subs(z, l)                              # end tangent angle 2 l delta
sL = s_.subs(z, l) + rL * (1 - phi ** 2 / 2)
qL = w.subs(z, l) + rL * phi
sL_dot = sp.diff(sL, de) * ded + sp.diff(sL, l) * ld
qL_dot = sp.diff(qL, de) * ded + sp.diff(qL, l) * ld
vLa = u * S + sL_dot - qL * thd
vLb = u * C + sL * thd + qL_dot
omegaL = thd + sp.diff(phi, de) * ded + sp.diff(phi, l) * ld

mCt = mC - rho * (l - l0)                         # m_C(t)
stored = s0 - (l - l0)                            # cable on the drum


def kinetic(conv):
    cable = sp.integrate(trig_nf(trunc2(va ** 2 + vb ** 2)), (z, 0, l))
    load = trig_nf(trunc2(vLa ** 2 + vLb ** 2))
    spin = trunc2(omegaL ** 2)
    vcub2 = uC ** 2 if conv == "paper" else u ** 2
    T = (sp.Rational(1, 2) * mA * uA ** 2 + sp.Rational(1, 2) * mCt * vcub2
         + sp.Rational(1, 2) * rho * cable + sp.Rational(1, 2) * mL * load
         + sp.Rational(1, 2) * IL * spin + sp.Rational(1, 2) * rho * stored * ld ** 2)
    return trig_nf(T)


pZ = -s_ * C + w * S
pLZ = -sL * C + qL * S
V = trig_nf(trunc2(sp.Rational(1, 2) * E * Iz * sp.integrate(sp.diff(w, z, 2) ** 2, (z, 0, l))
                   + rho * g * sp.integrate(pZ, (z, 0, l)) + mL * g * pLZ))
FR = sp.Rational(1, 2) * ke * E * Iz * sp.integrate(sp.diff(sp.diff(w, de) * ded, z, 2) ** 2,
                                                    (z, 0, l))   # = 2 k_e E I l delta'^2


def lagrange(T):
    """Rows E_i = d/dt dT/dq'_i - dT/dq_i + dV/dq_i + dF_R/dq'_i, split as M5 q'' + R."""
    M5 = sp.zeros(5, 5)
    R = sp.zeros(5, 1)
    for i in range(5):
        p_i = sp.diff(T, QD[i])
        for j in range(5):
            M5[i, j] = trig_nf(sp.diff(p_i, QD[j]))
        r = sum(d_dq(p_i, j) * QD[j] for j in range(5)) - d_dq(T, i) + d_dq(V, i) \
            + sp.diff(FR, QD[i])
        R[i] = trig_nf(r)
    return M5, R


# --------------------------------------------------------------------------------------------
# 3. docs/model-equations.md's fixed-length model written at the current l and m_C(t),
#    transcribed from its tables (sections 4, 5.1-5.3), for the assertions and the variants.
# --------------------------------------------------------------------------------------------
def model_md(conv):
    c = dict()
    c["a0"] = mA + mL + rho * l + (mCt if conv == "consistent" else 0)
    c["a1"] = mCt + mL + rho * l
    c["a2"] = 2 * (rho * l + mL) + (2 * mCt if conv == "consistent" else 0)
    c["a3"] = IL + mL * (l + rL) ** 2 + rho * l ** 3 / 3
    c["a4"] = (-rho * l ** 5 / 15 + mL * l ** 2 * (l + 2 * rL) ** 2
               - sp.Rational(4, 3) * mL * l ** 2 * (l + rL) * (l + 3 * rL))
    c["a5"] = 2 * rho * l ** 3 / 3 + 2 * mL * l * (l + 2 * rL)
    c["a9"] = -rho * l ** 4 / 3 - sp.Rational(4, 3) * mL * l ** 2 * (l + 3 * rL)
    c["a6"] = 2 * c["a9"]
    c["a7"] = rho * l ** 4 / 2 + 2 * mL * l * (l + rL) * (l + 2 * rL) + 4 * IL * l
    c["a8"] = rho * l ** 2 + 2 * mL * (l + rL)
    c["a10"] = -c["a5"]
    c["a11"] = rho * l ** 5 / 5 + 4 * IL * l ** 2 + mL * l ** 2 * (l + 2 * rL) ** 2
    c["Kff"] = 4 * E * Iz * l
    c["Gff"] = g * (rho * l ** 3 / 3 + mL * l * (l + 2 * rL))
    c["Grf"] = g * (rho * l ** 4 / 3 + sp.Rational(4, 3) * mL * l ** 2 * (l + 3 * rL))
    c["Grr"] = -g * (rho * l ** 2 / 2 + mL * (l + rL))
    c["B44"] = c["Kff"] * ke
    a = c
    m = {
        "full": ((a["a8"] + a["a9"] * de ** 2) * C / 2 + a["a10"] * de * S / 2,
                 (a["a5"] * C + a["a6"] * de * S) / 2, a["a3"] + a["a4"] * de ** 2),
        "reduced": (a["a8"] / 2, a["a5"] * C / 2, a["a3"]),
        "reduced_consistent": ((a["a8"] * C + a["a10"] * de * S) / 2, a["a5"] * C / 2, a["a3"]),
    }
    Ms = {}
    for k, (m13, m14, m33) in m.items():
        Ms[k] = sp.Matrix([[a["a0"], a["a2"] / 2, m13, m14], [a["a2"] / 2, a["a1"], m13, m14],
                           [m13, m13, m33, a["a7"] / 2], [m14, m14, a["a7"] / 2, a["a11"]]])
    # section 5.2, explicit forms
    s, cc = S, C
    Cs = {
        "full": [-(((a["a8"] + a["a9"] * de ** 2) * s + a["a5"] * de * cc) / 2) * thd ** 2
                 + (2 * a["a9"] * de * cc - a["a5"] * s) * thd * ded + a["a9"] * s * ded ** 2] * 2
        + [2 * a["a4"] * de * thd * ded, -a["a4"] * de * thd ** 2],
        "reduced": [-a["a5"] * s * thd * ded / 2] * 2 + [a["a5"] * s * u * ded / 2,
                                                         -a["a5"] * s * u * thd / 2],
        "reduced_consistent": [-(a["a8"] * s + a["a5"] * de * cc) / 2 * thd ** 2
                               - a["a5"] * s * thd * ded] * 2 + [0, 0],
    }
    Vm = a["Kff"] * de ** 2 / 2 + a["Grr"] * cc + a["Grf"] * de ** 2 * cc / 2 + a["Gff"] * de * s
    Qm = [0, 0, -(a["Grr"] + a["Grf"] * de ** 2 / 2) * s + a["Gff"] * de * cc,
          a["Kff"] * de + a["Grf"] * de * cc + a["Gff"] * s]
    return c, Ms, {k: sp.Matrix(v) for k, v in Cs.items()}, Vm, sp.Matrix(Qm)


def christoffel(M):
    """C_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) q'_j q'_k over X (l frozen)."""
    out = []
    for i in range(4):
        e = 0
        for j in range(4):
            for k in range(4):
                e += (d_dq(M[i, j], k) - sp.Rational(1, 2) * d_dq(M[j, k], i)) * QD[j] * QD[k]
        out.append(trig_nf(e))
    return sp.Matrix(out)


VARIANTS = ("full", "reduced", "reduced_consistent")


def derive(conv, verbose=False):
    t0 = time.time()
    T = kinetic(conv)
    M5, R = lagrange(T)
    coef, Ms, Cs, Vm, Qm = model_md(conv)
    Xd = sp.Matrix(QD[:4])
    fix = {ld: 0, ldd: 0}
    # --- assertions: at l' = l'' = 0 the X rows are docs/model-equations.md's equations ---
    assert is_zero(V - Vm), "V differs from the fixed-length V"
    assert is_zero(T.subs(ld, 0) - (Xd.T * Ms["full"] * Xd)[0] / 2), "T != 1/2 X'^T M X'"
    for i in range(4):
        for j in range(4):
            assert is_zero(M5[i, j] - Ms["full"][i, j]), ("M", i, j)
    for k in VARIANTS:
        assert all(is_zero(a - b) for a, b in zip(christoffel(Ms[k]), Cs[k])), ("C", k)
    Bv = sp.Matrix([0, 0, 0, coef["B44"] * ded])
    for i in range(4):
        assert is_zero(R[i].subs(fix) - Cs["full"][i] - Qm[i] - Bv[i]), ("row", i)
    assert is_zero(sp.diff(FR, ded) - coef["B44"] * ded)
    # --- H: every term of the X rows that vanishes at l' = l'' = 0 ---
    H = sp.Matrix([trig_nf(M5[i, 4] * ldd + R[i] - R[i].subs(ld, 0)) for i in range(4)])
    for i in range(4):
        P = sp.Poly(H[i], ld, ldd)
        assert all(b <= 1 and a + b <= 2 and (b == 0 or a == 0) for a, b in P.monoms()), \
            ("H structure", i, P.monoms())
    for i in (2, 3):
        assert sp.diff(H[i], uA) == 0 and sp.diff(H[i], uC) == 0, ("H rows 3,4 depend on u", i)
    # --- rows 1 and 2: H = d^2 Sx/dt^2 - (its l' = l'' = 0 part) + the cuboid-mass terms, with
    #     Sx = 1/2[(a8 + a9 delta^2) sin + a5 delta cos] the horizontal first moment of cable + load
    Sx = ((coef["a8"] + coef["a9"] * de ** 2) * S + coef["a5"] * de * C) / 2
    Sl = sp.diff(Sx, l)
    H12 = Sl * ldd + 2 * ld * (d_dq(Sl, 2) * thd + sp.diff(Sl, de) * ded) + sp.diff(Sl, l) * ld ** 2
    extra = (rho * ld * u, rho * ld * uA) if conv == "paper" else (0, 0)
    assert is_zero(H[0] - H12 - extra[0]) and is_zero(H[1] - H12 - extra[1]), "H rows 1, 2"
    assert is_zero(M5[0, 4] - Sl) and is_zero(M5[1, 4] - Sl)
    # --- docs/hoisting.md 7.4: rho -> 0, r_L = I_L = 0, delta = 0 : row 3 is the point pendulum
    pm = {rho: 0, rL: 0, IL: 0, de: 0, ded: 0, dedd: 0}
    row3 = trig_nf((sum(M5[2, j] * QDD[j] for j in range(5)) + R[2]).subs(pm))
    assert is_zero(row3 - mL * l * (l * thdd + 2 * ld * thd + g * S + C * (aA + aC))), row3
    if verbose:
        print(f"[{conv}] derived and checked in {time.time() - t0:.1f} s", flush=True)
    return dict(T=T, M5=M5, R=R, H=H, coef=coef, Ms=Ms, Cs=Cs, Qm=Qm, Bv=Bv)


# --------------------------------------------------------------------------------------------
# 4. Numerical functions
# --------------------------------------------------------------------------------------------
ARGS = [S, C, de, uA, uC, thd, ded, l, ld, ldd] + PARAMS


def build_numeric(d, variant):
    """One lambdified function: Mvar (16), rhs0 = Cvar + Q + B X' + H (4), the l row of M5 (5),
    R_l, T, V, p_A, p_C.  T and p for reduced variants: the variant's own 4x4 block for the
    X'-quadratic part plus the full model's l' terms."""
    Xd = sp.Matrix(QD[:4])
    Mv = d["Ms"][variant]
    rhs0 = d["Cs"][variant] + d["Qm"] + d["Bv"] + d["H"]
    dT = ((Xd.T * (Mv - d["Ms"]["full"]) * Xd)[0]) / 2
    Tv = d["T"] + dT
    exprs = list(Mv) + list(rhs0) + list(d["M5"][4, :]) + [d["R"][4], Tv, V,
                                                            sp.diff(Tv, uA), sp.diff(Tv, uC)]
    return sp.lambdify(ARGS, exprs, modules="math", cse=True)


# --------------------------------------------------------------------------------------------
# 5. The hoist drive (the drive specification, independent implementation)
#    A profile is a list of segments (t_k, l_k, v_k, acc_k); right-continuous.
# --------------------------------------------------------------------------------------------
def _sign(x):
    return (x > 0) - (x < 0)


def _clean(segs):
    out = []
    for sg in segs:
        if out and sg[0] <= out[-1][0]:          # zero-length predecessor: drop it
            out.pop()
        if out and sg[3] == out[-1][3] and (sg[3] != 0 or sg[2] == out[-1][2]):
            continue                              # same polynomial continues: no switch
        out.append(sg)
    return out


def go_to(tc, lc, vc, x, Vc, a):
    """Time-optimal profile from (lc, vc) at tc to (x, 0), cruise speed Vc, |acc| = a."""
    d = x - lc
    if d == 0 and vc == 0:
        return [(tc, x, 0.0, 0.0)]
    if vc * d < 0 or vc * vc / (2 * a) > abs(d):
        tb = abs(vc) / a
        ls = lc + vc * abs(vc) / (2 * a)
        rest = go_to(tc + tb, ls, 0.0, x, Vc, a)
        assert rest[0][3] == -_sign(vc) * a
        return _clean([(tc, lc, vc, rest[0][3])] + rest[1:])
    sg = _sign(d)
    wv = sg * vc                                   # speed towards x, >= 0
    D = abs(d)
    if wv <= Vc:
        vp = min(Vc, math.sqrt(a * D + wv * wv / 2))
        t1, d1, acc1 = (vp - wv) / a, (vp * vp - wv * wv) / (2 * a), sg * a
    else:
        vp = Vc
        t1, d1, acc1 = (wv - Vc) / a, (wv * wv - Vc * Vc) / (2 * a), -sg * a
    t3, d3 = vp / a, vp * vp / (2 * a)
    d2 = max(D - d1 - d3, 0.0)
    t2 = d2 / vp if vp > 0 else 0.0
    segs = []
    if t1 > 0:
        segs.append((tc, lc, vc, acc1))
    if t2 > 0:
        segs.append((tc + t1, lc + sg * d1, sg * vp, 0.0))
    if t3 > 0:
        segs.append((tc + t1 + t2, x - sg * d3, sg * vp, -sg * a))
    segs.append((tc + t1 + t2 + t3, x, 0.0, 0.0))
    return _clean(segs)


class Drive:
    def __init__(self, l0, l_lo, l_hi, vmax, amax, internal=True, value=None):
        self.lo, self.hi, self.V, self.a = l_lo, l_hi, vmax, amax
        self.segs = [(0.0, l0, 0.0, 0.0)]
        self.last = None
        self.command(0.0, internal, l0 if value is None else value)

    def seg_index(self, t):
        k = 0
        for i, sg in enumerate(self.segs):
            if sg[0] <= t:
                k = i
        return k

    def eval(self, t, k=None):
        if k is None:
            k = self.seg_index(t)
        t_k, l_k, v_k, a_k = self.segs[k]
        tau = t - t_k
        return l_k + v_k * tau + 0.5 * a_k * tau * tau, v_k + a_k * tau, a_k

    def command(self, tc, internal, value):
        if self.last == (internal, value):
            return                                  # same command: no restart
        self.last = (internal, value)
        lc, vc, _ = self.eval(tc)
        keep = [sg for sg in self.segs if sg[0] < tc]
        if internal:
            x = min(max(value, self.lo), self.hi)
            new = go_to(tc, lc, vc, x, self.V, self.a)
        else:
            r = min(max(value, -self.V), self.V)
            if r == 0:
                if vc == 0:
                    new = [(tc, lc, 0.0, 0.0)]
                else:
                    new = [(tc, lc, vc, -_sign(vc) * self.a),
                           (tc + abs(vc) / self.a, lc + vc * abs(vc) / (2 * self.a), 0.0, 0.0)]
            else:
                new = go_to(tc, lc, vc, self.hi if r > 0 else self.lo, abs(r), self.a)
        self.segs = _clean(keep + new)

    def switches(self):
        return [sg[0] for sg in self.segs]


# --------------------------------------------------------------------------------------------
# 6. Simulation
# --------------------------------------------------------------------------------------------
DEFAULTS = dict(mA=500.0, mC=50.0, mL=40.0, rL=0.5, rho=1.5, E=2e8, I=1e-4, IL=None, ke=0.1,
                g=9.81, l0=15.0, s0=10.0, lMin=2.0, vMax=0.5, aMax=0.25,
                kpA=200.0, kvA=200.0, kpth=200.0, kvth=150.0, kpde=200.0, kvde=150.0,
                kpC=100.0, kvC=100.0, xAd=0.0, xCd=0.0, sigma=1.0,
                A=200.0, f=0.05, tg=20.0)


def param_vector(p):
    IL_ = p["IL"] if p["IL"] is not None else 2 * p["mL"] * p["rL"] ** 2 / 5
    return [p["mA"], p["mC"], p["mL"], p["rL"], p["rho"], p["E"], p["I"], IL_, p["ke"], p["g"],
            p["l0"], p["s0"]]


def gust(p, t):
    x = (math.pi * p["f"] * (t - p["tg"])) ** 2
    return p["A"] * (1 - 2 * x) * math.exp(-x)


def controls(p, y):
    xA_, xC_, th_, de_, uA_, uC_, thd_, ded_ = y[:8]
    FA = -p["kpA"] * (xA_ - p["xAd"]) - p["kvA"] * uA_
    FC = (p["sigma"] * (p["kpth"] * th_ + p["kvth"] * thd_ + p["kpde"] * de_ + p["kvde"] * ded_)
          - p["kpC"] * (xC_ - p["xCd"]) - p["kvC"] * uC_)
    return FA, FC


COLUMNS = ["time", "x_A", "x_C", "theta", "delta", "x_A_dot", "x_C_dot", "theta_dot",
           "delta_dot", "l", "l_dot", "l_ddot", "F_A", "F_C", "hoist_force", "T", "V", "p_A",
           "p_C"]


class Sim:
    def __init__(self, fn, p, drive):
        self.fn, self.p, self.drive = fn, p, drive
        self.pv = param_vector(p)
        self.keEI = 4 * p["ke"] * p["E"] * p["I"]          # B44 = 4 k_e E I l

    def evaluate(self, t, y, k):
        lv, lvd, lvdd = self.drive.eval(t, k)
        th_ = y[2]
        out = self.fn(math.sin(th_), math.cos(th_), y[3], y[4], y[5], y[6], y[7], lv, lvd, lvdd,
                      *self.pv)
        M = np.array(out[0:16]).reshape(4, 4)
        FA, FC = controls(self.p, y)
        tau = np.array([FA + gust(self.p, t), FC, 0.0, 0.0])
        acc = np.linalg.solve(M, tau - np.array(out[16:20]))
        Fl = float(np.dot(out[20:24], acc) + out[24] * lvdd + out[25])
        return dict(acc=acc, Fl=Fl, T=out[26], V=out[27], pA=out[28], pC=out[29], FA=FA, FC=FC,
                    tau=tau, l=lv, ld=lvd, ldd=lvdd)

    def rhs(self, t, y, k):
        e = self.evaluate(t, y, k)
        power = e["Fl"] * e["ld"] + float(np.dot(e["tau"], y[4:8])) - self.keEI * e["l"] * y[7] ** 2
        return np.concatenate([y[4:8], e["acc"], [power]])

    def run(self, y0, t_end=60.0, dt_out=0.05, rtol=1e-12, scale=1.0):
        from scipy.integrate import solve_ivp
        n = int(round(t_end / dt_out))
        tout = np.arange(n + 1) / round(1 / dt_out)
        atol = np.array([1e-14] * 3 + [1e-18] + [1e-14] * 3 + [1e-18] + [1e-9]) * scale
        sw = [s for s in self.drive.switches() if 0 < s < t_end]
        bounds = [0.0] + sw + [t_end]
        y = np.concatenate([np.asarray(y0, float), [0.0]])
        rows = []
        max_step = min(0.5, 0.1 / self.p["f"]) if self.p["A"] != 0 else 0.5
        for i in range(len(bounds) - 1):
            ta, tb = bounds[i], bounds[i + 1]
            k = self.drive.seg_index(ta)
            last = i == len(bounds) - 2
            sel = [t for t in tout if ta - 1e-9 <= t and (t < tb - 1e-9 or (last and t <= tb))]
            sol = solve_ivp(self.rhs, (ta, tb), y, method="DOP853", rtol=rtol, atol=atol,
                            dense_output=True, max_step=max_step, args=(k,))
            assert sol.success, sol.message
            for t in sel:
                yt = y if abs(t - ta) < 1e-9 else sol.sol(t)
                rows.append((t, yt, k))
            y = sol.y[:, -1]
        data = []
        for t, yt, k in rows:
            e = self.evaluate(t, yt[:8], k)
            data.append([t, *yt[:8], e["l"], e["ld"], e["ldd"], e["FA"], e["FC"], -e["Fl"],
                         e["T"], e["V"], e["pA"], e["pC"], yt[8]])
        return np.array(data)


def make_case(name, variant, conv):
    p = dict(DEFAULTS)
    p["cuboid"] = conv
    if name == "limit":
        p["s0"] = 5.0
    hi = p["l0"] + p["s0"]
    if name in ("lower", "raise"):
        dr = Drive(p["l0"], p["lMin"], hi, p["vMax"], p["aMax"], internal=True)
        dr.command(5.0, True, 25.0 if name == "lower" else 8.0)
    else:
        dr = Drive(p["l0"], p["lMin"], hi, p["vMax"], p["aMax"], internal=False, value=0.0)
        if name == "limit":
            dr.command(5.0, False, 0.5)
        else:
            dr.command(5.0, False, 0.3)
            dr.command(25.0, False, -0.4)
            dr.command(40.0, False, 0.0)
    return p, dr


CASES = [(c, v, "paper") for c in ("lower", "raise", "limit", "rate") for v in VARIANTS] + \
        [("lower", "full", "consistent")]


def fname(case, variant, conv):
    return f"{case}_{variant}" + ("_consistent" if conv == "consistent" else "") + ".csv"


def write_csv(path, data, fmt):
    """Plain CSV: one header line, then 1201 rows.  %.15g (15 significant digits) keeps every
    file below 400 KB; %.15e (16 digits) would make them about 510 KB, and the data are
    accurate to about 1e-11 relative anyway (docs/hoisting-reference.md)."""
    np.savetxt(path, data[:, :len(COLUMNS)] + 0.0, fmt=fmt, delimiter=",", header=",".join(COLUMNS),
               comments="")


_DERIVED = {}
_FN = {}


def get_fn(variant, conv):
    if conv not in _DERIVED:
        _DERIVED[conv] = derive(conv, verbose=True)
    if (variant, conv) not in _FN:
        _FN[(variant, conv)] = build_numeric(_DERIVED[conv], variant)
    return _FN[(variant, conv)]


def energy_residual(data):
    """max |E(t) - E(0) - W(t)|, W = integral of F_l l' + X'^T tau - B44 delta'^2."""
    Et = data[:, 15] + data[:, 16]
    return np.max(np.abs(Et - Et[0] - data[:, 19])), Et


# --------------------------------------------------------------------------------------------
# 7. Closed forms (printed for the docs)
# --------------------------------------------------------------------------------------------
def back(e):
    return sp.factor_terms(sp.collect(sp.expand(e.subs({S: sp.sin(th), C: sp.cos(th)})),
                                      [ld, ldd, de, ded, thd, uA, uC], evaluate=True))


def print_forms():
    for conv in ("paper", "consistent"):
        d = _DERIVED.get(conv) or derive(conv, verbose=True)
        _DERIVED[conv] = d
        M5, R, H = d["M5"], d["R"], d["H"]
        print(f"\n===== cuboid energy {conv} =====")
        for i, nm in enumerate(["x_A", "x_C", "theta", "delta", "l"]):
            print(f"M5[{nm}, l]  =", back(sp.collect(M5[i, 4], [de, S, C])))
        for i, nm in enumerate(["x_A", "x_C", "theta", "delta"]):
            hl = sp.expand(H[i] - M5[i, 4] * ldd)
            print(f"H[{nm}] (l' part, l''-part = M5[{nm},l] l'') =", back(hl))
        Fl = sum(M5[4, j] * QDD[j] for j in range(5)) + R[4]
        print("F_l =", back(Fl))
        ten = sp.expand(-Fl + rho * stored * ldd).subs({de: 0, ded: 0, dedd: 0})
        rigid = (mL + rho * l) * (g * C - (aA + aC) * S) + (mL * (l + rL) + rho * l ** 2 / 2) * thd ** 2
        print("cable.tension - rigid formula (delta = delta' = 0) =", back(trig_nf(ten - rigid)))
        print("p_A =", back(sp.diff(d["T"], uA)))
        print("p_C =", back(sp.diff(d["T"], uC)))


# --------------------------------------------------------------------------------------------
# 8. Checks of docs/hoisting.md 7.2-7.3 and the tension at rest
# --------------------------------------------------------------------------------------------
def check_kinematics(n=20, seed=1, amp=1e-4):
    """T of the symbolic derivation against T computed numerically from material-point positions:
    label xi = l - z (distance from the load end), positions p(l - xi; X, l) at t -/+ h with X and
    l advanced by their rates, central differences, Gauss-Legendre over the labels.  The two
    differ only by the truncation (terms of degree >= 3 in delta, delta')."""
    rng = np.random.default_rng(seed)
    xg, wg = np.polynomial.legendre.leggauss(40)
    worst = 0.0
    for conv in ("paper", "consistent"):
        fn = get_fn("full", conv)
        for _ in range(n):
            p = dict(DEFAULTS)
            pv = param_vector(p)
            mA_, mC_, mL_, rL_, rho_, E_, I_, IL_, ke_, g_, l0_, s0_ = pv
            X = np.array([rng.normal(), rng.normal(), rng.uniform(-0.5, 0.5), rng.uniform(-1, 1) * amp])
            Xd = np.array([rng.normal(), rng.normal(), rng.normal() * 0.3, rng.normal() * amp])
            lv, lvd = rng.uniform(5, 24), rng.uniform(-0.5, 0.5)
            h = 1e-5

            def pos(zz, Xs, ls):
                sA = np.sin(Xs[2]); cA = np.cos(Xs[2])
                ss = zz - 2.0 / 3.0 * Xs[3] ** 2 * zz ** 3
                ww = zz ** 2 * Xs[3]
                return np.array([Xs[0] + Xs[1] + ss * sA + ww * cA, -ss * cA + ww * sA])

            def posL(Xs, ls):
                ph = 2 * ls * Xs[3]
                s_l = ls - 2.0 / 3.0 * Xs[3] ** 2 * ls ** 3 + rL_ * (1 - ph ** 2 / 2)
                q_l = ls ** 2 * Xs[3] + rL_ * ph
                sA = np.sin(Xs[2]); cA = np.cos(Xs[2])
                return np.array([Xs[0] + Xs[1] + s_l * sA + q_l * cA, -s_l * cA + q_l * sA])

            xi = (xg + 1) / 2 * lv
            Xp, Xm, lp, lm = X + h * Xd, X - h * Xd, lv + h * lvd, lv - h * lvd
            vc = (pos(lp - xi, Xp, lp) - pos(lm - xi, Xm, lm)) / (2 * h)
            Tcab = 0.5 * rho_ * np.sum(wg * lv / 2 * (vc ** 2).sum(axis=0))
            vl = (posL(Xp, lp) - posL(Xm, lm)) / (2 * h)
            om = ((Xp[2] + 2 * lp * Xp[3]) - (Xm[2] + 2 * lm * Xm[3])) / (2 * h)
            mct = mC_ - rho_ * (lv - l0_)
            ucub = Xd[1] if conv == "paper" else Xd[0] + Xd[1]
            Tnum = (0.5 * mA_ * Xd[0] ** 2 + 0.5 * mct * ucub ** 2 + Tcab + 0.5 * mL_ * (vl ** 2).sum()
                    + 0.5 * IL_ * om ** 2 + 0.5 * rho_ * (s0_ - (lv - l0_)) * lvd ** 2)
            out = fn(np.sin(X[2]), np.cos(X[2]), X[3], *Xd, lv, lvd, 0.0, *pv)
            worst = max(worst, abs(out[26] - Tnum) / abs(Tnum))
    print(f"kinematics: symbolic T vs T from material-point finite differences, 40 random states, "
          f"|delta|, |delta'| ~ {amp:g}: max relative difference {worst:.1e}")
    return worst


def checks(rtol=1e-12):
    print("\n--- checks ---")
    k4, k5 = check_kinematics(amp=1e-4), check_kinematics(amp=1e-5)
    assert k4 < 1e-7 and k5 < 1e-9 and k4 / k5 > 300   # the truncated terms: cubic in delta
    # tension at rest (exact, symbolic): q' = q'' = 0, l' = l'' = 0, X = 0
    for conv in ("paper", "consistent"):
        get_fn("full", conv)
        d = _DERIVED[conv]
        Fl = sum(d["M5"][4, j] * QDD[j] for j in range(5)) + d["R"][4]
        rest = {de: 0, ded: 0, dedd: 0, uA: 0, uC: 0, thd: 0, aA: 0, aC: 0, thdd: 0, ld: 0,
                ldd: 0, S: 0, C: 1}
        hf = sp.simplify((-Fl).subs(rest))
        rigid = ((mL + rho * l) * g).subs(rest)
        num = {mL: 40, rho: sp.Rational(3, 2), g: sp.Rational(981, 100), l: 15}
        print(f"[{conv}] hoist.force at rest = {hf} = {float(hf.subs(num)):.6f} N; "
              f"tension - rigid formula at rest = {sp.simplify(hf - rigid)}")
    free = dict(kpA=0.0, kvA=0.0, kpth=0.0, kvth=0.0, kpde=0.0, kvde=0.0, kpC=0.0, kvC=0.0,
                ke=0.0, A=0.0)
    for conv in ("paper", "consistent"):
        for tgt in (22.0, 8.0):
            p = dict(DEFAULTS, **free)
            dr = Drive(p["l0"], p["lMin"], p["l0"] + p["s0"], p["vMax"], p["aMax"])
            dr.command(5.0, True, tgt)
            sim = Sim(get_fn("full", conv), p, dr)
            t1 = time.time()
            data = sim.run([0, 0, 0.05, 1e-4, 0, 0, 0, 0], rtol=rtol, scale=rtol / 1e-12)
            res, Et = energy_residual(data)
            e0 = Et[0]
            Eeq = float(-p["g"] * (p["rho"] * p["l0"] ** 2 / 2 + p["mL"] * (p["l0"] + p["rL"])))
            pA, pC = data[:, 17], data[:, 18]
            scale = np.max(np.abs((p["mC"] + p["mL"] + p["rho"] * p["l0"]) * data[:, 6]))
            print(f"[{conv}] free run 15 -> {tgt:g}: energy residual {res:.3e} J = "
                  f"{res / (e0 - Eeq):.3e} x (E0 - E_eq = {e0 - Eeq:.6f} J); "
                  f"|p_A| max {np.max(np.abs(pA - pA[0])):.3e}, |p_C| max "
                  f"{np.max(np.abs(pC - pC[0])):.3e} N s (scale max|a1 u_C| = {scale:.4e}, "
                  f"relative {max(np.max(np.abs(pA - pA[0])), np.max(np.abs(pC - pC[0]))) / scale:.2e}); "
                  f"{time.time() - t1:.1f} s", flush=True)


def main(argv):
    if "--forms" in argv:
        print_forms()
        return
    outdir = argv[1]
    fmt = "%.15g"
    acc = "--accuracy" in argv
    results = {}
    for case, variant, conv in CASES:
        p, dr = make_case(case, variant, conv)
        sim = Sim(get_fn(variant, conv), p, dr)
        t1 = time.time()
        data = sim.run([0.0] * 8)
        res, Et = energy_residual(data)
        path = f"{outdir}/{fname(case, variant, conv)}"
        write_csv(path, data, fmt)
        results[(case, variant, conv)] = data
        print(f"{fname(case, variant, conv)}: {time.time() - t1:.1f} s, drive segments "
              f"{[tuple(round(x, 9) for x in sg) for sg in dr.segs]}, energy-balance residual {res:.3e} J "
              f"(max |E - E0| {np.max(np.abs(Et - Et[0])):.3e} J), max|theta| "
              f"{np.max(np.abs(data[:, 3])):.4e}, max|delta| {np.max(np.abs(data[:, 4])):.4e}, "
              f"hoist_force {np.min(data[:, 14]):.3f}..{np.max(data[:, 14]):.3f}", flush=True)
        if acc:
            for rt in (1e-13, 1e-10):
                other = sim.run([0.0] * 8, rtol=rt, scale=rt / 1e-12)
                diff = np.max(np.abs(other[:, 1:19] - data[:, 1:19]), axis=0)
                peak = np.max(np.abs(data[:, 1:19]), axis=0)
                print(f"   rtol {rt:g} vs 1e-12, max |diff| (relative to column peak): " +
                      ", ".join(f"{c} {d_:.1e} ({d_ / pk if pk else 0:.0e})"
                                for c, d_, pk in zip(COLUMNS[1:], diff, peak)), flush=True)
    if "--checks" in argv:
        checks()


if __name__ == "__main__":
    main(sys.argv)
