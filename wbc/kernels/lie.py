"""The log maps of SO(3) and SE(3), as pinocchio computes them (`pin.log3`, `pin.log6`).

A rotation R = exp([w]x) has the rotation vector w = theta * axis (theta in [0, pi]):

    theta = acos((tr R - 1) / 2),   w = theta / sin(theta) * vee(R - R^T) / 2,

with the series 1 + |a|^2 / 6 + 3 |a|^4 / 40 for theta / sin(theta) below
eps^(1/3) (a = vee(R - R^T) / 2), and, when cos(theta) < -1 + eps^(1/3) (theta near pi,
where sin(theta) vanishes), the axis from the largest diagonal entry of R (pinocchio's
`compute_theta_axis`). R is first re-orthonormalized (its first two columns). A motion
M = (R, p) has log6(M) = (V(w)^-1 p, w) with

    V^-1 p = alpha p - w x p / 2 + beta (w . p) w,
    alpha = theta sin(theta) / (2 (1 - cos(theta))),
    beta = 1 / theta^2 - sin(theta) / (2 theta (1 - cos(theta))),

and the series alpha = 1 - t2 / 12 - t2^2 / 720, beta = 1 / 12 + t2 / 720 (t2 = |a|^2)
when tr R >= 3 - eps^(1/3). These are pinocchio 4's formulas and branch points
(`pinocchio/src/spatial/log.hxx`), step for step, so the results agree to rounding
(tests/test_pose_task.py: 1e-12 at theta = 0, 1e-8, 1e-4, 1, pi - 1e-6).

Matrices are float64 (9,) in C order (R[3 r + c]); vectors float64 (3,).
"""

from __future__ import annotations

import math

import numpy as np

from wbc.compiled import jit

_EPS = float(np.finfo(np.float64).eps)
#: pinocchio's TaylorSeriesExpansion precision<2>: eps^(1/3)
_PREC = _EPS ** (1.0 / 3.0)


@jit("float64(float64[::1], float64[::1])")
def log3(R, w):
    """w = log3(R) (rotation vector, 3) into `w`; returns theta = |w| [rad] in [0, pi]."""
    # renormalize: c0, c1 unit columns, c2 = c0 x c1, c0 = c1 x c2 (pinocchio's order)
    n0 = math.sqrt(R[0] * R[0] + R[3] * R[3] + R[6] * R[6])
    n1 = math.sqrt(R[1] * R[1] + R[4] * R[4] + R[7] * R[7])
    a0, a1, a2 = R[0] / n0, R[3] / n0, R[6] / n0
    b0, b1, b2 = R[1] / n1, R[4] / n1, R[7] / n1
    c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    a0, a1, a2 = b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0
    N = np.empty(9)  # the renormalized R, C order
    N[0], N[3], N[6] = a0, a1, a2
    N[1], N[4], N[7] = b0, b1, b2
    N[2], N[5], N[8] = c0, c1, c2
    tr = N[0] + N[4] + N[8]
    cos_value = (tr - 1.0) / 2.0
    if cos_value < -1.0 + _PREC:  # theta near pi: the axis from the largest diagonal
        v0, v1, v2 = 2.0 * N[0] - tr + 1.0, 2.0 * N[4] - tr + 1.0, 2.0 * N[8] - tr + 1.0
        if v0 >= v1:
            i0, val = (0, v0) if v0 >= v2 else (2, v2)
        else:
            i0, val = (1, v1) if v1 >= v2 else (2, v2)
        i1, i2 = (i0 + 1) % 3, (i0 + 2) % 3
        sign = 1.0 if N[3 * i2 + i1] >= N[3 * i1 + i2] else -1.0
        s = math.sqrt(val + _EPS + _EPS * _EPS) * sign
        ax = np.empty(3)
        ax[i0] = s / 2.0
        ax[i1] = 1.0 / (2.0 * s) * (N[3 * i1 + i0] + N[3 * i0 + i1])
        ax[i2] = 1.0 / (2.0 * s) * (N[3 * i2 + i0] + N[3 * i0 + i2])
        c = 1.0 / (2.0 * s) * (N[3 * i2 + i1] - N[3 * i1 + i2])
        norm = math.sqrt(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2])
        theta = 2.0 * math.atan2(norm, c)
        for k in range(3):
            w[k] = theta * (ax[k] / norm)
        return theta
    expansion = math.sqrt(2.0 * (1.0 - cos_value) + _EPS * _EPS)
    if tr <= 3.0 - _PREC:
        theta = math.acos(cos_value) if tr >= -1.0 + _PREC else math.pi - expansion
    else:
        theta = expansion
    u0 = 0.5 * (N[7] - N[5])
    u1 = 0.5 * (N[2] - N[6])
    u2 = 0.5 * (N[3] - N[1])
    if theta >= _PREC:
        t = theta / math.sin(theta)
    else:
        u2n = u0 * u0 + u1 * u1 + u2 * u2
        t = 1.0 + u2n / 6.0 + u2n * u2n * 3.0 / 40.0
    w[0], w[1], w[2] = t * u0, t * u1, t * u2
    return theta


@jit("void(float64[::1], float64[::1], float64[::1])")
def log6(R, p, out):
    """log6 of the motion (R, p) into `out` (6: linear, angular), as pin.log6."""
    w = out[3:6]
    theta = log3(R, w)
    u0, u1, u2 = 0.5 * (R[7] - R[5]), 0.5 * (R[2] - R[6]), 0.5 * (R[3] - R[1])
    t2 = u0 * u0 + u1 * u1 + u2 * u2
    if R[0] + R[4] + R[8] >= 3.0 - _PREC:
        alpha = 1.0 - t2 / 12.0 - t2 * t2 / 720.0
        beta = 1.0 / 12.0 + t2 / 720.0
    else:
        st, ct = math.sin(theta), math.cos(theta)
        alpha = theta * st / (2.0 * (1.0 - ct))
        beta = 1.0 / (theta * theta) - st / (2.0 * theta * (1.0 - ct))
    wp = beta * (w[0] * p[0] + w[1] * p[1] + w[2] * p[2])
    out[0] = alpha * p[0] - 0.5 * (w[1] * p[2] - w[2] * p[1]) + wp * w[0]
    out[1] = alpha * p[1] - 0.5 * (w[2] * p[0] - w[0] * p[2]) + wp * w[1]
    out[2] = alpha * p[2] - 0.5 * (w[0] * p[1] - w[1] * p[0]) + wp * w[2]
