"""A tick's shared part of the QP kernels (`wbc.kernels.qp`), computed once whatever the
number of levels: the contact rows, T and t0 (tau = T y + t0), the distribution and
contact-force terms, the constraint rows over x and over y, and the elimination of
the equalities (y = y0 + Z w)."""

from __future__ import annotations

import math

import numpy as np

from wbc.compiled import jit
from wbc.kernels.dense import fast, householder, row_norm_max, selection
from wbc.kernels.memory import f64 as _v
from wbc.kernels.memory import f64_2d as _m
from wbc.kernels.memory import i64 as _iv
from wbc.kernels.qp_cost import _distribution
from wbc.kernels.qp_table import (
    _BUF,
    _I,
    _R1,
    _R2,
    _TAB,
    A_A0L,
    A_BMG,
    A_BSEL,
    A_C0,
    A_CG,
    A_CX,
    A_CY,
    A_DROW,
    A_DRS,
    A_GD,
    A_GL,
    A_HD,
    A_HI0,
    A_HL,
    A_JCS,
    A_JROW,
    A_K,
    A_LG,
    A_LO0,
    A_LREF,
    A_LX,
    A_LY,
    A_PAR,
    A_S1,
    A_S2,
    A_SP,
    A_T,
    A_T0,
    A_U,
    A_UG,
    A_UX,
    A_UY,
    A_WL,
    A_Y0,
    A_Z,
    FORCE_ALL,
    FORCE_NONE,
    INCONSISTENT,
    OK,
    P_FEAS,
    P_MASS,
    P_RANK,
    P_RHO,
    PARAM_SIZE,
    T_BD,
    T_DIST,
    T_FREG,
    T_FULL,
    T_K,
    T_MB,
    T_MF,
    T_MG,
    T_MR,
    T_NA,
    T_NEQ,
    T_NV,
    T_NX,
    T_NY,
    T_NZ,
    T_OCD,
    T_OH,
    T_OJCOM,
    T_OM,
    T_ZID,
)


@fast
def _force_cost(tab, Jc, k, nv, na, par):  # pragma: no cover - compiled into the kernels
    """The contact-force term 1/2 (lambda - lambda_ref)^T Hl (lambda - lambda_ref) as
    Hl (k, k) and gl = -Hl lambda_ref, with Hl = P W P, W = diag(w) (`wbc.solvers.wqp`):
    P = I (FORCE_ALL), or (FORCE_INTERNAL) the orthogonal projector onto null(U^T Jc^T),
    the contact forces that exert no generalized force on the unactuated coordinates
    (U spans the complement of range(S)): their split is all the term decides, so it
    never changes the accelerations the tasks can reach. null(U^T Jc^T) = the last
    k - r columns N of Q in the Householder QR of Jc U (k, nv - na), r its rank to
    `rank_tol`; P W P = N (N^T W N) N^T."""
    Hl = _m(tab[A_HL], k, k)
    gl = _v(tab[A_GL], k)
    w = _v(tab[A_WL], k)
    ref = _v(tab[A_LREF], k)
    if tab[T_FREG] == FORCE_ALL:
        for i in range(k):
            for j in range(k):
                Hl[i, j] = 0.0
            Hl[i, i] = w[i]
            gl[i] = -w[i] * ref[i]
        return
    m = nv - na
    U = _m(tab[A_U], nv, m)
    Xt = np.empty((m, k))  # X = Jc U (k, m) by its columns
    sel = np.empty(m, dtype=np.int64)
    if selection(U, m, nv, True, sel):
        for c in range(m):
            for i in range(k):
                Xt[c, i] = Jc[i, sel[c]]
    else:
        for c in range(m):
            for i in range(k):
                s = 0.0
                for p in range(nv):
                    s += Jc[i, p] * U[p, c]
                Xt[c, i] = s
    big = 0.0
    for c in range(m):  # the largest row norm of U^T Jc^T
        s = 0.0
        for i in range(k):
            s += Xt[c, i] * Xt[c, i]
        big = max(big, s)
    tol = par[P_RANK] * math.sqrt(big)
    Vt = np.empty((max(m, 1), k))
    Qt = np.empty((k, k))
    perm = np.empty(max(m, 1), dtype=np.int64)
    beta = np.empty(max(m, 1))
    r = householder(Xt, k, m, tol, Vt, Qt, perm, beta)
    n0 = k - r
    # N = Q[:, r:] = Qt[r:]^T; Y = N^T W N (n0, n0), Hl = N Y N^T
    Y = np.empty((n0, n0))
    for a in range(n0):
        for b in range(a, n0):
            s = 0.0
            for i in range(k):
                s += Qt[r + a, i] * w[i] * Qt[r + b, i]
            Y[a, b] = s
            Y[b, a] = s
    NY = np.empty((k, n0))
    for i in range(k):
        for b in range(n0):
            s = 0.0
            for a in range(n0):
                s += Qt[r + a, i] * Y[a, b]
            NY[i, b] = s
    for i in range(k):
        for j in range(i, k):
            s = 0.0
            for b in range(n0):
                s += NY[i, b] * Qt[r + b, j]
            Hl[i, j] = s
            Hl[j, i] = s
    for i in range(k):
        s = 0.0
        for j in range(k):
            s += Hl[i, j] * ref[j]
        gl[i] = -s


@fast
def _eliminate(tab, par, E, e, neq, ny, Z, y0):  # pragma: no cover - compiled in
    """y0 (minimum norm) and Z (orthonormal null-space basis) of E y = e."""
    tol = par[P_RANK] * row_norm_max(E, neq, ny)
    Xt = E.copy()  # X = E^T by its columns
    Vt = np.empty((neq, ny))
    Qt = np.empty((ny, ny))
    perm = np.empty(neq, dtype=np.int64)
    beta = np.empty(neq)
    r = householder(Xt, ny, neq, tol, Vt, Qt, perm, beta)
    # R^T z1 = (P^T e)[:r], z2 = 0, y0 = Q[:, :r] z1
    z = np.empty(r)
    for i in range(r):
        s = e[perm[i]]
        for p in range(i):
            s -= Xt[i, p] * z[p]
        z[i] = s / Xt[i, i]
    for i in range(ny):
        y0[i] = 0.0
    for p in range(r):
        zp = z[p]
        for i in range(ny):
            y0[i] += Qt[p, i] * zp
    for j in range(ny - r):
        for i in range(ny):
            Z[i, j] = Qt[r + j, i]
    tab[T_NZ] = ny - r
    # the dropped (dependent) equalities must hold at y0
    scale = 1.0
    for i in range(neq):
        scale = max(scale, abs(e[i]))
    for i in range(neq):
        s = -e[i]
        for j in range(ny):
            s += E[i, j] * y0[j]
        if abs(s) > par[P_FEAS] * scale * 1e3:
            return INCONSISTENT
    return OK


@fast
def _tick_reduced(tab, buf):  # pragma: no cover - compiled into the kernels
    """The reduced form's part of a tick (after `_tick`): the rows Cy, ly, uy over y and
    the elimination of the dynamics' and contacts' equalities (y0, Z)."""
    nv, na, k, ny, nx = tab[T_NV], tab[T_NA], tab[T_K], tab[T_NY], tab[T_NX]
    base = buf.ctypes.data
    M = _m(base + 8 * tab[T_OM], nv, nv)
    h = _v(base + 8 * tab[T_OH], nv)
    Jc = _m(tab[A_JCS], k, nv)
    drift = _v(tab[A_DRS], k)
    mr = tab[T_MR]
    par = _v(tab[A_PAR], PARAM_SIZE)
    full = tab[T_FULL] != 0
    T = _m(tab[A_T], na, ny)
    t0 = _v(tab[A_T0], na)
    Cx = _m(tab[A_CX], mr, nx)
    lx = _v(tab[A_LX], mr)
    ux = _v(tab[A_UX], mr)
    # Cy = Cx P with x = P y + p0: [I 0; T; 0 I], p0 = [0; t0; 0]
    Cy = _m(tab[A_CY], mr, ny)
    ly = _v(tab[A_LY], mr)
    uy = _v(tab[A_UY], mr)
    for i in range(mr):
        for j in range(nv):
            Cy[i, j] = Cx[i, j]
        for j in range(k):
            Cy[i, nv + j] = Cx[i, nv + na + j]
        shift = 0.0
        for t in range(na):
            c = Cx[i, nv + t]
            if c != 0.0:
                ci, tt = Cy[i], T[t]  # row views, as in form_q
                for j in range(ny):
                    ci[j] += c * tt[j]
                shift += c * t0[t]
        ly[i] = lx[i] - shift
        uy[i] = ux[i] - shift
    # the equalities E y = e: contacts (7), then the rows of the dynamics outside range(S)
    neq = tab[T_NEQ]
    Z = _m(tab[A_Z], ny, ny)
    y0 = _v(tab[A_Y0], ny)
    if neq == 0:
        for i in range(ny):
            for j in range(ny):
                Z[i, j] = 1.0 if i == j else 0.0
            y0[i] = 0.0
        tab[T_NZ] = ny
        tab[T_ZID] = 1
        return OK
    tab[T_ZID] = 0
    E = np.zeros((neq, ny))
    e = np.empty(neq)
    for i in range(k):
        for j in range(nv):
            E[i, j] = Jc[i, j]
        e[i] = -drift[i]
    if not full:
        U = _m(tab[A_U], nv, nv - na)
        eh = np.empty(nv - na)
        _dynamics_rows(U, True, M, h, Jc, nv - na, nv, k, E[k:], eh)
        for c in range(nv - na):
            e[k + c] = -eh[c]
    return _eliminate(tab, par, E, e, neq, ny, Z, y0)


@fast
def _dynamics_rows(A, trans, M, h, Jc, n, nv, k, out, oh):  # pragma: no cover - compiled in
    """out = A [M, -Jc^T] (n, nv + k) and oh = A h, for A = S^+ (n x nv) or, `trans`,
    A = U^T (U: nv x n): the rows of the dynamics that give tau = T y + t0 (S^+) and
    those outside range(S) (U^T). Copies of rows when A is a selection (`selection`)."""
    sel = np.empty(n, dtype=np.int64)
    if selection(A, n, nv, trans, sel):
        for i in range(n):
            a = sel[i]
            for j in range(nv):
                out[i, j] = M[a, j]
            for j in range(k):
                out[i, nv + j] = -Jc[j, a]
            oh[i] = h[a]
        return
    for i in range(n):
        for j in range(nv):
            s = 0.0
            for p in range(nv):
                s += (A[p, i] if trans else A[i, p]) * M[p, j]
            out[i, j] = s
        for j in range(k):
            s = 0.0
            for p in range(nv):
                s += (A[p, i] if trans else A[i, p]) * Jc[j, p]
            out[i, nv + j] = -s
        s = 0.0
        for p in range(nv):
            s += (A[p, i] if trans else A[i, p]) * h[p]
        oh[i] = s


@fast
def _tick(tab, buf, W, Wt, wkind):  # pragma: no cover - compiled into the kernels
    """What every level of a tick shares, full form: the contact rows Jc, Jc_dot v (to
    their table buffers), T and t0, the distribution term (from the whole stack's torque
    tasks W, W tau_d) and the constraint rows Cx, lx, ux (the base contact's mapped
    through its force map). The State's numbers are read from `buf`. Returns a status
    (module docstring)."""
    nv, na, k, ny, nx = tab[T_NV], tab[T_NA], tab[T_K], tab[T_NY], tab[T_NX]
    base = buf.ctypes.data
    M = _m(base + 8 * tab[T_OM], nv, nv)
    h = _v(base + 8 * tab[T_OH], nv)
    Jcom = _m(base + 8 * tab[T_OJCOM], 3, nv)
    comdrift = _v(base + 8 * tab[T_OCD], 3)
    Jc = _m(tab[A_JCS], k, nv)
    drift = _v(tab[A_DRS], k)
    jrow = _iv(tab[A_JROW], k)
    drow = _iv(tab[A_DROW], k)
    for i in range(k):
        o = jrow[i]
        for j in range(nv):
            Jc[i, j] = buf[o + j]
        drift[i] = buf[drow[i]]
    mr, mf, mb, bd, mg = tab[T_MR], tab[T_MF], tab[T_MB], tab[T_BD], tab[T_MG]
    par = _v(tab[A_PAR], PARAM_SIZE)
    full = tab[T_FULL] != 0
    # T = S^+ [M, -Jc^T] (na, ny), t0 = S^+ h
    T = _m(tab[A_T], na, ny)
    t0 = _v(tab[A_T0], na)
    if full:
        for i in range(nv):
            for j in range(nv):
                T[i, j] = M[i, j]
            for j in range(k):
                T[i, nv + j] = -Jc[j, i]
            t0[i] = h[i]
    else:
        _dynamics_rows(_m(tab[A_SP], na, nv), False, M, h, Jc, na, nv, k, T, t0)
    # the distribution term
    if tab[T_DIST] != 0 and k > 0:
        G = _m(tab[A_S1], k, k)
        X = _m(tab[A_S2], k, na)
        status = _distribution(
            Jc, k, na, W, Wt, wkind, par[P_RHO], _m(tab[A_HD], na, na), _v(tab[A_GD], na), G, X
        )
        if status != OK:
            return status
    # the contact-force term (its Hl, gl in their table buffers)
    if tab[T_FREG] != FORCE_NONE and k > 0:
        _force_cost(tab, Jc, k, nv, na, par)
    # the full form's rows: the fixed ones, the base contact's, the generic ones
    Cx = _m(tab[A_CX], mr, nx)
    lx = _v(tab[A_LX], mr)
    ux = _v(tab[A_UX], mr)
    m0 = mf + mb
    if m0 > 0:
        C0 = _m(tab[A_C0], m0, nx)
        lo0 = _v(tab[A_LO0], m0)
        hi0 = _v(tab[A_HI0], m0)
        for i in range(m0):
            for j in range(nx):
                Cx[i, j] = C0[i, j]
            lx[i] = lo0[i]
            ux[i] = hi0[i]
    if mb > 0:
        # F = A_F x + b_F: A_F = [m J_com[sel], 0, A0 (on lambda)], b_F = m Jcom_dot v - m g
        K = _m(tab[A_K], mb, bd)
        sel = _iv(tab[A_BSEL], bd)
        mg_ = _v(tab[A_BMG], bd)
        A0 = _m(tab[A_A0L], bd, k)
        mass = par[P_MASS]
        for i in range(mb):
            row = mf + i
            kb = 0.0
            for d in range(bd):
                c = K[i, d]
                if c == 0.0:
                    continue
                a = sel[d]
                for j in range(nv):
                    Cx[row, j] += c * mass * Jcom[a, j]
                for j in range(k):
                    Cx[row, nv + na + j] += c * A0[d, j]
                kb += c * (mass * comdrift[a] - mg_[d])
            lx[row] -= kb
            ux[row] -= kb
    if mg > 0:
        Cg = _m(tab[A_CG], mg, nx)
        lg = _v(tab[A_LG], mg)
        ug = _v(tab[A_UG], mg)
        for i in range(mg):
            row = m0 + i
            for j in range(nx):
                Cx[row, j] = Cg[i, j]
            lx[row] = lg[i]
            ux[row] = ug[i]
    return OK


@jit(_I(_TAB, _BUF, _R2, _R1, _I))
def tick(tab, buf, W, Wt, wkind):
    """What the levels of a tick share in the full form (the generic constraints' rows,
    if any, in their buffers of the table): the distribution term (from the whole
    stack's torque tasks W dense, W tau_d; wkind 0 for none) and the constraint rows
    Cx, lx, ux (`_tick`). Returns a status (module docstring)."""
    return _tick(tab, buf, W, Wt, wkind)
