"""Shift a standing humanoid's centre of mass 5 cm sideways on its two soles' surface contacts.

What it shows: wbc's QP solvers on a floating-base humanoid in 3-D, closed loop on
`wbc.sim.rigid3d`'s `FloatingBasePlant` (pinocchio's constraint dynamics, each sole
welded as a rigid 6-D contact, semi-implicit Euler), plant and controller at 1 ms.
Talos starts at rest, half sitting on both feet; its CoM target moves 5 cm along the
world y axis (towards the left foot) on a minimum-jerk profile over the first 3/4 of
`--duration` (1.5 s of the default 2 s), at rest at both ends, then holds; the CoM
error is measured at the end. Each sole is a `SurfaceContact` (`TALOS_SOLE`, 0.20 x
0.13 m, mu 0.3, TSID's Talos values): four corner forces in the controller, one 6-D
wrench at the plant. The controller's soles are 0.9 x the plant's (`SOLE_MARGIN`): the
plant's wrench differs from the planned one by its Baumgarte correction of the Euler
step's foot drift (7e-5 of a CoP ratio in a 1 s run), and the plant refuses a CoP ratio
above 1, so a CoP planned on the controller's sole edge must stay inside the plant's.
The stack:

* a `ComTask` at level 0 (kp 100 1/s^2, kd 20 1/s), the profile's velocity and
  acceleration as feed-forward;
* a `PostureTask` of the 32 joints towards half sitting at level 1 (kp 25, kd 10;
  weight 1e-4 in `wqp`), which takes the redundant directions (arms, torso, head);
* a `TorqueTask` (torque regularization, W = I) at level 2 (weight 1e-6 in `wqp`);
* constraints: `FrictionCone` (the inscribed pyramid at each corner, so each foot's net
  force lies in its Coulomb cone), `NormalForce(20)` (each corner's f_n >= 0, which
  keeps the CoP on the sole, the surface contacts' CoP limit; each foot's total >= 20
  N, so neither foot unloads), `TorqueLimit` from the URDF's effortLimit and
  `JointLimits(dt=0.01)` (the URDF's position and velocity limits). The solvers'
  default contact-force term (weight 1e-5) makes the split between the feet unique.

`wqp` and `hqp` apply. `fl` and `nullspace` need full actuation (na = nv) and refuse
the floating base (na = 32, nv = 38): the run reports their `WbcError` as its outcome,
no step taken. The plant refuses a step its rigid contacts cannot make (a foot pulling
on the ground, tipping over a sole edge or slipping): the run stops there and says so.

Output: the CoM error at the end [m]; the largest foot drift (a sole frame's distance
from where it was welded [m]) and rotation [rad]; the largest dynamics residual at the
plant, |M a + h - S tau - sum J_i^T f_i|_inf (pinocchio's constraint dynamics checked
by a separate crba / nonLinearEffects sweep), and in the controller,
|M qdd + h - S tau - Jc^T lambda|_inf (the solution's own), both divided by the robot's
weight m g; the
largest difference between a foot's planned and realized force [N]; the largest
friction ratio |f_t| / (mu f_n) and CoP ratio max(|cop_x| / (L/2), |cop_y| / (W/2)) of
a foot at the plant (1 = on the Coulomb cone or the sole's edge; over the steps it
integrated, a refused step's figures are in the outcome); each foot's normal
force at the first step and at the end [N]; the largest |tau| / limit; the median
controller tick (model update + solve, [us]); the outcome ("ok", the solver's exact
error, or the plant's refusal). Plant figures are null when no step was taken.

Run: ``python examples/humanoid_balance.py --robot talos --solver wqp|hqp
[--duration 2] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from dataclasses import dataclass

import numpy as np

from wbc.constraints import FrictionCone, JointLimits, NormalForce, TorqueLimit
from wbc.contacts import SurfaceContact
from wbc.exceptions import ConstraintIgnoredWarning, WbcError
from wbc.robots import TALOS_SOLE, load_robot, reference_configuration
from wbc.sim.rigid3d import FloatingBasePlant, Outcome
from wbc.solvers import available_solvers, get_solver
from wbc.stack import Stack
from wbc.tasks.generic import ComTask, PostureTask, TorqueTask

DT = 1e-3  #: plant and controller period [s]
SHIFT_FRACTION = 0.75  #: the CoM moves over this fraction of the run (1.5 s of 2 s)
#: the controller's sole is this fraction of the plant's, in length and width (module
#: docstring)
SOLE_MARGIN = 0.9


@dataclass(frozen=True)
class Balance:
    """A humanoid's feet and the CoM shift asked of it."""

    soles: tuple[str, ...]  #: the sole frames (surface contacts)
    sole: tuple[float, float]  #: sole (length, width) [m]
    mu: float  #: friction coefficient
    shift: tuple[float, float, float]  #: CoM target - start CoM, world [m]


ROBOTS = {
    # TSID's Talos demos' sole and mu (exercizes/talos_conf.py: mu = 0.3)
    "talos": Balance(("left_sole_link", "right_sole_link"), TALOS_SOLE, 0.3, (0.0, 0.05, 0.0)),
}
#: the least total normal force of a foot [N] (both feet stay loaded)
MIN_FORCE = 20.0


def min_jerk(t: float, T: float) -> tuple[float, float, float]:
    """s, ds/dt, d2s/dt2 of the minimum-jerk profile from 0 to 1 over [0, T]."""
    x = min(max(t / T, 0.0), 1.0)
    s = x**3 * (10 - 15 * x + 6 * x**2)
    ds = 30 * x**2 * (1 - x) ** 2 / T
    dds = 60 * x * (1 - x) * (1 - 2 * x) / T**2
    return s, ds, dds


def build_stack(robot, solver: str, q0: np.ndarray, com0: np.ndarray) -> tuple[Stack, ComTask]:
    """The module docstring's stack (weights for wqp, levels for hqp)."""
    na = robot.nv - 6
    joints = list(range(6, robot.nv))
    com = ComTask("com", kp=100.0, kd=20.0, target=com0)
    posture = PostureTask(
        "posture", joints=joints, q_indices=[j + 1 for j in joints], target=q0[7:],
        kp=25.0, kd=10.0,
    )  # fmt: skip
    torque = TorqueTask("torque", weights=1.0, na=na)
    stack = Stack().add(com, level=0)
    if solver == "wqp":
        stack.add(posture, level=1, weight=1e-4).add(torque, level=2, weight=1e-6)
    else:
        stack.add(posture, level=1).add(torque, level=2)
    stack.constrain(FrictionCone())  # each contact's own mu, inscribed pyramid
    stack.constrain(NormalForce(MIN_FORCE))
    stack.constrain(TorqueLimit(np.asarray(robot.model.effortLimit)[6:]))
    stack.constrain(JointLimits(dt=0.01))
    return stack, com


def balance(robot_name: str, solver_name: str, duration: float = 2.0) -> dict:
    """One closed-loop CoM shift (module docstring); the summary as a JSON-ready dict."""
    spec = ROBOTS[robot_name]
    length, width = spec.sole
    contacts = [SurfaceContact(f, length, width, mu=spec.mu) for f in spec.soles]
    robot = load_robot(robot_name, contacts=[
        SurfaceContact(f, SOLE_MARGIN * length, SOLE_MARGIN * width, mu=spec.mu)
        for f in spec.soles
    ])  # fmt: skip
    model = robot.model
    q0 = reference_configuration(robot)
    nv = robot.nv
    com0 = np.array(robot.update(q0, np.zeros(nv)).com)
    shift = np.array(spec.shift)
    com1 = com0 + shift
    T = SHIFT_FRACTION * duration

    stack, com = build_stack(robot, solver_name, q0, com0)
    solver = get_solver(solver_name)
    plant = FloatingBasePlant(model, contacts, dt=DT)
    plant.establish(q0)
    weight = robot.mass * float(np.linalg.norm(robot.gravity))  # m g [N]
    effort = np.asarray(model.effortLimit)[6:]
    q, v = q0.copy(), np.zeros(nv)
    ticks: list[float] = []
    outcome, split0, split = "ok", None, None
    drift = rotation = residual = friction = cop = ctrl_residual = mismatch = torque = 0.0
    n = max(1, round(duration / DT))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        for k in range(n):
            s, ds, dds = min_jerk(k * DT, T)
            com.target, com.target_vel, com.target_acc = com0 + s * shift, ds * shift, dds * shift
            t0 = time.perf_counter()
            try:
                state = robot.update(q, v, t=k * DT)
                sol = solver.solve(stack, state)
            except WbcError as err:
                outcome = f"{type(err).__name__}: {err}"
                break
            ticks.append(time.perf_counter() - t0)
            # the controller's own dynamics: M qdd + h - S tau - Jc^T lambda
            lam = sol.x[nv + state.na :]
            res = state.M @ sol.qdd + state.h - state.actuation @ sol.tau - state.Jc.T @ lam
            ctrl_residual = max(ctrl_residual, float(np.abs(res).max()) / weight)
            torque = max(torque, float(np.max(np.abs(sol.tau) / effort)))
            step = plant.step(q, v, sol.tau)
            reports = step.contacts
            planned = {name: w.force for name, w in sol.wrenches.items()}  # none: 0
            mismatch = max(mismatch, *(
                float(np.abs(r.force - planned.get(r.frame, 0.0)).max()) for r in reports
            ))  # fmt: skip
            drift = max(drift, *(r.slip for r in reports))
            rotation = max(rotation, *(r.slip_angle for r in reports))
            residual = max(residual, step.residual / weight)
            if step.outcome is not Outcome.OK:
                worst = ", ".join(
                    f"{r.frame}: f_n {r.normal_force:.1f} N, friction ratio "
                    f"{r.friction_ratio:.3f}, CoP ratio {r.cop_ratio:.3f}"
                    for r in reports
                )
                outcome = f"plant: {step.outcome.value} at t = {k * DT:.3f} s ({worst})"
                break
            friction = max(friction, *(r.friction_ratio for r in reports))
            cop = max(cop, *(r.cop_ratio for r in reports))
            split = {r.frame: r.normal_force for r in reports}
            if split0 is None:
                split0 = split
            q, v = step.q, step.v
    caught = sorted({str(w.message) for w in seen if w.category is ConstraintIgnoredWarning})
    for w in seen:  # anything else is the user's to see
        if w.category is not ConstraintIgnoredWarning:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    end = robot.update(q, v)

    def plant_figure(x: float) -> float | None:
        return x if ticks else None  # no tick solved: the plant never stepped

    return {
        "robot": robot_name,
        "solver": solver_name,
        "duration": duration,
        "shift_time": T,
        "com_shift": shift.tolist(),
        "com_error": float(np.linalg.norm(end.com - com1)),
        "max_foot_drift": plant_figure(drift),
        "max_foot_rotation": plant_figure(rotation),
        "max_dynamics_residual": plant_figure(residual),
        "max_controller_residual": plant_figure(ctrl_residual),
        "max_force_mismatch": plant_figure(mismatch),
        "max_friction_ratio": plant_figure(friction),
        "max_cop_ratio": plant_figure(cop),
        "force_split": split0,
        "force_split_end": split,
        "max_torque_ratio": plant_figure(torque),
        "weight": weight,
        "mu": spec.mu,
        "median_tick_us": float(np.median(ticks) * 1e6) if ticks else None,
        "steps": len(ticks),
        "warnings": caught,
        "outcome": outcome,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", choices=sorted(ROBOTS), default="talos")
    parser.add_argument("--solver", choices=available_solvers(), default="wqp")
    parser.add_argument("--duration", type=float, default=2.0, help="run time [s]")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if not 0.0 < args.duration <= 60.0:
        parser.error(f"--duration must be in (0, 60] s, got {args.duration}")
    out = balance(args.robot, args.solver, args.duration)
    if args.json:
        print(json.dumps(out))
    else:
        for w in out["warnings"]:
            print(f"warning: {w}", file=sys.stderr)

        def num(key: str, form: str) -> str:
            return "-" if out[key] is None else format(out[key], form)

        def feet(key: str) -> str:
            split = out[key]
            return ", ".join(f"{k} {f:.1f}" for k, f in split.items()) if split else "-"

        print(
            f"{out['robot']} / {out['solver']}: the CoM moved "
            f"{np.linalg.norm(out['com_shift']):.2f} m sideways in {out['shift_time']:g} s, "
            f"run {out['duration']:g} s\n"
            f"  CoM error at the end   {out['com_error']:.2e} m\n"
            f"  max foot drift         {num('max_foot_drift', '.2e')} m, "
            f"{num('max_foot_rotation', '.2e')} rad\n"
            f"  max dynamics residual  {num('max_dynamics_residual', '.2e')} at the plant, "
            f"{num('max_controller_residual', '.2e')} in the controller (of m g)\n"
            f"  max force mismatch     {num('max_force_mismatch', '.2e')} N (planned vs "
            f"realized)\n"
            f"  max friction ratio     {num('max_friction_ratio', '.3f')} (mu {out['mu']:g})\n"
            f"  max CoP ratio          {num('max_cop_ratio', '.3f')}\n"
            f"  normal forces, start   {feet('force_split')} N\n"
            f"  normal forces, end     {feet('force_split_end')} N (weight "
            f"{out['weight']:.1f} N)\n"
            f"  max |tau| / limit      {num('max_torque_ratio', '.3f')}\n"
            f"  median tick            {num('median_tick_us', '.1f')} us (model update + "
            f"solve, {out['steps']} ticks)\n"
            f"  outcome                {out['outcome']}"
        )
    return 0 if out["outcome"] == "ok" else 1


if __name__ == "__main__":
    raise SystemExit(main())
