"""Robustness of the walking controllers: pushes, model errors, noise, delay, uneven ground.

Every run is one `walk` of the Table II plant from the SLIP fixed point, with one
disturbance (tracker issue 7):

* **push**: a horizontal force on the trunk CoM (frame ``hip``, offset
  ``com_ratio * trunk_length`` along the trunk) for `push_duration`, forward or
  backward, centred at 20 / 50 / 80 % of the first single support after a touchdown
  (``early_ss``, ``mid_ss``, ``late_ss``) or in the middle of the first double
  support (``double``); times from the solver's own unpushed run. The result is the
  largest impulse [N s] after which the robot still makes `after` touchdowns, found
  by `largest_passing` (doubling, then bisection). A solver whose unpushed run does
  not walk that far gets no bisection (its entry says so).
* **mismatch**: the *controller's* model differs from the plant by a relative change
  of one field of `BipedParams` (each mass, the trunk inertia, each segment length);
  the plant stays Table II. The controller needs the SLIP mass to equal its model's
  mass, so its template is the nominal one with m, k and E scaled by the model's
  mass ratio (`model_gait`): the same motion per unit mass (same fixed point, speed
  and leg angles), so the run isolates the model error from a change of gait.
* **noise**: Gaussian noise on the measured q and v (`wbc.sim.disturbances.SensorNoise`,
  seeded); **delay**: the torques reach the plant k control periods late
  (`ControlDelay`).
* **terrain**: a step down or up of a few centimetres, its edge halfway between the
  template's first and second footholds (1.5 step lengths ahead of the start), so the
  second touchdown lands on the new level.

The result of a run is the number of touchdowns it made out of the planned ones, its
outcome and its VLO fixed point (mean of the last 5 steps, `converged_fixed_point`)
minus the solver's unperturbed one. Runs are independent jobs on a process pool;
`soak` is the long-run drift check.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from wbc import checks
from wbc.apps.walk import walk
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.sim.biped import BipedParams
from wbc.sim.disturbances import ControlDelay, SensorNoise
from wbc.sim.gait import converged_fixed_point
from wbc.sim.hybrid import EventKind, ExternalForce, SimConfig, Terrain
from wbc.tasks.walking import SOLVER_NAMES, SlipGait, WalkingParams, slip_gait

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
_STEP_KEYS = ("step_length", "vlo_z", "vlo_theta", "robot_energy_vlo", "slip_energy_vlo")
#: run-record keys kept for the unperturbed and soak runs only
_BULKY = ("touchdowns", "takeoffs", "steps")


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


# ------------------------------------------------------------------------ one run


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


@lru_cache(maxsize=1)
def nominal_gait() -> SlipGait:
    """The Table I gait (`slip_gait`), computed once per process (it takes seconds)."""
    return slip_gait()


def model_gait(model: BipedParams, gait: SlipGait) -> SlipGait:
    """The template for a controller whose model weighs `model.total_mass`.

    m, k and E scale with the mass ratio, so the SLIP's acceleration and energy per
    unit mass (hence its fixed point, speed and leg angles) are unchanged.
    """
    r = model.total_mass / gait.params.m
    if abs(r - 1.0) < 1e-12:
        return gait
    p = gait.params
    return replace(gait, params=replace(p, m=p.m * r, k=p.k * r, E=p.E * r))


def trunk_push(
    t_start: float, impulse: float, duration: float, plant: BipedParams
) -> ExternalForce:
    """A horizontal force at the trunk CoM, `impulse` [N s] spread over `duration` [s]."""
    offset = (plant.com_ratio * plant.trunk_length, 0.0)
    return ExternalForce("hip", (impulse / duration, 0.0), t_start, duration, offset)


def run_case(case: Case, gait: SlipGait) -> dict[str, Any]:
    """Walk one case; any exception is recorded as outcome ``"error"``, never raised."""

    disturbances: list[Callable[[Any], Any]] = []
    if case.noise != (0.0, 0.0):
        disturbances.append(lambda c: SensorNoise(c, *case.noise, seed=case.seed))
    if case.delay:
        disturbances.append(lambda c: ControlDelay(c, case.delay))
    t0 = time.perf_counter()
    try:
        plant = BipedParams()
        model = replace(plant, **{k: getattr(plant, k) * (1.0 + d) for k, d in case.model})
        forces = ()
        if case.push is not None:
            forces = (trunk_push(case.push[0], case.push[1], case.push_duration, plant),)
        terrain = None
        if case.terrain is not None:
            terrain = Terrain((case.terrain[0],), (0.0, case.terrain[1]))
        config = None
        if case.ground_tolerance is not None:
            config = SimConfig(ground_tolerance=case.ground_tolerance)
        r = walk(
            WalkingParams.for_solver(case.solver),
            case.steps,
            gait=model_gait(model, gait),
            plant=plant,
            model=model,
            forces=forces,
            terrain=terrain,
            config=config,
            progress=lambda _line: None,
            disturbances=disturbances,
        )
    except Exception as exc:  # one run must not end the study; the error is reported
        return {
            "outcome": "error",
            "error": f"{type(exc).__name__}: {exc}",
            "steps_completed": 0,
            "wall_time": time.perf_counter() - t0,
        }
    return {
        "outcome": r.outcome.value,
        "steps_completed": r.steps_completed,
        "sim_time": r.sim_time,
        "t_end": float(r.log.t[-1]),
        "wall_time": r.wall_time,
        "fixed_point": converged_fixed_point(r.steps),
        "touchdowns": [(e.t, e.details["foot"][0]) for e in r.log.events_of(EventKind.TOUCHDOWN)],
        "takeoffs": [e.t for e in r.log.events_of(EventKind.TAKEOFF)],
        "recontacts": len(r.log.events_of(EventKind.RECONTACT)),
        # how the run ended: the plant's guard, or the controller's error message
        "end": {k: v for e in r.log.events_of(EventKind.END) for k, v in e.details.items()},
        "steps": [{k: getattr(s, k) for k in _STEP_KEYS} for s in r.steps],
    }


def walked(record: dict[str, Any], required: int) -> bool:
    """Whether a run ended well after at least `required` touchdowns."""
    return record["outcome"] == "ok" and record["steps_completed"] >= required


# ------------------------------------------------------------------------ pushes


@dataclass(frozen=True)
class Bracket:
    """Result of `largest_passing`: `lo` passed, `hi` failed (inf: no failure found)."""

    lo: float
    hi: float
    evaluations: int


def largest_passing(
    passes: Callable[[float], bool],
    lo: float,
    hi: float,
    *,
    evaluations: int,
    tol: float = 0.0,
    grow: float = 2.0,
    limit: float = math.inf,
) -> Bracket:
    """Bracket the largest x with ``passes(x)``, for a predicate true below a threshold.

    `passes(lo)` is taken as known to hold. `hi` is tried first and multiplied by
    `grow` while it passes (up to `limit`); then the bracket is bisected until it is
    `tol` wide or `evaluations` calls have been made.

    Returns:
        The bracket: ``passes(lo)`` held, ``passes(hi)`` failed (hi = inf if never).
    """
    checks.positive("grow - 1", grow - 1.0)
    failed, n = math.inf, 0
    while n < evaluations and failed - lo > tol:
        x = 0.5 * (lo + failed) if failed < math.inf else min(hi, limit)
        n += 1
        if passes(x):
            lo = x
            if failed == math.inf:
                if x >= limit:
                    break
                hi = x * grow
        else:
            failed = x
    return Bracket(lo, failed, n)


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


def push_threshold(
    solver: str, t_start: float, direction: int, required: int, plan: StudyPlan, gait: SlipGait
) -> dict[str, Any]:
    """Largest impulse [N s] in `direction` at `t_start` that `required` touchdowns follow."""
    runs: list[dict[str, Any]] = []

    def passes(impulse: float) -> bool:
        push = (t_start, direction * impulse)
        case = Case(solver, required - 1, push, push_duration=plan.push_duration)
        case = replace(case, ground_tolerance=plan.ground_tolerance)
        rec = run_case(case, gait)
        runs.append(
            {"impulse": impulse, "outcome": rec["outcome"], "steps": rec["steps_completed"]}
        )
        if "error" in rec:
            runs[-1]["error"] = rec["error"]
        return walked(rec, required)

    b = largest_passing(
        passes, 0.0, plan.impulse_guess, evaluations=plan.push_runs, tol=plan.push_tol
    )
    return {"max_impulse": b.lo, "fails_at": None if math.isinf(b.hi) else b.hi, "runs": runs}


# ------------------------------------------------------------------------ the study


@dataclass
class Job:
    """One unit of work for the pool: a section entry and the call that computes it."""

    solver: str
    section: str
    entry: dict[str, Any]
    fn: Callable[..., dict[str, Any]]
    args: tuple


@dataclass
class Study:
    """Results per solver: ``results[solver][section]`` (``nominal`` is one record)."""

    plan: StudyPlan
    results: dict[str, dict[str, Any]] = field(default_factory=dict)
    wall_time: float = 0.0


def _label(job: Job) -> str:
    what = " ".join(_REPORT[job.section][2](job.entry)) if job.section in _REPORT else ""
    return f"{job.solver} {job.section} {what}".rstrip()


def _jobs(solver: str, plan: StudyPlan, sections: Sequence[str], gait: SlipGait) -> list[Job]:
    """The solver's runs that need no unperturbed run first (all but the pushes)."""
    steps, jobs = plan.steps, []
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
    for section, entry, case in cases:
        entry["required"] = case.steps
        case = replace(case, ground_tolerance=plan.ground_tolerance)
        jobs.append(Job(solver, section, entry, run_case, (case, gait)))
    return jobs


def _push_jobs(
    solver: str, nominal: dict, plan: StudyPlan, gait: SlipGait
) -> tuple[list[Job], list[dict]]:
    """Bisection jobs of a solver once its unpushed run is known, and the entries of the
    pushes it cannot take (its unpushed run does not walk far enough)."""
    times = push_times(nominal, plan.push_duration)
    jobs, skipped = [], []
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
            args = (solver, t0, direction, required, plan, gait)
            jobs.append(Job(solver, "push", entry, push_threshold, args))
    return jobs, skipped


def _execute(first: list[Job], jobs: int, done: Callable[[Job, dict], list[Job]]) -> None:
    """Run `first` and the jobs `done` returns for each finished one, on `jobs` processes.

    At most `jobs` jobs are in flight; follow-up jobs (the push bisections, the longest)
    go to the front of the queue.
    """
    queue = list(first)
    if jobs == 1:
        while queue:
            job = queue.pop(0)
            queue[:0] = done(job, job.fn(*job.args))
        return
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        pending: dict = {}
        while queue or pending:
            while queue and len(pending) < jobs:
                job = queue.pop(0)
                pending[pool.submit(job.fn, *job.args)] = job
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                queue[:0] = done(pending.pop(fut), fut.result())


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _check_solvers(solvers: Sequence[str]) -> list[str]:
    solvers = list(dict.fromkeys(solvers))
    if not solvers:
        raise InvalidParameterError("solvers must name at least one solver")
    for s in solvers:
        if s not in SOLVER_NAMES:
            raise UnknownNameError("solver", s, SOLVER_NAMES)
    return solvers


def _check_jobs(jobs: int) -> int:
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise InvalidParameterError(f"jobs must be an int >= 1, got {jobs!r}")
    return jobs


def study(
    solvers: Sequence[str] = SOLVER_NAMES,
    plan: StudyPlan | None = None,
    *,
    sections: Sequence[str] = SECTIONS,
    jobs: int = 2,
    progress: Callable[[str], None] | None = None,
) -> Study:
    """Run the robustness study (module docstring) for each solver.

    Args:
        solvers: walking solvers to study.
        plan: what to run (`StudyPlan()` = full, `QUICK`).
        sections: which of `SECTIONS` to run (the unperturbed run always runs).
        jobs: worker processes (1 = in this process).
        progress: called with one line per finished job (default: stderr).

    Returns:
        The results per solver and section, with fixed-point shifts filled in.

    Raises:
        UnknownNameError: an unknown solver or section; InvalidParameterError: bad jobs.
    """
    t_start = time.perf_counter()
    plan, solvers, jobs = plan or StudyPlan(), _check_solvers(solvers), _check_jobs(jobs)
    for s in sections:
        if s not in SECTIONS:
            raise UnknownNameError("section", s, SECTIONS)
    say = progress or _stderr
    gait = nominal_gait()
    steps = max(plan.steps, 1 + plan.after)  # the unpushed run also answers push(0)
    out = Study(plan, {s: {"nominal": None, **{k: [] for k in sections}} for s in solvers})
    nominal = {s: Case(s, steps, ground_tolerance=plan.ground_tolerance) for s in solvers}
    first = [Job(s, "nominal", {}, run_case, (nominal[s], gait)) for s in solvers]
    for s in solvers:
        first += _jobs(s, plan, sections, gait)
    count = [0, len(first)]

    def keep(jobs: list[Job]) -> list[Job]:  # entries listed in plan order, filled when done
        for j in jobs:
            if j.section != "nominal":
                out.results[j.solver][j.section].append(j.entry)
        return jobs

    def done(job: Job, record: dict[str, Any]) -> list[Job]:
        count[0] += 1
        res = out.results[job.solver]
        new: list[Job] = []
        if job.section == "nominal":
            res["nominal"] = record
            if "push" in sections:
                new, skipped = _push_jobs(job.solver, record, plan, gait)
                res["push"] += skipped
                keep(new)
                count[1] += len(new)
        else:
            job.entry.update({k: v for k, v in record.items() if k not in _BULKY})
        say(
            f"[robustness] {count[0]}/{count[1]} {_label(job)}: {_brief(job.section, record)}"
            f" (elapsed {time.perf_counter() - t_start:.0f} s)"
        )
        return new

    _execute(keep(first), jobs, done)
    for res in out.results.values():
        _fill_shifts(res)
    out.wall_time = time.perf_counter() - t_start
    return out


def _brief(section: str, r: dict[str, Any]) -> str:
    if section == "push":
        hi = r["fails_at"]
        return (
            f">= {r['max_impulse']:.1f} N s"
            + (f", < {hi:.1f}" if hi else "")
            + f" ({len(r['runs'])} runs)"
        )
    what = f"{r['outcome']}, {r['steps_completed']} touchdowns, {r['wall_time']:.0f} s"
    return what + (f" [{r['error']}]" if "error" in r else "")


def _fill_shifts(res: dict[str, Any]) -> None:
    """Fixed point of each run minus the unperturbed one [m], [rad] (None if either is missing)."""
    ref = (res["nominal"] or {}).get("fixed_point")
    for section in ("mismatch", "noise", "delay", "terrain"):
        for e in res.get(section, []):
            fp = e.get("fixed_point")
            e["shift"] = (
                {"z": fp["z"] - ref["z"], "theta": fp["theta"] - ref["theta"]}
                if fp and ref and walked(e, e["required"])
                else None
            )


# ------------------------------------------------------------------------ soak


def soak(
    solvers: Sequence[str] = SOLVER_NAMES,
    steps: int = 500,
    *,
    window: int = 50,
    jobs: int = 2,
    progress: Callable[[str], None] | None = None,
) -> dict[str, dict[str, Any]]:
    """Walk `steps` steps per solver and compare the first and last `window` steps.

    Returns:
        Per solver: outcome, touchdowns, wall time and, per quantity of the step
        metrics (step length [m], VLO z [m] and theta [rad], robot and SLIP energy at
        VLO [J]), the mean over the first and the last window and their difference.
        The window shrinks to a third of the steps walked when fewer than 3 windows.
    """
    solvers, jobs = _check_solvers(solvers), _check_jobs(jobs)
    steps = checks.positive("soak steps", steps)
    if steps != int(steps):
        raise InvalidParameterError(f"soak steps must be a whole number, got {steps!r}")
    say, gait, t0 = progress or _stderr, nominal_gait(), time.perf_counter()
    out: dict[str, dict[str, Any]] = {}

    def done(job: Job, rec: dict[str, Any]) -> list[Job]:
        out[job.solver] = drift(rec, window)
        say(
            f"[soak] {job.solver}: {_brief('soak', rec)} (elapsed {time.perf_counter() - t0:.0f} s)"
        )
        return []

    first = [Job(s, "soak", {}, run_case, (Case(s, int(steps)), gait)) for s in solvers]
    _execute(first, jobs, done)
    return {s: out[s] for s in solvers}


def drift(record: dict[str, Any], window: int = 50) -> dict[str, Any]:
    """First- vs last-window means of the step metrics of a run record (see `soak`)."""
    st = record.get("steps", [])
    w = min(window, len(st) // 3)
    out = {k: record.get(k) for k in ("outcome", "steps_completed", "sim_time", "wall_time")}
    out["window"] = w
    if w < 1:
        return out
    for k in _STEP_KEYS:
        a = np.array([s[k] for s in st])
        first, last = float(a[:w].mean()), float(a[-w:].mean())
        out[k] = {
            "first": first,
            "last": last,
            "change": last - first,
            "std_last": float(a[-w:].std()),
        }
    return out


# ------------------------------------------------------------------------ report


def _run_text(e: dict[str, Any]) -> str:
    """``touchdowns/required``, then the outcome of a failed run or the fixed-point shift."""
    cell = f"{min(e['steps_completed'], e['required'])}/{e['required']}"
    rc = f", {e['recontacts']} re-contacts" if e.get("recontacts") else ""
    if not walked(e, e["required"]):
        end = e.get("end") or {}
        why = end.get("error") or end.get("guard")  # the controller's error, the guard
        return f"{cell} {e['outcome']}" + (f" ({why})" if why else "") + rc
    s = e.get("shift")
    return cell + (f", {s['z'] * 1e3:+.1f} mm, {s['theta'] * 1e3:+.1f} mrad" if s else "") + rc


def _push_text(e: dict[str, Any]) -> str:
    if "note" in e:
        return "n/a: " + e["note"]
    hi = e.get("fails_at")
    return f"{e['max_impulse']:.1f}" + (f" (falls at {hi:.1f})" if hi else " (no fall found)")


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


#: per section: title, row-key columns, row key of an entry, cell text, x value for figures
_REPORT: dict[str, tuple[str, tuple[str, ...], Callable, Callable, Callable]] = {
    "push": (
        "Pushes of {push_duration:g} s on the trunk CoM: largest impulse [N s] after which"
        " the robot makes {after} more touchdowns",
        ("phase", "direction"),
        lambda e: (e["phase"], e["direction"]),
        _push_text,
        None,
    ),
    "mismatch": (
        "Model mismatch (controller's model vs the Table II plant)",
        ("parameter", "change"),
        lambda e: (e["parameter"], f"{e['change']:+.0%}"),
        _run_text,
        lambda e: 100 * e["change"],
    ),
    "noise": (
        "Sensor noise on q and v",
        ("std_q [rad]", "std_v [rad/s]"),
        lambda e: (f"{e['std_q']:g}", f"{e['std_v']:g}"),
        _run_text,
        lambda e: e["std_q"],
    ),
    "delay": (
        "Control delay (periods of 0.1 ms)",
        ("delay",),
        lambda e: (str(e["periods"]),),
        _run_text,
        lambda e: e["periods"],
    ),
    "terrain": (
        "Uneven ground: a step edge 1.5 step lengths ahead",
        ("ground after the edge [cm]",),
        lambda e: (f"{e['height'] * 100:+.0f}",),
        _run_text,
        lambda e: 100 * e["height"],
    ),
}


def markdown(study: Study) -> str:
    """The report: one table per section, one column per solver.

    Run cells read ``touchdowns/required``, then the outcome if the run fell, else the
    VLO fixed-point shift (z [mm], theta [mrad]) from the solver's unperturbed run, and
    the number of re-contacts of a lifted foot (`SimConfig.recontact`) if any.
    """
    res, p = study.results, study.plan
    lines = [
        "# Robustness study",
        "",
        f"{p.steps}-step runs ({p.after} touchdowns after a push); {p.push_runs} runs per"
        f" bisection (tolerance {p.push_tol:g} N s); plant ground tolerance "
        f"{'1e-06 (default)' if p.ground_tolerance is None else f'{p.ground_tolerance:g}'} m."
        f" Wall time {study.wall_time:.0f} s.",
        "",
        "## Unperturbed runs",
        "",
        _table(
            ["solver", "outcome", "touchdowns", "VLO fixed point z [m], theta [rad]"],
            [[s, *_nominal_cells(r["nominal"])] for s, r in res.items()],
        ),
    ]
    for section, (title, head, key, cell, _) in _REPORT.items():
        rows: dict[tuple, dict[str, str]] = {}
        for solver, r in res.items():
            for e in r.get(section, []):
                rows.setdefault(key(e), {})[solver] = cell(e)
        if rows:
            body = [[*k, *(v.get(s, "") for s in res)] for k, v in rows.items()]
            title = title.format(**asdict(p))
            lines += ["", f"## {title}", "", _table([*head, *res], body)]
    if any(r.get("mismatch") for r in res.values()):
        lines += ["", "Mismatch: " + "; ".join(_mismatch_summary(s, r) for s, r in res.items())]
    return "\n".join(lines) + "\n"


def _nominal_cells(rec: dict | None) -> list[str]:
    fp = rec.get("fixed_point")
    where = f"{fp['z']:.4f}, {fp['theta']:.4f}" if fp else "-"
    return [rec["outcome"], str(rec["steps_completed"]), where]


def _mismatch_summary(solver: str, res: dict) -> str:
    m = res.get("mismatch", [])
    ok = [e for e in m if walked(e, e["required"])]
    dz = [abs(e["shift"]["z"]) * 1e3 for e in ok if e.get("shift")]
    mean = f", mean |z shift| {np.mean(dz):.1f} mm" if dz else ""
    return f"{solver} walks {len(ok)}/{len(m)} cases to the end{mean}"


def figures(study: Study, out: str | Path) -> list[Path]:
    """Write ``push.png`` (bars per phase) and ``disturbances.png`` (touchdowns and
    fixed-point shift against each disturbance's size) for the sections that ran."""
    from matplotlib.figure import Figure

    from wbc.apps.figures import COLORS
    from wbc.apps.output import save_figure

    out, paths, res = Path(out), [], study.results
    cases = list(
        dict.fromkeys(_REPORT["push"][2](e) for r in res.values() for e in r.get("push", []))
    )
    if cases:
        fig = Figure(figsize=(2 + 1.5 * len(cases), 4))
        ax, width = fig.add_subplot(), 0.8 / len(res)
        for i, (solver, r) in enumerate(res.items()):
            got = {_REPORT["push"][2](e): e.get("max_impulse", 0.0) for e in r.get("push", [])}
            ax.bar(np.arange(len(cases)) + i * width, [got.get(c, 0.0) for c in cases], width,
                   label=solver, color=COLORS[solver])  # fmt: skip
        ax.set_xticks(np.arange(len(cases)) + 0.4 - width / 2, ["\n".join(c) for c in cases])
        ax.set_ylabel("largest impulse walked through [N s]")
        ax.legend()
        fig.tight_layout()
        paths.append(save_figure(fig, out / "push.png"))
    panels = [
        (k, name, lambda e, name=name: e.get("parameter", name) == name)
        for k in ("mismatch", "noise", "delay", "terrain")
        for name in dict.fromkeys(e.get("parameter", k) for r in res.values() for e in r.get(k, []))
    ]
    if panels:
        fig = Figure(figsize=(3 * len(panels), 5.5))
        axes = fig.subplots(2, len(panels), squeeze=False)
        for j, (k, name, pick) in enumerate(panels):
            x_of = _REPORT[k][4]
            for solver, r in res.items():
                es = sorted((e for e in r.get(k, []) if pick(e)), key=x_of)
                x = [x_of(e) for e in es]
                dz = [1e3 * e["shift"]["z"] if e.get("shift") else np.nan for e in es]
                axes[0, j].plot(x, [e["steps_completed"] for e in es], "o-", label=solver,
                                color=COLORS[solver])  # fmt: skip
                axes[1, j].plot(x, dz, "o-", color=COLORS[solver])
            axes[0, j].set_title(name)
            axes[1, j].set_xlabel(_REPORT[k][1][0].replace("parameter", "model change [%]"))
        axes[0, 0].set_ylabel("touchdowns")
        axes[1, 0].set_ylabel("VLO z shift [mm]")
        axes[0, 0].legend()
        fig.tight_layout()
        paths.append(save_figure(fig, out / "disturbances.png"))
    return paths


def to_json(study: Study) -> dict[str, Any]:
    """One object per solver: its plan and sections (SI units; inf and NaN as null)."""
    from wbc.apps.output import json_safe

    plan = asdict(study.plan)
    return json_safe({s: {"plan": plan, **r} for s, r in study.results.items()})


def soak_markdown(result: dict[str, dict[str, Any]]) -> str:
    """The soak report: per solver, first- vs last-window means of each step metric."""
    rows = []
    for solver, r in result.items():
        head = f"{solver} ({r['outcome']}, {r['steps_completed']} touchdowns, window {r['window']})"
        for k in (k for k in _STEP_KEYS if k in r):
            d = r[k]
            cells = (
                f"{d['first']:.6g}",
                f"{d['last']:.6g}",
                f"{d['change']:+.3g}",
                f"{d['std_last']:.3g}",
            )
            rows.append([head, k, *cells])
            head = ""
        if head:
            rows.append([head, "too few steps", "", "", "", ""])
    header = ["solver", "quantity (SI)", "first window", "last window", "change", "std (last)"]
    return "# Soak test\n\n" + _table(header, rows) + "\n"


def write(study: Study, out: str | Path) -> Path:
    """Write ``robustness.md`` (with the figures linked), ``robustness.json`` and the
    figures to `out` (created); returns the report's path."""
    import json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "robustness.json").write_text(json.dumps(to_json(study), indent=1))
    links = "".join(f"\n![{p.stem}]({p.name})\n" for p in figures(study, out))
    report = out / "robustness.md"
    report.write_text(markdown(study) + links)
    return report
