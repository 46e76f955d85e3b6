"""What the robustness study runs: its sections, the plan, one disturbed run (`Case`),
when the pushes start, and the plan fields given on the command line."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from wbc import checks
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.sim.biped import BipedParams

SECTIONS = ("push", "mismatch", "noise", "delay", "terrain")
#: push phases: fraction of the single support at the window's centre (None: double support)
PHASES = {"early_ss": 0.2, "mid_ss": 0.5, "late_ss": 0.8, "double": None}
MISMATCH_FIELDS = (
    "shank_mass",
    "thigh_mass",
    "trunk_mass",
    "trunk_inertia",
    "shank_length",
    "thigh_length",
    "trunk_length",
)


@dataclass(frozen=True)
class StudyPlan:
    """What the study runs (the full plan by default; see `QUICK`).

    Attributes:
        steps: steps of the mismatch, noise and delay runs (and of the unperturbed one).
        after: touchdowns required after a push ends or on the new ground level.
        phases: push phases (keys of `PHASES`); directions: +1 forward, -1 backward.
        push_duration: push window [s].
        impulse_guess: first impulse tried [N s] (doubled while the robot survives).
        push_runs: runs per bisection; push_tol: bisection stops at this width [N s].
        mismatch: `BipedParams` fields changed in the controller's model.
        levels: their relative changes.
        noise: (std_q [rad], std_v [rad/s]) levels.
        delays: control delays [periods].
        terrain: ground heights after the edge [m] (< 0 a step down).
        ground_tolerance: the plant's `SimConfig.ground_tolerance` [m] (None: its
            default, 1 um: a lifted rear foot that dips 1 um lands again, a
            re-contact; an unarmed foot in front of the stance foot ends the run).
    """

    steps: int = 30
    after: int = 10
    phases: tuple[str, ...] = tuple(PHASES)
    directions: tuple[int, ...] = (1, -1)
    push_duration: float = 0.1
    impulse_guess: float = 40.0
    push_runs: int = 6
    push_tol: float = 2.5
    mismatch: tuple[str, ...] = MISMATCH_FIELDS
    levels: tuple[float, ...] = (-0.2, -0.1, -0.05, 0.05, 0.1, 0.2)
    noise: tuple[tuple[float, float], ...] = (
        (0.001, 0.01),
        (0.003, 0.03),
        (0.01, 0.1),
        (0.03, 0.3),
    )
    delays: tuple[int, ...] = (1, 2, 3, 4, 5)
    terrain: tuple[float, ...] = (-0.04, -0.02, 0.02, 0.04)
    ground_tolerance: float | None = None

    def __post_init__(self) -> None:
        for name in ("steps", "after", "push_runs"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise InvalidParameterError(
                    f"{name} must be an int >= 1, got {getattr(self, name)!r}"
                )
        for phase in self.phases:
            if phase not in PHASES:
                raise UnknownNameError("push phase", phase, tuple(PHASES))
        for name in self.mismatch:
            if name not in BipedParams.__dataclass_fields__:
                raise UnknownNameError("BipedParams field", name, MISMATCH_FIELDS)
        checks.positive("push_duration", self.push_duration, "[s]")
        checks.positive("impulse_guess", self.impulse_guess, "[N s]")
        for level in self.levels:
            checks.in_range("mismatch level", level, -1.0, math.inf)
        if self.ground_tolerance is not None:
            checks.positive("ground_tolerance", self.ground_tolerance, "[m]")


#: the quick plan (a pipeline check, not a measurement): 2-step runs; pushes at mid
#: single support only, 2 runs per bisection, 1 touchdown required after; the trunk
#: mass at +-20 % only; one noise level; a 5-period delay; +-2 cm of ground
QUICK = StudyPlan(
    steps=2,
    after=1,
    phases=("mid_ss",),
    push_runs=2,
    mismatch=("trunk_mass",),
    levels=(-0.2, 0.2),
    noise=((0.01, 0.1),),
    delays=(5,),
    terrain=(-0.02, 0.02),
)


@dataclass(frozen=True)
class Case:
    """One disturbed run.

    Attributes:
        solver: walking solver.
        steps: `walk` steps (the run makes steps + 1 touchdowns when it walks through).
        push: (t_start [s], signed impulse [N s]) of a trunk push, or None.
        model: (BipedParams field, relative change) pairs of the controller's model.
        noise: (std_q [rad], std_v [rad/s]) of the sensor noise.
        delay: control delay [periods].
        terrain: (edge x [m], height after it [m]), or None for flat ground.
        push_duration: push window [s].
        seed: noise seed.
        ground_tolerance: the plant's `SimConfig.ground_tolerance` [m] (None: default).
    """

    solver: str
    steps: int
    push: tuple[float, float] | None = None
    model: tuple[tuple[str, float], ...] = ()
    noise: tuple[float, float] = (0.0, 0.0)
    delay: int = 0
    terrain: tuple[float, float] | None = None
    push_duration: float = 0.1
    seed: int = 0
    ground_tolerance: float | None = None


def walked(record: dict[str, Any], required: int) -> bool:
    """Whether a run ended well after at least `required` touchdowns."""
    return record["outcome"] == "ok" and record["steps_completed"] >= required


def push_times(nominal: dict[str, Any], duration: float) -> dict[str, float] | None:
    """Start time [s] of the push window per phase, from an unpushed run's first cycle.

    The run starts at VLO in single support: touchdown 1, take-off 1 (the double
    support) and touchdown 2 close the first full single support. None when the run
    has no such cycle.
    """
    td, to = [t for t, _ in nominal.get("touchdowns", [])], nominal.get("takeoffs", [])
    if len(td) < 2 or not to:
        return None
    t_td, t_to, t_td2 = td[0], to[0], td[1]
    out = {}
    for phase, frac in PHASES.items():
        centre = 0.5 * (t_td + t_to) if frac is None else t_to + frac * (t_td2 - t_to)
        out[phase] = centre - 0.5 * duration
    return out


# ------------------------------------------------------------------------ the command line


def plan_changes(args: Any) -> dict:
    """The `StudyPlan` fields given on the command line (validated by the plan)."""

    def count(name: str, text: str) -> int:
        value = checks.positive(name, text)
        if value != int(value):
            raise InvalidParameterError(f"{name} must be a whole number, got {text!r}")
        return int(value)

    changes: dict = {}
    if args.steps is not None:
        changes["steps"] = count("--steps", args.steps)
    if args.phases:
        changes["phases"] = tuple(args.phases)
    if args.fields:
        changes["mismatch"] = tuple(args.fields)
    if args.levels:
        changes["levels"] = tuple(checks.finite("--levels", x) for x in args.levels)
    if args.delays:
        changes["delays"] = tuple(count("--delays", x) for x in args.delays)
    if args.terrain:
        changes["terrain"] = tuple(checks.finite("--terrain", x) for x in args.terrain)
    return changes
