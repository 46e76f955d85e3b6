"""How much do the reproduction's long-walk figures move under one ulp of rounding?

A kernel that sums in another order changes each torque by about one unit in the last
place (ulp). This script walks the reproduction's 70 steps from the SLIP fixed point
twice per seed: as is, and with every torque of every control period moved by one ulp
(`np.nextafter`, up or down at random), and prints the VLO fixed point (z, theta), the
spreads of the last VLOs and the mean energy lost per impact of both, with their relative
change. If a one-ulp change moves a figure by more than 1e-6, no rewrite of the kernels
that rounds differently can keep that figure "unchanged to 1e-6"; the torques of one
tick are what can be held equal (tests/test_solver_fixtures.py, 1e-9 relative).

    python benchmarks/rounding_sensitivity.py [--solvers fl wqp] [--steps 70] [--seeds 1 2]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from wbc.apps.walk import walk
from wbc.sim.gait import converged_fixed_point
from wbc.sim.interface import ControlOutput
from wbc.tasks.walking import WalkingParams, slip_gait

FIGURES = ("z", "theta", "z_spread", "theta_spread", "impact_loss")


class OneUlp:
    """A controller wrapper moving every torque by one ulp, up or down at random."""

    def __init__(self, inner, seed: int) -> None:
        self.inner, self.rng = inner, np.random.default_rng(seed)

    def __call__(self, t: float, state) -> ControlOutput:
        out = self.inner(t, state)
        away = np.where(self.rng.random(out.tau.shape) < 0.5, np.inf, -np.inf)
        return ControlOutput(np.nextafter(out.tau, away), out.request_takeoff)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


def figures(solver: str, steps: int, seed: int | None) -> np.ndarray:
    """(z, theta, z spread, theta spread, mean impact loss) of one walk; `seed`: the
    one-ulp perturbation's (None: none)."""
    wrap = () if seed is None else [lambda c: OneUlp(c, seed)]
    r = walk(WalkingParams.for_solver(solver), steps, gait=slip_gait(),
             progress=lambda _line: None, disturbances=wrap)  # fmt: skip
    fix = converged_fixed_point(r.steps)
    loss = float(np.mean([s.impact_energy_loss for s in r.steps]))
    return np.array([fix["z"], fix["theta"], fix["z_spread"], fix["theta_spread"], loss])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--solvers", nargs="+", default=["fl", "wqp"])
    parser.add_argument("--steps", type=int, default=70)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # fl and nullspace ignore the stack's constraints
    print("solver  run        " + "".join(f"{f:>14s}" for f in FIGURES))
    for solver in args.solvers:
        base = figures(solver, args.steps, None)
        print(f"{solver:7s} as is      " + "".join(f"{x:14.7g}" for x in base), flush=True)
        for seed in args.seeds:
            f = figures(solver, args.steps, seed)
            print(f"{solver:7s} 1 ulp ({seed})  " + "".join(f"{x:14.7g}" for x in f))
            change = np.abs(f - base) / np.abs(base)
            print(f"{solver:7s}   relative " + "".join(f"{x:14.1e}" for x in change), flush=True)


if __name__ == "__main__":
    main()
