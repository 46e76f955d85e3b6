"""`wbc robustness`: pushes, model mismatch, sensor noise, delay and uneven ground per solver.

Prints one progress line per finished run on stderr, then the markdown report
(`wbc.apps.robustness.markdown`) on stdout, or with ``--json`` one object keyed by
solver whose values hold `plan`, `nominal` (the unperturbed run), and the lists
`push` (`phase`, `direction`, `t_start` [s], `required` touchdowns, `max_impulse`
and `fails_at` [N s], `runs`), `mismatch` (`parameter`, `change`), `noise`
(`std_q` [rad], `std_v` [rad/s]), `delay` (`periods`) and `terrain` (`height`,
`edge` [m]); each run entry has `outcome`, `steps_completed` (touchdowns),
`required`, `fixed_point` and `shift` (z [m], theta [rad] from the unperturbed run).
``--out DIR`` writes ``robustness.md``, ``robustness.json`` and the figures.
``--quick`` runs `wbc.apps.robustness.QUICK` (a few minutes; a pipeline check, not a
measurement): 2-step runs, pushes at mid single support only with 2 runs per
bisection and 1 touchdown required after, the trunk mass at +-20 % only, one noise
level, a 5-period delay, +-2 cm of ground.
``--ground-tolerance M`` sets the plant's `SimConfig.ground_tolerance` [m] for every run.
``--steps N``, ``--phases P ...``, ``--fields F ...`` (the `BipedParams` fields of the
mismatch section), ``--levels L ...`` (relative mismatch levels, e.g. -0.1 0.1),
``--delays K ...`` and ``--terrain H ...`` [m] replace those fields of the plan
(`wbc.apps.robustness.StudyPlan`), for a cheaper or a finer study.
``--soak N`` instead walks N steps per solver and compares the first and last 50.
"""

from __future__ import annotations

import argparse
import json
import sys

from wbc.commands.argtypes import count, out_dir

HELP = "robustness study: pushes, model mismatch, noise, delay, uneven ground"


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the options of `wbc robustness`."""
    parser.add_argument(
        "--solver",
        action="extend",
        nargs="+",
        metavar="S",
        help="solvers to study (default: fl nullspace wqp hqp)",
    )
    parser.add_argument("--quick", action="store_true", help="coarse plan, a few minutes")
    parser.add_argument("--sections", nargs="+", metavar="SEC", help="push mismatch noise ...")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--out", type=out_dir, metavar="DIR", help="write the report, JSON and figures"
    )
    parser.add_argument(
        "--jobs", type=count(1, 64), default=2, metavar="J", help="worker processes (default 2)"
    )
    parser.add_argument(
        "--soak", type=count(1, 100_000), metavar="N", help="soak: walk N steps per solver"
    )
    parser.add_argument("--steps", metavar="N", help="steps of the mismatch/noise/delay runs")
    parser.add_argument("--phases", nargs="+", metavar="P", help="push phases (default all)")
    parser.add_argument("--fields", nargs="+", metavar="F", help="mismatched model fields")
    parser.add_argument(
        "--levels", nargs="+", metavar="L", help="relative mismatch levels (e.g. -0.1 0.1)"
    )
    parser.add_argument("--delays", nargs="+", metavar="K", help="delays [control periods]")
    parser.add_argument("--terrain", nargs="+", metavar="H", help="ground steps [m]")
    parser.add_argument(
        "--ground-tolerance",
        metavar="M",
        help="plant ground tolerance [m] (default 1e-6: a lifted rear foot lands again)",
    )


def run(args: argparse.Namespace) -> int:
    """Run `wbc robustness`."""
    from wbc.apps import robustness as R
    from wbc.tasks.walking import SOLVER_NAMES

    jobs = args.jobs
    solvers = args.solver or list(SOLVER_NAMES)
    if args.soak is not None:
        result = R.soak(solvers, args.soak, jobs=jobs)
        if args.out:
            R.write_soak(result, args.out)
        print(
            json.dumps(R.soak_to_json(result), indent=1) if args.json else R.soak_markdown(result)
        )
        return 0
    plan = R.plan_from_options(args)
    study = R.study(solvers, plan, sections=args.sections or R.SECTIONS, jobs=jobs)
    if args.out:
        print(f"[robustness] wrote {R.write(study, args.out)}", file=sys.stderr)
    print(json.dumps(R.to_json(study), indent=1) if args.json else R.markdown(study))
    return 0
