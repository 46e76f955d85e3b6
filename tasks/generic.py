"""Generic tasks for any robot (registered for `Stack.from_dict` under the names in brackets).

* `ComTask` [com]: CoM position on selected world axes.
* `FrameTask` [frame]: a frame's position on selected world axes.
* `PostureTask` [posture]: joint positions.
* `OrientationTask` [orientation]: the in-plane angle of a frame (planar robots only;
  3-D: `wbc.tasks.pose`).
* `TorqueTask` [torque]: torque regularization ||tau - tau_d||^2_W (space "torque"):
  the W, tau_d of the eq. (27) distribution in fl/nullspace, a torque cost in the QPs.

Position-like tasks share the law of `wbc.task` with a moving target
(p_d, v_d, a_d): e = p - p_d and

    acc_ref   = a_d + Kd v_d - Kp e - Kd edot                    [m/s^2]
    force_ref = m_eff a_d + Kd_f v_d - Kp_f e - Kd_f edot (+ gravity term)   [N]

A target of None means no position error (e = 0): the task then only shapes the
velocity and acceleration.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from wbc import checks
from wbc.exceptions import InvalidParameterError, ShapeError
from wbc.model import State, axis_selector
from wbc.program import frame_offset
from wbc.stack import register_task
from wbc.task import MAX_DIM, Task, TaskEquation
from wbc.tasks import kinds
from wbc.tasks.planar import check_planar

__all__ = ["ComTask", "FrameTask", "OrientationTask", "PostureTask", "TorqueTask"]

Gain = float | Sequence[float]
_F64 = np.dtype(np.float64)


def _optional(name: str, value: object, dim: int) -> np.ndarray | None:
    """`value` as a read-only finite (dim,) array (scalars broadcast), or None."""
    if value is None:
        return None
    # Fast paths for what a control loop passes every tick: a float64 (dim,) array, or
    # a float for a 1-D task (the general path costs ~8 us).
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (dim,):
        a = value.copy() if math.isfinite(value.dot(value)) else checks.array(name, value, (dim,))
    elif type(value) is float and dim == 1 and math.isfinite(value):
        a = np.array([value])
    else:
        a = checks.readonly(checks.vector(name, value, dim))
    return a


def _axes(axes: Sequence[int]) -> tuple[int, ...]:
    axes = tuple(axes)
    if not axes or len(set(axes)) != len(axes) or any(a not in (0, 1, 2) for a in axes):
        raise InvalidParameterError(f"axes must be distinct elements of (0, 1, 2), got {axes}")
    return tuple(sorted(axes))


class _Target:
    """A validated target (k,) of a tracking task (`_optional`), or None: `target` p_d
    (None: no position error), `target_vel` v_d and `target_acc` a_d (None: 0)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name, self.attr, self.index = name, "_" + name, _TARGETS.index(name)

    def __get__(self, task: _TrackingTask | None, owner: type | None = None) -> object:
        return self if task is None else getattr(task, self.attr)

    def __set__(self, task: _TrackingTask, value: object) -> None:
        k = task.dim
        # what a control loop sets every tick, a float64 (k,) array, taken in ~0.5 us
        # unless `_reference` is a subclass's; a non-finite sum (NaN, inf, or an
        # overflow of finite entries) goes the checked way, which says which
        if (
            type(value) is np.ndarray
            and value.dtype is _F64
            and value.shape == (k,)
            and type(task)._reference is _TrackingTask._reference
            and math.isfinite(sum(value.tolist()))
        ):
            a = value.copy()
        else:
            a = task._reference(self.name, value)
        setattr(task, self.attr, a)
        # kernel_params: (has target, has rate, has acceleration, p_d, v_d, a_d)
        i = self.index
        p = task.kernel_params
        p[i] = a is not None
        p[3 + i * k : 3 + (i + 1) * k] = 0.0 if a is None else a


_TARGETS = ("target", "target_vel", "target_acc")


class _TrackingTask(Task):
    """Shared target handling (module docstring) of the position-like tasks.

    Attributes:
        target, target_vel, target_acc: p_d, v_d, a_d (k,) or None (`_Target`).
    """

    def __init__(
        self,
        name: str,
        dim: int,
        kp: Gain,
        kd: Gain,
        force_kp: Gain,
        force_kd: Gain,
        target: object,
        target_vel: object,
        target_acc: object,
        weights: object,
    ) -> None:
        super().__init__(name, dim, kp, kd, force_kp, force_kd)
        self.kernel_params = np.zeros(3 + 3 * self.dim + self._extra_params)
        self.target, self.target_vel, self.target_acc = target, target_vel, target_acc
        self.weights = _optional("weights", weights, dim)
        if self.weights is not None and np.any(self.weights < 0):
            raise InvalidParameterError(f"weights must be >= 0, got {weights!r}")

    target, target_vel, target_acc = _Target(), _Target(), _Target()
    row_kernel = "wbc.tasks.kernels:rows"
    #: kernel_params entries after the tracking ones (a subclass's own target)
    _extra_params = 0

    def _reference(self, name: str, value: object) -> np.ndarray | None:
        """The rows (k,) of a target, rate or acceleration `value`, or None (`_optional`)."""
        return _optional(name, value, self.dim)

    def error(self, value: np.ndarray) -> np.ndarray:
        """e = value - target (no error without a target)."""
        return self._zero if self._target is None else value - self._target

    def feedforward_mass(self, state: State) -> float:
        """Effective mass m_eff of the force-form feed-forward m_eff a_d (1 by default)."""
        return 1.0

    def feedforward(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """(a_d + Kd v_d, m_eff a_d + Kd_f v_d), the feed-forward of the module docstring."""
        a, v = self._target_acc, self._target_vel
        if v is None:
            if a is None:
                return self._zero, self._zero
            return a, self.feedforward_mass(state) * a
        if a is None:
            return self._kd * v, self._force_kd * v
        return a + self._kd * v, self.feedforward_mass(state) * a + self._force_kd * v


@register_task("com")
class ComTask(_TrackingTask):
    """CoM position on world `axes`; J = J_com rows, bias = Jcom_dot v.

    Args:
        name: task name.
        axes: world axes tracked (0 = x, 1 = y, 2 = z), e.g. (0, 2) in the sagittal plane.
        kp, kd: acceleration gains [1/s^2], [1/s]; force_kp, force_kd: force gains
            [N/m], [N s/m].
        target, target_vel, target_acc: desired CoM position [m], velocity [m/s] and
            acceleration [m/s^2] on `axes` (None = 0, or no error for target).
        gravity_compensation: add -m g (the weight) to force_ref, so the force form
            holds the robot up (for the Jacobian-transpose law).
        weights: per-axis cost weights (k,).
    """

    def __init__(
        self,
        name: str = "com",
        *,
        axes: Sequence[int] = (0, 1, 2),
        kp: Gain = 0.0,
        kd: Gain = 0.0,
        force_kp: Gain = 0.0,
        force_kd: Gain = 0.0,
        target: object = None,
        target_vel: object = None,
        target_acc: object = None,
        gravity_compensation: bool = False,
        weights: object = None,
    ) -> None:
        self.axes = _axes(axes)
        self._sel = axis_selector(self.axes)
        super().__init__(
            name,
            len(self.axes),
            kp,
            kd,
            force_kp,
            force_kd,
            target,
            target_vel,
            target_acc,
            weights,
        )
        self.gravity_compensation = checks.flag("gravity_compensation", gravity_compensation)
        self._weight: tuple | None = None

    def residual(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = self._sel
        return self.error(state.com[s]), state.J_com[s], state.com_drift[s]

    def kernel_spec(self, robot) -> tuple[int, list[int], np.ndarray]:
        lay = robot.layout
        ints = [lay.com.start, lay.com_drift.start, lay.J_com.start, robot.nv, *self.axes]
        weight = -robot.mass * robot.gravity[list(self.axes)]
        f_grav = weight if self.gravity_compensation else np.zeros(self.dim)
        return kinds.TRACK_POINT, ints, np.concatenate(([robot.mass], f_grav))

    def feedforward_mass(self, state: State) -> float:
        return state.mass

    def feedforward(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """The tracking feed-forward, plus -m g on the force with gravity compensation."""
        acc, force = super().feedforward(state)
        if self.gravity_compensation:
            key = (state.mass, id(state.gravity))  # -m g, recomputed only for a new robot
            if self._weight is None or self._weight[0] != key:
                self._weight = (key, -state.mass * state.gravity[self._sel])
            force = force + self._weight[1]
        return acc, force


@register_task("frame")
class FrameTask(_TrackingTask):
    """Position of frame `frame` on world `axes`; J = linear Jacobian rows (LWA).

    Args:
        name: task name; frame: a frame tracked by the RobotModel.
        axes, kp, kd, force_kp, force_kd, target, target_vel, target_acc, weights:
            as for `ComTask` (force gains act on a point force [N]).
    """

    def __init__(
        self,
        name: str,
        *,
        frame: str,
        axes: Sequence[int] = (0, 1, 2),
        kp: Gain = 0.0,
        kd: Gain = 0.0,
        force_kp: Gain = 0.0,
        force_kd: Gain = 0.0,
        target: object = None,
        target_vel: object = None,
        target_acc: object = None,
        weights: object = None,
    ) -> None:
        self.frame = checks.text("frame", frame)
        self.axes = _axes(axes)
        self._sel = axis_selector(self.axes)
        super().__init__(
            name,
            len(self.axes),
            kp,
            kd,
            force_kp,
            force_kd,
            target,
            target_vel,
            target_acc,
            weights,
        )

    def residual(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f, s = state.frame(self.frame), self._sel
        return self.error(f.pos[s]), f.J[s], f.drift[s]

    def kernel_spec(self, robot) -> tuple[int, list[int], np.ndarray]:
        o = frame_offset(robot, self.frame)
        nv = robot.nv
        ints = [o, o + 12 + 6 * nv, o + 12, nv, *self.axes]
        return kinds.TRACK_POINT, ints, np.concatenate(([1.0], np.zeros(self.dim)))


@register_task("posture")
class PostureTask(_TrackingTask):
    """Positions of 1-DoF (revolute, prismatic) joints -> target.

    Args:
        name: task name.
        joints: their indices into v; None for all. `na` of the robot is not needed.
        q_indices: their indices into q; None when they equal `joints` (nq == nv, a
            fixed base). With a free-flyer base (nq = nv + 1) a joint's q index is its
            v index + 1 (pinocchio's ``model.joints[j].idx_q`` and ``idx_v``).
        kp, kd, force_kp, force_kd, target, target_vel, target_acc, weights: as for
            `ComTask`, in joint units ([rad], [N m] for the force form).
        nv: number of joints when `joints` is None (the dimension of the task).
    """

    def __init__(
        self,
        name: str = "posture",
        *,
        joints: Sequence[int] | None = None,
        q_indices: Sequence[int] | None = None,
        nv: int | None = None,
        kp: Gain = 0.0,
        kd: Gain = 0.0,
        force_kp: Gain = 0.0,
        force_kd: Gain = 0.0,
        target: object = None,
        target_vel: object = None,
        target_acc: object = None,
        weights: object = None,
    ) -> None:
        if joints is None:
            if nv is None:
                if target is None:
                    raise InvalidParameterError("posture task needs joints, nv or a target")
                nv = np.size(checks.array("target", target, (None,)))
            joints = range(checks.integer("nv", nv, 1, MAX_DIM))
        self.joints = checks.indices("joints", joints)
        self.q_indices = (
            self.joints if q_indices is None else checks.indices("q_indices", q_indices)
        )
        if len(self.q_indices) != len(self.joints) or min(self.q_indices) < 0:
            raise InvalidParameterError(
                f"q_indices must be {len(self.joints)} indices >= 0 (one per joint), "
                f"got {q_indices!r}"
            )
        self._sel = axis_selector(self.q_indices)
        self._J: np.ndarray | None = None
        super().__init__(
            name,
            len(self.joints),
            kp,
            kd,
            force_kp,
            force_kd,
            target,
            target_vel,
            target_acc,
            weights,
        )

    def _check_robot(self, nq: int, nv: int) -> None:
        if max(self.joints) >= nv or max(self.q_indices) >= nq:
            raise InvalidParameterError(
                f"{self.name}: joints {self.joints} (q indices {self.q_indices}) out of "
                f"range for nq={nq}, nv={nv}"
            )
        if nq != nv and self.q_indices == self.joints:
            raise InvalidParameterError(
                f"{self.name}: nq={nq} != nv={nv} (a floating base?): give "
                f"q_indices, the joints' indices into q"
            )

    def kernel_spec(self, robot) -> tuple[int, list[int], np.ndarray]:
        self._check_robot(robot.nq, robot.nv)
        ints = [robot.layout.q.start + i for i in self.q_indices] + list(self.joints)
        return kinds.POSTURE, ints, np.zeros(1)

    def residual(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        J = self._J
        if J is None or J.shape[1] != state.nv:
            self._check_robot(state.q.shape[0], state.nv)
            J = np.zeros((self.dim, state.nv))
            J[np.arange(self.dim), self.joints] = 1.0
            self._J = checks.readonly(J)
        return self.error(state.q[self._sel]), J, self._zero


def _unit(name: str, value: Sequence[float]) -> np.ndarray:
    a = checks.array(name, value, (3,))
    n = np.linalg.norm(a)
    if n < 1e-9:
        raise InvalidParameterError(f"{name} must be a nonzero 3-vector, got {value!r}")
    return a / n


@register_task("orientation")
class OrientationTask(_TrackingTask):
    """In-plane angle of a frame, for planar robots (1 row).

    The Jacobian n^T J_angular is theta's only while the frame turns about n alone: a
    robot where a joint turns the frame about another axis (a 3-D robot, a free flyer)
    is refused with UnsupportedModelError when the task first meets it (its kernel
    layout or its `residual`; the check: `wbc.tasks.planar`); use `RotationTask` or
    `PoseTask` (`wbc.tasks.pose`) there.

    theta = atan2(r . w, r . u) with r = R @ frame_axis (the frame's axis in the world),
    u the in-plane reference direction, n the plane normal and w = n x u, so theta
    grows when the frame turns about n. Its rate is n . omega: J = n^T J_angular,
    bias = n^T (angular Jdot v). The error is wrapped to (-pi, pi].

    For the biped (x-z plane, joints about (0, -1, 0)) the defaults give the angle of
    a segment from +x, counter-clockwise: for the trunk frame theta_T = q1 + q2 + q5.

    Args:
        name: task name; frame: a tracked frame.
        target, target_vel, target_acc: desired angle [rad], rate [rad/s], [rad/s^2].
        normal: plane normal n (world); reference: u (world, in the plane);
        frame_axis: the frame's own axis whose direction is measured.
        kp, kd, force_kp, force_kd, weights: as for `ComTask` (force form: [N m/rad]).
    """

    def __init__(
        self,
        name: str,
        *,
        frame: str,
        target: float | None = None,
        target_vel: float | None = None,
        target_acc: float | None = None,
        normal: Sequence[float] = (0.0, -1.0, 0.0),
        reference: Sequence[float] = (1.0, 0.0, 0.0),
        frame_axis: Sequence[float] = (1.0, 0.0, 0.0),
        kp: Gain = 0.0,
        kd: Gain = 0.0,
        force_kp: Gain = 0.0,
        force_kd: Gain = 0.0,
        weights: object = None,
    ) -> None:
        self.frame = checks.text("frame", frame)
        n = _unit("normal", normal)
        u = _unit("reference", reference)
        u = u - (u @ n) * n
        if np.linalg.norm(u) < 1e-9:
            raise InvalidParameterError(f"reference {reference!r} is parallel to normal {normal!r}")
        u /= np.linalg.norm(u)
        # theta = atan2(w^T R a, u^T R a) = atan2(P[0] R a, P[1] R a); rows over the
        # 6-D (linear, angular) Jacobian pick n^T omega: for n = +-e_i (planar robots)
        # a slice of the angular rows, else a product.
        P = np.vstack((np.cross(n, u), u))
        a = _unit("frame_axis", frame_axis)
        self._normal, self._axis, self._planar_for = n, a, None
        # P R a = K vec(R), K_(i, 3j+k) = P_ij a_k: one product per tick instead of two
        self._K = (P[:, :, None] * a[None, None, :]).reshape(2, 9)
        self._row = np.concatenate((np.zeros(3), n))[None, :]
        i = int(np.argmax(np.abs(n)))
        self._slice = slice(3 + i, 4 + i) if abs(n[i]) == 1.0 else None
        self._sign = float(n[i])
        super().__init__(
            name, 1, kp, kd, force_kp, force_kd, target, target_vel, target_acc, weights
        )

    def _check_robot(self, robot) -> None:
        """UnsupportedModelError unless `robot` is planar at the frame (once per robot)."""
        if robot is not self._planar_for:
            who = f"OrientationTask {self.name!r}"
            check_planar(robot, self.frame, self._normal, self._axis, who)
            self._planar_for = robot

    def kernel_spec(self, robot) -> tuple[int, list[int], np.ndarray]:
        consts = np.concatenate((self._K.ravel(), self._row.ravel()))
        offset = frame_offset(robot, self.frame)
        self._check_robot(robot)
        return kinds.ORIENTATION, [offset], consts

    def angle(self, state: State) -> float:
        """The frame's current angle theta [rad] in (-pi, pi]."""
        w, u = self._K.dot(state.frame(self.frame).rot.reshape(9)).tolist()
        self._check_robot(state.robot)
        return math.atan2(w, u)

    def residual(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f = state.frame(self.frame)
        self._check_robot(state.robot)
        if self._target is None:
            e = self._zero
        else:
            w, u = self._K.dot(f.rot.reshape(9)).tolist()
            d = math.atan2(w, u) - self._target[0]
            e = np.array([(d + math.pi) % (2.0 * math.pi) - math.pi])
        sl = self._slice
        if sl is None:
            return e, self._row.dot(f.J), self._row.dot(f.drift)
        if self._sign > 0:
            return e, f.J[sl], f.drift[sl]
        return e, -f.J[sl], -f.drift[sl]


@register_task("torque")
class TorqueTask(Task):
    """Torque regularization (tau - tau_d)^T diag(weights) (tau - tau_d) (space "torque").

    Its equation is constant: J = I (na x na), acc_ref = force_ref = tau_d, bias = 0.

    Args:
        name: task name.
        weights: the diagonal of W (na,), each > 0 (a larger weight penalizes that
            torque more), or a scalar with `na`.
        target: tau_d (na,) [N m]; None = 0.
        na: number of torques when neither weights nor target give it.
    """

    space = "torque"

    def __init__(
        self,
        name: str = "torque",
        *,
        weights: float | Sequence[float] = 1.0,
        target: Sequence[float] | None = None,
        na: int | None = None,
    ) -> None:
        if na is None:
            given = {"weights": weights, "target": target}
            sizes = [
                checks.array(k, x, (None,)).size
                for k, x in given.items()
                if x is not None and not isinstance(x, int | float | np.number)
            ]
            if not sizes:
                raise InvalidParameterError(f"torque task {name!r} needs na, weights or target")
            na = sizes[0]
        super().__init__(name, checks.integer("na", na, 1, MAX_DIM))
        w = _optional("weights", weights, self.dim)
        if np.any(w <= 0):
            raise InvalidParameterError(f"weights must all be > 0, got {weights!r}")
        self.weights = w
        self._J = checks.readonly(np.eye(self.dim))
        self.target = target

    @property
    def target(self) -> np.ndarray:
        """tau_d (na,) [N m]."""
        return self._eq.acc_ref

    @target.setter
    def target(self, value: Sequence[float] | None) -> None:
        tau_d = self._zero if value is None else _optional("target", value, self.dim)
        self._eq = TaskEquation(self.name, self._J, self._zero, tau_d, tau_d, self._zero, "torque")

    def residual(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._zero, self._J, self._zero

    def compute(self, state: State) -> TaskEquation:
        """The constant torque-space equation (checked against the robot's na)."""
        if state.na != self.dim:
            raise ShapeError(
                f"{self.name}: weights and target have {self.dim} entries, but the robot "
                f"has na = {state.na} torques"
            )
        return self._eq
