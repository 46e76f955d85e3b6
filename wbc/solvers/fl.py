"""`fl`: exact feedback linearization of a square task stack, eq. (18)-(21).

Every active acceleration task of every level is stacked (levels and weights play no
role) with the contact constraint (7), and the square system

    [J_t; Jc] qdd = [xdd_d - Jdot_t v; -Jc_dot v]

is solved for qdd; then tau = M qdd + h (eq. (20)). With active contacts this torque
is one of many that produce qdd: the tasks fix only tau_a = Gamma^T tau, and the full
torque comes from the eq. (27) distribution with the stack's torque-space tasks as
(W, tau_d), or W = I, tau_d = 0 without one (`wbc.reduced.distribute_torques`).
Constraints are not enforced (`Solution.violation` reports them).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from wbc import checks
from wbc.exceptions import InvalidParameterError, SingularStackError
from wbc.model import State
from wbc.reduced import distribute_torques
from wbc.solvers.base import (
    Solution,
    Solver,
    make_solution,
    register_solver,
    torque_norm,
)
from wbc.stack import Stack, StackEquations

_NO_FORCE = checks.readonly(np.zeros(0))


@register_solver("fl")
class FeedbackLinearization(Solver):
    """Eq. (20) on a square stack (module docstring).

    Args:
        rcond: a pivot of the LU factorization below rcond * the largest one counts as
            zero (the stack is then singular).
    """

    def __init__(self, rcond: float = 1e-10) -> None:
        self.rcond = float(rcond)

    def _solve(self, stack: Stack, state: State) -> Solution:
        nv = state.nv
        if state.na != nv:
            raise InvalidParameterError(
                f"fl needs full actuation (na = nv = {nv}), got na = {state.na}"
            )
        eqs = stack.compute(state)
        J, rhs = eqs.J, eqs.acc_ref - eqs.bias
        if state.nk:
            J = np.concatenate((J, state.Jc))
            rhs = np.concatenate((rhs, -state.contact_drift))
        if J.shape[0] != nv:
            raise SingularStackError(
                f"fl needs a square stack: {self._rows(eqs, state)} = {J.shape[0]} rows "
                f"for nv = {nv}"
            )
        lu, _, qdd, info = lapack.dgesv(J, rhs)
        pivots = [abs(p) for p in lu.diagonal().tolist()]  # Python min/max: 5x faster here
        if info != 0 or min(pivots) <= self.rcond * max(pivots):
            raise SingularStackError(
                f"fl stack is singular: {self._rows(eqs, state)} has rank "
                f"{np.linalg.matrix_rank(J)} < {nv}"
            )
        r = state.M.dot(qdd) + state.h
        if state.nk:
            tau, lam = distribute_torques(state, r, *torque_norm(eqs.torque, nv))
        else:
            tau, lam = r, _NO_FORCE
        return make_solution(self.name, stack, state, eqs, np.concatenate((qdd, tau, lam)))

    @staticmethod
    def _rows(eqs: StackEquations, state: State) -> str:
        parts = [f"{t.name} ({t.dim})" for lev in eqs for t in lev.tasks if t.space != "torque"]
        if state.nk:
            parts.append(f"contacts {[c.frame for c in state.contacts]} ({state.nk})")
        return " + ".join(parts) or "no tasks"
