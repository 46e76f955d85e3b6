"""The `nullspace` tick in one kernel: eq. (22)-(26) and the eq. (27) distribution.

From the State buffer and the stacked rows R (`wbc.program`; the built-in tasks' rows
are filled first, from `groups`: `wbc.kernels.rows`), with the table of
`wbc.solvers.base.KernelTables`:

    f = f_ff - Kp_f e - Kd_f (J v - v_d)                        (task forces, eq. (22)-(23))
    tau = sum_l N_{<l}^T J_l^T f_l,
    N^T t = t - J_A^T (J_A Mc^-1 J_A^T + damping I)^-1 J_A Mc^-1 t    (eq. (26))

J_A: the rows of the projected levels above l; a level with projected = False adds
J^T f unprojected and does not enter J_A. Mc^-1 = M^-1 - M^-1 Jc^T (Jc M^-1 Jc^T)^-1
Jc M^-1 with contacts (`wbc.reduced`), else M^-1. With contacts, tau is then completed
by eq. (27) (`wbc.kernels.contacts.distribute`). Writes x = [qdd; tau; lambda], qdd
and lambda those tau produces (`motion`, the forward dynamics); returns 0, or
1 + the position of the level whose higher levels are singular, or -1 (M or
Jc M^-1 Jc^T not positive definite), -2 (Jc W Jc^T not positive definite), -3 (tau
is not finite: a target or state out of range overflowed).
"""

from __future__ import annotations

import numpy as np

from wbc.compiled import jit
from wbc.kernels.contacts import contact_rows, distribute
from wbc.kernels.linalg import cholesky, cholesky_solve
from wbc.kernels.memory import f64, i64_2d
from wbc.kernels.rows import builtin_rows


@jit("float64[:, ::1](float64[:, ::1], float64[:, ::1])")
def _jc_times(Jc, B):
    """Jc B (k, k) for B (nv, k): Jc M^-1 Jc^T when B = M^-1 Jc^T."""
    k, nv = Jc.shape
    S = np.empty((k, k))
    for a in range(k):
        for c in range(k):
            s = 0.0
            for j in range(nv):
                s += Jc[a, j] * B[j, c]
            S[a, c] = s
    return S


@jit("void(float64[::1], int64, float64[:, ::1], float64[::1], float64[:, ::1])")
def constrained_inverse_inertia(buf, nq, Jc, drift, out):
    """out = Mc^-1 (nv, nv) (module docstring); out[0, 0] = NaN when M or Jc M^-1 Jc^T
    is not positive definite."""
    k, nv = Jc.shape
    oM = nq + nv
    L = np.empty((nv, nv))
    for i in range(nv):
        for j in range(nv):
            L[i, j] = buf[oM + i * nv + j]
            out[i, j] = 1.0 if i == j else 0.0
    if not cholesky(L):
        out[0, 0] = np.nan
        return
    cholesky_solve(L, out)  # M^-1
    if not k:
        return
    B = np.empty((nv, k))  # M^-1 Jc^T
    for i in range(nv):
        for c in range(k):
            s = 0.0
            for j in range(nv):
                s += out[i, j] * Jc[c, j]
            B[i, c] = s
    S = _jc_times(Jc, B)
    if not cholesky(S):
        out[0, 0] = np.nan
        return
    X = B.T.copy()  # S^-1 Jc M^-1
    cholesky_solve(S, X)
    for i in range(nv):
        for j in range(nv):
            s = 0.0
            for c in range(k):
                s += B[i, c] * X[c, j]
            out[i, j] -= s


@jit("boolean(float64[:, ::1], int64[::1], float64[:, ::1], float64, float64[::1])")
def _project(R, rows, Mc, damping, t):
    """t <- N^T t for the rows `rows` of R (module docstring); False if singular."""
    nv = Mc.shape[0]
    h = rows.shape[0]
    MJ = np.empty((nv, h))  # Mc^-1 J_A^T
    for i in range(nv):
        for c in range(h):
            s = 0.0
            for j in range(nv):
                s += Mc[i, j] * R[rows[c], j]
            MJ[i, c] = s
    S = np.empty((h, h))
    y = np.empty((h, 1))
    for a in range(h):
        for c in range(h):
            s = 0.0
            for j in range(nv):
                s += R[rows[a], j] * MJ[j, c]
            S[a, c] = s + (damping if a == c else 0.0)
        s = 0.0
        for j in range(nv):
            s += MJ[j, a] * t[j]
        y[a, 0] = s
    if not cholesky(S):
        return False
    cholesky_solve(S, y)
    for j in range(nv):
        s = 0.0
        for a in range(h):
            s += R[rows[a], j] * y[a, 0]
        t[j] -= s
    return True


@jit("boolean(float64[::1], int64, float64[:, ::1], float64[::1], float64[::1])")
def motion(buf, nq, Jc, drift, x):
    """qdd and lambda of x = [qdd; tau; lambda] from its tau, by the forward dynamics
    M qdd + h = tau + Jc^T lambda, Jc qdd = -Jc_dot v (eq. (2), (7)):
    lambda = -(Jc M^-1 Jc^T)^-1 (Jc_dot v + Jc M^-1 (tau - h)), qdd = M^-1 (tau - h +
    Jc^T lambda). False when M or Jc M^-1 Jc^T is not positive definite."""
    k, nv = Jc.shape
    oM, oh = nq + nv, nq + nv + nv * nv
    L = np.empty((nv, nv))
    f = np.empty((nv, 1))
    for i in range(nv):
        for j in range(nv):
            L[i, j] = buf[oM + i * nv + j]
        f[i, 0] = x[nv + i] - buf[oh + i]
    if not cholesky(L):
        return False
    if k:
        B = Jc.T.copy()  # M^-1 Jc^T
        cholesky_solve(L, B)
        Mf = f.copy()
        cholesky_solve(L, Mf)
        S = _jc_times(Jc, B)
        r = np.empty((k, 1))
        for a in range(k):
            s = drift[a]
            for j in range(nv):
                s += Jc[a, j] * Mf[j, 0]
            r[a, 0] = -s
        if not cholesky(S):
            return False
        cholesky_solve(S, r)  # lambda
        for a in range(k):
            x[2 * nv + a] = r[a, 0]
            for i in range(nv):
                f[i, 0] += Jc[a, i] * r[a, 0]
    cholesky_solve(L, f)
    for i in range(nv):
        x[i] = f[i, 0]
    return True


@jit("int64(float64[::1], float64[:, ::1], int64[:, ::1], int64[::1], float64, float64[::1])")
def nullspace_tick(buf, R, groups, tab, damping, x):
    """x = [qdd; tau; lambda]: tau of eq. (26) + (27) (module docstring), qdd and
    lambda those it produces (`motion`)."""
    builtin_rows(buf, R, groups)
    nq, nv, k, nc, w_kind = tab[0], tab[1], tab[2], tab[3], tab[4]
    m = R.shape[0]
    fkp, fkd = f64(tab[10], m), f64(tab[11], m)
    levels = i64_2d(tab[13], tab[12], 3)
    v = buf[nq : nq + nv]
    f = np.empty(m)
    for i in range(m):
        jv = 0.0
        for j in range(nv):
            jv += R[i, j] * v[j]
        f[i] = R[i, nv + 3] - fkp[i] * R[i, nv] - fkd[i] * (jv - R[i, nv + 4])
    Jc = np.empty((k, nv))
    drift = np.empty(k)
    if k:
        contact_rows(buf, i64_2d(tab[7], nc, 5), Jc, drift)
    Mc = np.empty((nv, nv))
    constrained_inverse_inertia(buf, nq, Jc, drift, Mc)
    if not Mc[0, 0] == Mc[0, 0]:
        return -1
    higher = np.empty(m, dtype=np.int64)  # rows of the projected levels so far
    nh = 0
    tau = x[nv : 2 * nv]
    for i in range(nv):
        tau[i] = 0.0
    t = np.empty(nv)
    for lev in range(levels.shape[0]):
        r0, r1, projected = levels[lev, 0], levels[lev, 1], levels[lev, 2]
        if r1 == r0:
            continue
        for j in range(nv):
            s = 0.0
            for i in range(r0, r1):
                s += R[i, j] * f[i]
            t[j] = s
        if projected:
            if nh and not _project(R, higher[:nh], Mc, damping, t):
                return 1 + lev
            for i in range(r0, r1):
                higher[nh] = i
                nh += 1
        for j in range(nv):
            tau[j] += t[j]
    if k:
        W = f64(tab[8], nv if w_kind == 1 else nv * nv)
        r = tau.copy()
        lam = np.empty(k)
        if not distribute(Jc, r, w_kind, W, f64(tab[9], nv), tau, lam):
            return -2
    if not np.isfinite(np.dot(tau, tau)):
        return -3
    if not motion(buf, nq, Jc, drift, x):
        return -1
    return 0
