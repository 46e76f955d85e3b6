"""The runs of the paper reproduction: the plan (each solver, then the energy study),
running them on a process pool, and collecting each result or its error."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

from wbc import checks
from wbc.apps.walk import WalkResult, walk
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.tasks.walking import SOLVER_NAMES, SlipGait, WalkingParams

#: steps of each solver's main run by default: long enough for its VLO section to
#: converge (theta spread of the last 5 VLOs below 0.01 rad; nullspace needs ~60)
DEFAULT_STEPS = 70
#: steps of the energy study and of the extension runs: the impact staircase of k_E = 0
#: and the recovery of k_E = 2, 10 (time constants 0.5, 0.1 s) show within a few steps
STUDY_STEPS = 12
#: energy gains of the Fig. 11/12 study [1/s] (module docstring)
ENERGY_GAINS = (0.0, 2.0, 10.0)
#: the solvers of the paper's energy study (Fig. 11: fl, Fig. 12: nullspace)
ENERGY_SOLVERS = ("fl", "nullspace")
#: runs beyond the paper, beside its own: name -> (solver, settings changed)
EXTENSIONS = {"fl_ground": ("fl", {"landing": "ground"})}
#: relative cost per step, to start the slow runs first (measured, 2 cores)
_COST = {"wqp": 3.0, "hqp": 2.0, "nullspace": 1.5, "fl": 1.0}


@dataclass
class Run:
    """One closed-loop run of the study: its settings and, once done, its result.

    Attributes:
        name: file-name key (``fl``, ``fl_kE2``, ``fl_ground``, ...).
        params: the controller settings.
        steps: steps to walk.
        extension: a run beyond the paper's design (shown beside the paper's runs).
        result: the finished run (None if it raised).
        error: the exception text of a run that raised.
    """

    name: str
    params: WalkingParams
    steps: int = DEFAULT_STEPS
    extension: bool = False
    result: WalkResult | None = None
    error: str | None = None
    summary: dict = field(default_factory=dict)

    @property
    def outcome(self) -> str:
        if self.result is None:
            return f"error ({self.error})" if self.error else "not run"
        return outcome_text(self.result)


def plan(
    solvers: Sequence[str],
    energy_gains: Sequence[float],
    base: WalkingParams | None = None,
    steps: int = DEFAULT_STEPS,
    study_steps: int = STUDY_STEPS,
) -> list[Run]:
    """The runs of the study: each solver at base.k_E for `steps`, then the energy study
    and the extensions (`EXTENSIONS`, for the solvers asked for) for `study_steps`.

    Raises:
        UnknownNameError: an unknown solver; InvalidParameterError: a bad gain or no
            solver.
    """
    base = base or WalkingParams()
    if not solvers:
        raise InvalidParameterError("solvers must name at least one of " + ", ".join(SOLVER_NAMES))
    for s in solvers:
        if s not in SOLVER_NAMES:
            raise UnknownNameError("solver", s, SOLVER_NAMES)
    runs = [Run(s, base.with_solver(s), steps) for s in dict.fromkeys(solvers)]
    for s in (s for s in ENERGY_SOLVERS if s in solvers):
        for k in dict.fromkeys(checks.nonnegative("energy gain", k, "[1/s]") for k in energy_gains):
            if k != base.k_E:
                runs.append(Run(f"{s}_kE{k:g}", base.with_solver(s, k_E=k), study_steps))
    for name, (s, changes) in EXTENSIONS.items():
        if s in solvers:
            runs.append(Run(name, base.with_solver(s, **changes), study_steps, extension=True))
    return runs


def _walk(name: str, params: WalkingParams, steps: int, gait: SlipGait, lines: bool) -> WalkResult:
    """One run (in a worker process); its per-step lines go to stderr, tagged by name."""

    def say(line: str) -> None:
        if lines:
            print(f"[{name}] " + line.removeprefix(f"[{params.solver}] "), file=sys.stderr)

    return walk(params, steps, gait=gait, progress=say)


def outcome_text(result: WalkResult) -> str:
    """The run's outcome (``ok``, ``fall``, ...; ``running`` if it has none yet)."""
    return result.outcome.value if result.outcome is not None else "running"


def touchdowns_text(result: WalkResult) -> str:
    """``"1 touchdown"``, ``"3 touchdowns"``."""
    n = result.steps_completed
    return f"{n} touchdown" + "s" * (n != 1)


def collect(run: Run, result: Callable[[], WalkResult]) -> None:
    """Store a run's result, or its exception: one failing run must not end the study."""
    try:
        done = result()
        run.summary = done.summary()
        run.result = done
    except Exception as exc:  # reported in the table, never hidden
        run.error = f"{type(exc).__name__}: {exc}"


def run_all(
    runs: list[Run],
    gait: SlipGait,
    jobs: int,
    finished: Callable[[Run, int], None],
    step_lines: bool = True,
) -> None:
    """Walk every run for its steps on `jobs` worker processes (1 = in this process)
    and `collect` each; `finished(run, count)` is called as each one ends.

    The costly runs start first (`_COST` times steps); `step_lines` lets the runs print
    their per-step lines to stderr.
    """
    order = sorted(runs, key=lambda r: -_COST[r.params.solver] * r.steps)
    if jobs == 1:
        for done, run in enumerate(order, 1):
            collect(run, lambda run=run: _walk(run.name, run.params, run.steps, gait, step_lines))
            finished(run, done)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {
                pool.submit(_walk, r.name, r.params, r.steps, gait, step_lines): r for r in order
            }
            for done, fut in enumerate(as_completed(futures), 1):
                collect(futures[fut], fut.result)
                finished(futures[fut], done)
