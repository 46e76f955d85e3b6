"""Robustness of the walking controllers: pushes, model errors, noise, delay, uneven ground.

Every run is one `walk` of the Table II plant from the SLIP fixed point, with one
disturbance:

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

The package is split by concern: `plan` (what runs: `StudyPlan`, `Case`, the runs and
push searches of a solver), `runs` (running them: `run_case`, `largest_passing`, the
pool, `study`, `soak`) and `report` (Markdown, figures, JSON); the names below are
re-exported here.
"""

from wbc.apps.robustness.plan import (
    ENTRY_KEYS,
    MISMATCH_FIELDS,
    PHASES,
    QUICK,
    SECTIONS,
    Case,
    PushSearch,
    StudyPlan,
    plan_changes,
    plan_from_options,
    planned_pushes,
    planned_runs,
    push_times,
    walked,
    whole_number,
)
from wbc.apps.robustness.report import (
    SECTION_TABLES,
    SectionTable,
    disturbances_figure,
    figures,
    markdown,
    push_figure,
    soak_markdown,
    soak_to_json,
    to_json,
    write,
    write_soak,
)
from wbc.apps.robustness.runs import (
    STEP_KEYS,
    Bracket,
    Study,
    drift,
    fill_shifts,
    largest_passing,
    model_gait,
    nominal_gait,
    push_threshold,
    run_case,
    soak,
    study,
    trunk_push,
)

__all__ = [
    "ENTRY_KEYS",
    "MISMATCH_FIELDS",
    "PHASES",
    "QUICK",
    "SECTIONS",
    "SECTION_TABLES",
    "STEP_KEYS",
    "Bracket",
    "Case",
    "PushSearch",
    "SectionTable",
    "Study",
    "StudyPlan",
    "disturbances_figure",
    "drift",
    "figures",
    "fill_shifts",
    "largest_passing",
    "markdown",
    "model_gait",
    "nominal_gait",
    "plan_changes",
    "plan_from_options",
    "planned_pushes",
    "planned_runs",
    "push_figure",
    "push_threshold",
    "push_times",
    "run_case",
    "soak",
    "soak_markdown",
    "soak_to_json",
    "study",
    "to_json",
    "trunk_push",
    "walked",
    "whole_number",
    "write",
    "write_soak",
]
