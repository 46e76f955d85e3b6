"""`wqp`: one weighted QP over x = [qdd; tau; lambda].

    min_x  sum_tasks w ||W_r^(1/2) (J qdd + bias - acc_ref)||^2     (torque tasks: J tau)
           + eps_qdd ||qdd||^2 + eps_tau ||tau||^2 + eps_lambda ||lambda||^2
           + rho ||Pi_W (tau - tau_d)||_W^2                         (contact distribution)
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
torque against the other tasks). Full actuation only; for S != I the term is left out.
S must have full column rank.

How it is solved (`wbc.kernels.qp` fills the arrays, `wbc.solvers.qp_backends` solves).
The default backend "daqp" solves the same problem in fewer variables: tau = S^+ (M qdd
+ h - Jc^T lambda) substituted, the equalities eliminated by a null-space basis, the
cost factored by a Cholesky decomposition (so DAQP, an exact active-set solver called
from the kernel, gets the identity as Hessian and never an ill-conditioned one to
refuse); the answer is the exact minimizer to rounding (<= 1.1e-13 relative on the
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
        **backend_options: Any,
    ) -> None:
        self.backend = make_backend(backend, **backend_options)
        self.formulation = QpFormulation(regularization, distribution)
        self._plans: dict[tuple, tuple] = {}  # `_plan`
        self._last_plan: tuple = (None, None, None, None)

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
            x, it = self.backend.solve((self.name, names, i), p)
            iterations += it
            lock = (r0, r1, Jt, x)
            locks.append(lock)
        rows = None if reduced else (p.C, p.l, p.u)
        return make_solution(self.name, stack, state, eqs, x, "solved", iterations, rows)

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


@register_solver("wqp")
class WeightedQP(QpSolver):
    """One weighted QP (module docstring; arguments of `QpSolver`)."""

    def __repr__(self) -> str:
        return f"WeightedQP(backend={self.backend.name!r})"
