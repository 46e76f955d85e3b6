"""`wbc walk`: the biped walks on the SLIP template with one solver.

Prints a progress line per step; ``--json`` prints one object with keys `solver`,
`steps_completed`, `outcome` (``"ok"`` or the failure reason), `sim_time`,
`wall_time`, `steps` (one object per step: `step_length`, `step_time`,
`double_support_time`, `z_min`, `z_max`, `vlo_z`, `vlo_theta`, `slip_energy_vlo`,
`robot_energy_vlo`, `impact_energy_loss`, `touchdown_leg_angle`,
`touchdown_leg_length`), `fixed_point`,
`slip_fixed_point`, `peak_torque` (per joint), `max_friction_ratio`, `max_cop`,
`min_normal_force` (per foot) and `max_foot_penetration` (SI units).
``--out DIR`` writes the run's figures and its log (``walk_<solver>.npz``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from wbc.apps.output import json_safe
from wbc.commands.argtypes import count, out_dir, real

HELP = "walk the biped on the bipedal SLIP template with one solver"


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the options of `wbc walk`."""
    parser.add_argument("--solver", default="fl", help="fl, nullspace, wqp or hqp (default fl)")
    parser.add_argument("--backend", default="daqp", help="QP backend of wqp/hqp")
    parser.add_argument(
        "--steps", type=count(1, 10**5), default=10, metavar="N", help="steps (default 10)"
    )
    parser.add_argument("--ke", type=real(0.0, 1e3), metavar="K", help="k_E [1/s] (default 5)")
    parser.add_argument(
        "--ed", type=real(0.0, 1e6, open_lo=True), metavar="E", help="E_d [J] (default 824)"
    )
    parser.add_argument("--out", type=out_dir, metavar="DIR", help="write figures and log here")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")


def run(args: argparse.Namespace) -> int:
    from wbc.apps.walk import walk
    from wbc.tasks.walking import WalkingParams

    changes: dict = {"backend": args.backend}
    if args.ke is not None:
        changes["k_E"] = args.ke
    if args.ed is not None:
        changes["E_d"] = args.ed
    params = WalkingParams.for_solver(args.solver, **changes)
    steps = args.steps
    quiet = args.quiet or args.json
    result = walk(params, steps, progress=(lambda _line: None) if quiet else None)
    summary = result.summary()
    if args.out:
        from wbc.apps import figures

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        result.log.save(out / f"walk_{params.solver}.npz")
        for path in figures.walk_figures(result, out):
            summary.setdefault("figures", []).append(str(path))
    if args.json:
        print(json.dumps(json_safe(summary), indent=2))
    else:
        _print_table(summary)
    return 0 if summary["outcome"] == "ok" else 1


def _print_table(s: dict) -> None:
    fp = s["fixed_point"] or {}
    print(
        f"solver {s['solver']}: {s['steps_completed']} steps, outcome {s['outcome']}, "
        f"{s['sim_time']:.2f} s simulated in {s['wall_time']:.1f} s"
    )
    print(" step  length[m]  time[s]  ds[s]   vlo_z[m]  vlo_theta  E_slip[J]  loss[J]")
    for i, st in enumerate(s["steps"]):
        print(
            f" {i:4d}  {st['step_length']:9.4f}  {st['step_time']:7.4f}  "
            f"{st['double_support_time']:6.4f}  {st['vlo_z']:8.4f}  {st['vlo_theta']:9.4f}  "
            f"{st['slip_energy_vlo']:9.2f}  {st['impact_energy_loss']:7.3f}"
        )
    sfp = s["slip_fixed_point"]
    if fp:
        print(
            f"VLO fixed point: z = {fp['z']:.4f} m, theta = {fp['theta']:.4f} rad "
            f"(SLIP: {sfp['z']:.4f} m, {sfp['theta']:.4f} rad)"
        )
    print(
        "peak torque [N m]: " + ", ".join(f"{x:.1f}" for x in s["peak_torque"]),
        f"| max |f_t|/f_n: {s['max_friction_ratio']:.3f} | max CoP: {s['max_cop']:.3f} m",
        file=sys.stdout,
    )
