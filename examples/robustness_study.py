"""How robust is each walking controller? Pushes, model errors, noise, delay, uneven ground.

What it shows: the Python API behind ``wbc robustness`` (`wbc.apps.robustness`):

1. a plan (`StudyPlan()` is the full study; `QUICK` a coarse one; any field can be
   changed, e.g. fewer mismatch levels),
2. `study(...)`: the unperturbed run per solver, then every disturbed run on a
   process pool, the push thresholds by bisection,
3. the report (`markdown`), and with ``--out`` its files (`write`: report, JSON, figures),
4. with ``--soak N``: the drift check of `soak` (first vs last 50 of N steps).

The paper claims that the multi-priority law (``nullspace``) is less sensitive to
model errors than feedback linearization (``fl``): compare their columns of the
model-mismatch table.

Run: ``python examples/robustness_study.py --quick --solver fl wqp --out results/robustness``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from wbc.apps import robustness as R
from wbc.tasks.walking import SOLVER_NAMES


def main(argv: list[str] | None = None) -> int:
    """Run the study (or the soak test) and print the report; returns 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solver", nargs="+", default=list(SOLVER_NAMES), help="solvers to study")
    parser.add_argument("--quick", action="store_true", help="the coarse plan (QUICK)")
    parser.add_argument("--sections", nargs="+", default=list(R.SECTIONS), choices=R.SECTIONS)
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    parser.add_argument("--out", type=Path, help="write robustness.md, JSON and figures here")
    parser.add_argument("--soak", type=int, metavar="N", help="soak test of N steps instead")
    args = parser.parse_args(argv)

    if args.soak:
        print(R.soak_markdown(R.soak(args.solver, args.soak, jobs=args.jobs)))
        return 0
    plan = R.QUICK if args.quick else R.StudyPlan()
    study = R.study(args.solver, plan, sections=args.sections, jobs=args.jobs)
    print(R.markdown(study))
    if args.out:
        print(f"wrote {R.write(study, args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
