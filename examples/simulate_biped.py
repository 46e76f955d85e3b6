"""Simulate the 5-link biped (paper Sec. II-B) through impacts under a scripted PD controller.

What it shows: the hybrid simulator's modes and events. A joint-space PD stepping
motion (`wbc.sim.bench.SteppingPD`, no balance control: the model is fixed at the
stance foot) swings the free foot into the ground ahead; the touchdown is an
inelastic impact (eq. (5)) that loses the kinetic energy of eq. (6); the double
support holds both feet (eq. (7)-(11)); the controller then requests take-off and
the legs are relabelled. The script prints every event and the energy balance:
the change of total energy equals the work of the torques minus the impact losses.

Run: ``python examples/simulate_biped.py --duration 1.5 [--save run.npz]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from wbc.sim.bench import WALK_POSTURE, SteppingPD
from wbc.sim.hybrid import EventKind, HybridSimulator, SimConfig, SimState
from wbc.sim.loop import ClosedLoop


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.5, help="simulated time [s]")
    parser.add_argument(
        "--method", choices=("kkt", "gamma"), default="kkt", help="double-support dynamics"
    )
    parser.add_argument("--save", default=None, help="write the log to this .npz file")
    args = parser.parse_args(argv)

    sim = HybridSimulator(config=SimConfig(double_support=args.method))
    log = ClosedLoop(SteppingPD(), sim).run(SimState(q=WALK_POSTURE, v=np.zeros(5)), args.duration)

    print(f"outcome: {log.outcome.name} at t = {log.t[-1]:.4f} s, {len(log)} samples")
    for e in log.events:
        if e.kind is EventKind.TOUCHDOWN:
            d = e.details
            print(
                f"  {e.t:8.5f} s  touchdown #{d['step']} at x = {d['foot'][0]:+.3f} m, "
                f"foot velocity {np.round(d['foot_velocity'], 3).tolist()} m/s, "
                f"impact loss {d['energy_loss']:.4f} J"
            )
        elif e.kind is EventKind.TAKEOFF:
            x = e.details["stance_foot"][0]
            print(f"  {e.t:8.5f} s  take-off ({e.details['reason']}), stance foot x = {x:+.3f} m")
        else:
            print(f"  {e.t:8.5f} s  {e.kind.value} {e.details}")

    # Energy balance per control period: with the torque held, its work is exactly
    # tau_k . (q_k+1 - q_k). Periods with a take-off are left out: relabelling changes
    # the coordinates there (the physical state, and so the energy, is continuous).
    energy = log.total_energy
    work = np.sum(log.tau[:-1] * np.diff(log.q, axis=0), axis=1)
    keep = np.ones(len(work), bool)
    for e in log.events_of(EventKind.TAKEOFF):
        keep[np.searchsorted(log.t, e.t) - 1] = False
    losses = sum(e.details["energy_loss"] for e in log.events_of(EventKind.TOUCHDOWN))
    error = float(np.sum((np.diff(energy) - work)[keep])) + losses
    print(f"total energy: {energy[0]:.4f} J -> {energy[-1]:.4f} J")
    print(
        f"work of the torques {work[keep].sum():+.4f} J, impact losses {losses:.4f} J, "
        f"balance error {error:+.2e} J"
    )
    if args.save:
        print(f"log written to {log.save(args.save)}")


if __name__ == "__main__":
    main()
