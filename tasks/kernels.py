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

Tracking params (`kernel_params` of `_TrackingTask`): (has target, has rate, has
acceleration, p_d (dim), v_d (dim), a_d (dim)).
"""

from __future__ import annotations

import math

from wbc.compiled import jit
from wbc.kernels.memory import f64
from wbc.tasks.kinds import ORIENTATION, POSTURE, TRACK_POINT

_HEAD = 5  # wbc.program.HEAD


@jit("void(float64[::1], float64[:, ::1], int64[:, ::1])")
def rows(buf, R, table):
    """Fill the rows of every task of `table` (module docstring)."""
    nv = R.shape[1] - 5
    for t in range(table.shape[0]):
        kind, r0, dim = table[t, 0], table[t, 1], table[t, 2]
        ints = table[t, _HEAD:]
        if kind == TRACK_POINT or kind == POSTURE or kind == ORIENTATION:
            p = f64(table[t, 3], 3 + 3 * dim)
            has_target, has_vel, has_acc = p[0] != 0.0, p[1] != 0.0, p[2] != 0.0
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
                acc = p[3 + 2 * dim + i] if has_acc else 0.0
                row[nv + 2] = acc
                row[nv + 3] = c[0] * acc + c[1 + i]
                row[nv + 4] = p[3 + dim + i] if has_vel else 0.0
        elif kind == POSTURE:
            for i in range(dim):
                row = R[r0 + i]
                for j in range(nv):
                    row[j] = 0.0
                row[ints[dim + i]] = 1.0
                row[nv] = buf[ints[i]] - p[3 + i] if has_target else 0.0
                row[nv + 1] = 0.0
                acc = p[3 + 2 * dim + i] if has_acc else 0.0
                row[nv + 2] = acc
                row[nv + 3] = acc
                row[nv + 4] = p[3 + dim + i] if has_vel else 0.0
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
            acc = p[5] if has_acc else 0.0
            row[nv + 2] = acc
            row[nv + 3] = acc
            row[nv + 4] = p[4] if has_vel else 0.0
