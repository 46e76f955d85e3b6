"""SLIP CoM task, eq. (17), (21) top row and (22); gravity projections of eq. (23).

The CoM of the robot is asked to move as the (energy-controlled) bipedal SLIP would
from the same CoM state: virtual springs (k, l0) pull from the CoM to the feet of
the active virtual legs.

    acceleration form (fl, wqp, hqp):  xdd_G = (f_L + f_R) / m + g0 + Delta g   (17), (21)
    force form (nullspace law):        F_G = f_L + f_R + m Delta g               (22)

There is no position error and no PD term. All vectors are planar, (x, z) in the
model frame (the fixed base: the stance foot, on the ground z = 0).

Which feet, in this order: ``state.info["slip_feet"]`` (a sequence of (x, z) points
[m]) when the caller puts them there for one tick; else the points given by
`SlipComTask.set_feet`, kept until changed (the walking controller's virtual feet:
it knows the template's phase, e.g. the rear virtual leg lets go when its spring
reaches l0, which need not coincide with the robot's contact events); else the
contact points of the State: the fixed base frame (``stance_frame``) plus every
active contact (`State.contacts`), so double support gives two springs. With
``push_only`` a virtual leg whose length reaches l0 carries no force and no elastic
energy: the template's legs leave the ground there, its springs only push.

This module also holds `gravity_projection`, the task-space gravity force g_x of
eq. (23) used by the swing-foot and trunk tasks, because its "nullspace" option is
defined by this task's Jacobian.

Compiled rows. The stack evaluates this task by the SLIP_COM row kernel of
`wbc.tasks.paper_kernels` (the same formulas, ported from `wbc.sim.slip_model`);
`kernel_prepare` copies the tick's feet (or the offsets of the stance and contact
frames) into `kernel_params`, which also hold the SLIP parameters and the energy law's
settings (rewritten when `EnergyController.settings` is replaced). `residual` and
`feedforward` stay the reference (tests/test_paper_task_kernels.py) and the path of
subclasses with their own `feet` or energy law.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from wbc import checks
from wbc.exceptions import InvalidParameterError
from wbc.model import State
from wbc.program import frame_offset
from wbc.reduced import project, spd_solve
from wbc.sim.slip_model import SlipParams, slip_acceleration
from wbc.stack import register_task
from wbc.task import _EPOCH, Task
from wbc.tasks import kinds
from wbc.tasks.energy import EnergyController

#: the sagittal plane: indices of (x, z) in 3-D vectors
PLANE = (0, 2)
_PLANE_ROWS = slice(0, 3, 2)
#: valid values of the swing-foot and trunk tasks' ``gravity_projection``
GRAVITY_PROJECTIONS = ("nullspace", "dynamic", "subtree", "none")
#: relative size below which the gravity left to N_G^T is round-off (`_gravity_off_plane`)
_ROUNDOFF = 1e-12


def check_plane(plane: Sequence[int]) -> tuple[int, int]:
    """Validate a plane given as two distinct axis indices (horizontal, vertical)."""
    p = checks.indices("plane", plane)
    if len(p) != 2 or any(a not in (0, 1, 2) for a in p):
        raise InvalidParameterError(f"plane must be two distinct axes of (0, 1, 2), got {plane!r}")
    return int(p[0]), int(p[1])


def com_rows(state: State, plane: Sequence[int] = PLANE) -> tuple[np.ndarray, ...]:
    """Planar CoM position, velocity, Jacobian (2, nv) and Jdot v of the State."""
    p = list(plane)
    return state.com[p], state.com_vel[p], state.J_com[p], state.com_drift[p]


def plane_rows(plane: Sequence[int]) -> slice | list[int]:
    """Index of the rows `plane` (axis indices) of a 3-vector or a 3 x n matrix.

    A slice when the axes are one or two increasing ones ((0, 2) -> ``slice(0, 3, 2)``),
    so that indexing gives a view (~0.2 us) instead of a copy; views of State arrays
    are read-only by the State's convention.
    """
    if type(plane) is tuple and plane == PLANE:  # the common case, first
        return _PLANE_ROWS
    axes = [int(a) for a in plane]
    if len(axes) == 1:
        return slice(axes[0], axes[0] + 1)
    if len(axes) == 2 and axes[1] > axes[0]:
        return slice(axes[0], axes[1] + 1, axes[1] - axes[0])
    return axes


def gravity_projection(
    state: State,
    J: np.ndarray,
    mode: str,
    *,
    subtree: Sequence[int] = (),
    plane: Sequence[int] = PLANE,
) -> np.ndarray:
    """Task-space gravity force g_x of eq. (23), for a task with Jacobian J (k, nv).

    The paper says only "the projections of the gravity torques in the corresponding
    space". In this fixed-base model gravity is a pure CoM force, g(q) = J_G^T m g
    e_z (the potential is m g z_G), so the CoM task of eq. (22) already supplies all
    gravity torques whenever its spring force equals the weight, and the null-space
    projector of eq. (26) removes all of g: N^T g = 0. Hence the options:

    * ``"nullspace"`` (default of the tasks): the dynamically consistent projection
      of N_G^T g, the gravity left in the null space of the CoM task (rows `plane` of
      J_com). It is 0 to round-off for this robot, in single and double support;
      with it, eq. (26) holds the robot static when the springs carry the weight.
      It is non-zero only where the CoM task does not span gravity (e.g. a CoM task
      on fewer axes).
    * ``"dynamic"``: the literal (J M^-1 J^T)^-1 J M^-1 g. It holds the task still
      against gravity when that task alone acts (tau = J^T g_x); under eq. (26) on
      top of the CoM task it counts gravity twice.
    * ``"subtree"``: the force whose torques at the joints `subtree` (the joints that
      carry only the bodies the task moves, e.g. the swing hip and knee) equal their
      gravity torques, J[:, subtree]^T g_x = g[subtree] (least squares if not
      square). It holds the subtree when the rest of the robot is held; under eq.
      (26) on top of the CoM task it also counts the subtree's weight twice.
    * ``"none"``: zero.

    Args:
        state: the State (uses M, g, J_com).
        J: the task Jacobian (k, nv).
        mode: one of `GRAVITY_PROJECTIONS`.
        subtree: joint (velocity) indices for ``"subtree"``.
        plane: CoM rows for ``"nullspace"``.

    Returns:
        g_x (k,) in the task's force units.
    """
    if mode == "none":
        return np.zeros(J.shape[0])
    g = state.g
    if mode == "subtree":
        cols = list(subtree)
        return np.linalg.lstsq(J[:, cols].T, g[cols], rcond=None)[0]
    if mode == "nullspace":
        rows = plane_rows(plane)
        r = state.memo(f"gravity_off_plane{tuple(plane)}", lambda s: _gravity_off_plane(s, rows))
        if r is None:  # gravity lies in the plane (the biped): N_G^T g = 0
            return np.zeros(J.shape[0])
        g = project(state.J_com[rows], state.Minv, r)  # N_G^T r
    elif mode != "dynamic":
        raise InvalidParameterError(
            f"gravity_projection must be one of {GRAVITY_PROJECTIONS}, got {mode!r}"
        )
    MinvJt = state.solve_M(J.T)
    return spd_solve(J.dot(MinvJt), MinvJt.T.dot(g), "J M^-1 J^T of the gravity projection")


def _gravity_off_plane(state: State, rows: slice | list[int]) -> np.ndarray | None:
    """The gravity torques the CoM rows `rows` do not carry, or None if they are round-off.

    The potential is -m g0 . x_G, so g = -m J_com^T g0 = -m J_G^T g0_G + r with J_G,
    g0_G the rows of the plane and r the gravity along the other axes. As
    N_G^T J_G^T = 0 exactly, N_G^T g = N_G^T r: the two solves of the projection are
    needed only when r is more than round-off (measured: ~1e-16 relative).
    """
    carried = state.mass * state.J_com[rows].T.dot(state.gravity[rows])  # m J_G^T g0_G
    r = state.g + carried
    return None if r.dot(r) <= _ROUNDOFF**2 * carried.dot(carried) else r


def gravity_in_plane(robot, plane: Sequence[int]) -> bool:
    """Whether `robot`'s gravity has no component off `plane`: then the ``"nullspace"``
    projection is zero (`_gravity_off_plane`: r = -m J_off^T g0_off vanishes), which
    the row kernels of the swing-foot and trunk tasks compile (`gravity_kernel_ok`)."""
    off = [i for i in range(3) if i not in tuple(plane)]
    return not np.any(np.asarray(robot.gravity)[off])


def gravity_kernel_ok(robot, mode: str, plane: Sequence[int]) -> bool:
    """Whether the gravity projection `mode` is zero on `robot` for every State, so that
    the row kernels apply: ``"none"``, or ``"nullspace"`` with gravity in the plane."""
    return mode == "none" or (mode == "nullspace" and gravity_in_plane(robot, plane))


class _GravityMode:
    """The ``gravity_projection`` of a swing-foot or trunk task (validated); a change
    rebuilds the stacks' layouts (`wbc.task._EPOCH`), whose kernels depend on it."""

    def __get__(self, task: object, owner: type | None = None) -> object:
        return self if task is None else task._gravity_mode

    def __set__(self, task: object, value: str) -> None:
        task._gravity_mode = checks.choice("gravity_projection", value, GRAVITY_PROJECTIONS)
        _EPOCH[0] += 1


def check_gravity_projection(mode: str, subtree: Sequence[int]) -> tuple[str, tuple[int, ...]]:
    """Validate a ``gravity_projection`` choice and its subtree joints."""
    checks.choice("gravity_projection", mode, GRAVITY_PROJECTIONS)
    if mode != "subtree" and isinstance(subtree, Sequence) and not subtree:
        return mode, ()
    return mode, checks.indices("subtree joints", subtree)


def _xz(foot: object) -> tuple[float, float]:
    """A foot (x, z) as two floats, checked as `slip_acceleration` checks it."""
    a = checks.array("x_foot", foot, (2,))
    return float(a[0]), float(a[1])


def _from_mapping(cls: type, name: str, values: Mapping[str, float]) -> object:
    try:
        return cls(**values)
    except TypeError as exc:  # an unknown or missing key
        raise InvalidParameterError(f"{name}: {exc} (got {dict(values)!r})") from None


@register_task("slip_com")
class SlipComTask(Task):
    """CoM acceleration of the (energy-controlled) bipedal SLIP, eq. (17), (21), (22).

    e = x_G (the task has no reference; it carries no gains), J = planar rows of
    J_com, bias = planar rows of Jcom_dot v. acc_ff and force_ff as in the module
    docstring.

    Args:
        name: task name.
        slip: SLIP parameters (k, l0, m, g), or a dict of `SlipParams` fields (for
            `Stack.from_dict`); Table I by default. Its m should be the robot's mass
            (80 kg for both in the paper): eq. (22) scales Delta g by it.
        energy: energy controller giving Delta g, eq. (16), or a dict of its arguments
            (k_E, E_d, v_min); None (or k_E = 0) is the pure SLIP.
        plane: axes (horizontal, vertical) of the sagittal plane in 3-D vectors.
        stance_frame: frame of the fixed-base foot, used when the State's info has no
            ``feet_key`` and no feet are set (`set_feet`).
        feet_key: key of `State.info` holding the virtual legs' feet.
        push_only: legs at least l0 long are inactive (module docstring); off by default,
            so that every given foot pulls or pushes as eq. (1) says.
    """

    def __init__(
        self,
        name: str = "slip_com",
        slip: SlipParams | Mapping[str, float] | None = None,
        energy: EnergyController | Mapping[str, float] | None = None,
        *,
        plane: Sequence[int] = PLANE,
        stance_frame: str = "stance_foot",
        feet_key: str = "slip_feet",
        push_only: bool = False,
    ) -> None:
        super().__init__(name, 2)
        self.kernel_params = np.zeros(kinds.SLIP_SIZE)
        self._settings: object = None  # the energy settings in kernel_params
        self._feet_frames: tuple | None = None  # (contact set, robot, stance frame, offsets)
        self._fixed: tuple[np.ndarray, ...] | None = None  # `set_feet`
        self._written: object = None  # the fixed feet in kernel_params, if they are there
        self.push_only = push_only
        if isinstance(slip, Mapping):
            slip = _from_mapping(SlipParams, "slip", slip)
        if isinstance(energy, Mapping):
            energy = _from_mapping(EnergyController, "energy", energy)
        self.slip = slip if slip is not None else SlipParams()
        self.energy = energy
        self.plane = check_plane(plane)
        self.stance_frame = checks.text("stance_frame", stance_frame)
        self.feet_key = checks.text("feet_key", feet_key)

    row_kernel = "wbc.tasks.paper_kernels:rows"

    @property
    def push_only(self) -> bool:
        """Whether a virtual leg at least l0 long is inactive (module docstring)."""
        return self.kernel_params[kinds.SLIP_PUSH] != 0.0

    @push_only.setter
    def push_only(self, value: bool) -> None:
        self.kernel_params[kinds.SLIP_PUSH] = float(checks.flag("push_only", value))

    def set_feet(self, feet: Sequence | None) -> None:
        """Use the feet (x, z) [m] (at most `kinds.SLIP_MAX_FEET`) at every tick until
        the next call; None goes back to the State's contact frames (module docstring)."""
        if feet is None:
            self._fixed = None
            return
        if not isinstance(feet, Sequence) or len(feet) > kinds.SLIP_MAX_FEET:
            raise InvalidParameterError(
                f"{self.name}: feet must be a sequence of at most {kinds.SLIP_MAX_FEET} "
                f"(x, z) points, got {feet!r}"
            )
        self._fixed = tuple(np.array(_xz(f)) for f in feet)

    @property
    def slip(self) -> SlipParams:
        """The SLIP parameters (k, l0, m, g) of eq. (17)."""
        return self._slip

    @slip.setter
    def slip(self, value: SlipParams) -> None:
        if not isinstance(value, SlipParams):
            raise InvalidParameterError(
                f"slip must be a SlipParams or a dict of its fields, got {value!r}"
            )
        self._slip = value
        p = self.kernel_params
        p[kinds.SLIP_K : kinds.SLIP_G + 1] = value.k, value.l0, value.m, value.g

    @property
    def energy(self) -> EnergyController | None:
        """The energy controller giving Delta g, eq. (16), or None (the pure SLIP)."""
        return self._energy

    @energy.setter
    def energy(self, value: EnergyController | None) -> None:
        if value is not None and not isinstance(value, EnergyController):
            raise InvalidParameterError(f"energy must be an EnergyController, got {value!r}")
        self._energy = value
        self._write_energy()
        _EPOCH[0] += 1  # kernel_spec depends on the controller's type

    def _write_energy(self) -> None:
        """The energy law's settings into kernel_params (on, k_E, E_d, v_min)."""
        p, e = self.kernel_params, self._energy
        if e is None:
            p[kinds.SLIP_ENERGY] = 0.0
            self._settings = None
            return
        s = self._settings = e.settings
        p[kinds.SLIP_ENERGY] = 1.0
        p[kinds.SLIP_KE], p[kinds.SLIP_ED], p[kinds.SLIP_VMIN] = s.k_E, s.E_d, s.v_min

    def kernel_spec(self, robot) -> tuple[int, list[int], np.ndarray] | None:
        """The SLIP_COM rows (`wbc.tasks.paper_kernels`); None (Python) for a subclass
        with its own `feet`, or an energy controller with its own `offset` or `energy`."""
        e = self._energy
        if type(self).feet is not SlipComTask.feet or (
            e is not None
            and (type(e).offset is not EnergyController.offset
                 or type(e).energy is not EnergyController.energy)
        ):  # fmt: skip
            return None
        lay = robot.layout
        ints = [lay.com.start, lay.com_vel.start, lay.com_drift.start, lay.J_com.start]
        return kinds.SLIP_COM, [*ints, *self.plane], np.zeros(1)

    def kernel_prepare(self, state: State) -> None:
        """This tick's feet (`feet`) and the energy law's settings into kernel_params."""
        p = self.kernel_params
        e = self._energy
        if e is not None and e.settings is not self._settings:
            self._write_energy()
        info = state.info
        if self.feet_key in info:
            self._write_points(info[self.feet_key])
            self._written = None
            return
        fixed = self._fixed
        if fixed is not None:
            if self._written is not fixed:
                self._write_points(fixed)
                self._written = fixed
            return
        self._written = None
        # the stance frame and the active contacts: their offsets in the State buffer
        cached, cs = self._feet_frames, state.contact_set
        if (
            cached is None
            or cached[0] is not cs
            or cached[1] is not state.robot
            or cached[2] != self.stance_frame
        ):
            frames = (self.stance_frame, *(c.frame for c in cs.contacts))
            if len(frames) > kinds.SLIP_MAX_FEET:
                raise InvalidParameterError(
                    f"{self.name}: at most {kinds.SLIP_MAX_FEET} feet, got {len(frames)}"
                )
            offsets = np.array([frame_offset(state.robot, f) for f in frames], dtype=float)
            cached = self._feet_frames = (cs, state.robot, self.stance_frame, offsets)
        offsets = cached[3]
        p[kinds.SLIP_NFEET] = -offsets.shape[0]
        p[kinds.SLIP_FEET : kinds.SLIP_FEET + offsets.shape[0]] = offsets

    def _write_points(self, feet: Sequence) -> None:
        """The feet (x, z) points into kernel_params (checked as the Python path checks)."""
        p, n = self.kernel_params, len(feet)
        if n > kinds.SLIP_MAX_FEET:
            raise InvalidParameterError(f"{self.name}: at most {kinds.SLIP_MAX_FEET} feet, got {n}")
        p[kinds.SLIP_NFEET] = n
        i = kinds.SLIP_FEET
        for f in feet:
            x, z = f.tolist() if type(f) is np.ndarray and f.shape == (2,) else _xz(f)
            if not (math.isfinite(x) and math.isfinite(z)):
                _xz(f)  # raises as the Python path does
            p[i], p[i + 1] = x, z
            i += 2

    def feet(self, state: State) -> list[np.ndarray]:
        """The virtual legs' feet (x, z) [m] at this tick, active or not (module
        docstring; `active_feet` leaves out the legs ``push_only`` makes inactive)."""
        if self.feet_key in state.info:
            return [np.asarray(f, dtype=float) for f in state.info[self.feet_key]]
        if self._fixed is not None:
            return list(self._fixed)
        p = list(self.plane)
        frames = [self.stance_frame, *(c.frame for c in state.contacts)]
        return [state.frame(f).pos[p] for f in frames]

    def active_feet(self, state: State) -> list[np.ndarray]:
        """The feet of the legs that carry a spring force at this tick."""
        feet = self.feet(state)
        if not self.push_only:
            return feet
        x, z = state.com[list(self.plane)].tolist()
        l0 = self.slip.l0
        return [f for f in feet if math.hypot(x - f[0], z - f[1]) < l0]

    def residual(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x, _, J, drift = com_rows(state, self.plane)
        return x, J, drift

    def feedforward(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        rows = plane_rows(self.plane)
        x, v = state.com[rows], state.com_vel[rows]
        feet = self.active_feet(state)
        g0 = np.array([0.0, -self.slip.g])
        dg = np.zeros(2) if self.energy is None else self.energy.offset(self.slip, x, v, feet)
        acc = slip_acceleration(self.slip, x, feet, g0 + dg)
        return acc, self.slip.m * (acc - g0)  # m (acc - g0) = f_L + f_R + m Delta g
