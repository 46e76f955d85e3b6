"""The controller/plant boundary: what a controller measures, what it returns, leg labels.

A controller is any callable ``controller(t, state) -> tau | ControlOutput``. Every
control period the plant (`wbc.sim.hybrid.HybridSimulator`) hands it a `SimState`,
the measurement: joint angles and rates, time, contact mode, footholds, step count,
contact forces and which physical leg is the stance leg. The controller returns
torques (5,) [N m], or a `ControlOutput` that may also request the take-off of the
rear foot in double support. Nothing here depends on the plant or on a controller;
the plant, the disturbance wrappers (`wbc.sim.disturbances`) and the walking
controller (`wbc.tasks.walking`) all use it.

Leg labels. The model is fixed-base at the stance foot (`wbc.sim.biped_model`), so
when the stance role passes to the other leg the coordinates are relabelled:
`relabel` maps (q, v), `relabel_torque` a torque computed in the old coordinates.
That happens at a take-off (the front foot becomes the stance foot) and at a
re-contact (a lifted rear foot lands again: the take-off is undone); a touchdown
changes no label. The plant is the one that knows when either happened, so it keeps
`SimState.stance_leg`, the physical leg (0 or 1) that is the stance leg, flipping it
(`other_leg`) at every relabelling. A controller that requests a take-off computes
its torques in the coordinates the plant is about to switch to: `takeoff_state` is
the measurement as it will read after that take-off.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from wbc import checks
from wbc.exceptions import InvalidParameterError, ShapeError
from wbc.sim.biped_model import NQ, STANDING

__all__ = [
    "RELABEL_MATRIX",
    "ControlOutput",
    "Mode",
    "SimState",
    "other_leg",
    "parse_output",
    "relabel",
    "relabel_torque",
    "takeoff_state",
]


class Mode(IntEnum):
    """Contact mode (logged as its integer value)."""

    SINGLE = 1
    DOUBLE = 2


class ControlOutput(NamedTuple):
    """What a controller may return instead of a bare torque vector (immutable; a
    named tuple, as it is built every control period).

    Attributes:
        tau: joint torques (5,) [N m], held over the control period.
        request_takeoff: in double support, lift the rear foot now (ignored otherwise);
            tau is then in the coordinates after the take-off (`takeoff_state`).
    """

    tau: np.ndarray
    request_takeoff: bool = False


def parse_output(u: object) -> tuple[np.ndarray, bool]:
    """(tau as a new float array (5,) [N m], request_takeoff) of a controller's output.

    Args:
        u: torques (5,) or a `ControlOutput`.

    Raises:
        ShapeError: not a numeric array of shape (5,).
    """
    request = False
    if isinstance(u, ControlOutput):
        u, request = u.tau, bool(u.request_takeoff)
    if type(u) is np.ndarray and u.dtype is _F64 and u.shape == _TAU_SHAPE:
        return u.copy(), request  # what a control loop passes: np.array's checks not needed
    try:
        tau = np.array(u, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"tau must be a numeric array of shape ({NQ},), got {u!r}") from None
    if tau.shape != (NQ,):
        raise ShapeError(f"tau must have shape ({NQ},), got {tau.shape}")
    return tau, request


_F64 = np.dtype(np.float64)
_TAU_SHAPE = (NQ,)


def _zero2() -> np.ndarray:
    return np.zeros(2)


@dataclass(frozen=True, slots=True)
class SimState:
    """The measured state a controller reads: a read-only snapshot of the plant.

    The plant produces one per control period (`HybridSimulator.state`); it is also
    the initial state of `HybridSimulator.reset`. Joint coordinates are those of the
    current labelling: q1 is the stance ankle (`wbc.sim.biped_model`).

    Attributes:
        q: joint angles (5,) [rad]; v: joint rates (5,) [rad/s].
        t: time [s].
        mode: contact mode.
        stance_foot: world (x, z) of the stance foot [m]; world = stance_foot + model.
        front_foot: world (x, z) of the front foot in double support [m], else None
            (for `reset`, None means: wherever the swing foot is).
        step: number of touchdowns so far.
        stance_force, front_force: ground forces (x, z) [N] on the stance and front
            feet at the last control sample (zero before the first one).
        armed: touchdown armed (swing foot has cleared `clearance`); None in `reset`
            means: armed iff the swing foot is above the clearance now.
        stance_leg: the physical leg (0 or 1) that is the stance leg; the plant flips
            it at every take-off and re-contact (module docstring). In `reset`, the
            label of the initial stance leg.
    """

    q: np.ndarray
    v: np.ndarray
    t: float = 0.0
    mode: Mode = Mode.SINGLE
    stance_foot: np.ndarray = field(default_factory=_zero2)
    front_foot: np.ndarray | None = None
    step: int = 0
    stance_force: np.ndarray = field(default_factory=_zero2)
    front_force: np.ndarray = field(default_factory=_zero2)
    armed: bool | None = None
    stance_leg: int = 0

    def checked(self, name: str = "state") -> SimState:
        """A copy with validated fields: fresh float arrays q, v (5,) and stance_foot
        (2,), mode a `Mode`, step an int >= 0, stance_leg 0 or 1.

        Args:
            name: how errors name the state.

        Raises:
            ShapeError, InvalidParameterError: a field is malformed.
        """
        q = checks.array(f"{name}.q", self.q, (NQ,)).copy()
        v = checks.array(f"{name}.v", self.v, (NQ,)).copy()
        stance = checks.array(f"{name}.stance_foot", self.stance_foot, (2,)).copy()
        try:
            mode = Mode(self.mode)
        except ValueError:
            raise InvalidParameterError(f"{name}.mode must be a Mode, got {self.mode!r}") from None
        if not isinstance(self.step, int) or self.step < 0:
            raise InvalidParameterError(f"{name}.step must be an int >= 0, got {self.step!r}")
        leg = self.stance_leg
        if isinstance(leg, bool) or not isinstance(leg, int | np.integer) or leg not in (0, 1):
            raise InvalidParameterError(f"{name}.stance_leg must be 0 or 1, got {leg!r}")
        return replace(self, q=q, v=v, mode=mode, stance_foot=stance, stance_leg=int(leg))

    @property
    def swing_leg(self) -> int:
        """The physical leg (0 or 1) that is not the stance leg (the front leg in double
        support)."""
        return other_leg(self.stance_leg)


_new = object.__new__
# the slots' setters, which a frozen dataclass's own __init__ reaches more slowly
_SET_Q, _SET_V, _SET_T, _SET_MODE, _SET_STANCE, _SET_FRONT, _SET_STEP = (
    getattr(SimState, name).__set__ for name in SimState.__slots__[:7]
)
_SET_F_STANCE, _SET_F_FRONT, _SET_ARMED, _SET_LEG = (
    getattr(SimState, name).__set__ for name in SimState.__slots__[7:]
)


def snapshot(q, v, t, mode, stance_foot, front_foot, step, stance_force, front_force, armed, leg):
    """``SimState(q, v, t, ...)`` (all fields, in order), unchecked, for the plant's own
    read-only copies: the constructor's result at half its cost."""
    state = _new(SimState)
    _SET_Q(state, q)
    _SET_V(state, v)
    _SET_T(state, t)
    _SET_MODE(state, mode)
    _SET_STANCE(state, stance_foot)
    _SET_FRONT(state, front_foot)
    _SET_STEP(state, step)
    _SET_F_STANCE(state, stance_force)
    _SET_F_FRONT(state, front_force)
    _SET_ARMED(state, armed)
    _SET_LEG(state, leg)
    return state


def other_leg(leg: int) -> int:
    """The other physical leg: the stance leg after a relabelling (take-off, re-contact)."""
    return 1 - leg


def takeoff_state(state: SimState) -> SimState:
    """The measurement after a take-off from double-support `state`, as the plant relabels it.

    The front foot becomes the stance foot (`relabel` of q and v, `other_leg`), the
    robot is in single support with the touchdown not yet armed; the stance force is
    the one last measured on that foot (the plant measures new ones at its next sample).
    """
    q, v = relabel(state.q, state.v)
    return replace(
        state,
        q=q,
        v=v,
        mode=Mode.SINGLE,
        stance_foot=state.front_foot,
        front_foot=None,
        stance_force=state.front_force,
        front_force=_zero2(),
        armed=False,
        stance_leg=other_leg(state.stance_leg),
    )


def _wrap(x: float, center: float) -> float:
    return float(center + (x - center + np.pi) % (2 * np.pi) - np.pi)


#: linear part of the leg relabelling q -> q' (see `relabel`)
RELABEL_MATRIX = np.array(
    [
        [1.0, 1.0, 1.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, -1.0, 0.0],
        [0.0, 0.0, -1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, -1.0, 0.0, 1.0],
    ]
)


def relabel(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Swap the roles of the legs: the swing leg becomes the stance leg.

    The physical state is unchanged; only its coordinates change. With the old
    segment angles, the new stance shank points from the new stance foot (the old
    swing foot) up to its knee: q1' = q1+q2+q3+q4+pi, q2' = -q4, q3' = -q3,
    q4' = -q2, q5' = q5 - q3 - pi; velocities map by the linear part. Angles are
    wrapped to the branches around `STANDING` so that no coordinate jumps.

    Args:
        q: joint angles [rad]; v: joint velocities [rad/s].

    Returns:
        (q', v') in the relabelled coordinates.
    """
    q = checks.array("q", q, (NQ,))
    v = checks.array("v", v, (NQ,))
    qn = RELABEL_MATRIX @ q + np.array([np.pi, 0.0, 0.0, 0.0, -np.pi])
    qn = np.array([_wrap(x, c) for x, c in zip(qn, STANDING, strict=True)])
    return qn, RELABEL_MATRIX @ v


def relabel_torque(tau: np.ndarray) -> np.ndarray:
    """Joint torques of the old labelling in the relabelled coordinates (at a take-off).

    The physical knee and hip torques are kept, expressed in the new coordinates
    (power-consistent: tau' = R^-T tau = R^T tau, as R is orthogonal and R = R^-1); the
    lifted foot's ankle torque acts on nothing any more and is dropped.
    """
    return RELABEL_MATRIX.T @ np.concatenate(([0.0], np.asarray(tau, dtype=float)[1:]))
