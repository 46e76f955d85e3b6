"""Types of the hybrid plant: outcomes, events, terrain, external forces, settings.

`ForceSchedule` also keeps which external forces are on (their time windows), for
`wbc.sim.hybrid.HybridSimulator`.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass, field
from enum import Enum
from itertools import pairwise
from typing import Any

import numpy as np

from wbc import checks
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.sim.biped import DS_METHODS, Biped, PointForce

__all__ = [
    "Event",
    "EventKind",
    "ExternalForce",
    "ForceSchedule",
    "Outcome",
    "SimConfig",
    "Terrain",
]


class Outcome(Enum):
    """How a run ended."""

    OK = "ok"  #: reached the requested time or number of steps
    FALL = "fall"
    FOOT_BELOW_GROUND = "foot_below_ground"
    KNEE_SINGULAR = "knee_singular"
    DIVERGED = "diverged"
    UNILATERAL_VIOLATION = "unilateral_violation"
    FRICTION_VIOLATION = "friction_violation"
    CONTROLLER_FAILURE = "controller_failure"  #: the controller raised (see `abort`)


class EventKind(Enum):
    """Kinds of `Event`; violation episodes are sampled at the control period."""

    TOUCHDOWN = "touchdown"
    TAKEOFF = "takeoff"
    RECONTACT = "recontact"  #: the lifted foot landed again: the take-off is undone
    UNILATERAL_VIOLATION = "unilateral_violation"  #: an episode of pulling contact force
    FRICTION_VIOLATION = "friction_violation"  #: an episode outside the friction cone
    END = "end"  #: the run ended; details["outcome"] says how


@dataclass(frozen=True)
class Event:
    """A discrete event: its kind, time [s] and JSON-serialisable details."""

    kind: EventKind
    t: float
    details: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def make(cls, kind: EventKind, t: float, **details: Any) -> Event:
        """An event with `details` made JSON-serialisable (arrays to lists, numpy scalars
        to Python numbers)."""
        return cls(kind, t, {k: _jsonable(x) for k, x in details.items()})


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


@dataclass(frozen=True)
class Terrain:
    """Piecewise-constant ground height z(x).

    Attributes:
        edges: increasing x positions of the step edges [m].
        heights: ``len(edges) + 1`` heights [m]; heights[i] holds for
            edges[i-1] <= x < edges[i]. The default is flat ground z = 0.
    """

    edges: tuple[float, ...] = ()
    heights: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        edges = tuple(float(x) for x in checks.array("edges", self.edges, (None,)))
        heights = tuple(float(x) for x in checks.array("heights", self.heights, (None,)))
        if len(heights) != len(edges) + 1:
            raise InvalidParameterError(
                f"heights must have len(edges) + 1 = {len(edges) + 1} entries, got {len(heights)}"
            )
        if any(b <= a for a, b in pairwise(edges)):
            raise InvalidParameterError(f"edges must be strictly increasing, got {edges}")
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "heights", heights)

    def height(self, x: float) -> float:
        """Ground height [m] at x [m]."""
        return self.heights[bisect_right(self.edges, x)]


@dataclass(frozen=True)
class ExternalForce:
    """A world-frame force (fx, fz) [N] at a point of `frame`, on for [t_start, t_start + duration).

    The point is the frame origin moved by `offset` in the frame's (x, z) axes [m]
    (the trunk CoM: ``frame="hip", offset=(com_ratio * trunk_length, 0)``). Frames are
    roles, so a force on ``"swing_foot"`` follows whichever leg is swinging.
    """

    frame: str
    force: tuple[float, float]
    t_start: float
    duration: float
    offset: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        checks.finite("t_start", self.t_start)
        checks.positive("duration", self.duration, "[s]")
        PointForce(self.frame, self.force, self.offset)  # validates frame type and shapes

    @property
    def t_end(self) -> float:
        return float(self.t_start) + float(self.duration)

    @property
    def load(self) -> PointForce:
        return PointForce(self.frame, self.force, self.offset)


class ForceSchedule:
    """The external forces of a run and which of them are on.

    Args:
        forces: the forces with their time windows.
        biped: the robot, to resolve each force's point (`Biped.resolve_loads`).

    Attributes:
        forces: the forces, in the given order.
        edges: the sorted window edges [s] (integration steps are split there).
        active: the resolved loads on since the last `switch` (`BipedKernels.fext_at`).
        total: their summed force, world (x, z) [N].
    """

    def __init__(self, forces: tuple[ExternalForce, ...], biped: Biped) -> None:
        forces = tuple(forces)
        for f in forces:
            if not isinstance(f, ExternalForce):
                raise InvalidParameterError(f"forces must be ExternalForce objects, got {f!r}")
        self._resolved = [biped.resolve_loads((f.load,))[0] for f in forces]
        self.forces = forces
        self.edges = sorted({e for f in forces for e in (float(f.t_start), f.t_end)})
        self.clear()

    def clear(self) -> None:
        """No force on (the start of a run)."""
        self.active: list = []
        self.total = np.zeros(2)

    def switch(self, t: float) -> bool:
        """Switch to the forces on at time t [s]; True if the set changed."""
        if not self.forces:
            return False
        on = [i for i, f in enumerate(self.forces) if f.t_start <= t < f.t_end]
        active = [self._resolved[i] for i in on]
        changed = len(active) != len(self.active) or any(
            a is not b for a, b in zip(active, self.active, strict=False)
        )
        self.active = active
        self.total = np.zeros(2)
        for i in on:
            self.total += self.forces[i].force
        return changed


@dataclass(frozen=True)
class SimConfig:
    """Settings of `HybridSimulator` (times [s], lengths [m]).

    Attributes:
        control_period: zero-order-hold period of the torques (the paper's 0.1 ms).
        substeps: fixed RK4 steps per control period.
        double_support: ``"kkt"`` (constrained system solved by pinocchio, the
            default, being the cheaper to evaluate: ``docs/simulator.md``) or
            ``"gamma"`` (the paper's reduced model, eq. (10)-(11)); both give the same
            accelerations and forces to round-off (tested).
        mu: friction coefficient of the cone |f_x| <= mu f_z.
        strict_unilateral: end the run when a normal force pulls (f_z < 0).
        strict_friction: end the run when a force leaves the friction cone.
        force_tolerance: a contact force violates the unilateral constraint or the
            cone only by more than this [N] (f_z < -tol, |f_x| > mu f_z + tol), for the
            strict ends and the violation episodes: a QP solver puts the force it
            limits on the cone's edge, and the plant's own solve of it lands there to
            round-off (~1e-13 N past it), which is not a slip.
        force_takeoff: take off when the stance (rear) normal force in double support
            falls through 0, instead of letting it pull.
        clearance: height the swing foot must clear before touchdown is armed.
        fall_height: FALL when the CoM is less than this above the stance foot.
        ground_tolerance: depth the unarmed swing foot may reach under the ground
            before a re-contact or FOOT_BELOW_GROUND, the tolerance of initial-state
            checks, and the height jump of the touchdown guard that marks a terrain
            riser strike.
        recontact: a lifted foot that comes back to the ground before it is armed,
            behind the stance foot, lands again (inelastic impact, eq. (5)) and the
            robot is back in double support on the same two footholds: physically a
            foot that has just let go (e.g. a forced take-off under a delayed or noisy
            command) and is pushed down again stays on the ground. False: such a
            foot ends the run with FOOT_BELOW_GROUND. A foot in front of the stance
            foot that hits the ground unarmed always ends it (a stumble).
        terminal_guards: False disables FALL, FOOT_BELOW_GROUND and KNEE_SINGULAR
            (for studies of the unforced flow); DIVERGED always stays on.
        event_time_tol: time tolerance of event location.
        record: which control samples the log keeps as rows: ``"all"`` (the default),
            ``"none"`` (no rows: events and outcome only), or an int N >= 1 (every N-th
            sample counted from `reset`, N = 1 being "all"). Unless "none", the final
            state is logged too. Violation episodes are tracked at every sample anyway;
            `wbc.sim.gait` interpolates between rows, so thinning coarsens its VLOs.
        max_rows: keep only the latest `max_rows` rows (older ones are dropped, memory
            stays bounded), for long or live runs; None keeps all.
    """

    control_period: float = 1e-4
    substeps: int = 1
    double_support: str = "kkt"
    mu: float = 1.0
    strict_unilateral: bool = False
    strict_friction: bool = False
    force_tolerance: float = 1e-9
    force_takeoff: bool = True
    clearance: float = 0.01
    fall_height: float = 0.4
    ground_tolerance: float = 1e-6
    recontact: bool = True
    terminal_guards: bool = True
    event_time_tol: float = 1e-10
    record: str | int = "all"
    max_rows: int | None = None

    def __post_init__(self) -> None:
        checks.positive("control_period", self.control_period, "[s]")
        if (
            not isinstance(self.substeps, int)
            or isinstance(self.substeps, bool)
            or (self.substeps < 1)
        ):
            raise InvalidParameterError(f"substeps must be an int >= 1, got {self.substeps!r}")
        if self.double_support not in DS_METHODS:
            raise UnknownNameError("double-support method", self.double_support, DS_METHODS)
        checks.nonnegative("mu", self.mu)
        checks.nonnegative("force_tolerance", self.force_tolerance, "[N]")
        checks.nonnegative("clearance", self.clearance, "[m]")
        checks.finite("fall_height", self.fall_height)
        checks.positive("ground_tolerance", self.ground_tolerance, "[m]")
        checks.in_range("event_time_tol", self.event_time_tol, 0.0, self.control_period)
        for name in (
            "strict_unilateral",
            "strict_friction",
            "force_takeoff",
            "recontact",
            "terminal_guards",
        ):
            if not isinstance(getattr(self, name), bool):
                raise InvalidParameterError(f"{name} must be a bool, got {getattr(self, name)!r}")
        if self.record not in ("all", "none") and not _is_count(self.record):
            raise InvalidParameterError(
                f'record must be "all", "none" or an int N >= 1 (every N-th sample), '
                f"got {self.record!r}"
            )
        if self.max_rows is not None and not _is_count(self.max_rows):
            raise InvalidParameterError(
                f"max_rows must be None or an int >= 1, got {self.max_rows!r}"
            )

    @property
    def record_every(self) -> int:
        """Control samples per logged row: 1 for "all", N for an int, 0 for "none"."""
        if self.record == "all":
            return 1
        return 0 if self.record == "none" else self.record


def _is_count(x: object) -> bool:
    """An int >= 1 (not a bool)."""
    return isinstance(x, int) and not isinstance(x, bool) and x >= 1
