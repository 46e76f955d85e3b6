"""Tests of the trunk orientation task, eq. (21) last row and (23)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import taskcheck

from wbc.exceptions import InvalidParameterError
from wbc.model import RobotModel
from wbc.sim import biped
from wbc.tasks import TrunkOrientationTask
from wbc.tasks.slip_com import gravity_projection

ROBOT = RobotModel(biped.build_model(), frames=biped.FRAMES)
RNG = np.random.default_rng(5)


def random_qv() -> tuple[np.ndarray, np.ndarray]:
    return biped.STANDING + 0.4 * RNG.standard_normal(5), RNG.standard_normal(5)


def fd_errors(task, q, v, h=1e-6, **update) -> tuple[float, float]:
    return taskcheck.fd_errors(ROBOT, task, q, v, RNG, h, **update)


def test_angle_is_q1_q2_q5():
    task = TrunkOrientationTask()
    for _ in range(10):
        q, v = random_qv()
        state = ROBOT.update(q, v)
        wrapped = (task.angle(state) - biped.trunk_angle(q) + math.pi) % (2 * math.pi) - math.pi
        assert wrapped == pytest.approx(0.0, abs=1e-12)
        _, J, bias = task.residual(state)
        np.testing.assert_allclose(J, [[1.0, 1.0, 0.0, 0.0, 1.0]], atol=1e-12)
        np.testing.assert_allclose(bias, 0.0, atol=1e-12)


def test_jacobian_and_drift_by_finite_differences():
    task = TrunkOrientationTask()
    for _ in range(5):
        err_J, err_bias = fd_errors(task, *random_qv())
        assert err_J < 1e-7 and err_bias < 1e-6


def test_error_wraps_to_half_turn():
    q, v = random_qv()
    state = ROBOT.update(q, v)
    task = TrunkOrientationTask(theta_d=biped.trunk_angle(q) + 2 * math.pi + 0.1)
    assert task.residual(state)[0][0] == pytest.approx(-0.1, abs=1e-12)


def test_laws_with_a_moving_reference():
    q, v = random_qv()
    state = ROBOT.update(q, v)
    task = TrunkOrientationTask(
        theta_d=1.4, theta_d_dot=0.3, theta_d_ddot=-2.0, kp=50.0, kd=10.0,
        force_kp=800.0, force_kd=90.0, gravity_projection="dynamic",
    )  # fmt: skip
    eq = task.compute(state)
    theta = biped.trunk_angle(q)
    theta_dot = v[0] + v[1] + v[4]
    err = (1.4 - theta + math.pi) % (2 * math.pi) - math.pi
    acc = -2.0 + 50.0 * err + 10.0 * (0.3 - theta_dot)  # eq. (21), last row
    np.testing.assert_allclose(eq.acc_ref, [acc], rtol=1e-12)
    g_theta = gravity_projection(state, eq.J, "dynamic")
    force = 800.0 * err + 90.0 * (0.3 - theta_dot) + g_theta  # eq. (23)
    np.testing.assert_allclose(eq.force_ref, force, rtol=1e-12)


def test_invalid_parameters_raise_naming_the_value():
    with pytest.raises(InvalidParameterError, match=r"theta_d.*inf"):
        TrunkOrientationTask(theta_d=math.inf)
    with pytest.raises(InvalidParameterError, match=r"kd.*-3"):
        TrunkOrientationTask(kd=-3.0)
    with pytest.raises(InvalidParameterError, match="plane"):
        TrunkOrientationTask(plane=(0, 3))


# ---------------------------------------------------------------- mutation-testing pass


def test_subtree_gravity_uses_the_given_joints():
    """Kills: TrunkOrientationTask.feedforward dropping subtree_joints."""
    q, v = random_qv()
    state = ROBOT.update(q, v)
    task = TrunkOrientationTask(gravity_projection="subtree", subtree_joints=(3, 4))
    J = task.residual(state)[1]
    np.testing.assert_allclose(
        task.feedforward(state)[1], gravity_projection(state, J, "subtree", subtree=(3, 4))
    )


def test_documented_defaults_and_a_changed_reference_at_the_same_state():
    """The signature's defaults (upright, at rest; the starting gains), and a new
    reference at the same State is not served from the per-State cache. Kills: the
    default name, rate, acceleration and gains of TrunkOrientationTask and of
    set_reference, and `last[1] != theta_d` in residual."""
    task = TrunkOrientationTask()
    assert task.name == "trunk" and task.theta_d == pytest.approx(math.pi / 2)
    assert (task.theta_d_dot, task.theta_d_ddot) == (0.0, 0.0)
    np.testing.assert_array_equal(
        [task.kp, task.kd, task.force_kp, task.force_kd], [[400.0], [40.0], [1500.0], [150.0]]
    )
    task.set_reference(1.0)
    assert (task.theta_d, task.theta_d_dot, task.theta_d_ddot) == (1.0, 0.0, 0.0)
    state = ROBOT.update(*random_qv())
    e1 = task.residual(state)[0][0]
    task.set_reference(1.2)
    assert task.residual(state)[0][0] == pytest.approx(e1 - 0.2, abs=1e-12)
