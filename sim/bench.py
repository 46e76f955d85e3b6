"""Plant benchmark: wall time of the hybrid simulator under simple PD controllers.

Two scenarios at the paper's 0.1 ms control period, `sim_seconds` of simulated time:

* ``hold``: single support, PD + gravity compensation holding a crouched posture;
* ``stepping``: `SteppingPD`, a scripted joint-space stepping motion (swing foot
  lifted and driven below the ground ahead, so it strikes; a short double support;
  requested take-off and leg relabelling; repeat), so impacts and mode switches
  are part of the cost.

The controller's own time is measured separately, so ``plant_us_per_period`` is the
simulator's cost alone. Run ``python -m wbc.sim.bench`` or call
`simulator_benchmark` (used by ``wbc bench``).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
import pinocchio as pin

from wbc import checks
from wbc.sim.biped import Biped
from wbc.sim.biped_model import NQ, from_segment_angles
from wbc.sim.hybrid import HybridSimulator
from wbc.sim.hybrid_types import EventKind
from wbc.sim.interface import ControlOutput, Mode, SimState
from wbc.sim.loop import ClosedLoop

__all__ = ["HOLD_POSTURE", "WALK_POSTURE", "HoldPD", "SteppingPD", "simulator_benchmark"]

_HALF_PI = math.pi / 2
#: crouched single-support posture with the swing foot lifted (segment angles offsets)
HOLD_POSTURE = from_segment_angles(
    np.pi * np.array([0.5, 0.5, 1.5, 1.5, 0.5]) + np.array([-0.1, 0.15, 0.3, 0.0, 0.0])
)
#: start of `SteppingPD`: deep crouch, swing foot behind and just above the ground
WALK_POSTURE = from_segment_angles(
    np.pi * np.array([0.5, 0.5, 1.5, 1.5, 0.5]) + np.array([-0.4, 0.45, -0.3, -0.6, 0.0])
)


class HoldPD:
    """tau = g(q) - Kp (q - q_ref) - Kd qd: PD with gravity compensation [N m].

    Args:
        q_ref: posture to hold [rad].
        kp: stiffness [N m/rad]; kd: damping [N m s/rad].
        biped: the controller's own model (its Data is not the simulator's).
    """

    def __init__(
        self, q_ref: np.ndarray, kp: float = 400.0, kd: float = 40.0, biped: Biped | None = None
    ):
        self.q_ref = checks.array("q_ref", q_ref, (NQ,)).copy()
        self.kp, self.kd = checks.positive("kp", kp), checks.nonnegative("kd", kd)
        self.biped = biped if biped is not None else Biped()

    def torque(self, q: np.ndarray, v: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        g = pin.computeGeneralizedGravity(self.biped.model, self.biped.data, q)
        return g - self.kp * (q - q_ref) - self.kd * v

    def __call__(self, t: float, state: SimState) -> np.ndarray:
        return self.torque(state.q, state.v, self.q_ref)


class SteppingPD(HoldPD):
    """A scripted stepping motion in joint space (no balance: the model is fixed-base).

    Single support, over `swing_time`: the stance leg crouches (knee to 0.95 rad) and
    leans forward; the swing foot follows a lifted straight line to a point `step`
    ahead of the hip and `depth` under the ground, joint targets by the closed-form
    leg IK, so it strikes the ground before the end. Double support: hold the
    touchdown posture for `double_time`, then request take-off.

    Args:
        step: horizontal target of the swing foot ahead of the hip [m].
        depth: how far under the ground the foot is aimed [m].
        lift: height of the lift arc [m].
        swing_time, double_time: phase durations [s].
        kp, kd, biped: as in `HoldPD`.
    """

    def __init__(
        self,
        step: float = 0.22,
        depth: float = 0.03,
        lift: float = 0.08,
        swing_time: float = 0.4,
        double_time: float = 0.06,
        kp: float = 800.0,
        kd: float = 80.0,
        biped: Biped | None = None,
    ):
        super().__init__(WALK_POSTURE, kp, kd, biped)
        self.step, self.depth = checks.finite("step", step), checks.finite("depth", depth)
        self.lift = checks.nonnegative("lift", lift, "[m]")
        self.swing_time = checks.positive("swing_time", swing_time, "[s]")
        self.double_time = checks.positive("double_time", double_time, "[s]")
        self._phase: tuple | None = None
        self._foot_id = self.biped.frame_ids["swing_foot"]
        self._hip_id = self.biped.frame_ids["hip"]

    def __call__(self, t: float, state: SimState) -> ControlOutput:
        fast, q = self.biped.fast, state.q  # unchecked: the plant's state is well-formed
        phase = (state.mode, state.step, state.stance_foot[0])
        if phase != self._phase:  # a new phase: remember where it started
            self._phase, self._t0, self._q0 = phase, t, q.copy()
            self._foot0 = fast.point(self._foot_id, q)
        elapsed = t - self._t0
        if state.mode is Mode.DOUBLE:
            tau = self.torque(q, state.v, self._q0)
            return ControlOutput(tau, request_takeoff=elapsed >= self.double_time)
        r = min(1.0, elapsed / self.swing_time)
        q_ref = self._q0.copy()
        q_ref[0] += r * ((_HALF_PI - 0.55) - q_ref[0])
        q_ref[1] += r * (0.95 - q_ref[1])
        q_ref[4] = _HALF_PI - q_ref[0] - q_ref[1]  # trunk upright
        hip_x = fast.point(self._hip_id, q_ref)[0]
        target = np.array([hip_x + self.step, -self.depth])
        foot = self._foot0 + r * (target - self._foot0)
        lift = self.lift * math.sin(math.pi * r)
        fast.front_leg_ik(q_ref, float(foot[0]), float(foot[1]) + lift)  # clipped if out of reach
        return ControlOutput(self.torque(q, state.v, q_ref))


class _Timed:
    """Wraps a controller and accumulates its wall time [s]."""

    def __init__(self, controller):
        self.controller, self.seconds = controller, 0.0

    def __call__(self, t: float, state: SimState):
        t0 = time.perf_counter()
        out = self.controller(t, state)
        self.seconds += time.perf_counter() - t0
        return out


def _measure(controller, q0: np.ndarray, sim_seconds: float) -> dict:
    timed = _Timed(controller)
    loop = ClosedLoop(timed, HybridSimulator())
    t0, c0 = time.perf_counter(), time.process_time()
    log = loop.run(SimState(q=q0, v=np.zeros(NQ)), sim_seconds)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    periods = len(log) - 1
    return {
        "outcome": log.outcome.name,
        "sim_seconds": float(log.t[-1] - log.t[0]),
        "wall_seconds": wall,
        "real_time_factor": float(log.t[-1] - log.t[0]) / wall,
        "control_periods": periods,
        "us_per_period": 1e6 * wall / periods,
        "cpu_us_per_period": 1e6 * cpu / periods,  # this process only: robust to a busy machine
        "controller_us_per_period": 1e6 * timed.seconds / periods,
        "plant_us_per_period": 1e6 * (wall - timed.seconds) / periods,
        # what the plant alone would run at: sim time / its share of the wall time
        "plant_real_time_factor": float(log.t[-1] - log.t[0]) / (wall - timed.seconds),
        "impacts": len(log.events_of(EventKind.TOUCHDOWN)),
        "takeoffs": len(log.events_of(EventKind.TAKEOFF)),
        "double_support_fraction": float(np.mean(log.mode == Mode.DOUBLE)),
    }


def simulator_benchmark(sim_seconds: float = 10.0) -> dict:
    """Time `sim_seconds` of simulation in the ``hold`` and ``stepping`` scenarios.

    Args:
        sim_seconds: simulated time per scenario [s].

    Returns:
        ``{"control_period": [s], "hold": {...}, "stepping": {...}}``; each scenario
        gives outcome, wall_seconds, real_time_factor (sim time / wall time),
        plant_real_time_factor (sim time / the wall time outside the controller),
        us_per_period (wall: total, controller, plant; and the process's CPU time),
        impacts, takeoffs and the double-support fraction.
    """
    sim_seconds = checks.positive("sim_seconds", sim_seconds, "[s]")
    return {
        "control_period": HybridSimulator().config.control_period,
        "hold": _measure(HoldPD(HOLD_POSTURE), HOLD_POSTURE, sim_seconds),
        "stepping": _measure(SteppingPD(), WALK_POSTURE, sim_seconds),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-seconds", type=float, default=10.0, help="per scenario [s]")
    args = parser.parse_args(argv)
    print(json.dumps(simulator_benchmark(args.sim_seconds), indent=2))


if __name__ == "__main__":
    main()
