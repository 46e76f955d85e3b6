"""The QP's cost terms as kernels (`wbc.solvers.wqp`'s module docstring): the
acceleration tasks' J^T W J, the torque tasks', the distribution term of eq. (27);
and the full form's cost and dynamics rows over x = [qdd; tau; lambda], which the
ProxQP and qpsolvers backends (and the reduced form's fallback) solve."""

from __future__ import annotations

import numpy as np
from numba import types

from wbc.compiled import jit
from wbc.kernels.dense import cholesky, fast
from wbc.kernels.qp_table import (
    _B,
    _F,
    _I,
    _R1,
    _R2,
    _W1,
    _W2,
    OK,
    SINGULAR_CONTACTS,
)


@fast
def _distribution(Jc, k, na, W, Wt, wkind, rho, Hd, gd, G, X):  # pragma: no cover
    """Hd, gd of rho ||Pi_W (tau - tau_d)||_W^2 (wbc.solvers.wqp); W dense (na, na),
    wkind 0 without torque tasks (W = I, tau_d = 0). Returns 0, or 2 if Jc Jc^T is
    singular. G (k, k) and X (k, na) are scratch."""
    for attempt in range(2):
        use_w = wkind != 0 and attempt == 0
        # JW = Jc W (k, na) in X
        if use_w:
            tr = 0.0
            for i in range(na):
                tr += W[i, i]
            scale = rho * na / tr
            for i in range(k):
                for j in range(na):
                    s = 0.0
                    for p in range(na):
                        s += Jc[i, p] * W[p, j]
                    X[i, j] = s
        else:
            scale = rho
            for i in range(k):
                for j in range(na):
                    X[i, j] = Jc[i, j]
        # G = JW Jc^T
        for i in range(k):
            for j in range(k):
                s = 0.0
                for p in range(na):
                    s += X[i, p] * Jc[j, p]
                G[i, j] = s
        if not cholesky(G, k, 0.0):
            if use_w:
                continue  # Jc W Jc^T singular: W = I, tau_d = 0
            return SINGULAR_CONTACTS
        # Hd = scale JW^T G^-1 JW: with Y = L^-1 JW, Hd = scale Y^T Y
        for j in range(na):  # columns of JW: L y = JW[:, j], in place in X
            for i in range(k):
                s = X[i, j]
                for p in range(i):
                    s -= G[i, p] * X[p, j]
                X[i, j] = s / G[i, i]
        for i in range(na):
            for j in range(i, na):
                s = 0.0
                for p in range(k):
                    s += X[p, i] * X[p, j]
                Hd[i, j] = scale * s
                Hd[j, i] = scale * s
        if use_w:
            # gd = -scale (G^-1 JW)^T Jc Wt = -scale Y^T L^-1 (Jc Wt), Y = L^-1 JW in X
            u = np.empty(k)
            for i in range(k):
                s = 0.0
                for p in range(na):
                    s += Jc[i, p] * Wt[p]
                for p in range(i):
                    s -= G[i, p] * u[p]
                u[i] = s / G[i, i]
            for j in range(na):
                s = 0.0
                for p in range(k):
                    s += X[p, j] * u[p]
                gd[j] = -scale * s
        else:
            for j in range(na):
                gd[j] = 0.0
        return OK
    return SINGULAR_CONTACTS  # not reached


@fast
def _acc_cost(J, bias, accref, w, wscalar, r0, r1, nv, epsq, H, g):  # pragma: no cover
    """H[:nv, :nv] = J^T diag(w) J + epsq I, g[:nv] = J^T diag(w) (bias - acc_ref) over
    rows r0:r1 (w[i] per row, or wscalar when w is empty)."""
    per_row = w.shape[0] > 0
    for i in range(nv):
        for j in range(nv):
            H[i, j] = 0.0
        g[i] = 0.0
    for row in range(r0, r1):
        wr = w[row] if per_row else wscalar
        rr = wr * (bias[row] - accref[row])
        for i in range(nv):
            a = wr * J[row, i]
            if a != 0.0:
                hi, jr = H[i, :nv], J[row, :nv]  # row views, as in form_q
                for j in range(nv):
                    hi[j] += a * jr[j]
            g[i] += J[row, i] * rr
    for i in range(nv):
        H[i, i] += epsq


@fast
def _torque_cost(W, Wt, wkind, epst, Hd, gd, dist, na, Ht, gt):  # pragma: no cover
    """Ht = W + epst I + Hd, gt = -W tau_d + gd (the parts that are present); returns
    True if the torque block is nonzero."""
    any_ = wkind != 0 or dist or epst != 0.0
    for i in range(na):
        for j in range(na):
            v = 0.0
            if wkind != 0:
                v += W[i, j]
            if dist:
                v += Hd[i, j]
            Ht[i, j] = v
        Ht[i, i] += epst
        v = 0.0
        if wkind != 0:
            v -= Wt[i]
        if dist:
            v += gd[i]
        gt[i] = v
    return any_


@jit(_I(_R2, _R1, _R1, _R1, _F, _I, _I, _R2, _R1, _I, _R2, _R1, _B, _R1, _W2, _W1))
def full_cost(J, bias, accref, w, wscalar, r0, r1, W, Wt, wkind, Hd, gd, dist, eps, H, g):
    """H (nx, nx), g (nx,) of the full form (1/2 x^T H x + g^T x) for the acceleration
    rows r0:r1 of J (r = bias - acc_ref: pass acc_ref = 0 to give r as bias), the
    torque tasks (W, W tau_d; wkind 0 for none), the distribution term (Hd, gd) if
    `dist`, and eps = (eps_qdd, eps_tau, eps_lambda). nv, na from J and W; k = the
    rest of H."""
    nv, na = J.shape[1], W.shape[0]
    nx = H.shape[0]
    for i in range(nx):
        for j in range(nx):
            H[i, j] = 0.0
        g[i] = 0.0
    Hq = np.empty((nv, nv))
    gq = np.empty(nv)
    _acc_cost(J, bias, accref, w, wscalar, r0, r1, nv, eps[0], Hq, gq)
    for i in range(nv):
        for j in range(nv):
            H[i, j] = Hq[i, j]
        g[i] = gq[i]
    Ht = np.empty((na, na))
    gt = np.empty(na)
    _torque_cost(W, Wt, wkind, eps[1], Hd, gd, dist, na, Ht, gt)
    for i in range(na):
        for j in range(na):
            H[nv + i, nv + j] = Ht[i, j]
        g[nv + i] = gt[i]
    for i in range(nv + na, nx):
        H[i, i] = eps[2]
    return 0


@jit(_I(_R2, _R2, _R1, _I, _F, _W2, _W1))
def distribution(Jc, W, Wt, wkind, rho, Hd, gd):
    """Hd (na, na), gd (na,) of the distribution term for contact Jacobian Jc (k, nv =
    na), torque tasks (W dense, W tau_d; wkind 0 for none). Returns 0, or 2 when Jc Jc^T
    is singular (also after the W = I fallback)."""
    k, na = Jc.shape[0], W.shape[0]
    G = np.empty((k, k))
    X = np.empty((k, na))
    return _distribution(Jc, k, na, W, Wt, wkind, rho, Hd, gd, G, X)


@jit(types.void(_R2, _R2, _R1, _R2, _R1, _W2, _W1))
def full_dynamics(M, S, h, Jc, drift, A, b):
    """A x = b of the dynamics (2) and the contacts (7): [M, -S, -Jc^T; Jc, 0, 0],
    [-h; -Jc_dot v]."""
    nv, na, k = M.shape[0], S.shape[1], Jc.shape[0]
    for i in range(nv + k):
        for j in range(nv + na + k):
            A[i, j] = 0.0
    for i in range(nv):
        for j in range(nv):
            A[i, j] = M[i, j]
        for j in range(na):
            A[i, nv + j] = -S[i, j]
        for j in range(k):
            A[i, nv + na + j] = -Jc[j, i]
        b[i] = -h[i]
    for i in range(k):
        for j in range(nv):
            A[nv + i, j] = Jc[i, j]
        b[nv + i] = -drift[i]
