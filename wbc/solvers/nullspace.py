"""`nullspace`: Jacobian-transpose torques with strict priorities, eq. (22)-(26).

Each level l contributes tau_l = J_l^T f_l (its tasks' `force_ref` stacked). Levels are
added highest first, each projected into the null space of all higher projected levels
with the dynamically consistent projector

    N^T = I - J_A^T (J_A M^-1 J_A^T)^-1 J_A M^-1          (eq. (26): I - J_G^T (J_G^T)^{+M})

of their stacked Jacobian J_A, so a lower level never changes a higher level's task
acceleration (J_A M^-1 N^T = 0):

    tau = tau_1 + N_1^T tau_2 + N_12^T tau_3 + ...

A level added with ``projected=False`` (the singularity-avoidance terms of eq. (26))
adds J^T f as it is and does not enter the projectors of the levels below it.

The law compensates no nonlinear terms: tau is only the sum of Jacobian-transpose
terms (gravity enters only through the tasks' force_ref, e.g. g_xi, g_theta of (23)).
With active contacts it works in the reduced model (Sec. IV-B.3): M^-1 becomes the
constrained inverse inertia Gamma M_a^-1 Gamma^T (`wbc.reduced`), which is the reduced
law J_a = J Gamma, M_a expressed without a basis, and the torque is completed by the
eq. (27) distribution with the stack's torque tasks (W, tau_d; W = I without one).
The returned qdd and contact forces are those the torques produce (forward dynamics,
in the same kernel call).
"""

from __future__ import annotations

import numpy as np

from wbc.exceptions import InvalidParameterError, SingularStackError
from wbc.model import State
from wbc.reduced import contact_dynamics
from wbc.solvers.base import (
    KernelLaw,
    Solution,
    make_solution,
    register_solver,
    torque_norm,
    torques_not_finite,
)
from wbc.stack import Stack


@register_solver("nullspace")
class NullspaceProjection(KernelLaw):
    """The multi-priority Jacobian-transpose law (module docstring).

    Args:
        damping: added to the diagonal of every J_A M^-1 J_A^T before inverting it
            (0 = exact; > 0 keeps the projectors bounded near singular configurations).
    """

    KERNEL, PARAM = "wbc.kernels.nullspace:nullspace_tick", "damping"

    def __init__(self, damping: float = 0.0) -> None:
        if not damping >= 0.0:
            raise InvalidParameterError(f"damping must be >= 0, got {damping!r}")
        self.damping = float(damping)
        super().__init__()

    def _solve(self, stack: Stack, state: State) -> Solution:
        if state.na != state.nv:
            raise InvalidParameterError(
                f"nullspace needs full actuation (na = nv = {state.nv}), got na = {state.na}"
            )
        eqs = stack.begin(state)  # the kernel fills the built-in tasks' rows
        nv = state.nv
        W, tau_d = torque_norm(eqs.torque, nv) if state.nk else (None, None)
        x = np.empty(2 * nv + state.nk)
        tab = self._tables(eqs, state, W, tau_d)
        status = self._kernel(state.buf, eqs.R, eqs.builtin, tab, self.damping, x)
        if status:
            self._raise(status, eqs, state, x[nv : 2 * nv])
        return make_solution(self.name, stack, state, eqs, x, finite=True)

    @staticmethod
    def _raise(status: int, eqs, state: State, tau: np.ndarray) -> None:
        """The typed error of a kernel status (`wbc.kernels.nullspace`)."""
        if status > 0:
            levels = eqs._lay.levels
            above = sum(rows.stop - rows.start for lev, rows, *_ in levels[: status - 1]
                        if lev.projected)  # fmt: skip
            raise SingularStackError(
                f"nullspace: the levels above level {levels[status - 1][0].index} are "
                f"singular ({above} rows): J M^-1 J^T is singular or not positive definite"
            )
        if status == -3:
            raise torques_not_finite("nullspace", tau)
        if status == -1:
            contact_dynamics(state)  # raises the error naming M or Jc M^-1 Jc^T
        raise SingularStackError("Jc W Jc^T of the eq. (27) distribution is singular")
