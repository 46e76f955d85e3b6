"""The paper reproduction in one call: `reproduce` runs the plan on a process pool,
then writes the figures, the runs' logs, ``summary.json`` and ``report.md``."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from matplotlib.figure import Figure

from wbc import checks
from wbc.apps import figures
from wbc.apps.output import json_safe, progress_to_stderr, save_figure
from wbc.apps.reproduce.report import markdown
from wbc.apps.reproduce.runs import (
    DEFAULT_STEPS,
    ENERGY_GAINS,
    STUDY_STEPS,
    Run,
    outcome_text,
    plan,
    run_all,
    touchdowns_text,
)
from wbc.sim.slip import SlipResult
from wbc.tasks.walking import SOLVER_NAMES, SlipGait, slip_gait

#: bounds of what a user value may ask for (a run of 10^4 steps takes hours)
MAX_STEPS, MAX_JOBS = 10_000, 64


@dataclass
class Study:
    """What `reproduce` made: the report, the runs and the total wall time [s]."""

    report: Path
    runs: list[Run]
    wall_time: float
    figures: list[Path] = field(default_factory=list)


def reproduce(
    out_dir: str | Path = "results",
    steps: int = DEFAULT_STEPS,
    solvers: Sequence[str] = SOLVER_NAMES,
    energy_gains: Sequence[float] = ENERGY_GAINS,
    jobs: int = 2,
    progress: Callable[[str], None] | None = None,
    *,
    step_lines: bool = True,
    save_logs: bool = True,
) -> Study:
    """Run the paper's study and write its figures and ``report.md`` to `out_dir`.

    Args:
        out_dir: output folder (created); figures, ``report.md``, ``summary.json``
            and (with `save_logs`) the runs' logs ``logs/<run>.npz``.
        steps: steps of each solver's main run (the energy study and the extensions
            walk min(steps, `STUDY_STEPS`)).
        solvers: solvers to compare (the energy study runs for fl and nullspace).
        energy_gains: gains k_E of the energy study [1/s].
        jobs: worker processes for the runs (1 = in this process).
        progress: called with one line per finished run (default: stderr).
        step_lines: let the runs print their per-step lines to stderr.
        save_logs: save each run's `SimLog`.

    Returns:
        The study: the path of ``report.md``, the runs, the wall time.

    Raises:
        InvalidParameterError, UnknownNameError: bad steps, jobs, solvers or gains.
    """
    t0 = time.perf_counter()
    steps = checks.integer("steps", steps, 1, MAX_STEPS)
    jobs = checks.integer("jobs", jobs, 1, MAX_JOBS)
    say = progress or progress_to_stderr
    runs = plan(solvers, energy_gains, steps=steps, study_steps=min(steps, STUDY_STEPS))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gait = slip_gait()
    say(
        f"[reproduce] {len(runs)} runs ({steps} steps for each solver's main run,"
        f" {min(steps, STUDY_STEPS)} for the others) with {jobs} job(s) -> {out}"
    )

    def finished(run: Run, done: int) -> None:
        r = run.result
        what = (
            f"{outcome_text(r)}, {touchdowns_text(r)}, {r.sim_time:.2f} s simulated in"
            f" {r.wall_time:.0f} s"
            if r is not None
            else run.outcome
        )
        say(
            f"[reproduce] {done}/{len(runs)} {run.name}: {what}"
            f" (elapsed {time.perf_counter() - t0:.0f} s)"
        )

    run_all(runs, gait, jobs, finished, step_lines)

    done_runs = [r for r in runs if r.result is not None]
    duration = max((r.result.sim_time for r in done_runs), default=1.0)
    slip = figures.slip_reference(gait, duration)
    figs = _figures(runs, gait, slip, steps)
    paths = {name: save_figure(fig, out / f"{name}.png") for name, fig in figs}
    if save_logs:
        (out / "logs").mkdir(exist_ok=True)
        for r in done_runs:
            r.result.log.save(out / "logs" / f"{r.name}.npz")
    summaries = {r.name: r.summary if r.result else {"error": r.error} for r in runs}
    (out / "summary.json").write_text(json.dumps(json_safe(summaries), indent=1))
    wall = time.perf_counter() - t0
    report = out / "report.md"
    report.write_text(markdown(runs, gait, slip, paths, steps, jobs, wall, out))
    say(f"[reproduce] wrote {report} ({wall:.0f} s)")
    return Study(report=report, runs=runs, wall_time=wall, figures=list(paths.values()))


def _figures(
    runs: list[Run], gait: SlipGait, slip: SlipResult, steps: int
) -> Iterator[tuple[str, Figure]]:
    """Every figure of the study, one at a time, named ``<kind>`` or ``<kind>_<solver>``
    (its file stem)."""
    main = {r.params.solver: r.result for r in runs if r.name == r.params.solver and r.result}
    yield "com_height", figures.com_height(list(main.values()), slip)
    slip_figures = figures.slip_grf(gait, steps=min(steps, 6))  # Fig. 8 and the SLIP's others
    yield "slip_grf", slip_figures.pop("slip_grf")
    yield from slip_figures.items()
    for solver, result in main.items():
        study = sorted(
            (r.result for r in runs if r.params.solver == solver and r.result and not r.extension),
            key=lambda r: r.params.k_E,
        )
        yield f"configurations_{solver}", figures.configurations(result)
        yield f"spring_forces_{solver}", figures.spring_forces(result, slip)
        others = [r.sim_time for r in study if r is not result]
        yield f"energy_{solver}", figures.energy(study, t_max=max(others) if others else None)
        yield f"poincare_{solver}", figures.poincare(result)
