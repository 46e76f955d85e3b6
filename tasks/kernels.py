"""The compiled rows of wbc.tasks' task types (one kernel, dispatching on the task kind).

`rows(buf, R, table)` fills, for each table row (`wbc.program`: kind, first row, dim,
address of the task's kernel_params, address of its constants, ints...), the task's
rows of R = [J | e | bias | a_ff | f_ff | v_d] from the State buffer `buf`
(`wbc.kernels.state`). Each kind computes what its Python `residual` and `feedforward`
compute (tests/test_task_kernels.py holds them equal on real states):

* TRACK_POINT (ComTask, FrameTask): ints = (pos, drift, J offsets, J row stride
  (nv: CoM; nv: frame), axes...); constants = (m_eff, f_grav per axis).
  e = p[axes] - p_d, J = J[axes], bias = drift[axes]; a_ff = a_d, f_ff = m_eff a_d +
  f_grav, v_d.
* POSTURE: ints = (q indices..., v indices...); e = q[idx] - p_d, J = selection, bias 0.
* ORIENTATION: ints = (frame offset,); constants = (K (2 x 9), row (6)):
  theta = atan2(K_0 vec(R), K_1 vec(R)), e = wrap(theta - p_d) to [-pi, pi),
  J = row J6, bias = row drift.
* POSE, ROTATION (`wbc.tasks.pose`): ints = (frame offset, v offset, local, rows of the
  6-D twist (0-2 linear, 3-5 angular)...); the target (R_d (9, C order), p_d) follows
  the tracking params. E = (R_d^T R, R_d^T (p - p_d)), e = log6(E) (POSE) or
  (0, log3(R_d^T R)) (ROTATION) (`wbc.kernels.lie`); local: e, J = diag(R^T, R^T) J6,
  bias = diag(R^T, R^T) drift - (w_l x v_l, 0) with (v_l, w_l) = J v; world:
  diag(R, R) e, J6, drift.

Tracking params (`kernel_params` of `_TrackingTask`): (has target, has rate, has
acceleration, p_d (dim), v_d (dim), a_d (dim)); each row's a_ff = a_d, f_ff = m_eff
a_d + f_grav, v_d (`_feedforward`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from wbc.compiled import jit
from wbc.kernels.lie import log3, log6
from wbc.kernels.memory import f64
from wbc.tasks.kinds import ORIENTATION, POSE, POSTURE, ROTATION, TRACK_POINT

_HEAD = 5  # wbc.program.HEAD


@numba.njit(inline="always")
def _feedforward(row, nv, p, dim, i, m_eff, f_grav):  # pragma: no cover - inlined
    """Row i's a_ff, f_ff, v_d from the tracking params p (module docstring)."""
    acc = p[3 + 2 * dim + i] if p[2] != 0.0 else 0.0
    row[nv + 2] = acc
    row[nv + 3] = m_eff * acc + f_grav
    row[nv + 4] = p[3 + dim + i] if p[1] != 0.0 else 0.0


@jit("void(float64[::1], float64[:, ::1], int64[:, ::1], int64)")
def _pose(buf, R, table, t):
    """The rows of the POSE or ROTATION task in table row t (module docstring)."""
    nv = R.shape[1] - 5
    kind, r0, dim = table[t, 0], table[t, 1], table[t, 2]
    o, vo, local = table[t, _HEAD], table[t, _HEAD + 1], table[t, _HEAD + 2] != 0
    p = f64(table[t, 3], 15 + 3 * dim)
    Rd, pd = p[3 + 3 * dim : 12 + 3 * dim], p[12 + 3 * dim : 15 + 3 * dim]
    Rm, oj, od = buf[o + 3 : o + 12], o + 12, o + 12 + 6 * nv
    e = np.zeros(6)
    if p[0] != 0.0:
        RE, pE = np.empty(9), np.empty(3)
        for r in range(3):
            pE[r] = 0.0
            for c in range(3):
                RE[3 * r + c] = Rd[r] * Rm[c] + Rd[3 + r] * Rm[3 + c] + Rd[6 + r] * Rm[6 + c]
                pE[r] += Rd[3 * c + r] * (buf[o + c] - pd[c])
        if kind == POSE:
            log6(RE, pE, e)
        else:
            log3(RE, e[3:6])
        if not local:  # the same vector in world-aligned axes: diag(R, R) e
            el = e.copy()
            for b in range(0, 6, 3):
                for r in range(3):
                    m = 3 * r
                    e[b + r] = Rm[m] * el[b] + Rm[m + 1] * el[b + 1] + Rm[m + 2] * el[b + 2]
    wv = np.zeros(3)  # local: w_l x v_l, the spatial drift's correction of linear rows
    if local:
        tw = np.zeros(6)  # the LWA twist J6 v, then local
        for k in range(6):
            s = 0.0
            for j in range(nv):
                s += buf[oj + k * nv + j] * buf[vo + j]
            tw[k] = s
        tl = np.empty(6)
        for b in range(0, 6, 3):
            for c in range(3):
                tl[b + c] = Rm[c] * tw[b] + Rm[3 + c] * tw[b + 1] + Rm[6 + c] * tw[b + 2]
        wv[0] = tl[4] * tl[2] - tl[5] * tl[1]
        wv[1] = tl[5] * tl[0] - tl[3] * tl[2]
        wv[2] = tl[3] * tl[1] - tl[4] * tl[0]
    for i in range(dim):
        a = table[t, _HEAD + 3 + i]
        row = R[r0 + i]
        if local:  # row a of diag(R^T, R^T) X = column a % 3 of R against block a // 3
            b, c = 3 * (a // 3), a % 3
            r_0, r_1, r_2 = Rm[c], Rm[3 + c], Rm[6 + c]
            for j in range(nv):
                row[j] = (
                    r_0 * buf[oj + b * nv + j]
                    + r_1 * buf[oj + (b + 1) * nv + j]
                    + r_2 * buf[oj + (b + 2) * nv + j]
                )
            bias = r_0 * buf[od + b] + r_1 * buf[od + b + 1] + r_2 * buf[od + b + 2]
            row[nv + 1] = bias - wv[c] if a < 3 else bias
        else:
            for j in range(nv):
                row[j] = buf[oj + a * nv + j]
            row[nv + 1] = buf[od + a]
        row[nv] = e[a]
        _feedforward(row, nv, p, dim, i, 1.0, 0.0)


@jit("void(float64[::1], float64[:, ::1], int64[:, ::1])")
def rows(buf, R, table):
    """Fill the rows of every task of `table` (module docstring)."""
    nv = R.shape[1] - 5
    for t in range(table.shape[0]):
        kind, r0, dim = table[t, 0], table[t, 1], table[t, 2]
        ints = table[t, _HEAD:]
        if kind == POSE or kind == ROTATION:
            _pose(buf, R, table, t)
            continue
        p = f64(table[t, 3], 3 + 3 * dim)
        has_target = p[0] != 0.0
        if kind == TRACK_POINT:
            c = f64(table[t, 4], 1 + dim)
            pos, drift, J, stride = ints[0], ints[1], ints[2], ints[3]
            for i in range(dim):
                a = ints[4 + i]
                row = R[r0 + i]
                for j in range(nv):
                    row[j] = buf[J + a * stride + j]
                row[nv] = buf[pos + a] - p[3 + i] if has_target else 0.0
                row[nv + 1] = buf[drift + a]
                _feedforward(row, nv, p, dim, i, c[0], c[1 + i])
        elif kind == POSTURE:
            for i in range(dim):
                row = R[r0 + i]
                for j in range(nv):
                    row[j] = 0.0
                row[ints[dim + i]] = 1.0
                row[nv] = buf[ints[i]] - p[3 + i] if has_target else 0.0
                row[nv + 1] = 0.0
                _feedforward(row, nv, p, dim, i, 1.0, 0.0)
        elif kind == ORIENTATION:
            c = f64(table[t, 4], 24)
            o = ints[0]
            w = 0.0
            u = 0.0
            for k in range(9):
                w += c[k] * buf[o + 3 + k]
                u += c[9 + k] * buf[o + 3 + k]
            row = R[r0]
            if has_target:
                d = math.atan2(w, u) - p[3]
                row[nv] = (d + math.pi) % (2.0 * math.pi) - math.pi
            else:
                row[nv] = 0.0
            oj, od = o + 12, o + 12 + 6 * nv
            for j in range(nv):
                s = 0.0
                for k in range(6):
                    s += c[18 + k] * buf[oj + k * nv + j]
                row[j] = s
            s = 0.0
            for k in range(6):
                s += c[18 + k] * buf[od + k]
            row[nv + 1] = s
            _feedforward(row, nv, p, 1, 0, 1.0, 0.0)
