"""The per-figure sections of the reproduction report (Fig. 6-14, and the extension
beyond the paper): what each figure shows and how our numbers compare with the paper's."""

from __future__ import annotations

import math

import numpy as np

from wbc.apps.output import markdown_table
from wbc.apps.reproduce.metrics import (
    LAST,
    energy_jumps,
    energy_rate,
    height_deviation,
    mean_gait,
    new_spring_potential,
    phase_deviation,
    phase_lag,
    touchdown_rows,
)
from wbc.apps.reproduce.runs import (
    ENERGY_SOLVERS,
    Run,
    outcome_text,
    touchdowns_text,
)
from wbc.apps.reproduce.text import CONVERGED, Inputs, fell, fmt, img
from wbc.sim.gait import converged_fixed_point
from wbc.sim.hybrid import Outcome
from wbc.tasks.walking import WalkingParams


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
                f" {fmt(float(spring.mean()) if len(spring) else None, '.2f')} J)"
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


def _energy_table(runs: list[Run]) -> str:
    rows = []
    for run in runs:
        r = run.result
        if r is None:
            rows.append([run.name, fmt(run.params.k_E, "g"), run.outcome] + ["–"] * 4)
            continue
        e_d = r.params.E_d if r.params.E_d is not None else r.gait.params.E
        last = r.steps[-1].slip_energy_vlo - e_d if r.steps else None
        jumps = energy_jumps(r)
        rows.append(
            [
                run.name,
                f"{r.params.k_E:g}",
                f"{outcome_text(r)}, {touchdowns_text(r)}",
                fmt(float(jumps.mean()) if len(jumps) else None, ".2f"),
                fmt(last, ".2f"),
                fmt(energy_rate(r), ".2f") if r.params.k_E else "– (no law)",
                fmt(1.0 / r.params.k_E if r.params.k_E else None, ".3f"),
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


def fig6(c: Inputs) -> list[str]:
    """Fig. 6: configurations; per run its step length and swing-foot penetration."""
    main, paths, out, solvers, slip_gm = c.main, c.paths, c.out, c.solvers, c.slip_gm
    s = []
    s.append("\n## Fig. 6: configurations\n")
    s.append(
        "Stick figures of the robot every 50 ms over its first 4 steps, overlapped, with"
        " the CoM path (red) and the swing-foot path in single support (blue).\n"
    )
    s += [img(paths, f"configurations_{n}", out) for n in solvers]
    lines = []
    for r in main:
        if r.result is None:
            lines.append(f"- {fell(r)}")
            continue
        g = mean_gait(r.result)
        lines.append(
            f"- `{r.name}`: {touchdowns_text(r.result)}, outcome"
            f" `{outcome_text(r.result)}`; step length {fmt(g['step_length'], '.3f')} m"
            f" (SLIP {slip_gm.step_length:.3f} m), swing foot at most"
            f" {1e3 * r.result.max_foot_penetration():.1f} mm under the ground."
        )
    s.append(
        "\n**Ours vs the paper.** The paper's Fig. 6 is qualitative (a regular gait with a"
        " smooth CoM wave and foot arcs).\n\n" + "\n".join(lines)
    )
    return s


def fig7(c: Inputs) -> list[str]:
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
    s.append(img(paths, "com_height", out))
    lines, devs = [], {}
    for r in main:
        if r.result is None or not r.result.steps:
            lines.append(f"- `{r.name}`: no complete step. {fell(r)}")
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
            f" ({lag / slip_gm.step_time:.2f} steps) behind the SLIP. {fell(r)}"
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


def fig8(c: Inputs) -> list[str]:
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
    s += [img(paths, k, out) for k in ("slip_grf", "slip_com_path", "slip_poincare")]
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


def fig9_10(c: Inputs) -> list[str]:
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
    s += [img(paths, f"spring_forces_{n}", out) for n in solvers]
    lines = []
    for r in main:
        if r.result is None:
            lines.append(f"- {fell(r)}")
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
            f" {fmt(dev['force_rms'], '.0f')} N RMS (max {fmt(dev['force_max'], '.0f')} N);"
            f" the new leg's spring engages at"
            f" {fmt(float(np.mean(engage)) if engage else None, '.0f')} N on average (the"
            f" SLIP's at 0 N). {fell(r)}"
        )
    s.append(
        "\n**Ours vs the paper.** The paper: the force varies more for the multibody"
        " model than for the SLIP. Ours:\n\n" + "\n".join(lines)
    )
    return s


def fig11_12(c: Inputs) -> list[str]:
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
    s += [img(paths, f"energy_{n}", out) for n in solvers]
    study = [r for r in runs if r.params.solver in ENERGY_SOLVERS and not r.extension]
    lines = []
    for r in study:
        if r.result is None or not r.result.steps:
            lines.append(f"- {fell(r) or f'`{r.name}`: no complete step.'}")
            continue
        res, k = r.result, r.params.k_E
        e_d = res.params.E_d if res.params.E_d is not None else sp.E
        jumps = energy_jumps(res)
        last = res.steps[-1].slip_energy_vlo - e_d
        losses = [x.impact_energy_loss for x in res.steps[:LAST]]
        spring = new_spring_potential(res)
        text = (
            f"- `{r.name}` (k_E = {k:g} 1/s): the SLIP energy jumps by"
            f" {fmt(float(jumps.mean()) if len(jumps) else None, '.2f')} J per touchdown"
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
        lines.append(text + (" " + fell(r) if fell(r) else ""))
    s.append(
        "\n**Ours vs the paper.** The paper: without the law (k_E = 0) the robot loses"
        " energy at every impact; with k_E > 0 the loss is recovered with the time"
        " constant of eq. (15); the simpler law varies more but also compensates. Ours:"
        "\n\n" + "\n".join(lines) + "\n\n" + _impact_note(ok) + _energy_table(study)
    )
    return s


def fig13_14(c: Inputs) -> list[str]:
    """Fig. 13/14: Poincare section; per run its converged VLO point and a verdict."""
    main, paths, out, solvers, fp, fp_text = c.main, c.paths, c.out, c.solvers, c.fp, c.fp_text
    s = []
    s.append("\n## Fig. 13/14: Poincare section\n")
    s.append(
        "The VLO iterates (z, theta) of each solver's run in order (colour = VLO number,"
        " 0 = the start at the SLIP fixed point), the mean of the last ones (black cross)"
        " and the SLIP fixed point (red circle). Fig. 13 is `fl`, Fig. 14 `nullspace`.\n"
    )
    s += [img(paths, f"poincare_{n}", out) for n in solvers]
    lines = []
    for r in main:
        fix = converged_fixed_point(r.result.steps) if r.result else None
        if fix is None:
            lines.append(f"- `{r.name}`: no VLO-to-VLO step. {fell(r)}")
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
            f" rad): {verdict}. {fell(r)}"
        )
    s.append(
        "\n**Ours vs the paper.** The paper: both controllers converge to a fixed point"
        f" that differs from the SLIP's. Ours (spread = max - min over {LAST} VLOs;"
        f" converged = spreads below {1e3 * CONVERGED[0]:g} mm and {CONVERGED[1]:g} rad;"
        " converging = the theta spread at least halved since the first ones):\n\n"
        + "\n".join(lines)
    )
    return s


def extension_section(c: Inputs) -> list[str]:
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
                    fmt(float(spring.mean()) if len(spring) else None, ".2f"),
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
