"""Running the robustness study: one case through `walk`, the push bisection
(`largest_passing`), the process pool, the study and the soak test."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import numpy as np

from wbc import checks
from wbc.apps.output import progress_to_stderr
from wbc.apps.robustness.plan import (
    ENTRY_KEYS,
    SECTIONS,
    Case,
    StudyPlan,
    planned_pushes,
    planned_runs,
    walked,
)
from wbc.apps.walk import walk
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.sim.biped import BipedParams
from wbc.sim.disturbances import ControlDelay, SensorNoise
from wbc.sim.gait import converged_fixed_point
from wbc.sim.hybrid import EventKind, ExternalForce, SimConfig, Terrain
from wbc.tasks.walking import SOLVER_NAMES, SlipGait, WalkingParams, slip_gait

#: step metrics kept per step of a run record (and compared by `drift`)
STEP_KEYS = ("step_length", "vlo_z", "vlo_theta", "robot_energy_vlo", "slip_energy_vlo")
#: run-record keys kept for the unperturbed and soak runs only
_BULKY = ("touchdowns", "takeoffs", "steps")


# ------------------------------------------------------------------------ one run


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
        "steps": [{k: getattr(s, k) for k in STEP_KEYS} for s in r.steps],
    }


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
    what = " ".join(ENTRY_KEYS[job.section](job.entry)) if job.section in ENTRY_KEYS else ""
    return f"{job.solver} {job.section} {what}".rstrip()


def _jobs(solver: str, plan: StudyPlan, sections: Sequence[str], gait: SlipGait) -> list[Job]:
    """The solver's runs that need no unperturbed run first (all but the pushes)."""
    runs = planned_runs(solver, plan, sections, gait)
    return [Job(solver, section, entry, run_case, (case, gait)) for section, entry, case in runs]


def _push_jobs(
    solver: str, nominal: dict, plan: StudyPlan, gait: SlipGait
) -> tuple[list[Job], list[dict]]:
    """Bisection jobs of a solver once its unpushed run is known, and the entries of the
    pushes it cannot take (`planned_pushes`)."""
    searches, skipped = planned_pushes(nominal, plan)
    jobs = []
    for p in searches:
        args = (solver, p.t_start, p.direction, p.required, plan, gait)
        jobs.append(Job(solver, "push", p.entry, push_threshold, args))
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


def _check_solvers(solvers: Sequence[str]) -> list[str]:
    solvers = list(dict.fromkeys(solvers))
    if not solvers:
        raise InvalidParameterError("solvers must name at least one solver")
    for s in solvers:
        if s not in SOLVER_NAMES:
            raise UnknownNameError("solver", s, SOLVER_NAMES)
    return solvers


def _check_jobs(jobs: int) -> int:
    return checks.integer("jobs", jobs, 1, 64)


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
    say = progress or progress_to_stderr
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
        fill_shifts(res)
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


def fill_shifts(res: dict[str, Any]) -> None:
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
    steps = checks.integer("soak steps", steps, 1, 100_000)
    say, gait, t0 = progress or progress_to_stderr, nominal_gait(), time.perf_counter()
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
    for k in STEP_KEYS:
        a = np.array([s[k] for s in st])
        first, last = float(a[:w].mean()), float(a[-w:].mean())
        out[k] = {
            "first": first,
            "last": last,
            "change": last - first,
            "std_last": float(a[-w:].std()),
        }
    return out
