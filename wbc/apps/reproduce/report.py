"""The report of the paper reproduction (``report.md``): the runs, the comparison with
the SLIP, and per figure what it shows and how our numbers compare with the paper's."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from wbc.apps.output import markdown_table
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
    touchdown_rows,
    violations,
)
from wbc.apps.reproduce.runs import (
    ENERGY_SOLVERS,
    STUDY_STEPS,
    Run,
    outcome_text,
    touchdowns_text,
)
from wbc.apps.walk import WalkResult
from wbc.sim.biped_model import BipedParams
from wbc.sim.gait import converged_fixed_point
from wbc.sim.hybrid import EventKind, Outcome
from wbc.sim.slip import SlipParams, SlipResult
from wbc.sim.slip_poincare import FixedPoint, GaitMetrics, gait_metrics
from wbc.tasks.walking import SlipGait, WalkingParams

PAPER = "Walking control of fully actuated robots based on the Bipedal SLIP model"
#: a VLO sequence with spreads below these has converged [m], [rad]
CONVERGED = (1e-3, 1e-2)


def _fmt(x: float | None, spec: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–" if x is None or math.isnan(x) else ("inf" if x > 0 else "-inf")
    return format(x, spec)


def _impact_note(ok: list[Run]) -> str:
    """How the robot's impact loss, eq. (6), compares with the SLIP-energy jump, and
    what makes the jump positive when it is."""
    parts = []
    for r in ok:
        jumps, spring = energy_jumps(r.result), new_spring_potential(r.result)
        if r.result.steps and len(jumps):
            loss = np.mean([x.impact_energy_loss for x in r.result.steps])
            parts.append(
                f"`{r.name}` {loss:.2f} J vs {-jumps.mean():.2f} J (new spring's potential"
                f" {_fmt(float(spring.mean()) if len(spring) else None, '.2f')} J)"
            )
    if not parts:
        return ""
    return (
        "Per touchdown, the robot's kinetic-energy loss of eq. (6) vs the drop of the SLIP"
        f" energy of its CoM state: {'; '.join(parts)}. They differ because eq. (6) is the"
        " loss of the whole body's kinetic energy, while the SLIP energy sees only the"
        " CoM's velocity (which the impulse changes) and the new leg's virtual spring: a"
        " foot that lands closer to the CoM than l0 starts that spring compressed, and its"
        " potential 0.5 k (l0 - l)^2 is added to the SLIP energy at the touchdown (the"
        " SLIP's own leg lands at l0 and adds nothing). That is what makes a jump"
        " positive. The swing foot follows the paper's design: it reaches its touchdown"
        " offset (l0 at the angle of attack) relative to the CoM and lands with the CoM's"
        " velocity.\n\n"
    )


def _violation_text(r: WalkResult, kind: EventKind) -> str:
    duration, peak = violations(r, kind)
    return f"{1e3 * duration:.1f} ({peak:.0f})" if duration else "0"


def _fp_text(fp, units: bool = True) -> str:
    """(z, theta) of a fixed point; round-off below 1e-9 prints as 0, not -0.0000."""
    z, theta = fp.z, round(fp.theta, 9) + 0.0  # + 0.0 turns -0.0 into 0.0
    return f"({z:.4f} m, {theta:.4f} rad)" if units else f"{z:.4f}, {theta:.4f}"


def _img(paths: dict[str, Path], key: str, out: Path) -> str:
    p = paths.get(key)
    return f"![{key}]({p.relative_to(out).as_posix()})" if p is not None and p.exists() else ""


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
            f"{_fmt(fix.get('z'), '.4f')}, {_fmt(fix.get('theta'), '.4f')}",
            f"{_fmt(fix.get('z_spread'), '.1e')}, {_fmt(fix.get('theta_spread'), '.1e')}",
            _fmt(g["step_length"], ".4f"),
            _fmt(g["step_time"], ".4f"),
            _fmt(float(np.mean([x.double_support_time for x in tail])) if tail else None, ".4f"),
            _fmt(g["speed"], ".4f"),
            _fmt(float(np.max(np.abs(td_err))) if td_err else None, ".4f"),
            _fmt(float(np.mean([x.impact_energy_loss for x in r.steps])) if r.steps else None),
            _fmt(float(jumps.mean()) if len(jumps) else None, ".2f"),
            ", ".join(f"{x:.0f}" for x in s["peak_torque"]),
            f"{_fmt(nf['stance'], '.0f')}, {_fmt(nf['front'], '.0f')}",
            _fmt(s["max_friction_ratio"], ".2f"),
            _violation_text(r, EventKind.UNILATERAL_VIOLATION),
            _violation_text(r, EventKind.FRICTION_VIOLATION),
            _fmt(s["max_cop"], ".3f"),
            _solve_times(s),
            _fmt(s["real_time_factor"], ".3f"),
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
        _fp_text(fp, units=False),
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


def _jump_parts(jumps: np.ndarray, spring: np.ndarray) -> str:
    """What a positive SLIP-energy jump is made of: the new spring's potential, with the
    rest (the CoM's kinetic change across the impact) at most ... at any touchdown."""
    if not len(jumps) or len(jumps) != len(spring) or jumps.max() <= 0.0:
        return ""
    rest = jumps - spring
    return (
        f" (up to {jumps.max():+.2f} J: the new spring's potential, up to {spring.max():.2f}"
        f" J where the foot landed short of l0; the rest, the CoM's kinetic change, is at"
        f" most {rest.max():+.2f} J at any touchdown)"
    )


def _solve_times(summary: dict) -> str:
    """Median / p90 of the control step [us], or a dash for a run without a tick."""
    t = summary.get("solve_time_us")
    return f"{t['median']:.0f} / {t['p90']:.0f}" if t else "–"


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
                f"{outcome_text(r)}, {touchdowns_text(r)}",
                _fmt(float(jumps.mean()) if len(jumps) else None, ".2f"),
                _fmt(last, ".2f"),
                _fmt(energy_rate(r), ".2f") if r.params.k_E else "– (no law)",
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
    return markdown_table(header, rows)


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
        f"`{run.name}` stopped with outcome `{outcome_text(r)}` after {r.steps_completed}"
        f" touchdown(s) at t = {r.log.t[-1]:.2f} s, so it shows only that part. "
    )


@dataclass
class _Inputs:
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
        self.fp_text = _fp_text(self.fp)
        self.main = [r for r in self.runs if r.name == r.params.solver]
        self.ok = [r for r in self.main if r.result is not None]
        self.extensions = [r for r in self.runs if r.extension]
        self.solvers = [r.name for r in self.main]
        self.k_default = WalkingParams().k_E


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
    c = _Inputs(runs, gait, slip, paths, out)
    sections = (
        _header(c, steps, jobs, wall),
        _tables_section(c),
        _runs_section(c),
        _comparison_section(c),
        _fig6(c),
        _fig7(c),
        _fig8(c),
        _fig9_10(c),
        _fig11_12(c),
        _fig13_14(c),
        _extension_section(c),
    )
    return "\n".join(x for s in sections for x in s if x) + "\n"


def _header(c: _Inputs, steps: int, jobs: int, wall: float) -> list[str]:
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


def _tables_section(c: _Inputs) -> list[str]:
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


def _runs_section(c: _Inputs) -> list[str]:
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


def _comparison_section(c: _Inputs) -> list[str]:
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


def _fig6(c: _Inputs) -> list[str]:
    """Fig. 6: configurations; per run its step length and swing-foot penetration."""
    main, paths, out, solvers, slip_gm = c.main, c.paths, c.out, c.solvers, c.slip_gm
    s = []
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
            f"- `{r.name}`: {touchdowns_text(r.result)}, outcome"
            f" `{outcome_text(r.result)}`; step length {_fmt(g['step_length'], '.3f')} m"
            f" (SLIP {slip_gm.step_length:.3f} m), swing foot at most"
            f" {1e3 * r.result.max_foot_penetration():.1f} mm under the ground."
        )
    s.append(
        "\n**Ours vs the paper.** The paper's Fig. 6 is qualitative (a regular gait with a"
        " smooth CoM wave and foot arcs).\n\n" + "\n".join(lines)
    )
    return s


def _fig7(c: _Inputs) -> list[str]:
    """Fig. 7: vertical CoM motion; per run its deviation from the SLIP at equal phase,
    and the phase lag as a number of its own."""
    main, paths, out, slip, slip_gm, fp = c.main, c.paths, c.out, c.slip, c.slip_gm, c.fp
    s = []
    s.append("\n## Fig. 7: vertical CoM motion\n")
    s.append(
        "CoM height of the SLIP (black) and of each solver's run over the first 2.5 s;"
        f" below, each run's difference from the SLIP at equal phase (time from VLO"
        f" divided by the step time), averaged over its last {LAST} steps. At equal times"
        " the difference would mostly measure the phase lag of the robot's longer steps,"
        " so the lag is given as its own number.\n"
    )
    s.append(_img(paths, "com_height", out))
    lines, devs = [], {}
    for r in main:
        if r.result is None or not r.result.steps:
            lines.append(f"- `{r.name}`: no complete step. {_fell(r)}")
            continue
        res, fix = r.result, converged_fixed_point(r.result.steps)
        dev, (rms_t, _) = phase_deviation(res, slip, slip_gm), height_deviation(res, slip)
        devs[r.name] = dev["z_rms"]
        tail = res.steps[-LAST:]
        z_lo, z_hi = np.mean([x.z_min for x in tail]), np.mean([x.z_max for x in tail])
        lag, step_time = phase_lag(res, slip_gm), mean_gait(res)["step_time"]
        lines.append(
            f"- `{r.name}`: at equal phase RMS {1e3 * dev['z_rms']:.1f} mm, max"
            f" {1e3 * dev['z_max']:.1f} mm (at equal times, over the whole run:"
            f" {1e3 * rms_t:.1f} mm RMS); VLO height {1e3 * (fix['z'] - fp.z):+.1f} mm from"
            f" the SLIP's; height range per step [{z_lo:.4f}, {z_hi:.4f}] m vs the SLIP's"
            f" [{slip_gm.z_min:.4f}, {slip_gm.z_max:.4f}] m. Phase lag: step time"
            f" {step_time:.4f} s vs the SLIP's {slip_gm.step_time:.4f} s, so after"
            f" {len(res.steps)} steps the robot is {1e3 * lag:.0f} ms"
            f" ({lag / slip_gm.step_time:.2f} steps) behind the SLIP. {_fell(r)}"
        )
    notes = []
    if "fl" in devs and "nullspace" in devs:
        ratio = devs["nullspace"] / max(devs["fl"], 1e-12)
        notes.append(
            f"`nullspace` deviates {ratio:.2f} x as much as `fl` at equal phase (RMS): "
            + ("more, as in the paper." if ratio > 1.02 else "not more, unlike the paper.")
        )
    s.append(
        "\n**Ours vs the paper.** The paper: even `fl` deviates from the SLIP because of"
        " the energy lost at each impact; the simpler law deviates more but still walks"
        " quasi-periodically. Ours:\n\n" + "\n".join(lines) + "\n\n" + " ".join(notes)
    )
    return s


def _fig8(c: _Inputs) -> list[str]:
    """Fig. 8: the SLIP's vertical GRF, CoM path and Poincare iterates, with its numbers."""
    paths, out, slip, slip_gm, sp, fp = c.paths, c.out, c.slip, c.slip_gm, c.sp, c.fp
    s = []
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
    return s


def _fig9_10(c: _Inputs) -> list[str]:
    """Fig. 9/10: virtual spring forces; per run their range against the SLIP's."""
    main, paths, out, solvers, slip = c.main, c.paths, c.out, c.solvers, c.slip
    inputs = c
    s = []
    s.append("\n## Fig. 9/10: virtual spring forces\n")
    s.append(
        "Vertical force of the template's springs evaluated on the robot's CoM state, per"
        " physical leg and total, with the SLIP's total GRF (thick grey) at the same times;"
        f" below, the total over each of the last {LAST} steps at equal phase against the"
        " SLIP's over one step."
        " Fig. 9 is `fl`, Fig. 10 `nullspace`; `wqp` and `hqp` follow.\n"
    )
    s += [_img(paths, f"spring_forces_{n}", out) for n in solvers]
    lines = []
    for r in main:
        if r.result is None:
            lines.append(f"- {_fell(r)}")
            continue
        log = r.result.controller_log
        total = log["leg_force"].sum(axis=1)
        ref = np.interp(log["t"], slip.t, slip.grf_total)
        rows = touchdown_rows(r.result)
        engage = [log["leg_force"][j + 1].min() for j in rows]  # the new leg's first force
        span = float(np.ptp(total)) if len(total) else math.nan
        dev = phase_deviation(r.result, slip, inputs.slip_gm)
        lines.append(
            f"- `{r.name}`: total between {total.min():.0f} and {total.max():.0f} N vs the"
            f" SLIP's {ref.min():.0f} to {ref.max():.0f} N: variation"
            f" {_verdict(span, float(np.ptp(ref)), 'larger', 'smaller')}; at equal phase"
            f" over the last {LAST} steps it differs from the SLIP's GRF by"
            f" {_fmt(dev['force_rms'], '.0f')} N RMS (max {_fmt(dev['force_max'], '.0f')} N);"
            f" the new leg's spring engages at"
            f" {_fmt(float(np.mean(engage)) if engage else None, '.0f')} N on average (the"
            f" SLIP's at 0 N). {_fell(r)}"
        )
    s.append(
        "\n**Ours vs the paper.** The paper: the force varies more for the multibody"
        " model than for the SLIP. Ours:\n\n" + "\n".join(lines)
    )
    return s


def _fig11_12(c: _Inputs) -> list[str]:
    """Fig. 11/12: energy control; per run of the energy study its jumps and fitted rate."""
    runs, ok, paths, out, solvers = c.runs, c.ok, c.paths, c.out, c.solvers
    sp, k_default = c.sp, c.k_default
    s = []
    s.append("\n## Fig. 11/12: energy control\n")
    s.append(
        "SLIP energy (kinetic + gravity + springs) of the robot's CoM state over time for"
        f" several gains k_E (0 = no energy law; the default is {k_default:g} 1/s);"
        " below, the robot's own kinetic + potential energy, which is not regulated."
        " Fig. 11 is `fl`, Fig. 12 `nullspace` (the energy study); `wqp` and `hqp` show"
        " their default run only.\n"
    )
    s += [_img(paths, f"energy_{n}", out) for n in solvers]
    study = [r for r in runs if r.params.solver in ENERGY_SOLVERS and not r.extension]
    lines = []
    for r in study:
        if r.result is None or not r.result.steps:
            lines.append(f"- {_fell(r) or f'`{r.name}`: no complete step.'}")
            continue
        res, k = r.result, r.params.k_E
        e_d = res.params.E_d if res.params.E_d is not None else sp.E
        jumps = energy_jumps(res)
        last = res.steps[-1].slip_energy_vlo - e_d
        losses = [x.impact_energy_loss for x in res.steps[:LAST]]
        spring = new_spring_potential(res)
        text = (
            f"- `{r.name}` (k_E = {k:g} 1/s): the SLIP energy jumps by"
            f" {_fmt(float(jumps.mean()) if len(jumps) else None, '.2f')} J per touchdown"
            f"{_jump_parts(jumps, spring)}, the robot loses {np.mean(losses):.2f} J per impact"
            f" over its first {len(losses)} steps; E - E_d = {last:+.2f} J at the last VLO"
        )
        if k:
            rate = energy_rate(res)
            text += (
                f"; fitted rate {rate:.2f} 1/s (time constant {1 / rate:.3f} s vs 1/k_E ="
                f" {1 / k:.3f} s)."
            )
        else:
            drop = res.steps[-1].slip_energy_vlo - res.steps[0].slip_energy_vlo
            text += (
                f"; no law: a staircase down, {drop:+.1f} J from the first to the last VLO,"
                f" and the run {'walks on' if res.outcome is Outcome.OK else 'falls'}."
            )
        lines.append(text + (" " + _fell(r) if _fell(r) else ""))
    s.append(
        "\n**Ours vs the paper.** The paper: without the law (k_E = 0) the robot loses"
        " energy at every impact; with k_E > 0 the loss is recovered with the time"
        " constant of eq. (15); the simpler law varies more but also compensates. Ours:"
        "\n\n" + "\n".join(lines) + "\n\n" + _impact_note(ok) + _energy_table(study)
    )
    return s


def _fig13_14(c: _Inputs) -> list[str]:
    """Fig. 13/14: Poincare section; per run its converged VLO point and a verdict."""
    main, paths, out, solvers, fp, fp_text = c.main, c.paths, c.out, c.solvers, c.fp, c.fp_text
    s = []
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
    return s


def _extension_section(c: _Inputs) -> list[str]:
    """Beyond the paper: the soft landing (`landing="ground"`) beside the paper's design."""
    if not c.extensions:
        return []
    base = {r.params.solver: r for r in c.main}
    rows = []
    for ext in c.extensions:
        for run in (base.get(ext.params.solver), ext):
            if run is None:
                continue
            r = run.result
            if r is None or not r.steps:
                rows.append([run.name, run.params.landing, run.outcome] + ["–"] * 4)
                continue
            steps = r.steps[: ext.steps]  # the same number of steps for both
            td = [x.touchdown_leg_angle - (math.pi - r.gait.params.alpha) for x in steps]
            spring = new_spring_potential(r)[: len(steps)]
            rows.append(
                [
                    run.name,
                    run.params.landing,
                    f"{outcome_text(r)}, {touchdowns_text(r)}",
                    f"{np.mean([x.impact_energy_loss for x in steps]):.2f}",
                    f"{np.max(np.abs(td)):.4f}",
                    _fmt(float(spring.mean()) if len(spring) else None, ".2f"),
                    f"{np.mean([x.step_time for x in steps]):.4f}",
                ]
            )
    table = markdown_table(
        ["run", "landing", "outcome", "impact loss per step [J]",
         "largest touchdown angle error [rad]", "new spring's potential at touchdown [J]",
         "step time [s]"],
        rows,
    )  # fmt: skip
    return [
        "\n## Beyond the paper: the soft landing\n",
        "With `landing=\"ground\"` the swing spline ends with a slope that makes the foot"
        f" land at {100 * WalkingParams().landing_speed:g} cm/s relative to the ground"
        " instead of with the CoM's velocity: the impact takes less energy, but the leg"
        " lands a little off the angle of attack and its virtual spring starts compressed."
        f" Over the first {c.extensions[0].steps} steps of each run:\n",
        table,
    ]
