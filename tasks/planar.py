"""The check that a planar-only task's robot is planar where it measures.

`OrientationTask` and `TrunkOrientationTask` measure the angle theta of a frame axis
r = R a in the plane normal to n and take J = n^T J_angular, bias = n^T (angular
drift). With r' = omega x r and r_p the projection of r on the plane,

    theta_dot = n . omega - (omega . r_p) (r . n) / |r_p|^2,

so n^T J_angular is theta's Jacobian at every state iff omega stays parallel to n:
every joint moving the frame turns it about n only. "Planar" is checked precisely as:
each column of the frame's angular Jacobian (LOCAL_WORLD_ALIGNED) at the neutral
configuration is parallel to n (|c x n| <= PLANAR_TOL |c|; prismatic columns are 0),
which then holds at every configuration (a rotation about n maps n to itself; joints
whose axes depend on q, such as spherical or free-flyer joints, have columns along
several axes at the neutral configuration too and are refused), and r is not along n
(|r_p| > PLANAR_TOL, constant under rotations about n), else theta is undefined.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.exceptions import UnsupportedModelError

#: sine of the largest angle between a joint axis and the plane normal (the relative
#: error of J = n^T J_angular is of this order)
PLANAR_TOL = 1e-6


def check_planar(robot, frame: str, normal: np.ndarray, axis: np.ndarray, who: str) -> None:
    """Raise UnsupportedModelError unless `frame` of `robot` (a RobotModel) only turns
    about the unit `normal` and its unit `axis` is not along it (module docstring);
    `who` names the task in the message."""
    model = robot.model
    data = model.createData()
    q0 = pin.neutral(model)
    fid = model.getFrameId(frame)
    J = pin.computeFrameJacobian(model, data, q0, fid, pin.LOCAL_WORLD_ALIGNED)[3:]
    n = np.asarray(normal, dtype=float)
    instead = "use RotationTask (3-D orientation, log3) or PoseTask (wbc.tasks.pose)"
    for c in range(model.nv):
        col = J[:, c]
        if np.linalg.norm(np.cross(col, n)) > PLANAR_TOL * np.linalg.norm(col):
            j = next(j for j in range(1, model.njoints) if model.idx_vs[j] <= c
                     < model.idx_vs[j] + model.nvs[j])  # fmt: skip
            raise UnsupportedModelError(
                f"{who} measures an angle in the plane normal to {n.round(6).tolist()}, but "
                f"joint {model.names[j]!r} ({model.joints[j].shortname()}) turns frame "
                f"{frame!r} about {(col / np.linalg.norm(col)).round(6).tolist()}: the "
                f"robot is not planar there; {instead}"
            )
    pin.updateFramePlacement(model, data, fid)
    r = data.oMf[fid].rotation @ np.asarray(axis, dtype=float)
    if np.linalg.norm(r - r.dot(n) * n) <= PLANAR_TOL:
        raise UnsupportedModelError(
            f"{who}: the measured axis {np.asarray(axis).round(6).tolist()} of frame "
            f"{frame!r} is along the plane normal {n.round(6).tolist()}: its angle is "
            f"undefined; choose a frame_axis in the plane, or {instead}"
        )
