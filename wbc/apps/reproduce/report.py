"""The report of the paper reproduction (``report.md``): the header, the parameter
tables, the runs and the comparison with the SLIP, then the per-figure sections
(`wbc.apps.reproduce.sections`)."""

from __future__ import annotations

import math
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from wbc.apps.output import markdown_table
from wbc.apps.reproduce.metrics import (
    FORCE_TOL,
    LAST,
    energy_jumps,
    mean_gait,
    violations,
)
from wbc.apps.reproduce.runs import (
    STUDY_STEPS,
    Run,
    touchdowns_text,
)
from wbc.apps.reproduce.sections import (
    extension_section,
    fig6,
    fig7,
    fig8,
    fig9_10,
    fig11_12,
    fig13_14,
)
from wbc.apps.reproduce.text import PAPER, Inputs, fmt, fp_text
from wbc.apps.walk import WalkResult
from wbc.sim.biped_model import BipedParams
from wbc.sim.hybrid import EventKind
from wbc.sim.slip import SlipResult
from wbc.sim.slip_poincare import GaitMetrics
from wbc.tasks.walking import SlipGait


def _violation_text(r: WalkResult, kind: EventKind) -> str:
    duration, peak = violations(r, kind)
    return f"{1e3 * duration:.1f} ({peak:.0f})" if duration else "0"


def _comparison_table(main: list[Run], fp, slip_gm: GaitMetrics) -> str:
    """The SLIP and each solver's default run, one column each."""

    def col(run: Run) -> list[str]:
        r = run.result
        if r is None:
            return [run.outcome] + ["–"] * 18
        s, g, jumps = run.summary, mean_gait(r), energy_jumps(r)
        fix = s["fixed_point"] or {}
        nf = s["min_normal_force"]
        tail = r.steps[-LAST:]
        td_err = [x.touchdown_leg_angle - (math.pi - r.gait.params.alpha) for x in r.steps]
        return [
            f"{s['outcome']}, {touchdowns_text(r)}, {len(r.steps)} VLO steps",
            f"{fmt(fix.get('z'), '.4f')}, {fmt(fix.get('theta'), '.4f')}",
            f"{fmt(fix.get('z_spread'), '.1e')}, {fmt(fix.get('theta_spread'), '.1e')}",
            fmt(g["step_length"], ".4f"),
            fmt(g["step_time"], ".4f"),
            fmt(float(np.mean([x.double_support_time for x in tail])) if tail else None, ".4f"),
            fmt(g["speed"], ".4f"),
            fmt(float(np.max(np.abs(td_err))) if td_err else None, ".4f"),
            fmt(float(np.mean([x.impact_energy_loss for x in r.steps])) if r.steps else None),
            fmt(float(jumps.mean()) if len(jumps) else None, ".2f"),
            ", ".join(f"{x:.0f}" for x in s["peak_torque"]),
            f"{fmt(nf['stance'], '.0f')}, {fmt(nf['front'], '.0f')}",
            fmt(s["max_friction_ratio"], ".2f"),
            _violation_text(r, EventKind.UNILATERAL_VIOLATION),
            _violation_text(r, EventKind.FRICTION_VIOLATION),
            fmt(s["max_cop"], ".3f"),
            _solve_times(s),
            fmt(s["real_time_factor"], ".3f"),
            f"{r.wall_time:.0f}",
        ]

    rows = [
        "steps: outcome, touchdowns, VLO-to-VLO steps",
        f"VLO fixed point z [m], theta [rad] (mean of last {LAST})",
        "spread of the last VLOs z [m], theta [rad]",
        f"step length [m] (mean of last {LAST})",
        f"step time [s] (mean of last {LAST})",
        f"double-support time [s] (mean of last {LAST})",
        "speed [m/s] (step length / step time)",
        "touchdown leg angle: largest abs(angle - (pi - alpha)) [rad]",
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
        fp_text(fp, units=False),
        "0 (fixed point)",
        f"{slip_gm.step_length:.4f}",
        f"{slip_gm.step_time:.4f}",
        f"{slip_gm.double_support_time:.4f}",
        f"{slip_gm.mean_speed:.4f}",
        "0",
        "0",
        "0",
    ] + ["–"] * 9
    cols = [slip_col] + [col(r) for r in main]
    header = ["", "SLIP"] + [r.name for r in main]
    return markdown_table(header, [[rows[i]] + [c[i] for c in cols] for i in range(len(rows))])


def _solve_times(summary: dict) -> str:
    """Median / p90 of the control step [us], or a dash for a run without a tick."""
    t = summary.get("solve_time_us")
    return f"{t['median']:.0f} / {t['p90']:.0f}" if t else "–"


def markdown(
    runs: list[Run],
    gait: SlipGait,
    slip: SlipResult,
    paths: dict[str, Path],
    steps: int,
    jobs: int,
    wall: float,
    out: Path,
) -> str:
    """The text of ``report.md``: the header, the runs, the comparison with the SLIP and
    one section per figure of the paper.

    Args:
        runs: the study's runs (`wbc.apps.reproduce.runs.plan`), done or failed.
        gait: the SLIP template; slip: its reference run from the fixed point.
        paths: the figures by key (``com_height``, ``energy_fl``, ...), linked relative
            to `out`; a missing figure is left out.
        steps, jobs, wall: steps of each solver's main run, worker processes and the
            wall time [s].
    """
    c = Inputs(runs, gait, slip, paths, out)
    sections = (
        _header(c, steps, jobs, wall),
        _tables_section(c),
        _runs_section(c),
        _comparison_section(c),
        fig6(c),
        fig7(c),
        fig8(c),
        fig9_10(c),
        fig11_12(c),
        fig13_14(c),
        extension_section(c),
    )
    return "\n".join(x for s in sections for x in s if x) + "\n"


def _header(c: Inputs, steps: int, jobs: int, wall: float) -> list[str]:
    """The title and what was run, with the SLIP's parameters."""
    solvers, fp_text, k_default = c.solvers, c.fp_text, c.k_default
    s = []
    s.append(f'# Reproduction of "{PAPER}"\n')
    s.append(
        f"Generated by `wbc reproduce` ({steps} steps for each solver's main run, the"
        f" energy study and the extension {min(steps, STUDY_STEPS)}; {jobs} job(s), solvers"
        f" {', '.join(solvers)}) on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC;"
        f" the whole study took {wall:.0f} s of wall time. SLIP: Table I;"
        " robot: Table II; control period 0.1 ms as in the paper. Every run starts at the"
        f" SLIP's VLO fixed point (z, theta) = {fp_text} placed by"
        f" CLIK, with k_E = {k_default:g} 1/s unless stated. The swing foot follows the"
        " paper's design (sec. III-C): it reaches its place relative to the CoM (the"
        " angle of attack) before the touchdown and lands with the CoM's velocity"
        " (`landing=\"com\"`); the soft landing is an extension, shown at the end. `wqp`"
        " and `hqp` are beyond the paper; they get the same figures. Timings were measured"
        f" with the runs sharing the machine's cores ({jobs} worker(s)), so they are upper"
        " bounds.\n"
    )
    return s


def _tables_section(c: Inputs) -> list[str]:
    """Table I (the SLIP) and Table II (the robot) as used by every run."""
    sp, bp = c.sp, BipedParams()
    table_1 = markdown_table(
        ["m [kg]", "alpha [rad]", "l0 [m]", "k [N/m]", "E [J]", "g [m/s^2]"],
        [[f"{sp.m:g}", f"{sp.alpha:g}", f"{sp.l0:g}", f"{sp.k:g}", f"{sp.E:g}", f"{sp.g:g}"]],
    )
    rows = [
        [name, f"{getattr(bp, f'{key}_mass'):g}", f"{getattr(bp, f'{key}_length'):g}",
         f"{getattr(bp, f'{key}_inertia'):g}", f"{bp.com_ratio:g}"]
        for name, key in (("shank (x2)", "shank"), ("thigh (x2)", "thigh"), ("trunk", "trunk"))
    ]  # fmt: skip
    table_2 = markdown_table(
        ["segment", "mass [kg]", "length [m]", "inertia about its CoM [kg m^2]", "CoM at"],
        rows,
    )
    return [
        "## Parameters\n",
        "Table I, the bipedal SLIP:\n",
        table_1,
        f"\nTable II, the 5-link robot (total mass {bp.total_mass:g} kg = the SLIP's m; the"
        " CoM of each segment at the given fraction of its length from its proximal joint):\n",
        table_2,
    ]


def _runs_section(c: Inputs) -> list[str]:
    """One row per run: settings, outcome, simulated and wall time."""
    runs = c.runs
    s = []
    s.append("\n## Runs\n")
    s.append(
        markdown_table(
            ["run", "solver", "k_E [1/s]", "steps", "outcome", "touchdowns", "simulated [s]",
             "wall [s]"],
            [
                [
                    r.name + (" (extension)" if r.extension else ""),
                    r.params.solver,
                    f"{r.params.k_E:g}",
                    str(r.steps),
                    r.outcome,
                    str(r.result.steps_completed) if r.result else "–",
                    f"{r.result.sim_time:.2f}" if r.result else "–",
                    f"{r.result.wall_time:.0f}" if r.result else "–",
                ]
                for r in runs
            ],
        )
    )
    return s


def _comparison_section(c: Inputs) -> list[str]:
    """The SLIP and each solver's default run side by side (`_comparison_table`)."""
    main, ok, fp, slip_gm = c.main, c.ok, c.fp, c.slip_gm
    s = []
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
    return s
