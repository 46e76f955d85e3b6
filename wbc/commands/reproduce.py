"""`wbc reproduce`: the paper's simulation study (Sec. V, Fig. 6-14) in one command.

Runs the SLIP reference, every solver at the default k_E (long enough for its VLO
section to converge), the energy study (``fl`` and ``nullspace`` at k_E = 0, 2,
10 1/s) and one extension run (``fl`` with the soft landing), in worker processes,
then writes the figures, ``summary.json``, the runs' logs (``logs/*.npz``) and
``report.md`` to ``--out`` (default ``results/``) and prints the report's path.
``--quick`` runs 2 steps per run, for smoke tests. The exit status is 0 once the
report is written, also when a run fell: the report says so.
"""

from __future__ import annotations

import argparse

from wbc.commands.argtypes import count, out_dir

HELP = "reproduce the paper's study: all solvers, the energy study, figures, report.md"

#: steps per run of --quick
QUICK_STEPS = 2


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the options of `wbc reproduce`."""
    parser.add_argument(
        "--out", type=out_dir, default="results", metavar="DIR", help="output (results/)"
    )
    parser.add_argument(
        "--steps",
        type=count(1, 10_000),
        metavar="N",
        help="steps of each solver's main run (default 70; the energy study and the"
        " extension walk min(N, 12))",
    )
    parser.add_argument("--jobs", type=count(1, 64), default=2, metavar="J", help="workers (2)")
    parser.add_argument(
        "--solvers", nargs="+", metavar="S", help="fl nullspace wqp hqp (default all)"
    )
    parser.add_argument(
        "--quick", action="store_true", help=f"{QUICK_STEPS} steps per run (smoke test)"
    )


def run(args: argparse.Namespace) -> int:
    """Run `wbc reproduce`."""
    from wbc.apps.reproduce import DEFAULT_STEPS, reproduce
    from wbc.tasks.walking import SOLVER_NAMES

    steps = args.steps or (QUICK_STEPS if args.quick else DEFAULT_STEPS)
    study = reproduce(
        out_dir=args.out, steps=steps, solvers=args.solvers or SOLVER_NAMES, jobs=args.jobs
    )
    bad = [f"{r.name} ({r.outcome})" for r in study.runs if r.outcome != "ok"]
    if bad:
        print("runs that did not finish: " + ", ".join(bad))
    print(study.report)
    return 0
