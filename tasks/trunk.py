"""Trunk orientation task, eq. (21) last row and (23).

theta_T is the planar angle of a trunk frame's local x axis, from the plane's first
axis towards its second (x towards z): for the biped's trunk frame it is
q1 + q2 + q5 (pi/2 upright). Its rate is n . omega with n = e_a x e_b the plane's
normal (for the x-z plane n = -e_y, so theta_dot = -omega_y), exact for planar motion:
a robot whose trunk frame turns about another axis is refused (UnsupportedModelError,
`wbc.tasks.planar`); use `wbc.tasks.pose.RotationTask` there.

    acceleration form (21):  theta_dd = theta_dd_d + k_P e~ + k_D e~_dot
    force form (23):         F = k_P e~ + k_D e~_dot + g_theta

with e~ = theta_d - theta and e~_dot = theta_dot_d - theta_dot.

Compiled rows: the TRUNK row kernel of `wbc.tasks.paper_kernels` (a_ff = theta_d_ddot,
v_d = theta_d_dot) when g_theta is zero for every State (`gravity_kernel_ok`), else
`residual` and `feedforward`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from wbc import checks
from wbc.model import State
from wbc.program import frame_offset
from wbc.stack import register_task
from wbc.task import Task
from wbc.tasks import kinds
from wbc.tasks.planar import check_planar
from wbc.tasks.slip_com import (
    PLANE,
    _GravityMode,
    check_gravity_projection,
    check_plane,
    gravity_kernel_ok,
    gravity_projection,
)


class _Reference:
    """theta_d, theta_d_dot or theta_d_ddot (finite), kept in kernel_params too."""

    def __init__(self, index: int) -> None:
        self.index = index

    def __set_name__(self, owner: type, name: str) -> None:
        self.name, self.attr = name, "_" + name

    def __get__(self, task: object, owner: type | None = None) -> object:
        return self if task is None else getattr(task, self.attr)

    def __set__(self, task: object, value: float) -> None:
        x = checks.finite(self.name, value)
        setattr(task, self.attr, x)
        task.kernel_params[self.index] = x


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
        self.kernel_params = np.zeros(3)  # theta_d, its rate and acceleration
        self.set_reference(theta_d, theta_d_dot, theta_d_ddot)
        self.gravity_mode, self.subtree_joints = check_gravity_projection(
            gravity_projection, subtree_joints
        )
        self.frame = checks.text("frame", frame)
        self.plane = check_plane(plane)
        e = np.eye(3)
        self._normal = np.cross(e[self.plane[0]], e[self.plane[1]])
        self._last: tuple | None = None  # (State, theta_d, its residual)
        self._planar_for = None  # the robot last found planar (`_check_robot`)

    row_kernel = "wbc.tasks.paper_kernels:rows"
    gravity_mode = _GravityMode()
    theta_d = _Reference(kinds.TRUNK_THETA)
    theta_d_dot = _Reference(kinds.TRUNK_RATE)
    theta_d_ddot = _Reference(kinds.TRUNK_ACC)

    def set_reference(self, theta: float, rate: float = 0.0, acc: float = 0.0) -> None:
        """Set theta_Td [rad], its rate [rad/s] and acceleration [rad/s^2]."""
        self.theta_d, self.theta_d_dot, self.theta_d_ddot = theta, rate, acc

    def kernel_spec(self, robot) -> tuple[int, list[int], np.ndarray] | None:
        """The TRUNK rows (`wbc.tasks.paper_kernels`) when the gravity projection is
        zero on `robot` (`gravity_kernel_ok`); None (Python) otherwise, or for a subclass
        with its own `angle`."""
        if type(self).angle is not TrunkOrientationTask.angle or not gravity_kernel_ok(
            robot, self.gravity_mode, self.plane
        ):
            return None
        ints = [frame_offset(robot, self.frame), *self.plane]
        self._check_robot(robot)
        return kinds.TRUNK, ints, self._normal.astype(float)

    def _check_robot(self, robot) -> None:
        """UnsupportedModelError unless the trunk frame of `robot` turns about the plane
        normal only (`wbc.tasks.planar`; once per robot)."""
        if robot is not self._planar_for:
            who = f"TrunkOrientationTask {self.name!r}"
            check_planar(robot, self.frame, self._normal, np.array([1.0, 0.0, 0.0]), who)
            self._planar_for = robot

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
        self._check_robot(state.robot)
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
