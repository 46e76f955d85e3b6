"""Small dense linear algebra inside kernels (no LAPACK call overhead for n <= ~40).

* `lu_solve`: Gaussian elimination with partial pivoting (LAPACK dgesv's algorithm),
  with the relative pivot test of `fl`: the system counts as singular when its
  smallest pivot is <= rcond times its largest.
* `cholesky` / `cholesky_solve`: A = L L^T for a symmetric positive definite A; a
  non-positive pivot reports failure (LAPACK dpotrf's info > 0).
All work in place on C-ordered arrays. Tested against LAPACK in tests/test_law_kernels.py.
"""

from __future__ import annotations

from wbc.compiled import jit


@jit("boolean(float64[:, ::1], float64[::1], float64)")
def lu_solve(A, b, rcond):
    """Solve A x = b in place (x in b, A overwritten by its LU factors); False when
    the smallest pivot <= rcond * the largest (or a pivot is 0)."""
    n = A.shape[0]
    for k in range(n):
        p, big = k, abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                p, big = i, abs(A[i, k])
        if big == 0.0:
            return False
        if p != k:
            for j in range(n):
                A[k, j], A[p, j] = A[p, j], A[k, j]
            b[k], b[p] = b[p], b[k]
        for i in range(k + 1, n):
            f = A[i, k] / A[k, k]
            A[i, k] = f
            for j in range(k + 1, n):
                A[i, j] -= f * A[k, j]
            b[i] -= f * b[k]
    lo, hi = abs(A[0, 0]), abs(A[0, 0])
    for k in range(1, n):
        lo, hi = min(lo, abs(A[k, k])), max(hi, abs(A[k, k]))
    if lo <= rcond * hi:
        return False
    for k in range(n - 1, -1, -1):
        s = b[k]
        for j in range(k + 1, n):
            s -= A[k, j] * b[j]
        b[k] = s / A[k, k]
    return True


@jit("boolean(float64[:, ::1])")
def cholesky(A):
    """A = L L^T in place (L in the lower triangle); False if A is not positive definite."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if not s > 0.0:
            return False
        d = s**0.5
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    return True


@jit("void(float64[:, ::1], float64[:, ::1])")
def cholesky_solve(L, B):
    """B <- A^-1 B for A = L L^T (`cholesky`), B (n, m) in place."""
    n, m = L.shape[0], B.shape[1]
    for c in range(m):
        for i in range(n):
            s = B[i, c]
            for k in range(i):
                s -= L[i, k] * B[k, c]
            B[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = B[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * B[k, c]
            B[i, c] = s / L[i, i]
