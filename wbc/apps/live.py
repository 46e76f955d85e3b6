"""Live view of the closed loop in the browser (viser): the robot, its SLIP template, controls.

Three layers, each usable without the next:

* `LiveSettings`: everything the user can change (frozen, validated).
* `LiveSession`: the closed loop, a controller driving a `HybridSimulator`. It is stepped
  by one thread only. Other threads (viser runs GUI callbacks in a thread pool) never
  touch it: they call its command methods (`set`, `push`, `pause`, `step_once`,
  `reset`), which validate in the caller's thread and queue the change; the stepping
  thread applies the queue before every control period, so no setting ever changes in
  the middle of a tick.
* `LiveApp`: the viser server. Its thread runs the loop in real time: per display
  frame (`display_rate`, 30 Hz) it advances the session by speed x elapsed wall time,
  giving up when the frame's compute budget is spent (the readout then says that the
  machine cannot keep up), and moves the scene to the new state. The scene is built
  once; a frame only assigns positions, orientations, scales and colours of existing
  nodes.

When to change what: gains, k_E and E_d apply at the next control period; a new
solver at the next touchdown (the stacks are rebuilt while the swing task is idle)
or on reset; alpha and the walking energy define the SLIP gait and apply on reset.

While the walking controller cannot run (no `wbc.solvers.get_solver` or no
`wbc.tasks.walking.initial_state`) or fails to build, the session drives the robot
with `PostureController` behind the same interface and says so on screen; a failure
while running (a solver error, a fall) stops the run, shows why and waits for Reset.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
import viser

from wbc import checks
from wbc.exceptions import InvalidParameterError, SimulationError, UnknownNameError, WbcError
from wbc.sim.biped import NQ, Biped, BipedParams, segment_angles
from wbc.sim.hybrid import (
    ControlOutput,
    EventKind,
    ExternalForce,
    HybridSimulator,
    Mode,
    SimConfig,
    SimState,
)
from wbc.sim.slip import SlipParams, slip_energy
from wbc.task import PD_GAINS

__all__ = [
    "GAINS",
    "SOLVER_NAMES",
    "LiveApp",
    "LiveSession",
    "LiveSettings",
    "PostureController",
    "Snapshot",
    "build_controller",
    "fallback_controller",
    "walking_available",
]

SOLVER_NAMES = ("fl", "nullspace", "wqp", "hqp")
#: WalkingParams gains shown as sliders: field -> (label, slider max)
GAINS = {
    "swing_kp": ("swing kp [1/s²]", 1000.0),
    "swing_kd": ("swing kd [1/s]", 100.0),
    "trunk_kp": ("trunk kp [1/s²]", 1000.0),
    "trunk_kd": ("trunk kd [1/s]", 100.0),
    "swing_force_kp": ("swing force kp [N/m]", 50000.0),
    "swing_force_kd": ("swing force kd [N s/m]", 10000.0),
    "trunk_force_kp": ("trunk force kp [N m/rad]", 5000.0),
    "trunk_force_kd": ("trunk force kd [N m s/rad]", 500.0),
}
#: simulator log rows kept before `LiveSession` starts a new log (~31 MB)
LOG_ROWS = 100_000
#: settings that define the SLIP gait, applied on reset
GAIT_FIELDS = ("alpha", "energy")
#: fallback posture: crouched (CoM 0.97 m, below the SLIP's l0, so its spring shows),
#: hip above the stance foot, trunk upright, swing foot 6 cm up (above the clearance)
POSTURE = np.array([math.pi / 2 - 0.35, 0.7, math.pi + 0.15, -1.0, -0.35])


# ------------------------------------------------------------------------ settings


@dataclass(frozen=True)
class LiveSettings:
    """What the user of the live view can change; defaults are WalkingParams' and Table I's.

    Attributes:
        solver: ``fl``, ``nullspace``, ``wqp`` or ``hqp`` (next touchdown, or reset).
        k_E: energy gain of eq. (15) [1/s]; E_d: desired SLIP energy [J], None = `energy`.
        alpha: SLIP angle of attack [rad]; energy: SLIP gait energy [J] (both on reset).
        swing_kp ... trunk_force_kd: the task gains of `GAINS` (WalkingParams' units);
            None (the default) takes the solver's own (`WalkingParams.for_solver`, so
            nullspace gets its stiffer swing), also after a solver switch (`gain`).
        speed: simulated seconds per wall-clock second wished for.
        push_force: push magnitude [N]; push_angle: its direction [deg] from +x
            (forward) towards +z (up); push_duration [s]. The push acts at the trunk CoM.
    """

    solver: str = "fl"
    k_E: float = 5.0
    E_d: float | None = None
    alpha: float = 1.2
    energy: float = 824.0
    swing_kp: float | None = None
    swing_kd: float | None = None
    trunk_kp: float | None = None
    trunk_kd: float | None = None
    swing_force_kp: float | None = None
    swing_force_kd: float | None = None
    trunk_force_kp: float | None = None
    trunk_force_kd: float | None = None
    speed: float = 1.0
    push_force: float = 300.0
    push_angle: float = 0.0
    push_duration: float = 0.1

    def __post_init__(self) -> None:
        if self.solver not in SOLVER_NAMES:
            raise UnknownNameError("solver", self.solver, SOLVER_NAMES)
        checks.nonnegative("k_E", self.k_E, "[1/s]")
        if self.E_d is not None:
            checks.positive("E_d", self.E_d, "[J]")
        checks.in_range("alpha", self.alpha, 0.0, math.pi / 2, unit="[rad]")
        checks.positive("energy", self.energy, "[J]")
        for name in GAINS:
            if getattr(self, name) is not None:
                checks.nonnegative(name, getattr(self, name))
        checks.in_range("speed", self.speed, 0.0, 10.0, unit="(real-time factor)")
        checks.nonnegative("push_force", self.push_force, "[N]")
        checks.finite("push_angle", self.push_angle)
        checks.positive("push_duration", self.push_duration, "[s]")

    def gain(self, name: str) -> float:
        """The gain `name` of `GAINS` in force: the set value, or the solver's default."""
        value = getattr(self, name)
        return solver_gains(self.solver)[name] if value is None else float(value)

    def walking_params(self) -> dict[str, Any]:
        """The WalkingParams fields these settings set (gains only where set)."""
        gains = {name: getattr(self, name) for name in GAINS if getattr(self, name) is not None}
        return {"solver": self.solver, "k_E": self.k_E, "E_d": self.E_d} | gains


#: the gains of WalkingParams' field defaults (the posture fallback's, without pinocchio)
_DEFAULT_GAINS = {
    "swing_kp": 400.0,
    "swing_kd": 40.0,
    "trunk_kp": 400.0,
    "trunk_kd": 40.0,
    "swing_force_kp": 2000.0,
    "swing_force_kd": 150.0,
    "trunk_force_kp": 1500.0,
    "trunk_force_kd": 150.0,
}


@functools.cache
def solver_gains(solver: str) -> dict[str, float]:
    """The `GAINS` of `WalkingParams.for_solver(solver)` (`_DEFAULT_GAINS` if the walking
    controller cannot run here)."""
    if not walking_available():
        return dict(_DEFAULT_GAINS)
    from wbc.tasks.walking import WalkingParams

    params = WalkingParams.for_solver(solver)
    return {name: float(getattr(params, name)) for name in GAINS}


# ------------------------------------------------------------------------ controllers


class PostureController:
    """Computed-torque PD holding a posture: tau = M(q) (kp (q_d - q) - kd qd) + h(q, qd).

    The stand-in for the walking controller while that cannot run; it takes the trunk
    gains of `LiveSettings` for every joint. The posture is a single-support one, so it
    never touches down unless pushed.

    Args:
        posture: joint angles to hold [rad], knees on their branches (q2 > 0, q4 < 0).
        kp: stiffness [1/s^2]; kd: damping [1/s].
        params: the robot (Table II by default).
    """

    name = "posture PD (fallback)"

    def __init__(
        self,
        posture: np.ndarray = POSTURE,
        kp: float = 400.0,
        kd: float = 40.0,
        params: BipedParams | None = None,
    ) -> None:
        self.posture = checks.array("posture", posture, (NQ,)).copy()
        self.kp = checks.nonnegative("kp", kp, "[1/s^2]")
        self.kd = checks.nonnegative("kd", kd, "[1/s]")
        self.robot = Biped(params)

    def initial_state(self) -> SimState:
        """At rest in the posture, in single support."""
        return SimState(q=self.posture.copy(), v=np.zeros(NQ))

    def __call__(self, t: float, s: SimState) -> ControlOutput:
        qdd = self.kp * (self.posture - s.q) - self.kd * s.v
        r = self.robot  # M qdd + h is inverse dynamics: one RNEA pass
        return ControlOutput(pin.rnea(r.model, r.data, s.q, s.v, qdd).copy())


def walking_available() -> bool:
    """Whether the walking controller can run (its solvers and `initial_state` exist)."""
    try:
        from wbc.tasks import walking
    except ImportError:  # wbc.solvers has no get_solver yet
        return False
    return hasattr(walking, "initial_state")


@functools.lru_cache(maxsize=8)
def _gait(alpha: float, energy: float):
    """The SLIP gait at (alpha, energy), cached: finding its fixed point takes about 1 s."""
    from wbc.tasks.walking import slip_gait

    return slip_gait(SlipParams(alpha=alpha, E=energy))


def fallback_controller(settings: LiveSettings, gait: Any = None) -> PostureController:
    """`PostureController` with the settings' trunk gains (a `controller_factory`)."""
    return PostureController(kp=settings.gain("trunk_kp"), kd=settings.gain("trunk_kd"))


def build_controller(settings: LiveSettings, gait: Any = None) -> Any:
    """The walking controller for `settings`, or `PostureController` when it cannot run.

    Args:
        settings: the live settings.
        gait: the SLIP gait to reuse (`SlipGait`); None computes it from alpha, energy.

    Raises:
        SimulationError: the SLIP has no walking gait at (alpha, energy).
    """
    if not walking_available():
        return fallback_controller(settings)
    from wbc.tasks.walking import WalkingController, WalkingParams

    gait = gait if gait is not None else _gait(settings.alpha, settings.energy)
    # gains left at their defaults take the solver's own (WalkingParams.for_solver)
    wp, base = settings.walking_params(), WalkingParams()
    changed = {k: v for k, v in wp.items() if k != "solver" and v != getattr(base, k)}
    return WalkingController(base.with_solver(wp["solver"], **changed), gait=gait)


def _configure(controller: Any, s: LiveSettings) -> None:
    """Apply the live-changeable settings (gains, k_E, E_d) to a running controller."""
    if isinstance(controller, PostureController):
        controller.kp, controller.kd = s.gain("trunk_kp"), s.gain("trunk_kd")
        return
    # WalkingController has no setter for these yet; its tasks read them at every tick.
    energy = controller.energy
    E_d = controller.slip.E if s.E_d is None else s.E_d
    energy.settings = dataclasses.replace(energy.settings, k_E=s.k_E, E_d=E_d)
    for task, role in ((controller.swing, "swing"), (controller.trunk, "trunk")):
        for gain in PD_GAINS:
            setattr(task, gain, s.gain(f"{role}_{gain}"))
    params = s.walking_params()
    params.pop("solver")  # the solver changes only with the stacks (`_switch_solver`)
    controller.params = controller.params.with_(**params)


def _initial_state(controller: Any) -> SimState:
    if isinstance(controller, PostureController):
        return controller.initial_state()
    from wbc.tasks.walking import initial_state

    return initial_state(controller)


def _solver_of(controller: Any) -> str | None:
    params = getattr(controller, "params", None)
    return getattr(params, "solver", None)


# ------------------------------------------------------------------------ session


@dataclass(frozen=True)
class Snapshot:
    """The state of a `LiveSession` for display (world frame, SI units).

    Attributes:
        t: time [s]; step: touchdowns; mode: contact mode; q, v: joint state.
        stance_foot, front_foot: world (x, z) [m] (front foot None in single support).
        leg: physical leg (0 or 1) that is the stance leg (the model relabels the legs
            at every take-off; the view keeps their colours).
        com, com_vel: world CoM (x, z) [m], [m/s].
        trunk_rate: trunk angular velocity d(theta_T)/dt [rad/s].
        energy: kinetic + potential energy of the robot [J].
        slip_energy: energy of the SLIP at the robot's CoM state [J] (eq. (14)).
        springs: (virtual foot (x, z) [m], spring force [N]) of each active SLIP leg.
        swing_path: planned swing-foot path (n, 2) [m], or None when no swing is planned.
        paused: whether time stands still.
        ended: why the run stopped (a fall, a controller error), else None.
        controller: name of the running controller; solver: its solver (None: none).
        push: the external force acting now (x, z) [N], or None.
    """

    t: float
    step: int
    mode: Mode
    q: np.ndarray
    v: np.ndarray
    stance_foot: np.ndarray
    front_foot: np.ndarray | None
    leg: int
    com: np.ndarray
    com_vel: np.ndarray
    trunk_rate: float
    energy: float
    slip_energy: float
    springs: tuple[tuple[np.ndarray, float], ...]
    swing_path: np.ndarray | None
    paused: bool
    ended: str | None
    controller: str
    solver: str | None
    push: np.ndarray | None


class LiveSession:
    """The closed loop of the live view, stepped by one thread, commanded from any.

    Args:
        settings: initial settings.
        controller_factory: ``factory(settings, gait) -> controller`` (`build_controller`
            by default); the controller is called as ``controller(t, sim_state)``. If
            the factory fails, the session runs `fallback_controller` and says why.
        config: simulator settings (the paper's 0.1 ms control period by default).
        path_points: number of samples of the planned swing-foot path.
    """

    def __init__(
        self,
        settings: LiveSettings | None = None,
        *,
        controller_factory: Callable[[LiveSettings, Any], Any] = build_controller,
        config: SimConfig | None = None,
        path_points: int = 16,
    ) -> None:
        self.settings = settings if settings is not None else LiveSettings()
        if not isinstance(self.settings, LiveSettings):
            raise InvalidParameterError(f"settings must be a LiveSettings, got {settings!r}")
        self._factory = controller_factory
        self.sim = HybridSimulator(config=config)
        self.period = self.sim.config.control_period
        self.robot = Biped(self.sim.biped.params)  # own Data: the simulator's is its own
        self._commands: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._path_s = np.linspace(0.0, 1.0, path_points)
        self.paused = False
        self.notice = ""  #: last message for the user (bad gait, solver switch...)
        self._pending_steps = 0
        self._debt = 0.0  # simulated time owed to the wall clock [s]
        self._start(None)

    # ------------------------------------------------------------- commands (any thread)
    def submit(self, command: Callable[[], None]) -> None:
        """Queue `command()` to run in the stepping thread before the next control period."""
        self._commands.put(command)

    def set(self, **changes: Any) -> None:
        """Change settings (`LiveSettings` fields); bad values raise here, in the caller."""
        dataclasses.replace(self.settings, **changes)  # validate now
        self.submit(lambda: self._apply(changes))

    def push(
        self, force: float | None = None, angle: float | None = None, duration: float | None = None
    ) -> None:
        """Push the trunk CoM now: `force` [N] at `angle` [deg] for `duration` [s].

        Missing values are the settings' ``push_*`` as they are when the push is applied,
        so a slider moved just before the Push button counts.
        """
        given = {"push_force": force, "push_angle": angle, "push_duration": duration}
        given = {k: v for k, v in given.items() if v is not None}
        dataclasses.replace(self.settings, **given)  # validate now
        self.submit(lambda: self._push(dataclasses.replace(self.settings, **given)))

    def pause(self, paused: bool | None = True) -> None:
        """Stop (True) or resume (False) time; None toggles (decided in the stepping thread)."""
        self.submit(lambda: setattr(self, "paused", not self.paused if paused is None else paused))

    def step_once(self) -> None:
        """While paused: advance one control period."""
        self.submit(lambda: setattr(self, "_pending_steps", self._pending_steps + 1))

    def reset(self) -> None:
        """Restart from the initial state with the current settings (new gait if changed)."""
        self.submit(self._restart)

    # ------------------------------------------------------------- stepping thread
    def tick(self) -> None:
        """Apply the queued commands, then simulate one control period (unless ended)."""
        self._drain()
        if self.ended is not None:
            return
        s = self.sim.state
        try:
            events = self.sim.step(self.controller(s.t, s))
        except Exception as exc:  # a failing controller must not take the view down
            self.ended = f"controller error at t = {s.t:.3f} s: {type(exc).__name__}: {exc}"
            return
        if len(self.sim.log) > LOG_ROWS:
            self._trim_logs()
        for e in events:
            if e.kind in (EventKind.TAKEOFF, EventKind.RECONTACT):
                self.leg = 1 - self.leg
            elif e.kind is EventKind.TOUCHDOWN and self._solver_pending():
                self._switch_solver()
            elif e.kind is EventKind.END:
                self.ended = f"{e.details['outcome']} at t = {e.t:.3f} s"

    def advance(self, duration: float, deadline: float | None = None) -> bool:
        """Simulate `duration` [s] more (nothing while paused but single steps).

        Args:
            duration: simulated time to add [s]; fractions of a control period carry over.
            deadline: `time.perf_counter()` value at which to give up.

        Returns:
            False if the deadline cut the advance short (the owed time is dropped).
        """
        self._drain()
        if self.paused:
            self._debt = 0.0
            while self._pending_steps > 0:
                self._pending_steps -= 1
                self.tick()
            return True
        self._debt += duration
        while self._debt >= 0.5 * self.period:
            self.tick()
            self._debt -= self.period
            if self.ended is not None:
                self._debt = 0.0
            elif deadline is not None and time.perf_counter() > deadline:
                self._debt = 0.0
                return False
        return True

    def snapshot(self) -> Snapshot:
        """The current state for display (call from the stepping thread)."""
        s, b = self.sim.state, self.robot
        stance = np.asarray(s.stance_foot)
        com = stance + b.com(s.q)
        com_vel = b.com_velocity(s.q, s.v)
        feet = [stance] if s.front_foot is None else [stance, np.asarray(s.front_foot)]
        slip = self.slip
        springs = []
        for foot in feet:
            length = float(np.linalg.norm(com - foot))
            if length < slip.l0:
                springs.append((foot, slip.k * (slip.l0 - length)))
        return Snapshot(
            t=s.t,
            step=s.step,
            mode=s.mode,
            q=s.q,
            v=s.v,
            stance_foot=stance,
            front_foot=None if s.front_foot is None else np.asarray(s.front_foot),
            leg=self.leg,
            com=com,
            com_vel=com_vel,
            trunk_rate=float(s.v[0] + s.v[1] + s.v[4]),
            energy=b.kinetic_energy(s.q, s.v) + b.mass * b.g * float(com[1]),
            slip_energy=slip_energy(slip, com, com_vel, [f for f, _ in springs]),
            springs=tuple(springs),
            swing_path=self._swing_path(s, com),
            paused=self.paused,
            ended=self.ended,
            controller=getattr(self.controller, "name", type(self.controller).__name__),
            solver=_solver_of(self.controller),
            push=self._push_now(s.t),
        )

    # ------------------------------------------------------------- internals
    def _drain(self) -> None:
        while True:
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                command()
            except Exception as exc:  # a failed command must not stop the loop: say why
                self.notice = f"{type(exc).__name__}: {exc}"

    def _apply(self, changes: dict[str, Any]) -> None:
        self.settings = dataclasses.replace(self.settings, **changes)
        if self._solver_pending():  # until then the running solver keeps its own defaults
            current = dataclasses.replace(self.settings, solver=_solver_of(self.controller))
            _configure(self.controller, current)
            self.notice = f"solver {self.settings.solver!r} applies at the next touchdown"
        else:
            _configure(self.controller, self.settings)

    def _solver_pending(self) -> bool:
        current = _solver_of(self.controller)
        return current is not None and current != self.settings.solver

    def _switch_solver(self) -> None:
        """New stacks for the new solver; the new controller's swing replans at take-off."""
        try:
            controller = self._factory(self.settings, getattr(self.controller, "gait", None))
            _configure(controller, self.settings)
        except Exception as exc:  # keep walking with the old solver
            self.notice = f"solver {self.settings.solver!r} failed: {type(exc).__name__}: {exc}"
            self.settings = dataclasses.replace(self.settings, solver=_solver_of(self.controller))
            return
        self.controller = controller
        self.notice = f"solver {self.settings.solver!r} active since t = {self.sim.state.t:.3f} s"

    def _restart(self) -> None:
        gait = getattr(self.controller, "gait", None)
        slip = getattr(gait, "params", None)
        s = self.settings
        if slip is not None and (slip.alpha, slip.E) != (s.alpha, s.energy):
            gait = None  # the factory computes the new one (about 1 s)
        self._start(gait)

    def _start(self, gait: Any) -> None:
        """A new run with the factory's controller; if that fails, with the fallback.

        The view must come up (and come back after a reset) whatever the controller
        does, and say what went wrong.
        """
        try:
            self._adopt(self._factory(self.settings, gait))
            self.notice = ""
        except Exception as exc:
            self._adopt(fallback_controller(self.settings))
            self.notice = f"{type(exc).__name__}: {exc} (running the posture fallback)"

    def _adopt(self, controller: Any) -> None:
        """Start a run from the controller's initial state."""
        _configure(controller, self.settings)
        state0 = _initial_state(controller)
        self.sim.set_forces(())
        self.sim.reset(state0)
        self.controller = controller
        self.slip = getattr(controller, "slip", None) or SlipParams(
            alpha=self.settings.alpha, E=self.settings.energy
        )
        self.leg, self.ended, self._debt = 0, None, 0.0

    def _push(self, s: LiveSettings) -> None:
        t, p = self.sim.state.t, self.robot.params
        a = math.radians(s.push_angle)
        push = ExternalForce(
            "hip",
            (s.push_force * math.cos(a), s.push_force * math.sin(a)),
            t_start=t,
            duration=s.push_duration,
            offset=(p.com_ratio * p.trunk_length, 0.0),  # the trunk CoM
        )
        self.sim.set_forces([f for f in self.sim.forces if f.t_end > t] + [push])

    def _trim_logs(self) -> None:
        """Drop the simulator's and the controller's logs, which a live run would grow forever.

        `HybridSimulator.reset` from its own current state starts a new log and leaves
        the motion unchanged; it is done in single support only, where no closed-chain
        consistency check can trip.
        """
        s = self.sim.state
        if s.mode is not Mode.SINGLE:
            return
        try:
            self.sim.reset(s)
        except SimulationError:  # e.g. the foot grazing the ground: try at the next tick
            return
        if hasattr(self.controller, "log"):
            self.controller.log = type(self.controller.log)()

    def _push_now(self, t: float) -> np.ndarray | None:
        on = [f.force for f in self.sim.forces if f.t_start <= t < f.t_end]
        return np.sum(on, axis=0) if on else None

    def _swing_path(self, s: SimState, com: np.ndarray) -> np.ndarray | None:
        """The planned foot path: Pi(beta) added to the CoM swept on its current radius.

        The swing task plans the foot's offset from the CoM as a function of the stance
        leg angle beta (eq. (13)); sweeping the CoM about the stance foot at its present
        distance gives the world path the foot will follow if the CoM keeps that radius.
        """
        swing = getattr(self.controller, "swing", None)
        if s.mode is not Mode.SINGLE or swing is None or swing.beta_start is None:
            return None
        d = com - np.asarray(s.stance_foot)
        r = float(np.linalg.norm(d))
        betas = swing.beta_start + self._path_s * (swing.beta_td - swing.beta_start)
        pts = [r * np.array([math.cos(b), math.sin(b)]) + swing.shape(b)[0] for b in betas]
        return np.asarray(s.stance_foot) + np.array(pts)


# ------------------------------------------------------------------------ scene


def _quat_y(theta: float) -> tuple[float, float, float, float]:
    """wxyz of a rotation by `theta` [rad] about +y."""
    return (math.cos(0.5 * theta), 0.0, math.sin(0.5 * theta), 0.0)


def _planar(angle: float) -> tuple[float, float, float, float]:
    """wxyz turning +x to the planar direction at `angle` from +x towards +z.

    The joints turn about (0, -1, 0), so a planar angle a is a rotation by -a about +y.
    """
    return _quat_y(-angle)


def _xyz(p: np.ndarray, y: float = 0.0) -> tuple[float, float, float]:
    return (float(p[0]), y, float(p[1]))


_Z_TO_X = _quat_y(0.5 * math.pi)  # cylinders' axis is their local z
_LEG_COLORS = ((52, 101, 164), (230, 120, 30))
_GREY, _DARK = (120, 120, 125), (40, 40, 40)
_Y_LEG = (0.06, -0.06)  # legs side by side in y, so the far one stays visible


def _force_color(force: float, f_max: float) -> tuple[int, int, int]:
    """Green (no force) -> yellow -> red (f_max), in 8 steps so colours rarely change."""
    x = round(8 * min(max(force / f_max, 0.0), 1.0)) / 8
    return (int(255 * min(1.0, 2 * x)), int(255 * min(1.0, 2 * (1 - x))), 40)


class RobotScene:
    """The 3-D scene, built once; `update` only moves, scales and recolours its nodes.

    Everything hangs under ``/world``, which the view shifts so that the robot stays in
    the middle (`follow`); the ground grid is re-placed at whole metres under it.
    """

    def __init__(self, server: viser.ViserServer, params: BipedParams, path_points: int) -> None:
        scene = server.scene
        scene.set_up_direction("+z")
        self.params = p = params
        self.world = scene.add_frame("/world", show_axes=False)
        self.ground = scene.add_grid(
            "/world/ground",
            width=40.0,
            height=4.0,
            plane="xy",
            cell_size=0.25,
            section_size=1.0,
            plane_color=(225, 228, 220),
            plane_opacity=1.0,
        )
        r = 0.035
        self.segments: dict[tuple[int, str], viser.FrameHandle] = {}
        for leg, (color, y) in enumerate(zip(_LEG_COLORS, _Y_LEG, strict=True)):
            for part, length in (("thigh", p.thigh_length), ("shank", p.shank_length)):
                frame = scene.add_frame(f"/world/leg{leg}/{part}", show_axes=False)
                scene.add_cylinder(
                    f"/world/leg{leg}/{part}/body",
                    radius=r,
                    height=length,
                    color=color,
                    position=(0.5 * length, y, 0.0),
                    wxyz=_Z_TO_X,
                )
                # the distal joint: a knee, or the point foot
                scene.add_icosphere(
                    f"/world/leg{leg}/{part}/end",
                    radius=1.3 * r,
                    color=_DARK,
                    position=(length, y, 0.0),
                )
                self.segments[leg, part] = frame
        lt = p.trunk_length
        self.trunk = scene.add_frame("/world/trunk", show_axes=False)
        scene.add_box(
            "/world/trunk/body",
            color=_GREY,
            dimensions=(lt, 0.16, 0.12),
            position=(0.5 * lt, 0.0, 0.0),
        )
        scene.add_icosphere("/world/trunk/hip", radius=0.05, color=_DARK)
        self.com = scene.add_icosphere(
            "/world/com", radius=0.045, color=(250, 200, 0), position=(0.0, -0.15, 0.0)
        )
        self.springs = [
            scene.add_cylinder(
                f"/world/spring{i}",
                radius=0.012,
                height=1.0,
                color=_force_color(0, 1),
                visible=False,
            )
            for i in range(2)
        ]
        self.push = scene.add_cylinder(
            "/world/push", radius=0.02, height=1.0, color=(200, 30, 30), visible=False
        )
        self.path = [
            scene.add_icosphere(
                f"/world/path/{k}",
                radius=0.012,
                color=(150, 60, 170),
                subdivisions=1,
                visible=False,
            )
            for k in range(path_points)
        ]
        self._f_max = 2.0 * p.total_mass * p.gravity  # colour scale: twice the weight [N]

    def update(self, snap: Snapshot, follow: bool) -> None:
        """Move the nodes to `snap` (centred on the CoM if `follow`)."""
        p = self.params
        phi = segment_angles(snap.q)
        e = [np.array([math.cos(a), math.sin(a)]) for a in phi]
        foot = snap.stance_foot
        knee = foot + p.shank_length * e[0]
        hip = knee + p.thigh_length * e[1]
        knee2 = hip + p.thigh_length * e[2]
        stance, swing = snap.leg, 1 - snap.leg
        # each leg drawn hip -> knee -> foot: the stance leg's chain runs the other way
        poses = {
            (stance, "thigh"): (hip, phi[1] + math.pi),
            (stance, "shank"): (knee, phi[0] + math.pi),
            (swing, "thigh"): (hip, phi[2]),
            (swing, "shank"): (knee2, phi[3]),
        }
        if follow:
            self.world.position = (-float(snap.com[0]), 0.0, 0.0)
        self.ground.position = (float(round(snap.com[0])), 0.0, 0.0)
        for key, (origin, angle) in poses.items():
            self.segments[key].position = _xyz(origin)
            self.segments[key].wxyz = _planar(angle)
        self.trunk.position = _xyz(hip)
        self.trunk.wxyz = _planar(phi[4])
        self.com.position = _xyz(snap.com, -0.15)
        for i, handle in enumerate(self.springs):
            on = i < len(snap.springs)
            if on:
                f, force = snap.springs[i]
                self._line(handle, f, snap.com, y=-0.15)
                handle.color = _force_color(force, self._f_max)
            handle.visible = on
        self.push.visible = snap.push is not None
        if snap.push is not None:  # an arrow shaft of 1 m per kN ending at the trunk CoM
            trunk_com = hip + p.com_ratio * p.trunk_length * e[4]
            self._line(self.push, trunk_com - snap.push / 1000.0, trunk_com, y=-0.15)
        path = snap.swing_path
        for k, handle in enumerate(self.path):
            if path is not None:
                handle.position = _xyz(path[k], _Y_LEG[swing])
            handle.visible = path is not None

    @staticmethod
    def _line(handle: viser.CylinderHandle, a: np.ndarray, b: np.ndarray, y: float) -> None:
        """Place a unit-height cylinder from a to b (planar points)."""
        d = b - a
        length = float(np.hypot(d[0], d[1]))
        handle.position = _xyz(0.5 * (a + b), y)
        handle.wxyz = _quat_y(0.5 * math.pi - math.atan2(d[1], d[0]))
        handle.scale = (1.0, 1.0, max(length, 1e-3))


# ------------------------------------------------------------------------ GUI


_SECONDS = {"x": {"time": False}}  # uPlot reads x as a date unless told otherwise


class ControlPanel:
    """The GUI: readout, controls (each forwarded to the session's commands) and plots."""

    def __init__(self, server: viser.ViserServer, session: LiveSession, history: float) -> None:
        gui, s = server.gui, session.settings
        self._gui, self.session = gui, session
        self.readout = gui.add_markdown("starting...")
        with gui.add_folder("Run"):
            self.pause = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.step = gui.add_button("Single step", icon=viser.Icon.PLAYER_TRACK_NEXT)
            self.reset = gui.add_button("Reset", icon=viser.Icon.REFRESH)
            self.speed = self._slider("speed", "Speed factor", 0.05, 2.0, 0.05, s.speed)
            self.follow = gui.add_checkbox("Follow robot", True)
        with gui.add_folder("Plots"):
            empty = (np.zeros(1), np.zeros(1))
            self.plot_z = gui.add_uplot(
                empty,
                ({"label": "t [s]"}, {"label": "CoM z [m]", "stroke": "#3465a4"}),
                title="CoM height",
                scales=_SECONDS,
                aspect=2.0,
            )
            self.plot_e = gui.add_uplot(
                (*empty, np.zeros(1)),
                (
                    {"label": "t [s]"},
                    {"label": "robot K+U [J]", "stroke": "#cc0000"},
                    {"label": "SLIP E [J]", "stroke": "#4e9a06"},
                ),
                title="Total energy",
                scales=_SECONDS,
                aspect=2.0,
            )
        with gui.add_folder("Controller"):
            self.solver = gui.add_dropdown("Solver", SOLVER_NAMES, initial_value=s.solver)
            self.solver.on_update(lambda _: self._set(solver=self.solver.value))
            self._slider("k_E", "k_E [1/s]", 0.0, 20.0, 0.5, s.k_E)
            E_d = s.energy if s.E_d is None else s.E_d
            self._slider("E_d", "E_d [J]", 700.0, 1000.0, 1.0, E_d)
        with gui.add_folder("Push (trunk CoM)"):
            self._slider("push_force", "force [N]", 0.0, 2000.0, 10.0, s.push_force)
            self._slider("push_angle", "direction [deg]", -180.0, 180.0, 5.0, s.push_angle)
            self._slider("push_duration", "duration [s]", 0.01, 0.5, 0.01, s.push_duration)
            self.push = gui.add_button("Push", icon=viser.Icon.HAND_STOP)
        with gui.add_folder("Gait (applies on reset)"):
            self._slider("alpha", "alpha [rad]", 1.0, 1.4, 0.01, s.alpha)
            self._slider("energy", "energy [J]", 790.0, 900.0, 1.0, s.energy)
        with gui.add_folder("Gains", expand_by_default=False):
            self._gains = {
                name: self._slider(name, label, 0.0, hi, hi / 200, s.gain(name), gain=True)
                for name, (label, hi) in GAINS.items()
            }
            self._shown_solver = s.solver
        self.pause.on_click(lambda _: session.pause(None))
        self.step.on_click(lambda _: session.step_once())
        self.reset.on_click(lambda _: session.reset())
        self.push.on_click(lambda _: session.push())
        self._window = history  # [s] of simulated time
        self._history: collections.deque = collections.deque()

    def _set(self, **changes: Any) -> None:
        try:
            self.session.set(**changes)
        except WbcError as exc:  # GUI callbacks run in viser's pool: show, don't raise
            message = str(exc)
            self.session.submit(lambda: setattr(self.session, "notice", message))

    def _slider(
        self,
        field: str,
        label: str,
        lo: float,
        hi: float,
        step: float,
        value: float,
        gain: bool = False,
    ) -> viser.GuiSliderHandle:
        """A slider that sets the settings' `field` (a gain only when moved off the value
        in force, so that showing a new solver's defaults does not fix them)."""
        value = min(max(float(value), lo), hi)
        handle = self._gui.add_slider(label, min=lo, max=hi, step=step, initial_value=value)

        def changed(_: Any) -> None:
            if not gain or float(handle.value) != self.session.settings.gain(field):
                self._set(**{field: float(handle.value)})

        handle.on_update(changed)
        return handle

    def update(self, snap: Snapshot, fps: float, rtf: float, behind: bool) -> None:
        """Refresh the readout and the buttons' states (and the gains after a solver
        change: unset ones now show the new solver's defaults)."""
        s = self.session.settings
        if s.solver != self._shown_solver:
            self._shown_solver = s.solver
            for name, handle in self._gains.items():
                handle.value = min(max(s.gain(name), handle.min), handle.max)
        self.pause.label = "Resume" if snap.paused else "Pause"
        self.step.disabled = not snap.paused
        self.reset.color = "red" if snap.ended else None
        phase = "single support" if snap.mode is Mode.SINGLE else "double support"
        if snap.ended:
            status = f"**Stopped: {snap.ended}.** Press *Reset*."
        elif snap.paused:
            status = "**Paused.**"
        elif behind:
            status = f"**Cannot keep up:** real-time factor {rtf:.2f} < speed {s.speed:g}."
        else:
            status = "Running."
        if snap.solver is None:
            solver = f"`{s.solver}` (not used by the {snap.controller})"
        elif snap.solver != s.solver:
            solver = f"`{snap.solver}` → `{s.solver}` at the next touchdown"
        else:
            solver = f"`{snap.solver}`"
        lines = [
            status,
            f"controller: {snap.controller}; solver: {solver}",
            f"t = {snap.t:.4f} s · steps {snap.step} · {phase}"
            + (" · **push**" if snap.push is not None else ""),
            f"E = {snap.energy:.1f} J (robot K+U) · {snap.slip_energy:.1f} J (SLIP)",
            f"trunk rate {snap.trunk_rate:+.3f} rad/s · CoM z {snap.com[1]:.3f} m",
            f"real-time factor {rtf:.2f} · {fps:.0f} frames/s",
        ]
        if self.session.notice:
            lines.append(f"_{self.session.notice}_")
        self.readout.content = "  \n".join(lines)

    def record(self, snap: Snapshot) -> None:
        """Add a sample to the plot history (cleared when time runs backwards: a reset)."""
        h = self._history
        if h and snap.t < h[-1][0]:
            h.clear()
        if not h or snap.t > h[-1][0]:
            h.append((snap.t, float(snap.com[1]), snap.energy, snap.slip_energy))
        while h[0][0] < snap.t - self._window:
            h.popleft()

    def plot(self) -> None:
        """Send the plot history to the browser."""
        if len(self._history) < 2:
            return
        t, z, e, es = np.array(self._history).T
        self.plot_z.data = (t, z)
        self.plot_e.data = (t, e, es)


# ------------------------------------------------------------------------ app


class LiveApp:
    """The viser server with its scene and panel, and the thread running the loop in real time.

    Args:
        session: the closed loop (a default `LiveSession` when None).
        host: interface to serve on (127.0.0.1: this machine only).
        port: TCP port (viser moves to the next free one if it is taken; see `url`).
        display_rate: scene updates per second [Hz].
        history: time window of the plots [s] (simulated time).
    """

    def __init__(
        self,
        session: LiveSession | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        display_rate: float = 30.0,
        history: float = 10.0,
    ) -> None:
        self.session = session if session is not None else LiveSession()
        self.display_rate = checks.positive("display_rate", display_rate, "[Hz]")
        checks.positive("history", history, "[s]")
        if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
            raise InvalidParameterError(f"port must be an int in [0, 65535], got {port!r}")
        self.server = viser.ViserServer(host=host, port=port, label="wbc live", verbose=False)
        # no share button: the view is local and must not reach out to the internet
        self.server.gui.configure_theme(show_share_button=False)
        camera = self.server.initial_camera
        camera.position, camera.look_at = (0.4, -2.8, 0.9), (0.15, 0.0, 0.6)
        self.scene = RobotScene(self.server, self.session.robot.params, len(self.session._path_s))
        self.panel = ControlPanel(self.server, self.session, history)
        self.fps = self.rtf = 0.0  #: smoothed frame rate [1/s] and real-time factor
        self.behind = False  #: most recent frames ran out of compute budget
        self.frames = 0  #: display frames drawn so far
        self.snapshot: Snapshot  #: the last frame's state, safe to read from any thread
        self._late = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frame(0.0)

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def start(self) -> LiveApp:
        """Run the loop in its own thread; returns self."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._loop, name="wbc-live", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the loop and the server."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.server.stop()

    def serve_forever(self) -> None:
        """Start, then block until Ctrl+C (which stops the server)."""
        self.start()
        try:
            while self._thread is not None and self._thread.is_alive():
                self._thread.join(timeout=0.5)
        finally:
            self.stop()

    def frame(self, wall_dt: float, deadline: float | None = None) -> None:
        """One display frame: advance the session by speed x `wall_dt` [s], then draw it."""
        session = self.session
        t0 = session.sim.state.t
        kept_up = session.advance(session.settings.speed * wall_dt, deadline)
        snap = session.snapshot()
        if wall_dt > 0.0:  # exponential means over about one second
            a = min(1.0, wall_dt)
            self.fps += a * (1.0 / wall_dt - self.fps)
            self.rtf += a * ((snap.t - t0) / wall_dt - self.rtf)
            self._late += a * (float(not kept_up) - self._late)
        self.behind = self._late > 0.5
        self.snapshot = snap
        with self.server.atomic():  # the robot moves as one piece
            self.scene.update(snap, self.panel.follow.value)
        self.panel.record(snap)
        if self.frames % 3 == 0:  # text at 10 Hz, plots at ~4 Hz are plenty
            self.panel.update(snap, self.fps, self.rtf, self.behind)
        if self.frames % 8 == 0:
            self.panel.plot()
        self.frames += 1

    def _loop(self) -> None:
        period = 1.0 / self.display_rate
        last = time.perf_counter()
        while not self._stop.is_set():
            start = time.perf_counter()
            try:  # leave ~20 % of the frame to drawing and to viser's own thread
                self.frame(min(start - last, 2.0 * period), deadline=start + 0.8 * period)
            except Exception as exc:  # keep the page alive; say what went wrong
                self.session.notice = f"view error: {type(exc).__name__}: {exc}"
            last = start
            self._stop.wait(max(0.0, start + period - time.perf_counter()))
