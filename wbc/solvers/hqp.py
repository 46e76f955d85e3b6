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
equality rows of the full form. In both forms each constraint row's bounds are then
widened to hold at the locked solution x* (lo <= C x* <= hi): x* was accepted by its
level within that solve's tolerance, and a row it meets to rounding only (1e-14 outside
a bound it holds active) otherwise leaves the next level a feasible set too thin to
find (DAQP reported levels of the Panda at its limits infeasible, up to every tick;
ProxQP's closest-feasible mode absorbs some with a minimal slack, see
`ProxqpBackend.feasibility_tol`). Only rounding is widened: the bounds move by what x*
violates, and the next level cannot stray further (w = 0 stays feasible). A level that
has no solution raises `InfeasibleLevelError` (its index, tasks, the rows that cannot
all hold and the other backends).
With "daqp" every level of a tick is built and solved in one kernel call
(`wbc.kernels.qp.levels`; wqp is its one-level case); a tick in which some level needs
the ProxQP fallback (or DAQP from Python) is solved again level by level.

Weights act only within a level; the `projected` flag is not used. A one-level stack
gives exactly the `wqp` problem. The backend keeps what it can per level and structure
(ProxQP: one persistent QP, its preconditioner kept); warm starts are optional
(`warm_start`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wbc.solvers.base import register_solver, torque_quadratic
from wbc.solvers.qp_backends import DEFAULT_BACKEND
from wbc.solvers.qp_formulation import _NO_JT
from wbc.solvers.wqp import QpSolver
from wbc.stack import LevelEquations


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
        self, backend: str = DEFAULT_BACKEND, *args: Any, warm_start: bool = False, **options: Any
    ) -> None:
        if isinstance(backend, str) and backend in ("daqp", "proxqp"):
            options["warm_start"] = warm_start
        super().__init__(backend, *args, **options)

    def _level_terms(self, eqs: Any, na: int, dist: tuple) -> list[tuple]:
        """Per level of the stack (`QpSolver._level_terms`); a stack without tasks gets
        one (regularization-only) level."""
        f = self.formulation
        terms = []
        for lev in eqs.levels:
            sl, torque = lev.rows, lev.torque
            dense = f.dense(*torque_quadratic(torque, na), na)  # (None, None): no torque task
            terms.append((sl.start, sl.stop, *dense, _torque_rows(lev, na)))
        return terms or [(0, 0, *f.dense(None, None, na), _NO_JT[na])]

    def __repr__(self) -> str:
        return f"HierarchicalQP(backend={self.backend.name!r})"
