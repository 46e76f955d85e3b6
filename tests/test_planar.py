"""Planar-only tasks refuse robots that are not planar where they measure (wbc.tasks.planar)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.exceptions import InvalidParameterError, UnsupportedModelError
from wbc.model import RobotModel
from wbc.sim import biped
from wbc.stack import Stack
from wbc.tasks import TrunkOrientationTask
from wbc.tasks.generic import OrientationTask
from wbc.tasks.planar import PLANAR_TOL, check_planar

HUMANOID = pin.buildSampleModelHumanoid()
ROBOT3D = RobotModel(HUMANOID, frames=("chest2_body",))


def _humanoid_state():
    q = pin.neutral(HUMANOID)
    return ROBOT3D.update(q, np.zeros(HUMANOID.nv))


def test_orientation_task_refuses_a_3d_robot_in_both_paths() -> None:
    """The kernel layout and the Python residual both refuse it, naming the joint and
    what to use instead; nothing is computed first."""
    state = _humanoid_state()
    with pytest.raises(UnsupportedModelError, match=r"root_joint.*RotationTask"):
        Stack().add(OrientationTask("a", frame="chest2_body", target=0.3)).compute(state)
    with pytest.raises(UnsupportedModelError, match=r"'root_joint' \(JointModelFreeFlyer\)"):
        OrientationTask("a", frame="chest2_body").residual(state)
    with pytest.raises(UnsupportedModelError, match="not planar"):
        OrientationTask("a", frame="chest2_body").angle(state)
    assert issubclass(UnsupportedModelError, InvalidParameterError)


def test_a_fixed_base_3d_arm_is_refused_at_its_first_off_axis_joint() -> None:
    arm = pin.buildSampleModelManipulator()  # joints about x, y, z, y, x, y
    robot = RobotModel(arm, frames=("shoulder1_body", "effector_body"))
    state = robot.update(pin.neutral(arm), np.zeros(arm.nv))
    about_x = {"normal": (1, 0, 0), "reference": (0, 1, 0), "frame_axis": (0, 1, 0)}
    OrientationTask("x", frame="shoulder1_body", **about_x).residual(state)  # one joint, x
    with pytest.raises(UnsupportedModelError, match="'shoulder1_joint'"):
        OrientationTask("y", frame="shoulder1_body", frame_axis=(0, 0, 1)).residual(state)
    with pytest.raises(UnsupportedModelError, match="'shoulder2_joint'"):
        OrientationTask("x", frame="effector_body", **about_x).residual(state)


def test_the_biped_is_planar() -> None:
    """The biped turns about (0, -1, 0) everywhere: its orientation tasks keep working
    (either sign of the normal, any in-plane frame axis)."""
    robot = RobotModel(biped.build_model(), frames=biped.FRAMES)
    state = robot.update(biped.STANDING, np.zeros(5))
    for task in (
        OrientationTask("a", frame="hip", target=1.5),
        OrientationTask("b", frame="swing_foot", normal=(0, 1, 0), frame_axis=(0, 0, 1)),
        TrunkOrientationTask(),
    ):
        Stack().add(task).compute(state)
        task.residual(state)


def test_normal_off_the_joint_axes_and_axis_along_the_normal() -> None:
    robot = RobotModel(biped.build_model(), frames=biped.FRAMES)
    state = robot.update(biped.STANDING, np.zeros(5))
    with pytest.raises(UnsupportedModelError, match="stance_ankle"):
        OrientationTask("t", frame="hip", normal=(0.3, -1.0, 0.2)).residual(state)
    # within PLANAR_TOL of the axis is accepted (the Jacobian's relative error ~ the tilt)
    OrientationTask("t", frame="hip", normal=(0.1 * PLANAR_TOL, -1.0, 0.0)).residual(state)
    with pytest.raises(UnsupportedModelError, match=r"undefined.*frame_axis"):
        OrientationTask("t", frame="hip", frame_axis=(0, 1, 0)).residual(state)


def test_trunk_orientation_refuses_a_3d_robot() -> None:
    model = HUMANOID.copy()
    fid = model.getFrameId("chest2_body")
    model.addFrame(pin.Frame("trunk_tip", model.frames[fid].parentJoint, pin.SE3.Identity(),
                             pin.FrameType.OP_FRAME))  # fmt: skip
    robot = RobotModel(model, frames=("trunk_tip",))
    state = robot.update(pin.neutral(model), np.zeros(model.nv))
    task = TrunkOrientationTask(gravity_projection="none")
    with pytest.raises(UnsupportedModelError, match=r"TrunkOrientationTask.*RotationTask"):
        Stack().add(task).compute(state)
    with pytest.raises(UnsupportedModelError, match="root_joint"):
        task.residual(state)


def test_check_planar_accepts_a_chain_about_a_tilted_axis() -> None:
    from test_task_kernels import TILT, _tilted

    robot = _tilted()[0]
    n = np.array(TILT) / np.linalg.norm(TILT)
    check_planar(robot, "tip", n, np.array([1.0, 0.0, 0.0]), "t")
    check_planar(robot, "tip", -n, np.array([1.0, 0.0, 0.0]), "t")
    with pytest.raises(UnsupportedModelError, match="j0"):
        check_planar(robot, "tip", np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0]), "t")
