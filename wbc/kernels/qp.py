"""Kernels of the QP solvers `wqp` and `hqp`: their QP filled in preallocated arrays.

The problem is the one of `wbc.solvers.wqp` (its module docstring), built in two forms
from the same per-tick inputs. This module holds the levels of the reduced form; the
tick's shared part is `wbc.kernels.qp_tick`, the cost terms and the full form's arrays
`wbc.kernels.qp_cost`, the dense linear algebra `wbc.kernels.dense`, the table layout
and status codes `wbc.kernels.qp_table`.

* Full form, over x = [qdd; tau; lambda] (`qp_cost.full_cost`, `qp_cost.full_dynamics`,
  `qp_tick.tick` for the constraint rows and the distribution term): the arrays the
  Python builder made before, for ProxQP and the qpsolvers backends (and the fallback
  of the reduced form).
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

  The contact-force term (`qp_tick._force_cost`, per tick) adds its Hl, gl to the
  lambda block of every level's cost. After a lock each row's bounds are widened to hold at the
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

Status codes (`qp_tick.tick`; the first entry of `first` and `next_level`): 0 ok; 2 the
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

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from wbc.compiled import jit
from wbc.kernels.dense import (
    cholesky,
    fast,
    householder,
    lower_solve,
    product,
    row_norm_max,
    upper_solve,
)
from wbc.kernels.memory import f64 as _v
from wbc.kernels.memory import f64_2d as _m
from wbc.kernels.memory import i32 as _i32
from wbc.kernels.memory import i64 as _iv
from wbc.kernels.qp_cost import _torque_cost
from wbc.kernels.qp_table import (
    _B,
    _BUFW,
    _F,
    _G,
    _I,
    _R1,
    _R2,
    _RW,
    _TAB,
    _W2,
    A_BL,
    A_BU,
    A_CV,
    A_CY,
    A_FN,
    A_GD,
    A_GL,
    A_GV,
    A_HD,
    A_HID,
    A_HL,
    A_L,
    A_LAM,
    A_LY,
    A_PAR,
    A_PROB,
    A_RES,
    A_ROWS,
    A_RS,
    A_S3,
    A_SENSE,
    A_SET,
    A_T,
    A_T0,
    A_UY,
    A_VV,
    A_WARM,
    A_X,
    A_XV,
    A_Y0,
    A_YS,
    A_Z,
    ACTIVE,
    DAQP_INF,
    EXTERNAL,
    FIXED_ROW_VIOLATED,
    FORCE_NONE,
    LOWER,
    NOT_CONVEX,
    OK,
    P_CONV,
    P_EPSL,
    P_EPSQ,
    P_EPST,
    P_FEAS,
    P_PTOL,
    P_RANK,
    PARAM_SIZE,
    REFINE,
    T_CAFF,
    T_CBIAS,
    T_CE,
    T_CROUTE,
    T_CVD,
    T_CVRAW,
    T_DIST,
    T_FREG,
    T_K,
    T_LEVELS,
    T_MK,
    T_MR,
    T_NA,
    T_NV,
    T_NX,
    T_NY,
    T_NZ,
    T_OV,
    T_ZID,
)
from wbc.kernels.qp_tick import _tick, _tick_reduced
from wbc.kernels.rows import builtin_rows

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


@fast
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
                hi, rr_ = H[i, :nv], R[row, :nv]  # row views, as in form_q
                for j in range(nv):
                    hi[j] += a * rr_[j]
            g[i] += R[row, i] * rr
    for i in range(nv):
        H[i, i] += epsq


# ---------------------------------------------------------------- reduced form: per level


@fast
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
        # y0: dense products (`product`) on Zc, Z's nz columns made contiguous
        Zc = np.empty((ny, nz))
        for i in range(ny):
            for c in range(nz):
                Zc[i, c] = Z[i, c]
        CW = np.zeros((mr, nz))
        s0 = np.zeros(mr)
        if nz > 0:
            HZ = np.empty((ny, nz))
            product(Hy, Zc, HZ)
            product(Zc.T, HZ, Lw)
            q = np.empty(ny)
            product(Hy, y0, q)
            for i in range(ny):
                q[i] += gy[i]
            product(Zc.T, q, gv)
            if mr > 0:
                product(Cy, Zc, CW)
        if mr > 0:
            product(Cy, y0, s0)
    if nz > 0 and not cholesky(Lw, nz, par[P_CONV]):
        return NOT_CONVEX
    lower_solve(Lw, nz, gv)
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
        ci, wi = Cy[i], CW[i]  # row views, as in form_q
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


@fast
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


@fast
def _w_of_v(tab, nz):  # pragma: no cover - compiled into the kernels
    """w = L^-T v, v the level's solution in the xv buffer."""
    xv = _v(tab[A_XV], nz)
    w = np.empty(nz)
    for c in range(nz):
        w[c] = xv[c]
    if nz > 0:
        upper_solve(_m(tab[A_L], nz, nz), nz, w)
    return w


@fast
def _finish(tab, nz, w):  # pragma: no cover - compiled into the kernels
    """y = y0 + Z w, x = [qdd; T y + t0; lambda] (w = L^-T v, `_w_of_v`)."""
    nv, na, k, ny = tab[T_NV], tab[T_NA], tab[T_K], tab[T_NY]
    Z = _m(tab[A_Z], ny, ny)
    y0 = _v(tab[A_Y0], ny)
    ys = _v(tab[A_YS], ny)
    for i in range(ny):
        zi = Z[i, :nz]  # a row view, as in form_q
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


@fast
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
    _finish(tab, nz, _w_of_v(tab, nz))
    return (flag, iters)


@fast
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
            tol = par[P_RANK] * row_norm_max(L, ml, ny)
            Xt = np.zeros((ml, nz))  # X = (L Z)^T (nz, ml) by its columns: L Z
            for i in range(ml):
                for j in range(ny):
                    a = L[i, j]
                    if a != 0.0:
                        xi, zj = Xt[i], Z[j, :nz]  # row views, as in form_q
                        for c in range(nz):
                            xi[c] += a * zj[c]
            Vt = np.empty((ml, nz))
            Qt = np.empty((nz, nz))
            perm = np.empty(ml, dtype=np.int64)
            beta = np.empty(ml)
            r = householder(Xt, nz, ml, tol, Vt, Qt, perm, beta)
            if r > 0:
                Zn = np.empty((ny, nz - r))  # Z Q[:, r:]
                for i in range(ny):
                    zi = Z[i, :nz]  # row views, as in form_q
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
                    hi, tp = HtT[i], T[p]  # row views, as in form_q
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
            product(T.T, HtT, TH)
            product(T.T, c, tc)
        for i in range(ny):
            hi, th = Hy[i], TH[i]  # row views, as in form_q
            for j in range(ny):
                hi[j] += th[j]
            gy[i] += tc[i]
    return _reduce(tab, par, Hy, gy, Z, y0, nz, ny, mr, lock)


@fast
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
    w = _w_of_v(tab, nz)
    feasible = True
    for i in range(mk):
        ci = Cv[i]  # a row view, as in form_q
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
        _finish(tab, nz, w)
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


@fast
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


@fast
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
