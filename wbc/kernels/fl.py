"""The `fl` tick in one kernel: task references, eq. (20) and the eq. (27) distribution.

From the State buffer and the stacked rows R (`wbc.program`; the built-in tasks' rows
are filled first, from `groups`: `wbc.kernels.rows`):

    [J; Jc] qdd = [a_ff - Kp e - Kd (J v - v_d) - bias; -Jc_dot v],   r = M qdd + h,

then tau = r without contacts, else the eq. (27) torque (`wbc.kernels.contacts`).
Table `tab` (int64): nq, nv, k, number of contacts, W kind (0: identity, 1: diagonal,
2: full), addresses of Kp, Kd (m,), the contacts' table, W and tau_d. Writes
x = [qdd; tau; lambda]; returns 0, 1 (the stack is singular by the relative pivot
test), 2 (Jc W Jc^T is not positive definite) or 3 (tau is not finite: a target or
state out of range overflowed).
"""

from __future__ import annotations

import numpy as np

from wbc.compiled import jit
from wbc.kernels.contacts import contact_rows, distribute
from wbc.kernels.linalg import lu_solve
from wbc.kernels.memory import f64, i64_2d
from wbc.kernels.rows import builtin_rows

OK, SINGULAR, SINGULAR_CONTACTS, NOT_FINITE = 0, 1, 2, 3


@jit("int64(float64[::1], float64[:, ::1], int64[:, ::1], int64[::1], float64, float64[::1])")
def fl_tick(buf, R, groups, tab, rcond, x):
    """x = [qdd; tau; lambda] of eq. (20) + (27) (module docstring)."""
    builtin_rows(buf, R, groups)
    nq, nv, k, nc, w_kind = tab[0], tab[1], tab[2], tab[3], tab[4]
    m = R.shape[0]
    kp, kd = f64(tab[5], m), f64(tab[6], m)
    A = np.empty((nv, nv))
    b = np.empty(nv)
    v = buf[nq : nq + nv]
    for i in range(m):
        jv = 0.0
        for j in range(nv):
            A[i, j] = R[i, j]
            jv += R[i, j] * v[j]
        acc = R[i, nv + 2] - kp[i] * R[i, nv] - kd[i] * (jv - R[i, nv + 4])
        b[i] = acc - R[i, nv + 1]
    Jc = np.empty((k, nv))
    drift = np.empty(k)
    if k:
        contact_rows(buf, i64_2d(tab[7], nc, 5), Jc, drift)
        for i in range(k):
            A[m + i] = Jc[i]
            b[m + i] = -drift[i]
    if not lu_solve(A, b, rcond):
        return SINGULAR
    oM, oh = nq + nv, nq + nv + nv * nv
    r = np.empty(nv)
    for i in range(nv):
        s = buf[oh + i]
        for j in range(nv):
            s += buf[oM + i * nv + j] * b[j]
        r[i] = s
        x[i] = b[i]
    tau, lam = x[nv : 2 * nv], x[2 * nv :]
    if not k:
        tau[:] = r
    else:
        W = f64(tab[8], nv if w_kind == 1 else nv * nv)
        tau_d = f64(tab[9], nv)
        if not distribute(Jc, r, w_kind, W, tau_d, tau, lam):
            return SINGULAR_CONTACTS
    return OK if np.isfinite(np.dot(tau, tau)) else NOT_FINITE
