"""`wqp`: one weighted QP over x = [qdd; tau; lambda].

    min_x  sum_tasks w ||W_r^(1/2) (J qdd + bias - acc_ref)||^2     (torque tasks: J tau)
           + eps_qdd ||qdd||^2 + eps_tau ||tau||^2 + eps_lambda ||lambda||^2
           + rho ||Pi_W (tau - tau_d)||_W^2                         (contact distribution)
           + (lambda - lambda_ref)^T P W_f P (lambda - lambda_ref)  (contact forces)
    s.t.   M qdd + h = S tau + Jc^T lambda                          (dynamics (2))
           Jc qdd = -Jc_dot v                                       (contacts (7))
           lb <= A x <= ub                                          (the stack's constraints)

w is the stack weight of the task, W_r its row `weights`. All levels are flattened into
the one sum: priorities come only from the weights (use `hqp` for strict ones).

Regularization. eps (default 1e-10 on qdd, 0 on tau and lambda) makes the problem
strictly convex where the tasks leave accelerations free; it biases a task that can be
met exactly by ~eps / sigma_min(J)^2 of its scale (~1e-6 on the biped). With active
contacts the tasks fix only Gamma^T tau; the contact-distribution term then picks the
contact forces as the eq. (27) distribution does: Pi_W = Jc^T (Jc W Jc^T)^-1 Jc W is
the W-orthogonal projector onto the torques that contact forces can change, and
(W, tau_d) come from the stack's torque tasks (as in `fl`; W = I, tau_d = 0 without
one; W normalized to mean diagonal 1). The term vanishes at the eq. (27) torque for
any motion, so unlike a torque cost it never pulls the accelerations: without active
inequalities and torque tasks, `wqp` on a square stack gives the `fl` torques and
forces. A torque task itself is a full torque cost w ||tau - tau_d||_W^2 (it trades
torque against the other tasks). Full actuation only; for S != I the term is left out,
and with surface contacts too (their corners' rows are dependent: Jc Jc^T is singular).
S must have full column rank.

Contact forces. Where the dynamics leave contact forces free (an under-actuated robot:
forces in null(U^T Jc^T), U spanning the unactuated directions, exert no force on the
base; two soles' 24 corner forces leave 18 free) the contact-force term picks them:
P is the orthogonal projector onto null(U^T Jc^T) (computed per tick in the kernel,
`wbc.kernels.qp_tick._force_cost`), W_f = diag(w) per force component, lambda_ref the
references (0 by default: the least-norm split). It acts on internal forces only, so it
never changes the accelerations the tasks get (a reference moves the split as far as
internal forces can: the net wrench stays the motion's). Full actuation: P = I (then
the term trades forces against torque tasks only). The default weight FORCE_WEIGHT =
1e-5 (TSID's w_forceRef) applies to under-actuated robots and to surface contacts; else
0 (`force_regularization` sets it; `QpSolver.set_force_reference` a contact's reference
and weight). Without it hqp's first levels (which leave the split free) have no unique
solution, and their split came from ProxQP's fallback, from its warm start.

How it is solved (`wbc.kernels.qp` fills the arrays, `wbc.solvers.qp_backends` solves).
The default backend "daqp" solves the same problem in fewer variables: tau = S^+ (M qdd
+ h - Jc^T lambda) substituted, the equalities eliminated by a null-space basis, the
cost factored by a Cholesky decomposition (so DAQP, an exact active-set solver called
from the kernel, gets the identity as Hessian and never an ill-conditioned one to
refuse), the rows normalized (DAQP would drop rows of squared norm < 1e-11), and a
DAQP answer that leaves a row violated beyond primal_tol (1 + |bound|) in the row's
own units (DAQP tests normalized rows, 1/sqrt(eps) looser along directions only the
regularization weighs) solved again with that row held; the answer is the exact
minimizer to rounding (<= 1.1e-13 relative on the
bench's states, where ProxQP, stopping at eps_abs, was up to 1.1e-8 off in wqp and
7.1e-8 in hqp). A problem that form cannot take goes to ProxQP on the full form before
NoSolutionFound: one DAQP reports infeasible, one whose reduced Hessian has a pivot
below `convexity_tol` (1e-14) of its largest (no unique solution in float64: the first
two levels of hqp on pinocchio's humanoid, condition ~1e16, left to the 1e-10
regularization), one whose equalities are inconsistent.
"proxqp" is proxsuite's dense ProxQP on the full form, built once per problem
structure (sizes and active contacts) and then updated and warm-started from the
previous tick's primal-dual solution. Any other name is a `qpsolvers` backend (osqp,
...; "qpsolvers:NAME" forces that route, e.g. "qpsolvers:proxqp", "qpsolvers:daqp"),
called through `qpsolvers.solve_problem` with the previous x as initial guess (qpsolvers
builds the problem anew each call).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from wbc.exceptions import InfeasibleLevelError, NoSolutionFound
from wbc.kernels import memory
from wbc.model import State
from wbc.solvers.base import Solution, Solver, make_solution, register_solver, torque_quadratic
from wbc.solvers.qp_backends import (
    DEFAULT_BACKEND,
    DaqpBackend,
    ProxqpBackend,
    QpProblem,
    QpsolversBackend,
    available_backends,
    make_backend,
)
from wbc.solvers.qp_formulation import _NO_JT, NO_GROUPS, QpFormulation, task_rows
from wbc.stack import Stack

__all__ = [
    "DaqpBackend",
    "ProxqpBackend",
    "QpFormulation",
    "QpProblem",
    "QpSolver",
    "QpsolversBackend",
    "WeightedQP",
    "available_backends",
    "make_backend",
]


class QpSolver(Solver):
    """What the QP solvers share: a backend and the (qdd, tau, lambda) formulation.

    Args:
        backend: "daqp" (default), "proxqp" or a qpsolvers backend name.
        regularization: eps of (qdd, tau, lambda), or one value for qdd.
        distribution: rho of the contact-distribution term.
        **backend_options: passed to the backend (e.g. primal_tol for daqp, eps_abs for
            proxqp and daqp's ProxQP fallback).
    """

    def __init__(
        self,
        backend: str = DEFAULT_BACKEND,
        regularization: float | Sequence[float] = (1e-10, 0.0, 0.0),
        distribution: float = 1e-4,
        force_regularization: float | None = None,
        **backend_options: Any,
    ) -> None:
        self.backend = make_backend(backend, **backend_options)
        self.formulation = QpFormulation(regularization, distribution, force_regularization)
        self._plans: dict[tuple, tuple] = {}  # `_plan`
        self._last_plan: tuple = (None, None, None, None)

    def set_force_reference(
        self, contact: str, force: Any = None, weight: float | None = None
    ) -> None:
        """The reference and weight of one contact's forces in the contact-force term
        (module docstring; `QpFormulation.set_force_reference`)."""
        self.formulation.set_force_reference(contact, force, weight)

    def _solve(self, stack: Stack, state: State) -> Solution:
        """The cascade of `_level_terms` (wqp: one level), each level with the higher
        ones locked; with the reduced form all levels in one kernel call when they all
        solve (`Workspace.solve_levels`), else level by level (the backend's fallback)."""
        reduced = self.backend.reduced  # then the kernel fills the built-in rows
        eqs = stack.begin(state) if reduced else stack.compute(state)
        # The contact-distribution term follows the whole stack's torque tasks (as fl's
        # eq. (27) does) at every level.
        dist, terms, table = self._plan(eqs, state)
        f = self.formulation
        ws, generic = f.workspace(stack, state, self.backend)
        if reduced:
            ws.begin(state, *dist, generic)
        else:
            ws.tick(state, *dist, generic)
        w = eqs.row_weights
        if reduced:
            R, kp, kd, groups = task_rows(eqs)
            done = ws.solve_levels(R, kp, kd, w, groups, table, self.backend.warm_start)
            if done is not None:
                return make_solution(self.name, stack, state, eqs, *done)
            groups = NO_GROUPS  # the kernel filled the rows; on level by level
        else:
            J, bias, acc_ref = eqs.J, eqs.bias, eqs.acc_ref
        names = state.contact_set.names
        iterations, lock, locks = 0, None, []
        for i, (r0, r1, W, Wt, kind, Jt) in enumerate(terms):
            if reduced:
                fill = groups if i == 0 else NO_GROUPS  # the first level's kernel fills R
                p = ws.level(i, R, kp, kd, w, r0, r1, W, Wt, kind, lock, fill)
            else:
                p = ws.full_problem(state, ws.cost(J, bias, acc_ref, w, r0, r1, W, Wt, kind),
                                    locks)  # fmt: skip
            try:
                x, it = self.backend.solve((self.name, names, i), p)
            except NoSolutionFound as exc:
                raise _no_solution(self, exc, stack, state, eqs, i, ws) from None
            iterations += it
            lock = (r0, r1, Jt, x)
            locks.append(lock)
        rows = None if reduced else (p.C, p.l, p.u)
        return make_solution(self.name, stack, state, eqs, x, "solved", iterations, rows)

    def prepare_tick(self, stack: Stack, state: State) -> tuple:
        """`_solve`'s one kernel call of every level (the reduced form) on preallocated
        rows (`wbc.tick.Tick`); None from it sends the tick to `solve` (the level by
        level fallback). The full form (a qpsolvers backend) and per-tick generic
        constraint rows run `solve` each tick."""
        sol = self.solve(stack, state)
        eqs = sol._equations
        ws, generic = self.formulation.workspace(stack, state, self.backend)
        if not self.backend.reduced or generic[0].shape[0]:
            return self._solve_each_tick(stack), sol.x
        dist, _, table = self._plan(eqs, state)
        _, kp, kd, groups = task_rows(eqs)
        R, w, lay, backend = np.empty_like(eqs.R), eqs.row_weights, eqs._lay, self.backend

        def run(s: State) -> np.ndarray | None:
            lay.fill(s, R)
            ws.begin(s, *dist, generic)
            done = ws.solve_levels(R, kp, kd, w, groups, table, backend.warm_start)
            return None if done is None else done[0]

        return run, sol.x

    def _level_terms(self, eqs: Any, na: int, dist: tuple) -> list[tuple]:
        """Per level: its rows r0, r1, its torque tasks' (W dense, W tau_d, kind) and
        stacked Jacobians Jt. wqp: one level, every row and the whole stack's torque
        tasks (`dist`)."""
        return [(0, eqs.R.shape[0], *dist, _NO_JT[na])]

    def _plan(self, eqs: Any, state: State) -> tuple[tuple, list[tuple], tuple]:
        """(the whole stack's torque tasks as (W dense, W tau_d, kind), `_level_terms`,
        `wbc.kernels.qp.levels`' table of them with the arrays it points to), cached
        per layout, active contacts and torque equations (their W are cached per
        equation, and the entry keeps the objects whose ids are its key)."""
        torque, na = eqs.torque, state.na
        last = self._last_plan  # the common case: as the last tick (`weighted_torque`)
        if last[0] is eqs._lay and last[1] is state.contact_set and last[2] is torque:
            return last[3]
        key = (id(eqs._lay), id(state.contact_set), *[id(eq) for eq, _, _ in torque])
        hit = self._plans.get(key)
        if hit is None:
            if len(self._plans) >= 64:
                self._plans.clear()
            dist = self.formulation.dense(*torque_quadratic(torque, na), na)
            terms = self._level_terms(eqs, na, dist)
            keep, rows = [eqs._lay, state.contact_set, torque], []
            for r0, r1, W, Wt, kind, Jt in terms:
                arrays = [np.ascontiguousarray(a, dtype=float) for a in (W, Wt, Jt)]
                keep += arrays
                rows.append([r0, r1, kind, *(memory.address(a) for a in arrays[:2]),
                             Jt.shape[0], memory.address(arrays[2])])  # fmt: skip
            table = (np.array(rows, dtype=np.int64), tuple(keep))
            hit = self._plans[key] = (dist, terms, table)
        self._last_plan = (eqs._lay, state.contact_set, torque, hit)
        return hit


def _least_violation(p: QpProblem) -> np.ndarray | None:
    """The x that meets the equalities of `p` and violates its rows least in sum (an LP:
    min sum s, l - s <= C x <= u + s, s >= 0, A x = b; scipy's HiGHS), or None when the
    LP has no solution (inconsistent equalities)."""
    from scipy.optimize import linprog

    m, n = p.C.shape
    fu, fl = np.isfinite(p.u), np.isfinite(p.l)
    eye = np.eye(m)
    A_ub = np.vstack((np.hstack((p.C[fu], -eye[fu])), np.hstack((-p.C[fl], -eye[fl]))))
    b_ub = np.concatenate((p.u[fu], -p.l[fl]))
    A_eq = np.hstack((p.A, np.zeros((p.A.shape[0], m))))
    res = linprog(np.r_[np.zeros(n), np.ones(m)], A_ub=A_ub if m else None,
                  b_ub=b_ub if m else None, A_eq=A_eq, b_eq=p.b,
                  bounds=[(None, None)] * n + [(0, None)] * m, method="highs")  # fmt: skip
    return res.x[:n] if res.status == 0 else None


def _no_solution(
    solver: QpSolver,
    exc: NoSolutionFound,
    stack: Stack,
    state: State,
    eqs: Any,
    level: int,
    ws: Any,
) -> InfeasibleLevelError:
    """The InfeasibleLevelError of level `level`: its tasks, the backend's reason, the
    rows violated at the point that violates them least (`_least_violation`; by
    constraint row, and the equalities: dynamics, contacts, locks of the levels above)
    and the other backends."""
    p = exc.problem
    tasks = [eq.name for eq in eqs.levels[level].equations] if level < len(eqs.levels) else []
    n_levels = max(len(eqs.levels), 1)
    where = f"level {level} of {n_levels} (tasks: {', '.join(tasks) or 'none'})"
    if solver.name == "wqp":
        where = "the QP"
    violated: list[tuple[str, float]] = []
    x = None if p is None else _least_violation(p)
    if x is not None:
        Cx = p.C.dot(x)
        excess = np.maximum(p.l - Cx, Cx - p.u)
        bound = np.where(np.isfinite(p.u), np.abs(p.u), 0.0)
        bound = np.maximum(bound, np.where(np.isfinite(p.l), np.abs(p.l), 0.0))
        tol = 1e-9 * (1.0 + bound)
        labels = ws.plan.labels(state)
        if len(labels) != p.C.shape[0]:  # pragma: no cover - a plan and problem mismatch
            labels = [f"row {i}" for i in range(p.C.shape[0])]
        order = np.argsort(-excess)
        violated += [(labels[i], float(excess[i])) for i in order if excess[i] > tol[i]]
        shown = ", ".join(f"{name} by {v:.3g}" for name, v in violated[:8])
        more = f" (and {len(violated) - 8} more)" if len(violated) > 8 else ""
        found = (
            f"; the rows that cannot all hold, violated by the least total at: {shown}{more}"
            if violated
            else "; yet some x violates no row by more than 1e-9 (1 + |bound|): a numerical "
            "failure"
        )  # fmt: skip
    else:
        found = "; its equalities (dynamics, contacts, locks) are inconsistent"
    others = [b for b in available_backends() if b != solver.backend.name
              and not b.startswith("qpsolvers:")]  # fmt: skip
    message = (
        f"{solver.name}: {where} has no solution ({exc}){found}. Other QP backends to try: "
        + ", ".join(f"get_solver({solver.name!r}, backend={b!r})" for b in others)
    )
    return InfeasibleLevelError(
        message,
        problem=p,
        status=exc.status,
        level=level,
        tasks=tasks,
        violated=violated,
        backends=others,
        x=x,
    )


@register_solver("wqp")
class WeightedQP(QpSolver):
    """One weighted QP (module docstring; arguments of `QpSolver`)."""

    def __repr__(self) -> str:
        return f"WeightedQP(backend={self.backend.name!r})"
