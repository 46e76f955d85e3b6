"""Tests of wbc.reduced: Gamma, the reduced model (7)-(11), forward dynamics, eq. (27)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg as sla

from wbc.apps.bench import biped_scenario
from wbc.exceptions import InvalidParameterError, SingularStackError
from wbc.model import Contact, RobotModel
from wbc.reduced import (
    ReducedModel,
    contact_dynamics,
    distribute,
    distribute_torques,
    forward_dynamics,
    nullspace_basis,
    project,
    projector,
)

SC = biped_scenario()
RNG = np.random.default_rng(7)
DOUBLE = [SC.robot.update(*SC.states["double"][i]) for i in (0, 20, 40)]
W_DIAG = np.array([10.0, 1.0, 2.0, 1.0, 0.5])


def spd(n: int) -> np.ndarray:
    A = RNG.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


@pytest.mark.parametrize("state", DOUBLE)
def test_gamma_is_an_orthonormal_nullspace_basis(state) -> None:
    G = nullspace_basis(state.Jc)
    assert G.shape == (5, 3)
    np.testing.assert_allclose(state.Jc @ G, 0.0, atol=1e-12)
    np.testing.assert_allclose(G.T @ G, np.eye(3), atol=1e-12)
    with pytest.raises(SingularStackError, match="rank"):
        nullspace_basis(np.vstack([state.Jc, state.Jc[:1]]))


@pytest.mark.parametrize("state", DOUBLE)
def test_reduced_model_and_constrained_inverse_inertia(state) -> None:
    red = ReducedModel.from_state(state)
    G = red.Gamma
    np.testing.assert_allclose(red.M_a, G.T @ state.M @ G)
    np.testing.assert_allclose(state.Jc @ red.qdd_p, -state.contact_drift, atol=1e-10)
    # Gamma M_a^-1 Gamma^T is the basis-free Mc^-1 the solvers use
    cd = contact_dynamics(state)
    np.testing.assert_allclose(G @ np.linalg.solve(red.M_a, G.T), cd.Mc_inv, atol=1e-10)
    # (11): the reduced dynamics give the constrained forward dynamics
    tau = RNG.uniform(-50, 50, 5)
    qdd, lam = forward_dynamics(state, tau)
    qdd_a = np.linalg.solve(red.M_a, G.T @ tau - red.h_a)
    np.testing.assert_allclose(red.lift(qdd_a), qdd, atol=1e-9)
    np.testing.assert_allclose(state.M @ qdd + state.h, tau + state.Jc.T @ lam, atol=1e-9)
    np.testing.assert_allclose(state.Jc @ qdd, -state.contact_drift, atol=1e-9)
    np.testing.assert_allclose(red.reduce(state.J_com), state.J_com @ G)
    np.testing.assert_allclose(red.g_a, G.T @ state.g)


def test_forward_dynamics_without_contacts() -> None:
    state = SC.robot.update(*SC.states["single"][5])
    tau = RNG.uniform(-50, 50, 5)
    qdd, lam = forward_dynamics(state, tau)
    assert lam.shape == (0,)
    np.testing.assert_allclose(state.M @ qdd + state.h, tau, atol=1e-9)


def constrained_lsq(G: np.ndarray, tau_a: np.ndarray, W: np.ndarray, tau_d: np.ndarray):
    """min (tau - tau_d)^T W (tau - tau_d) s.t. G^T tau = tau_a, by its KKT system."""
    n, m = G.shape
    K = np.block([[2 * W, G], [G.T, np.zeros((m, m))]])
    return np.linalg.solve(K, np.concatenate((2 * W @ tau_d, tau_a)))[:n]


@pytest.mark.parametrize("full_W", [False, True])
@pytest.mark.parametrize("state", DOUBLE)
def test_distribution_eq27(state, full_W: bool) -> None:
    G = nullspace_basis(state.Jc)
    W = spd(5) if full_W else np.diag(W_DIAG)
    tau_a = RNG.uniform(-30, 30, 3)
    tau_d = RNG.uniform(-30, 30, 5)
    tau = distribute(G, tau_a, W if full_W else W_DIAG, tau_d)
    np.testing.assert_allclose(G.T @ tau, tau_a, atol=1e-10)
    np.testing.assert_allclose(tau, constrained_lsq(G, tau_a, W, tau_d), atol=1e-9)
    # minimal: any other torque with the same tau_a has a larger W-norm
    other = tau + state.Jc.T @ RNG.normal(size=2)
    np.testing.assert_allclose(G.T @ other, tau_a, atol=1e-9)
    assert (other - tau_d) @ W @ (other - tau_d) > (tau - tau_d) @ W @ (tau - tau_d)
    # basis independent: Gamma -> Gamma R with tau_a -> R^T tau_a
    R = RNG.normal(size=(3, 3)) + 3 * np.eye(3)
    np.testing.assert_allclose(distribute(G @ R, R.T @ tau_a, W, tau_d), tau, atol=1e-8)
    # the basis-free form of the solvers: any r with Gamma^T r = tau_a
    r = np.linalg.lstsq(G.T, tau_a, rcond=None)[0] + state.Jc.T @ RNG.normal(size=2)
    tau2, mu = distribute_torques(state, r, W if full_W else W_DIAG, tau_d)
    np.testing.assert_allclose(tau2, tau, atol=1e-9)
    np.testing.assert_allclose(tau2, r - state.Jc.T @ mu, atol=1e-9)


def test_distribution_defaults_and_errors() -> None:
    state = DOUBLE[0]
    G = nullspace_basis(state.Jc)
    r = RNG.uniform(-30, 30, 5)
    tau, _ = distribute_torques(state, r)  # W = I, tau_d = 0: least-norm torque
    np.testing.assert_allclose(tau, distribute(G, G.T @ r, np.ones(5), np.zeros(5)), atol=1e-9)
    np.testing.assert_allclose(tau, sla.null_space(state.Jc) @ (sla.null_space(state.Jc).T @ r))
    single = SC.robot.update(*SC.states["single"][0])
    np.testing.assert_array_equal(distribute_torques(single, r)[0], r)
    with pytest.raises(InvalidParameterError, match="W must be"):
        distribute(G, G.T @ r, np.ones(4), np.zeros(5))


# ---------------------------------------------------------------- mutation-testing pass
# (docs/testing.md, "Mutation testing": each test names the mutants it kills)


def test_reduced_model_without_contacts_is_the_full_model() -> None:
    """Kills: qdd_p = None / np.zeros(None) in ReducedModel.from_state (no contacts)."""
    state = SC.robot.update(*SC.states["single"][5])
    red = ReducedModel.from_state(state)
    np.testing.assert_array_equal(red.Gamma, np.eye(5))
    np.testing.assert_array_equal(red.qdd_p, np.zeros(5))
    np.testing.assert_allclose(red.M_a, state.M)
    np.testing.assert_allclose(red.h_a, state.h)
    np.testing.assert_allclose(red.g_a, state.g)
    np.testing.assert_allclose(red.lift(np.ones(5)), np.ones(5))


def test_project_and_projector_exact_and_damped() -> None:
    """N^T tau of `project` is `projector`'s, exact by default and damped when asked.

    Kills: project's default damping 0 -> 1; projector passing damping=None."""
    state = DOUBLE[1]
    J, Minv = state.J_com[[0, 2]], state.Minv
    tau = RNG.normal(size=5)
    N = projector(J, Minv)
    np.testing.assert_allclose(J @ N, 0.0, atol=1e-10)
    np.testing.assert_allclose(project(J, Minv, tau), N.T @ tau, atol=1e-10)
    np.testing.assert_allclose(J @ Minv @ project(J, Minv, tau), 0.0, atol=1e-10)
    d = 0.05
    L = np.linalg.inv(J @ Minv @ J.T + d * np.eye(2))
    Nd = np.eye(5) - Minv @ J.T @ L @ J
    np.testing.assert_allclose(projector(J, Minv, d), Nd, atol=1e-10)
    np.testing.assert_allclose(project(J, Minv, tau, d), Nd.T @ tau, atol=1e-10)
    assert np.abs(Nd - N).max() > 1e-3  # the damping matters at this size


def test_forward_dynamics_through_the_actuation_matrix() -> None:
    """A floating base (S = [0; I], na < nv): tau enters as S tau.

    Kills: forward_dynamics using tau itself (`... or True`) or S.dot(None)."""
    model = pin.buildSampleModelHumanoid()
    na = model.nv - 6
    feet = ("rleg_effector_body", "lleg_effector_body")
    S = np.vstack((np.zeros((6, na)), np.eye(na)))
    robot = RobotModel(model, frames=feet, contacts=[Contact(f) for f in feet], actuation=S)
    rng = np.random.default_rng(3)
    q = pin.neutral(model)
    q[7:] += rng.uniform(-0.2, 0.2, na)
    v = rng.uniform(-0.3, 0.3, model.nv)
    tau = rng.uniform(-20.0, 20.0, na)
    for contacts in ((), feet):
        state = robot.update(q, v, contacts)
        qdd, lam = forward_dynamics(state, tau)
        rhs = S @ tau + (state.Jc.T @ lam if state.nk else 0.0)
        np.testing.assert_allclose(state.M @ qdd + state.h, rhs, atol=1e-8)
        if state.nk:
            np.testing.assert_allclose(state.Jc @ qdd, -state.contact_drift, atol=1e-8)


def test_weights_may_be_any_real_sequence() -> None:
    """W is converted to floats: exact fractions give the float answer.

    Kills: np.asarray(W) without dtype=float in _weight_matrix (an object array)."""
    state = DOUBLE[0]
    G = nullspace_basis(state.Jc)
    tau_a, tau_d = RNG.uniform(-30, 30, 3), RNG.uniform(-30, 30, 5)
    exact = [Fraction(10), Fraction(1), Fraction(2), Fraction(1), Fraction(1, 2)]
    np.testing.assert_allclose(
        distribute(G, tau_a, exact, tau_d), distribute(G, tau_a, W_DIAG, tau_d), atol=1e-12
    )


def test_contact_dynamics_shapes_and_single_support_forces() -> None:
    """ContactDynamics has the documented shapes with and without contacts; the force of
    a distribution without contacts is empty. Kills: MinvJcT / Lc of wrong shape or None
    in _contact_dynamics, np.zeros(1) returned by distribute_torques in single support."""
    # fresh States: contact_dynamics is memoized per State
    single = SC.robot.update(*SC.states["single"][0])
    double = SC.robot.update(*SC.states["double"][0])
    for state in (single, double):
        cd = contact_dynamics(state)
        k = state.nk
        assert cd.MinvJcT.shape == (5, k) and cd.Lc.shape == (k, k)
        np.testing.assert_allclose(cd.MinvJcT, state.Minv @ state.Jc.T, atol=1e-12)
        if k:
            np.testing.assert_allclose(
                cd.Lc, np.linalg.inv(state.Jc @ state.Minv @ state.Jc.T), rtol=1e-9
            )
    assert distribute_torques(single, np.ones(5))[1].shape == (0,)


def test_nullspace_basis_of_a_square_full_rank_jacobian_is_empty() -> None:
    """Kills: k >= nv refused in nullspace_basis (a square Jc has a 0-column basis)."""
    assert nullspace_basis(np.eye(3)).shape == (3, 0)
    with pytest.raises(SingularStackError):
        nullspace_basis(np.ones((4, 3)))
