"""The paper's simulation study (Sec. V, Fig. 6-14) in one call, with a Markdown report.

`reproduce` runs

* the SLIP reference from its VLO fixed point (Table I);
* every solver at the default energy gain k_E (``WalkingParams().k_E``);
* the energy study of Fig. 11/12: ``fl`` and ``nullspace`` again at each gain of
  `energy_gains`. The defaults k_E = 0, 2 and 10 1/s (time constants 1/k_E of
  eq. (15): none, 0.5 s and 0.1 s, against a step time of about 0.45 s) show the
  uncontrolled energy loss, a recovery that spans about one step and one that is
  done within a quarter of a step; with the default 5 1/s (0.2 s) the figure has
  four lines;

then draws the figures (`wbc.apps.figures`) and writes ``report.md``: every figure,
what it shows, a comparison table of the SLIP and each solver, and per figure a
paragraph comparing our numbers with what the paper describes. Independent runs go
to a process pool. A run that falls or raises is reported with its outcome; it is
never left out.

The package is split by concern: `runs` (the plan, the pool, collecting results),
`metrics` (the numbers computed from a run), `report` (the Markdown of ``report.md``)
and `study` (`reproduce`: runs, figures, files); the names below are re-exported here.
"""

from wbc.apps.reproduce.metrics import (
    FORCE_TOL,
    LAST,
    energy_jumps,
    energy_rate,
    height_deviation,
    mean_gait,
    new_spring_potential,
    phase_deviation,
    phase_lag,
    violations,
)
from wbc.apps.reproduce.report import markdown
from wbc.apps.reproduce.runs import (
    DEFAULT_STEPS,
    ENERGY_GAINS,
    ENERGY_SOLVERS,
    EXTENSIONS,
    STUDY_STEPS,
    Run,
    collect,
    plan,
    run_all,
)
from wbc.apps.reproduce.study import Study, reproduce
from wbc.apps.reproduce.text import CONVERGED, PAPER

__all__ = [
    "CONVERGED",
    "DEFAULT_STEPS",
    "ENERGY_GAINS",
    "ENERGY_SOLVERS",
    "EXTENSIONS",
    "FORCE_TOL",
    "LAST",
    "PAPER",
    "STUDY_STEPS",
    "Run",
    "Study",
    "collect",
    "energy_jumps",
    "energy_rate",
    "height_deviation",
    "markdown",
    "mean_gait",
    "new_spring_potential",
    "phase_deviation",
    "phase_lag",
    "plan",
    "reproduce",
    "run_all",
    "violations",
]
