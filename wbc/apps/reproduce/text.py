"""What every section of the reproduction report reads and writes alike: the report's
inputs (`Inputs`), number and figure formatting, and how a run that did not finish is
said."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from wbc.apps.reproduce.runs import (
    Run,
    outcome_text,
)
from wbc.sim.hybrid import Outcome
from wbc.sim.slip import SlipParams, SlipResult
from wbc.sim.slip_poincare import FixedPoint, GaitMetrics, gait_metrics
from wbc.tasks.walking import SlipGait, WalkingParams

PAPER = "Walking control of fully actuated robots based on the Bipedal SLIP model"
#: a VLO sequence with spreads below these has converged [m], [rad]
CONVERGED = (1e-3, 1e-2)


def fmt(x: float | None, spec: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–" if x is None or math.isnan(x) else ("inf" if x > 0 else "-inf")
    return format(x, spec)


def fp_text(fp, units: bool = True) -> str:
    """(z, theta) of a fixed point; round-off below 1e-9 prints as 0, not -0.0000."""
    z, theta = fp.z, round(fp.theta, 9) + 0.0  # + 0.0 turns -0.0 into 0.0
    return f"({z:.4f} m, {theta:.4f} rad)" if units else f"{z:.4f}, {theta:.4f}"


def img(paths: dict[str, Path], key: str, out: Path) -> str:
    p = paths.get(key)
    return f"![{key}]({p.relative_to(out).as_posix()})" if p is not None and p.exists() else ""


def fell(run: Run) -> str:
    """'' for a run that finished; else a sentence saying how far it got."""
    r = run.result
    if r is None:
        return f"`{run.name}` did not run to the end: {run.error}. "
    if r.outcome is Outcome.OK:
        return ""
    return (
        f"`{run.name}` stopped with outcome `{outcome_text(r)}` after {r.steps_completed}"
        f" touchdown(s) at t = {r.log.t[-1]:.2f} s, so it shows only that part. "
    )


@dataclass
class Inputs:
    """What the sections of the report read: the runs, the SLIP and the figures, and
    what is derived from them once (`main`: each solver's run at the default k_E, `ok`:
    those with a result, `solvers`: their names)."""

    runs: list[Run]
    gait: SlipGait
    slip: SlipResult
    paths: dict[str, Path]
    out: Path
    fp: FixedPoint = field(init=False)
    sp: SlipParams = field(init=False)
    slip_gm: GaitMetrics = field(init=False)
    fp_text: str = field(init=False)
    main: list[Run] = field(init=False)
    ok: list[Run] = field(init=False)
    extensions: list[Run] = field(init=False)
    solvers: list[str] = field(init=False)
    k_default: float = field(init=False)

    def __post_init__(self) -> None:
        self.fp, self.sp = self.gait.fixed_point, self.gait.params
        self.slip_gm = gait_metrics(self.sp, self.fp.u)
        self.fp_text = fp_text(self.fp)
        self.main = [r for r in self.runs if r.name == r.params.solver]
        self.ok = [r for r in self.main if r.result is not None]
        self.extensions = [r for r in self.runs if r.extension]
        self.solvers = [r.name for r in self.main]
        self.k_default = WalkingParams().k_E
