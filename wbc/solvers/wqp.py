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

from wbc.model import State
from wbc.solvers.base import Solution, Solver, make_solution, register_solver, torque_quadratic
from wbc.solvers.qp_backends import (
    DaqpBackend,
    ProxqpBackend,
    QpProblem,
    QpsolversBackend,
    available_backends,
    make_backend,
)
from wbc.solvers.qp_formulation import QpFormulation, task_rows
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
        backend: str = "daqp",
        regularization: float | Sequence[float] = (1e-10, 0.0, 0.0),
        distribution: float = 1e-4,
        **backend_options: Any,
    ) -> None:
        self.backend = make_backend(backend, **backend_options)
        self.formulation = QpFormulation(regularization, distribution)

    def _prepare(self, stack: Stack, state: State, torque: list) -> tuple:
        """The tick's Workspace with `tick` run, and the whole stack's torque tasks as
        (W dense, W tau_d, kind) (they give the distribution term)."""
        f, na = self.formulation, state.na
        ws, generic = f.workspace(stack, state, self.backend)
        if torque:
            W, Wt, kind = f.dense(*torque_quadratic(torque, na), na)
        else:
            W, Wt, kind = f.dense(None, None, na)
        if self.backend.reduced:
            ws.begin(state, W, Wt, kind, generic)
        else:
            ws.tick(state, W, Wt, kind, generic)
        return ws, W, Wt, kind


@register_solver("wqp")
class WeightedQP(QpSolver):
    """One weighted QP (module docstring; arguments of `QpSolver`)."""

    def _solve(self, stack: Stack, state: State) -> Solution:
        reduced = self.backend.reduced  # then the kernel fills the built-in rows
        eqs = stack.begin(state) if reduced else stack.compute(state)
        ws, W, Wt, kind = self._prepare(stack, state, eqs.torque)
        if reduced:
            R, kp, kd, groups = task_rows(eqs)
            p = ws.level(0, R, kp, kd, eqs.row_weights, 0, R.shape[0], W, Wt, kind,
                         groups=groups)  # fmt: skip
            x, iterations = self.backend.solve(("wqp", state.contact_set.names), p)
            return make_solution(self.name, stack, state, eqs, x, "solved", iterations)
        J = eqs.J
        p = ws.full_problem(state, ws.cost(J, eqs.bias, eqs.acc_ref, eqs.row_weights, 0,
                                           J.shape[0], W, Wt, kind))  # fmt: skip
        x, iterations = self.backend.solve(("wqp", state.contact_set.names), p)
        rows = (p.C, p.l, p.u)
        return make_solution(self.name, stack, state, eqs, x, "solved", iterations, rows)

    def __repr__(self) -> str:
        return f"WeightedQP(backend={self.backend.name!r})"
