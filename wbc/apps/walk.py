"""One closed-loop walking run of the biped on the SLIP template, and its summary.

`walk` wires the plant (`wbc.sim.hybrid`), the walking controller
(`wbc.tasks.walking`) and the gait analysis (`wbc.sim.gait`) together, prints a
progress line per step, and returns a `WalkResult` whose `summary()` is the JSON
object of ``wbc walk --json``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from wbc import checks
from wbc.exceptions import InvalidParameterError
from wbc.sim.biped import Biped, BipedParams
from wbc.sim.gait import StepMetrics, converged_fixed_point, step_metrics
from wbc.sim.hybrid import Event, EventKind, HybridSimulator, Mode, Outcome, SimConfig, SimLog
from wbc.sim.loop import ClosedLoop, Controller
from wbc.tasks.walking import SlipGait, WalkingController, WalkingParams, initial_state, slip_gait


@dataclass
class WalkResult:
    """A finished run: the plant's log, the controller's log, the per-step metrics."""

    params: WalkingParams
    gait: SlipGait
    log: SimLog
    controller_log: dict[str, np.ndarray]
    steps: list[StepMetrics]
    wall_time: float
    biped: BipedParams

    @property
    def outcome(self) -> Outcome:
        return self.log.outcome

    @property
    def sim_time(self) -> float:
        return float(self.log.t[-1] - self.log.t[0])

    @property
    def steps_completed(self) -> int:
        """Touchdowns reached (each one is a step taken)."""
        return len(self.log.events_of(EventKind.TOUCHDOWN))

    def contact_report(self) -> dict:
        """Peak torques, friction use, CoP and normal forces over the run (SI).

        The sample of each touchdown is left out of the force figures: its torque was
        computed for single support and is held over the rest of that control period
        (zero-order hold), so it says nothing about the double-support controller.
        Friction ratio |f_t|/f_n and CoP |tau_ankle|/f_n count samples where the foot
        carries more than 5 % of the weight; `min_normal_force` (< 0: the foot
        pulled) counts every sample.
        """
        log = self.log
        mode = log.mode
        keep = np.ones(len(mode), dtype=bool)
        keep[1:] = ~((mode[1:] == Mode.DOUBLE) & (mode[:-1] == Mode.SINGLE))
        fs, ff, mode = log.stance_force[keep], log.front_force[keep], mode[keep]
        double = mode == Mode.DOUBLE
        # friction use and CoP only where the foot carries load (> 5 % of the weight):
        # near lift-off both forces vanish and their ratios mean nothing
        loaded = 0.05 * self.gait.params.m * self.gait.params.g
        ratios = [np.abs(f[f[:, 1] > loaded, 0]) / f[f[:, 1] > loaded, 1] for f in (fs, ff[double])]
        on = fs[:, 1] > loaded
        cop = np.abs(log.tau[keep, 0][on]) / fs[on, 1]
        return {
            "peak_torque": np.max(np.abs(log.tau), axis=0).tolist(),
            "max_friction_ratio": float(max((r.max() for r in ratios if r.size), default=0.0)),
            "max_cop": float(cop.max()) if cop.size else 0.0,
            "min_normal_force": {
                "stance": float(fs[:, 1].min()),
                "front": float(ff[double, 1].min()) if double.any() else None,
            },
            "max_foot_penetration": self.max_foot_penetration(),
        }

    def max_foot_penetration(self, every: int = 10) -> float:
        """Deepest swing-foot point under the ground [m] (sampled every `every` rows)."""
        b = Biped(self.biped)
        q, foot = self.log.q[::every], self.log.stance_foot[::every]
        heights = [foot[i, 1] + b.swing_foot(q[i])[1] for i in range(len(q))]
        single = self.log.mode[::every] == Mode.SINGLE
        depth = -np.min(np.asarray(heights)[single]) if single.any() else 0.0
        return float(max(depth, 0.0))

    def summary(self) -> dict:
        """The JSON object of ``wbc walk --json`` (module docstring of wbc.commands.walk)."""
        fp = self.gait.fixed_point
        out = {
            "solver": self.params.solver,
            "steps_completed": self.steps_completed,
            "outcome": self.outcome.value if self.outcome is not None else "running",
            "sim_time": self.sim_time,
            "wall_time": self.wall_time,
            "real_time_factor": self.sim_time / self.wall_time if self.wall_time > 0 else None,
            "k_E": self.params.k_E,
            "E_d": self.params.E_d if self.params.E_d is not None else self.gait.params.E,
            "steps": [_step_json(s) for s in self.steps],
            "fixed_point": converged_fixed_point(self.steps),
            "slip_fixed_point": {"z": fp.z, "theta": fp.theta},
            "solve_time_us": _percentiles_us(self.controller_log.get("solve_time")),
        }
        out.update(self.contact_report())
        return out


def _percentiles_us(seconds: np.ndarray | None) -> dict[str, float] | None:
    """Median and p90 of per-tick times [us]; None for a run that ended before its first
    tick was recorded."""
    if seconds is None or len(seconds) == 0:
        return None
    return {
        "median": float(np.median(seconds) * 1e6),
        "p90": float(np.percentile(seconds, 90) * 1e6),
    }


_STEP_KEYS = (
    "step_length",
    "step_time",
    "double_support_time",
    "z_min",
    "z_max",
    "vlo_z",
    "vlo_theta",
    "slip_energy_vlo",
    "robot_energy_vlo",
    "impact_energy_loss",
    "touchdown_leg_angle",
    "touchdown_leg_length",
)


def _step_json(s: StepMetrics) -> dict[str, float]:
    return {k: getattr(s, k) for k in _STEP_KEYS}


def walk(
    params: WalkingParams | None = None,
    steps: int = 10,
    *,
    gait: SlipGait | None = None,
    plant: BipedParams | None = None,
    model: BipedParams | None = None,
    config: SimConfig | None = None,
    forces=(),
    terrain=None,
    progress: Callable[[str], None] | None = None,
    max_time: float | None = None,
    disturbances: Sequence[Callable[[Controller], Controller]] = (),
) -> WalkResult:
    """Walk `steps` steps (VLO to VLO) from the SLIP fixed point.

    Args:
        params: controller settings (solver, gains, k_E, E_d).
        steps: number of complete steps to walk.
        gait: the SLIP gait (computed from Table I when None).
        plant: the simulated robot's parameters; model: the controller's (default: plant).
        config: simulator settings; forces: external pushes; terrain: the ground.
        progress: called with one line per step (default: print to stderr);
            pass ``lambda s: None`` for silence.
        max_time: simulated-time limit [s] (default 1 s per step + 1 s).
        disturbances: controller wrappers applied in order, innermost first, e.g.
            ``[partial(SensorNoise, std_q=1e-3, std_v=1e-2), partial(ControlDelay,
            periods=2)]`` (`wbc.sim.disturbances`); pushes are `forces`, the ground
            is `terrain`.

    Returns:
        The result; a fall or divergence is its `outcome`, never an exception.
    """
    params = WalkingParams() if params is None else params
    plant = BipedParams() if plant is None else plant
    for name, value, cls in (("params", params, WalkingParams), ("plant", plant, BipedParams)):
        if not isinstance(value, cls):
            raise InvalidParameterError(f"{name} must be a {cls.__name__}, got {value!r}")
    if model is not None and not isinstance(model, BipedParams):
        raise InvalidParameterError(f"model must be a BipedParams, got {model!r}")
    steps = int(checks.positive("steps", steps))
    if max_time is not None:
        max_time = checks.positive("max_time", max_time, "[s]")
    for wrap in disturbances:
        if not callable(wrap):
            raise InvalidParameterError(f"disturbances must be callables, got {wrap!r}")
    gait = gait or slip_gait()
    walking = WalkingController(params, gait=gait, biped=model or plant)
    controller = walking
    for wrap in disturbances:
        controller = wrap(controller)
    sim = HybridSimulator(Biped(plant), config=config, terrain=terrain, forces=forces)
    loop = ClosedLoop(controller, sim)
    say = progress or (lambda line: print(line, file=sys.stderr, flush=True))
    t_limit = max_time if max_time is not None else 1.0 + 1.0 * steps
    t0 = time.perf_counter()

    def report(events: list[Event]) -> None:
        for e in events:
            if e.kind is EventKind.TOUCHDOWN:
                say(
                    f"[{params.solver}] step {e.details['step']:3d}  t = {e.t:6.3f} s  "
                    f"x_foot = {e.details['foot'][0]:6.3f} m  "
                    f"impact loss = {e.details['energy_loss']:6.2f} J  "
                    f"wall = {time.perf_counter() - t0:6.1f} s"
                )

    state0 = initial_state(walking)
    log = loop.run(state0, state0.t + t_limit, max_steps=steps + 1, on_events=report)
    wall = time.perf_counter() - t0
    if sim.outcome is not Outcome.OK and sim.outcome is not None:
        say(f"[{params.solver}] stopped: {sim.outcome.value} at t = {log.t[-1]:.3f} s")
    metrics = step_metrics(log, gait.params)[:steps]
    return WalkResult(
        params=params,
        gait=gait,
        log=log,
        controller_log=walking.log.arrays(),
        steps=metrics,
        wall_time=wall,
        biped=plant,
    )
