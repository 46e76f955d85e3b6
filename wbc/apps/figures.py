"""The paper's figures (Sec. V, Fig. 6-14) from walking runs, one function per figure.

Every function builds and returns a matplotlib `Figure` (no pyplot state: safe
headless, in tests and in worker processes); `wbc.apps.output.save_figure` writes it,
and `walk_figures` writes a run's set. Titles carry the paper's figure number; the
paper has one figure per controller for Fig. 9-14 (``fl`` the odd one, ``nullspace``
the even one), so runs of ``wqp`` and ``hqp`` get the same figure "as Fig. 9/10" and
so on. A run that fell is drawn as far as it went, with its outcome in the title.

The SLIP's own figures (CoM path, vertical GRF = Fig. 8, Poincare iterates) are
those of ``wbc slip --plot`` (`wbc.apps.slip_figures.slip_run_figures`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from wbc.apps.output import save_figure
from wbc.apps.slip_figures import slip_run_figures
from wbc.sim.biped import Biped
from wbc.sim.gait import phase_profiles
from wbc.sim.hybrid import Mode, Outcome
from wbc.sim.slip import SlipResult, simulate, vlo_state
from wbc.sim.slip_poincare import gait_metrics

if TYPE_CHECKING:
    from wbc.apps.walk import WalkResult
    from wbc.tasks.walking import SlipGait

#: the paper's figure number per (figure kind, solver)
_PAPER = {
    "springs": {"fl": 9, "nullspace": 10},
    "energy": {"fl": 11, "nullspace": 12},
    "poincare": {"fl": 13, "nullspace": 14},
}
#: one colour per solver across figures
COLORS = {"fl": "C0", "nullspace": "C1", "wqp": "C2", "hqp": "C3"}
#: dashes, so that solvers whose curves coincide stay visible
DASHES = {"fl": "-", "nullspace": "-", "wqp": "--", "hqp": ":"}
#: the stick figure: chains of frames, drawn as polylines
_CHAINS = (
    ("stance_foot", "stance_knee_frame", "hip", "swing_knee_frame", "swing_foot"),
    ("hip", "trunk_tip"),
)


def figure_number(kind: str, solver: str) -> str:
    """``"Fig. 9"`` for the paper's own figure of a solver, ``"as Fig. 9/10"`` otherwise."""
    numbers = _PAPER[kind]
    if solver in numbers:
        return f"Fig. {numbers[solver]}"
    return "as Fig. " + "/".join(str(n) for n in numbers.values())


def label(result: WalkResult) -> str:
    """Legend text of a run: solver and energy gain."""
    return f"{result.params.solver}, k_E = {result.params.k_E:g} 1/s"


def _status(result: WalkResult) -> str:
    """Empty for a run that finished; else its outcome, to put in a title."""
    if result.outcome is Outcome.OK:
        return ""
    outcome = result.outcome.value if result.outcome is not None else "running"
    return f" [{outcome} at t = {result.log.t[-1]:.2f} s]"


def _style(solver: str) -> dict:
    return {"color": COLORS.get(solver), "ls": DASHES.get(solver, "-"), "lw": 1.2}


def slip_reference(gait: SlipGait, duration: float, sample_dt: float = 1e-3) -> SlipResult:
    """The SLIP run from its VLO fixed point over `duration` [s] (the robot starts there too)."""
    p, fp = gait.params, gait.fixed_point
    return simulate(
        p, vlo_state(p, fp.z, fp.theta), steps=10**6, t_max=duration, sample_dt=sample_dt
    )


# ---------------------------------------------------------------------- Fig. 6


def configurations(result: WalkResult, *, every: float = 0.05, steps: int = 4) -> Figure:
    """Fig. 6: stick figures every `every` [s] over the first `steps` steps.

    The CoM path is red, the swing-foot path (single support only) blue.
    """
    log, biped = result.log, Biped(result.biped)
    t_end = result.steps[steps - 1].t_end if len(result.steps) >= steps else log.t[-1]
    n = int(np.searchsorted(log.t, t_end)) + 1
    fig = Figure(figsize=(11, 4), layout="constrained")
    ax = fig.add_subplot()
    for i in np.searchsorted(log.t[:n], np.arange(0.0, log.t[n - 1] + 1e-9, every)):
        foot, q = log.stance_foot[i], log.q[i]
        for chain in _CHAINS:
            pts = np.array([foot + biped.point(f, q) for f in chain])
            ax.plot(pts[:, 0], pts[:, 1], color="0.45", lw=1.0, alpha=0.6)
    ax.plot(log.com[:n, 0], log.com[:n, 1], "r-", lw=1.5, label="CoM")
    rows = np.arange(0, n, 10)  # 1 ms is plenty for a path
    swing = np.array([log.stance_foot[i] + biped.swing_foot(log.q[i]) for i in rows])
    swing[log.mode[rows] != Mode.SINGLE] = np.nan  # in double support it is a stance foot
    ax.plot(swing[:, 0], swing[:, 1], "b-", lw=1.5, label="swing foot")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set(
        xlabel="x [m]",
        ylabel="z [m]",
        title=f"Fig. 6: configurations every {every * 1e3:g} ms, {label(result)}{_status(result)}",
    )
    ax.legend(loc="upper right", fontsize="small")
    return fig


# ---------------------------------------------------------------------- Fig. 7


def com_height(
    results: Sequence[WalkResult], slip: SlipResult, zoom: float = 2.5, last: int = 5
) -> Figure:
    """Fig. 7: vertical CoM motion of the SLIP and of each run over the first `zoom` [s].

    The lower panel compares each run with the SLIP at equal phase (time divided by
    the step's duration, VLO to VLO), over its last `last` steps: the robot's steps
    are longer than the SLIP's, so at equal times the difference would grow with the
    phase lag instead of showing the shape of the motion.
    """
    fig = Figure(figsize=(11, 6.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, height_ratios=(3, 2))
    first = slip.t <= zoom
    top.plot(slip.t[first], slip.x[first, 1], "k-", lw=2.5, alpha=0.7, label="SLIP")
    phi = np.linspace(0.0, 1.0, 101)
    for r in results:
        t, z = r.log.t, r.log.com[:, 1]
        style = _style(r.params.solver)
        first = t <= zoom
        top.plot(t[first], z[first], label=label(r) + _status(r), **style)
        steps = r.steps[-last:]
        if steps:
            step_time = slip_step_time(r.gait)
            z_slip = np.interp(phi * step_time, slip.t, slip.x[:, 1])
            dz = phase_profiles(t, z, steps).mean(axis=0) - z_slip
            bottom.plot(phi, 1e3 * dz, label=r.params.solver, **style)
    top.set_ylim(top=top.get_ylim()[1] + 0.4 * np.ptp(top.get_ylim()))  # room for the legend
    top.set(
        xlabel="t [s]",
        ylabel="CoM height z [m]",
        title=f"Fig. 7: vertical CoM motion, SLIP and robot (first {zoom:g} s)",
    )
    top.legend(fontsize="small", loc="upper center", ncols=3)
    bottom.axhline(0.0, color="k", lw=0.8)
    bottom.set(
        xlabel="phase (time from VLO / step time)",
        ylabel="z - z_SLIP [mm]",
        title=f"at equal phase: mean of the last {last} steps",
    )
    if bottom.lines[1:]:
        bottom.legend(fontsize="small", ncols=4)
    return fig


def slip_step_time(gait: SlipGait) -> float:
    """The SLIP's step time at its fixed point, VLO to VLO [s]."""
    return gait_metrics(gait.params, gait.fixed_point.u).step_time


# ---------------------------------------------------------------------- Fig. 8


def slip_grf(gait: SlipGait, steps: int = 6) -> dict[str, Figure]:
    """Fig. 8: vertical GRF of the SLIP per leg and total, from its fixed point, over
    `steps` steps, with the SLIP's CoM path and its Poincare iterates.

    Drawn by `wbc.apps.slip_figures.slip_run_figures` (as ``wbc slip --plot``).

    Returns:
        The figures by name: ``slip_com_path``, ``slip_grf`` and ``slip_poincare``.
    """
    return slip_run_figures(gait.params, [gait.fixed_point], steps)


# ------------------------------------------------------------------ Fig. 9/10


def spring_forces(result: WalkResult, slip: SlipResult | None = None, last: int = 5) -> Figure:
    """Fig. 9/10: vertical virtual spring force per physical leg and total.

    The forces are the template's springs evaluated on the robot's CoM state (the
    CoM task's target); the SLIP's total vertical GRF is the thick grey reference.
    The lower panel is the total over each of the last `last` steps at equal phase
    (time divided by the step's duration) against the SLIP's over one step.
    """
    c = result.controller_log
    fig = Figure(figsize=(11, 6.5), layout="constrained")
    ax, phase_ax = fig.subplots(2, 1, height_ratios=(3, 2))
    if slip is not None:
        ax.plot(slip.t, slip.grf_total, color="0.6", lw=2.5, alpha=0.6, label="SLIP total")
    for leg in (0, 1):
        ax.plot(c["t"], c["leg_force"][:, leg], lw=1.0, label=f"leg {leg}")
    total = c["leg_force"].sum(axis=1)
    ax.plot(c["t"], total, "k--", lw=1.0, label="total")
    m_g = result.gait.params.m * result.gait.params.g
    ax.axhline(m_g, color="0.3", lw=0.6, ls=":", label="m g")
    ax.set_xlim(0.0, c["t"][-1])
    ax.set_ylim(top=1.25 * ax.get_ylim()[1])  # room for the legend above the peaks
    ax.set(
        xlabel="t [s]",
        ylabel="vertical spring force [N]",
        title=f"{figure_number('springs', result.params.solver)}: virtual spring forces,"
        f" {label(result)}{_status(result)}",
    )
    ax.legend(fontsize="small", ncols=5, loc="upper left")
    phi = np.linspace(0.0, 1.0, 101)
    steps = result.steps[-last:]
    if slip is not None:
        grf = np.interp(phi * slip_step_time(result.gait), slip.t, slip.grf_total)
        phase_ax.plot(phi, grf, color="0.6", lw=2.5, alpha=0.6, label="SLIP total")
    for k, row in enumerate(phase_profiles(c["t"], total, steps)):
        name = f"robot total, last {len(steps)} steps" if k == 0 else None
        phase_ax.plot(phi, row, "k-", lw=0.8, alpha=0.4 + 0.6 * (k + 1) / len(steps), label=name)
    phase_ax.set(
        xlabel="phase (time from VLO / step time)",
        ylabel="vertical force [N]",
        title="total at equal phase",
    )
    if phase_ax.get_legend_handles_labels()[0]:
        phase_ax.legend(fontsize="small")
    return fig


# ---------------------------------------------------------------- Fig. 11/12


def energy(results: Sequence[WalkResult], t_max: float | None = None) -> Figure:
    """Fig. 11/12: SLIP energy of the robot's CoM state over time, one line per run.

    Meant for one solver at several gains k_E (0 = no energy law). The lower panel is
    the robot's own mechanical energy (kinetic + potential), which the controller does
    not regulate. The axes fit the runs that walked to the end: a run that fell is
    drawn up to its fall, clipped to those axes, with its outcome and time in the
    legend and a cross where it ended. `t_max` [s] ends the time axis (e.g. at the
    span of the energy study when one run of it walks much longer).
    """
    fig = Figure(figsize=(11, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    e_d = {r.params.E_d if r.params.E_d is not None else r.gait.params.E for r in results}
    walked = [r for r in results if r.outcome is Outcome.OK] or list(results)
    for r in results:
        text = label(r) + (f" (1/k_E = {1 / r.params.k_E:.2g} s)" if r.params.k_E else "")
        t, e = r.controller_log["t"], r.controller_log["slip_energy"]
        line = top.plot(t, e, lw=1.2)
        line[0].set_label(text + _status(r))
        bottom.plot(r.log.t, r.log.total_energy, lw=0.7, color=line[0].get_color())
        if r.outcome is not Outcome.OK and len(t):
            top.plot(t[-1], np.clip(e[-1], *_limits(walked, e_d)), "x", ms=9, mew=2,
                     color=line[0].get_color())  # fmt: skip
    for value in e_d:
        top.axhline(value, color="k", lw=0.8, ls=":", label=f"E_d = {value:g} J")
    top.set_ylim(*_limits(walked, e_d))
    if t_max is not None:
        top.set_xlim(0.0, t_max)
    robot = np.concatenate([r.log.total_energy for r in walked])
    pad = 0.05 * max(float(np.ptp(robot)), 1.0)
    bottom.set_ylim(float(robot.min()) - pad, float(robot.max()) + pad)
    solvers = sorted({r.params.solver for r in results})
    top.set(
        ylabel="SLIP energy E [J]",
        title=f"{figure_number('energy', solvers[0])}: energy control, {', '.join(solvers)}",
    )
    top.legend(fontsize="small")
    bottom.set(xlabel="t [s]", ylabel="robot kinetic +\npotential [J]")
    return fig


def _limits(runs: Sequence[WalkResult], marks: set[float]) -> tuple[float, float]:
    """y-limits of the SLIP energy that fit `runs` and the `marks` (E_d), with a margin."""
    values = np.concatenate([r.controller_log["slip_energy"] for r in runs] + [list(marks)])
    pad = 0.08 * max(float(np.ptp(values)), 1.0)
    return float(values.min()) - pad, float(values.max()) + pad


# ---------------------------------------------------------------- Fig. 13/14


def poincare(result: WalkResult, last: int = 5) -> Figure:
    """Fig. 13/14: the run's VLO iterates (z, theta) in order, and the SLIP fixed point.

    The robot starts at the SLIP's fixed point (iterate 0); the black cross is the
    mean of the last `last` iterates (`wbc.sim.gait.converged_fixed_point`).
    """
    fp = result.gait.fixed_point
    pts = np.array([(fp.z, fp.theta)] + [(s.vlo_z, s.vlo_theta) for s in result.steps])
    fig = Figure(figsize=(6, 5), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(pts[:, 1], pts[:, 0], "-", color="0.6", lw=0.8, zorder=1)
    dots = ax.scatter(pts[:, 1], pts[:, 0], c=np.arange(len(pts)), cmap="viridis", s=18, zorder=2)
    fig.colorbar(dots, ax=ax, label="VLO number")
    if len(pts) > 1:
        tail = pts[1:][-last:].mean(axis=0)
        ax.plot(tail[1], tail[0], "kx", ms=10, label=f"mean of the last {min(last, len(pts) - 1)}")
    else:
        ax.text(0.5, 0.5, "no complete step", transform=ax.transAxes, ha="center")
    ax.plot(fp.theta, fp.z, "o", mfc="none", mec="r", ms=14, mew=2, label="SLIP fixed point")
    ax.set(
        xlabel="theta [rad]",
        ylabel="z [m]",
        title=f"{figure_number('poincare', result.params.solver)}: VLO section,"
        f" {result.params.solver}{_status(result)}",
    )
    ax.legend(fontsize="small")
    return fig


# ---------------------------------------------------------------- one run


def walk_figures(result: WalkResult, out_dir: str | Path) -> list[Path]:
    """The figures of ``wbc walk --out`` for one run, named ``<kind>_<solver>.png``.

    Configurations (Fig. 6), CoM height with the SLIP reference over the run's time
    (Fig. 7), virtual spring forces (Fig. 9/10), energy (Fig. 11/12) and the VLO
    Poincare section (Fig. 13/14).

    Returns:
        The paths written (`out_dir` is created).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = result.params.solver
    slip = slip_reference(result.gait, result.sim_time)
    figs = {
        "configurations": configurations(result),
        "com_height": com_height([result], slip),
        "spring_forces": spring_forces(result, slip),
        "energy": energy([result]),
        "poincare": poincare(result),
    }
    return [save_figure(fig, out / f"{kind}_{name}.png") for kind, fig in figs.items()]
