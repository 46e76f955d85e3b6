"""The compiled rows of the paper's tasks (one kernel, dispatching on the task kind).

`rows(buf, R, table)` fills, for each table row (`wbc.program`: kind, first row, dim,
address of the task's kernel_params, address of its constants, ints...), the task's
rows of R = [J | e | bias | a_ff | f_ff | v_d] from the State buffer `buf`
(`wbc.kernels.state`). Each kind computes what its task's Python `residual` and
`feedforward` compute, with the same floating-point formulas
(tests/test_paper_task_kernels.py holds them equal on states of a closed-loop walk).
Planar vectors are the axes (a, b) of the task's plane. The layouts of the tasks'
kernel_params are those of `wbc.tasks.kinds` (SLIP_*, SWING_*, TRUNK_*, SA_*).

* SLIP_COM (`SlipComTask`): ints = (com, com_vel, com_drift, J_com offsets, a, b).
  e = x_G, J = J_com rows, bias = Jcom_dot v rows; a_ff = the SLIP acceleration of
  eq. (17) with the energy law's Delta g (eq. (14)-(16)), f_ff = m (a_ff - g0), v_d = 0.
  The feet are points in kernel_params, or frames of the State (their offsets); with
  push only, a leg at least l0 long carries no force and no elastic energy.
* SWING_FOOT (`SwingFootTask`): ints = (com, com_drift, J_com, v offsets, a, b, foot
  frame, stance frame). xi = x_F - x_G - Pi(beta), J and bias through beta(x_G) and
  the clamped spline Pi(s) of kernel_params (lead-in before s = 0, hold from s = 1);
  a_ff = f_ff = 0 (the gravity projection is zero where the kernel applies), v_d = 0.
* TRUNK (`TrunkOrientationTask`): ints = (frame, a, b); constants = the plane normal n.
  e = wrap(theta - theta_d) to [-pi, pi), J = n . J_angular, bias = n . angular drift;
  a_ff = theta_d_ddot, f_ff = 0, v_d = theta_d_dot.
* SINGULARITY (`SingularityAvoidanceTask`): ints = (foot, knee, hip frames, v offset,
  a, b). m = sign (a x b), e = m - m0, J = dm/dq, bias = Jdot_m v; no feed-forward.

The SLIP formulas are ports of `wbc.sim.slip_model` (`spring_kernel`, `slip_energy`,
`energy_gravity_offset`, `slip_acceleration`), which stay the Python reference.
"""

from __future__ import annotations

import math

import numba

from wbc.compiled import jit
from wbc.kernels.memory import f64
from wbc.tasks.kinds import (
    SA_M0,
    SA_SIDE,
    SINGULARITY,
    SLIP_COM,
    SLIP_ED,
    SLIP_ENERGY,
    SLIP_FEET,
    SLIP_G,
    SLIP_K,
    SLIP_KE,
    SLIP_L0,
    SLIP_M,
    SLIP_NFEET,
    SLIP_PUSH,
    SLIP_SIZE,
    SLIP_VMIN,
    SWING_BETA0,
    SWING_BETA_TD,
    SWING_COEF,
    SWING_END0,
    SWING_END1,
    SWING_FOOT,
    SWING_KNOT0,
    SWING_KNOT1,
    SWING_LEAD,
    SWING_RATE,
    SWING_SIZE,
    TRUNK,
    TRUNK_ACC,
    TRUNK_RATE,
    TRUNK_THETA,
)

_HEAD = 5  # wbc.program.HEAD


# ------------------------------------------------ the SLIP template (wbc.sim.slip_model)


@jit("UniTuple(float64, 2)(float64, float64, float64, float64)")
def spring_force(k, l0, dx, dz):
    """(fx, fz) of one leg spring for the offset d = x_com - x_foot (`spring_kernel`)."""
    length = (dx * dx + dz * dz) ** 0.5
    s = k * (l0 - length) / length
    return s * dx, s * dz


@jit("float64(float64, float64, float64, float64, float64, float64, float64)")
def dg_scale(m, vx, vz, energy, energy_desired, k_e, v_min):
    """s with Delta g = s v, eq. (16), |v|^2 regularized to max(|v|^2, v_min^2)
    (`energy_gravity_offset`, `_dg_scale`)."""
    v2 = vx * vx + vz * vz
    vm2 = v_min * v_min
    return k_e * (energy_desired - energy) / (m * (vm2 if vm2 > v2 else v2))  # Python's max


@numba.njit(inline="always")
def _foot(buf, p, i, a, b):  # pragma: no cover - inlined into the kernel
    """Foot i (x, z) of a SlipComTask's kernel_params: a point (n > 0), or the position of
    a frame (n < 0: State-buffer offsets)."""
    if p[SLIP_NFEET] > 0.0:
        return p[SLIP_FEET + 2 * i], p[SLIP_FEET + 2 * i + 1]
    o = int(p[SLIP_FEET + i])
    return buf[o + a], buf[o + b]


@numba.njit(inline="always")
def _slip_com(buf, R, r0, p, ints, nv):  # pragma: no cover - inlined into the kernel
    com, vel, drift, J, a, b = ints[0], ints[1], ints[2], ints[3], ints[4], ints[5]
    x, z = buf[com + a], buf[com + b]
    k, l0, m, g = p[SLIP_K], p[SLIP_L0], p[SLIP_M], p[SLIP_G]
    n = abs(int(p[SLIP_NFEET]))
    push_only = p[SLIP_PUSH] != 0.0
    elastic = 0.0  # slip_energy's springs
    fx = fz = 0.0  # slip_acceleration's
    for i in range(n):
        px, pz = _foot(buf, p, i, a, b)
        length = math.hypot(x - px, z - pz)
        if push_only and length >= l0:  # the leg has left the ground
            continue
        elastic += 0.5 * k * (l0 - length) ** 2
        f_x, f_z = spring_force(k, l0, x - px, z - pz)
        fx, fz = fx + f_x, fz + f_z
    gx, gz = 0.0, -g  # g0 + Delta g
    if p[SLIP_ENERGY] != 0.0:
        vx, vz = buf[vel + a], buf[vel + b]
        energy = 0.5 * m * (vx * vx + vz * vz) + m * g * z + elastic
        s = dg_scale(m, vx, vz, energy, p[SLIP_ED], p[SLIP_KE], p[SLIP_VMIN])
        gx, gz = gx + s * vx, gz + s * vz
    else:
        gx, gz = gx + 0.0, gz + 0.0
    acc = (fx / m + gx, fz / m + gz)
    force = (m * (acc[0] - 0.0), m * (acc[1] + g))  # m (acc - g0)
    for r in range(2):
        axis = a if r == 0 else b
        row = R[r0 + r]
        for j in range(nv):
            row[j] = buf[J + axis * nv + j]
        row[nv] = buf[com + axis]
        row[nv + 1] = buf[drift + axis]
        row[nv + 2] = acc[r]
        row[nv + 3] = force[r]
        row[nv + 4] = 0.0


# ------------------------------------------------------------------ the swing foot


@numba.njit(inline="always")
def _shape(p, beta):  # pragma: no cover - inlined into the kernel
    """Pi(beta), dPi/dbeta, d2Pi/dbeta2 as six floats (`SwingFootTask.shape`)."""
    b0, btd = p[SWING_BETA0], p[SWING_BETA_TD]
    s = (b0 - beta) / (b0 - btd)
    c = -1.0 / (b0 - btd)
    e0, e1 = p[SWING_END0], p[SWING_END0 + 1]
    if s < 0.0:  # the lead-in, then a hold
        w = p[SWING_LEAD]
        m0, m1 = p[SWING_RATE], p[SWING_RATE + 1]
        if s <= -w:
            return e0 - (0.5 * w) * m0, e1 - (0.5 * w) * m1, 0.0, 0.0, 0.0, 0.0
        u = s + 0.5 * s * s / w
        d = (1.0 + s / w) * c
        dd = c * c / w
        return e0 + u * m0, e1 + u * m1, d * m0, d * m1, dd * m0, dd * m1
    if s >= 1.0:  # past beta_td: hold
        return p[SWING_END1], p[SWING_END1 + 1], 0.0, 0.0, 0.0, 0.0
    i = 0 if s < p[SWING_KNOT1] else 1  # the piece of s, as scipy picks it
    t = s - p[SWING_KNOT0 + i]
    o = SWING_COEF + 8 * i
    pi0, dpi0, ddpi0 = _piece(p, o, t)
    pi1, dpi1, ddpi1 = _piece(p, o + 1, t)
    return pi0, pi1, dpi0 * c, dpi1 * c, ddpi0 * c * c, ddpi1 * c * c


@numba.njit(inline="always")
def _piece(p, o, t):  # pragma: no cover - inlined into the kernel
    """One axis of a spline piece at t: the rows (t^3, t^2, t, 1), (3 t^2, 2 t, 1, 0),
    (6 t, 2, 0, 0) times its coefficients p[o], p[o + 2], p[o + 4], p[o + 6]."""
    t2 = t * t
    c3, c2, c1, c0 = p[o], p[o + 2], p[o + 4], p[o + 6]
    pi = t2 * t * c3 + t2 * c2 + t * c1 + 1.0 * c0
    dpi = 3.0 * t2 * c3 + 2.0 * t * c2 + 1.0 * c1 + 0.0 * c0
    ddpi = 6.0 * t * c3 + 2.0 * c2 + 0.0 * c1 + 0.0 * c0
    return pi, dpi, ddpi


@numba.njit(inline="always")
def _swing_foot(buf, R, r0, p, ints, nv):  # pragma: no cover - inlined into the kernel
    com, drift, Jc, v0 = ints[0], ints[1], ints[2], ints[3]
    a, b, foot, st = ints[4], ints[5], ints[6], ints[7]
    fJ, sJ = foot + 12, st + 12  # frame blocks: pos 3, rot 9, J 6 nv, drift 6
    fd, sd = foot + 12 + 6 * nv, st + 12 + 6 * nv
    dx, dz = buf[com + a] - buf[st + a], buf[com + b] - buf[st + b]
    vx = vz = 0.0
    for j in range(nv):
        vx += (buf[Jc + a * nv + j] - buf[sJ + a * nv + j]) * buf[v0 + j]
        vz += (buf[Jc + b * nv + j] - buf[sJ + b * nv + j]) * buf[v0 + j]
    bx, bz = buf[drift + a] - buf[sd + a], buf[drift + b] - buf[sd + b]
    r2 = dx * dx + dz * dz
    beta_dot = (dx * vz - dz * vx) / r2
    bias_beta = (dx * bz - dz * bx - 2.0 * beta_dot * (dx * vx + dz * vz)) / r2
    pi0, pi1, dpi0, dpi1, ddpi0, ddpi1 = _shape(p, math.atan2(dz, dx))
    ra, rb = R[r0], R[r0 + 1]
    for j in range(nv):
        jd0 = buf[Jc + a * nv + j] - buf[sJ + a * nv + j]
        jd1 = buf[Jc + b * nv + j] - buf[sJ + b * nv + j]
        j_beta = (dx * jd1 - dz * jd0) / r2
        ra[j] = buf[fJ + a * nv + j] - buf[Jc + a * nv + j] - dpi0 * j_beta
        rb[j] = buf[fJ + b * nv + j] - buf[Jc + b * nv + j] - dpi1 * j_beta
    bd2 = beta_dot * beta_dot
    ra[nv] = buf[foot + a] - buf[com + a] - pi0
    rb[nv] = buf[foot + b] - buf[com + b] - pi1
    ra[nv + 1] = buf[fd + a] - buf[drift + a] - dpi0 * bias_beta - ddpi0 * bd2
    rb[nv + 1] = buf[fd + b] - buf[drift + b] - dpi1 * bias_beta - ddpi1 * bd2
    for row in (ra, rb):
        row[nv + 2] = 0.0
        row[nv + 3] = 0.0
        row[nv + 4] = 0.0


# ------------------------------------------------------------- trunk, singularity


@numba.njit(inline="always")
def _trunk(buf, R, r0, p, n, ints, nv):  # pragma: no cover - inlined into the kernel
    o, a, b = ints[0], ints[1], ints[2]
    # the frame's x axis: column 0 of rot (3 x 3, C order)
    d = math.atan2(buf[o + 3 + 3 * b], buf[o + 3 + 3 * a]) - p[TRUNK_THETA]
    row = R[r0]
    row[nv] = (d + math.pi) % (2.0 * math.pi) - math.pi
    oj, od = o + 12 + 3 * nv, o + 15 + 6 * nv  # angular rows of J, of the drift
    for j in range(nv):
        row[j] = n[0] * buf[oj + j] + n[1] * buf[oj + nv + j] + n[2] * buf[oj + 2 * nv + j]
    row[nv + 1] = n[0] * buf[od] + n[1] * buf[od + 1] + n[2] * buf[od + 2]
    row[nv + 2] = p[TRUNK_ACC]
    row[nv + 3] = 0.0
    row[nv + 4] = p[TRUNK_RATE]


@numba.njit(inline="always")
def _singularity(buf, R, r0, p, ints, nv):  # pragma: no cover - inlined into the kernel
    F, K, H, v0, a, b = ints[0], ints[1], ints[2], ints[3], ints[4], ints[5]
    ax, az = buf[K + a] - buf[F + a], buf[K + b] - buf[F + b]
    bx, bz = buf[H + a] - buf[K + a], buf[H + b] - buf[K + b]
    c = ax * bz - az * bx
    side = p[SA_SIDE]
    sign = side if side != 0.0 else (1.0 if c >= 0.0 else -1.0)
    FJ, KJ, HJ = F + 12, K + 12, H + 12
    row = R[r0]
    vax = vaz = vbx = vbz = 0.0
    for j in range(nv):
        ja0 = buf[KJ + a * nv + j] - buf[FJ + a * nv + j]
        ja1 = buf[KJ + b * nv + j] - buf[FJ + b * nv + j]
        jb0 = buf[HJ + a * nv + j] - buf[KJ + a * nv + j]
        jb1 = buf[HJ + b * nv + j] - buf[KJ + b * nv + j]
        row[j] = sign * ((bz * ja0 + -bx * ja1) + (-az * jb0 + ax * jb1))
        vj = buf[v0 + j]
        vax += ja0 * vj
        vaz += ja1 * vj
        vbx += jb0 * vj
        vbz += jb1 * vj
    Fd, Kd, Hd = F + 12 + 6 * nv, K + 12 + 6 * nv, H + 12 + 6 * nv
    dax, daz = buf[Kd + a] - buf[Fd + a], buf[Kd + b] - buf[Fd + b]
    dbx, dbz = buf[Hd + a] - buf[Kd + a], buf[Hd + b] - buf[Kd + b]
    drift = (dax * bz - daz * bx) + 2.0 * (vax * vbz - vaz * vbx) + (ax * dbz - az * dbx)
    row[nv] = sign * c - p[SA_M0]
    row[nv + 1] = sign * drift
    row[nv + 2] = 0.0
    row[nv + 3] = 0.0
    row[nv + 4] = 0.0


@jit("void(float64[::1], float64[:, ::1], int64[:, ::1])")
def rows(buf, R, table):
    """Fill the rows of every task of `table` (module docstring)."""
    nv = R.shape[1] - 5
    for t in range(table.shape[0]):
        kind, r0 = table[t, 0], table[t, 1]
        ints = table[t, _HEAD:]
        if kind == SLIP_COM:
            _slip_com(buf, R, r0, f64(table[t, 3], SLIP_SIZE), ints, nv)
        elif kind == SWING_FOOT:
            _swing_foot(buf, R, r0, f64(table[t, 3], SWING_SIZE), ints, nv)
        elif kind == TRUNK:
            _trunk(buf, R, r0, f64(table[t, 3], 3), f64(table[t, 4], 3), ints, nv)
        elif kind == SINGULARITY:
            _singularity(buf, R, r0, f64(table[t, 3], 2), ints, nv)
