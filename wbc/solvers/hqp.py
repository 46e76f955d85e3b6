"""`hqp`: a strict hierarchy by a cascade of QPs (lexicographic), same constraints as wqp.

Level 1 solves the `wqp` problem restricted to its tasks. Each next level solves the
same problem for its own tasks with every higher level locked at the value it
reached, J x = J x*, so no lower level can degrade a higher one. For a convex
quadratic task the optimal task value is unique, so the equality is exact also for a
level that the inequalities kept from its target; such a lock leaves the next problem
feasible only up to rounding, which ProxQP's closest-feasible mode absorbs with a
minimal slack ("slack-bounded"; see `ProxqpBackend.feasibility_tol`).

Weights act only within a level; the `projected` flag is not used. A one-level stack
gives exactly the `wqp` problem. One persistent QP per level and structure is reused
across ticks (its preconditioner kept); warm starts are optional (`warm_start`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wbc.model import State
from wbc.solvers.base import (
    Solution,
    make_solution,
    register_solver,
    torque_quadratic,
)
from wbc.solvers.wqp import QpProblem, QpSolver
from wbc.stack import LevelEquations, Stack


def _lock_rows(state: State, lev: LevelEquations) -> np.ndarray:
    """A level's task Jacobians as rows over x = [qdd; tau; lambda] (acceleration tasks
    on qdd, then torque tasks on tau)."""
    nv, na = state.nv, state.na
    m = lev.dim
    L = np.zeros((m + sum(eq.dim for eq, _, _ in lev.torque), state.nx))
    L[:m, :nv] = lev.J
    for eq, _, _ in lev.torque:
        L[m : m + eq.dim, nv : nv + na] = eq.J
        m += eq.dim
    return L


@register_solver("hqp")
class HierarchicalQP(QpSolver):
    """Lexicographic cascade of QPs (module docstring; arguments of `QpSolver`, applied
    at every level).

    Args:
        warm_start: (proxqp) start each level's solve from its previous tick's
            primal-dual solution. Off by default: on the biped it made the median step
            no faster, and a locked level started from its previous duals could need
            hundreds of inner iterations (the README gives the measurement).
    """

    def __init__(
        self, backend: str = "proxqp", *args: Any, warm_start: bool = False, **options: Any
    ) -> None:
        if isinstance(backend, str) and backend == "proxqp":
            options["warm_start"] = warm_start
        super().__init__(backend, *args, **options)

    def _solve(self, stack: Stack, state: State) -> Solution:
        eqs = stack.compute(state)
        levels = eqs.levels
        f = self.formulation
        A_dyn, b_dyn = f.dynamics(state)
        rows = f.constraints(stack, state)
        A_parts, b_parts = [A_dyn], [b_dyn]
        x, iterations = np.zeros(state.nx), 0
        names = state.contact_set.names
        # The contact-distribution term follows the whole stack's torque tasks (as fl's
        # eq. (27) does) at every level.
        dist = f.distribution_cost(state, *torque_quadratic(eqs.torque, state.na))
        # A stack without tasks still gets one (regularization-only) problem.
        for i, lev in enumerate(levels or [None]):
            if lev is None:
                H, g = f.cost(state, eqs.J, eqs.bias, 1.0, [], dist)
            else:
                r = lev.bias - lev.acc_ref
                H, g = f.cost(state, lev.J, r, lev.row_weights, lev.torque, dist)
            A = A_parts[0] if len(A_parts) == 1 else np.concatenate(A_parts)
            b = b_parts[0] if len(b_parts) == 1 else np.concatenate(b_parts)
            x, it = self.backend.solve(("hqp", names, i), QpProblem(H, g, A, b, *rows))
            iterations += it
            if i + 1 < len(levels):
                L = _lock_rows(state, lev)
                A_parts.append(L)
                b_parts.append(L.dot(x))
        return make_solution(self.name, stack, state, eqs, x, "solved", iterations, rows)

    def __repr__(self) -> str:
        return f"HierarchicalQP(backend={self.backend.name!r})"
