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
not). Talos stands on surface contacts at its soles (`wbc.contacts.SurfaceContact`,
`TALOS_SOLE` length x width, four corner forces each, active unless `update` says
otherwise); `load_robot("talos", contact_type="point")` gives point contacts there
instead (3 force components each). Joint limits come with the model
(`wbc.constraints.JointLimits` reads them). Loading a robot reads its URDF and meshes
(~1 s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wbc import checks
from wbc.contacts import SurfaceContact
from wbc.exceptions import MissingExtraError, UnknownNameError
from wbc.model import Contact, RobotModel

#: Talos's sole frames (its contacts)
TALOS_SOLES = ("left_sole_link", "right_sole_link")
#: Talos's sole (length, width) [m] for its surface contacts, centred on the sole frame:
#: TSID's Talos demos, exercizes/talos_conf.py (lxp = lxn = 0.10, lyp = lyn = 0.065;
#: its notebook ex_1_com_sin_track_talos uses lxp 0.10, lxn 0.11, lyp = lyn = 0.069).
#: The sole of example-robot-data's collision mesh (talos_data/meshes/v2/
#: ankle_X_collision.stl, 0.107 m above the sole frame) spans x in [-0.116, 0.105],
#: y in [-0.0672, 0.0672] m: the 0.20 x 0.13 rectangle lies inside it (0.069 would not).
TALOS_SOLE = (0.20, 0.13)
#: how `load_robot` models a robot's contacts
CONTACT_TYPES = ("surface", "point")
#: the key of the loader's reference configuration in `model.referenceConfigurations`
REFERENCE = "default"


@dataclass(frozen=True)
class RobotSpec:
    """What wbc adds to an example-robot-data robot: its tracked frames, its contacts and
    whether its root is a free flyer (then S = [0; I])."""

    frames: tuple[str, ...]
    contacts: tuple[str, ...] = ()
    free_flyer: bool = False
    sole: tuple[float, float] | None = None  # (length, width) of surface contacts [m]


ROBOTS = {
    "ur5": RobotSpec(frames=("tool0",)),
    "panda": RobotSpec(frames=("panda_hand_tcp",)),
    "talos": RobotSpec(
        frames=(*TALOS_SOLES, "gripper_left_base_link", "gripper_right_base_link"),
        contacts=TALOS_SOLES,
        free_flyer=True,
        sole=TALOS_SOLE,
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
    contacts: Sequence[Contact | SurfaceContact] | None = None,
    contact_type: str = "surface",
) -> RobotModel:
    """The RobotModel of example-robot-data's robot `name` (module docstring).

    Args:
        name: one of `ROBOTS` (UnknownNameError lists them).
        frames: frames to track besides the robot's own (`RobotSpec.frames`).
        contacts: its contacts; None: those of `RobotSpec.contacts`, as `contact_type`.
        contact_type: "surface" (`SurfaceContact` of the robot's sole size, where it
            has one) or "point" (`Contact`, 3 force components).

    The loader's reference configuration is kept in the model's
    `referenceConfigurations` (`reference_configuration`). MissingExtraError when
    example-robot-data is not installed.
    """
    spec = ROBOTS.get(name) if isinstance(name, str) else None
    if spec is None:
        raise UnknownNameError("robot", name, list(ROBOTS))
    contact_type = checks.choice("contact type", contact_type, CONTACT_TYPES)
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
        if contact_type == "surface" and spec.sole is not None:
            contacts = [SurfaceContact(frame, *spec.sole) for frame in spec.contacts]
        else:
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


__all__ = [
    "CONTACT_TYPES",
    "ROBOTS",
    "TALOS_SOLE",
    "TALOS_SOLES",
    "RobotSpec",
    "load_robot",
    "reference_configuration",
]
