"""`hqp`: a strict hierarchy by a cascade of QPs (lexicographic), same constraints as wqp.

Level 1 solves the `wqp` problem restricted to its tasks. Each next level solves the
same problem for its own tasks with every higher level locked at the value it
reached, J x = J x*, so no lower level can degrade a higher one. For a convex
quadratic task the optimal task value is unique, so the equality is exact also for a
level that the inequalities kept from its target.

With the default backend ("daqp", the reduced form of `wbc.kernels.qp`) a lock
restricts the next level to y* + span(Z'), Z' the part of the previous null-space
basis that the locked rows leave free (their dependent directions, to `rank_tol`,
are locked once): the same feasible set as the equalities, without a problem that is
feasible only up to rounding. With "proxqp" and the qpsolvers backends the locks are
equality rows of the full form; such a level is feasible only up to rounding when
inequalities are active, which ProxQP's closest-feasible mode absorbs with a minimal
slack ("slack-bounded"; see `ProxqpBackend.feasibility_tol`).

Weights act only within a level; the `projected` flag is not used. A one-level stack
gives exactly the `wqp` problem. The backend keeps what it can per level and structure
(ProxQP: one persistent QP, its preconditioner kept); warm starts are optional
(`warm_start`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wbc.model import State
from wbc.solvers.base import Solution, make_solution, register_solver, torque_quadratic
from wbc.solvers.qp_formulation import _NO_JT, NO_GROUPS, task_rows
from wbc.solvers.wqp import QpSolver
from wbc.stack import LevelEquations, Stack


def _torque_rows(lev: LevelEquations, na: int) -> np.ndarray:
    """The level's torque tasks' Jacobians stacked (rows over tau), (0, na) for none."""
    torque = lev.torque
    if not torque:
        return _NO_JT[na]
    if len(torque) == 1:
        return torque[0][0].J
    return np.concatenate([eq.J for eq, _, _ in torque])


@register_solver("hqp")
class HierarchicalQP(QpSolver):
    """Lexicographic cascade of QPs (module docstring; arguments of `QpSolver`, applied
    at every level).

    Args:
        warm_start: (daqp, proxqp) start each level's solve from its previous tick's
            solution (DAQP: its active set; ProxQP: its primal-dual point). Off by
            default: with ProxQP it made the median step no faster on the biped, and a
            locked level started from its previous duals could need hundreds of inner
            iterations (the README gives the measurement).
    """

    def __init__(
        self, backend: str = "daqp", *args: Any, warm_start: bool = False, **options: Any
    ) -> None:
        if isinstance(backend, str) and backend in ("daqp", "proxqp"):
            options["warm_start"] = warm_start
        super().__init__(backend, *args, **options)

    def _solve(self, stack: Stack, state: State) -> Solution:
        reduced = self.backend.reduced  # then the kernel fills the built-in rows
        eqs = stack.begin(state) if reduced else stack.compute(state)
        levels = eqs.levels
        f, na = self.formulation, state.na
        # The contact-distribution term follows the whole stack's torque tasks (as fl's
        # eq. (27) does) at every level.
        ws, *_ = self._prepare(stack, state, eqs.torque)
        w = eqs.row_weights
        if reduced:
            R, kp, kd, groups = task_rows(eqs)
        else:
            J, bias, acc_ref = eqs.J, eqs.bias, eqs.acc_ref
        names = state.contact_set.names
        iterations, lock, locks = 0, None, []
        x = None
        # A stack without tasks still gets one (regularization-only) problem.
        for i, lev in enumerate(levels or [None]):
            if lev is None:
                r0 = r1 = 0
                W, Wt, kind = f.dense(None, None, na)
            else:
                sl = lev.rows
                r0, r1 = sl.start, sl.stop
                torque = lev.torque
                if torque:
                    W, Wt, kind = f.dense(*torque_quadratic(torque, na), na)
                else:
                    W, Wt, kind = f.dense(None, None, na)
            if reduced:
                fill = groups if i == 0 else NO_GROUPS  # the first level's kernel fills R
                p = ws.level(i, R, kp, kd, w, r0, r1, W, Wt, kind, lock, fill)
            else:
                p = ws.full_problem(state, ws.cost(J, bias, acc_ref, w, r0, r1, W, Wt, kind),
                                    locks)  # fmt: skip
            x, it = self.backend.solve(("hqp", names, i), p)
            iterations += it
            if i + 1 < len(levels):
                lock = (r0, r1, _torque_rows(lev, na), x)
                locks.append(lock)
        if reduced:
            return make_solution(self.name, stack, state, eqs, x, "solved", iterations)
        rows = (p.C, p.l, p.u)
        return make_solution(self.name, stack, state, eqs, x, "solved", iterations, rows)

    def __repr__(self) -> str:
        return f"HierarchicalQP(backend={self.backend.name!r})"
