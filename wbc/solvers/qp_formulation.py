"""The QP of `wqp` / `hqp` (see `wbc.solvers.wqp`) filled by the kernels of `wbc.kernels.qp`.

`QpFormulation` keeps, per structure (active contacts, which fix the robot and its
sizes; the constraint list; the number of rows of constraints without `affine`), a
`Workspace`: the preallocated arrays of both forms of the problem and the int64 table
the kernels read them through. For the default backend a tick is one kernel call per
level: `Workspace.begin` and `Workspace.level` only keep their inputs, the backend's
`solve` runs `wbc.kernels.qp.first` (the tick's shared part, the first level and its
DAQP solve) or `next_level` (the lock, the level, its solve). For ProxQP and the
qpsolvers backends `Workspace.tick` fills the shared parts and `Workspace.full_problem`
the full form, into arrays of its own (they outlive the tick, e.g. in NoSolutionFound).

The kernels read the State's numbers in its buffer `buf` (`_buffer_offsets`, checked
against the State's attributes when a Workspace is built; a copy of the attributes
otherwise) and the task rows in the stack's R (`task_rows`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from wbc import checks
from wbc.constraints import AffineRows, Constraint, ConstraintRows, Rows
from wbc.exceptions import InvalidParameterError, SingularStackError, UnknownNameError
from wbc.kernels import qp as kq
from wbc.kernels import qp_cost as kc
from wbc.kernels import qp_table as kt
from wbc.kernels import qp_tick as ktick
from wbc.kernels.rows import builtin_rows
from wbc.model import State
from wbc.solvers.base import Weighted, torque_quadratic
from wbc.solvers.qp_backends import QpProblem
from wbc.stack import Stack

try:  # the columns of the stacked task rows R (`wbc.stack.StackEquations.R`)
    from wbc import program as _program

    COLUMNS = (_program.E, _program.BIAS, _program.A_FF, _program.V_D, _program.EXTRA)
except (ImportError, AttributeError):  # pragma: no cover - a stack without R
    COLUMNS = (0, 1, 2, 4, 5)
_EMPTY = checks.readonly(np.zeros(0))
#: no built-in rows left to fill (`task_rows`)
NO_GROUPS = np.zeros((0, 4), dtype=np.int64)


_FAILURES = {
    kt.INCONSISTENT: "the equality constraints are inconsistent",
    kt.NOT_CONVEX: "the reduced Hessian is not positive definite (no unique solution)",
    kt.FIXED_ROW_VIOLATED: "a constraint that the equalities fix is violated",
}


def task_rows(eqs: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(R, Kp, Kd, groups) of the stack equations: their rows R = [J | e | bias | a_ff |
    f_ff | v_d] with the PD gains per row (the kernels evaluate acc_ref = a_ff - Kp e -
    Kd (J v - v_d) themselves) and the table of the built-in tasks' rows the kernel is
    to fill (`StackEquations.builtin`, from `Stack.begin`); for equations without R, an
    R with a_ff = acc_ref and zero gains."""
    lay = getattr(eqs, "_lay", None)
    R = getattr(eqs, "R", None)
    kp, kd = getattr(lay, "kp", None), getattr(lay, "kd", None)
    if R is not None and kp is not None and kd is not None and kp.shape == (R.shape[0],):
        return R, kp, kd, getattr(eqs, "builtin", NO_GROUPS)
    J = eqs.J
    m, nv = J.shape
    _, cb, ca, _, extra = COLUMNS
    R = np.zeros((m, nv + extra))
    R[:, :nv] = J
    R[:, nv + cb] = eqs.bias
    R[:, nv + ca] = eqs.acc_ref
    zero = np.zeros(m)
    return R, zero, zero, NO_GROUPS


def _regularization(value: float | Sequence[float]) -> np.ndarray:
    # One value regularizes qdd only: eps on tau or lambda would bias the distribution.
    try:
        r = np.array([value, 0.0, 0.0] if np.ndim(value) == 0 else value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        r = np.full(1, np.nan)
    if r.shape != (3,) or not np.all(np.isfinite(r)) or np.any(r < 0):
        raise InvalidParameterError(
            f"regularization must be >= 0, one value (qdd) or (qdd, tau, lambda), got {value!r}"
        )
    return r


class _Dense:
    """W of `torque_quadratic` as a dense (na, na) array, cached per W (W is cached per
    set of torque equations, so its identity is stable from tick to tick)."""

    def __init__(self) -> None:
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._zeros: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def __call__(self, W: np.ndarray | None, Wt: np.ndarray | None, na: int) -> tuple:
        """(W dense, W tau_d, kind): kind 0 without torque tasks (zeros passed)."""
        if W is None:
            z = self._zeros.get(na)
            if z is None:
                z = self._zeros[na] = (np.zeros((na, na)), np.zeros(na))
            return z[0], z[1], 0
        hit = self._cache.get(id(W))
        if hit is None or hit[0] is not W:
            if len(self._cache) >= 64:
                self._cache.clear()
            dense = np.diag(W) if W.ndim == 1 else np.ascontiguousarray(W, dtype=float)
            hit = self._cache[id(W)] = (W, dense)
        return hit[1], Wt, 1


def _evaluate(blk: AffineRows, state: State) -> Rows:
    """D x + K (A_F x + b_F) in [lo, hi] as plain rows (F of an active contact)."""
    C = np.zeros((blk.lo.shape[0], state.nx)) if blk.D is None else np.array(blk.D, float)
    lo, hi = np.array(blk.lo, float), np.array(blk.hi, float)
    if blk.contact is not None:
        A, b = state.force_map(blk.contact)
        C += blk.K @ A
        Kb = blk.K @ b
        lo, hi = lo - Kb, hi - Kb
    return C, lo, hi


class RowPlan:
    """A constraint list's rows for one set of active contacts, in `ConstraintRows`'
    order: the rows that do not depend on the state, the base contact's (D x + K F with
    F its momentum balance, mapped per tick by the kernel), then the constraints
    without `affine` (evaluated per tick)."""

    def __init__(self, constraints: Sequence[Constraint], state: State) -> None:
        self.constraints = tuple(constraints)  # keeps the ids of the cache key alive
        nx = state.nx
        base = state.base_contact
        base_name = base.frame if base is not None else None
        fixed: list[Rows] = []
        based: list[AffineRows] = []
        self.generic: list[Constraint] = []
        fixed_labels: list[str] = []
        based_labels: list[str] = []
        for c in constraints:
            blocks = c.affine(state)
            if blocks is None:
                self.generic.append(c)
                continue
            for blk in blocks:
                where = "" if blk.contact is None else f"{blk.contact}: "
                labels = [f"{c.name}[{where}row {j}]" for j in range(blk.lo.shape[0])]
                if blk.contact is not None and blk.contact == base_name:
                    based.append(blk)
                    based_labels += labels
                else:
                    fixed.append(_evaluate(blk, state))
                    fixed_labels += labels
        self._labels = fixed_labels + based_labels
        self.mf = sum(r[0].shape[0] for r in fixed)
        self.mb = sum(b.lo.shape[0] for b in based)
        parts = fixed + [
            (np.zeros((b.lo.shape[0], nx)) if b.D is None else np.array(b.D, float),
             np.array(b.lo, float), np.array(b.hi, float))
            for b in based
        ]  # fmt: skip
        m0 = self.mf + self.mb
        self.C0 = np.ascontiguousarray(np.concatenate([p[0] for p in parts])) if m0 else (
            np.zeros((0, nx)))  # fmt: skip
        self.lo0 = np.concatenate([p[1] for p in parts]) if m0 else np.zeros(0)
        self.hi0 = np.concatenate([p[2] for p in parts]) if m0 else np.zeros(0)
        if based:
            self.K = np.ascontiguousarray(np.vstack([b.K for b in based]), dtype=float)
            self.bd = base.dim
            self.sel = np.array(base.axes, dtype=np.int64)
            self.mg = state.mass * np.asarray(state.gravity, float)[list(base.axes)]
            A, _ = state.force_map(base.frame)  # its lambda block is constant
            self.A0 = np.ascontiguousarray(A[:, state.nv + state.na :], dtype=float)
        else:
            self.K = np.zeros((0, 1))
            self.bd = 0
            self.sel = np.zeros(1, dtype=np.int64)
            self.mg = np.zeros(1)
            self.A0 = np.zeros((1, max(state.nk, 1)))

    def labels(self, state: State) -> list[str]:
        """A name per row, in the rows' order: "constraint[contact: row j]" (for error
        messages; the generic constraints' rows counted at `state`)."""
        out = list(self._labels)
        for c in self.generic:
            out += [f"{c.name}[row {j}]" for j in range(c.rows(state)[0].shape[0])]
        return out

    def generic_rows(self, state: State) -> Rows:
        """The rows of the constraints without `affine` at `state`."""
        nx = state.nx
        rows = [c.rows(state) for c in self.generic]
        rows = [r for r in rows if r[0].shape[0]]
        if not rows:
            return np.zeros((0, nx)), _EMPTY, _EMPTY
        if len(rows) == 1:  # the common case (e.g. JointLimits): no concatenation
            C, lo, hi = rows[0]
            return (
                np.ascontiguousarray(C, dtype=float),
                np.asarray(lo, float),
                np.asarray(hi, float),
            )
        C = np.ascontiguousarray(np.concatenate([r[0] for r in rows]), dtype=float)
        lo = np.concatenate([np.asarray(r[1], float) for r in rows])
        hi = np.concatenate([np.asarray(r[2], float) for r in rows])
        return C, lo, hi


def _actuation_terms(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """S^+ (na, nv) and U (nv, nv - na), an orthonormal basis of the complement of
    range(S), for an S of full column rank (InvalidParameterError otherwise). For a
    selection (S's nonzero rows are I, as S = [0; I] of a floating base) both are exact
    selections too, S^T and the unactuated unit columns: the kernels then copy rows
    instead of multiplying (`wbc.kernels.dense.selection`)."""
    nv, na = S.shape
    u, sv, _ = np.linalg.svd(S)
    if na and sv[-1] <= 1e-12 * sv[0]:
        raise InvalidParameterError(
            f"the QP solvers need an actuation S of full column rank; S ({nv}, {na}) has "
            f"singular values {sv.tolist()}"
        )
    rows = np.flatnonzero(S.any(axis=1))
    if np.array_equal(S[rows], np.eye(na)):
        U = np.eye(nv)[:, np.setdiff1d(np.arange(nv), rows)]
        return np.ascontiguousarray(S.T, dtype=float), np.ascontiguousarray(U)
    Sp = np.ascontiguousarray(np.linalg.pinv(S))
    return Sp, np.ascontiguousarray(u[:, na:])


def _buffer_offsets(state: State) -> tuple | None:
    """Where M, h, J_com, Jcom_dot v, v and each contact row of Jc, Jc_dot v lie in the
    State's buffer `buf` (`wbc.model.StateLayout`, the contacts' frame blocks of
    `ContactSet.kernel_table`), checked against the State's attributes; None when the
    State has no such buffer or it does not match (the attributes are then copied)."""
    try:
        buf, lay, cints = state.buf, state.layout, state.contact_set.kernel_table
        nv = state.nv
        offs = (lay.M.start, lay.h.start, lay.J_com.start, lay.com_drift.start, lay.v.start)
        jrow, drow = [], []
        for row in np.asarray(cints):
            o, dim = int(row[0]), int(row[1])
            for a in row[2 : 2 + dim]:
                jrow.append(o + 12 + int(a) * nv)
                drow.append(o + 12 + 6 * nv + int(a))
        buf = np.asarray(buf)
        ok = (
            buf.dtype == np.float64 and buf.ndim == 1 and buf.flags.c_contiguous
            and np.array_equal(buf[offs[0] : offs[0] + nv * nv].reshape(nv, nv), state.M)
            and np.array_equal(buf[offs[1] : offs[1] + nv], state.h)
            and np.array_equal(buf[offs[2] : offs[2] + 3 * nv].reshape(3, nv), state.J_com)
            and np.array_equal(buf[offs[3] : offs[3] + 3], state.com_drift)
            and np.array_equal(buf[offs[4] : offs[4] + nv], state.v)
            and len(jrow) == state.nk
            and all(np.array_equal(buf[o : o + nv], r) for o, r in zip(jrow, state.Jc, strict=True))
            and np.array_equal(buf[drow], state.contact_drift)
        )  # fmt: skip
    except (AttributeError, TypeError, ValueError, IndexError):
        return None
    return (*offs, np.array(jrow, dtype=np.int64), np.array(drow, dtype=np.int64)) if ok else None


class Workspace:
    """The arrays of one problem structure and the kernels' table (`wbc.kernels.qp`).

    Built for a State's sizes, active contacts and actuation, a row plan and the number
    of generic rows; `backend` gives DAQP's settings struct and its C entry (0: DAQP
    is called from Python)."""

    SLOTS = 8  # levels that keep a warm-start active set

    def __init__(
        self,
        formulation: QpFormulation,
        plan: RowPlan,
        mg: int,
        state: State,
        backend: Any = None,
    ) -> None:
        import ctypes

        from wbc.solvers import qp_backends as qb

        nv, na, k = state.nv, state.na, state.nk
        ny, nx = nv + k, nv + na + k
        self.nv, self.na, self.k, self.ny, self.nx = nv, na, k, ny, nx
        S = state.actuation
        full = na == nv  # RobotModel: then S = I
        mr = plan.mf + plan.mb + mg
        self.mr, self.plan, self.mg = mr, plan, mg
        self.full_actuation = full
        neq = k + (nv - na)
        if full:
            Sp, U = np.zeros((1, 1)), np.zeros((1, 1))
        else:
            Sp, U = _actuation_terms(S)
            U = U if U.size else np.zeros((1, 1))
        # the distribution term needs independent contact rows: a surface contact's
        # corners have rank 6 in 12 rows, the contact-force term chooses their forces
        dist = bool(formulation.distribution and full and not state.contact_set.surfaces)
        eps = formulation.eps
        par = np.zeros(kt.PARAM_SIZE)
        par[kt.P_EPSQ], par[kt.P_EPST], par[kt.P_EPSL] = eps
        par[kt.P_RHO] = formulation.distribution
        par[kt.P_MASS] = state.mass
        params = getattr(backend, "params", None) or {
            "rank_tol": 1e-10, "convexity_tol": 1e-14, "feasibility_tol": 1e-8,
            "primal_tol": 1e-9,
        }  # fmt: skip
        par[kt.P_RANK] = params["rank_tol"]
        par[kt.P_CONV] = params["convexity_tol"]
        par[kt.P_FEAS] = params["feasibility_tol"]
        par[kt.P_PTOL] = params["primal_tol"]
        m1 = max(mr, 1)
        z = np.zeros
        # the State's numbers: read in its buffer, or (no usable buffer) in a copy of
        # its attributes laid out as M, h, J_com, Jcom_dot v, Jc, Jc_dot v
        found = _buffer_offsets(state)
        self.from_buffer = found is not None
        if found is None:
            o = np.cumsum([0, nv * nv, nv, 3 * nv, 3, nv, k * nv])
            found = (*o[:5], o[5] + nv * np.arange(k), o[6] + np.arange(k))
        oM, oH, oJ, oC, oV, jrow, drow = found
        jrow = np.array(jrow, dtype=np.int64) if k else z(1, dtype=np.int64)
        drow = np.array(drow, dtype=np.int64) if k else z(1, dtype=np.int64)
        self.arrays = a = {
            "par": par, "C0": plan.C0 if plan.C0.size else z((1, 1)),
            "lo0": plan.lo0 if plan.lo0.size else z(1), "hi0": plan.hi0 if plan.hi0.size else z(1),
            "K": plan.K, "sel": plan.sel, "mg": plan.mg, "A0": plan.A0, "Sp": Sp, "U": U,
            "T": z((na, ny)), "t0": z(na), "Hd": z((na, na)), "gd": z(na),
            "Cx": z((m1, nx)), "lx": z(m1), "ux": z(m1), "Cy": z((m1, ny)), "ly": z(m1),
            "uy": z(m1), "Z": z((ny, ny)), "y0": z(ny), "ys": z(ny), "L": z(ny * ny + 1),
            "gv": z(ny + 1), "Cv": z(m1 * ny + 1), "bu": z(m1), "bl": z(m1),
            "sense": z(m1, dtype=np.int32), "Hid": z(ny * ny + 1), "xv": z(ny + 1),
            "lam": z(m1), "x": z(nx), "rows": z(m1, dtype=np.int64),
            "warm": z(self.SLOTS * m1, dtype=np.int32), "s1": z(max(k * k, 1)),
            "s2": z(max(k * na, 1)), "s3": z(ny * ny + 1), "Cg": z((max(mg, 1), nx)),
            "lg": z(max(mg, 1)), "ug": z(max(mg, 1)), "jrow": jrow, "drow": drow,
            "Jcs": z((max(k, 1), nv)), "drs": z(max(k, 1)), "vv": z(nv),
            "Hl": z((max(k, 1), max(k, 1))), "gl": z(max(k, 1)), "wl": z(max(k, 1)),
            "lref": z(max(k, 1)), "rs": z(m1),
        }  # fmt: skip
        for name, arr in a.items():
            if not arr.flags.c_contiguous:
                a[name] = np.ascontiguousarray(arr)
        # DAQP's structs: the problem and the result point to this workspace's buffers
        self._prob = qb.DaqpProblemStruct(
            0, 0, 0, *(a[n].ctypes.data for n in ("Hid", "gv", "Cv", "bu", "bl", "sense")),
            None, 0, 0,
        )  # fmt: skip
        self._res = qb.DaqpResultStruct(a["xv"].ctypes.data, a["lam"].ctypes.data)
        fn = getattr(backend, "function", 0) or 0
        settings = backend.settings_address if hasattr(backend, "settings_address") else 0
        tab = np.zeros(kt.TABLE_SIZE, dtype=np.int64)
        ints = {
            kt.T_NV: nv, kt.T_NA: na, kt.T_K: k, kt.T_NY: ny, kt.T_NX: nx, kt.T_MR: mr,
            kt.T_MF: plan.mf, kt.T_MB: plan.mb, kt.T_BD: plan.bd, kt.T_MG: mg,
            kt.T_NEQ: neq, kt.T_FULL: int(full), kt.T_DIST: int(dist), kt.T_NZ: ny,
            kt.T_LEVELS: self.SLOTS, kt.T_CROUTE: int(fn != 0), kt.T_OM: oM, kt.T_OH: oH,
            kt.T_OJCOM: oJ, kt.T_OCD: oC, kt.T_OV: oV, kt.T_CE: COLUMNS[0],
            kt.T_CBIAS: COLUMNS[1], kt.T_CAFF: COLUMNS[2], kt.T_CVD: COLUMNS[3],
        }  # fmt: skip
        for i, v in ints.items():
            tab[i] = v
        order = {
            kt.A_PAR: "par", kt.A_C0: "C0", kt.A_LO0: "lo0", kt.A_HI0: "hi0", kt.A_K: "K",
            kt.A_BSEL: "sel", kt.A_BMG: "mg", kt.A_A0L: "A0", kt.A_SP: "Sp", kt.A_U: "U",
            kt.A_T: "T", kt.A_T0: "t0", kt.A_HD: "Hd", kt.A_GD: "gd", kt.A_CX: "Cx",
            kt.A_LX: "lx", kt.A_UX: "ux", kt.A_CY: "Cy", kt.A_LY: "ly", kt.A_UY: "uy",
            kt.A_Z: "Z", kt.A_Y0: "y0", kt.A_YS: "ys", kt.A_L: "L", kt.A_GV: "gv",
            kt.A_CV: "Cv", kt.A_BU: "bu", kt.A_BL: "bl", kt.A_SENSE: "sense",
            kt.A_HID: "Hid", kt.A_XV: "xv", kt.A_LAM: "lam", kt.A_X: "x",
            kt.A_ROWS: "rows", kt.A_WARM: "warm", kt.A_S1: "s1", kt.A_S2: "s2",
            kt.A_S3: "s3", kt.A_CG: "Cg", kt.A_LG: "lg", kt.A_UG: "ug",
            kt.A_JROW: "jrow", kt.A_DROW: "drow", kt.A_JCS: "Jcs", kt.A_DRS: "drs",
            kt.A_VV: "vv", kt.A_HL: "Hl", kt.A_GL: "gl", kt.A_WL: "wl",
            kt.A_LREF: "lref", kt.A_RS: "rs",
        }  # fmt: skip
        for i, name in order.items():
            tab[i] = a[name].ctypes.data
        tab[kt.A_PROB] = ctypes.addressof(self._prob)
        tab[kt.A_RES] = ctypes.addressof(self._res)
        tab[kt.A_SET] = settings
        tab[kt.A_FN] = fn
        self.tab = tab
        self.x = a["x"]
        self._S = S
        self.eps = eps
        self.dist = dist
        self.formulation = formulation
        self._contact_set = state.contact_set
        self._force_version = -1  # `_force_terms` fills wl, lref and the mode
        # the prepared level (what `DaqpBackend.solve` reads)
        self.failure: str | None = None
        self.slot = 0
        self.locks: list[tuple] = []
        self.state: State | None = None
        self._cost: tuple | None = None
        self._lock: tuple | None = None
        self._dist: tuple | None = None
        self._tick_failed = False

    # -------------------------------------------------- per tick
    def buffer(self, state: State) -> np.ndarray:
        """The array the kernels read the State's numbers from (`_buffer_offsets`)."""
        if self.from_buffer:
            return state.buf
        parts = (state.M, state.h, state.J_com, state.com_drift, state.v, state.Jc,
                 state.contact_drift)  # fmt: skip
        return np.concatenate([np.asarray(a, dtype=float).ravel() for a in parts])

    def _force_terms(self) -> None:
        """The contact-force term's mode, weights and references from the formulation
        (`QpFormulation.force_terms`), when they changed."""
        f = self.formulation
        if self._force_version == f.force_version:
            return
        mode, w, ref = f.force_terms(self._contact_set, self.full_actuation)
        a = self.arrays
        if self.k:
            a["wl"][: self.k] = w
            a["lref"][: self.k] = ref
        self.tab[kt.T_FREG] = mode if self.k else kt.FORCE_NONE
        self._force_version = f.force_version

    def _load(self, state: State, generic: Rows) -> None:
        if self._force_version != self.formulation.force_version:
            self._force_terms()
        self.state = state
        self.locks = []
        self.failure = None
        if self.mg:
            a = self.arrays
            a["Cg"][:], a["lg"][:], a["ug"][:] = generic

    def begin(self, state: State, W: np.ndarray, Wt: np.ndarray, wkind: int,
              generic: Rows) -> None:  # fmt: skip
        """Start a tick of the reduced form: the State, the whole stack's torque tasks
        (W dense, W tau_d, kind: the distribution term) and the generic rows. The
        kernels run when the first level is solved (`solve`: one call)."""
        self._load(state, generic)
        self._dist = (W, Wt, wkind)
        self._tick_failed = False

    def tick(self, state: State, W: np.ndarray, Wt: np.ndarray, wkind: int,
             generic: Rows) -> None:  # fmt: skip
        """Run `wbc.kernels.qp_tick.tick` now (the full form's shared parts: constraint rows,
        distribution term); SingularStackError when Jc Jc^T is singular."""
        self._load(state, generic)
        status = ktick.tick(self.tab, self.buffer(state), W, Wt, wkind)
        if status == kt.SINGULAR_CONTACTS:
            raise SingularStackError("Jc Jc^T is singular or not positive definite")
        self.failure = _FAILURES.get(status) if status else None

    def level(
        self, slot: int, R: np.ndarray, kp: np.ndarray, kd: np.ndarray, w: Any, r0: int,
        r1: int, W: np.ndarray, Wt: np.ndarray, wkind: int, lock: tuple | None = None,
        groups: np.ndarray = NO_GROUPS,
    ) -> Workspace:  # fmt: skip
        """Set level `slot`: the task rows r0:r1 of R with their PD gains (`task_rows`)
        and the row weights w (an array over all rows, or one float), and the level's
        torque tasks (W dense, W tau_d, kind); `lock` = (rows start, stop, Jt, x) of the
        previous level, locked first; `groups`: the built-in rows of R still to fill
        (the first level's, `task_rows`). Returns self, the problem for the backend."""
        wv, ws = (_EMPTY, w) if type(w) is float else (w, 0.0)
        self.slot = slot
        self._groups = groups
        self._cost = (R, kp, kd, wv, ws, r0, r1, W, Wt, wkind)
        self._lock = lock
        if lock is not None:
            self.locks.append(lock)
        return self

    def solve(self, warm: bool, options: dict) -> tuple[int, int]:
        """The set level by the kernels (`first` for the tick's first level, `next_level`
        after a lock), DAQP included: (DAQP's exit flag, iterations), x in `self.x`.
        Exit flag 0: the reduced form failed before DAQP (`failure` says why)."""
        if self._tick_failed:
            return 0, 0
        R, kp, kd, wv, ws, r0, r1, W, Wt, wk = self._cost
        lock = self._lock
        if lock is None:
            Wd, Wtd, dk = self._dist
            buf, groups = self._kernel_input(R, self._groups)
            status, flag, iters = kq.first(self.tab, buf, R, groups, kp, kd, wv, ws, r0, r1,
                                           Wd, Wtd, dk, W, Wt, wk, self.slot, warm)  # fmt: skip
        else:
            status, flag, iters = kq.next_level(self.tab, R, kp, kd, wv, ws, r0, r1, W, Wt,
                                                wk, lock[0], lock[1], lock[2], self.slot,
                                                warm)  # fmt: skip
        if status:
            if status == kt.SINGULAR_CONTACTS:
                raise SingularStackError("Jc Jc^T is singular or not positive definite")
            self.failure = _FAILURES.get(status, f"status {status}")
            # a failed tick leaves no null-space basis: its levels all go to the fallback
            self._tick_failed = lock is None and status == kt.INCONSISTENT
            return 0, 0
        if flag == kt.EXTERNAL:
            flag, iters = self._python_daqp(options)
        return flag, iters

    def _kernel_input(self, R: np.ndarray, groups: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the buffer the kernel reads, the row groups it still fills): the State's own
        buffer, or a copy of its numbers after filling the built-in rows from it."""
        st = self.state
        if self.from_buffer:
            return st.buf, groups
        builtin_rows(st.buf, R, groups)
        return self.buffer(st), NO_GROUPS

    def solve_levels(
        self, R: np.ndarray, kp: np.ndarray, kd: np.ndarray, w: Any, groups: np.ndarray,
        table: tuple[np.ndarray, tuple], warm: bool,
    ) -> tuple[np.ndarray, str, int] | None:  # fmt: skip
        """Every level of hqp in one kernel call (`wbc.kernels.qp.levels`, after
        `begin`; `table`: its level table and the arrays it points to): (x, "solved",
        iterations), or None when a level needs `level` and `solve` one at a time (a
        failure before or in DAQP, which they hand to the fallback; DAQP called from
        Python). The rows of R are filled either way."""
        st = self.state
        if not self.tab[kt.T_CROUTE]:
            builtin_rows(st.buf, R, groups)
            return None
        buf, groups = self._kernel_input(R, groups)
        Wd, Wtd, dk = self._dist
        wv, ws = (_EMPTY, w) if type(w) is float else (w, 0.0)
        ltab = table[0]
        X = np.empty((ltab.shape[0], self.nx))
        _, _, iterations, done = kq.levels(self.tab, buf, R, groups, kp, kd, wv, ws,
                                           Wd, Wtd, dk, ltab, warm, X)  # fmt: skip
        if done < ltab.shape[0]:
            return None
        self.x[:] = X[-1]
        return X[-1], "solved", int(iterations)

    def _python_daqp(self, options: dict) -> tuple[int, int]:
        import daqp

        tab, a = self.tab, self.arrays
        nz, mk = int(tab[kt.T_NZ]), int(tab[kt.T_MK])
        iterations = 0
        for attempt in range(1 + kt.REFINE):  # as the kernel's C route (`kq._solve`)
            x, _, flag, info = daqp.solve(
                a["Hid"][: nz * nz].reshape(nz, nz), a["gv"][:nz],
                a["Cv"][: mk * nz].reshape(mk, nz), a["bu"][:mk], a["bl"][:mk],
                a["sense"][:mk].copy(), **options,
            )  # fmt: skip
            iterations += int(info["iterations"])
            if flag > 0:
                a["xv"][:nz] = x
                a["lam"][:mk] = info["lam"][:mk]
            if flag != 1 or attempt == kt.REFINE or not kq.hold_violated(tab):
                break
        return kq.finish(tab, self.slot, int(flag), iterations)

    def solution(self) -> np.ndarray:
        """The level's x = [qdd; tau; lambda] (a copy)."""
        return self.x.copy()

    def adopt(self, x: np.ndarray) -> None:
        """Take x (from the fallback) as the level's solution, for the next lock."""
        ys = self.arrays["ys"]
        ys[: self.nv] = x[: self.nv]
        ys[self.nv :] = x[self.nv + self.na :]
        self.x[:] = x

    def full(self) -> QpProblem:
        """The prepared level as the full form (own arrays), for the fallback and errors."""
        R, kp, kd, wv, ws, r0, r1, W, Wt, wk = self._cost
        nv, (ce, cb, ca, cv, _) = self.nv, COLUMNS
        J = R[:, :nv]
        acc_ref = R[:, nv + ca] - kp * R[:, nv + ce] - kd * (J.dot(self.state.v) - R[:, nv + cv])
        cost = (J, R[:, nv + cb], acc_ref, wv, ws, r0, r1, W, Wt, wk)
        return self.full_problem(self.state, cost, self.locks)

    # -------------------------------------------------- the full form
    @staticmethod
    def cost(J: np.ndarray, bias: np.ndarray, acc_ref: np.ndarray, w: Any, r0: int, r1: int,
             W: np.ndarray, Wt: np.ndarray, wkind: int) -> tuple:  # fmt: skip
        """A level's cost in `full_problem`'s form."""
        wv, ws = (_EMPTY, w) if type(w) is float else (w, 0.0)
        return (J, bias, acc_ref, wv, ws, r0, r1, W, Wt, wkind)

    def full_problem(self, state: State, cost: tuple, locks: Sequence[tuple] = ()) -> QpProblem:
        """The full form at `state` (after `tick`) with its own arrays: the level cost
        `cost` = (J, bias, acc_ref, w, wscalar, r0, r1, W, Wt, wkind), the contact-force
        term, and the locks (rows start, stop, Jt, x of that level) as equalities after
        the dynamics; after a lock the rows are widened to hold at the locked x (as
        the reduced form's, `wbc.kernels.qp._reduce`)."""
        nv, na, k, nx, mr = self.nv, self.na, self.k, self.nx, self.mr
        H, g = np.empty((nx, nx)), np.empty(nx)
        J, bias, acc_ref, wv, ws, r0, r1, W, Wt, wkind = cost
        a = self.arrays
        kc.full_cost(J, bias, acc_ref, wv, ws, r0, r1, W, Wt, wkind, a["Hd"], a["gd"],
                     self.dist and k > 0, self.eps, H, g)  # fmt: skip
        nl = sum((r1_ - r0_) + Jt.shape[0] for r0_, r1_, Jt, _ in locks)
        A, b = np.zeros((nv + k + nl, nx)), np.empty(nv + k + nl)
        kc.full_dynamics(state.M, self._S, state.h, state.Jc, state.contact_drift, A, b)
        row = nv + k
        for r0_, r1_, Jt, x in locks:
            m = r1_ - r0_
            A[row : row + m, :nv] = J[r0_:r1_]
            A[row + m : row + m + Jt.shape[0], nv : nv + na] = Jt
            n = m + Jt.shape[0]
            b[row : row + n] = A[row : row + n].dot(x)
            row += n
        if self.tab[kt.T_FREG] != kt.FORCE_NONE and k:
            H[nv + na :, nv + na :] += a["Hl"][:k, :k]
            g[nv + na :] += a["gl"][:k]
        C, lo, hi = a["Cx"][:mr].copy(), a["lx"][:mr].copy(), a["ux"][:mr].copy()
        if locks:  # the rows widened to hold at the previous level's x (`kq._reduce`)
            at = C.dot(locks[-1][3])
            np.minimum(lo, at, out=lo)
            np.maximum(hi, at, out=hi)
        return QpProblem(H, g, A, b, C, lo, hi)


class _NoJt(dict):
    def __missing__(self, na: int) -> np.ndarray:
        v = self[na] = checks.readonly(np.zeros((0, na)))
        return v


_NO_JT = _NoJt()


#: the contact-force term's default weight (`wbc.solvers.wqp`), TSID's w_forceRef of its
#: Talos demos (exercizes/talos_conf.py); [1 / N^2 in the units of a task row^2]
FORCE_WEIGHT = 1e-5


class QpFormulation:
    """Builds the QP of `wbc.solvers.wqp` at a State (kernels of `wbc.kernels.qp`).

    Workspaces (arrays and kernel tables) are kept per structure: active contacts,
    actuation, constraint list (`RowPlan`, built once per set of active contacts) and
    the number of rows of the constraints without `affine`.

    Args:
        regularization: eps for (qdd, tau, lambda), or one value for qdd.
        distribution: rho of the contact-distribution term (0 to leave it out).
        force_regularization: the weight of the contact-force term (`wbc.solvers.wqp`),
            >= 0; None: FORCE_WEIGHT where it is needed (an under-actuated robot, or
            surface contacts), 0 elsewhere.
    """

    def __init__(
        self,
        regularization: float | Sequence[float] = (1e-10, 0.0, 0.0),
        distribution: float = 1e-4,
        force_regularization: float | None = None,
    ) -> None:
        self.eps = _regularization(regularization)
        self.distribution = checks.nonnegative("distribution", distribution)
        self.force_weight = (
            None if force_regularization is None
            else checks.nonnegative("force_regularization", force_regularization)
        )  # fmt: skip
        #: per contact name: (reference, weight or None); `set_force_reference`
        self.force_references: dict[str, tuple[np.ndarray | None, float | None]] = {}
        self.force_version = 0  # bumped by every change: the workspaces refresh
        self.constraint_rows = ConstraintRows()
        self.dense = _Dense()
        # key -> [RowPlan, {generic rows: Workspace}, (Workspace, rows) without generic rows]
        self._workspaces: dict[tuple, list] = {}

    # -------------------------------------------------- the contact-force term
    def set_force_reference(
        self, contact: str, force: Any = None, weight: float | None = None
    ) -> None:
        """Set the reference (and optionally the weight) of one contact's forces in the
        contact-force term; force None clears the reference (back to 0).

        Args:
            contact: a declared contact (checked at the next solve: UnknownNameError
                with close matches).
            force: world axes [N]: a point contact's (dim,) along its axes; a surface
                contact's net force (3,) (shared equally by its corners: the CoP at the
                centre) or its corner forces (4, 3) (`wbc.contacts.corner_forces`).
            weight: this contact's weight (>= 0); None: the formulation's.
        """
        name = checks.text("contact", contact)
        ref = None
        if force is not None:
            ref = np.asarray(checks.array("force", force, (None,) * np.ndim(force)), float)
            if ref.ndim not in (1, 2) or (ref.ndim == 2 and ref.shape != (4, 3)):
                raise InvalidParameterError(
                    f"force of {name!r} must be (dim,) or (4, 3) [N], got shape {ref.shape}"
                )
        w = None if weight is None else checks.nonnegative("weight", weight)
        self.force_references[name] = (ref, w)
        self.force_version += 1

    def force_terms(self, cs: Any, full: bool) -> tuple[int, np.ndarray, np.ndarray]:
        """(kernel mode, weights (k,), references (k,)) of the contact-force term for
        the active contacts `cs` (a ContactSet): FORCE_INTERNAL for an under-actuated
        robot, FORCE_ALL for a fully actuated one, FORCE_NONE when no weight is > 0.
        The default weight (`force_weight` None) is FORCE_WEIGHT where the forces are
        not otherwise decided (under-actuation, or surface contacts, which leave out
        the distribution term), else 0."""
        k = cs.k
        default = self.force_weight
        if default is None:
            default = FORCE_WEIGHT if (not full or cs.surfaces) else 0.0
        w, ref = np.full(k, default), np.zeros(k)
        robot_contacts = None
        for name, (force, weight) in self.force_references.items():
            if robot_contacts is None:
                robot_contacts = set(cs.known)
            if name not in robot_contacts:
                raise UnknownNameError("contact", name, sorted(robot_contacts))
            if name in cs.surfaces:
                sl = cs.surfaces[name][1]
                dim = 12
            elif name in cs.offsets:
                sl = cs.offsets[name]
                dim = sl.stop - sl.start
            else:  # not active at this tick
                continue
            if weight is not None:
                w[sl] = weight
            if force is None:
                ref[sl] = 0.0
            elif dim == 12 and force.shape == (3,):
                ref[sl] = np.tile(force / 4.0, 4)
            elif force.size == dim:
                ref[sl] = force.ravel()
            else:
                raise InvalidParameterError(
                    f"the force reference of {name!r} has {force.size} entries, the contact "
                    f"{dim}" + (" (or 3, its net force)" if dim == 12 else "")
                )
        mode = kt.FORCE_NONE if not np.any(w > 0.0) else (
            kt.FORCE_ALL if full else kt.FORCE_INTERNAL)  # fmt: skip
        return mode, w, ref

    # -------------------------------------------------- the hot path
    def workspace(self, stack: Stack, state: State, backend: Any) -> tuple[Workspace, Rows]:
        """The Workspace of this structure, and the generic constraint rows at `state`.

        Keyed by the active contacts (their ContactSet belongs to one robot, so it also
        fixes the sizes and S) and the constraints' identities (built-in constraints
        are immutable); `backend` must be the same for every call (the solver's)."""
        key = (state.contact_set, *map(id, stack.constraints))
        hit = self._workspaces.get(key)
        if hit is None:
            if len(self._workspaces) >= 64:
                self._workspaces.clear()
            plan = RowPlan(stack.constraints, state)
            hit = self._workspaces[key] = [plan, {}, None]
            if not plan.generic:  # one workspace, no rows to evaluate per tick
                rows = _NO_ROWS[state.nx]
                hit[2] = (Workspace(self, plan, 0, state, backend), rows)
                hit[1][0] = hit[2][0]
        if hit[2] is not None:
            return hit[2]
        plan, by_rows, _ = hit
        generic = plan.generic_rows(state)
        mg = generic[0].shape[0]
        ws = by_rows.get(mg)
        if ws is None:
            ws = by_rows[mg] = Workspace(self, plan, mg, state, backend)
        return ws, generic

    # -------------------------------------------------- the full form, piece by piece
    def dynamics(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """Equalities A x = b: the dynamics (2) and the contact constraint (7)."""
        nv, k = state.nv, state.nk
        A, b = np.zeros((nv + k, state.nx)), np.empty(nv + k)
        kc.full_dynamics(state.M, state.actuation, state.h, state.Jc, state.contact_drift,
                         A, b)  # fmt: skip
        return A, b

    def cost(
        self,
        state: State,
        J: np.ndarray,
        r: np.ndarray,
        w: np.ndarray | float,
        torque: Sequence[Weighted],
        distribution: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """H, g of the tasks plus the regularization and the distribution term.

        1/2 x^T H x + g^T x is half the module docstring's cost (same minimizer, and
        no factor 2 to multiply in).

        Args:
            state: the tick's State.
            J, r, w: the stacked acceleration tasks (m, nv), their bias - acc_ref (m,)
                and row weights ((m,), or one float); m may be 0.
            torque: the torque tasks as (equation, stack weight, row weights).
            distribution: (Hd, gd) of `distribution_cost` to add to the torque block, or
                None to derive the term from `torque`.
        """
        na, nx = state.na, state.nx
        W, Wt = torque_quadratic(torque, na)
        if distribution is None:
            distribution = self.distribution_cost(state, W, Wt)
        Wd, Wtd, kind = self.dense(W, Wt, na)
        if distribution is None:
            (Hd, gd), dist = _ZEROS[na], False
        else:
            Hd, gd, dist = np.asarray(distribution[0], float), np.asarray(distribution[1],
                                                                          float), True  # fmt: skip
        J = np.asarray(J, float)
        r = np.asarray(r, float)
        wv, ws = (_EMPTY, float(w)) if np.ndim(w) == 0 else (np.asarray(w, float), 0.0)
        H, g = np.empty((nx, nx)), np.empty(nx)
        zero = np.zeros(J.shape[0])
        kc.full_cost(J, r, zero, wv, ws, 0, J.shape[0], Wd, Wtd, kind, Hd, gd, dist, self.eps,
                     H, g)  # fmt: skip
        return H, g

    def distribution_cost(
        self, state: State, W: np.ndarray | None, Wt: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Hessian and gradient (at tau = 0) of rho ||Pi_W (tau - tau_d)||_W^2, for the
        torque tasks' (W, W tau_d) of `torque_quadratic`; None without contacts (or for
        S != I). Torque tasks that leave a torque unweighted (W singular) give W = I,
        tau_d = 0.
        """
        if not (state.nk and self.distribution and state.na == state.nv):
            return None
        na = state.na
        Wd, Wtd, kind = self.dense(W, Wt, na)
        Hd, gd = np.empty((na, na)), np.empty(na)
        Jc = np.ascontiguousarray(state.Jc, dtype=float)
        if kc.distribution(Jc, Wd, Wtd, kind, self.distribution, Hd, gd) != kt.OK:
            raise SingularStackError("Jc Jc^T is singular or not positive definite")
        return Hd, gd

    def constraints(self, stack: Stack, state: State) -> Rows:
        """The stack's constraint rows (C, l, u) at `state`."""
        return self.constraint_rows(stack.constraints, state)


class _Zeros(dict):
    def __missing__(self, na: int) -> tuple[np.ndarray, np.ndarray]:
        v = self[na] = (checks.readonly(np.zeros((na, na))), checks.readonly(np.zeros(na)))
        return v


_ZEROS = _Zeros()


class _NoRows(dict):
    def __missing__(self, nx: int) -> Rows:
        v = self[nx] = (checks.readonly(np.zeros((0, nx))), _EMPTY, _EMPTY)
        return v


_NO_ROWS = _NoRows()

__all__ = ["QpFormulation", "RowPlan", "Workspace", "task_rows"]
