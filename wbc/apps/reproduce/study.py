"""The paper reproduction in one call: `reproduce` runs the plan on a process pool,
then writes the figures, the runs' logs, ``summary.json`` and ``report.md``."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

from wbc import checks
from wbc.apps import figures
from wbc.apps.output import json_safe
from wbc.apps.reproduce.report import _report
from wbc.apps.reproduce.runs import (
    _COST,
    DEFAULT_STEPS,
    ENERGY_GAINS,
    Run,
    _collect,
    _outcome,
    _stderr,
    _touchdowns,
    _walk,
    plan,
)
from wbc.exceptions import InvalidParameterError
from wbc.sim.slip import SlipResult
from wbc.tasks.walking import SOLVER_NAMES, SlipGait, slip_gait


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
        steps: steps per run.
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
    steps = checks.positive("steps", steps)
    jobs = checks.positive("jobs", jobs)
    for name, value in (("steps", steps), ("jobs", jobs)):
        if value != int(value):
            raise InvalidParameterError(f"{name} must be a whole number, got {value!r}")
    steps, jobs = int(steps), int(jobs)
    say = progress or _stderr
    runs = plan(solvers, energy_gains)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gait = slip_gait()
    say(f"[reproduce] {len(runs)} runs of {steps} steps with {jobs} job(s) -> {out}")

    def finished(run: Run, done: int) -> None:
        r = run.result
        what = (
            f"{_outcome(r)}, {_touchdowns(r)}, {r.sim_time:.2f} s simulated in {r.wall_time:.0f} s"
            if r is not None
            else run.outcome
        )
        say(
            f"[reproduce] {done}/{len(runs)} {run.name}: {what}"
            f" (elapsed {time.perf_counter() - t0:.0f} s)"
        )

    order = sorted(runs, key=lambda r: -_COST[r.params.solver])
    if jobs == 1:
        for done, run in enumerate(order, 1):
            _collect(run, lambda run=run: _walk(run.name, run.params, steps, gait, step_lines))
            finished(run, done)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {
                pool.submit(_walk, r.name, r.params, steps, gait, step_lines): r for r in order
            }
            for done, fut in enumerate(as_completed(futures), 1):
                _collect(futures[fut], fut.result)
                finished(futures[fut], done)

    done_runs = [r for r in runs if r.result is not None]
    duration = max((r.result.sim_time for r in done_runs), default=1.0)
    slip = figures.slip_reference(gait, duration)
    paths = _figures(runs, gait, slip, out, steps)
    if save_logs:
        (out / "logs").mkdir(exist_ok=True)
        for r in done_runs:
            r.result.log.save(out / "logs" / f"{r.name}.npz")
    summaries = {r.name: r.summary if r.result else {"error": r.error} for r in runs}
    (out / "summary.json").write_text(json.dumps(json_safe(summaries), indent=1))
    wall = time.perf_counter() - t0
    report = out / "report.md"
    report.write_text(_report(runs, gait, slip, paths, steps, jobs, wall, out))
    say(f"[reproduce] wrote {report} ({wall:.0f} s)")
    return Study(report=report, runs=runs, wall_time=wall, figures=list(paths.values()))


def _figures(
    runs: list[Run], gait: SlipGait, slip: SlipResult, out: Path, steps: int
) -> dict[str, Path]:
    """Every figure of the study, keyed ``<kind>`` or ``<kind>_<solver>``."""
    main = {r.params.solver: r.result for r in runs if r.name == r.params.solver and r.result}
    paths = {
        "com_height": figures.com_height(list(main.values()), slip, out / "com_height.png"),
        "slip_grf": figures.slip_grf(gait, out, steps=min(steps, 6)),
    }
    for name in ("slip_com_path", "slip_poincare"):  # written along with slip_grf.png
        paths[name] = out / f"{name}.png"
    for solver, result in main.items():
        study = sorted(
            (r.result for r in runs if r.params.solver == solver and r.result),
            key=lambda r: r.params.k_E,
        )
        paths[f"configurations_{solver}"] = figures.configurations(
            result, out / f"configurations_{solver}.png"
        )
        paths[f"spring_forces_{solver}"] = figures.spring_forces(
            result, out / f"spring_forces_{solver}.png", slip
        )
        paths[f"energy_{solver}"] = figures.energy(study, out / f"energy_{solver}.png")
        paths[f"poincare_{solver}"] = figures.poincare(result, out / f"poincare_{solver}.png")
    return paths
