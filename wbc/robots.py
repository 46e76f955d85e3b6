"""Real robots in 3-D from example-robot-data (the optional extra ``pip install "wbc[robots]"``).

    robot = load_robot("talos")                    # a RobotModel
    q0 = reference_configuration(robot)            # half sitting
    state = robot.update(q0, np.zeros(robot.nv), contacts=TALOS_SOLES)

| name    | robot                              | nq, nv | tracked frames                      |
|---------|------------------------------------|--------|-------------------------------------|
| `ur5`   | Universal Robots UR5, fixed base   | 6, 6   | `tool0` (end effector)              |
| `panda` | Franka Emika Panda with its hand   | 9, 9   | `panda_hand_tcp` (end effector)     |
| `talos` | PAL Talos humanoid, free flyer     | 39, 38 | soles, grippers; contacts: the soles|

A free-flyer robot gets the actuation S = [0; I] (its joints are actuated, the base is
not) and point contacts at its soles (3 force components each, activated by name in
`RobotModel.update`). Joint limits come with the model (`wbc.constraints.JointLimits`
reads them). Loading a robot reads its URDF and meshes (~1 s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wbc.exceptions import MissingExtraError, UnknownNameError
from wbc.model import Contact, RobotModel

#: Talos's sole frames (its contacts)
TALOS_SOLES = ("left_sole_link", "right_sole_link")
#: the key of the loader's reference configuration in `model.referenceConfigurations`
REFERENCE = "default"


@dataclass(frozen=True)
class RobotSpec:
    """What wbc adds to an example-robot-data robot: its tracked frames, its contacts and
    whether its root is a free flyer (then S = [0; I])."""

    frames: tuple[str, ...]
    contacts: tuple[str, ...] = ()
    free_flyer: bool = False


ROBOTS = {
    "ur5": RobotSpec(frames=("tool0",)),
    "panda": RobotSpec(frames=("panda_hand_tcp",)),
    "talos": RobotSpec(
        frames=(*TALOS_SOLES, "gripper_left_base_link", "gripper_right_base_link"),
        contacts=TALOS_SOLES,
        free_flyer=True,
    ),
}


def _example_robot_data():
    try:
        import example_robot_data
    except ImportError as err:
        raise MissingExtraError(
            "wbc.robots needs example-robot-data, which is not installed: "
            'pip install "wbc[robots]"'
        ) from err
    return example_robot_data


def load_robot(
    name: str,
    frames: Sequence[str] = (),
    contacts: Sequence[Contact] | None = None,
) -> RobotModel:
    """The RobotModel of example-robot-data's robot `name` (module docstring).

    Args:
        name: one of `ROBOTS` (UnknownNameError lists them).
        frames: frames to track besides the robot's own (`RobotSpec.frames`).
        contacts: its contacts; None: point contacts at `RobotSpec.contacts`.

    The loader's reference configuration is kept in the model's
    `referenceConfigurations` (`reference_configuration`). MissingExtraError when
    example-robot-data is not installed.
    """
    spec = ROBOTS.get(name) if isinstance(name, str) else None
    if spec is None:
        raise UnknownNameError("robot", name, list(ROBOTS))
    erd = _example_robot_data()
    loaded = erd.load(name)
    model = loaded.model
    if REFERENCE not in model.referenceConfigurations:
        model.referenceConfigurations[REFERENCE] = np.array(loaded.q0, dtype=float)
    actuation = None
    if spec.free_flyer:
        na = model.nv - 6
        actuation = np.vstack((np.zeros((6, na)), np.eye(na)))
    if contacts is None:
        contacts = [Contact(frame) for frame in spec.contacts]
    return RobotModel(
        model,
        frames=tuple(dict.fromkeys([*spec.frames, *frames])),
        contacts=contacts,
        actuation=actuation,
    )


def reference_configuration(robot: RobotModel) -> np.ndarray:
    """The loader's reference configuration (nq,) of a `load_robot` robot (a copy):
    zeros for the UR5, the Panda's ready pose, Talos half sitting."""
    return np.array(robot.model.referenceConfigurations[REFERENCE], dtype=float)


__all__ = ["ROBOTS", "RobotSpec", "load_robot", "reference_configuration"]
