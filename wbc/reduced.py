"""Closed-chain (double-support) reduction, eq. (7)-(11), and the torque distribution (27).

With active contacts the joint accelerations are constrained by (7): Jc qdd = -Jc_dot v.
Every admissible qdd is ``qdd = Gamma qdd_a + qdd_p`` with Gamma (nv, nv - k) a basis of
null(Jc) (the paper's eq. (10) picks one leg's joints as dependent; any basis will do)
and qdd_p a particular solution (it plays the role of Gamma_dot qdot_a). Projecting the
dynamics M qdd + h = tau + Jc^T lambda with Gamma^T eliminates lambda, eq. (11):

    M_a qdd_a + h_a = tau_a,   M_a = Gamma^T M Gamma,  h_a = Gamma^T (M qdd_p + h),
    tau_a = Gamma^T tau.

Every control law of the paper is basis independent (changing Gamma -> Gamma R maps
all reduced quantities consistently), so the solvers never form Gamma: they use

    Gamma M_a^-1 Gamma^T = M^-1 - M^-1 Jc^T (Jc M^-1 Jc^T)^-1 Jc M^-1 =: Mc^-1,

the constrained inverse inertia (`ContactDynamics`), which gives the reduced task
quantities J_a M_a^-1 J_a^T = J Mc^-1 J^T with J_a = J Gamma. `ReducedModel` builds the
explicit Gamma, M_a, h_a for users and tests.

Torque distribution, eq. (27): the tasks fix only tau_a; the full torque is

    tau = (Gamma^T)^{+W} tau_a + (I - (Gamma^T)^{+W} Gamma^T) tau_d,
    (Gamma^T)^{+W} = W^-1 Gamma (Gamma^T W^-1 Gamma)^-1,

the minimizer of ||tau - tau_d||_W subject to Gamma^T tau = tau_a (`distribute`). As
Gamma^T tau = Gamma^T r exactly when tau = r - Jc^T mu for some mu, the same torque is
``r - Jc^T mu`` with ``(Jc W Jc^T) mu = Jc W (r - tau_d)`` for any r with Gamma^T r =
tau_a (`distribute_torques`, the form the solvers use: a k x k solve, and mu is the
contact force when r = M qdd + h). Both need full actuation (S = I).

Dynamically consistent projection, eq. (26): N^T = I - J^T (J M^-1 J^T)^-1 J M^-1
(`projector`, `project`), with M^-1 or Mc^-1; used by the `nullspace` law and the
tasks' gravity projections.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from wbc.exceptions import InvalidParameterError, SingularStackError
from wbc.model import State, identity


def spd_solve(A: np.ndarray, B: np.ndarray, what: str) -> np.ndarray:
    """A^-1 B for a symmetric positive definite A (LAPACK dposv, ~1 us)."""
    _, X, info = lapack.dposv(A, B)
    if info != 0:
        raise SingularStackError(f"{what} is singular or not positive definite (info {info})")
    return X


def projector(J: np.ndarray, Minv: np.ndarray, damping: float = 0.0) -> np.ndarray:
    """Dynamically consistent null-space projector N = I - M^-1 J^T (J M^-1 J^T)^-1 J.

    N acts on accelerations (J N = 0); its transpose N^T on torques (J M^-1 N^T = 0).

    Args:
        J: stacked task Jacobian (m, nv); Minv: M^-1, or Mc^-1 with contacts (nv, nv).
        damping: added to the diagonal of J M^-1 J^T (damped least squares), in its
            units (1/kg for a CoM task).
    """
    MinvJT = Minv.dot(J.T)
    return identity(Minv.shape[0]) - MinvJT.dot(_solve_lambda(J, MinvJT, J, damping))


def project(J: np.ndarray, Minv: np.ndarray, tau: np.ndarray, damping: float = 0.0) -> np.ndarray:
    """N^T tau = tau - J^T (J M^-1 J^T)^-1 J M^-1 tau, without forming N (`projector`)."""
    MinvJT = Minv.dot(J.T)
    return tau - J.T.dot(_solve_lambda(J, MinvJT, MinvJT.T.dot(tau), damping))


def _solve_lambda(J: np.ndarray, MinvJT: np.ndarray, B: np.ndarray, damping: float) -> np.ndarray:
    """(J M^-1 J^T + damping I)^-1 B."""
    L_inv = J.dot(MinvJT)
    if damping:
        L_inv = L_inv + damping * identity(L_inv.shape[0])
    return spd_solve(L_inv, B, "J M^-1 J^T")


@dataclass(slots=True, eq=False)
class ContactDynamics:
    """Basis-free closed-chain terms at a State (module docstring).

    Attributes:
        MinvJcT: M^-1 Jc^T (nv, k).
        Lc: contact-space inertia (Jc M^-1 Jc^T)^-1 (k, k).
        Mc_inv: constrained inverse inertia Gamma M_a^-1 Gamma^T (nv, nv); M^-1 without
            contacts.
        qdd_c: acceleration due to the contact drift, -M^-1 Jc^T Lc Jc_dot v (nv,).
    """

    MinvJcT: np.ndarray
    Lc: np.ndarray
    Mc_inv: np.ndarray
    qdd_c: np.ndarray


def _contact_dynamics(state: State) -> ContactDynamics:
    Minv = state.Minv
    if not state.nk:
        return ContactDynamics(np.zeros((state.nv, 0)), np.zeros((0, 0)), Minv, np.zeros(state.nv))
    MinvJcT = Minv.dot(state.Jc.T)
    Lc = spd_solve(state.Jc.dot(MinvJcT), identity(state.nk), "the contact Jacobian Jc M^-1 Jc^T")
    B = MinvJcT.dot(Lc)
    return ContactDynamics(MinvJcT, Lc, Minv - B.dot(MinvJcT.T), -B.dot(state.contact_drift))


def contact_dynamics(state: State) -> ContactDynamics:
    """The `ContactDynamics` of `state` (computed once per State)."""
    return state.memo("contact_dynamics", _contact_dynamics)


def forward_dynamics(state: State, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint accelerations and contact forces produced by torques `tau`.

    Solves M qdd + h = S tau + Jc^T lambda with Jc qdd = -Jc_dot v (eq. (2), (7)).

    Returns:
        (qdd (nv,) [rad/s^2], lambda (k,) [N]).
    """
    cd = contact_dynamics(state)
    # na == nv means S = I (RobotModel allows no other square S)
    f = (tau if state.na == state.nv else state.actuation.dot(tau)) - state.h
    qdd = cd.Mc_inv.dot(f) + cd.qdd_c
    if not state.nk:
        return qdd, np.zeros(0)
    lam = -cd.Lc.dot(state.contact_drift + state.Jc.dot(state.Minv.dot(f)))
    return qdd, lam


def nullspace_basis(Jc: np.ndarray) -> np.ndarray:
    """An orthonormal basis Gamma (nv, nv - k) of null(Jc), by a complete QR of Jc^T.

    Raises:
        SingularStackError: if Jc (k, nv) does not have full row rank k.
    """
    k, nv = Jc.shape
    if k == 0:
        return np.eye(nv)
    Q, R = np.linalg.qr(Jc.T, mode="complete")
    d = np.abs(np.diag(R))
    if k > nv or d.min() <= 1e-12 * max(1.0, d.max()):
        raise SingularStackError(f"the contact Jacobian ({k} x {nv}) is rank deficient")
    return Q[:, k:]


@dataclass(slots=True, eq=False)
class ReducedModel:
    """Explicit reduced dynamics (11) at a State: M_a qdd_a + h_a = tau_a.

    Attributes:
        Gamma: orthonormal basis of null(Jc) (nv, nv - k), qdot = Gamma qdot_a (10).
        M_a: Gamma^T M Gamma; h_a: Gamma^T (M qdd_p + h); g_a: Gamma^T g.
        qdd_p: minimum-norm solution of Jc qdd = -Jc_dot v, so qdd = Gamma qdd_a + qdd_p.
    """

    Gamma: np.ndarray
    M_a: np.ndarray
    h_a: np.ndarray
    g_a: np.ndarray
    qdd_p: np.ndarray

    @classmethod
    def from_state(cls, state: State) -> ReducedModel:
        """The reduced model of `state` (Gamma from `nullspace_basis`)."""
        G = nullspace_basis(state.Jc)
        if state.nk:
            qdd_p = -np.linalg.lstsq(state.Jc, state.contact_drift, rcond=None)[0]
        else:
            qdd_p = np.zeros(state.nv)
        return cls(G, G.T @ state.M @ G, G.T @ (state.M @ qdd_p + state.h), G.T @ state.g, qdd_p)

    def reduce(self, J: np.ndarray) -> np.ndarray:
        """A task Jacobian in reduced coordinates, J_a = J Gamma."""
        return J @ self.Gamma

    def lift(self, qdd_a: np.ndarray) -> np.ndarray:
        """Joint accelerations from reduced ones, Gamma qdd_a + qdd_p."""
        return self.Gamma @ qdd_a + self.qdd_p


def _weight_matrix(W: np.ndarray, n: int) -> np.ndarray:
    W = np.asarray(W, dtype=float)
    if W.shape == (n,):
        W = np.diag(W)
    if W.shape != (n, n) or not np.all(np.isfinite(W)):
        raise InvalidParameterError(f"W must be ({n},) or ({n}, {n}) and finite, got {W.shape}")
    return W


def distribute(
    Gamma: np.ndarray, tau_a: np.ndarray, W: np.ndarray, tau_d: np.ndarray
) -> np.ndarray:
    """Eq. (27) as written: tau = (Gamma^T)^{+W} tau_a + (I - (Gamma^T)^{+W} Gamma^T) tau_d.

    Args:
        Gamma: basis of null(Jc) (nv, nv - k); tau_a: reduced torques (nv - k,) [N m].
        W: positive definite weight, (nv, nv) or its diagonal (nv,).
        tau_d: desired torques (nv,) [N m].

    Returns:
        tau (nv,) [N m], the minimizer of ||tau - tau_d||_W with Gamma^T tau = tau_a.
    """
    W = _weight_matrix(W, Gamma.shape[0])
    WinvG = np.linalg.solve(W, Gamma)
    pinv = WinvG @ np.linalg.inv(Gamma.T @ WinvG)  # (Gamma^T)^{+W}
    return pinv @ tau_a + tau_d - pinv @ (Gamma.T @ tau_d)


def distribute_torques(
    state: State, r: np.ndarray, W: np.ndarray | None = None, tau_d: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (27) without a basis: the torque closest to tau_d with Gamma^T tau = Gamma^T r.

    Args:
        state: gives Jc (the active contacts).
        r: any torque (nv,) with the wanted tau_a = Gamma^T r, e.g. M qdd + h [N m].
        W: weight (nv, nv) or diagonal (nv,), positive definite; None for I.
        tau_d: desired torques (nv,) [N m]; None for 0.

    Returns:
        (tau, mu): tau = r - Jc^T mu [N m]; mu (k,) [N] is the contact force when r is
        M qdd + h (the dynamics then read M qdd + h = tau + Jc^T mu).
    """
    if state.nk == 0:
        return r, np.zeros(0)
    if state.na != state.nv:
        raise InvalidParameterError(
            f"the eq. (27) distribution needs full actuation (na = nv), got na={state.na}, "
            f"nv={state.nv}; use a QP solver"
        )
    Jc = state.Jc
    e = r if tau_d is None else r - tau_d
    if W is None:
        JW = Jc
    else:
        W = np.asarray(W)
        JW = Jc * W if W.ndim == 1 else Jc.dot(W)
    mu = spd_solve(JW.dot(Jc.T), JW.dot(e), "Jc W Jc^T")
    return r - Jc.T.dot(mu), mu
