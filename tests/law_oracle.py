"""The `fl` and `nullspace` laws as they were written in numpy before the compiled tick.

Kept only as the oracle of tests/test_law_kernels.py: the same equations, LAPACK and
numpy for the algebra (eq. (20), (26), (27); `wbc.reduced`), from a StackEquations
and a State.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from wbc.reduced import contact_dynamics, distribute_torques, project
from wbc.solvers.base import torque_norm


def fl_torques(eqs, state, rcond: float = 1e-10) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(qdd, tau, lambda) of eq. (20) + (27); None when the stack is singular."""
    J, rhs = eqs.J, eqs.acc_ref - eqs.bias
    if state.nk:
        J = np.concatenate((J, state.Jc))
        rhs = np.concatenate((rhs, -state.contact_drift))
    lu, _, qdd, info = lapack.dgesv(J, rhs)
    pivots = np.abs(np.diag(lu))
    if info != 0 or pivots.min() <= rcond * pivots.max():
        return None
    r = state.M.dot(qdd) + state.h
    if state.nk:
        tau, lam = distribute_torques(state, r, *torque_norm(eqs.torque, state.nv))
    else:
        tau, lam = r, np.zeros(0)
    return qdd, tau, lam


def nullspace_torques(eqs, state, damping: float = 0.0) -> np.ndarray:
    """tau of eq. (26) + (27)."""
    Mc_inv = contact_dynamics(state).Mc_inv
    tau = np.zeros(state.nv)
    force = eqs.force_ref
    J_higher = None
    for lev in eqs:
        rows = lev.rows
        if rows.stop == rows.start:
            continue
        J = eqs.J[rows]
        t = J.T.dot(force[rows])
        if lev.projected:
            if J_higher is not None:
                t = project(J_higher, Mc_inv, t, damping)
            J_higher = J if J_higher is None else np.concatenate((J_higher, J))
        tau += t
    if state.nk:
        tau, _ = distribute_torques(state, tau, *torque_norm(eqs.torque, state.nv))
    return tau
