"""What the robustness study runs: its sections, the plan (`StudyPlan`, `QUICK`), one
disturbed run (`Case`), the runs and push searches of a solver, and the plan of the
``wbc robustness`` options.

Each run has an *entry*: the JSON record of the report's row (its section's keys, e.g.
``parameter`` and ``change``, and the touchdowns it ``required``), which the study fills
with the run's result.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from wbc import checks
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.sim.biped import BipedParams

if TYPE_CHECKING:
    from wbc.tasks.walking import SlipGait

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


#: per section: the row key of an entry (what was run, as table cells)
ENTRY_KEYS: dict[str, Callable[[dict[str, Any]], tuple[str, ...]]] = {
    "push": lambda e: (e["phase"], e["direction"]),
    "mismatch": lambda e: (e["parameter"], f"{e['change']:+.0%}"),
    "noise": lambda e: (f"{e['std_q']:g}", f"{e['std_v']:g}"),
    "delay": lambda e: (str(e["periods"]),),
    "terrain": lambda e: (f"{e['height'] * 100:+.0f}",),
}


def planned_runs(
    solver: str, plan: StudyPlan, sections: Sequence[str], gait: SlipGait
) -> list[tuple[str, dict[str, Any], Case]]:
    """The solver's runs that need no unperturbed run first (all but the pushes).

    Returns:
        (section, entry, case) in plan order; the terrain edge is 1.5 of `gait`'s step
        lengths ahead of the start.
    """
    steps = plan.steps
    cases: list[tuple[str, dict, Case]] = []
    if "mismatch" in sections:
        for name in plan.mismatch:
            for d in plan.levels:
                entry = {"parameter": name, "change": d}
                cases.append(("mismatch", entry, Case(solver, steps, model=((name, d),))))
    if "noise" in sections:
        for sq, sv in plan.noise:
            cases.append(("noise", {"std_q": sq, "std_v": sv}, Case(solver, steps, noise=(sq, sv))))
    if "delay" in sections:
        for k in plan.delays:
            cases.append(("delay", {"periods": k}, Case(solver, steps, delay=k)))
    if "terrain" in sections:
        p = gait.params
        edge = 1.5 * (gait.com_touchdown[0] + p.l0 * math.cos(p.alpha))  # 1.5 step lengths
        for h in plan.terrain:
            case = Case(solver, 1 + plan.after, terrain=(edge, h))
            cases.append(("terrain", {"height": h, "edge": edge}, case))
    out = []
    for section, entry, case in cases:
        entry["required"] = case.steps
        out.append((section, entry, replace(case, ground_tolerance=plan.ground_tolerance)))
    return out


@dataclass(frozen=True)
class PushSearch:
    """One push threshold to search (`wbc.apps.robustness.runs.push_threshold`).

    Attributes:
        entry: the report entry (phase, direction, t_start, required).
        t_start: start of the push window [s].
        direction: +1 forward, -1 backward.
        required: touchdowns the pushed run must make.
    """

    entry: dict[str, Any]
    t_start: float
    direction: int
    required: int


def planned_pushes(
    nominal: dict[str, Any], plan: StudyPlan
) -> tuple[list[PushSearch], list[dict[str, Any]]]:
    """The push searches of a solver once its unpushed run `nominal` is known, and the
    entries of the pushes it cannot take (its unpushed run does not walk far enough).

    A push must be followed by `plan.after` touchdowns beyond those made before its
    window ends.
    """
    times = push_times(nominal, plan.push_duration)
    searches, skipped = [], []
    for phase in plan.phases:
        for direction in plan.directions:
            entry: dict[str, Any] = {
                "phase": phase,
                "direction": "forward" if direction > 0 else "backward",
            }
            if times is None:
                skipped.append({**entry, "note": "the unpushed run has no full step cycle"})
                continue
            t0 = times[phase]
            before = sum(t < t0 + plan.push_duration for t, _ in nominal["touchdowns"])
            required = before + plan.after
            entry.update(t_start=t0, required=required)
            if not walked(nominal, required):
                skipped.append({**entry, "note": f"the unpushed run makes < {required} touchdowns"})
                continue
            searches.append(PushSearch(entry, t0, direction, required))
    return searches, skipped


# ------------------------------------------------------------------------ the command line


def whole_number(name: str, text: str, hi: int = 100_000) -> int:
    """A count given on the command line as `text` (a whole number in [1, hi]: counts set
    how much runs, so they are bounded).

    Raises:
        InvalidParameterError: not a whole number in range; the message names `name`.
    """
    return checks.integer(name, checks.finite(name, text), 1, hi)


def plan_changes(options: Any) -> dict[str, Any]:
    """The `StudyPlan` fields given as ``wbc robustness`` options (validated by the plan).

    Args:
        options: has the attributes ``steps``, ``phases``, ``fields``, ``levels``,
            ``delays`` and ``terrain``: None (not given) or the option's text(s), as
            argparse leaves them.
    """
    changes: dict[str, Any] = {}
    if options.steps is not None:
        changes["steps"] = whole_number("--steps", options.steps)
    if options.phases:
        changes["phases"] = tuple(options.phases)
    if options.fields:
        changes["mismatch"] = tuple(options.fields)
    if options.levels:
        changes["levels"] = tuple(checks.finite("--levels", x) for x in options.levels)
    if options.delays:
        changes["delays"] = tuple(whole_number("--delays", x, 1000) for x in options.delays)
    if options.terrain:
        changes["terrain"] = tuple(checks.finite("--terrain", x) for x in options.terrain)
    return changes


def plan_from_options(options: Any) -> StudyPlan:
    """The plan of ``wbc robustness``: `QUICK` with ``options.quick``, else the full
    `StudyPlan`, with ``options.ground_tolerance`` [m] (text or None) and the fields of
    `plan_changes` applied."""
    plan = QUICK if options.quick else StudyPlan()
    if options.ground_tolerance is not None:
        tol = checks.positive("--ground-tolerance", options.ground_tolerance, "[m]")
        plan = replace(plan, ground_tolerance=tol)
    return replace(plan, **plan_changes(options))
