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
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from wbc import checks
from wbc.apps import figures
from wbc.apps.output import json_safe
from wbc.apps.walk import WalkResult, walk
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.sim.gait import converged_fixed_point
from wbc.sim.hybrid import EventKind, Outcome
from wbc.sim.slip import SlipResult
from wbc.sim.slip_poincare import GaitMetrics, gait_metrics
from wbc.tasks.walking import SOLVER_NAMES, SlipGait, WalkingParams, slip_gait

PAPER = "Walking control of fully actuated robots based on the Bipedal SLIP model"
#: steps per run by default: with 20, fl, wqp and hqp converge on the VLO section within
#: the run (15 left them settling, nullspace not yet converging); 4.2 min on 2 idle
#: cores (2026-12-18), 10.5 min when the cores were shared with other jobs
DEFAULT_STEPS = 20
#: energy gains of the Fig. 11/12 study [1/s] (module docstring)
ENERGY_GAINS = (0.0, 2.0, 10.0)
#: the solvers of the paper's energy study (Fig. 11: fl, Fig. 12: nullspace)
ENERGY_SOLVERS = ("fl", "nullspace")
#: relative cost per step, to start the slow runs first (measured, 2 cores)
_COST = {"wqp": 3.0, "hqp": 2.0, "nullspace": 1.5, "fl": 1.0}
#: contact-force violations up to this are round-off, not physics [N]
FORCE_TOL = 1.0
#: steps averaged for the converged gait (fixed point, step length, speed)
LAST = 5
#: a VLO sequence with spreads below these has converged [m], [rad]
CONVERGED = (1e-3, 1e-2)


@dataclass
class Run:
    """One closed-loop run of the study: its settings and, once done, its result.

    Attributes:
        name: file-name key (``fl``, ``fl_kE2``, ...).
        params: the controller settings.
        result: the finished run (None if it raised).
        error: the exception text of a run that raised.
    """

    name: str
    params: WalkingParams
    result: WalkResult | None = None
    error: str | None = None
    summary: dict = field(default_factory=dict)

    @property
    def outcome(self) -> str:
        if self.result is None:
            return f"error ({self.error})" if self.error else "not run"
        return _outcome(self.result)


@dataclass
class Study:
    """What `reproduce` made: the report, the runs and the total wall time [s]."""

    report: Path
    runs: list[Run]
    wall_time: float
    figures: list[Path] = field(default_factory=list)


def plan(
    solvers: Sequence[str], energy_gains: Sequence[float], base: WalkingParams | None = None
) -> list[Run]:
    """The runs of the study: each solver at base.k_E, then the energy study.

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
    runs = [Run(s, base.with_solver(s)) for s in dict.fromkeys(solvers)]
    for s in (s for s in ENERGY_SOLVERS if s in solvers):
        for k in dict.fromkeys(checks.nonnegative("energy gain", k, "[1/s]") for k in energy_gains):
            if k != base.k_E:
                runs.append(Run(f"{s}_kE{k:g}", base.with_solver(s, k_E=k)))
    return runs


def _walk(name: str, params: WalkingParams, steps: int, gait: SlipGait, lines: bool) -> WalkResult:
    """One run (in a worker process); its per-step lines go to stderr, tagged by name."""

    def say(line: str) -> None:
        if lines:
            print(f"[{name}] " + line.removeprefix(f"[{params.solver}] "), file=sys.stderr)

    return walk(params, steps, gait=gait, progress=say)


def _outcome(result: WalkResult) -> str:
    return result.outcome.value if result.outcome is not None else "running"


def _touchdowns(result: WalkResult) -> str:
    n = result.steps_completed
    return f"{n} touchdown" + "s" * (n != 1)


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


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


def _collect(run: Run, result: Callable[[], WalkResult]) -> None:
    """Store a run's result, or its exception: one failing run must not end the study."""
    try:
        done = result()
        run.summary = done.summary()
        run.result = done
    except Exception as exc:  # reported in the table, never hidden
        run.error = f"{type(exc).__name__}: {exc}"


# ------------------------------------------------------------------------ figures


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


# ------------------------------------------------------------------------ numbers


def mean_gait(result: WalkResult, last: int = LAST) -> dict[str, float]:
    """Step length [m], step time [s] and speed [m/s] averaged over the last steps."""
    tail = result.steps[-last:]
    if not tail:
        return {"step_length": math.nan, "step_time": math.nan, "speed": math.nan}
    return {
        "step_length": float(np.mean([s.step_length for s in tail])),
        "step_time": float(np.mean([s.step_time for s in tail])),
        "speed": float(np.mean([s.step_length / s.step_time for s in tail])),
    }


def violations(
    result: WalkResult,
    kind: EventKind = EventKind.UNILATERAL_VIOLATION,
    tol: float = FORCE_TOL,
    held: bool = False,
) -> tuple[float, float]:
    """Duration [s] and peak [N] of the plant's violation episodes of one kind.

    Uses the plant's own episodes (`wbc.sim.hybrid.EventKind`): a pulling contact
    (UNILATERAL_VIOLATION, peak = the pull) or a force outside the friction cone
    (FRICTION_VIOLATION, peak = the excess). Episodes whose peak is at most `tol`
    [N] are round-off of the constrained solve and are left out. So are (unless
    `held`, which selects only them) the one-sample episodes of a touchdown's control
    period: its torque was computed for single support and is held (zero-order hold)
    after the impact, before the controller sees the new contact.
    """
    log = result.log
    dt = log.meta.get("config", {}).get("control_period") or float(np.median(np.diff(log.t)))
    touchdowns = [e.t for e in log.events_of(EventKind.TOUCHDOWN)]

    def in_touchdown_period(e) -> bool:
        return int(e.details["samples"]) == 1 and any(0.0 <= e.t - t < dt for t in touchdowns)

    episodes = [
        e for e in log.events_of(kind) if e.details["peak"] > tol and in_touchdown_period(e) == held
    ]
    peak = max((float(e.details["peak"]) for e in episodes), default=0.0)
    return dt * sum(int(e.details["samples"]) for e in episodes), peak


def _touchdown_rows(result: WalkResult) -> list[int]:
    t = result.controller_log["t"]
    rows = [int(np.searchsorted(t, e.t)) for e in result.log.events_of(EventKind.TOUCHDOWN)]
    return [j for j in rows if 2 <= j < len(t) - 1]


def energy_jumps(result: WalkResult) -> np.ndarray:
    """Change of the SLIP energy of the CoM state across each touchdown [J].

    The impulse changes the CoM velocity, so this differs from the robot's
    kinetic-energy loss of eq. (6) (`StepMetrics.impact_energy_loss`).
    """
    e = result.controller_log["slip_energy"]
    return np.array([e[j + 1] - e[j - 2] for j in _touchdown_rows(result)])


def energy_rate(result: WalkResult, guard: float = 2e-3) -> float:
    """Least-squares rate k of dE/dt = k (E_d - E) away from contact events [1/s].

    Eq. (15) makes it k_E when the CoM follows the template exactly; `guard` [s]
    around each touchdown and take-off is left out (the jumps of the impacts).
    """
    c, p = result.controller_log, result.params
    t, e = c["t"], c["slip_energy"]
    if len(t) < 3:
        return math.nan
    err = (p.E_d if p.E_d is not None else result.gait.params.E) - e
    rate = np.gradient(e, t)
    keep = np.ones(len(t), dtype=bool)
    for ev in result.log.events:
        if ev.kind in (EventKind.TOUCHDOWN, EventKind.TAKEOFF):
            keep &= np.abs(t - ev.t) > guard
    den = float(err[keep] @ err[keep])
    return float(rate[keep] @ err[keep]) / den if den > 0 else math.nan


def height_deviation(result: WalkResult, slip: SlipResult) -> tuple[float, float]:
    """RMS and max of |z - z_SLIP| at equal times over the run [m]."""
    t, z = result.log.t, result.log.com[:, 1]
    inside = t <= slip.t[-1]
    dz = z[inside] - np.interp(t[inside], slip.t, slip.x[:, 1])
    return float(np.sqrt(np.mean(dz**2))), float(np.max(np.abs(dz)))


# ------------------------------------------------------------------------ report


def _fmt(x: float | None, spec: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–" if x is None or math.isnan(x) else ("inf" if x > 0 else "-inf")
    return format(x, spec)


def _impact_note(ok: list[Run]) -> str:
    """How the robot's impact loss, eq. (6), compares with the SLIP-energy jump."""
    parts = []
    for r in ok:
        jumps = energy_jumps(r.result)
        if r.result.steps and len(jumps):
            loss = np.mean([x.impact_energy_loss for x in r.result.steps])
            parts.append(f"`{r.name}` {loss:.2f} J vs {-jumps.mean():.2f} J")
    if not parts:
        return ""
    return (
        "Per touchdown, the robot's kinetic-energy loss of eq. (6) vs the drop of the SLIP"
        f" energy of its CoM state: {'; '.join(parts)}. They differ because eq. (6) is the"
        " loss of the whole body's kinetic energy, while the SLIP energy sees only the"
        " CoM's velocity (which the impulse changes) and the new leg's virtual spring. The"
        f" swing foot is planned to land at {100 * WalkingParams().landing_speed:g} cm/s"
        " relative to the ground.\n\n"
    )


def _violation_text(r: WalkResult, kind: EventKind) -> str:
    duration, peak = violations(r, kind)
    return f"{1e3 * duration:.1f} ({peak:.0f})" if duration else "0"


def _fp_text(fp, units: bool = True) -> str:
    """(z, theta) of a fixed point; round-off below 1e-9 prints as 0, not -0.0000."""
    z, theta = fp.z, round(fp.theta, 9) + 0.0  # + 0.0 turns -0.0 into 0.0
    return f"({z:.4f} m, {theta:.4f} rad)" if units else f"{z:.4f}, {theta:.4f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def _img(paths: dict[str, Path], key: str, out: Path) -> str:
    p = paths.get(key)
    return f"![{key}]({p.relative_to(out).as_posix()})" if p is not None and p.exists() else ""


def _comparison_table(main: list[Run], fp, slip_gm: GaitMetrics) -> str:
    """The SLIP and each solver's default run, one column each."""

    def col(run: Run) -> list[str]:
        r = run.result
        if r is None:
            return [run.outcome] + ["–"] * 15
        s, g, jumps = run.summary, mean_gait(r), energy_jumps(r)
        fix = s["fixed_point"] or {}
        nf = s["min_normal_force"]
        return [
            f"{s['outcome']}, {_touchdowns(r)}, {len(r.steps)} VLO steps",
            f"{_fmt(fix.get('z'), '.4f')}, {_fmt(fix.get('theta'), '.4f')}",
            f"{_fmt(fix.get('z_spread'), '.1e')}, {_fmt(fix.get('theta_spread'), '.1e')}",
            _fmt(g["step_length"], ".4f"),
            _fmt(g["speed"], ".4f"),
            _fmt(float(np.mean([x.impact_energy_loss for x in r.steps])) if r.steps else None),
            _fmt(float(jumps.mean()) if len(jumps) else None, ".2f"),
            ", ".join(f"{x:.0f}" for x in s["peak_torque"]),
            f"{_fmt(nf['stance'], '.0f')}, {_fmt(nf['front'], '.0f')}",
            _fmt(s["max_friction_ratio"], ".2f"),
            _violation_text(r, EventKind.UNILATERAL_VIOLATION),
            _violation_text(r, EventKind.FRICTION_VIOLATION),
            _fmt(s["max_cop"], ".3f"),
            f"{s['solve_time_us']['median']:.0f} / {s['solve_time_us']['p90']:.0f}",
            _fmt(s["real_time_factor"], ".3f"),
            f"{r.wall_time:.0f}",
        ]

    rows = [
        "steps: outcome, touchdowns, VLO-to-VLO steps",
        f"VLO fixed point z [m], theta [rad] (mean of last {LAST})",
        "spread of the last VLOs z [m], theta [rad]",
        f"step length [m] (mean of last {LAST})",
        "speed [m/s] (step length / step time)",
        "robot energy lost per impact, eq. (6) [J]",
        "SLIP energy jump per touchdown [J]",
        "peak torque q1..q5 [N m]",
        "min normal force stance, front [N]",
        "max friction ratio abs(f_t)/f_n",
        f"contact pulls by > {FORCE_TOL:g} N: time [ms] (peak pull [N])",
        f"force outside the friction cone by > {FORCE_TOL:g} N: time [ms] (peak [N])",
        "CoP: max abs(tau_ankle)/f_n [m]",
        "solve time per control step, median / p90 [us]",
        "real-time factor",
        "wall time [s]",
    ]
    slip_col = [
        "periodic (template)",
        _fp_text(fp, units=False),
        "0 (fixed point)",
        f"{slip_gm.step_length:.4f}",
        f"{slip_gm.mean_speed:.4f}",
        "0",
        "0",
    ] + ["–"] * 9
    cols = [slip_col] + [col(r) for r in main]
    header = ["", "SLIP"] + [r.name for r in main]
    return _table(header, [[rows[i]] + [c[i] for c in cols] for i in range(len(rows))])


def _energy_table(runs: list[Run]) -> str:
    rows = []
    for run in runs:
        r = run.result
        if r is None:
            rows.append([run.name, _fmt(run.params.k_E, "g"), run.outcome] + ["–"] * 4)
            continue
        e_d = r.params.E_d if r.params.E_d is not None else r.gait.params.E
        last = r.steps[-1].slip_energy_vlo - e_d if r.steps else None
        jumps = energy_jumps(r)
        rows.append(
            [
                run.name,
                f"{r.params.k_E:g}",
                f"{_outcome(r)}, {_touchdowns(r)}",
                _fmt(float(jumps.mean()) if len(jumps) else None, ".2f"),
                _fmt(last, ".2f"),
                _fmt(energy_rate(r), ".2f"),
                _fmt(1.0 / r.params.k_E if r.params.k_E else None, ".3f"),
            ]
        )
    header = [
        "run",
        "k_E [1/s]",
        "outcome",
        "SLIP energy jump per touchdown [J]",
        "E - E_d at the last VLO [J]",
        "fitted rate k of dE/dt = k (E_d - E) [1/s]",
        "1/k_E [s]",
    ]
    return _table(header, rows)


def _verdict(value: float, ref: float, more: str, less: str, tol: float = 0.02) -> str:
    if not (math.isfinite(value) and math.isfinite(ref)) or ref == 0:
        return "not comparable"
    ratio = value / ref
    if abs(ratio - 1.0) <= tol:
        return f"about the same as the SLIP's ({ratio:.2f} x)"
    return f"{more if ratio > 1 else less} ({ratio:.2f} x the SLIP's)"


def _fell(run: Run) -> str:
    """'' for a run that finished; else a sentence saying how far it got."""
    r = run.result
    if r is None:
        return f"`{run.name}` did not run to the end: {run.error}. "
    if r.outcome is Outcome.OK:
        return ""
    return (
        f"`{run.name}` stopped with outcome `{_outcome(r)}` after {r.steps_completed}"
        f" touchdown(s) at t = {r.log.t[-1]:.2f} s, so it shows only that part. "
    )


def _report(
    runs: list[Run],
    gait: SlipGait,
    slip: SlipResult,
    paths: dict[str, Path],
    steps: int,
    jobs: int,
    wall: float,
    out: Path,
) -> str:
    fp, sp = gait.fixed_point, gait.params
    slip_gm = gait_metrics(sp, fp.u)
    fp_text = _fp_text(fp)
    main = [r for r in runs if r.name == r.params.solver]
    ok = [r for r in main if r.result is not None]
    k_default = WalkingParams().k_E
    solvers = [r.name for r in main]
    s = []
    s.append(f'# Reproduction of "{PAPER}"\n')
    s.append(
        f"Generated by `wbc reproduce` ({steps} steps per run, {jobs} job(s), solvers"
        f" {', '.join(solvers)}) on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC;"
        f" the whole study took {wall:.0f} s of wall time. SLIP: Table I (m = {sp.m:g} kg,"
        f" alpha = {sp.alpha:g} rad, l0 = {sp.l0:g} m, k = {sp.k:g} N/m, E = {sp.E:g} J);"
        " robot: Table II; control period 0.1 ms as in the paper. Every run starts at the"
        f" SLIP's VLO fixed point (z, theta) = {fp_text} placed by"
        f" CLIK, with k_E = {k_default:g} 1/s unless stated. `wqp` and `hqp` are beyond the"
        " paper; they get the same figures. Timings were measured with the runs sharing"
        f" the machine's cores ({jobs} worker(s)), so they are upper bounds.\n"
    )
    s.append("## Runs\n")
    s.append(
        _table(
            ["run", "solver", "k_E [1/s]", "outcome", "touchdowns", "simulated [s]", "wall [s]"],
            [
                [
                    r.name,
                    r.params.solver,
                    f"{r.params.k_E:g}",
                    r.outcome,
                    str(r.result.steps_completed) if r.result else "–",
                    f"{r.result.sim_time:.2f}" if r.result else "–",
                    f"{r.result.wall_time:.0f}" if r.result else "–",
                ]
                for r in runs
            ],
        )
    )
    s.append("\n## Comparison with the SLIP\n")
    s.append(_comparison_table(main, fp, slip_gm))
    s.append(
        "\nFixed point, step length and speed are means over the last"
        f" {LAST} VLO-to-VLO steps. The robot's feet are points: the CoP row is the offset"
        " the ankle torque would need from a real foot. A negative normal force means"
        " the plant let the contact pull (it does not end the run)."
    )
    held = {r.name: violations(r.result, held=True)[1] for r in ok}
    if any(held.values()):
        s.append(
            "The violation rows leave out the control period of each touchdown, over which"
            " the torque computed for single support is held (zero-order hold) after the"
            " impact, before the controller sees the new contact; the plant measured pulls"
            " of up to "
            + ", ".join(f"{p:.0f} N ({n})" for n, p in held.items() if p)
            + " in those 0.1 ms samples."
        )

    # --- Fig. 6
    s.append("\n## Fig. 6: configurations\n")
    s.append(
        "Stick figures of the robot every 50 ms over its first 4 steps, overlapped, with"
        " the CoM path (red) and the swing-foot path in single support (blue).\n"
    )
    s += [_img(paths, f"configurations_{n}", out) for n in solvers]
    lines = []
    for r in main:
        if r.result is None:
            lines.append(f"- {_fell(r)}")
            continue
        g = mean_gait(r.result)
        lines.append(
            f"- `{r.name}`: {_touchdowns(r.result)}, outcome"
            f" `{_outcome(r.result)}`; step length {_fmt(g['step_length'], '.3f')} m"
            f" (SLIP {slip_gm.step_length:.3f} m), swing foot at most"
            f" {1e3 * r.result.max_foot_penetration():.1f} mm under the ground."
        )
    s.append(
        "\n**Ours vs the paper.** The paper's Fig. 6 is qualitative (a regular gait with a"
        " smooth CoM wave and foot arcs).\n\n" + "\n".join(lines)
    )

    # --- Fig. 7
    s.append("\n## Fig. 7: vertical CoM motion\n")
    s.append(
        "CoM height of the SLIP (black) and of each solver's run over the first 2.5 s;"
        " below, each run's difference from the SLIP at the same time over the whole run.\n"
    )
    s.append(_img(paths, "com_height", out))
    dev = {r.name: height_deviation(r.result, slip) for r in ok}
    lines, shape, drift = [], {}, {}
    for r in main:
        if r.result is None or not r.result.steps:
            extra = f" RMS deviation {1e3 * dev[r.name][0]:.1f} mm." if r.name in dev else ""
            lines.append(f"- `{r.name}`: no complete step.{extra} {_fell(r)}")
            continue
        res, fix = r.result, converged_fixed_point(r.result.steps)
        tail = res.steps[-LAST:]
        z_lo, z_hi = np.mean([x.z_min for x in tail]), np.mean([x.z_max for x in tail])
        shape[r.name] = max(abs(z_lo - slip_gm.z_min), abs(z_hi - slip_gm.z_max))
        lag = res.steps[-1].t_end - len(res.steps) * slip_gm.step_time
        drift[r.name] = lag
        lines.append(
            f"- `{r.name}`: RMS deviation {1e3 * dev[r.name][0]:.1f} mm (max"
            f" {1e3 * dev[r.name][1]:.1f} mm) over {res.sim_time:.2f} s; VLO height"
            f" {1e3 * (fix['z'] - fp.z):+.1f} mm from the SLIP's; height range per step"
            f" [{z_lo:.4f}, {z_hi:.4f}] m vs the SLIP's [{slip_gm.z_min:.4f},"
            f" {slip_gm.z_max:.4f}] m; after {len(res.steps)} steps it lags the SLIP by"
            f" {1e3 * lag:.1f} ms ({lag / slip_gm.step_time:.1%} of a step). {_fell(r)}"
        )
    notes = []
    if shape and all(shape[n] < 0.25 * dev[n][1] for n in shape):
        notes.append(
            "For these runs the deviation at equal times comes mostly from that lag (a"
            f" phase drift): the height range per step differs by at most"
            f" {1e3 * max(shape.values()):.1f} mm from the SLIP's."
        )
    if "fl" in dev and "nullspace" in dev:
        ns = next(r for r in main if r.name == "nullspace").result
        fl = next(r for r in main if r.name == "fl").result
        if ns.outcome is not Outcome.OK:
            notes.append(
                "The paper's simpler law still walks quasi-periodically; our `nullspace`"
                " run does not (see above), so that part is not reproduced."
            )
        elif fl.outcome is Outcome.OK:
            ratio = dev["nullspace"][0] / max(dev["fl"][0], 1e-12)
            notes.append(
                f"`nullspace` deviates {ratio:.2f} x as much as `fl` (RMS): "
                + ("more, as in the paper." if ratio > 1.02 else "not more, unlike the paper.")
            )
    s.append(
        "\n**Ours vs the paper.** The paper: even `fl` deviates from the SLIP because of"
        " the energy lost at each impact; the simpler law deviates more but still walks"
        " quasi-periodically. Ours:\n\n" + "\n".join(lines) + "\n\n" + " ".join(notes)
    )

    # --- Fig. 8
    single = (slip.grf_z > 0).sum(axis=1) == 1
    s.append("\n## Fig. 8: vertical GRF of the SLIP\n")
    s.append(
        "Vertical ground reaction force of each SLIP leg and their sum over 6 steps from"
        " the fixed point (`wbc slip --plot`); with it, the SLIP's CoM path and its own"
        " Poincare iterates after a perturbation of theta by 0.05 rad.\n"
    )
    s += [_img(paths, k, out) for k in ("slip_grf", "slip_com_path", "slip_poincare")]
    s.append(
        "\n**Ours vs the paper.** The paper shows the curve without numbers. Ours: peak"
        f" force per leg {slip_gm.peak_grf_leg:.0f} N, peak total in double support"
        f" {slip_gm.peak_grf_total:.0f} N ({slip_gm.peak_grf_total / (sp.m * sp.g):.2f} m g),"
        f" single-support minimum {slip.grf_total[single].min():.0f} N; step"
        f" length {slip_gm.step_length:.3f} m, mean speed {slip_gm.mean_speed:.3f} m/s,"
        f" double support {slip_gm.double_support_time:.3f} s of {slip_gm.step_time:.3f} s."
        f" The fixed point is stable: Floquet multipliers of modulus"
        f" {max(abs(fp.eigenvalues)):.3f}."
    )

    # --- Fig. 9/10
    s.append("\n## Fig. 9/10: virtual spring forces\n")
    s.append(
        "Vertical force of the template's springs evaluated on the robot's CoM state, per"
        " physical leg and total, with the SLIP's total GRF (thick grey) at the same times."
        " Fig. 9 is `fl`, Fig. 10 `nullspace`; `wqp` and `hqp` follow.\n"
    )
    s += [_img(paths, f"spring_forces_{n}", out) for n in solvers]
    lines = []
    for r in main:
        if r.result is None:
            lines.append(f"- {_fell(r)}")
            continue
        c = r.result.controller_log
        total = c["leg_force"].sum(axis=1)
        ref = np.interp(c["t"], slip.t, slip.grf_total)
        rows = _touchdown_rows(r.result)
        engage = [c["leg_force"][j + 1].min() for j in rows]  # the new leg's first force
        span = float(np.ptp(total)) if len(total) else math.nan
        lines.append(
            f"- `{r.name}`: total between {total.min():.0f} and {total.max():.0f} N vs the"
            f" SLIP's {ref.min():.0f} to {ref.max():.0f} N: variation"
            f" {_verdict(span, float(np.ptp(ref)), 'larger', 'smaller')}; the new leg's"
            f" spring engages at {_fmt(float(np.mean(engage)) if engage else None, '.0f')} N"
            f" on average (the SLIP's at 0 N). {_fell(r)}"
        )
    s.append(
        "\n**Ours vs the paper.** The paper: the force varies more for the multibody"
        " model than for the SLIP. Ours:\n\n" + "\n".join(lines)
    )

    # --- Fig. 11/12
    s.append("\n## Fig. 11/12: energy control\n")
    s.append(
        "SLIP energy (kinetic + gravity + springs) of the robot's CoM state over time for"
        f" several gains k_E (0 = no energy law; the default is {k_default:g} 1/s);"
        " below, the robot's own kinetic + potential energy, which is not regulated."
        " Fig. 11 is `fl`, Fig. 12 `nullspace` (the energy study); `wqp` and `hqp` show"
        " their default run only.\n"
    )
    s += [_img(paths, f"energy_{n}", out) for n in solvers]
    study = [r for r in runs if r.params.solver in ENERGY_SOLVERS]
    lines = []
    for r in study:
        if r.result is None or not r.result.steps:
            lines.append(f"- {_fell(r) or f'`{r.name}`: no complete step.'}")
            continue
        res, k = r.result, r.params.k_E
        e_d = res.params.E_d if res.params.E_d is not None else sp.E
        jumps = energy_jumps(res)
        last = res.steps[-1].slip_energy_vlo - e_d
        rate = energy_rate(res)
        text = (
            f"- `{r.name}` (k_E = {k:g} 1/s): the SLIP energy jumps by"
            f" {_fmt(float(jumps.mean()) if len(jumps) else None, '.2f')} J per touchdown;"
            f" E - E_d = {last:+.2f} J at the last VLO; fitted rate {rate:.2f} 1/s"
        )
        if k:
            text += f" (time constant {1 / rate:.3f} s vs 1/k_E = {1 / k:.3f} s)."
        else:
            text += " (no law: the energy only drifts)."
        lines.append(text + (" " + _fell(r) if _fell(r) else ""))
    s.append(
        "\n**Ours vs the paper.** The paper: without the law (k_E = 0) the robot loses"
        " energy at every impact; with k_E > 0 the loss is recovered with the time"
        " constant of eq. (15); the simpler law varies more but also compensates. Ours:"
        "\n\n" + "\n".join(lines) + "\n\n" + _impact_note(ok) + _energy_table(study)
    )

    # --- Fig. 13/14
    s.append("\n## Fig. 13/14: Poincare section\n")
    s.append(
        "The VLO iterates (z, theta) of each solver's run in order (colour = VLO number,"
        " 0 = the start at the SLIP fixed point), the mean of the last ones (black cross)"
        " and the SLIP fixed point (red circle). Fig. 13 is `fl`, Fig. 14 `nullspace`.\n"
    )
    s += [_img(paths, f"poincare_{n}", out) for n in solvers]
    lines = []
    for r in main:
        fix = converged_fixed_point(r.result.steps) if r.result else None
        if fix is None:
            lines.append(f"- `{r.name}`: no VLO-to-VLO step. {_fell(r)}")
            continue
        done = fix["z_spread"] < CONVERGED[0] and fix["theta_spread"] < CONVERGED[1]
        first = converged_fixed_point(r.result.steps[:LAST], LAST)
        if done:
            verdict = "converged"
        elif len(r.result.steps) < 2 * LAST:
            verdict = f"too few steps to tell (fewer than {2 * LAST})"
        elif fix["theta_spread"] < 0.5 * first["theta_spread"]:
            verdict = "converging, not yet settled"
        else:
            verdict = "not converging within the run"
        lines.append(
            f"- `{r.name}`: the last {fix['steps_used']} VLOs average (z, theta) ="
            f" ({fix['z']:.4f} m, {fix['theta']:.4f} rad) vs the SLIP's {fp_text}:"
            f" dz = {1e3 * (fix['z'] - fp.z):+.1f} mm, dtheta ="
            f" {fix['theta'] - fp.theta:+.4f} rad; spread {1e3 * fix['z_spread']:.2f} mm,"
            f" {fix['theta_spread']:.4f} rad (the first {LAST}: {first['theta_spread']:.4f}"
            f" rad): {verdict}. {_fell(r)}"
        )
    s.append(
        "\n**Ours vs the paper.** The paper: both controllers converge to a fixed point"
        f" that differs from the SLIP's. Ours (spread = max - min over {LAST} VLOs;"
        f" converged = spreads below {1e3 * CONVERGED[0]:g} mm and {CONVERGED[1]:g} rad;"
        " converging = the theta spread at least halved since the first ones):\n\n"
        + "\n".join(lines)
    )
    return "\n".join(x for x in s if x) + "\n"
