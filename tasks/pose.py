"""A frame's pose in SE(3) and its rotation in SO(3), for robots in 3-D (log-map errors).

* `PoseTask` [pose]: e = log6(T^-1 M) (6 rows, masked).
* `RotationTask` [rotation]: e = log3(R_d^T R) (3 rows, masked).

Error. For the frame's placement M = (R, p) in the world and the target T = (R_d, p_d),
E = T^-1 M = (R_d^T R, R_d^T (p - p_d)) and

    e_local = log6(E) = (V(w)^-1 R_d^T (p - p_d), w),   w = log3(R_d^T R)   [m, rad]

(pinocchio's log6 and log3, `wbc.kernels.lie`): the twist xi with M = T exp(xi),
linear then angular. Since exp(xi) leaves xi unchanged, xi has the same coordinates in
the target's axes and in the frame's own axes: e_local is expressed in the frame
(`reference_frame="local"`). With `reference_frame="world"` the same twist is expressed
in world-aligned axes at the frame's origin, e_world = diag(R, R) e_local (TSID's
LOCAL_WORLD_ALIGNED error); its angular part is log3(R R_d^T), its linear part
p - p_d to first order. This is the error of TSID's TaskSE3Equality with the sign of
the project's law (e = value - target) and the log6 coupling of translation and
rotation (TSID's current errorInSE3 takes log3 and the plain translation instead).

Rows, Jacobian, bias. The rows are those of the frame's twist in the chosen axes, as in
TSID: J is the frame Jacobian (LOCAL = diag(R^T, R^T) J_LWA, or LOCAL_WORLD_ALIGNED),
so J v is the twist (local: the body velocity (v_l, w_l); world: (pdot, omega)). The
error moves with edot = Jlog6(E) J v (local; world: diag(R, R) of it plus omega x e in
each block), which is J v at the target and to first order in |e| (Jlog6 = I + O(|e|)).
The bias is d/dt(J) v exactly, the project's convention J qdd + bias = d/dt (J v):

* world: the State's drift, the classical acceleration (pddot, omegadot) at qdd = 0;
* local: the spatial acceleration diag(R^T, R^T) drift - (w_l x v_l, 0) (pinocchio's
  getFrameAcceleration(LOCAL) at qdd = 0), not the classical one.

Why: the PD law damps J v, so the acceleration it sets must be d/dt (J v); the closed
loop is then exactly d/dt(J v) = a_d - Kp e - Kd (J v - v_d) in the chosen axes. TSID
adds the classical acceleration to its LOCAL Jacobian, which sets R^T pddot, the
derivative of v_l plus w_l x v_l.

References. `target_vel` v_d and `target_acc` a_d are the desired twist and its rate in
the same axes (6 entries, linear then angular, or a pin.Motion; 3 for `RotationTask`),
so acc_ref = a_d - Kp e - Kd (J v - v_d). `mask` (0/1 per axis, linear x y z then
angular x y z, in the chosen axes) keeps the rows with a 1; gains, weights and the
references take a scalar or one entry per axis and keep the masked rows (k,).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from wbc import checks
from wbc.exceptions import InvalidParameterError, ShapeError
from wbc.model import State
from wbc.program import frame_offset
from wbc.stack import register_task
from wbc.tasks import kinds
from wbc.tasks.generic import Gain, _TrackingTask

__all__ = ["PoseTask", "RotationTask"]

REFERENCE_FRAMES = ("local", "world")
#: tolerance of a target rotation: max |R^T R - I| and | |quaternion| - 1 |
ROTATION_TOL = 1e-9


def _rotation(name: str, R: object) -> np.ndarray:
    """`R` as a finite 3 x 3 rotation matrix (orthonormal to ROTATION_TOL, det +1)."""
    R = checks.array(name, R, (3, 3))
    dev = float(np.abs(R.T @ R - np.eye(3)).max())
    if dev > ROTATION_TOL or np.linalg.det(R) <= 0.0:
        raise InvalidParameterError(
            f"{name} must be a rotation matrix (R^T R = I to {ROTATION_TOL:g}, det +1), "
            f"got {checks._short(R.tolist())} (|R^T R - I| = {dev:.3g})"
        )
    return R


def _mask(value: object, n: int) -> tuple[int, ...]:
    """The axes (0..n-1) whose `mask` entry is 1 (n entries, each 0 or 1, not all 0)."""
    m = checks.array("mask", value, (n,))
    if not np.all((m == 0.0) | (m == 1.0)) or not m.any():
        raise InvalidParameterError(
            f"mask must be {n} entries of 0 or 1, at least one 1, got {checks._short(value)}"
        )
    return tuple(int(i) for i in np.flatnonzero(m))


class _FrameLogTask(_TrackingTask):
    """What `PoseTask` and `RotationTask` share (module docstring): the frame, the mask,
    the axes of the error, the target's kernel params and the rows of the twist.

    Subclasses set `_n` (entries per full vector), `_first` (first twist row), `_kind`,
    and implement `_target_motion` (the target as (R_d, p_d)) and `_log`.
    """

    _n: int
    _first: int
    _kind: int
    _extra_params = 12  # R_d (9, C order), p_d (3)

    def __init__(
        self,
        name: str,
        *,
        frame: str,
        target: object = None,
        target_vel: object = None,
        target_acc: object = None,
        mask: Sequence[float] | None = None,
        reference_frame: str = "local",
        kp: Gain = 0.0,
        kd: Gain = 0.0,
        force_kp: Gain = 0.0,
        force_kd: Gain = 0.0,
        weights: object = None,
    ) -> None:
        self.frame = checks.text("frame", frame)
        self.reference_frame = checks.choice("reference_frame", reference_frame, REFERENCE_FRAMES)
        self.local = self.reference_frame == "local"
        self.axes = _mask((1.0,) * self._n if mask is None else mask, self._n)
        #: rows of the 6-D twist (0-2 linear, 3-5 angular) the task keeps
        self.rows = tuple(self._first + a for a in self.axes)
        gains = [self._masked(n, g) for n, g in zip(
            ("kp", "kd", "force_kp", "force_kd", "weights"), (kp, kd, force_kp, force_kd, weights),
            strict=True,
        )]  # fmt: skip
        super().__init__(
            name, len(self.rows), *gains[:4], target, target_vel, target_acc, gains[4]
        )

    def _masked(self, name: str, value: object) -> object:
        """A scalar as it is; `_n` entries (or a pin.Motion) -> the masked rows (k,)."""
        if isinstance(value, pin.Motion):
            value = value.vector[self._first : self._first + self._n]
        try:
            shape = np.shape(value)
        except ValueError:  # ragged nesting
            shape = None
        if value is None or shape == ():
            return value
        if shape != (self._n,):
            raise ShapeError(
                f"{name} must be a number or {self._n} entries (one per axis), "
                f"got {checks._short(value)}"
            )
        return checks.array(name, value, (self._n,))[list(self.axes)]

    def _reference(self, name: str, value: object) -> np.ndarray | None:
        if not isinstance(value, pin.Motion | None) and np.ndim(value) == 0:
            raise ShapeError(f"{name} must have {self._n} entries (one per axis), got {value!r}")
        return super()._reference(name, self._masked(name, value))

    @property
    def target(self) -> object:
        """The target (pin.SE3 for a pose, a 3 x 3 rotation for a rotation), or None."""
        return self._target

    @target.setter
    def target(self, value: object) -> None:
        motion = None if value is None else self._target_motion(value)
        p, k = self.kernel_params, self.dim
        p[0] = motion is not None
        if motion is None:
            self._target = self._Rd = self._pd = None
            return
        self._Rd, self._pd = (checks.readonly(x) for x in motion)
        self._target = self._target_value()
        p[3 + 3 * k : 12 + 3 * k] = self._Rd.ravel()
        p[12 + 3 * k :] = self._pd

    def _target_motion(self, value: object) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _target_value(self) -> object:
        raise NotImplementedError

    def _log(self, RE: np.ndarray, pE: np.ndarray) -> np.ndarray:
        """e_local (6: linear, angular) of the relative motion E = (RE, pE)."""
        raise NotImplementedError

    def kernel_spec(self, robot) -> tuple[int, list[int], np.ndarray]:
        ints = [frame_offset(robot, self.frame), robot.layout.v.start, int(self.local)]
        return self._kind, [*ints, *self.rows], np.zeros(1)

    def residual(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f = state.frame(self.frame)
        R, rows = f.rot, self.rows
        if self._target is None:
            e = np.zeros(6)
        else:
            Rd_T = self._Rd.T
            e = self._log(Rd_T @ R, Rd_T @ (f.pos - self._pd))
        if not self.local:
            e = np.concatenate((R @ e[:3], R @ e[3:]))
            return e[list(rows)], f.J[list(rows)], f.drift[list(rows)]
        Rt = R.T
        J = np.vstack((Rt @ f.J[:3], Rt @ f.J[3:]))
        tw = J @ state.v
        lin = Rt @ f.drift[:3] - np.cross(tw[3:], tw[:3])
        bias = np.concatenate((lin, Rt @ f.drift[3:]))
        return e[list(rows)], J[list(rows)], bias[list(rows)]


@register_task("pose")
class PoseTask(_FrameLogTask):
    """A frame's placement -> a target pose, by the SE(3) log (module docstring).

    Args:
        name: task name; frame: a tracked frame.
        target: the desired placement T (pin.SE3, or a 4 x 4 homogeneous matrix) in the
            world; None = no error (the task shapes velocity and acceleration only).
        target_vel, target_acc: desired twist [m/s, rad/s] and its rate [m/s^2,
            rad/s^2] in the task's axes (6 entries or a pin.Motion); None = 0.
        mask: 0/1 per axis (linear x y z, angular x y z, in the task's axes).
        reference_frame: "local" (the frame's axes, LOCAL Jacobian) or "world"
            (world-aligned axes at the frame, LOCAL_WORLD_ALIGNED Jacobian).
        kp, kd: acceleration gains [1/s^2], [1/s]; force_kp, force_kd: force-form gains
            (a wrench [N, N m] per error); weights: cost weights; each a scalar or 6
            entries.
    """

    _n, _first, _kind = 6, 0, kinds.POSE

    def _target_motion(self, value: object) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(value, pin.SE3):
            R, p = np.array(value.rotation), np.array(value.translation)
            checks.array("target translation", p, (3,))
        elif isinstance(value, np.ndarray | list | tuple):
            H = checks.array("target", value, (4, 4))
            if not np.array_equal(H[3], [0.0, 0.0, 0.0, 1.0]):
                raise InvalidParameterError(
                    f"target: a 4 x 4 homogeneous matrix has the last row (0, 0, 0, 1), "
                    f"got {H[3].tolist()}"
                )
            R, p = H[:3, :3].copy(), H[:3, 3].copy()
        else:
            raise InvalidParameterError(
                f"target must be a pin.SE3 or a 4 x 4 homogeneous matrix, got "
                f"{type(value).__name__} {checks._short(value)}"
            )
        return _rotation("target rotation", R), p

    def _target_value(self) -> pin.SE3:
        return pin.SE3(self._Rd, self._pd)

    def _log(self, RE: np.ndarray, pE: np.ndarray) -> np.ndarray:
        return pin.log6(pin.SE3(RE, pE)).vector


@register_task("rotation")
class RotationTask(_FrameLogTask):
    """A frame's 3-D orientation -> a target rotation, by the SO(3) log:
    e = log3(R_d^T R) (local) or R log3(R_d^T R) = log3(R R_d^T) (world) [rad],
    J = the angular rows of the frame Jacobian in those axes (module docstring).

    Args:
        name: task name; frame: a tracked frame.
        target: the desired orientation R_d in the world (3 x 3 rotation matrix or
            pin.Quaternion); None = no error.
        target_vel, target_acc: desired angular velocity [rad/s] and acceleration
            [rad/s^2] in the task's axes (3 entries); None = 0.
        mask: 0/1 per axis (x y z of the task's axes).
        reference_frame, kp, kd, force_kp, force_kd, weights: as for `PoseTask`, with
            3 entries per vector (force form: a torque [N m] per rad).
    """

    _n, _first, _kind = 3, 3, kinds.ROTATION

    def _target_motion(self, value: object) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(value, pin.Quaternion):
            c = np.array(value.coeffs())  # x, y, z, w
            checks.array("target quaternion", c, (4,))
            norm = float(np.linalg.norm(c))
            if not math.isclose(norm, 1.0, rel_tol=0.0, abs_tol=ROTATION_TOL):
                raise InvalidParameterError(
                    f"target quaternion must have unit norm (to {ROTATION_TOL:g}), got "
                    f"coefficients (x, y, z, w) {c.tolist()} of norm {norm!r}: normalize it"
                )
            R = np.array(value.toRotationMatrix())
        elif isinstance(value, np.ndarray | list | tuple):
            R = value
        else:
            raise InvalidParameterError(
                f"target must be a 3 x 3 rotation matrix or a pin.Quaternion, got "
                f"{type(value).__name__} {checks._short(value)}"
            )
        return _rotation("target", R), np.zeros(3)

    def _target_value(self) -> np.ndarray:
        return self._Rd

    def _log(self, RE: np.ndarray, pE: np.ndarray) -> np.ndarray:
        return np.concatenate((np.zeros(3), pin.log3(RE)))
