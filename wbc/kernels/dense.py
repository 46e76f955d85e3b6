"""Dense linear algebra compiled into the QP kernels (`wbc.kernels.qp`): products (BLAS
from a size on), Cholesky, triangular solves, a Householder QR with column pivoting
stored by columns, selection matrices recognized.

The inner loops run along rows through 1-D views (``A[i]``, ``A[i, j:p]``): numba
vectorizes those, not loops that index a 2-D array (4-5x on Talos's QP). These are
helpers (`fast`, no cache of their own): each kernel that calls them compiles them in.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: The helpers' floating-point contract: sums may be reassociated (vectorized) and fused
#: into FMAs, the sign of a zero ignored; inf and NaN keep their IEEE meaning (the
#: bounds and the feasibility tests need them). The results differ from sequential
#: sums by rounding only, and are the same from run to run on a machine.
fast = numba.njit(fastmath={"reassoc", "nsz", "contract"})

#: the size (multiply-adds) from which `_product` calls BLAS: below it numba's np.dot
#: costs more than the loops (its call and checks, ~0.3 us; the biped's problems)
BLAS_MIN = 4096


@fast
def product(A, B, C):  # pragma: no cover - compiled into the kernels
    """C = A B (A may be a transposed view; B, C 2-D or 1-D, C-contiguous): BLAS
    (numba's np.dot) for a product of BLAS_MIN multiply-adds or more, else loops."""
    m, k = A.shape
    n = B.shape[1] if B.ndim == 2 else 1
    if m * n * k >= BLAS_MIN:
        np.dot(A, B, C)
        return
    if B.ndim == 1:
        for i in range(m):
            ai = A[i]
            s = 0.0
            for p in range(k):
                s += ai[p] * B[p]
            C[i] = s
        return
    for i in range(m):
        ci = C[i]
        for j in range(n):
            ci[j] = 0.0
        for p in range(k):
            a = A[i, p]
            if a != 0.0:
                bp = B[p]
                for j in range(n):
                    ci[j] += a * bp[j]


@fast
def cholesky(A, n, tol):  # pragma: no cover - compiled into the kernels
    """A[:n, :n] = L L^T in place (L in the lower triangle); False when a pivot is
    <= tol * the largest diagonal entry (tol = 0: LAPACK dpotrf's test)."""
    big = 0.0
    for i in range(n):
        big = max(big, A[i, i])
    thr = tol * big
    for j in range(n):
        aj = A[j, :j]  # row views: numba vectorizes 1-D loops, not 2-D indexing
        s = A[j, j]
        for p in range(j):
            s -= aj[p] * aj[p]
        if not s > thr:
            return False
        d = math.sqrt(s)
        A[j, j] = d
        for i in range(j + 1, n):
            ai = A[i, :j]
            s = A[i, j]
            for p in range(j):
                s -= ai[p] * aj[p]
            A[i, j] = s / d
    return True


@fast
def lower_solve(L, n, b):  # pragma: no cover - compiled into the kernels
    """b <- L^-1 b (L lower triangular n x n)."""
    for i in range(n):
        li = L[i, :i]
        s = b[i]
        for p in range(i):
            s -= li[p] * b[p]
        b[i] = s / L[i, i]


@fast
def upper_solve(L, n, b):  # pragma: no cover - compiled into the kernels
    """b <- L^-T b (by rows of L: b[i] done, its multiple of L[i, :i] leaves b[:i])."""
    for i in range(n - 1, -1, -1):
        bi = b[i] / L[i, i]
        b[i] = bi
        li = L[i, :i]
        for p in range(i):
            b[p] -= li[p] * bi


@fast
def row_norm_max(E, rows, cols):  # pragma: no cover - compiled into the kernels
    big = 0.0
    for i in range(rows):
        s = 0.0
        for j in range(cols):
            s += E[i, j] * E[i, j]
        big = max(big, s)
    return math.sqrt(big)


@fast
def reflect(v, x, beta):  # pragma: no cover - compiled into the kernels
    """x <- (I - beta v v^T) x, a Householder reflector applied to the row view x (1-D
    views: numba vectorizes their loops, not 2-D indexing)."""
    s = 0.0
    for i in range(v.shape[0]):
        s += v[i] * x[i]
    s *= beta
    for i in range(v.shape[0]):
        x[i] -= s * v[i]


@fast
def form_q(Vt, p, r, beta, Qt):  # pragma: no cover - compiled into the kernels
    """Qt[:p, :p] = Q^T, Q = H_0 ... H_{r-1}, H_j = I - beta_j v_j v_j^T, v_j = Vt[j]
    (column c of Q is row c of Qt: every inner loop runs along a row). Applied from
    H_{r-1} down, as LAPACK's dorg2r: a column c < j is still e_c when H_j comes
    (v_j is 0 above j), so H_j leaves it alone."""
    for i in range(p):
        for c in range(p):
            Qt[i, c] = 1.0 if i == c else 0.0
    for j in range(r - 1, -1, -1):
        b = beta[j]
        vj = Vt[j, j:p]
        for c in range(j, p):
            reflect(vj, Qt[c, j:p], b)


@fast
def householder(Xt, p, q, tol, Vt, Qt, perm, beta):  # pragma: no cover - compiled in
    """Householder QR with column pivoting of X = Xt[:q, :p]^T (p x q), stored by its
    columns (Xt's rows, so the inner loops are contiguous): the rank r (a pivot norm
    <= tol stops it), R^T in Xt (R[i, j] = Xt[j, i]), X's column order in perm and
    Qt = Q^T (p x p) formed (`form_q`)."""
    for c in range(q):
        perm[c] = c
    r = 0
    for j in range(min(p, q)):
        best, bn = j, -1.0
        for c in range(j, q):
            xc = Xt[c, j:p]  # row views, as in form_q
            s = 0.0
            for i in range(p - j):
                s += xc[i] * xc[i]
            if s > bn:
                best, bn = c, s
        if not math.sqrt(bn) > tol:
            break
        if best != j:
            for i in range(p):
                Xt[j, i], Xt[best, i] = Xt[best, i], Xt[j, i]
            perm[j], perm[best] = perm[best], perm[j]
        alpha = math.sqrt(bn)
        x0 = Xt[j, j]
        if x0 > 0.0:
            alpha = -alpha
        for i in range(p):
            Vt[j, i] = Xt[j, i] if i > j else 0.0
        Vt[j, j] = x0 - alpha
        vv = bn - x0 * x0 + (x0 - alpha) * (x0 - alpha)
        b = 2.0 / vv if vv > 0.0 else 0.0
        beta[j] = b
        vj = Vt[j, j:p]
        for c in range(j + 1, q):
            reflect(vj, Xt[c, j:p], b)
        Xt[j, j] = alpha
        for i in range(j + 1, p):
            Xt[j, i] = 0.0
        r += 1
    form_q(Vt, p, r, beta, Qt)
    return r


@fast
def selection(A, n, m, trans, idx):  # pragma: no cover - compiled into the kernels
    """True if each of the n rows of A[:n, :m] (its n columns, A being m x n, when
    `trans`) is a unit vector e_j (then idx[i] = j): a selection, as S^+ = [0 I] and
    U = [I; 0] of a floating base, whose products are then copies (exactly the dense
    products' values)."""
    for i in range(n):
        idx[i] = -1
        for j in range(m):
            a = A[j, i] if trans else A[i, j]
            if a == 1.0 and idx[i] < 0:
                idx[i] = j
            elif a != 0.0:
                return False
        if idx[i] < 0:
            return False
    return True
