"""Tests of wbc.reduced: Gamma, the reduced model (7)-(11), forward dynamics, eq. (27)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from wbc.apps.bench import biped_scenario
from wbc.exceptions import InvalidParameterError, SingularStackError
from wbc.reduced import (
    ReducedModel,
    contact_dynamics,
    distribute,
    distribute_torques,
    forward_dynamics,
    nullspace_basis,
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
