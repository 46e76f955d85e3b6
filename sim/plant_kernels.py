"""Compiled per-period algebra of the hybrid plant (`wbc.sim.hybrid`), between pinocchio calls.

pinocchio computes the rigid-body dynamics (ABA, CRBA, nle, frame Jacobians and
accelerations, CoM, kinetic energy); these kernels do the algebra around its calls that
was numpy and Python, so that a control period is a handful of calls:

* a control sample (`sample`): the ground forces, lambda on the front foot and
  f_stance = m a_G - m g0 - lambda - sum f_ext on the stance foot (`forces` at other
  states), with the log row (`row`), the held torque (`hold_torque`) and the first RK4
  stage;
* RK4 (`rk4_begin`, `rk4_stage`, `rk4_stage_double`): slopes k_i = (v_i, qdd_i), stage
  states x0 + c_i h k_{i-1} (c = 0, 1/2, 1/2, 1), x(h) = x0 + h/6 (k1 + 2 k2 + 2 k3 +
  k4);
* the closed chain of double support (eq. (7)-(11)), with the algebra of
  `wbc.sim.chain_kernels` (the front leg's IK, its rates eq. (9), the constrained
  accelerations by KKT or eq. (11)) on the workspace: `close_chain_ik`,
  `close_chain_rates`, and `double_solve`, which picks KKT or eq. (11) and may keep
  the tau-independent terms of a step's end for the sample that follows there
  (`hold_solve`: the new torque held, then solved from them);
* the guard values and their sign changes, with the adoption of a step (`guards`).

Memory. The plant's numbers live in one float64 workspace (`Workspace.w`, layout: the
offsets below) and in pinocchio's Data (data.ddq, data.M, data.nle, data.com[0],
data.vcom[0], data.acom[0], the swing foot's data.oMf translation, the joints'
data.liMi and data.v, and data.a and data.oMi's rotation of the swing foot's joint),
which the kernels read in place through one int64 address table (`wbc.kernels.memory`;
the arrays are fetched once: each stays valid for the Data's lifetime). From that data
they also derive what a pinocchio call would return (`_frame_drift`, `_kinetic_energy`,
`_com_position`: its operations in its order, tested equal), one call fewer each. The
workspace kernels take the table's address, an int: few scalar arguments are the
cheapest to pass. States (q, v) are 10-vectors at X (the current state), XS (an RK4
stage) and XN (the end of a step); the kernels allocate nothing (scratch space is in
the workspace).

The impact (eq. (5)-(6)) is `wbc.sim.chain_kernels.impact`, an array kernel, as are
that module's others (re-exported here); tests/test_plant_kernels.py checks each
kernel against the numpy/pinocchio computation it replaced.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from wbc.compiled import jit
from wbc.kernels.memory import addresses, f64, i64
from wbc.sim.chain_kernels import (  # the array kernels are re-exported (__all__)
    N_SCRATCH,
    _chain,
    _gamma,
    _ik,
    _kkt,
    _reach,
    chain,
    gamma_solve,
    impact,
    kkt_solve,
    leg_ik,
    leg_reach,
)
from wbc.sim.sim_log import ROW_WIDTH

__all__ = [
    "Workspace",
    "chain",
    "chain_code",
    "close_chain_ik",
    "close_chain_rates",
    "double_solve",
    "forces",
    "gamma_solve",
    "guard_code",
    "guards",
    "hold_solve",
    "hold_torque",
    "impact",
    "kkt_solve",
    "leg_ik",
    "leg_reach",
    "rk4_begin",
    "rk4_finish",
    "rk4_stage",
    "rk4_stage_double",
    "row",
    "sample",
]

NQ = 5
NG = 10  # guards, in `wbc.sim.hybrid`'s order
# guard indices (`wbc.sim.hybrid`); each fires by falling from > 0 to <= 0
G_TOUCHDOWN, G_BELOW, G_FALL, G_KNEE_STANCE, G_KNEE_SWING = range(5)
G_TAKEOFF, G_UNI_STANCE, G_UNI_FRONT, G_FRIC_STANCE, G_FRIC_FRONT = range(5, 10)
#: `guards` return bit: the touchdown guard has just been armed (at a committed step)
ARMED = 1 << NG
#: `rk4_finish` return bit: the step's end is not finite (no guards)
DIVERGED = 1 << (NG + 1)
# `sample` / `forces` status bits (NOT_HELD: `sample` held no torque, it was not finite)
FINITE, STANCE_PULLS, VIOLATED, NOT_HELD = 1, 2, 4, 8

# ---------------------------------------------------------------- workspace layout
X = 0  # current state (q, v) (10), followed by
F = 10  # the forces of the last control sample: stance (x, z), front (x, z)
XS = 14  # RK4 stage state (10)
XN = 24  # state at the end of a step (10)
K = 34  # RK4 slopes (4 x 10)
QDD0 = 74  # qdd at X under the held torque (the first slope, once a sample is taken)
TAU = 79  # held torque (5)
ACC = 84  # double-support qdd (5)
LAM = 89  # double-support front-foot force lambda (2)
FG = 91  # forces at a guard's state (4)
G = 95  # guard values at X (10)
GN = 105  # guard values just computed (10)
JC = 115  # swing-foot Jacobian, x and z rows (2 x 5), at the last `chain`
J34 = 125  # its entries a1, a2, a, b, c1, c2, c, d, det (`chain`)
COM = 134  # CoM (x, z) and its velocity (x, z) at the sample, model frame
KE = 138  # kinetic energy at the sample [J]
HEIGHT = 139  # swing-foot height above the terrain at the last single-support guards
STANCE = 140  # world (x, z) of the stance foot
FRONT = 142  # front foot - stance foot (fx, fz), model frame
LOAD = 144  # sum of the active external forces (x, z) [N]
MASS, GRAV, MG, MU, CLEARANCE, FALL_HEIGHT, GROUND_TOL, SHANK, THIGH = range(146, 155)
# flags (1.0 / 0.0): double support, touchdown armed, `SimConfig` switches, loads on,
# close the chain of each stage state in the stage kernels (double support, no loads)
DOUBLE, ARMED_FLAG, TERMINAL, FORCE_TAKEOFF, STRICT_UNI, STRICT_FRIC, KKT = range(155, 162)
LOADED, IK = 162, 163
H, STAGE = 164, 165  # the RK4 step [s] and the next stage's index
MODE_VALUE, STEP = 166, 167  # logged: `Mode` value, touchdowns so far
# the closed chain's tau-independent terms at a step's end, for the next sample there
# (`double_solve` STORE / CACHED): M (5 x 5), h, drift (x, z), JC, J34
C_M, C_H, C_DRIFT, C_JC, C_J34 = 168, 193, 198, 200, 210
FOOT_P = 219  # the swing foot's placement in its joint (x, y, z) [m] (`_frame_drift`)
# the bodies of joints 1..NQ, NB each: mass, lever (3), rotational inertia about the CoM
# (xx, xy, yy, xz, yz, zz, as pinocchio's Symmetric3), armature (`_kinetic_energy`)
BODY, NB = 222, 11
COM_S = BODY + NQ * NB  # `_com_position`'s subtree masses and sums (NQ + 1, 3 (NQ + 1))
SCRATCH = COM_S + 4 * (NQ + 1)  # the solves' scratch, N_SCRATCH (then 7 more:
FORCE_TOL = SCRATCH + N_SCRATCH + 7  # drift, residual), `SimConfig.force_tolerance` [N]
NW = FORCE_TOL + 1
assert F == X + 2 * NQ  # a state snapshot copies x and the forces at once

# address table entries
T_W, T_DDQ, T_COM, T_VCOM, T_ACOM, T_FOOT, T_M, T_NLE, T_EDGES, T_HEIGHTS, T_NEDGES = range(11)
# the swing foot's joint in pinocchio's Data: data.a, data.v (6, linear then angular) and
# data.oMi's rotation (3 x 3, column-major)
T_A, T_V, T_R = 11, 12, 13
# the joints 1..NQ: data.liMi's rotations (column-major) and translations, data.v, and
# the joints' parents (integers)
T_LR, T_LT, T_VJ, T_PARENT = 14, 14 + NQ, 14 + 2 * NQ, 14 + 3 * NQ
NT = 14 + 4 * NQ
# `sample` flags
KEEP, PREPARE, GUARDS, HOLD = 1, 2, 4, 8
# `double_solve` flags
STORE, CACHED, FRAME_DRIFT = 1, 2, 4

_NAN = math.nan


# ---------------------------------------------------------------- helpers (inlined)
@numba.njit(inline="always")
def _double_solve(t, w, drift, r, frame):  # pragma: no cover - compiled
    """Double-support qdd and lambda into ACC, LAM after crba, nle (with loads, r =
    rnea(q, v, 0, fext)) and the drift Jdot qd: from pinocchio's joint data if `frame`
    (`_frame_drift`), else drift[0], drift[2] (a Motion's vector). Returns the drift."""
    gam = w[SCRATCH + N_SCRATCH : SCRATCH + N_SCRATCH + 2]
    if frame:
        _frame_drift(t, w, gam)
    else:
        gam[0], gam[1] = drift[0], drift[2]
    M, nle = f64(t[T_M], NQ * NQ), f64(t[T_NLE], NQ)
    _solve_terms(w, M, nle, r, gam, w[JC : JC + 2 * NQ], w[J34 : J34 + 9])
    return gam


@numba.njit(inline="always")
def _rotate(R, x, y, z):  # pragma: no cover - compiled
    """R (x, y, z) for R 3 x 3 column-major, each row summed left to right (as Eigen)."""
    return (
        (R[0] * x + R[3] * y) + R[6] * z,
        (R[1] * x + R[4] * y) + R[7] * z,
        (R[2] * x + R[5] * y) + R[8] * z,
    )


@numba.njit(inline="always")
def _frame_drift(t, w, gam):  # pragma: no cover - compiled
    """The swing foot's classical acceleration Jdot qd (x, z) [m/s^2] into gam, from
    pinocchio's data of its joint (after computeAllTerms, or forwardKinematics(q, v,
    0)): a, v and the rotation R of oMi, with the foot at p in the joint (FOOT_P):
    R (a_lin + a_ang x p) + (R v_ang) x R (v_lin + v_ang x p), in the operations and
    order of getFrameClassicalAcceleration(LOCAL_WORLD_ALIGNED) (so equal to it)."""
    a, v, R = f64(t[T_A], 6), f64(t[T_V], 6), f64(t[T_R], 9)
    px, py, pz = w[FOOT_P], w[FOOT_P + 1], w[FOOT_P + 2]
    lx, ly, lz = _rotate(
        R, v[0] + (v[4] * pz - v[5] * py), v[1] + (v[5] * px - v[3] * pz),
        v[2] + (v[3] * py - v[4] * px),
    )  # fmt: skip
    wx, wy, wz = _rotate(R, v[3], v[4], v[5])
    ax, _, az = _rotate(
        R, a[0] + (a[4] * pz - a[5] * py), a[1] + (a[5] * px - a[3] * pz),
        a[2] + (a[3] * py - a[4] * px),
    )  # fmt: skip
    gam[0] = ax + (wy * lz - wz * ly)
    gam[1] = az + (wx * ly - wy * lx)


@numba.njit(inline="always")
def _kinetic_energy(t, w, s):  # pragma: no cover - compiled
    """pinocchio's computeKineticEnergy after its forward kinematics (to the velocities)
    at the state at offset s: 1/2 sum_i (v_i . I_i v_i + armature_i qd_i^2) [J], from
    data.v and the bodies (BODY), in its operations and order (so equal to it)."""
    e = 0.0
    for j in range(NQ):
        b = BODY + NB * j
        m, cx, cy, cz = w[b], w[b + 1], w[b + 2], w[b + 3]
        v = f64(t[T_VJ + j], 6)
        lx, ly, lz, ax, ay, az = v[0], v[1], v[2], v[3], v[4], v[5]
        kx, ky, kz = cy * az - cz * ay, cz * ax - cx * az, cx * ay - cy * ax  # c x w
        res = m * (((lx * lx + ly * ly) + lz * lz) - 2.0 * ((lx * kx + ly * ky) + lz * kz))
        nm = -m  # -m c x (c x w)
        ux, uy, uz = nm * (cy * kz - cz * ky), nm * (cz * kx - cx * kz), nm * (cx * ky - cy * kx)
        res += (ax * ux + ay * uy) + az * uz
        res += (
            w[b + 4] * (ax * ax) + w[b + 6] * (ay * ay) + w[b + 9] * (az * az)
            + 2.0 * (w[b + 5] * (ax * ay) + w[b + 7] * (ax * az) + w[b + 8] * (ay * az))
        )  # fmt: skip
        e += res
        qd = w[s + NQ + j]
        e += w[b + 10] * (qd * qd)
    return e * 0.5


@numba.njit(inline="always")
def _com_position(t, w):  # pragma: no cover - compiled
    """pinocchio's centerOfMass(POSITION) after its forward kinematics (data.liMi): the
    subtrees' masses and sums m c, accumulated from the leaves to the root, over the
    total mass; its operations and order (so equal to data.com[0] then). Returns z."""
    mass, c = w[COM_S : COM_S + NQ + 1], w[COM_S + NQ + 1 : COM_S + 4 * (NQ + 1)]
    mass[0] = c[0] = c[1] = c[2] = 0.0
    for j in range(NQ):
        b, m = BODY + NB * j, w[BODY + NB * j]
        mass[j + 1] = m
        c[3 * j + 3], c[3 * j + 4], c[3 * j + 5] = m * w[b + 1], m * w[b + 2], m * w[b + 3]
    for i in range(NQ, 0, -1):
        p, mi = t[T_PARENT + i - 1], mass[i]
        R, tr = f64(t[T_LR + i - 1], 9), f64(t[T_LT + i - 1], 3)
        rx, ry, rz = _rotate(R, c[3 * i], c[3 * i + 1], c[3 * i + 2])
        mass[p] += mi
        c[3 * p] += rx + mi * tr[0]
        c[3 * p + 1] += ry + mi * tr[1]
        c[3 * p + 2] += rz + mi * tr[2]
    return c[2] / mass[0]


@numba.njit(inline="always")
def _solve_terms(w, M, nle, r, gam, jc, e):  # pragma: no cover - compiled
    """`kkt_solve` or `gamma_solve` (the KKT flag) on the given terms, into ACC, LAM."""
    tau = w[TAU : TAU + NQ]
    s = w[SCRATCH : SCRATCH + N_SCRATCH]
    if w[KKT] != 0.0:
        res = w[SCRATCH + N_SCRATCH + 2 : SCRATCH + N_SCRATCH + 2 + NQ]
        fext = w[LOADED] != 0.0
        for i in range(NQ):  # with loads, rnea(q, v, 0, fext) = h - sum J^T f is folded in
            res[i] = (tau[i] + nle[i] - r[i]) - nle[i] if fext else tau[i] - nle[i]
        _kkt(M, res, jc, gam, w[ACC : ACC + NQ], w[LAM : LAM + 2], s)
    else:
        h = r if w[LOADED] != 0.0 else nle
        _gamma(M, h, tau, e, gam, w[ACC : ACC + NQ], w[LAM : LAM + 2], s)


@numba.njit(inline="always")
def _cached_solve(w):  # pragma: no cover - compiled
    """`_solve_terms` on the terms a step's end kept (C_*; `double_solve` CACHED)."""
    h = w[C_H : C_H + NQ]
    jc, e = w[C_JC : C_JC + 2 * NQ], w[C_J34 : C_J34 + 9]
    _solve_terms(w, w[C_M : C_M + NQ * NQ], h, h, w[C_DRIFT : C_DRIFT + 2], jc, e)


@numba.njit(inline="always")
def _hold(w, tau):  # pragma: no cover - compiled
    """Hold tau (into TAU) if it is finite (tau . tau finite); True if held."""
    if not math.isfinite(_sumsq(tau, NQ)):
        return False
    for i in range(NQ):
        w[TAU + i] = tau[i]
    return True


@numba.njit(inline="always")
def _sumsq(x, n):  # pragma: no cover - compiled
    s = 0.0
    for i in range(n):
        s += x[i] * x[i]
    return s


@numba.njit(inline="always")
def _stage_slope(w, i, acc):  # pragma: no cover - compiled
    """k_i = (v, qdd) of the stage state XS."""
    for j in range(NQ):
        w[K + 2 * NQ * i + j] = w[XS + NQ + j]
        w[K + 2 * NQ * i + NQ + j] = acc[j]


@numba.njit(inline="always")
def _next_stage(w, i, h, ik):  # pragma: no cover - compiled
    """After slope k_i: XS = x0 + c_{i+1} h k_i (i < 3) or XN = x(h) (i = 3); the front
    leg closed by IK if `ik` (double support). In single support XN's q is set at i =
    2 already (`rk4_finish`). Returns the sum of squares of XN."""
    w[STAGE] = i + 1
    if i < 3:
        ch = (0.5 if i < 2 else 1.0) * h
        k = K + 2 * NQ * i
        for j in range(2 * NQ):
            w[XS + j] = w[X + j] + ch * w[k + j]
        if ik:
            _ik(w[XS : XS + NQ], w[FRONT], w[FRONT + 1], w[SHANK], w[THIGH])
        elif i == 2 and w[DOUBLE] == 0.0:  # XN's q is known now: k4's q part is v there
            h6 = h / 6.0
            for j in range(NQ):
                s = w[K + j] + 2.0 * w[K + 2 * NQ + j] + 2.0 * w[K + 4 * NQ + j] + w[XS + NQ + j]
                w[XN + j] = w[X + j] + h6 * s
        return 0.0
    h6 = h / 6.0
    for j in range(2 * NQ):
        s = w[K + j] + 2.0 * w[K + 2 * NQ + j] + 2.0 * w[K + 4 * NQ + j] + w[K + 6 * NQ + j]
        w[XN + j] = w[X + j] + h6 * s
    if ik:
        _ik(w[XN : XN + NQ], w[FRONT], w[FRONT + 1], w[SHANK], w[THIGH])
    return _sumsq(w[XN : XN + 2 * NQ], 2 * NQ)


@numba.njit(inline="always")
def _terrain(t, x):  # pragma: no cover - compiled
    """Ground height at x: heights[bisect_right(edges, x)] (`Terrain.height`)."""
    n = t[T_NEDGES]
    edges, heights = f64(t[T_EDGES], n + 1), f64(t[T_HEIGHTS], n + 1)
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if x < edges[mid]:
            hi = mid
        else:
            lo = mid + 1
    return heights[lo]


@numba.njit(inline="always")
def _guard_values(t, w, s, fo, out, com):  # pragma: no cover - compiled
    """Guard values at the state at offset s (pinocchio's FK and swing-foot placement
    already at it, and its CoM, else computed if `com`: `_com_position`), forces at offset
    fo (`wbc.sim.hybrid.HybridSimulator._guards`)."""
    for i in range(NG):
        out[i] = 1.0
    double, armed, terminal = w[DOUBLE] != 0.0, w[ARMED_FLAG] != 0.0, w[TERMINAL] != 0.0
    force_takeoff, strict_uni = w[FORCE_TAKEOFF] != 0.0, w[STRICT_UNI] != 0.0
    strict_fric = w[STRICT_FRIC] != 0.0
    q = w[s : s + NQ]
    if not double:
        foot = f64(t[T_FOOT], 3)
        x, z = w[STANCE] + foot[0], w[STANCE + 1] + foot[2]
        height = z - _terrain(t, x)
        w[HEIGHT] = height
        if armed:
            out[G_TOUCHDOWN] = height
        elif terminal:
            out[G_BELOW] = height + w[GROUND_TOL]
    if terminal:
        out[G_FALL] = (_com_position(t, w) if com else f64(t[T_COM], 3)[2]) - w[FALL_HEIGHT]
        out[G_KNEE_STANCE] = q[1]
        if double:  # the front leg stretched: cos(q4) reaches 1
            c = _reach(q, w[FRONT], w[FRONT + 1], w[SHANK], w[THIGH])[0]
            out[G_KNEE_SWING] = 1.0 - c
        else:
            out[G_KNEE_SWING] = -q[3]
    if strict_uni or strict_fric or (force_takeoff and double):
        nfeet = 2 if double else 1
        if double and force_takeoff:
            out[G_TAKEOFF] = w[fo + 1]
        for foot_i in range(nfeet):
            fx, fz = w[fo + 2 * foot_i], w[fo + 2 * foot_i + 1]
            rear_takes_off = force_takeoff and double and foot_i == 0
            if strict_uni and not rear_takes_off:  # beyond the tolerance: a violation
                out[G_UNI_STANCE + foot_i] = fz + w[FORCE_TOL]
            if strict_fric and fz > 0.0:  # pulling is the unilateral guard's
                out[G_FRIC_STANCE + foot_i] = w[MU] * fz - abs(fx) + w[FORCE_TOL]


@numba.njit(inline="always")
def _guards(t, w, s, fo, commit, com):  # pragma: no cover - compiled
    """`guards`."""
    gn = w[GN : GN + NG]
    _guard_values(t, w, s, fo, gn, com)
    mask = 0
    for i in range(NG):
        if w[G + i] > 0.0 and 0.0 >= gn[i]:
            mask |= 1 << i
    if commit == 2 or (commit == 1 and mask == 0):
        if commit == 1:
            for j in range(2 * NQ):
                w[X + j] = w[XN + j]
        for i in range(NG):
            w[G + i] = gn[i]
        if commit == 1 and w[DOUBLE] == 0.0 and w[ARMED_FLAG] == 0.0:
            if w[HEIGHT] > w[CLEARANCE]:
                w[ARMED_FLAG] = 1.0
                _guard_values(t, w, X, fo, w[G : G + NG], com)
                mask |= ARMED
    return mask


@numba.njit(inline="always")
def _open(tab):  # pragma: no cover - compiled
    """(table, workspace) of the table at address `tab`."""
    t = i64(tab, NT)
    return t, f64(t[T_W], NW)


@numba.njit(inline="always")
def _forces(t, w):  # pragma: no cover - compiled
    """Ground forces after pinocchio's centerOfMass(q, v, qdd) (and in double support
    ACC, LAM): f_front = lambda, f_stance = m a_G - lambda - sum f_ext + m g (z) [N];
    (fx, fz, lx, lz) and whether they are finite."""
    acom = f64(t[T_ACOM], 3)
    lx, lz = (w[LAM], w[LAM + 1]) if w[DOUBLE] != 0.0 else (0.0, 0.0)
    m = w[MASS]
    fx = m * acom[0] - lx - w[LOAD]
    fz = m * acom[2] - lz - w[LOAD + 1]
    fz += w[MG]
    return fx, fz, lx, lz, math.isfinite(fx * fx + fz * fz + (lx * lx + lz * lz))


@numba.njit(inline="always")
def _status(w, o, finite):  # pragma: no cover - compiled
    """`forces`'s status bits of the forces at offset o."""
    status = FINITE if finite else 0
    if w[o + 1] < 0.0:
        status |= STANCE_PULLS
    mu, tol = w[MU], w[FORCE_TOL]
    for foot in range(2 if w[DOUBLE] != 0.0 else 1):
        f_x, f_z = w[o + 2 * foot], w[o + 2 * foot + 1]
        if -f_z > tol or (f_z > 0.0 and abs(f_x) - mu * f_z > tol):
            status |= VIOLATED
    return status


@numba.njit(inline="always")
def _row(w, address, t):  # pragma: no cover - compiled
    """`row`."""
    r = f64(address, ROW_WIDTH)
    r[0] = t
    for i in range(NQ):
        r[1 + i] = w[X + i]
        r[1 + NQ + i] = w[X + NQ + i]
        r[1 + 2 * NQ + i] = w[TAU + i]
    o = 1 + 3 * NQ
    r[o], r[o + 1] = w[MODE_VALUE], w[STEP]
    com_z = w[STANCE + 1] + w[COM + 1]
    r[o + 2], r[o + 3] = w[STANCE] + w[COM], com_z
    r[o + 4], r[o + 5] = w[COM + 2], w[COM + 3]
    for i in range(4):
        r[o + 6 + i] = w[F + i]
    r[o + 10], r[o + 11] = w[KE], w[MG] * com_z
    r[o + 12], r[o + 13] = w[STANCE], w[STANCE + 1]


@numba.njit(inline="always")
def _begin(w, h, cached):  # pragma: no cover - compiled
    """`rk4_begin`."""
    w[H] = h
    ik = w[IK] != 0.0
    if cached:
        for j in range(NQ):
            w[K + j] = w[X + NQ + j]
            w[K + NQ + j] = w[QDD0 + j]
        _next_stage(w, 0, h, ik)
    else:
        w[STAGE] = 0
        for j in range(2 * NQ):
            w[XS + j] = w[X + j]
        if ik:
            _ik(w[XS : XS + NQ], w[FRONT], w[FRONT + 1], w[SHANK], w[THIGH])


# ---------------------------------------------------------------- workspace kernels
# Each takes `tab`, the address of the table (`Workspace.tab_address`): scalars are
# cheaper to pass than arrays, and few arguments cheaper than many.


@jit("boolean(int64, float64[:])")
def hold_torque(tab, tau):
    """Hold tau (5,) [N m] (into TAU) if it is finite (tau . tau finite); True if held."""
    return _hold(_open(tab)[1], tau)


@jit("boolean(int64, float64[:])")
def hold_solve(tab, tau):
    """`hold_torque`, then, if held, `double_solve` CACHED: the sample's qdd and lambda
    (ACC, LAM) at x in double support from the terms its step end kept. True if held."""
    w = _open(tab)[1]
    if not _hold(w, tau):
        return False
    _cached_solve(w)
    return True


@jit("void(int64, int64)")
def close_chain_ik(tab, s):
    """`leg_ik` on the state at offset s, to the front foot FRONT."""
    w = _open(tab)[1]
    _ik(w[s : s + NQ], w[FRONT], w[FRONT + 1], w[SHANK], w[THIGH])


def chain_code(s: int, write: bool) -> int:
    """`close_chain_rates`'s code: the state's offset, and whether to write v3, v4."""
    return s | int(write) << 8


@jit("float64(int64, float64[:, ::1], int64)")
def close_chain_rates(tab, J, code):
    """`chain` on the state at offset s (JC, J34; v3, v4 if `write`; `chain_code`);
    returns the sum of squares of that state (not finite when an entry is not)."""
    w = _open(tab)[1]
    s, write = code & 255, code >> 8 != 0
    _chain(J, w[s + NQ : s + 2 * NQ], w[JC : JC + 2 * NQ], w[J34 : J34 + 9], write)
    return _sumsq(w[s : s + 2 * NQ], 2 * NQ)


@jit("void(int64, float64[::1], float64[::1], int64)")
def double_solve(tab, drift, r, flags):
    """Double-support qdd, lambda into ACC, LAM (`kkt_solve` or `gamma_solve` by the KKT
    flag) from data.M, data.nle (with loads, r = rnea(q, v, 0, fext)), the held tau,
    JC / J34 and the drift (a Motion's vector: Jdot qd = drift[0], drift[2]; with
    `FRAME_DRIFT`, from pinocchio's data instead, drift unused: `_frame_drift`).

    `STORE`: also keep those terms (without loads) at C_*; `CACHED`: solve from the kept
    terms instead (drift and r unused), e.g. at a sample where a step's end had them.
    """
    t, w = _open(tab)
    if flags & CACHED:
        _cached_solve(w)
        return
    gam = _double_solve(t, w, drift, r, flags & FRAME_DRIFT != 0)
    if flags & STORE:
        M, nle = f64(t[T_M], NQ * NQ), f64(t[T_NLE], NQ)
        for i in range(NQ * NQ):
            w[C_M + i] = M[i]
        for i in range(NQ):
            w[C_H + i] = nle[i]
        w[C_DRIFT], w[C_DRIFT + 1] = gam[0], gam[1]
        for i in range(2 * NQ):
            w[C_JC + i] = w[JC + i]
        for i in range(9):
            w[C_J34 + i] = w[J34 + i]


@jit("int64(int64)")
def forces(tab):
    """Ground forces (`sample`'s) at a guard's state into FG; returns the status bits
    FINITE, STANCE_PULLS and VIOLATED (a foot in contact pulls or leaves the friction
    cone)."""
    t, w = _open(tab)
    fx, fz, lx, lz, finite = _forces(t, w)
    w[FG], w[FG + 1], w[FG + 2], w[FG + 3] = fx, fz, lx, lz
    return _status(w, FG, finite)


@jit("int64(int64, float64[:], int64, int64, float64, float64)")
def sample(tab, tau, flags, row_address, time, h):
    """A control sample at x, after pinocchio's centerOfMass(q, v, qdd) there: the ground
    forces into F (`forces`; the last ones kept if `KEEP` and the new ones are not
    finite), its qdd (QDD0), CoM and its velocity (COM); with the log row at
    `row_address` (if not 0; `row`) at `time` [s], the kinetic energy [J] there (KE,
    `_kinetic_energy`; else 0). With `HOLD`, first
    hold tau (5,) [N m] as `hold_torque` does; if it is not finite, return `NOT_HELD` and
    do nothing else (else tau is unused). With `PREPARE`, the
    first RK4 stage of a step of h [s] from there (`rk4_begin`, cached); with `GUARDS`
    (double support: no foot placement needed), the guards at x with these forces (G).
    Returns the status bits of F (FINITE: of the new forces)."""
    t, w = _open(tab)
    if flags & HOLD and not _hold(w, tau):
        return NOT_HELD
    fx, fz, lx, lz, finite = _forces(t, w)
    if finite or flags & KEEP == 0:
        w[F], w[F + 1], w[F + 2], w[F + 3] = fx, fz, lx, lz
    qdd = w[ACC : ACC + NQ] if w[DOUBLE] != 0.0 else f64(t[T_DDQ], NQ)
    com, vcom = f64(t[T_COM], 3), f64(t[T_VCOM], 3)
    for i in range(NQ):
        w[QDD0 + i] = qdd[i]
    w[COM], w[COM + 1], w[COM + 2], w[COM + 3] = com[0], com[2], vcom[0], vcom[2]
    w[KE] = _kinetic_energy(t, w, X) if row_address != 0 else 0.0
    if row_address != 0:
        _row(w, row_address, time)
    if flags & PREPARE:
        _begin(w, h, True)
    if flags & GUARDS:
        _guards(t, w, X, F, 2, False)
    return _status(w, F, finite)


@jit("void(int64, int64, float64)")
def row(tab, address, t):
    """Fill the log row at `address` (`SimLog.row_address`) with the sample at time t
    [s]: t, q, v, tau, mode, step, world CoM and its velocity, forces, kinetic and
    potential energy (m g z_G), stance foot."""
    _row(_open(tab)[1], address, t)


@jit("void(int64, float64, boolean)")
def rk4_begin(tab, h, cached):
    """Start an RK4 step of h [s] from X: with the sample's qdd (`cached`), k1 = (v, QDD0)
    and XS = x0 + h/2 k1 (the next stage is 1); else XS = x0 (stage 0), for the caller
    to evaluate qdd there. The chain of XS is closed if the IK flag is set."""
    _begin(_open(tab)[1], h, cached)


@jit("float64(int64)")
def rk4_stage(tab):
    """Single support: k_i = (v, data.ddq) at XS, then the next stage state, or XN after
    the last (returns its sum of squares, not finite when an entry is not)."""
    t, w = _open(tab)
    i = int(w[STAGE])
    if not 0 <= i <= 3:  # no step begun (`rk4_begin`)
        return _NAN
    _stage_slope(w, i, f64(t[T_DDQ], NQ))
    return _next_stage(w, i, w[H], False)


@jit("int64(int64, int64)")
def rk4_finish(tab, code):
    """Single support: the last `rk4_stage` (XN), then, if XN is finite, its `guards`
    (`guard_code`, without forces; pinocchio's kinematics at XN's q, which the third
    stage set). Returns the guards' bits, or `DIVERGED` if XN is not finite."""
    t, w = _open(tab)
    if int(w[STAGE]) != 3 or w[DOUBLE] != 0.0:  # not the last stage of single support
        return DIVERGED
    _stage_slope(w, 3, f64(t[T_DDQ], NQ))
    if not math.isfinite(_next_stage(w, 3, w[H], False)):
        return DIVERGED
    return _guards(t, w, code & 255, (code >> 8) & 255, (code >> 16) & 3, code >> 19 & 1 != 0)


@jit("float64(int64, float64[::1])")
def rk4_stage_double(tab, r):
    """Double support: `double_solve` at XS (`FRAME_DRIFT`: after computeAllTerms, or with
    loads forwardKinematics(q, v, 0), there), k_i = (v, ACC), then the next stage state
    (its chain closed if the IK flag is set), or XN after the last (its chain closed)."""
    t, w = _open(tab)
    i = int(w[STAGE])
    if not 0 <= i <= 3:  # no step begun (`rk4_begin`)
        return _NAN
    _double_solve(t, w, r, r, True)
    _stage_slope(w, i, w[ACC : ACC + NQ])
    return _next_stage(w, i, w[H], w[IK] != 0.0 or i == 3)


def guard_code(s: int, fo: int, commit: int, forces: bool = False, com: bool = False) -> int:
    """`guards`'s code: the state's offset s, the forces' offset fo, the commit mode,
    whether to compute the forces at s first (into FG, as `forces` does), and whether to
    compute the CoM from the kinematics at s (`_com_position`; else pinocchio's)."""
    return s | fo << 8 | commit << 16 | int(forces) << 18 | int(com) << 19


@jit("int64(int64, int64)")
def guards(tab, code):
    """Guard values into GN at the state at offset s, forces at offset fo (`guard_code`;
    with its forces flag, the forces at s are computed first, into FG; with its CoM flag,
    the CoM from pinocchio's kinematics at s, else its centerOfMass there), and the bit
    mask of guards that fell from > 0 (G) to <= 0 (GN).

    commit = 1 (the end of a step): with no such guard, adopt the step: X = XN, G = GN,
    and arm the touchdown once the swing foot is above the clearance (G recomputed,
    `ARMED` added to the result). commit = 2: G = GN (new guards at X). 0: only GN.
    """
    t, w = _open(tab)
    if code >> 18 & 1:
        fx, fz, lx, lz, _ = _forces(t, w)
        w[FG], w[FG + 1], w[FG + 2], w[FG + 3] = fx, fz, lx, lz
    return _guards(t, w, code & 255, (code >> 8) & 255, (code >> 16) & 3, code >> 19 & 1 != 0)


# ---------------------------------------------------------------- the workspace
class Workspace:
    """The plant's float64 workspace and the address table its kernels read.

    Args:
        biped: the plant's robot; its Data arrays are read in place (fetched once).

    Attributes:
        w: the workspace (layout: the module's offsets).
        tab: the int64 address table (`T_*` entries); tab_address: its address, what
            the workspace kernels take.
        x, q, v / xs, qs, vs / xn, qn, vn: views of the states X, XS, XN.
        tau, forces, qdd_double, lam, nle, ddq: views of TAU, F, ACC, LAM, data.nle,
            data.ddq.
    """

    def __init__(self, biped) -> None:
        self.w = w = np.zeros(NW)
        self.x, self.q, self.v = w[X : X + 2 * NQ], w[X : X + NQ], w[X + NQ : X + 2 * NQ]
        self.xs, self.qs, self.vs = w[XS : XS + 2 * NQ], w[XS : XS + NQ], w[XS + NQ : XS + 2 * NQ]
        self.xn, self.qn, self.vn = w[XN : XN + 2 * NQ], w[XN : XN + NQ], w[XN + NQ : XN + 2 * NQ]
        self.tau, self.forces = w[TAU : TAU + NQ], w[F : F + 4]
        self.qdd_double, self.lam = w[ACC : ACC + NQ], w[LAM : LAM + 2]
        p, data = biped.params, biped.data
        w[MASS], w[GRAV], w[MG] = biped.mass, biped.g, biped.mass * biped.g
        w[SHANK], w[THIGH] = p.shank_length, p.thigh_length
        sw = biped.frame_ids["swing_foot"]
        model = biped.model
        foot = model.frames[sw]
        w[FOOT_P : FOOT_P + 3] = foot.placement.translation
        for j in range(NQ):  # the bodies of joints 1..NQ (`_kinetic_energy`)
            body, b = model.inertias[j + 1], BODY + NB * j
            S = body.inertia
            w[b], w[b + 1 : b + 4] = body.mass, body.lever
            w[b + 4 : b + 10] = S[0, 0], S[0, 1], S[1, 1], S[0, 2], S[1, 2], S[2, 2]
            w[b + 10] = model.armature[j]
        self.ddq, self.nle = data.ddq, data.nle
        # views of pinocchio's memory, valid for the Data's lifetime (kept referenced)
        j = foot.parentJoint
        self._data_views = (
            data.ddq, data.com[0], data.vcom[0], data.acom[0], data.oMf[sw].translation,
            data.M, data.nle,
        )  # fmt: skip
        self._joint_views = (data.a[j].vector, data.v[j].vector, data.oMi[j].rotation)
        joints = range(1, NQ + 1)
        self._tree_views = (
            *(data.liMi[i].rotation for i in joints), *(data.liMi[i].translation for i in joints),
            *(data.v[i].vector for i in joints),
        )  # fmt: skip
        self._terrain = (np.zeros(1), np.zeros(1))
        self.tab = np.zeros(NT, dtype=np.int64)
        self.tab[T_W] = addresses(w)[0]
        self.tab[T_DDQ : T_NLE + 1] = addresses(*self._data_views)
        self.tab[T_A : T_R + 1] = addresses(*self._joint_views)
        self.tab[T_LR:T_PARENT] = addresses(*self._tree_views)
        self.tab[T_PARENT : T_PARENT + NQ] = [model.parents[i] for i in joints]
        self.tab_address = int(addresses(self.tab)[0])
        self.set_terrain((), (0.0,))

    def set_terrain(self, edges, heights) -> None:
        """The piecewise-constant ground (`Terrain`'s edges and heights)."""
        n = len(edges)
        e, h = np.zeros(n + 1), np.zeros(n + 1)
        e[:n], h[:] = edges, heights
        self._terrain = (e, h)
        self.tab[T_EDGES], self.tab[T_HEIGHTS] = addresses(e, h)
        self.tab[T_NEDGES] = n

    def set_config(self, config) -> None:
        """The `SimConfig` settings the kernels read."""
        w = self.w
        w[MU], w[CLEARANCE], w[FALL_HEIGHT] = config.mu, config.clearance, config.fall_height
        w[GROUND_TOL] = config.ground_tolerance
        w[TERMINAL], w[FORCE_TAKEOFF] = config.terminal_guards, config.force_takeoff
        w[STRICT_UNI], w[STRICT_FRIC] = config.strict_unilateral, config.strict_friction
        w[KKT] = config.double_support == "kkt"
        w[FORCE_TOL] = config.force_tolerance

    def guard_values(self) -> list[float]:
        """The guard values last computed (GN), as floats."""
        return self.w[GN : GN + NG].tolist()
