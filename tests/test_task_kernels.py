"""Compiled task rows (`wbc.tasks.kernels`) equal the tasks' Python `compute` on real states.

`Task.compute` (residual + feedforward + the PD law, in numpy) is the oracle of each
task type's row kernel: `Stack.compute` evaluates the same task through its kernel.
Every target combination (none, position, rate, acceleration) and three robots (the
planar biped, pinocchio's 3-D floating-base humanoid and a chain planar about a tilted
axis) are covered; the 3-D pose and rotation tasks: tests/test_pose_task.py.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pinocchio as pin
import pytest

from wbc import program
from wbc.model import RobotModel
from wbc.sim.biped import FRAMES, build_model
from wbc.stack import Stack
from wbc.tasks.generic import ComTask, FrameTask, OrientationTask, PostureTask

RNG = np.random.default_rng(11)


def _biped():
    robot = RobotModel(build_model(), frames=FRAMES)
    q = np.array([1.4, 0.4, 2.9, -0.4, -0.23]) + RNG.uniform(-0.3, 0.3, 5)
    return robot, q, RNG.uniform(-1.5, 1.5, 5)


def _humanoid():
    model = pin.buildSampleModelHumanoid()
    robot = RobotModel(model, frames=("rarm_effector_body", "chest2_body"))
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    return robot, q, RNG.uniform(-1.0, 1.0, model.nv)


TILT = (0.3, -1.0, 0.2)


def _tilted():
    """A planar 3-link chain turning about the tilted axis TILT (OrientationTask's
    general-normal path needs a robot that is planar about that normal)."""
    model = pin.Model()
    n = np.array(TILT) / np.linalg.norm(TILT)
    step = pin.SE3(np.eye(3), np.cross(n, [0.0, 0.0, 1.0]) * 0.4)
    parent = 0
    for i in range(3):
        parent = model.addJoint(
            parent, pin.JointModelRevoluteUnaligned(n), pin.SE3.Identity() if i == 0 else step,
            f"j{i}",
        )  # fmt: skip
        model.appendBodyToJoint(parent, pin.Inertia.FromBox(1.0, 0.1, 0.2, 0.3), pin.SE3.Identity())
    model.addFrame(pin.Frame("tip", parent, step, pin.FrameType.OP_FRAME))
    robot = RobotModel(model, frames=("tip",))
    return robot, RNG.uniform(-1.0, 1.0, 3), RNG.uniform(-1.5, 1.5, 3)


def _tasks(robot):
    frame = robot.frame_names[-1]
    gains = {"kp": 30.0, "kd": 7.0, "force_kp": 300.0, "force_kd": 20.0}
    yield ComTask("com", axes=(0, 2), gravity_compensation=True, **gains)
    yield ComTask("com3", axes=(0, 1, 2), **gains)
    yield FrameTask("frame", frame=frame, axes=(0, 1, 2), **gains)
    yield FrameTask("frame_z", frame=frame, axes=(2,), **gains)
    # the planar angle on the planar robots only (the humanoid refuses it: test_planar.py)
    if robot.model.nq == 5:
        yield OrientationTask("angle", frame=frame, **gains)
    elif robot.model.nq == 3:
        yield OrientationTask("angle_tilted", frame=frame, normal=TILT, **gains)
    nv, nq = robot.nv, robot.nq
    joints = tuple(sorted({0, 2, nv - 1}))
    q_idx = tuple(j + nq - nv for j in joints)
    yield PostureTask("posture", joints=joints, q_indices=q_idx, **gains)


@pytest.mark.parametrize("robot_case", [_biped, _humanoid, _tilted])
def test_row_kernels_equal_the_python_tasks(robot_case) -> None:
    robot, q, v = robot_case()
    state = robot.update(q, v)
    for task in _tasks(robot):
        assert type(task).row_kernel is not None
        k = task.dim
        for has in itertools.product((False, True), repeat=3):
            target, rate, acc = (RNG.uniform(-1, 1, k) if h else None for h in has)
            task.target, task.target_vel, task.target_acc = target, rate, acc
            stack = Stack().add(task)
            eqs = stack.compute(state)
            assert not stack._layouts[()].python, "the kernel path was not taken"
            ref = task.compute(state)
            for attr in ("J", "bias", "error", "acc_ref", "force_ref"):
                np.testing.assert_allclose(
                    getattr(eqs, attr), getattr(ref, attr), rtol=1e-12, atol=1e-12,
                    err_msg=f"{task.name} {attr} with targets {has}",
                )  # fmt: skip


class _Shifted(ComTask):
    """A subclass overriding residual: its rows must come from Python, not the kernel."""

    def residual(self, state):
        e, J, bias = super().residual(state)
        return e + 1.0, J, bias


def test_a_subclass_overriding_residual_is_evaluated_in_python() -> None:
    robot, q, v = _biped()
    state = robot.update(q, v)
    task = _Shifted("c", axes=(0, 2), kp=2.0, target=[0.0, 0.9])
    stack = Stack().add(task)
    eqs = stack.compute(state)
    assert stack._layouts[()].python and not stack._layouts[()].groups
    np.testing.assert_allclose(eqs.error, task.compute(state).error, rtol=0, atol=0)
    np.testing.assert_allclose(eqs.error, state.com[[0, 2]] - [0.0, 0.9] + 1.0)


def test_kernel_layout_follows_the_robot() -> None:
    """A stack used with another robot rebuilds its kernel tables (mass, offsets)."""
    robot, q, v = _biped()
    other = RobotModel(build_model(), frames=FRAMES[::-1])
    task = FrameTask("f", frame="swing_foot", axes=(0, 2), target=[0.1, 0.0])
    stack = Stack().add(task)
    for r in (robot, other, robot):
        s = r.update(q, v)
        np.testing.assert_allclose(stack.compute(s).error, task.compute(s).error, atol=1e-15)
    assert program.frame_offset(robot, "swing_foot") != program.frame_offset(other, "swing_foot")


def test_orientation_error_is_wrapped_to_minus_pi_pi() -> None:
    """Targets more than pi away: the kernel's error wraps as the Python task's does."""
    robot, q, v = _biped()
    state = robot.update(q, v)
    task = OrientationTask("t", frame="hip", kp=1.0)
    theta = task.angle(state)
    for offset in (3.0, -3.0, 3.5, -3.5, 6.0, -9.0):
        task.target = theta + offset
        e = Stack().add(task).compute(state).error[0]
        assert -math.pi <= e < math.pi
        assert e == pytest.approx((-offset + math.pi) % (2.0 * math.pi) - math.pi, abs=1e-12)
        assert e == pytest.approx(task.compute(state).error[0], abs=1e-12)
