"""Compare the four solvers and every installed QP backend on the same biped states.

One stack per phase, built from the generic tasks (`wbc.tasks.generic`) on the paper's
5-link biped (`wbc.apps.bench.biped_scenario`):

* single support: CoM (x, z), swing-foot position (x, z) and trunk angle, a square
  stack; fl meets it exactly, nullspace applies the Jacobian-transpose forces instead;
* double support: CoM, trunk angle and a torque regularization (eq. (27)); the
  contact closes the chain, so the tasks fix only the reduced torques.

Constraints: torque limits, friction cones and unilateral normal forces on both feet
(the stance foot through the base reaction), a CoP limit on the stance ankle. With
``--limit`` the torque limit is tightened so that it binds.

For each state it prints, side by side, the torques, the largest residual of the
acceleration tasks [m/s^2, rad/s^2], the constraint violation and the solve time
(second call, warm) of fl, nullspace, wqp and hqp with each backend. Where no
inequality is active, wqp (single support) and hqp equal fl; wqp in double support
trades the torque task against the others; nullspace differs by design (it
compensates no dynamics). With ``--limit`` the QPs respect the limit, fl and nullspace
report the violation.

Run: ``python examples/compare_solvers.py [--states N] [--limit NM]``.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
import qpsolvers

from wbc.apps.bench import biped_scenario
from wbc.constraints import TorqueLimit
from wbc.exceptions import NoSolutionFound
from wbc.solvers import get_solver

#: backend options that make the first-order solvers accurate enough to compare
OPTIONS = {"osqp": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 20000, "polish": True}}


def solvers() -> list[tuple[str, object]]:
    """(label, solver) for fl, nullspace and wqp / hqp with every installed backend."""
    out = [("fl", get_solver("fl")), ("nullspace", get_solver("nullspace"))]
    backends = ["proxqp", *sorted(set(qpsolvers.available_solvers) - {"proxqp"})]
    for name in ("wqp", "hqp"):
        for b in backends:
            out.append((f"{name}/{b}", get_solver(name, backend=b, **OPTIONS.get(b, {}))))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=2, help="states per phase (default 2)")
    parser.add_argument("--limit", type=float, default=None, help="torque limit [N m]")
    args = parser.parse_args(argv)
    scenario = biped_scenario()
    if args.limit is not None:
        for stack in scenario.stacks.values():
            stack.constraints[0] = TorqueLimit(args.limit)
    labels = solvers()
    np.set_printoptions(precision=1, suppress=True, linewidth=120)
    for phase, stack in scenario.stacks.items():
        n = len(scenario.states[phase])
        for i in np.linspace(0, n - 1, args.states).astype(int):
            scenario.set_targets(phase, i)
            state = scenario.robot.update(*scenario.states[phase][i])
            print(f"\n{phase} support, state {i}: tasks {[t.name for t in stack.tasks]}")
            print(f"  {'solver':<16} {'tau [N m]':<42} {'residual':>9} {'violation':>9} {'us':>6}")
            for label, solver in labels:
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")  # qpsolvers' sparse-conversion notes
                        solver.solve(stack, state)  # builds the QP objects
                        sol = solver.solve(stack, state)
                except NoSolutionFound as exc:
                    print(f"  {label:<16} failed: {exc}")
                    continue
                acc = [eq.name for eq in sol.equations if eq.space == "acceleration"]
                res = max(float(np.abs(sol.residuals[n]).max()) for n in acc)
                print(
                    f"  {label:<16} {np.array2string(sol.tau):<42} {res:9.2e} "
                    f"{sol.violation:9.2e} {sol.solve_time * 1e6:6.0f}"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
