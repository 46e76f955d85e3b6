"""Reach an SE(3) target with a 3-D arm (UR5 or Panda) under its torque and joint limits.

What it shows: wbc's solvers on a real arm in 3-D, closed loop on `wbc.sim.rigid3d`'s
`FixedBasePlant` (pin.aba, semi-implicit Euler), plant and controller at 1 ms. The end
effector (`load_robot`'s tracked frame) moves from its start pose to a target 0.30 m
and 0.6 rad away along the SE(3) geodesic T(t) = T0 exp(s(t) log6(T0^-1 T1)), s a
minimum-jerk profile over `--duration` s, at rest at both ends; the run lasts that
long and the errors are measured at its end. The stack:

* a `PoseTask` on the end effector (local axes, log6 error) at level 0, tracking the
  reference's twist and its rate as feed-forward (acceleration form, kp 400 1/s^2, kd
  40 1/s; force form for `nullspace`, gains scaled by the robot's task-space inertia);
* a `PostureTask` towards the start configuration at level 1 (weight 1e-3 in `wqp`),
  which takes the redundant directions (the Panda's seventh joint and its fingers);
* `TorqueLimit` from the URDF's effortLimit and `JointLimits(dt=0.01)` (the URDF's
  position and velocity limits).

`wqp` and `hqp` enforce the limits. `fl` and `nullspace` cannot: they warn
(`ConstraintIgnoredWarning`) and the run reports the largest |tau| / limit they reach
(their torques are applied unclipped). `fl` needs a square stack, so it gets the pose
task alone (6 rows: the UR5; on the 9-DoF Panda it refuses, and the run reports that
error). `nullspace` compensates no dynamics, so gravity enters as an unprojected level
of the CoM's weight (`ComTask(gravity_compensation=True)`, J_com^T m g = g(q)).

Output: the errors at the end (position [m], orientation [rad]), the largest torque
ratio, how far the joints went past their limits, the median controller tick (model
update + solve, [us]) and the outcome ("ok", or the solver's exact error).

Run: ``python examples/arm_reach.py --robot ur5|panda --solver fl|nullspace|wqp|hqp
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
import pinocchio as pin

from wbc.constraints import JointLimits, TorqueLimit
from wbc.exceptions import ConstraintIgnoredWarning, WbcError
from wbc.robots import load_robot, reference_configuration
from wbc.sim.rigid3d import FixedBasePlant
from wbc.solvers import available_solvers, get_solver
from wbc.stack import Stack
from wbc.tasks.generic import ComTask, PostureTask
from wbc.tasks.pose import PoseTask

DT = 1e-3  #: plant and controller period [s]


@dataclass(frozen=True)
class Reach:
    """A robot's start configuration and its target relative to the start pose."""

    q0: tuple[float, ...]  #: start configuration [rad, m]
    shift: tuple[float, float, float]  #: target position - start position, world [m]
    axis: tuple[float, float, float]  #: rotation axis of the target, end-effector axes
    angle: float  #: rotation angle [rad]


REACHES = {
    # the UR5's zero configuration is singular (the arm stretched out): start bent
    "ur5": Reach((0.0, -1.2, 1.6, -1.9, -1.57, 0.0), (0.12, 0.2, 0.18), (1.0, 1.0, 0.0), 0.6),
    # the Panda's ready pose with the fingers half open (away from their limit 0)
    "panda": Reach(
        (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398, 0.02, 0.02),
        (0.15, -0.2, 0.15),
        (0.0, 1.0, 1.0),
        0.6,
    ),
}


def min_jerk(t: float, T: float) -> tuple[float, float, float]:
    """s, ds/dt, d2s/dt2 of the minimum-jerk profile from 0 to 1 over [0, T]."""
    x = min(max(t / T, 0.0), 1.0)
    s = x**3 * (10 - 15 * x + 6 * x**2)
    ds = 30 * x**2 * (1 - x) ** 2 / T
    dds = 60 * x * (1 - x) * (1 - 2 * x) / T**2
    return s, ds, dds


def build_stack(
    robot, solver: str, q0: np.ndarray, frame: str, effort: np.ndarray
) -> tuple[Stack, PoseTask]:
    """The module docstring's stack for `solver` (force-form gains for nullspace)."""
    nv = robot.nv
    state = robot.update(q0, np.zeros(nv))
    J = state.frame(frame).J
    # task-space inertia at the start, to scale the force-form (nullspace) gains
    lam = np.linalg.inv(J @ np.linalg.solve(state.M, J.T))
    m_lin, m_ang = float(np.mean(np.diag(lam)[:3])), float(np.mean(np.diag(lam)[3:]))
    kp, kd = 400.0, 40.0
    pose = PoseTask(
        "reach", frame=frame, reference_frame="local", kp=kp, kd=kd,
        force_kp=[kp * m_lin] * 3 + [kp * m_ang] * 3,
        force_kd=[kd * m_lin] * 3 + [kd * m_ang] * 3,
    )  # fmt: skip
    M_diag = np.diag(state.M)
    posture = PostureTask(
        "posture", target=q0, kp=25.0, kd=10.0, force_kp=25.0 * M_diag, force_kd=10.0 * M_diag
    )
    stack = Stack()
    if solver == "fl":
        stack.add(pose, level=0)  # a square stack: the pose alone
    elif solver == "nullspace":
        weight = ComTask("gravity", gravity_compensation=True)  # J_com^T (-m g) = g(q)
        stack.add(weight, level=0, projected=False)
        stack.add(pose, level=1).add(posture, level=2)
    else:
        stack.add(pose, level=0).add(posture, level=1, weight=1e-3)
    stack.constrain(TorqueLimit(effort))
    stack.constrain(JointLimits(dt=0.01))
    return stack, pose


def reach(
    robot_name: str, solver_name: str, duration: float = 2.0, effort_scale: float = 1.0
) -> dict:
    """One closed-loop reach (module docstring); the summary as a JSON-ready dict.
    `effort_scale` scales the URDF's torque limits (< 1 makes them bind)."""
    spec = REACHES[robot_name]
    robot = load_robot(robot_name)
    model = robot.model
    frame = robot.frame_names[0]
    q0 = np.array(spec.q0)
    assert q0.shape == reference_configuration(robot).shape, "REACHES' q0 has the wrong size"
    start = robot.update(q0, np.zeros(robot.nv)).frame(frame)
    T0 = pin.SE3(np.array(start.rot), np.array(start.pos))
    axis = np.array(spec.axis) / np.linalg.norm(spec.axis)
    T1 = pin.SE3(T0.rotation @ pin.exp3(spec.angle * axis), T0.translation + spec.shift)
    xi = pin.log6(T0.inverse() * T1).vector  # the geodesic's twist, end-effector axes

    effort = effort_scale * np.array(model.effortLimit)
    stack, pose = build_stack(robot, solver_name, q0, frame, effort)
    solver = get_solver(solver_name)
    plant = FixedBasePlant(model, dt=DT)
    lower, upper = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    q, v = q0.copy(), np.zeros(robot.nv)
    ticks, ratio, outcome, caught = [], 0.0, "ok", []
    margin = float(np.min(np.minimum(q - lower, upper - q)))
    n = max(1, round(duration / DT))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        for k in range(n):
            s, ds, dds = min_jerk(k * DT, duration)
            pose.target = T0 * pin.exp6(s * xi)
            pose.target_vel, pose.target_acc = ds * xi, dds * xi
            t0 = time.perf_counter()
            try:
                tau = solver.solve(stack, robot.update(q, v, t=k * DT)).tau
            except WbcError as err:
                outcome = f"{type(err).__name__}: {err}"
                break
            ticks.append(time.perf_counter() - t0)
            ratio = max(ratio, float(np.max(np.abs(tau) / effort)))
            q, v = plant.step(q, v, tau)
            margin = min(margin, float(np.min(np.minimum(q - lower, upper - q))))
    caught = sorted({str(w.message) for w in seen if w.category is ConstraintIgnoredWarning})
    for w in seen:  # anything else is the user's to see
        if w.category is not ConstraintIgnoredWarning:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    end = robot.update(q, v).frame(frame)
    return {
        "robot": robot_name,
        "solver": solver_name,
        "duration": duration,
        "target_distance": float(np.linalg.norm(T1.translation - T0.translation)),
        "target_angle": float(np.linalg.norm(pin.log3(T0.rotation.T @ T1.rotation))),
        "position_error": float(np.linalg.norm(end.pos - T1.translation)),
        "orientation_error": float(np.linalg.norm(pin.log3(T1.rotation.T @ end.rot))),
        "max_torque_ratio": ratio,
        "effort_scale": effort_scale,
        "joint_limit_margin": margin,
        "median_tick_us": float(np.median(ticks) * 1e6) if ticks else None,
        "steps": len(ticks),
        "warnings": caught,
        "outcome": outcome,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", choices=sorted(REACHES), default="ur5")
    parser.add_argument("--solver", choices=available_solvers(), default="wqp")
    parser.add_argument("--duration", type=float, default=2.0, help="reach time [s]")
    parser.add_argument(
        "--effort-scale", type=float, default=1.0, help="torque limits = this x the URDF's"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if not 0.0 < args.duration <= 60.0:
        parser.error(f"--duration must be in (0, 60] s, got {args.duration}")
    if not 0.0 < args.effort_scale <= 10.0:
        parser.error(f"--effort-scale must be in (0, 10], got {args.effort_scale}")
    out = reach(args.robot, args.solver, args.duration, args.effort_scale)
    if args.json:
        print(json.dumps(out))
    else:
        for w in out["warnings"]:
            print(f"warning: {w}", file=sys.stderr)
        print(
            f"{out['robot']} / {out['solver']}: target {out['target_distance']:.2f} m, "
            f"{out['target_angle']:.2f} rad away, reached in {out['duration']:g} s\n"
            f"  position error    {out['position_error']:.2e} m\n"
            f"  orientation error {out['orientation_error']:.2e} rad\n"
            f"  max |tau| / limit {out['max_torque_ratio']:.3f}\n"
            f"  joint limit margin {out['joint_limit_margin']:.3f} rad (< 0: exceeded)\n"
            f"  median tick       {out['median_tick_us'] or float('nan'):.1f} us "
            f"(model update + solve, {out['steps']} ticks)\n"
            f"  outcome           {out['outcome']}"
        )
    return 0 if out["outcome"] == "ok" else 1


if __name__ == "__main__":
    raise SystemExit(main())
