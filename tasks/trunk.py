"""Trunk orientation task, eq. (21) last row and (23).

theta_T is the planar angle of a trunk frame's local x axis, from the plane's first
axis towards its second (x towards z): for the biped's trunk frame it is
q1 + q2 + q5 (pi/2 upright). Its rate is n . omega with n = e_a x e_b the plane's
normal (for the x-z plane n = -e_y, so theta_dot = -omega_y), exact for planar motion.

    acceleration form (21):  theta_dd = theta_dd_d + k_P e~ + k_D e~_dot
    force form (23):         F = k_P e~ + k_D e~_dot + g_theta

with e~ = theta_d - theta and e~_dot = theta_dot_d - theta_dot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from wbc import checks
from wbc.model import State
from wbc.stack import register_task
from wbc.task import Task
from wbc.tasks.slip_com import (
    PLANE,
    check_gravity_projection,
    check_plane,
    gravity_projection,
)


@register_task("trunk_orientation")
class TrunkOrientationTask(Task):
    """Track a desired trunk angle theta_Td (default upright, pi/2).

    The error is e = theta_T - theta_Td wrapped to [-pi, pi). The desired rate and
    acceleration enter through the feed-forward terms (acc_ff = theta_dd_d + k_D
    theta_dot_d, force_ff = g_theta + k_D,f theta_dot_d), so that the base class's
    PD on e and J v gives the laws of the module docstring.

    Args:
        name: task name.
        theta_d: desired angle [rad]; theta_d_dot [rad/s], theta_d_ddot [rad/s^2].
        kp, kd: acceleration gains [1/s^2], [1/s] of eq. (21).
        force_kp, force_kd: force gains [N m/rad], [N m s/rad] of eq. (23).
        gravity_projection: g_theta of eq. (23), see
            `wbc.tasks.slip_com.gravity_projection`.
        subtree_joints: velocity indices of the joints carrying only the trunk
            (for "subtree").
        frame: a frame fixed to the trunk whose local x axis is the trunk's axis.
        plane: axes (horizontal, vertical) of the sagittal plane.

    Gains are starting values for the Table II biped, not the paper's.
    """

    def __init__(
        self,
        name: str = "trunk",
        *,
        theta_d: float = math.pi / 2,
        theta_d_dot: float = 0.0,
        theta_d_ddot: float = 0.0,
        kp: float = 400.0,
        kd: float = 40.0,
        force_kp: float = 1500.0,
        force_kd: float = 150.0,
        gravity_projection: str = "nullspace",
        subtree_joints: Sequence[int] = (4,),
        frame: str = "trunk_tip",
        plane: Sequence[int] = PLANE,
    ) -> None:
        super().__init__(name, 1, kp, kd, force_kp, force_kd)
        self.set_reference(theta_d, theta_d_dot, theta_d_ddot)
        self.gravity_mode, self.subtree_joints = check_gravity_projection(
            gravity_projection, subtree_joints
        )
        self.frame = checks.text("frame", frame)
        self.plane = check_plane(plane)
        e = np.eye(3)
        self._normal = np.cross(e[self.plane[0]], e[self.plane[1]])
        self._last: tuple | None = None  # (State, theta_d, its residual)

    def set_reference(self, theta: float, rate: float = 0.0, acc: float = 0.0) -> None:
        """Set theta_Td [rad], its rate [rad/s] and acceleration [rad/s^2]."""
        self.theta_d = checks.finite("theta_d", theta)
        self.theta_d_dot = checks.finite("theta_d_dot", rate)
        self.theta_d_ddot = checks.finite("theta_d_ddot", acc)

    def angle(self, state: State) -> float:
        """theta_T [rad] of the trunk frame."""
        x_axis = state.frame(self.frame).rot[:, 0]
        return math.atan2(x_axis[self.plane[1]], x_axis[self.plane[0]])

    def residual(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # feedforward needs J too: a State is immutable, so its residual is kept
        last = self._last
        if last is not None and last[0] is state and last[1] == self.theta_d:
            return last[2]
        f = state.frame(self.frame)
        e = (self.angle(state) - self.theta_d + math.pi) % (2.0 * math.pi) - math.pi
        out = np.array([e]), self._normal.dot(f.J[3:])[None, :], self._normal.dot(f.drift[3:, None])
        self._last = (state, self.theta_d, out)
        return out

    def feedforward(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        J = self.residual(state)[1]
        g = gravity_projection(
            state, J, self.gravity_mode, subtree=self.subtree_joints, plane=self.plane
        )
        return (
            self.theta_d_ddot + self.kd * self.theta_d_dot,
            g + self.force_kd * self.theta_d_dot,
        )
