"""Kernels of the QP solvers `wqp` and `hqp`: their QP filled in preallocated arrays.

The problem is the one of `wbc.solvers.wqp` (its module docstring), built in two forms
from the same per-tick inputs:

* Full form, over x = [qdd; tau; lambda] (`full_cost`, `full_dynamics`, `tick` for the
  constraint rows and the distribution term): the arrays the Python builder made
  before, for ProxQP and the qpsolvers backends (and the fallback of the reduced form).
* Reduced form, what the default backend solves, one kernel call per level: `first`
  (the tick's shared part, the first level's QP and its solution) and, for the next
  levels of hqp, `next_level` (lock, QP, solution). With S of
  full column rank the dynamics give tau = S^+ (M qdd + h - Jc^T lambda) = T y + t0 for
  y = [qdd; lambda] (the rows of the dynamics outside the range of S, U^T (...) = 0,
  stay as equalities: none for full actuation). The equalities E y = e (contacts (7),
  those rows, and in `hqp` the locked levels) are eliminated by a null-space basis,
  y = y0 + Z w (Z orthonormal, from a Householder QR with column pivoting of E^T whose
  rank is decided against `rank_tol` times E's largest row norm). The cost in w,
  1/2 w^T Hw w + gw^T w, is factored Hw = L L^T and written in v = L^T w, so the QP
  handed to DAQP is min 1/2 |v|^2 + gv^T v s.t. l <= Cv v <= u (Hessian I: nothing to
  refuse as non-convex). A level of `hqp` locks its tasks by restricting Z to the null
  space of its rows, y0 being its solution, which is the same feasible set as the
  equalities J x = J x* of the full form.

  The contact-force term (`_force_cost`, per tick) adds its Hl, gl to the lambda block
  of every level's cost. After a lock each row's bounds are widened to hold at the
  locked y* (`_reduce`). The rows handed to DAQP are normalized (their norms kept, so
  the kernel's own feasibility tests stay in the rows' units), and a DAQP solution
  that leaves a row violated in its own units is solved again with that row held in
  the working set (`_hold_violated`, at most REFINE times).

  DAQP is called through its C entry point ``daqp_quadprog`` (one call, no Python) by
  address: `solve` gets it in its table, with the addresses of the problem, settings
  and result structs (their layout is checked by `wbc.solvers.qp_backends` against the
  installed DAQP; another DAQP version is called from Python instead, `solve` then
  stops before the call and `finish` completes the step).

The table of a workspace (`T_*` entries: sizes, offsets, state; `A_*`: addresses) is
built by `wbc.solvers.qp_formulation.Workspace`, which owns the arrays it points to.
The State's numbers (M, h, J_com, Jcom_dot v, the contacts' Jacobian rows and Jc_dot v)
are read from one float64 buffer at offsets of the table: the State's own `buf`, or a
copy of its attributes (`Workspace.buffer`).

Status codes (`tick`; the first entry of `first` and `next_level`): 0 ok; 2 the
distribution term's Jc Jc^T is singular; 3 the equalities are inconsistent
(rank-deficient contacts with a drift outside their range); 4 the reduced Hessian is
not positive definite (the problem is not strictly convex on its feasible set, to
`convexity_tol`); 5 a constraint row that the equalities fix is violated beyond the
feasibility tolerance (a locked level or the contacts leave no room for it). 3-5 send
the problem to the full-form fallback.

The task rows are the stack's R = [J | e | bias | a_ff | f_ff | v_d] (`wbc.stack`), the
PD references acc_ref = a_ff - Kp e - Kd (J v - v_d) evaluated here (`_rows_cost`).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from wbc.compiled import jit
from wbc.kernels.memory import f64 as _v
from wbc.kernels.memory import f64_2d as _m
from wbc.kernels.memory import i32 as _i32
from wbc.kernels.memory import i64 as _iv
from wbc.kernels.rows import builtin_rows

#: The helpers' floating-point contract: sums may be reassociated (vectorized) and fused
#: into FMAs, the sign of a zero ignored; inf and NaN keep their IEEE meaning (the
#: bounds and the feasibility tests need them). The results differ from sequential
#: sums by rounding only, and are the same from run to run on a machine.
_fast = numba.njit(fastmath={"reassoc", "nsz", "contract"})

# inputs are read through read-only typed views (they accept writable arrays too, and
# any strides: the State's and the stack's arrays are often views, some read-only)
_R1 = types.Array(types.float64, 1, "A", readonly=True)
_R2 = types.Array(types.float64, 2, "A", readonly=True)
_W1 = types.Array(types.float64, 1, "A")
_W2 = types.Array(types.float64, 2, "A")
_TAB = types.Array(types.int64, 1, "C")
_RW = types.Array(types.float64, 2, "C")  # the stack's rows, which `first` fills
_BUFW = types.Array(types.float64, 1, "C")  # `first`'s buf: the row kernels take it so
_G = types.Array(types.int64, 2, "C")
_BUF = types.Array(types.float64, 1, "C", readonly=True)
_I, _F, _B = types.int64, types.float64, types.boolean

# ---------------------------------------------------------------- table layout
# sizes and per-tick state (ints)
T_NV, T_NA, T_K, T_NY, T_NX = 0, 1, 2, 3, 4
T_MR, T_MF, T_MB, T_BD, T_MG = 5, 6, 7, 8, 9  # rows: all, fixed, base, base dim, generic
T_NEQ, T_FULL, T_DIST, T_NZ, T_MK = 10, 11, 12, 13, 14  # T_MK: rows handed to DAQP
T_LEVELS, T_CROUTE = 15, 16  # warm-start slots; 1 if DAQP is called from the kernel
T_OM, T_OH, T_OJCOM, T_OCD = 17, 18, 19, 65  # offsets of M, h, J_com, Jcom_dot v in buf
# addresses
A_PAR, A_C0, A_LO0, A_HI0, A_K = 20, 21, 22, 23, 24
A_BSEL, A_BMG, A_A0L, A_SP, A_U = 25, 26, 27, 28, 29
A_T, A_T0, A_HD, A_GD, A_CX = 30, 31, 32, 33, 34
A_LX, A_UX, A_CY, A_LY, A_UY = 35, 36, 37, 38, 39
A_Z, A_Y0, A_YS, A_L, A_GV = 40, 41, 42, 43, 44
A_CV, A_BU, A_BL, A_SENSE, A_HID = 45, 46, 47, 48, 49
A_XV, A_LAM, A_X, A_PROB, A_RES = 50, 51, 52, 53, 54
A_SET, A_FN, A_ROWS, A_WARM, A_S1 = 55, 56, 57, 58, 59
A_S2, A_S3, A_CG, A_LG, A_UG = 60, 61, 62, 63, 64
A_JROW, A_DROW, A_JCS, A_DRS = 66, 67, 68, 69  # per contact row: offsets in buf; Jc, drift
T_ZID = 70  # 1 while Z = I and y0 = 0 (no equality to eliminate yet)
T_OV, A_VV = 71, 72  # offset of v in buf; v's copy
T_CE, T_CBIAS, T_CAFF, T_CVD = 73, 74, 75, 76  # columns of e, bias, a_ff, v_d in R (- nv)
# the contact-force term (`_force_cost`): its mode (FORCE_*), Hl (k, k), gl (k,), the
# weights w (k,) and references lambda_ref (k,) per force component
T_FREG, A_HL, A_GL, A_WL, A_LREF = 77, 78, 79, 80, 81
A_RS = 82  # the norms of the rows handed to DAQP before their normalization (`_reduce`)
T_CVRAW = 83  # 1 while Cv, bl, bu hold the kept rows over w, not yet over v (`_rows_in_v`)
TABLE_SIZE = 84
# float parameters (the array at A_PAR)
P_EPSQ, P_EPST, P_EPSL, P_RHO, P_MASS = 0, 1, 2, 3, 4
P_RANK, P_CONV, P_FEAS, P_PTOL = 5, 6, 7, 8
PARAM_SIZE = 9

DAQP_INF = 1e30
#: DAQP's sense bits
ACTIVE, LOWER = 1, 2
#: `solve`'s exit flag when DAQP is to be called from Python
EXTERNAL = 99
#: DAQP solves again from its working set plus the rows it left violated in their own
#: units, at most this many times (`_hold_violated`)
REFINE = 2

OK, SINGULAR_CONTACTS, INCONSISTENT, NOT_CONVEX, FIXED_ROW_VIOLATED = 0, 2, 3, 4, 5
#: the contact-force term's modes (T_FREG): none; on every force component (P = I); on
#: the internal forces only (P = projector onto null(U^T Jc^T), under-actuation)
FORCE_NONE, FORCE_ALL, FORCE_INTERNAL = 0, 1, 2


# ---------------------------------------------------------------- memory


@intrinsic
def _call3(typingctx, fn, a, b, c):  # pragma: no cover - runs inside numba
    """Call the C function void fn(void*, void*, void*) at address `fn`."""

    def codegen(context, builder, signature, args):
        vp = cgutils.voidptr_t
        fnty = ir.FunctionType(ir.VoidType(), [vp, vp, vp])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(x, vp) for x in args[1:]])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64, types.int64), codegen


# ---------------------------------------------------------------- small linear algebra


#: the size (multiply-adds) from which `_product` calls BLAS: below it numba's np.dot
#: costs more than the loops (its call and checks, ~0.3 us; the biped's problems)
BLAS_MIN = 4096


@_fast
def _product(A, B, C):  # pragma: no cover - compiled into the kernels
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


@_fast
def _cholesky(A, n, tol):  # pragma: no cover - compiled into the kernels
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


@_fast
def _lower_solve(L, n, b):  # pragma: no cover - compiled into the kernels
    """b <- L^-1 b (L lower triangular n x n)."""
    for i in range(n):
        li = L[i, :i]
        s = b[i]
        for p in range(i):
            s -= li[p] * b[p]
        b[i] = s / L[i, i]


@_fast
def _upper_solve(L, n, b):  # pragma: no cover - compiled into the kernels
    """b <- L^-T b (by rows of L: b[i] done, its multiple of L[i, :i] leaves b[:i])."""
    for i in range(n - 1, -1, -1):
        bi = b[i] / L[i, i]
        b[i] = bi
        li = L[i, :i]
        for p in range(i):
            b[p] -= li[p] * bi


@_fast
def _form_q(Vt, p, r, beta, Qt):  # pragma: no cover - compiled into the kernels
    """Qt[:p, :p] = Q^T, Q = H_0 ... H_{r-1}, H_j = I - beta_j v_j v_j^T, v_j = Vt[j]
    (column c of Q is row c of Qt: every inner loop runs along a row). Applied from
    H_{r-1} down, as LAPACK's dorg2r: a column c < j is still e_c when H_j comes
    (v_j is 0 above j), so H_j leaves it alone."""
    for i in range(p):
        for c in range(p):
            Qt[i, c] = 1.0 if i == c else 0.0
    for j in range(r - 1, -1, -1):
        b = beta[j]
        vj = Vt[j, j:p]  # row views: numba vectorizes 1-D loops, not 2-D indexing
        for c in range(j, p):
            qc = Qt[c, j:p]
            s = 0.0
            for i in range(p - j):
                s += vj[i] * qc[i]
            s *= b
            for i in range(p - j):
                qc[i] -= s * vj[i]


@_fast
def _householder(Xt, p, q, tol, Vt, Qt, perm, beta):  # pragma: no cover - compiled in
    """Householder QR with column pivoting of X = Xt[:q, :p]^T (p x q), stored by its
    columns (Xt's rows, so the inner loops are contiguous): the rank r (a pivot norm
    <= tol stops it), R^T in Xt (R[i, j] = Xt[j, i]), X's column order in perm and
    Qt = Q^T (p x p) formed (`_form_q`)."""
    for c in range(q):
        perm[c] = c
    r = 0
    for j in range(min(p, q)):
        best, bn = j, -1.0
        for c in range(j, q):
            xc = Xt[c, j:p]  # row views, as in _form_q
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
            xc = Xt[c, j:p]
            s = 0.0
            for i in range(p - j):
                s += vj[i] * xc[i]
            s *= b
            for i in range(p - j):
                xc[i] -= s * vj[i]
        Xt[j, j] = alpha
        for i in range(j + 1, p):
            Xt[j, i] = 0.0
        r += 1
    _form_q(Vt, p, r, beta, Qt)
    return r


@_fast
def _selection(A, n, m, trans, idx):  # pragma: no cover - compiled into the kernels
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


# ---------------------------------------------------------------- the cost


@_fast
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
        if not _cholesky(G, k, 0.0):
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


@_fast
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
                hi, jr = H[i, :nv], J[row, :nv]  # row views, as in _form_q
                for j in range(nv):
                    hi[j] += a * jr[j]
            g[i] += J[row, i] * rr
    for i in range(nv):
        H[i, i] += epsq


@_fast
def _rows_cost(tab, R, kp, kd, w, wscalar, r0, r1, nv, epsq, H, g):  # pragma: no cover
    """`_acc_cost` for rows r0:r1 of the stacked task rows R = [J | e | bias | a_ff | ...]
    (columns at the table's T_C* offsets past nv): r = bias - acc_ref with acc_ref =
    a_ff - Kp e - Kd (J v - v_d) (`wbc.stack.StackEquations.acc_ref`), v in the table."""
    ce, cb, ca, cv = nv + tab[T_CE], nv + tab[T_CBIAS], nv + tab[T_CAFF], nv + tab[T_CVD]
    v = _v(tab[A_VV], nv)
    per_row = w.shape[0] > 0
    for i in range(nv):
        for j in range(nv):
            H[i, j] = 0.0
        g[i] = 0.0
    for row in range(r0, r1):
        wr = w[row] if per_row else wscalar
        jv = 0.0
        for j in range(nv):
            jv += R[row, j] * v[j]
        acc = R[row, ca] - kp[row] * R[row, ce] - kd[row] * (jv - R[row, cv])
        rr = wr * (R[row, cb] - acc)
        for i in range(nv):
            a = wr * R[row, i]
            if a != 0.0:
                hi, rr_ = H[i, :nv], R[row, :nv]  # row views, as in _form_q
                for j in range(nv):
                    hi[j] += a * rr_[j]
            g[i] += R[row, i] * rr
    for i in range(nv):
        H[i, i] += epsq


@_fast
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


# ---------------------------------------------------------------- full form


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


# ---------------------------------------------------------------- reduced form: per tick


@_fast
def _row_norm_max(E, rows, cols):  # pragma: no cover - compiled into the kernels
    big = 0.0
    for i in range(rows):
        s = 0.0
        for j in range(cols):
            s += E[i, j] * E[i, j]
        big = max(big, s)
    return math.sqrt(big)


@_fast
def _eliminate(tab, par, E, e, neq, ny, Z, y0):  # pragma: no cover - compiled in
    """y0 (minimum norm) and Z (orthonormal null-space basis) of E y = e."""
    tol = par[P_RANK] * _row_norm_max(E, neq, ny)
    Xt = E.copy()  # X = E^T by its columns
    Vt = np.empty((neq, ny))
    Qt = np.empty((ny, ny))
    perm = np.empty(neq, dtype=np.int64)
    beta = np.empty(neq)
    r = _householder(Xt, ny, neq, tol, Vt, Qt, perm, beta)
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




@_fast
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
    if _selection(U, m, nv, True, sel):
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
    r = _householder(Xt, k, m, tol, Vt, Qt, perm, beta)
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


@_fast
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
                ci, tt = Cy[i], T[t]  # row views, as in _form_q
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
        sel = np.empty(nv - na, dtype=np.int64)
        unit = _selection(U, nv - na, nv, True, sel)
        for c in range(nv - na):
            row = k + c
            if unit:  # U^T [M, -Jc^T] and U^T h are rows sel[c]
                a = sel[c]
                for j in range(nv):
                    E[row, j] = M[a, j]
                for j in range(k):
                    E[row, nv + j] = -Jc[j, a]
                e[row] = -h[a]
                continue
            for j in range(nv):
                s = 0.0
                for p in range(nv):
                    s += U[p, c] * M[p, j]
                E[row, j] = s
            for j in range(k):
                s = 0.0
                for p in range(nv):
                    s += U[p, c] * Jc[j, p]
                E[row, nv + j] = -s
            s = 0.0
            for p in range(nv):
                s += U[p, c] * h[p]
            e[row] = -s
    return _eliminate(tab, par, E, e, neq, ny, Z, y0)


@_fast
def _actuation_map(Sp, M, h, Jc, na, nv, k, T, t0):  # pragma: no cover - compiled in
    """T = S^+ [M, -Jc^T] (na, nv + k), t0 = S^+ h for a dense S^+."""
    for i in range(na):
        for j in range(nv):
            s = 0.0
            for p in range(nv):
                s += Sp[i, p] * M[p, j]
            T[i, j] = s
        for j in range(k):
            s = 0.0
            for p in range(nv):
                s += Sp[i, p] * Jc[j, p]
            T[i, nv + j] = -s
        s = 0.0
        for p in range(nv):
            s += Sp[i, p] * h[p]
        t0[i] = s


@_fast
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
        Sp = _m(tab[A_SP], na, nv)
        sel = np.empty(na, dtype=np.int64)
        if _selection(Sp, na, nv, False, sel):
            for i in range(na):
                a = sel[i]
                for j in range(nv):
                    T[i, j] = M[a, j]
                for j in range(k):
                    T[i, nv + j] = -Jc[j, a]
                t0[i] = h[a]
        else:
            _actuation_map(Sp, M, h, Jc, na, nv, k, T, t0)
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


# ---------------------------------------------------------------- reduced form: per level


@_fast
def _reduce(tab, par, Hy, gy, Z, y0, nz, ny, mr, locked):  # pragma: no cover - compiled in
    """Hw = Z^T Hy Z = L L^T, gv = L^-1 Z^T (Hy y0 + gy); the rows Cw = Cy Z with bounds
    shifted by Cy y0, those that the equalities fix checked and dropped, the others
    kept as they are in Cv, bl, bu (over w: `_solve` tests the unconstrained optimum on
    them, and writes them over v for DAQP only if it is needed, `_rows_in_v`).

    `locked` (a level after a lock: y0 is the previous level's solution y*): each row's
    bounds are widened to contain its value at y*, lo <= 0 <= hi in w, so that w = 0 is
    feasible. y* was accepted by its own level, within that solve's tolerance; without
    the widening a row that y* meets to rounding only (1e-14 outside a bound it holds
    active) can leave the next level a feasible set too thin for DAQP, which then
    reports it infeasible (the Panda of tests/test_hqp_levels.py at a joint limit)."""
    Lw = _m(tab[A_L], nz, nz)
    gv = _v(tab[A_GV], nz)
    zid = tab[T_ZID] != 0
    Cy = _m(tab[A_CY], mr, ny)
    if zid:  # Z = I, y0 = 0
        for a in range(nz):
            for b in range(nz):
                Lw[a, b] = Hy[a, b]
            gv[a] = gy[a]
        CW = Cy
        s0 = np.zeros(mr)
    else:
        # Lw = Z^T Hy Z, gv = Z^T (Hy y0 + gy), the rows Cw = Cy Z and their values at
        # y0: dense products (`_product`) on Zc, Z's nz columns made contiguous
        Zc = np.empty((ny, nz))
        for i in range(ny):
            for c in range(nz):
                Zc[i, c] = Z[i, c]
        CW = np.zeros((mr, nz))
        s0 = np.zeros(mr)
        if nz > 0:
            HZ = np.empty((ny, nz))
            _product(Hy, Zc, HZ)
            _product(Zc.T, HZ, Lw)
            q = np.empty(ny)
            _product(Hy, y0, q)
            for i in range(ny):
                q[i] += gy[i]
            _product(Zc.T, q, gv)
            if mr > 0:
                _product(Cy, Zc, CW)
        if mr > 0:
            _product(Cy, y0, s0)
    if nz > 0 and not _cholesky(Lw, nz, par[P_CONV]):
        return NOT_CONVEX
    _lower_solve(Lw, nz, gv)
    # rows
    ly = _v(tab[A_LY], mr)
    uy = _v(tab[A_UY], mr)
    Cv = _m(tab[A_CV], mr, nz)  # first mk rows used, row-major with stride nz
    bu = _v(tab[A_BU], mr)
    bl = _v(tab[A_BL], mr)
    rows = _iv(tab[A_ROWS], mr)
    ynorm = 0.0
    for p in range(ny):
        ynorm += y0[p] * y0[p]
    ynorm = math.sqrt(ynorm)
    mk = 0
    for i in range(mr):
        lo, hi = ly[i], uy[i]
        if lo == -np.inf and hi == np.inf:
            continue
        ci, wi = Cy[i], CW[i]  # row views, as in _form_q
        n0, nw = 0.0, 0.0
        for p in range(ny):
            n0 += ci[p] * ci[p]
        for c in range(nz):
            nw += wi[c] * wi[c]
        n0 = math.sqrt(n0)
        lo -= s0[i]
        hi -= s0[i]
        if locked:
            lo = min(lo, 0.0)
            hi = max(hi, 0.0)
        if not math.sqrt(nw) > par[P_RANK] * n0:
            # fixed by the equalities: lo <= 0 <= hi must hold (to rounding)
            tol = par[P_FEAS] * (1.0 + n0 * ynorm)
            if lo > tol or hi < -tol:
                return FIXED_ROW_VIOLATED
            continue
        cm = Cv[mk]
        for c in range(nz):
            cm[c] = wi[c]
        bl[mk], bu[mk] = lo, hi
        rows[mk] = i
        mk += 1
    tab[T_CVRAW] = 1
    tab[T_MK] = mk
    return OK


@_fast
def _rows_in_v(tab, nz):  # pragma: no cover - compiled into the kernels
    """The kept rows of `_reduce` (Cw over w, bounds in their own units) as DAQP's rows
    over v: Cv = Cw L^-T, normalized (their norms in rs), bounds clamped to DAQP's
    infinity. Done once per level, and only when DAQP is called (`_solve`)."""
    if tab[T_CVRAW] == 0:
        return
    tab[T_CVRAW] = 0
    mk, mr = tab[T_MK], tab[T_MR]
    Lw = _m(tab[A_L], nz, nz)
    Cv = _m(tab[A_CV], mr, nz)
    bu = _v(tab[A_BU], mr)
    bl = _v(tab[A_BL], mr)
    rs = _v(tab[A_RS], mr)
    # L Cv^T = Cw^T by forward substitution on all rows at once (row j of Xt is
    # column j of Cw: each step is one vectorized update of a row)
    Xt = np.empty((nz, mk))
    for m in range(mk):
        cm = Cv[m]
        for c in range(nz):
            Xt[c, m] = cm[c]
    for j in range(nz):
        xj, lj = Xt[j], Lw[j, :j]
        for p in range(j):
            xp, a = Xt[p], lj[p]
            for m in range(mk):
                xj[m] -= a * xp[m]
        d = Lw[j, j]
        for m in range(mk):
            xj[m] /= d
    # normalized (DAQP normalizes its rows too, but first ignores those of squared
    # norm below its zero_tol 1e-11 as empty: a row that a lock leaves 2e-6 of room
    # in v would be dropped, and violated by 4e-5, on the Panda of the tests)
    for m in range(mk):
        nr = 0.0
        for c in range(nz):
            nr += Xt[c, m] * Xt[c, m]
        nr = math.sqrt(nr)
        inv = 1.0 / nr
        cm = Cv[m]
        for c in range(nz):
            cm[c] = Xt[c, m] * inv
        lo, hi = bl[m] * inv, bu[m] * inv
        rs[m] = nr
        bl[m] = lo if lo > -DAQP_INF else -DAQP_INF
        bu[m] = hi if hi < DAQP_INF else DAQP_INF


@_fast
def _finish(tab, nz):  # pragma: no cover - compiled into the kernels
    """w = L^-T v, y = y0 + Z w, x = [qdd; T y + t0; lambda]."""
    nv, na, k, ny = tab[T_NV], tab[T_NA], tab[T_K], tab[T_NY]
    Lw = _m(tab[A_L], nz, nz)
    xv = _v(tab[A_XV], nz)
    w = np.empty(nz)
    for c in range(nz):
        w[c] = xv[c]
    if nz > 0:
        _upper_solve(Lw, nz, w)
    Z = _m(tab[A_Z], ny, ny)
    y0 = _v(tab[A_Y0], ny)
    ys = _v(tab[A_YS], ny)
    for i in range(ny):
        zi = Z[i, :nz]  # a row view, as in _form_q
        s = y0[i]
        for c in range(nz):
            s += zi[c] * w[c]
        ys[i] = s
    T = _m(tab[A_T], na, ny)
    t0 = _v(tab[A_T0], na)
    x = _v(tab[A_X], nv + na + k)
    for i in range(nv):
        x[i] = ys[i]
    for t in range(na):
        s = t0[t]
        for j in range(ny):
            s += T[t, j] * ys[j]
        x[nv + t] = s
    for j in range(k):
        x[nv + na + j] = ys[nv + j]


@_fast
def _after_daqp(tab, slot, flag, iters):  # pragma: no cover - compiled into the kernels
    nz, mk, mr = tab[T_NZ], tab[T_MK], tab[T_MR]
    if flag == 4:  # optimal, but a row may be violated beyond primal_tol: check it
        par = _v(tab[A_PAR], PARAM_SIZE)
        Cv = _m(tab[A_CV], mr, nz)
        bu = _v(tab[A_BU], mr)
        bl = _v(tab[A_BL], mr)
        xv = _v(tab[A_XV], nz)
        rs = _v(tab[A_RS], mr)
        tol = par[P_FEAS]
        for i in range(mk):
            s = 0.0
            for c in range(nz):
                s += Cv[i, c] * xv[c]
            r = rs[i]  # in the row's own units
            s, u, lo = s * r, bu[i] * r, bl[i] * r
            if s > u + tol * (1.0 + abs(u)) or s < lo - tol * (1.0 + abs(lo)):
                return (flag, iters)  # not accepted: the backend's fallback takes it
        flag = 1
    if flag != 1 and flag != 2:
        return (flag, iters)
    nslots = tab[T_LEVELS]
    if slot < nslots:
        ws = _i32(tab[A_WARM], nslots * mr)
        lam = _v(tab[A_LAM], mr)
        rows = _iv(tab[A_ROWS], mr)
        for i in range(mr):
            ws[slot * mr + i] = 0
        for i in range(mk):
            if lam[i] > 0.0:
                ws[slot * mr + rows[i]] = ACTIVE
            elif lam[i] < 0.0:
                ws[slot * mr + rows[i]] = ACTIVE + LOWER
    _finish(tab, nz)
    return (flag, iters)




@_fast
def _level(tab, R, kp, kd, w, wscalar, r0, r1, W, Wt, wkind, lr0, lr1, Jt, lock):
    """One level's QP in v (module docstring), after `tick`: the task rows r0:r1 of R
    (`_rows_cost`) with their weights (w per row, or wscalar when w is empty), the
    level's torque tasks (W dense, W tau_d; wkind 0 for none). With `lock`, the previous
    level (its rows lr0:lr1 of R and its torque tasks' stacked Jacobians Jt) is locked
    first: Z is restricted to the null space of its rows and y0 set to its solution
    (`_solve`'s y). Returns a status (module docstring)."""
    nv, na, k, ny = tab[T_NV], tab[T_NA], tab[T_K], tab[T_NY]
    mr = tab[T_MR]
    par = _v(tab[A_PAR], PARAM_SIZE)
    Z = _m(tab[A_Z], ny, ny)
    y0 = _v(tab[A_Y0], ny)
    T = _m(tab[A_T], na, ny)
    t0 = _v(tab[A_T0], na)
    nz = tab[T_NZ]
    if lock:
        ys = _v(tab[A_YS], ny)
        for i in range(ny):
            y0[i] = ys[i]
        ml = (lr1 - lr0) + Jt.shape[0]
        if ml > 0 and nz > 0:
            # L (ml, ny): [J rows, 0] and Jt T; the lock rows in w: (L Z)^T (nz, ml)
            L = np.zeros((ml, ny))
            for i in range(lr1 - lr0):
                for j in range(nv):
                    L[i, j] = R[lr0 + i, j]
            for i in range(Jt.shape[0]):
                row = lr1 - lr0 + i
                for j in range(ny):
                    s = 0.0
                    for t in range(na):
                        s += Jt[i, t] * T[t, j]
                    L[row, j] = s
            tol = par[P_RANK] * _row_norm_max(L, ml, ny)
            Xt = np.zeros((ml, nz))  # X = (L Z)^T (nz, ml) by its columns: L Z
            for i in range(ml):
                for j in range(ny):
                    a = L[i, j]
                    if a != 0.0:
                        xi, zj = Xt[i], Z[j, :nz]  # row views, as in _form_q
                        for c in range(nz):
                            xi[c] += a * zj[c]
            Vt = np.empty((ml, nz))
            Qt = np.empty((nz, nz))
            perm = np.empty(ml, dtype=np.int64)
            beta = np.empty(ml)
            r = _householder(Xt, nz, ml, tol, Vt, Qt, perm, beta)
            if r > 0:
                Zn = np.empty((ny, nz - r))  # Z Q[:, r:]
                for i in range(ny):
                    zi = Z[i, :nz]  # row views, as in _form_q
                    for c in range(nz - r):
                        qc = Qt[r + c]
                        s = 0.0
                        for p in range(nz):
                            s += zi[p] * qc[p]
                        Zn[i, c] = s
                nz -= r
                for i in range(ny):
                    for c in range(nz):
                        Z[i, c] = Zn[i, c]
                tab[T_NZ] = nz
        tab[T_ZID] = 0  # y0 is the previous level's solution
    # the level's cost over y: Hy = [Hq, 0; 0, epsl I] + T^T Ht T, gy = [gq; 0] + T^T (Ht t0 + gt)
    Hy = _m(tab[A_S3], ny, ny)
    gy = np.zeros(ny)
    Hq = np.empty((nv, nv))
    gq = np.empty(nv)
    _rows_cost(tab, R, kp, kd, w, wscalar, r0, r1, nv, par[P_EPSQ], Hq, gq)
    for i in range(ny):
        for j in range(ny):
            Hy[i, j] = 0.0
    for i in range(nv):
        for j in range(nv):
            Hy[i, j] = Hq[i, j]
        gy[i] = gq[i]
    for i in range(nv, ny):
        Hy[i, i] = par[P_EPSL]
    if tab[T_FREG] != FORCE_NONE and k > 0:
        Hl = _m(tab[A_HL], k, k)
        gl = _v(tab[A_GL], k)
        for i in range(k):
            for j in range(k):
                Hy[nv + i, nv + j] += Hl[i, j]
            gy[nv + i] += gl[i]
    Ht = np.empty((na, na))
    gt = np.empty(na)
    dist = tab[T_DIST] != 0 and k > 0
    if _torque_cost(W, Wt, wkind, par[P_EPST], _m(tab[A_HD], na, na), _v(tab[A_GD], na), dist,
                    na, Ht, gt):  # fmt: skip
        # HtT = Ht T (na, ny); Hy += T^T HtT; gy += T^T (Ht t0 + gt)
        HtT = np.zeros((na, ny))
        for i in range(na):
            for p in range(na):
                a = Ht[i, p]
                if a != 0.0:
                    hi, tp = HtT[i], T[p]  # row views, as in _form_q
                    for j in range(ny):
                        hi[j] += a * tp[j]
        c = np.empty(na)
        for i in range(na):
            s = gt[i]
            for p in range(na):
                s += Ht[i, p] * t0[p]
            c[i] = s
        TH = np.zeros((ny, ny))  # T^T Ht T
        tc = np.zeros(ny)
        if na > 0:
            _product(T.T, HtT, TH)
            _product(T.T, c, tc)
        for i in range(ny):
            hi, th = Hy[i], TH[i]  # row views, as in _form_q
            for j in range(ny):
                hi[j] += th[j]
            gy[i] += tc[i]
    return _reduce(tab, par, Hy, gy, Z, y0, nz, ny, mr, lock)


@_fast
def _solve(tab, slot, warm):  # pragma: no cover - compiled into the kernels
    """Solve the prepared level (after `level`): the unconstrained optimum v = -gv if it
    satisfies every row (to DAQP's primal tolerance; 1 iteration, as DAQP counts it),
    else DAQP, started from the active set of warm-start `slot` when `warm`. Then
    w = L^-T v, y = y0 + Z w, x = [qdd; T y + t0; lambda] (in the x buffer; y kept for
    the next level's lock). Returns (DAQP's exit flag, iterations): 1 solved, 4 solved
    inexactly, < 0 DAQP failed, EXTERNAL when DAQP is to be called from Python."""
    nz, mk, mr = tab[T_NZ], tab[T_MK], tab[T_MR]
    par = _v(tab[A_PAR], PARAM_SIZE)
    gv = _v(tab[A_GV], nz)
    Cv = _m(tab[A_CV], mr, nz)
    bu = _v(tab[A_BU], mr)
    bl = _v(tab[A_BL], mr)
    xv = _v(tab[A_XV], nz)
    for c in range(nz):
        xv[c] = -gv[c]
    ptol = par[P_PTOL]
    # the test in the rows' own units, on `_reduce`'s rows Cw over w = L^-T v
    w = np.empty(nz)
    for c in range(nz):
        w[c] = xv[c]
    if nz > 0:
        _upper_solve(_m(tab[A_L], nz, nz), nz, w)
    feasible = True
    for i in range(mk):
        ci = Cv[i]  # a row view, as in _form_q
        s = 0.0
        for c in range(nz):
            s += ci[c] * w[c]
        u, lo = bu[i], bl[i]
        if s > u + ptol * (1.0 + abs(u)) or s < lo - ptol * (1.0 + abs(lo)):
            feasible = False
            break
    nslots = tab[T_LEVELS]
    wslot = slot < nslots
    if wslot:
        ws = _i32(tab[A_WARM], nslots * mr)
    if feasible or nz == 0:
        if wslot:
            for i in range(mr):
                ws[slot * mr + i] = 0
        _finish(tab, nz)
        return (1, 1 if nz > 0 else 0)
    _rows_in_v(tab, nz)
    sense = _i32(tab[A_SENSE], mr)
    rows = _iv(tab[A_ROWS], mr)
    for i in range(mk):
        sense[i] = ws[slot * mr + rows[i]] if (warm and wslot) else 0
    H = _m(tab[A_HID], nz, nz)
    for a in range(nz):
        for b in range(nz):
            H[a, b] = 1.0 if a == b else 0.0
    prob = _i32(tab[A_PROB], 3)
    prob[0], prob[1], prob[2] = nz, mk, 0
    if tab[T_CROUTE] == 0:
        return (EXTERNAL, 0)
    _call3(tab[A_FN], tab[A_RES], tab[A_PROB], tab[A_SET])
    res = _i32(tab[A_RES], 16)
    flag, iters = np.int64(res[8]), np.int64(res[9])
    for _ in range(REFINE):
        if flag != 1 or not _hold_violated(tab, mk, nz, ptol):
            break
        _call3(tab[A_FN], tab[A_RES], tab[A_PROB], tab[A_SET])
        flag = np.int64(res[8])
        iters += np.int64(res[9])
    return _after_daqp(tab, slot, flag, iters)


@_fast
def _hold_violated(tab, mk, nz, ptol):  # pragma: no cover - compiled into the kernels
    """After DAQP's solution (xv, its multipliers lam): True if a row is violated beyond
    ptol (1 + |bound|) in the row's own units, and then DAQP's start for a new solve:
    its final working set (the signs of lam) plus the violated rows held at their
    bounds. DAQP tests its rows normalized in v, where a row along a direction that
    only the regularization weighs (curvature eps, L's pivot sqrt(eps)) has a norm of
    1/sqrt(eps) times its own: its primal_tol there is 1e5 times looser in the row's
    units (a Panda finger's joint limit was left 7e-5 violated)."""
    mr = tab[T_MR]
    Cv = _m(tab[A_CV], mr, nz)
    bu = _v(tab[A_BU], mr)
    bl = _v(tab[A_BL], mr)
    xv = _v(tab[A_XV], nz)
    rs = _v(tab[A_RS], mr)
    lam = _v(tab[A_LAM], mr)
    sense = _i32(tab[A_SENSE], mr)
    found = False
    for i in range(mk):
        s = 0.0
        for c in range(nz):
            s += Cv[i, c] * xv[c]
        r = rs[i]
        s, u, lo = s * r, bu[i] * r, bl[i] * r
        if s > u + ptol * (1.0 + abs(u)):
            sense[i] = ACTIVE
            found = True
        elif s < lo - ptol * (1.0 + abs(lo)):
            sense[i] = ACTIVE + LOWER
            found = True
        elif lam[i] > 0.0:
            sense[i] = ACTIVE
        elif lam[i] < 0.0:
            sense[i] = ACTIVE + LOWER
        else:
            sense[i] = 0
    return found


@_fast
def _start(tab, buf, R, groups, Wd, Wtd, dkind):  # pragma: no cover - compiled in
    """A tick's shared part: the built-in rows of R, `tick`'s and the reduced form's
    (module docstring), v copied; returns a status."""
    builtin_rows(buf, R, groups)
    status = _tick(tab, buf, Wd, Wtd, dkind)
    if status == OK:
        status = _tick_reduced(tab, buf)
    nv = tab[T_NV]
    v = _v(tab[A_VV], nv)
    for i in range(nv):
        v[i] = buf[tab[T_OV] + i]
    return status


_U3 = types.UniTuple(types.int64, 3)


@jit(_U3(_TAB, _BUFW, _RW, _G, _R1, _R1, _R1, _F, _I, _I, _R2, _R1, _I, _R2, _R1, _I, _I, _B))
def first(tab, buf, R, groups, kp, kd, w, wscalar, r0, r1, Wd, Wtd, dkind, W, Wt, wkind, slot,
          warm):  # fmt: skip
    """A tick's first level in one call: the built-in tasks' rows of R (`groups`:
    `wbc.kernels.rows`), `tick` (Wd, Wtd, dkind: the whole stack's
    torque tasks), the level's QP (the task rows r0:r1 of R = [J | e | bias | a_ff | ...]
    with their PD gains kp, kd and weights w per row, or wscalar when w is empty; its
    torque tasks W, Wt, wkind) and its solution (`_solve`: DAQP from the active set of
    warm-start `slot` if `warm`). Returns (status, DAQP's exit flag, iterations); a
    status != 0 stops before the solve."""
    status = _start(tab, buf, R, groups, Wd, Wtd, dkind)
    if status != OK:
        return (status, np.int64(0), np.int64(0))
    status = _level(tab, R, kp, kd, w, wscalar, r0, r1, W, Wt, wkind, 0, 0, R[:0], False)
    if status != OK:
        return (status, np.int64(0), np.int64(0))
    flag, iters = _solve(tab, slot, warm)
    return (np.int64(OK), flag, iters)


@jit(_U3(_TAB, _R2, _R1, _R1, _R1, _F, _I, _I, _R2, _R1, _I, _I, _I, _R2, _I, _B))
def next_level(tab, R, kp, kd, w, wscalar, r0, r1, W, Wt, wkind, lr0, lr1, Jt, slot, warm):
    """A next level of hqp in one call: the previous level (rows lr0:lr1 of R and its
    torque tasks' stacked Jacobians Jt) locked, then as `first` without the tick."""
    status = _level(tab, R, kp, kd, w, wscalar, r0, r1, W, Wt, wkind, lr0, lr1, Jt, True)
    if status != OK:
        return (status, np.int64(0), np.int64(0))
    flag, iters = _solve(tab, slot, warm)
    return (np.int64(OK), flag, iters)


_U4 = types.UniTuple(types.int64, 4)
_I2 = types.Array(types.int64, 2, "C")


@jit(_U4(_TAB, _BUFW, _RW, _G, _R1, _R1, _R1, _F, _R2, _R1, _I, _I2, _B, _W2))
def levels(tab, buf, R, groups, kp, kd, w, wscalar, Wd, Wtd, dkind, ltab, warm, X):
    """Every level of hqp in one call: `first` for level 0, then `next_level` for each
    next one, level i in warm-start slot i. `ltab` (int64, one row per level): rows
    r0, r1 of R, wkind, addresses of W (na x na, C order) and W tau_d (na), rows of Jt
    and its address (C order, (rows, na)); X (levels, nx) gets each level's x. Stops at
    the first level whose status is not OK or whose DAQP flag is not 1 (solved).
    Returns (status, DAQP's flag, iterations, levels solved)."""
    na, nx = tab[T_NA], tab[T_NX]
    iters = np.int64(0)
    status = _start(tab, buf, R, groups, Wd, Wtd, dkind)
    if status != OK:
        return (status, np.int64(0), iters, np.int64(0))
    x = _v(tab[A_X], nx)
    for i in range(ltab.shape[0]):
        r0, r1, wkind = ltab[i, 0], ltab[i, 1], ltab[i, 2]
        W, Wt = _m(ltab[i, 3], na, na), _v(ltab[i, 4], na)
        if i == 0:
            status = _level(tab, R, kp, kd, w, wscalar, r0, r1, W, Wt, wkind, 0, 0,
                            _m(ltab[i, 6], 0, na), False)  # fmt: skip
        else:
            lr0, lr1 = ltab[i - 1, 0], ltab[i - 1, 1]
            Jt = _m(ltab[i - 1, 6], ltab[i - 1, 5], na)
            status = _level(tab, R, kp, kd, w, wscalar, r0, r1, W, Wt, wkind, lr0, lr1, Jt,
                            True)  # fmt: skip
        if status != OK:
            return (status, np.int64(0), iters, np.int64(i))
        flag, it = _solve(tab, i, warm)
        iters += it
        if flag != 1:
            return (np.int64(OK), flag, iters, np.int64(i))
        for j in range(nx):
            X[i, j] = x[j]
    return (np.int64(OK), np.int64(1), iters, np.int64(ltab.shape[0]))


@jit("boolean(int64[::1])")
def hold_violated(tab):
    """`_hold_violated` for DAQP called from Python (its x in xv, multipliers in lam)."""
    par = _v(tab[A_PAR], PARAM_SIZE)
    return _hold_violated(tab, tab[T_MK], tab[T_NZ], par[P_PTOL])


@jit("UniTuple(int64, 2)(int64[::1], int64, int64, int64)")
def finish(tab, slot, flag, iters):
    """`solve`'s last part after DAQP was called from Python (its x in the xv buffer, its
    multipliers in lam): the same checks and mapping back to x."""
    return _after_daqp(tab, slot, flag, iters)
