"""`wbc slip`: period-1 walking gaits of the bipedal SLIP (the paper's Table I).

Finds every period-1 fixed point of the VLO Poincare map, its Floquet eigenvalues
and gait metrics, and prints them as a table (or one JSON object with ``--json``).
``--plot DIR`` writes the figures (CoM path, vertical GRF as in the paper's Fig. 8,
Poincare iterates); ``--map`` computes where walking exists over (alpha, E[, k]).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wbc.commands.argtypes import out_dir

if TYPE_CHECKING:  # heavy imports stay inside run() so that `wbc --help` is fast
    from wbc.sim.slip import SlipParams
    from wbc.sim.slip_poincare import FixedPoint, GaitMap

HELP = "analyse the bipedal SLIP: fixed points of the VLO map, stability, gait, gait map"

#: option -> SlipParams field
_PARAM_OPTIONS = {"m": "m", "alpha": "alpha", "l0": "l0", "k": "k", "energy": "E", "g": "g"}

#: GaitMetrics field -> (label, format) in the text table
_METRIC_ROWS = {
    "step_length": ("step length [m]", ".4f"),
    "step_time": ("step time [s]", ".4f"),
    "double_support_time": ("double support [s]", ".4f"),
    "speed_vlo": ("speed at VLO [m/s]", ".4f"),
    "mean_speed": ("mean speed [m/s]", ".4f"),
    "z_min": ("z min [m]", ".4f"),
    "z_max": ("z max [m]", ".4f"),
    "peak_grf_leg": ("peak GRF leg [N]", ".1f"),
    "peak_grf_total": ("peak GRF total [N]", ".1f"),
}

def configure(parser: argparse.ArgumentParser) -> None:
    """Add the options of `wbc slip`."""
    units = {"m": "kg", "alpha": "rad", "l0": "m", "k": "N/m", "energy": "J", "g": "m/s^2"}
    for opt, unit in units.items():
        # values stay strings here: SlipParams validates them with one-line errors
        parser.add_argument(f"--{opt}", metavar="X", help=f"override Table I ({unit})")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", type=out_dir, metavar="DIR", help="write PNG figures to DIR")
    parser.add_argument(
        "--steps", default="6", metavar="N", help="steps in the figures (default 6)"
    )
    parser.add_argument(
        "--grid",
        nargs=2,
        default=("15", "21"),
        metavar=("NZ", "NTHETA"),
        help="start grid of the fixed-point search (default 15 21)",
    )
    g = parser.add_argument_group("gait map")
    g.add_argument("--map", action="store_true", help="compute the gait map (alpha x E)")
    g.add_argument(
        "--map-alpha",
        nargs=3,
        default=("1.1", "1.35", "6"),
        metavar=("LO", "HI", "N"),
        help="angles of attack [rad] (default 1.1 1.35 6)",
    )
    g.add_argument(
        "--map-energy",
        nargs=3,
        default=("790", "890", "6"),
        metavar=("LO", "HI", "N"),
        help="energies [J] (default 790 890 6)",
    )
    g.add_argument("--map-k", nargs="+", metavar="K", help="stiffnesses [N/m] (default --k)")
    g.add_argument(
        "--map-grid",
        nargs=2,
        default=("8", "13"),
        metavar=("NZ", "NTHETA"),
        help="start grid of each cell's search (default 8 13)",
    )


def _count(name: str, value: str, hi: int = 1000) -> int:
    """A whole number in [1, hi] (grids and counts set the work: bounded)."""
    from wbc import checks

    return checks.integer(name, checks.finite(name, value), 1, hi)


def _linspace(name: str, values: list[str]) -> list[float]:
    from wbc import checks

    lo, hi = checks.finite(f"{name} LO", values[0]), checks.finite(f"{name} HI", values[1])
    n = _count(f"{name} N", values[2])
    return [lo + (hi - lo) * i / max(n - 1, 1) for i in range(n)]


def fixed_point_dict(fp: FixedPoint) -> dict[str, Any]:
    """The JSON object of one fixed point (SI units)."""
    out: dict[str, Any] = {
        "z": fp.z,
        "theta": fp.theta,
        "eigenvalues": [[float(e.real), float(e.imag)] for e in fp.eigenvalues],
        "stable": fp.stable,
    }
    out.update(dataclasses.asdict(fp.metrics))  # the GaitMetrics fields, SI units
    return out


def _eig_text(e: complex) -> str:
    return f"{e.real:.5f}" if abs(e.imag) < 1e-12 else f"{e.real:.5f}{e.imag:+.5f}j"


def format_fixed_points(params: SlipParams, fps: list[FixedPoint]) -> str:
    """A readable table of the fixed points, one column each."""
    head = (
        f"bipedal SLIP: m={params.m:g} kg alpha={params.alpha:g} rad l0={params.l0:g} m"
        f" k={params.k:g} N/m E={params.E:g} J g={params.g:g} m/s^2"
    )
    if not fps:
        return head + "\nno period-1 fixed point of the VLO map found"
    names = [f"#{i + 1}" + (" (symmetric)" * (abs(fp.theta) < 1e-9)) for i, fp in enumerate(fps)]
    rows: list[tuple[str, list[str]]] = [
        ("", names),
        ("z [m]", [f"{fp.z:.9f}" for fp in fps]),
        ("theta [rad]", [f"{fp.theta:+.9f}" for fp in fps]),
        ("residual", [f"{fp.residual:.1e}" for fp in fps]),
        ("eigenvalue 1", [_eig_text(fp.eigenvalues[0]) for fp in fps]),
        ("eigenvalue 2", [_eig_text(fp.eigenvalues[1]) for fp in fps]),
        ("max |eigenvalue|", [f"{max(abs(fp.eigenvalues)):.5f}" for fp in fps]),
        ("stable", ["yes" if fp.stable else "no" for fp in fps]),
    ]
    for key, (label, fmt) in _METRIC_ROWS.items():
        rows.append((label, [format(getattr(fp.metrics, key), fmt) for fp in fps]))
    width = max(len(c) for _, cells in rows for c in cells) + 2
    lines = [head, f"{len(fps)} period-1 fixed point(s) of the VLO map:"]
    lines += [f"  {label:<20}" + "".join(f"{c:>{width}}" for c in cells) for label, cells in rows]
    return "\n".join(lines)


def format_gait_map(gmap: GaitMap) -> str:
    """The gait map as text tables, one per stiffness."""
    lines = ["gait map: S stable, U unstable only, . no period-1 gait; mean speed [m/s]"]
    for a, k in enumerate(gmap.ks):
        lines.append(f"k = {k:g} N/m")
        lines.append("  alpha \\ E [J]" + "".join(f"{e:>10.1f}" for e in gmap.energies))
        for b, alpha in enumerate(gmap.alphas):
            cells = []
            for c in range(len(gmap.energies)):
                n, s, v = gmap.n_fixed[a, b, c], gmap.stable[a, b, c], gmap.speed[a, b, c]
                cells.append("         ." if n == 0 else f"{'S' if s else 'U':>4} {v:5.3f}")
            lines.append(f"  {alpha:<13.4f}" + "".join(cells))
    return "\n".join(lines)


def gait_map_dict(gmap: GaitMap) -> dict[str, Any]:
    """The gait map as JSON-ready lists (speed null where there is no gait)."""
    speed = [[[None if math.isnan(v) else float(v) for v in r] for r in s] for s in gmap.speed]
    return {
        "alphas": gmap.alphas.tolist(),
        "energies": gmap.energies.tolist(),
        "ks": gmap.ks.tolist(),
        "n_fixed": gmap.n_fixed.tolist(),
        "stable": gmap.stable.tolist(),
        "speed": speed,
    }


def run(args: argparse.Namespace) -> int:
    """Run `wbc slip`."""
    from wbc import checks
    from wbc.apps.slip_figures import write_figures, write_gait_map_figure
    from wbc.sim.slip import SlipParams
    from wbc.sim.slip_poincare import find_fixed_points, gait_map

    params = SlipParams(
        **{f: getattr(args, opt) for opt, f in _PARAM_OPTIONS.items() if getattr(args, opt)}
    )
    nz, nth = (_count(f"--grid {n}", v) for n, v in zip(("NZ", "NTHETA"), args.grid, strict=True))
    steps = _count("--steps", args.steps)
    gmap = None
    if args.map:
        mz, mth = (
            _count(f"--map-grid {n}", v)
            for n, v in zip(("NZ", "NTHETA"), args.map_grid, strict=True)
        )

        def progress(row: int, n_rows: int, text: str) -> None:
            print(f"gait map row {row}/{n_rows}: {text}", file=sys.stderr, flush=True)

        gmap = gait_map(
            params,
            _linspace("--map-alpha", args.map_alpha),
            _linspace("--map-energy", args.map_energy),
            None if args.map_k is None else [checks.positive("--map-k", k) for k in args.map_k],
            z_points=mz,
            theta_points=mth,
            progress=progress,
        )
    fps = find_fixed_points(params, z_points=nz, theta_points=nth)

    if args.json:
        obj: dict[str, Any] = {
            "params": {f: getattr(params, f) for f in _PARAM_OPTIONS.values()},
            "fixed_points": [fixed_point_dict(fp) for fp in fps],
        }
        if gmap is not None:
            obj["gait_map"] = gait_map_dict(gmap)
        print(json.dumps(obj))
    else:
        print(format_fixed_points(params, fps))
        if gmap is not None:
            print(format_gait_map(gmap))
    if args.plot:
        paths = write_figures(params, fps, args.plot, steps)
        if gmap is not None:
            paths.append(write_gait_map_figure(gmap, Path(args.plot) / "slip_gait_map.png"))
        for p in paths:
            print(f"wrote {p}", file=sys.stderr)
    return 0
