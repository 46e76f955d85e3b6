"""The bounds of `wbc.constraints.JointLimits` on qdd, per tick in one call.

Per side j of a limited coordinate (the n upper sides, then the n lower sides as upper
limits of -q; `JointLimits` builds the table), with q_j = s_j q[iq_j], v_j = s_j v[iv_j]
read from the State buffer (q at 0, v at nq) and dt the horizon [s]:

    up_j = min(position bound, (v_max - v_j) / dt, a_max[, viability bound])

with the position and viability bounds of del Prete (RA-L 2018), as TSID's
TaskJointPosVelAccBounds computes them (`position_bound`, `viability_bound`). Then
hi_i = up_i, lo_i = -up_{n+i}; where lo_i > hi_i (a state the limits cannot hold), TSID's
resolution: both the upper bound if it is the position one, else both the lower.

Table `tab` (int64): n, viable (any side with a finite q_max and a_max), addresses of
the sides' v index, q index (int64, 2n), sign, q_max, v_max, a_max (float64, 2n).
"""

from __future__ import annotations

import math

import numpy as np

from wbc.compiled import jit
from wbc.kernels.memory import f64, i64


@jit("float64(float64, float64, float64, float64)")
def position_bound(q, v, q_max, dt):
    """The largest qdd whose motion q + v t + qdd t^2 / 2 stays <= q_max on [0, dt]:
    2 (q_max - q - dt v) / dt^2, unless the joint stops within dt (v > 0 and that bound
    <= -v / dt): then min(-v^2 / (2 (q_max - q)), -v / dt) (-v / dt at or beyond q_max).
    +inf where q_max is."""
    gap = q_max - q
    stop = v * (-1.0 / dt)
    bound = (gap - dt * v) * (2.0 / (dt * dt))
    if v > 0.0 and bound <= stop:  # the joint stops within dt (rare: near a limit)
        peak = (-v * v) / (2.0 * gap) if gap > 0.0 else stop
        bound = min(peak, stop)
    return bound


@jit("float64(float64, float64, float64, float64, float64)")
def viability_bound(q, v, q_max, a_max, dt):
    """The largest qdd after which the joint can still stop before q_max braking at
    a_max: the larger root of dt^2 qdd^2 + (2 dt v + a_max dt^2) qdd + v^2 - 2 a_max
    (q_max - q - dt v) = 0, and never below -v / dt. +inf where q_max or a_max is."""
    if not (math.isfinite(q_max) and math.isfinite(a_max)):
        return np.inf
    gap = q_max - q - dt * v
    b = 2.0 * dt * v + a_max * (dt * dt)
    delta = b * b - (4.0 * dt * dt) * (v * v - 2.0 * a_max * gap)
    stop = v * (-1.0 / dt)
    root = (math.sqrt(max(delta, 0.0)) - b) / (2.0 * dt * dt)
    return max(root if delta >= 0.0 else stop, stop)


@jit("void(float64[::1], int64, int64[::1], float64, float64[::1], float64[::1])")
def joint_limit_bounds(buf, nq, tab, dt, lo, hi):
    """lo, hi (n,) of the module docstring at the State in `buf`."""
    n, viable = tab[0], tab[1]
    iv, iq = i64(tab[2], 2 * n), i64(tab[3], 2 * n)
    sign, q_max = f64(tab[4], 2 * n), f64(tab[5], 2 * n)
    v_max, a_max = f64(tab[6], 2 * n), f64(tab[7], 2 * n)
    up = np.empty(2 * n)
    pos = np.empty(2 * n)
    for j in range(2 * n):
        q = buf[iq[j]] * sign[j]
        v = buf[nq + iv[j]] * sign[j]
        pos[j] = position_bound(q, v, q_max[j], dt)
        u = min(min(pos[j], (v_max[j] - v) * (1.0 / dt)), a_max[j])
        if viable:
            u = min(u, viability_bound(q, v, q_max[j], a_max[j], dt))
        up[j] = u
    for i in range(n):
        h, m = up[i], -up[n + i]
        if m > h:  # TSID: the upper bound if it is the position one, else the lower
            if h == pos[i]:
                m = h
            else:
                h = m
        lo[i], hi[i] = m, h
