"""The live view's closed loop (`LiveSession`), stepped by one thread, commanded from any."""

from __future__ import annotations

import dataclasses
import functools
import math
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from wbc import checks
from wbc.apps.live.settings import LiveSettings, walking_available
from wbc.exceptions import InvalidParameterError, SimulationError
from wbc.sim.biped import NQ, Biped, BipedParams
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

#: simulator log rows kept before `LiveSession` starts a new log (~31 MB)
LOG_ROWS = 100_000
#: settings that define the SLIP gait, applied on reset
GAIT_FIELDS = ("alpha", "energy")
#: fallback posture: crouched (CoM 0.97 m, below the SLIP's l0, so its spring shows),
#: hip above the stance foot, trunk upright, swing foot 6 cm up (above the clearance)
POSTURE = np.array([math.pi / 2 - 0.35, 0.7, math.pi + 0.15, -1.0, -0.35])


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
