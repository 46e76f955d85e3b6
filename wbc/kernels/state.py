"""The State buffer: one kernel copies and completes what `pin.computeAllTerms` left in Data.

After ``computeAllTerms`` (M, nle, g, CoM, its Jacobian, the joints' placements,
world Jacobians, velocities and accelerations at qdd = 0), `gather` writes one float64
buffer per tick (its layout: `wbc.model.StateLayout`):

    q (nq) | v (nv) | M (nv x nv) | h (nv) | g (nv) | com, com_vel, com_drift (3 each)
    | J_com (3 x nv) | per tracked frame: pos (3), rot (3 x 3), J (6 x nv), drift (6)

matrices in C order. The frames' quantities are those of pinocchio's frame functions
(LOCAL_WORLD_ALIGNED), from the parent joint's: for a frame at t in its joint's
frame (R_i, p_i its placement; v_i, a_i = (lin, ang) local spatial velocity and
acceleration at qdd = 0):

    pos = p_i + R_i t,   rot = R_i R_t,
    J_lin[:, c] = J_w,lin[:, c] + J_w,ang[:, c] x pos,  J_ang = J_w,ang   (supporting c)
    drift = R_i (a_lin + a_ang x t + w x (v_lin + w x t)), R_i a_ang   (Jdot v, classical)

except for a frame rigidly attached to another point t_c of the body (a surface
contact's corner, t_c its sole's origin: `wbc.contacts`), whose linear drift is that
of t_c plus R_i (a_ang x (t - t_c)): its classical acceleration less the centripetal
term w x (w x (t - t_c)), so that the corners' drifts are those of one rigid motion
(t_c = t for every other frame, the classical acceleration).

and the CoM drift Jcom_dot v is the mass-weighted mean of the bodies' CoM classical
accelerations (the same formula at each body's lever). Tested against pinocchio's
getFrameJacobian, getFrameClassicalAcceleration and centerOfMass to 1e-12.

Table `tab` (int64 addresses, `wbc.kernels.memory`): data.M, data.nle, data.g,
data.com[0], data.vcom[0], data.Jcom, data.J (Fortran 6 x nv), data.oMi[0] (stride 12:
rotation column-major, translation), data.v[0], data.a[0] (stride 6: linear, angular),
then `spec` (int64: nq, nv, njoints, nframes, per frame its parent joint) and `const`
(float64: total mass; per joint mass and lever (4); per frame t (3), R_t (9, C order),
t_c (3), support mask (nv)).
"""

from __future__ import annotations

import numpy as np
from numba import types as nt

from wbc.compiled import jit
from wbc.kernels.memory import f64, i64

#: q and v as the caller passes them (writeable arrays match too)
_Q = nt.Array(nt.float64, 1, "C", readonly=True)


@jit("void(float64[::1], float64[::1], float64[::1], int64, float64[::1], float64[::1])")
def _classical(oMi, vel, acc, j, t, out):
    """World-aligned classical acceleration (qdd = 0) of the point t of joint j's body."""
    R = oMi[12 * j : 12 * j + 9]
    vl, w = vel[6 * j : 6 * j + 3], vel[6 * j + 3 : 6 * j + 6]
    al, aw = acc[6 * j : 6 * j + 3], acc[6 * j + 3 : 6 * j + 6]
    # v_t = v_lin + w x t; a = a_lin + aw x t + w x v_t (local)
    vt0 = vl[0] + w[1] * t[2] - w[2] * t[1]
    vt1 = vl[1] + w[2] * t[0] - w[0] * t[2]
    vt2 = vl[2] + w[0] * t[1] - w[1] * t[0]
    a0 = al[0] + aw[1] * t[2] - aw[2] * t[1] + w[1] * vt2 - w[2] * vt1
    a1 = al[1] + aw[2] * t[0] - aw[0] * t[2] + w[2] * vt0 - w[0] * vt2
    a2 = al[2] + aw[0] * t[1] - aw[1] * t[0] + w[0] * vt1 - w[1] * vt0
    for r in range(3):
        out[r] = R[r] * a0 + R[r + 3] * a1 + R[r + 6] * a2


@jit(nt.float64(nt.float64[::1], _Q, _Q, nt.int64[::1]))
def gather(buf, q, v, tab):
    """Fill the State buffer `buf` (module docstring); returns h . h (not finite when the
    dynamics are not)."""
    spec = i64(tab[10], 4)
    nq, nv, nj, nf = spec[0], spec[1], spec[2], spec[3]
    spec = i64(tab[10], 4 + nf)
    const = f64(tab[11], 1 + 4 * nj + nf * (15 + nv))
    M = f64(tab[0], nv * nv)
    nle, g = f64(tab[1], nv), f64(tab[2], nv)
    com, vcom, Jcom = f64(tab[3], 3), f64(tab[4], 3), f64(tab[5], 3 * nv)
    Jw = f64(tab[6], 6 * nv)
    oMi, vel, acc = f64(tab[7], 12 * nj), f64(tab[8], 6 * nj), f64(tab[9], 6 * nj)
    o = 0
    for i in range(nq):
        buf[o + i] = q[i]
    o += nq
    for i in range(nv):
        buf[o + i] = v[i]
    o += nv
    for r in range(nv):  # the upper triangle, mirrored (pinocchio fills at least it)
        for c in range(nv):
            buf[o + r * nv + c] = M[r + c * nv] if c >= r else M[c + r * nv]
    o += nv * nv
    hh = 0.0
    for i in range(nv):
        buf[o + i] = nle[i]
        buf[o + nv + i] = g[i]
        hh += nle[i] * nle[i]
    o += 2 * nv
    for k in range(3):
        buf[o + k] = com[k]
        buf[o + 3 + k] = vcom[k]
    drift = np.zeros(3)
    tmp = np.empty(3)
    for j in range(1, nj):
        mj = const[1 + 4 * j]
        if mj == 0.0:
            continue
        _classical(oMi, vel, acc, j, const[2 + 4 * j : 5 + 4 * j], tmp)
        for k in range(3):
            drift[k] += mj * tmp[k]
    for k in range(3):
        buf[o + 6 + k] = drift[k] / const[0]
    o += 9
    for r in range(3):
        for c in range(nv):
            buf[o + r * nv + c] = Jcom[r + 3 * c]
    o += 3 * nv
    base = 1 + 4 * nj
    pos = np.empty(3)
    for f in range(nf):
        j = spec[4 + f]
        cf = const[base + f * (15 + nv) : base + (f + 1) * (15 + nv)]
        t, Rt, tc, mask = cf[0:3], cf[3:12], cf[12:15], cf[15:]
        R = oMi[12 * j : 12 * j + 9]  # column-major
        p = oMi[12 * j + 9 : 12 * j + 12]
        for r in range(3):
            pos[r] = p[r] + R[r] * t[0] + R[r + 3] * t[1] + R[r + 6] * t[2]
            buf[o + r] = pos[r]
        for r in range(3):
            for c in range(3):
                buf[o + 3 + 3 * r + c] = (
                    R[r] * Rt[c] + R[r + 3] * Rt[3 + c] + R[r + 6] * Rt[6 + c]
                )
        oj = o + 12
        for c in range(nv):
            wc = Jw[6 * c : 6 * c + 6]
            if mask[c] == 0.0:
                for r in range(6):
                    buf[oj + r * nv + c] = 0.0
                continue
            buf[oj + c] = wc[0] + wc[4] * pos[2] - wc[5] * pos[1]
            buf[oj + nv + c] = wc[1] + wc[5] * pos[0] - wc[3] * pos[2]
            buf[oj + 2 * nv + c] = wc[2] + wc[3] * pos[1] - wc[4] * pos[0]
            for r in range(3):
                buf[oj + (3 + r) * nv + c] = wc[3 + r]
        od = oj + 6 * nv
        a = acc[6 * j + 3 : 6 * j + 6]
        if tc[0] == t[0] and tc[1] == t[1] and tc[2] == t[2]:
            _classical(oMi, vel, acc, j, t, tmp)
        else:  # a rigid point of t_c: t_c's drift + a_ang x (t - t_c), world-aligned
            _classical(oMi, vel, acc, j, tc, tmp)
            d0, d1, d2 = t[0] - tc[0], t[1] - tc[1], t[2] - tc[2]
            e0 = a[1] * d2 - a[2] * d1
            e1 = a[2] * d0 - a[0] * d2
            e2 = a[0] * d1 - a[1] * d0
            for r in range(3):
                tmp[r] += R[r] * e0 + R[r + 3] * e1 + R[r + 6] * e2
        for r in range(3):
            buf[od + r] = tmp[r]
        for r in range(3):
            buf[od + 3 + r] = R[r] * a[0] + R[r + 3] * a[1] + R[r + 6] * a[2]
        o = od + 6
    return hh
