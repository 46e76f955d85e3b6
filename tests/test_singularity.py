"""Tests of the singularity-avoidance task, eq. (24)-(25)."""

from __future__ import annotations

import numpy as np
import pytest
import taskcheck

from wbc.exceptions import InvalidParameterError
from wbc.model import RobotModel
from wbc.sim import biped
from wbc.tasks import SingularityAvoidanceTask

ROBOT = RobotModel(biped.build_model(), frames=biped.FRAMES)
RNG = np.random.default_rng(13)
L2 = 0.48 * 0.48  # l_shank l_thigh [m^2]
STANCE = {"name": "stance"}
SWING = {"name": "swing", "foot": "swing_foot", "knee": "swing_knee_frame"}


def random_qv() -> tuple[np.ndarray, np.ndarray]:
    return biped.STANDING + 0.5 * RNG.standard_normal(5), RNG.standard_normal(5)


def fd_errors(task, q, v, h=1e-6, **update) -> tuple[float, float]:
    return taskcheck.fd_errors(ROBOT, task, q, v, RNG, h, **update)


@pytest.mark.parametrize(("leg", "knee"), [(STANCE, 1), (SWING, 3)])
def test_manipulability_is_l1_l2_sin_knee(leg, knee):
    task = SingularityAvoidanceTask(**leg)
    for _ in range(5):
        q, v = random_qv()
        m, J, drift = task.manipulability(ROBOT.update(q, v))
        assert m == pytest.approx(L2 * abs(np.sin(q[knee])), abs=1e-12)
        s = np.sign(np.sin(q[knee]))  # closed form: J only on the knee column
        np.testing.assert_allclose(J, L2 * s * np.cos(q[knee]) * np.eye(5)[knee], atol=1e-12)
        assert drift == pytest.approx(-L2 * abs(np.sin(q[knee])) * v[knee] ** 2, abs=1e-12)


@pytest.mark.parametrize("leg", [STANCE, SWING])
@pytest.mark.parametrize("knee_side", [None, 1])
def test_jacobian_and_drift_by_finite_differences(leg, knee_side):
    task = SingularityAvoidanceTask(knee_side=knee_side, **leg)
    for _ in range(5):
        err_J, err_bias = fd_errors(task, *random_qv())
        assert err_J < 1e-8 and err_bias < 1e-7


def test_inactive_above_threshold():
    task = SingularityAvoidanceTask(m0=0.05)
    q = biped.STANDING.copy()
    q[1] = 0.5  # m = 0.11 > m0
    assert not task.is_active(ROBOT.update(q, np.zeros(5)))
    q[1] = 0.1  # m = 0.023 < m0
    assert task.is_active(ROBOT.update(q, np.zeros(5)))


@pytest.mark.parametrize(("leg", "knee", "bend"), [(STANCE, 1, 0.1), (SWING, 3, -0.1)])
def test_torque_pushes_away_from_the_singularity(leg, knee, bend):
    q = biped.STANDING.copy()
    q[knee] = bend  # nearly straight knee, bent the human way
    v = np.zeros(5)
    v[knee] = -0.5 * bend  # straightening further
    state = ROBOT.update(q, v)
    task = SingularityAvoidanceTask(m0=0.05, force_kp=2e4, force_kd=1e3, **leg)
    eq = task.compute(state)
    m, J, _ = task.manipulability(state)
    force = -(2e4 * (m - 0.05) + 1e3 * J @ v)  # eq. (25)
    np.testing.assert_allclose(eq.force_ref, [force])
    tau = eq.J.T @ eq.force_ref
    assert force > 0 and np.sign(tau[knee]) == np.sign(bend)  # bends the knee further
    m_dd = J @ state.solve_M(tau)  # the torque's share of m_kin's acceleration
    assert m_dd > 0
    acc = task.compute(state).acc_ref  # acceleration form: m_dd = -kp e - kd m_dot
    np.testing.assert_allclose(acc, -100.0 * (m - 0.05) - 20.0 * J @ v)
    assert acc[0] > 0


def test_signed_measure_pushes_a_wrongly_bent_knee_back():
    q = biped.STANDING.copy()
    q[1] = -0.3  # stance knee bent backwards: |m| is large, the signed m negative
    state = ROBOT.update(q, np.zeros(5))
    assert not SingularityAvoidanceTask().is_active(state)
    signed = SingularityAvoidanceTask(knee_side=1)
    assert signed.is_active(state)
    eq = signed.compute(state)
    assert (eq.J.T @ eq.force_ref)[1] > 0  # towards a forward bend


def test_invalid_parameters_raise_naming_the_value():
    with pytest.raises(InvalidParameterError, match=r"m0.*-0\.1"):
        SingularityAvoidanceTask(m0=-0.1)
    with pytest.raises(InvalidParameterError, match=r"knee_side.*2"):
        SingularityAvoidanceTask(knee_side=2)
    with pytest.raises(InvalidParameterError, match="force_kp"):
        SingularityAvoidanceTask(force_kp=float("nan"))


# ---------------------------------------------------------------- mutation-testing pass


def test_changing_knee_side_recomputes_at_the_same_state():
    """The per-State cache is keyed by knee_side too. Kills: `last[1] != knee_side` in
    SingularityAvoidanceTask.manipulability (a stale value after a change)."""
    task = SingularityAvoidanceTask(**STANCE)
    q = biped.STANDING.copy()
    q[1] = -0.3  # the knee bent the wrong way: a x b < 0
    state = ROBOT.update(q, np.zeros(5))
    m_abs = task.manipulability(state)[0]
    task.knee_side = 1
    m_signed = task.manipulability(state)[0]
    assert m_abs == pytest.approx(-m_signed) and m_abs > 0


def test_defaults_and_knee_side_values():
    """Kills: the default name and force gains, a bool accepted as knee_side (`and` for
    `or`), and -1 refused ((1, +1) / (1, -2))."""
    task = SingularityAvoidanceTask()
    assert task.name == "singularity_stance" and task.m0 == 0.05
    np.testing.assert_array_equal(
        [task.kp, task.kd, task.force_kp, task.force_kd], [[100.0], [20.0], [2e4], [1e3]]
    )
    assert SingularityAvoidanceTask(knee_side=-1).knee_side == -1
    with pytest.raises(InvalidParameterError, match="knee_side"):
        SingularityAvoidanceTask(knee_side=True)
