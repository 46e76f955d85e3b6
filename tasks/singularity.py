"""Singularity avoidance of a 2-link planar leg, eq. (24)-(25).

Manipulability. For a planar leg foot F -> knee K -> hip H with two revolute joints
(a whole-leg rotation and the knee), J_H, the hip velocity relative to the foot as a
function of the leg's two joints, is 2 x 2 and

    m_kin = sqrt(det(J_H J_H^T)) = |det J_H| = |a x b| = l_shank l_thigh |sin(knee)|  (24)

with a = x_K - x_F and b = x_H - x_K (det J_H = a x b for any choice of the leg's
"ankle" coordinate, since changing it is unimodular). The task evaluates a x b from
the three frames' positions, so J_kin = dm/dq and Jdot_kin v follow exactly from
the frames' Jacobians and Jdot v in the State:

    d(a x b) = da x b + a x db,   (a x b)'' = a'' x b + 2 a' x b' + a x b''.

For the biped, foot/knee/hip = stance_foot/stance_knee_frame/hip (stance leg) or
swing_foot/swing_knee_frame/hip (swing leg); both give a x b > 0 with the knee bent
forward. ``knee_side`` = +1 or -1 replaces |a x b| by the signed knee_side (a x b),
smooth through the straight knee, so that a knee bent the wrong way counts as below
the threshold and is pushed back (the paper's |.| is the default, None).

Control (active only when m_kin <= m0), with e = m_kin - m0 <= 0:

    force form (25):           F = -(k_P e + k_D J_kin qdot),  tau_SA = J_kin^T F
    acceleration form (QPs):   m_dd = -k_P' e - k_D' m_dot

The acceleration form asks m_kin to rise back to m0 with the dynamics of a critically
damped spring (for kd' = 2 sqrt(kp')); as an equality task it also brakes m_kin while
it rises, which is harmless because the task switches off above m0.

Compiled rows: the SINGULARITY row kernel of `wbc.tasks.paper_kernels`; `is_active`,
called every tick, reads the three positions from the State buffer (same value as
`manipulability`, a few float operations).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc import checks
from wbc.exceptions import InvalidParameterError
from wbc.model import State
from wbc.program import frame_offset
from wbc.stack import register_task
from wbc.task import Task
from wbc.tasks import kinds
from wbc.tasks.slip_com import PLANE, check_plane, plane_rows


@register_task("singularity_avoidance")
class SingularityAvoidanceTask(Task):
    """Keep a 2-link planar leg's manipulability above m0, eq. (24)-(25).

    Args:
        name: task name.
        foot, knee, hip: frames of the leg's foot point, knee and hip.
        m0: activation threshold [m^2] (0.05 ~ a knee bent by 12.5 deg on the
            Table II leg, whose maximum is l_shank l_thigh = 0.2304 m^2).
        knee_side: None for |a x b| (eq. (24)), or +1 / -1 for the signed measure.
        kp, kd: acceleration-form gains [1/s^2], [1/s].
        force_kp, force_kd: force-form gains k_P [N/m^3], k_D [N s/m^3] of eq. (25).
        plane: axes (horizontal, vertical) of the sagittal plane.

    Gains are starting values for the Table II biped, not the paper's.
    """

    def __init__(
        self,
        name: str = "singularity_stance",
        *,
        foot: str = "stance_foot",
        knee: str = "stance_knee_frame",
        hip: str = "hip",
        m0: float = 0.05,
        knee_side: int | None = None,
        kp: float = 100.0,
        kd: float = 20.0,
        force_kp: float = 2e4,
        force_kd: float = 1e3,
        plane: Sequence[int] = PLANE,
    ) -> None:
        super().__init__(name, 1, kp, kd, force_kp, force_kd)
        self.kernel_params = np.zeros(2)  # knee_side (0: |a x b|), m0
        self.foot, self.knee, self.hip = (
            checks.text("foot", foot), checks.text("knee", knee), checks.text("hip", hip)
        )
        self.m0 = m0
        self.knee_side = knee_side
        self.plane = check_plane(plane)
        self._last: tuple | None = None  # (State, knee_side, its manipulability)
        self._positions: tuple | None = None  # (robot, buffer indices of the 3 positions)

    row_kernel = "wbc.tasks.paper_kernels:rows"

    @property
    def m0(self) -> float:
        """Activation threshold [m^2] (> 0)."""
        return self._m0

    @m0.setter
    def m0(self, value: float) -> None:
        self._m0 = self.kernel_params[kinds.SA_M0] = checks.positive("m0", value, "[m^2]")

    @property
    def knee_side(self) -> int | None:
        """None for |a x b| (eq. (24)), or +1 / -1 for the signed measure."""
        return self._knee_side

    @knee_side.setter
    def knee_side(self, value: int | None) -> None:
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int | float) or value not in (1, -1)
        ):
            raise InvalidParameterError(f"knee_side must be None, 1 or -1, got {value!r}")
        self._knee_side = value
        self.kernel_params[kinds.SA_SIDE] = 0.0 if value is None else float(value)

    def kernel_spec(self, robot) -> tuple[int, list[int], np.ndarray] | None:
        """The SINGULARITY rows (`wbc.tasks.paper_kernels`); None (Python) for a
        subclass with its own `manipulability`."""
        if type(self).manipulability is not SingularityAvoidanceTask.manipulability:
            return None
        frames = [frame_offset(robot, f) for f in (self.foot, self.knee, self.hip)]
        return kinds.SINGULARITY, [*frames, robot.layout.v.start, *self.plane], np.zeros(1)

    def manipulability(self, state: State) -> tuple[float, np.ndarray, float]:
        """m_kin [m^2], J_kin = dm/dq (nv,) [m^2/rad] and Jdot_kin v [m^2/s^2].

        With ``knee_side=None`` the sign of a x b is taken as +1 at a straight knee
        (a x b = 0), where |.| has no derivative.
        """
        last = self._last
        if last is not None and last[0] is state and last[1] == self.knee_side:
            return last[2]  # is_active and residual ask at the same tick
        p = plane_rows(self.plane)  # views: the State's arrays are only read
        F, K, H = (state.frame(n) for n in (self.foot, self.knee, self.hip))
        J_a, J_b = K.J[p] - F.J[p], H.J[p] - K.J[p]
        # a, b, their rates and Jdot v as floats (x, z): numpy costs ~1 us a call
        ax, az = (K.pos[p] - F.pos[p]).tolist()
        bx, bz = (H.pos[p] - K.pos[p]).tolist()
        (vax, vaz), (vbx, vbz) = J_a.dot(state.v).tolist(), J_b.dot(state.v).tolist()
        dax, daz = (K.drift[p] - F.drift[p]).tolist()
        dbx, dbz = (H.drift[p] - K.drift[p]).tolist()
        c = ax * bz - az * bx  # a x b
        sign = self.knee_side if self.knee_side is not None else (1.0 if c >= 0.0 else -1.0)
        J = np.array((bz, -bx)).dot(J_a) + np.array((-az, ax)).dot(J_b)  # da x b + a x db
        drift = (dax * bz - daz * bx) + 2.0 * (vax * vbz - vaz * vbx) + (ax * dbz - az * dbx)
        out = sign * c, sign * J, sign * drift
        self._last = (state, self.knee_side, out)
        return out

    def is_active(self, state: State) -> bool:
        """Active only when m_kin <= m0 (eq. (25)).

        Called by the stack every tick: m_kin is evaluated from the three frames'
        positions in the State buffer, with the floating-point operations of
        `manipulability` (so the same value), without its Jacobian and drift.
        """
        if type(self).manipulability is not SingularityAvoidanceTask.manipulability:
            return self.manipulability(state)[0] <= self._m0
        pos = self._positions
        if pos is None or pos[0] is not state.robot:
            a, b = self.plane
            offsets = [frame_offset(state.robot, f) for f in (self.foot, self.knee, self.hip)]
            index = np.array([o + i for o in offsets for i in (a, b)])
            pos = self._positions = (state.robot, index)
        fx, fz, kx, kz, hx, hz = state.buf[pos[1]].tolist()
        ax, az, bx, bz = kx - fx, kz - fz, hx - kx, hz - kz
        c = ax * bz - az * bx  # a x b
        side = self._knee_side
        m = side * c if side is not None else (c if c >= 0.0 else -1.0 * c)
        return m <= self._m0

    def residual(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m, J, drift = self.manipulability(state)
        return np.array([m - self.m0]), J[None, :], np.array([drift])
