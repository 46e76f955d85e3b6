"""The bipedal SLIP's walking limit cycle through the Python API (paper Sec. II-A, Table I).

Shows how to
  1. find every period-1 fixed point of the VLO Poincare map (z, theta) at energy E,
  2. read its Floquet eigenvalues (stable iff all |lambda| < 1) and gait metrics,
  3. simulate the hybrid SLIP from the fixed point and check that the unforced model
     conserves its energy, then start off the cycle and watch the VLO iterates return,
  4. run the energy-controlled SLIP of eq. (16)-(17) from a different energy,
  5. optionally write the figures (CoM path, vertical GRF as in Fig. 8, Poincare
     iterates) to a directory.

Run:  python examples/slip_limit_cycle.py [--alpha 1.2 --energy 824 --steps 10 --plot DIR]
"""

from __future__ import annotations

import argparse

import numpy as np

from wbc.sim.slip import EnergyControl, SlipParams, simulate, vlo_state
from wbc.sim.slip_poincare import find_fixed_points, poincare_iterates


def main(argv: list[str] | None = None) -> int:
    """Run the example; returns 0 if a stable walking cycle was found."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--alpha", type=float, default=1.2, help="angle of attack [rad]")
    parser.add_argument("--energy", type=float, default=824.0, help="total energy [J]")
    parser.add_argument("--k", type=float, default=15696.0, help="leg stiffness [N/m]")
    parser.add_argument("--steps", type=int, default=10, help="steps to simulate")
    parser.add_argument("--plot", metavar="DIR", help="write PNG figures to DIR")
    args = parser.parse_args(argv)

    params = SlipParams(alpha=args.alpha, E=args.energy, k=args.k)
    fps = find_fixed_points(params)
    print(f"{len(fps)} period-1 fixed point(s) for {params}")
    for fp in fps:
        eig = ", ".join(f"{e:.5f}" for e in fp.eigenvalues)
        print(
            f"  z = {fp.z:.6f} m, theta = {fp.theta:+.6f} rad, eigenvalues [{eig}]"
            f" -> {'stable' if fp.stable else 'unstable'};"
            f" step {fp.metrics.step_length:.3f} m in {fp.metrics.step_time:.3f} s,"
            f" {fp.metrics.mean_speed:.3f} m/s"
        )
    fp = next((f for f in fps if f.stable), None)
    if fp is None:
        print("no stable walking cycle")
        return 1

    run = simulate(params, vlo_state(params, fp.z, fp.theta), steps=args.steps)
    drift = np.max(np.abs(run.energy - params.E))
    print(
        f"simulated {len(run.steps)} steps ({run.outcome.value}) in {run.t[-1]:.3f} s,"
        f" max energy drift {drift:.2e} J"
    )

    pts, outcome = poincare_iterates(params, fp.u + np.array([0.0, 0.05]), 40)
    dist = np.linalg.norm(pts - fp.u, axis=1)
    print(
        f"VLO iterates from theta + 0.05 rad: distance {dist[0]:.3e} -> {dist[-1]:.3e}"
        f" after {len(pts) - 1} steps ({outcome.value})"
    )

    # energy-controlled SLIP, eq. (16)-(17): start 10 J low, E follows E_d - 10 exp(-k_E t)
    low = SlipParams(alpha=args.alpha, E=args.energy - 10.0, k=args.k)
    control = EnergyControl(k_E=5.0, E_d=params.E)
    ctl = simulate(low, vlo_state(low, fp.z, 0.0), steps=4, energy_control=control)
    expected = params.E - 10.0 * np.exp(-control.k_E * ctl.t)
    print(
        f"energy control k_E = {control.k_E:g} 1/s: E(0) = {ctl.energy[0]:.2f} J,"
        f" E({ctl.t[-1]:.2f} s) = {ctl.energy[-1]:.4f} J, max |E - E_d - (E0 - E_d)"
        f" exp(-k_E t)| = {np.max(np.abs(ctl.energy - expected)):.2e} J ({ctl.outcome.value})"
    )

    if args.plot:
        from wbc.apps.slip_figures import write_figures

        for path in write_figures(params, fps, args.plot, steps=min(args.steps, 8)):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
