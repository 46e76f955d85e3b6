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

from wbc.exceptions import InvalidParameterError, SingularStackError
from wbc.model import State
from wbc.solvers.base import (
    KernelLaw,
    Solution,
    make_solution,
    register_solver,
    torque_norm,
    torques_not_finite,
)
from wbc.stack import Stack, StackEquations


@register_solver("fl")
class FeedbackLinearization(KernelLaw):
    """Eq. (20) on a square stack (module docstring).

    Args:
        rcond: a pivot of the LU factorization below rcond * the largest one counts as
            zero (the stack is then singular).
    """

    KERNEL, PARAM = "wbc.kernels.fl:fl_tick", "rcond"

    def __init__(self, rcond: float = 1e-10) -> None:
        self.rcond = float(rcond)
        super().__init__()

    def _solve(self, stack: Stack, state: State) -> Solution:
        nv, k = state.nv, state.nk
        if state.na != nv:
            raise InvalidParameterError(
                f"fl needs full actuation (na = nv = {nv}), got na = {state.na}"
            )
        eqs = stack.begin(state)  # the kernel fills the built-in tasks' rows
        if eqs.R.shape[0] + k != nv:
            raise SingularStackError(
                f"fl needs a square stack: {self._rows(eqs, state)} = {eqs.R.shape[0] + k} "
                f"rows for nv = {nv}"
            )
        W, tau_d = torque_norm(eqs.torque, nv) if k else (None, None)
        x = np.empty(2 * nv + k)
        tab = self._tables(eqs, state, W, tau_d)
        status = self._kernel(state.buf, eqs.R, eqs.builtin, tab, self.rcond, x)
        if status == 1:  # wbc.kernels.fl.SINGULAR
            J = np.concatenate((eqs.J, state.Jc))
            raise SingularStackError(
                f"fl stack is singular: {self._rows(eqs, state)} has rank "
                f"{np.linalg.matrix_rank(J)} < {nv}"
            )
        if status == 3:  # NOT_FINITE
            raise torques_not_finite(self.name, x[nv : 2 * nv])
        if status != 0:
            raise SingularStackError("Jc W Jc^T of the eq. (27) distribution is singular")
        return make_solution(self.name, stack, state, eqs, x, finite=True)

    @staticmethod
    def _rows(eqs: StackEquations, state: State) -> str:
        parts = [f"{t.name} ({t.dim})" for lev in eqs for t in lev.tasks if t.space != "torque"]
        if state.nk:
            parts.append(f"contacts {[c.frame for c in state.contacts]} ({state.nk})")
        return " + ".join(parts) or "no tasks"
