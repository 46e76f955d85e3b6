"""Tests of the generic tasks (wbc.tasks.generic): finite differences, targets, registry."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.exceptions import InvalidParameterError
from wbc.model import RobotModel
from wbc.sim import biped
from wbc.stack import task_types
from wbc.task import Task, check_equation
from wbc.tasks.generic import ComTask, FrameTask, OrientationTask, PostureTask, TorqueTask

ROBOT = RobotModel(biped.build_model(), frames=("hip", "swing_foot", "trunk_tip"))
RNG = np.random.default_rng(11)

# Targets make e = value - target, so that de/dq is the quantity's Jacobian.
TASKS = [
    ComTask(axes=(0, 2), target=(0.0, 0.0)),
    ComTask("com3", target=0.0),
    FrameTask("foot", frame="swing_foot", axes=(0, 2), target=(0.1, 0.0)),
    FrameTask("tip_z", frame="trunk_tip", axes=(2,), target=1.0),
    PostureTask(joints=(1, 3), target=(0.1, -0.2)),
    OrientationTask("trunk", frame="hip", target=1.5),
    # clockwise angle of the foot's z axis (stays in the x-z plane of this planar robot)
    OrientationTask("cw", frame="swing_foot", normal=(0, 1, 0), frame_axis=(0, 0, 1), target=0.3),
]


def value(task: Task, q: np.ndarray) -> np.ndarray:
    """The task quantity at q (error + target), by a fresh State."""
    return task.residual(ROBOT.update(q, np.zeros(5)))[0]


@pytest.mark.parametrize("task", TASKS, ids=lambda t: t.name)
def test_jacobian_and_drift_by_finite_differences(task: Task) -> None:
    """J = de/dq, and Jdot v = d/dt (J v) along q + v t."""
    q = biped.STANDING + RNG.uniform(-0.5, 0.5, 5)
    v = RNG.uniform(-1.5, 1.5, 5)
    eps = 1e-6
    _, J, bias = task.residual(ROBOT.update(q, v))
    check_equation(task.compute(ROBOT.update(q, v)), 5)
    de = (value(task, q + eps * v) - value(task, q - eps * v)) / (2 * eps)
    np.testing.assert_allclose(de, J @ v, atol=1e-6)
    Jp = task.residual(ROBOT.update(q + eps * v, v))[1]
    Jm = task.residual(ROBOT.update(q - eps * v, v))[1]
    np.testing.assert_allclose((Jp - Jm) @ v / (2 * eps), bias, atol=1e-5)


def test_orientation_angle_is_the_trunk_angle() -> None:
    for _ in range(5):
        q = biped.STANDING + RNG.uniform(-1.0, 1.0, 5)
        s = ROBOT.update(q, np.zeros(5))
        theta = OrientationTask("t", frame="hip").angle(s)
        assert np.cos(theta - biped.trunk_angle(q)) == pytest.approx(1.0)
    task = OrientationTask("t", frame="hip", target=np.pi / 2 + 2 * np.pi)  # wrapped error
    s = ROBOT.update(biped.STANDING, np.zeros(5))
    assert abs(task.residual(s)[0][0]) < 1e-12


def test_tracking_feedforward() -> None:
    s = ROBOT.update(biped.STANDING, np.zeros(5))
    com = ComTask(
        axes=(0, 2),
        kp=4.0,
        kd=2.0,
        force_kd=3.0,
        target=s.com[[0, 2]],
        target_vel=(0.1, 0.2),
        target_acc=(1.0, -1.0),
        gravity_compensation=True,
    )
    eq = com.compute(s)
    np.testing.assert_allclose(eq.acc_ref, [1.0 + 0.2, -1.0 + 0.4])
    m = s.mass
    np.testing.assert_allclose(eq.force_ref, [m * 1.0 + 0.3, m * -1.0 + 0.6 + m * 9.81])
    com.target = None  # no position error
    np.testing.assert_array_equal(com.compute(s).error, [0.0, 0.0])
    with pytest.raises(InvalidParameterError, match="target_vel"):
        com.target_vel = (np.nan, 0.0)


def test_posture_and_torque_tasks() -> None:
    s = ROBOT.update(biped.STANDING, np.zeros(5))
    posture = PostureTask(target=np.zeros(5), kp=1.0)
    eq = posture.compute(s)
    np.testing.assert_allclose(eq.acc_ref, -biped.STANDING)
    np.testing.assert_array_equal(eq.J, np.eye(5))
    torque = TorqueTask(weights=(10.0, 1.0, 1.0, 1.0, 1.0), target=np.arange(5.0))
    eq = torque.compute(s)
    assert eq.space == "torque" and torque.space == "torque"
    np.testing.assert_array_equal(eq.acc_ref, np.arange(5.0))
    np.testing.assert_array_equal(torque.weights, [10.0, 1.0, 1.0, 1.0, 1.0])
    assert TorqueTask(na=5).compute(s).acc_ref.tolist() == [0.0] * 5
    with pytest.raises(InvalidParameterError, match="na = 5"):
        TorqueTask(na=4).compute(s)
    with pytest.raises(InvalidParameterError, match="> 0"):
        TorqueTask(weights=(1.0, 0.0))
    with pytest.raises(InvalidParameterError, match="needs"):
        TorqueTask()


def test_bad_arguments() -> None:
    with pytest.raises(InvalidParameterError, match="axes"):
        ComTask(axes=(0, 4))
    with pytest.raises(InvalidParameterError, match="parallel"):
        OrientationTask("t", frame="hip", normal=(1, 0, 0), reference=(2, 0, 0))
    with pytest.raises(InvalidParameterError, match="joints"):
        PostureTask(joints=(1, 1))
    with pytest.raises(InvalidParameterError, match="out of range"):
        PostureTask(joints=(7,)).compute(ROBOT.update(biped.STANDING, np.zeros(5)))
    with pytest.raises(InvalidParameterError, match="q_indices"):
        PostureTask(joints=(1, 2), q_indices=(2,))


def test_registered_types() -> None:
    assert {"com", "frame", "posture", "orientation", "torque"} <= set(task_types())


def test_orientation_general_normal_matches_the_axis_slice() -> None:
    """A normal off the coordinate axes takes the product path; near -y it agrees."""
    s = ROBOT.update(biped.STANDING + 0.3, np.full(5, 0.5))
    a = OrientationTask("a", frame="hip", target=1.0).residual(s)
    b = OrientationTask("b", frame="hip", target=1.0, normal=(1e-7, -1.0, 0.0)).residual(s)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y, atol=1e-6)


# ---------------------------------------------------------------- mutation-testing pass
# (docs/testing.md, "Mutation testing": each test names the mutants it kills)


def test_posture_defaults_targets_and_joint_checks() -> None:
    """Kills in PostureTask: the default name and zero gains, target_vel / target_acc /
    weights not passed on, the out-of-range tests (`and`, `>`), and a Jacobian kept
    for a robot with another nv (`J.shape[1] == nv`)."""
    import pinocchio as pin

    state = ROBOT.update(biped.STANDING, np.zeros(5))
    plain = PostureTask(nv=5)
    assert plain.name == "posture"
    moving_state = ROBOT.update(biped.STANDING, np.ones(5))
    eq = PostureTask(nv=5, target=np.ones(5)).compute(moving_state)
    np.testing.assert_array_equal(eq.acc_ref, 0.0)  # zero gains by default (e, edot != 0)
    np.testing.assert_array_equal(eq.force_ref, 0.0)
    moving = PostureTask(
        joints=(1, 3),
        target_vel=(1.0, 2.0),
        target_acc=(0.5, -0.5),
        weights=(2.0, 3.0),
        kd=4.0,
        force_kd=10.0,
    )
    eq = moving.compute(ROBOT.update(biped.STANDING, np.zeros(5)))
    np.testing.assert_allclose(eq.acc_ref, [0.5 + 4.0, -0.5 + 8.0])
    np.testing.assert_allclose(eq.force_ref, [0.5 + 10.0, -0.5 + 20.0])  # m_eff = 1
    np.testing.assert_array_equal(moving.weights, [2.0, 3.0])
    for bad in ({"joints": (7,)}, {"joints": (5,)}, {"joints": (1,), "q_indices": (5,)}):
        with pytest.raises(InvalidParameterError, match="out of range"):
            PostureTask(**bad).compute(state)
    # a floating base (nq = nv + 1): a joint index nv is out of range although q has it
    human = RobotModel(pin.buildSampleModelHumanoid())
    nv = human.model.nv
    free = human.update(pin.neutral(human.model), np.zeros(nv))
    with pytest.raises(InvalidParameterError, match="out of range"):
        PostureTask(joints=(nv,), q_indices=(nv,)).compute(free)
    arm = RobotModel(pin.buildSampleModelManipulator())
    task = PostureTask(joints=(0, 1), target=(0.0, 0.0))
    assert task.compute(state).J.shape == (2, 5)
    other = arm.update(pin.neutral(arm.model), np.zeros(arm.model.nv))
    assert task.compute(other).J.shape == (2, arm.model.nv)


def test_frame_task_force_feedforward_uses_unit_mass() -> None:
    """Kills: _TrackingTask.feedforward_mass returning another value than 1."""
    state = ROBOT.update(biped.STANDING, np.zeros(5))
    task = FrameTask("foot", frame="swing_foot", axes=(0, 2), target_acc=(2.0, -1.0))
    np.testing.assert_allclose(task.compute(state).force_ref, [2.0, -1.0])


def test_orientation_defaults_and_a_non_unit_normal():
    """Zero gains by default; a normal given with any length is normalized. Kills: the
    default gains of OrientationTask and `a * n` for `a / n` in _unit."""
    task = OrientationTask("t", frame="hip", target=1.0)
    np.testing.assert_array_equal([task.kp, task.kd, task.force_kp, task.force_kd], 0.0)
    state = ROBOT.update(biped.STANDING + 0.1, RNG.uniform(-1, 1, 5))
    long = OrientationTask("l", frame="hip", target=1.0, normal=(0.0, -3.0, 0.0), kp=5.0)
    unit = OrientationTask("u", frame="hip", target=1.0, kp=5.0)
    a, b = long.compute(state), unit.compute(state)
    np.testing.assert_allclose(a.J, b.J)
    np.testing.assert_allclose(a.bias, b.bias)
    assert long.angle(state) == pytest.approx(unit.angle(state))


def test_generic_defaults_and_every_argument_kept() -> None:
    """Zero gains and no gravity compensation by default; the default TorqueTask name
    and weight; every target, rate, acceleration and weight argument reaches the task.
    Kills: the default gains / flag / name / weight of ComTask, FrameTask, TorqueTask,
    and arguments passed on as None (FrameTask, OrientationTask, _TrackingTask)."""
    for task in (ComTask(), FrameTask("f", frame="hip")):
        np.testing.assert_array_equal([task.kp, task.kd, task.force_kp, task.force_kd], 0.0)
    assert ComTask().gravity_compensation is False
    torque = TorqueTask(na=5)
    assert torque.name == "torque" and torque.weights.tolist() == [1.0] * 5
    kw = {"target_vel": (0.1, 0.2), "target_acc": (1.0, -1.0), "weights": (2.0, 3.0)}
    for task in (
        ComTask(axes=(0, 2), target=(0.0, 1.0), **kw),
        FrameTask("f", frame="hip", axes=(0, 2), target=(0.0, 1.0), **kw),
    ):
        np.testing.assert_array_equal(task.target, [0.0, 1.0])
        np.testing.assert_array_equal(task.target_vel, [0.1, 0.2])
        np.testing.assert_array_equal(task.target_acc, [1.0, -1.0])
        np.testing.assert_array_equal(task.weights, [2.0, 3.0])
    o = OrientationTask("o", frame="hip", target=1.0, target_vel=0.5, target_acc=0.2, weights=4.0)
    assert (o.target[0], o.target_vel[0], o.target_acc[0], o.weights[0]) == (1.0, 0.5, 0.2, 4.0)


def test_target_and_weight_validation() -> None:
    """Kills in _optional: its fast paths accepting a NaN or wrongly shaped float64 array
    or an int array as is, a float for a 2-row task not broadcast, a list for a 1-row
    task escaping untyped; in _TrackingTask: negative weights accepted, zero or 0.5
    refused; in _axes: repeated axes accepted."""
    with pytest.raises(InvalidParameterError):
        ComTask(axes=(0, 2), target=np.array([np.nan, 1.0]))
    with pytest.raises(InvalidParameterError):
        ComTask(axes=(0, 2), target=np.zeros(3))
    assert PostureTask(joints=(1, 2), target=np.array([1, 2])).target.dtype == np.float64
    np.testing.assert_array_equal(ComTask(axes=(0, 2), target=0.5).target, [0.5, 0.5])
    assert OrientationTask("o", frame="hip", target=[1.0]).target.tolist() == [1.0]
    with pytest.raises(InvalidParameterError, match="weights"):
        ComTask(axes=(0, 2), weights=(-1.0, 1.0))
    assert ComTask(axes=(0, 2), weights=(0.0, 0.5)).weights.tolist() == [0.0, 0.5]
    with pytest.raises(InvalidParameterError, match="axes"):
        ComTask(axes=(0, 0))


def test_force_feedforward_with_only_a_rate_or_only_an_acceleration() -> None:
    """m_eff a_d alone, Kd_f v_d alone. Kills in _TrackingTask.feedforward: m / a,
    feedforward_mass(None), force_kd / v."""
    s = ROBOT.update(biped.STANDING, np.zeros(5))
    acc = ComTask(axes=(0, 2), target_acc=(1.0, -2.0)).compute(s)
    np.testing.assert_allclose(acc.force_ref, [s.mass, -2.0 * s.mass])
    vel = FrameTask("f", frame="hip", axes=(0, 2), force_kd=3.0, target_vel=(0.5, 2.0))
    np.testing.assert_allclose(vel.compute(s).force_ref, [1.5, 6.0])
    both = FrameTask(
        "b", frame="hip", axes=(0, 2), force_kd=3.0, target_vel=(0.5, 2.0), target_acc=(2.0, 4.0)
    )
    np.testing.assert_allclose(both.compute(s).force_ref, [2.0 + 1.5, 4.0 + 6.0])


def test_gravity_compensation_follows_the_robot() -> None:
    """One CoM task on two robots of different mass: -m g of each. Kills the cache test
    of ComTask.feedforward (key None or without the gravity, `==` for `!=`)."""
    import pinocchio as pin

    task = ComTask(axes=(0, 1, 2), gravity_compensation=True)
    arm = RobotModel(pin.buildSampleModelManipulator())
    moon = biped.build_model()
    moon.gravity.linear = np.array([0.0, 0.0, -1.62])  # same mass, other gravity
    robots = ((ROBOT, biped.STANDING), (RobotModel(moon), biped.STANDING))
    robots += ((arm, pin.neutral(arm.model)),)
    for robot, q in robots:
        s = robot.update(q, np.zeros(robot.model.nv))
        np.testing.assert_allclose(task.compute(s).force_ref, -s.mass * s.gravity)


def test_orientation_about_a_general_normal() -> None:
    """J = n^T J_angular for a normal that is not an axis, on a chain planar about it;
    its angular drift is zero, as every planar robot's. Kills: the axis slice used for
    any normal (`... or True`, `!=`). (The sign of the drift for a negative axis, once
    checked here on the 3-D humanoid, is moot now: a planar robot's n^T omegadot at
    qdd = 0 is zero and a 3-D robot is refused, tests/test_planar.py.)"""
    from test_task_kernels import TILT, _tilted

    robot, q, v = _tilted()
    s = robot.update(q, v)
    n = np.array(TILT) / np.linalg.norm(TILT)
    tilted = OrientationTask("t", frame="tip", normal=TILT, target=0.1)
    eq = tilted.compute(s)
    np.testing.assert_allclose(eq.J[0], n @ s.frame("tip").J[3:], atol=1e-12)
    np.testing.assert_allclose(eq.J[0], np.ones(3), atol=1e-12)  # each joint turns it by 1
    np.testing.assert_allclose(eq.bias, [0.0], atol=1e-12)


def test_target_descriptors_on_the_class() -> None:
    """On the class, a target attribute is its descriptor (introspection, help()).
    Kills: _Target.__get__ reading the instance attribute of None."""
    assert (ComTask.target.name, FrameTask.target_vel.name) == ("target", "target_vel")
