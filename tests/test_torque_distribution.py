"""Tests of the double-support torque distribution, eq. (27): the task's contract, and the
library's distribution (`wbc.reduced.distribute_torques`, used by fl and nullspace)
against the paper's closed form with an explicit Gamma basis."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.exceptions import InvalidParameterError, ShapeError
from wbc.model import Contact, RobotModel
from wbc.reduced import distribute_torques
from wbc.sim import biped
from wbc.tasks import TorqueDistributionTask

ROBOT = RobotModel(
    biped.build_model(), frames=biped.FRAMES, contacts=[Contact("swing_foot", axes=(0, 2))]
)
RNG = np.random.default_rng(17)


Q_DOUBLE = np.array([1.9, 0.4, 2.1, -0.6, -0.3])  # only Jc matters here


def double_support_state():
    return ROBOT.update(Q_DOUBLE, np.zeros(5), contacts=("swing_foot",))


def double_support_gamma() -> np.ndarray:
    """Gamma (5, 3) of eq. (10): a basis of the velocities that keep the second foot still."""
    Jc = double_support_state().Jc
    return np.linalg.svd(Jc)[2][Jc.shape[0] :].T


def distribute(gamma, tau_a, weights, tau_d) -> np.ndarray:
    """Eq. (27) with (Gamma^T)^{+W} = W^-1 Gamma (Gamma^T W^-1 Gamma)^-1."""
    Winv_gamma = gamma / weights[:, None]
    pinv = Winv_gamma @ np.linalg.inv(gamma.T @ Winv_gamma)
    return pinv @ tau_a + (np.eye(weights.size) - pinv @ gamma.T) @ tau_d


def test_equation_contract():
    tau_d = np.array([0.0, 5.0, -1.0, 2.0, 0.5])
    task = TorqueDistributionTask(tau_d=tau_d)
    eq = task.compute(ROBOT.update(biped.STANDING, RNG.standard_normal(5)))
    assert task.space == eq.space == "torque"
    np.testing.assert_array_equal(eq.J, np.eye(5))
    np.testing.assert_array_equal(eq.bias, 0.0)
    np.testing.assert_array_equal(eq.acc_ref, tau_d)
    np.testing.assert_array_equal(eq.force_ref, tau_d)
    np.testing.assert_array_equal(task.weights, [10.0, 1.0, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(task.W, np.diag(task.weights))


def test_the_reference_formula_is_the_weighted_least_norm_torque():
    """The test's closed form (with explicit Gamma) is what eq. (27) says it is."""
    gamma = double_support_gamma()
    task = TorqueDistributionTask(tau_d=RNG.standard_normal(5))
    w, tau_d = task.weights, task.tau_d
    Winv_gamma = gamma / w[:, None]
    pinv = Winv_gamma @ np.linalg.inv(gamma.T @ Winv_gamma)
    P = np.eye(5) - pinv @ gamma.T
    np.testing.assert_allclose(gamma.T @ pinv, np.eye(3), atol=1e-12)  # right inverse
    np.testing.assert_allclose(P @ P, P, atol=1e-12)  # projector
    np.testing.assert_allclose(gamma.T @ P, 0.0, atol=1e-12)  # onto the null space of Gamma^T
    tau_a = 50.0 * RNG.standard_normal(3)
    tau = distribute(gamma, tau_a, w, tau_d)
    np.testing.assert_allclose(gamma.T @ tau, tau_a, atol=1e-10)  # tau_a = Gamma^T tau
    cost = (tau - tau_d) @ (w * (tau - tau_d))
    for n in (P @ RNG.standard_normal((5, 10))).T:  # every other such torque costs more
        assert (tau + n - tau_d) @ (w * (tau + n - tau_d)) > cost


@pytest.mark.parametrize("weights", [(10.0, 1.0, 1.0, 1.0, 1.0), (1.0, 4.0, 0.5, 2.0, 9.0)])
def test_library_distribution_equals_eq_27(weights):
    """`distribute_torques` with the task's W and tau_d gives eq. (27)'s torque."""
    state, gamma = double_support_state(), double_support_gamma()
    task = TorqueDistributionTask(weights=weights, tau_d=RNG.standard_normal(5))
    w = np.asarray(weights)
    for _ in range(5):
        r = 50.0 * RNG.standard_normal(5)  # any torque: its reduced part is Gamma^T r
        tau, mu = distribute_torques(state, r, task.weights, task.tau_d)
        np.testing.assert_allclose(tau, distribute(gamma, gamma.T @ r, w, task.tau_d), atol=1e-9)
        np.testing.assert_allclose(tau, r - state.Jc.T @ mu, atol=1e-12)
        # the full matrix W gives the same torque as its diagonal
        tau_full, _ = distribute_torques(state, r, task.W, task.tau_d)
        np.testing.assert_allclose(tau_full, tau, atol=1e-9)


def test_fl_applies_the_task_weights_of_eq_27():
    """fl in double support: the torque is eq. (27) of its own M qdd + h with the task's
    W and tau_d (a weighting bug in the solver path fails here)."""
    from wbc.solvers import get_solver
    from wbc.stack import Stack
    from wbc.tasks.generic import ComTask, OrientationTask

    state, gamma = double_support_state(), double_support_gamma()
    task = TorqueDistributionTask(tau_d=(0.0, 5.0, -1.0, 2.0, 0.5))
    com = ComTask(axes=(0, 2), target=state.com[[0, 2]] + [0.01, -0.02], kp=100.0, kd=20.0)
    trunk = OrientationTask("trunk", frame="hip", target=1.5, kp=100.0, kd=20.0)
    stack = Stack().add(com, level=0).add(trunk, level=0).add(task, level=1)
    sol = get_solver("fl").solve(stack, state)
    tau_a = gamma.T @ (state.M @ sol.qdd + state.h)
    np.testing.assert_allclose(sol.tau, distribute(gamma, tau_a, task.weights, task.tau_d),
                               atol=1e-8)  # fmt: skip
    # the ankle weight matters: uniform weights give another torque
    uniform = distribute(gamma, tau_a, np.ones(5), task.tau_d)
    assert np.abs(uniform - sol.tau).max() > 1e-3


def test_default_weights_penalize_the_ankle():
    state = double_support_state()
    r = np.array([40.0, -20.0, 30.0, 10.0, 5.0])
    ankle = distribute_torques(state, r, TorqueDistributionTask().weights)[0][0]
    uniform = distribute_torques(state, r, np.ones(5))[0][0]
    assert abs(ankle) < abs(uniform)


def test_invalid_parameters_raise():
    with pytest.raises(InvalidParameterError, match="weights"):
        TorqueDistributionTask(weights=(1.0, 0.0, 1.0, 1.0, 1.0))
    with pytest.raises(ShapeError, match="tau_d"):
        TorqueDistributionTask(tau_d=(1.0, 2.0))
    task = TorqueDistributionTask(weights=(1.0, 1.0, 1.0))
    with pytest.raises(ShapeError, match="3 entries"):
        task.compute(ROBOT.update(biped.STANDING, np.zeros(5)))


# ---------------------------------------------------------------- mutation-testing pass


def test_names_of_the_distribution_task():
    """Kills: TorqueDistributionTask's default name and the name not passed on."""
    assert TorqueDistributionTask().name == "torque_distribution"
    assert TorqueDistributionTask("td").name == "td"
