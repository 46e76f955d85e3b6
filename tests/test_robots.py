"""Tests of wbc.robots: example-robot-data's robots as RobotModels, the missing extra,
unknown names, and a 3-D humanoid (Talos) solved by hqp with its joint limits."""

from __future__ import annotations

import functools
import sys

import numpy as np
import pinocchio as pin
import pytest

from wbc.constraints import FrictionCone, JointLimits, NormalForce
from wbc.exceptions import MissingExtraError, UnknownNameError, WbcError
from wbc.robots import ROBOTS, TALOS_SOLES, load_robot, reference_configuration
from wbc.solvers import get_solver
from wbc.stack import Stack
from wbc.tasks.generic import ComTask, PostureTask, TorqueTask

#: (nq, nv, na, tracked frames: the robot's, then the corners of its surface contacts)
DIMS = {
    "ur5": (6, 6, 6, ("tool0",)),
    "panda": (9, 9, 9, ("panda_hand_tcp",)),
    "talos": (
        39,
        38,
        32,
        (
            *TALOS_SOLES,
            "gripper_left_base_link",
            "gripper_right_base_link",
            *(f"{s}/corner_{i}" for s in TALOS_SOLES for i in range(4)),
        ),
    ),
}


@functools.cache
def robot(name: str):
    return load_robot(name)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_each_robot_loads_and_updates(name: str) -> None:
    nq, nv, na, frames = DIMS[name]
    r = robot(name)
    assert (r.nq, r.nv, r.actuation.shape[1]) == (nq, nv, na)
    assert r.frame_names == frames
    for q in (pin.neutral(r.model), reference_configuration(r)):
        state = r.update(q, np.zeros(nv))
        assert state.M.shape == (nv, nv) and np.all(np.linalg.eigvalsh(state.M) > 0)
        assert state.mass > 1.0 and np.allclose(state.gravity, [0.0, 0.0, -9.81])
        for f in frames:
            assert np.all(np.isfinite(state.frame(f).pos)) and state.frame(f).J.shape == (6, nv)


def test_reference_configurations() -> None:
    np.testing.assert_array_equal(reference_configuration(robot("ur5")), np.zeros(6))
    talos = robot("talos")
    np.testing.assert_array_equal(
        reference_configuration(talos), talos.model.referenceConfigurations["half_sitting"]
    )
    feet = talos.update(reference_configuration(talos), np.zeros(38))
    for sole in TALOS_SOLES:  # half sitting: the soles on the ground plane z = 0
        assert abs(feet.frame(sole).pos[2]) < 1e-3


def test_extra_frames_and_talos_contacts() -> None:
    ur5 = load_robot("ur5", frames=("wrist_1_link", "tool0"))
    assert ur5.frame_names == ("tool0", "wrist_1_link")
    talos = robot("talos")
    state = talos.update(reference_configuration(talos), np.zeros(38), contacts=TALOS_SOLES)
    # surface contacts: four 3-D corner forces per sole, Jc of rank 6 per sole
    assert state.nk == 24 and state.Jc.shape == (24, 38)
    assert np.linalg.matrix_rank(state.Jc) == 12
    assert tuple(state.contact_set.surfaces) == TALOS_SOLES
    points = load_robot("talos", contact_type="point")
    state = points.update(reference_configuration(points), np.zeros(38))  # declared: both
    assert state.nk == 6 and state.Jc.shape == (6, 38) and not state.contact_set.surfaces
    assert points.update(reference_configuration(points), np.zeros(38), ()).nk == 0
    np.testing.assert_array_equal(talos.actuation[:6], 0.0)
    np.testing.assert_array_equal(talos.actuation[6:], np.eye(32))


def test_talos_stands_with_hqp_within_its_joint_limits() -> None:
    """Both soles on the ground, the CoM asked 2 cm lower above a posture and a torque
    level: the QP meets the dynamics, the CoM task and every constraint (the URDF's
    joint limits included)."""
    talos = robot("talos")
    q0 = reference_configuration(talos)
    state = talos.update(q0, np.zeros(38), contacts=TALOS_SOLES)
    com = ComTask(kp=50.0, kd=10.0, target=state.com - [0.0, 0.0, 0.02])
    joints = list(range(6, 38))
    posture = PostureTask(target=q0[7:], joints=joints, q_indices=[j + 1 for j in joints],
                          kp=10.0, kd=5.0)  # fmt: skip
    stack = Stack().add(com, level=0).add(posture, level=1)
    stack.add(TorqueTask(weights=1.0, na=32), level=2)
    stack.constrain(JointLimits(dt=0.01)).constrain(FrictionCone(0.7)).constrain(NormalForce())
    sol = get_solver("hqp").solve(stack, state)
    lam = sol.x[38 + 32 :]
    np.testing.assert_allclose(
        state.M @ sol.qdd + state.h, talos.actuation @ sol.tau + state.Jc.T @ lam, atol=1e-6
    )
    assert sol.violation <= 1e-6
    np.testing.assert_allclose(sol.residuals["com"], 0.0, atol=1e-6)
    assert sum(f[2] for f in sol.forces.values()) > 700.0  # it carries its ~85 kg


def test_a_missing_extra_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "example_robot_data", None)  # import raises ImportError
    with pytest.raises(MissingExtraError, match=r'pip install "wbc\[robots\]"') as err:
        load_robot("ur5")
    assert isinstance(err.value, WbcError) and isinstance(err.value, ImportError)
    assert isinstance(err.value.__cause__, ImportError)


@pytest.mark.parametrize("name", ["ur6", "Talos", "", 5, None])
def test_an_unknown_robot_lists_the_robots(name) -> None:
    with pytest.raises(UnknownNameError, match="available: panda, talos, ur5"):
        load_robot(name)
