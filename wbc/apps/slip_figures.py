"""Figures of the bipedal SLIP template: CoM path, vertical GRF (paper's Fig. 8),
Poincare iterates on the VLO section, and the gait map over (alpha, E[, k]).

Drawn by ``wbc slip --plot`` and by the paper reproduction (`wbc.apps.figures`).
`slip_run_figures` and `gait_map_figure` build the matplotlib `Figure` objects;
`write_figures` and `write_gait_map_figure` save them as PNG (`save_figure`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from wbc.apps.output import save_figure
from wbc.sim.slip import SlipParams
from wbc.sim.slip_poincare import FixedPoint, GaitMap

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: perturbation of the fixed point for the Poincare-iterates figure (dz [m], dtheta [rad])
PERTURBATION = (0.0, 0.05)


def write_figures(
    params: SlipParams, fps: list[FixedPoint], out_dir: str | Path, steps: int = 6
) -> list[Path]:
    """Write the figures of `slip_run_figures` to `out_dir` (created) as
    ``<name>.png``.

    Returns:
        The paths of the PNG files: CoM path, vertical GRF, Poincare iterates.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = slip_run_figures(params, fps, steps)
    return [save_figure(fig, out / f"{name}.png") for name, fig in figs.items()]


def slip_run_figures(
    params: SlipParams, fps: list[FixedPoint], steps: int = 6
) -> dict[str, Figure]:
    """The CoM path, vertical GRF (paper's Fig. 8) and Poincare-iterates figures.

    The runs start at the first stable fixed point (else the first one; with none, at
    the middle of the VLO domain with theta = 0, to show how the gait fails).

    Returns:
        The `Figure` per name: ``slip_com_path``, ``slip_grf``, ``slip_poincare``.
    """
    import numpy as np
    from matplotlib.figure import Figure

    from wbc.sim.slip import EventKind, simulate, vlo_state
    from wbc.sim.slip_poincare import poincare_iterates

    fp = next((f for f in fps if f.stable), fps[0] if fps else None)
    u = fp.u if fp is not None else np.array([0.5 * (params.z_touchdown + params.l0), 0.0])
    run = simulate(params, vlo_state(params, *u), steps=steps, sample_dt=1e-3)
    title = (
        f"beside Fig. 8: SLIP CoM path from VLO (z, theta) = ({u[0]:.4f} m,"
        f" {u[1]:.4f} rad): {run.outcome.value}"
    )
    figs = {}

    fig = Figure(figsize=(9, 3.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(run.x[:, 0], run.x[:, 1], label="CoM")
    feet = np.unique(np.round(run.feet[:, :, 0][np.isfinite(run.feet[:, :, 0])], 12))
    ax.plot(feet, np.zeros_like(feet), "k^", label="feet")
    for e in run.events_of(EventKind.TOUCHDOWN):
        foot = e.state.x[0] + params.l0 * math.cos(params.alpha)
        ax.plot([e.state.x[0], foot], [e.state.x[1], 0.0], "C1-", lw=0.8)
    ax.axhline(params.z_touchdown, color="0.6", ls="--", lw=0.8, label="l0 sin(alpha)")
    ax.set(xlabel="x [m]", ylabel="z [m]", title=title)
    ax.legend(loc="lower right", fontsize="small")
    figs["slip_com_path"] = fig

    fig = Figure(figsize=(8, 3.5), layout="constrained")
    ax = fig.add_subplot()
    for leg in (0, 1):
        ax.plot(run.t, run.grf_z[:, leg], label=f"leg {leg}")
    ax.plot(run.t, run.grf_total, "k--", lw=1, label="total")
    ax.axhline(params.m * params.g, color="0.6", lw=0.8, label="m g")
    title = "Fig. 8: vertical ground reaction force of the SLIP"
    ax.set(xlabel="t [s]", ylabel="vertical GRF [N]", title=title)
    ax.legend(fontsize="small")
    figs["slip_grf"] = fig

    pts, outcome = poincare_iterates(params, u + np.array(PERTURBATION), 60)
    fig = Figure(figsize=(5, 4.5), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(pts[:, 1], pts[:, 0], ".-", lw=0.5, label=f"iterates ({outcome.value})")
    ax.plot(pts[0, 1], pts[0, 0], "gs", label="perturbed start")
    for stable, marker in ((True, "ro"), (False, "rx")):
        sel = [f for f in fps if f.stable is stable]
        if sel:
            label = f"{'stable' if stable else 'unstable'} fixed point"
            ax.plot([f.theta for f in sel], [f.z for f in sel], marker, label=label)
    title = "beside Fig. 13/14: the SLIP's own VLO Poincare section"
    ax.set(xlabel="theta [rad]", ylabel="z [m]", title=title)
    ax.legend(fontsize="small")
    figs["slip_poincare"] = fig
    return figs


def write_gait_map_figure(gmap: GaitMap, path: str | Path) -> Path:
    """Write `gait_map_figure` to `path`; returns the path."""
    return save_figure(gait_map_figure(gmap), path)


def gait_map_figure(gmap: GaitMap) -> Figure:
    """Mean speed where period-1 walking exists, stable cells marked, one panel per k."""
    import numpy as np
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5 * len(gmap.ks), 4.2), layout="constrained")
    for a, k in enumerate(gmap.ks):
        ax = fig.add_subplot(1, len(gmap.ks), a + 1)
        mesh = ax.pcolormesh(
            gmap.energies, gmap.alphas, np.ma.masked_invalid(gmap.speed[a]), shading="nearest"
        )
        fig.colorbar(mesh, ax=ax, label="mean speed [m/s]")
        b, c = np.nonzero(gmap.stable[a])
        ax.plot(gmap.energies[c], gmap.alphas[b], "w*", mec="k", ms=10, label="stable")
        b, c = np.nonzero((gmap.n_fixed[a] > 0) & ~gmap.stable[a])
        ax.plot(gmap.energies[c], gmap.alphas[b], "kx", label="unstable")
        ax.set(xlabel="E [J]", ylabel="alpha [rad]", title=f"period-1 walking, k = {k:g} N/m")
        ax.legend(fontsize="small", loc="upper left")
    return fig
