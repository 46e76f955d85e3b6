"""The closed loop of the live view (`LiveSession`): stepped by one thread, commanded from any.

The session steps a `wbc.sim.loop.ClosedLoop` (the walking controller and a
`HybridSimulator`) one control period at a time. One thread steps it (`tick`,
`advance`, `snapshot`); the others (viser runs GUI callbacks in a thread pool) only
call its command methods (`set`, `push`, `pause`, `step_once`, `reset`, `submit`),
which validate in the caller's thread and queue the change. The stepping thread
applies the queue before every control period, so no setting changes in the middle
of a tick.

When to change what: gains, k_E and E_d apply at the next control period; a new
solver at the next touchdown (the stacks are rebuilt while the swing task is idle)
or on reset; alpha and the gait energy define the SLIP gait and apply on reset.

Nothing fails silently. A run that ends (a fall, or a controller `WbcError` such as
`NoSolutionFound`, which the loop turns into `Outcome.CONTROLLER_FAILURE`) stops
with the reason in `LiveSession.ended`. A controller that cannot be built, or that
raises anything else (a bug), stops the run with the message in `LiveSession.error`
and the traceback on the log (stderr). Either way the session stays up, shows why,
and waits for a reset; there is no stand-in controller.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from wbc.apps.live.settings import LiveSettings
from wbc.exceptions import InvalidParameterError, SimulationError, WbcError
from wbc.sim.biped import Biped
from wbc.sim.hybrid import (
    Event,
    EventKind,
    ExternalForce,
    HybridSimulator,
    Mode,
    SimConfig,
    SimState,
)
from wbc.sim.loop import ClosedLoop
from wbc.sim.slip import SlipParams, slip_energy
from wbc.tasks.walking import SlipGait, WalkingController, initial_state, slip_gait

__all__ = ["LOG_ROWS", "LiveSession", "Snapshot", "build_controller", "cached_gait"]

_log = logging.getLogger(__name__)

#: plant log rows (`SimConfig.max_rows`) and controller log ticks a session keeps
#: (~31 MB of plant log): a live run would otherwise grow them without bound
LOG_ROWS = 100_000


@functools.lru_cache(maxsize=8)
def cached_gait(slip: SlipParams) -> SlipGait:
    """The SLIP gait of `slip`, cached: finding its fixed point takes about a second,
    and a reset with an unchanged gait should not wait for it."""
    return slip_gait(slip)


def build_controller(settings: LiveSettings, gait: SlipGait | None = None) -> WalkingController:
    """The walking controller for `settings` (the default `controller_factory`).

    Args:
        settings: the live settings (`LiveSettings.walking_params` for the controller).
        gait: the SLIP gait to reproduce; None: the settings' (`cached_gait`).

    Raises:
        SimulationError: the SLIP has no walking gait at the settings' (alpha, energy).
    """
    gait = gait if gait is not None else cached_gait(settings.slip_params())
    return WalkingController(settings.walking_params(), gait=gait, log_length=LOG_ROWS)


@dataclass(frozen=True)
class Snapshot:
    """The state of a `LiveSession` for display (world frame, SI units).

    Attributes:
        t: time [s]; step: touchdowns; mode: contact mode; q, v: joint state.
        stance_foot, front_foot: world (x, z) [m] (front foot None in single support).
        leg: physical leg (0 or 1) that is the stance leg. The model relabels the legs
            at every take-off and back at a re-contact; the view keeps their colours.
        com, com_vel: world CoM (x, z) [m], [m/s].
        trunk_rate: trunk angular velocity d(theta_T)/dt [rad/s].
        energy: kinetic + potential energy of the robot [J].
        slip_energy: energy of the SLIP at the robot's CoM state [J] (eq. (14)).
        springs: (virtual foot (x, z) [m], spring force [N]) of each active SLIP leg.
        swing_path: planned swing-foot path (n, 2) [m], or None when no swing is planned.
        paused: whether time stands still.
        ended: why the run stopped (a fall, a controller failure, an error), else None.
        error: the error that stopped it, if it is one (a controller that cannot be
            built or that raised something other than a `WbcError`), else None.
        controller: class name of the running controller ("none" without one);
        solver: its solver (None without a controller).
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
    error: str | None
    controller: str
    solver: str | None
    push: np.ndarray | None


class LiveSession:
    """The closed loop of the live view, stepped by one thread, commanded from any.

    Args:
        settings: initial settings.
        controller_factory: ``factory(settings) -> WalkingController`` (or a subclass),
            `build_controller` by default; called at the start and at every reset. The
            run starts from `wbc.tasks.walking.initial_state` of its controller.
        config: simulator settings (the paper's 0.1 ms control period by default);
            `max_rows` is capped at `LOG_ROWS`.
        path_points: number of samples of the planned swing-foot path.
    """

    def __init__(
        self,
        settings: LiveSettings | None = None,
        *,
        controller_factory: Callable[[LiveSettings], WalkingController] = build_controller,
        config: SimConfig | None = None,
        path_points: int = 16,
    ) -> None:
        self.settings = settings if settings is not None else LiveSettings()
        if not isinstance(self.settings, LiveSettings):
            raise InvalidParameterError(f"settings must be a LiveSettings, got {settings!r}")
        self._factory = controller_factory
        config = SimConfig() if config is None else config
        if isinstance(config, SimConfig) and (config.max_rows or math.inf) > LOG_ROWS:
            config = dataclasses.replace(config, max_rows=LOG_ROWS)
        self.sim = HybridSimulator(config=config)  # (which rejects a config of another type)
        self.period = self.sim.config.control_period
        self.robot = Biped(self.sim.biped.params)  # own Data: the simulator's is its own
        self.path_points = path_points
        self._path_s = np.linspace(0.0, 1.0, path_points)
        self._commands: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self.controller: WalkingController | None = None
        self.loop: ClosedLoop | None = None  #: controller + plant, None when none could start
        self.slip = self.settings.slip_params()  #: the template whose springs are drawn
        self.paused = False
        self.notice = ""  #: last message for the user (solver switch, rejected setting...)
        self.ended: str | None = None  #: why the run stopped
        self.error: str | None = None  #: the error that stopped it, if it is one
        self._pending_steps = 0
        self._debt = 0.0  # simulated time owed to the wall clock [s]
        self._start()

    # ------------------------------------------------------------- commands (any thread)
    def submit(self, command: Callable[[], None]) -> None:
        """Queue `command()` to run in the stepping thread before the next control period."""
        self._commands.put(command)

    def set(self, **changes: Any) -> None:
        """Change settings (`LiveSettings` fields); bad values raise here, in the caller."""
        self.settings.with_(**changes)  # validate now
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
        self.settings.with_(**given)  # validate now
        self.submit(lambda: self._push(self.settings.with_(**given)))

    def pause(self, paused: bool | None = True) -> None:
        """Stop (True) or resume (False) time; None toggles (decided in the stepping thread)."""
        self.submit(lambda: setattr(self, "paused", not self.paused if paused is None else paused))

    def step_once(self) -> None:
        """While paused: advance one control period."""
        self.submit(lambda: setattr(self, "_pending_steps", self._pending_steps + 1))

    def reset(self) -> None:
        """Restart from the initial state with the current settings (a new controller)."""
        self.submit(self._start)

    # ------------------------------------------------------------- stepping thread
    @property
    def time(self) -> float:
        """The plant's time [s] (0 before any run)."""
        try:
            return self.sim.state.t
        except SimulationError:  # the plant has never been reset: no controller started
            return 0.0

    @property
    def summary(self) -> str:
        """One line on what runs: the controller and solver, or the error."""
        if self.error is not None:
            return f"error: {self.error}"
        if self.controller is None:
            return "no controller"
        return f"{type(self.controller).__name__}, solver {self.controller.params.solver!r}"

    def tick(self) -> list[Event]:
        """Apply the queued commands, then run one control period (unless the run ended).

        Returns:
            The plant's events of the period.
        """
        self._drain()
        if self.ended is not None or self.loop is None:
            return []
        t = self.loop.state.t
        try:
            events = self.loop.tick()
            for e in events:
                if e.kind is EventKind.TOUCHDOWN and self._solver_pending():
                    self._switch_solver()
                elif e.kind is EventKind.END:
                    self.ended = _why(e)
        except Exception as exc:  # WbcErrors are the loop's outcomes: this is a bug
            self._fail(f"{type(exc).__name__} at t = {t:.4f} s: {exc}", exc)
            return []
        return events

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

    def snapshot(self) -> Snapshot | None:
        """The current state for display (call from the stepping thread); None when there
        is no state to show (no controller could ever start: see `error`)."""
        try:
            s = self.sim.state
        except SimulationError:
            return None
        b = self.robot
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
        c = self.controller
        return Snapshot(
            t=s.t,
            step=s.step,
            mode=s.mode,
            q=s.q,
            v=s.v,
            stance_foot=stance,
            front_foot=None if s.front_foot is None else np.asarray(s.front_foot),
            leg=s.stance_leg,
            com=com,
            com_vel=com_vel,
            trunk_rate=float(s.v[0] + s.v[1] + s.v[4]),
            energy=b.kinetic_energy(s.q, s.v) + b.mass * b.g * float(com[1]),
            slip_energy=slip_energy(slip, com, com_vel, [f for f, _ in springs]),
            springs=tuple(springs),
            swing_path=self._swing_path(s, com),
            paused=self.paused,
            ended=self.ended,
            error=self.error,
            controller="none" if c is None else type(c).__name__,
            solver=None if c is None else c.params.solver,
            push=self._push_now(s.t),
        )

    # ------------------------------------------------------------- internals
    def _drain(self) -> None:
        commands = self._commands  # only this thread takes from it: not empty, then a get
        while not commands.empty():  # (a get_nowait raising Empty costs ~1 us a tick)
            command = commands.get_nowait()
            try:
                command()
            except Exception as exc:  # a failed command must not stop the loop: say why
                self.notice = f"{type(exc).__name__}: {exc}"
                if not isinstance(exc, WbcError):
                    _log.error("live view command failed", exc_info=exc)

    def _fail(self, message: str, exc: BaseException) -> None:
        """Stop the run on an error: shown on the page; a non-WbcError's traceback logged."""
        self.error = self.ended = message
        if not isinstance(exc, WbcError):
            _log.error("live view: %s", message, exc_info=exc)
        if self.loop is not None and self.loop.outcome is None:
            self.sim.abort(error=type(exc).__name__, message=str(exc))

    def _apply(self, changes: dict[str, Any]) -> None:
        self.settings = self.settings.with_(**changes)
        c = self.controller
        if c is None:
            return
        if self._solver_pending():  # until then the running solver keeps its own defaults
            params = self.settings.with_(solver=c.params.solver).walking_params()
            self.notice = f"solver {self.settings.solver!r} applies at the next touchdown"
        else:
            params = self.settings.walking_params()
        if params != c.params:
            c.set_params(params)

    def _solver_pending(self) -> bool:
        c = self.controller
        return c is not None and c.params.solver != self.settings.solver

    def _switch_solver(self) -> None:
        """The new solver's stacks, and its defaults for the unset gains (at a touchdown:
        the swing task is idle, and the next take-off plans the swing with them)."""
        c, new = self.controller, self.settings.solver
        previous = c.params
        try:
            c.set_params(self.settings.walking_params())
        except WbcError as exc:  # keep walking with the old solver
            c.set_params(previous)
            self.settings = self.settings.with_(solver=previous.solver)
            self.notice = f"solver {new!r} failed: {type(exc).__name__}: {exc}"
            return
        self.notice = f"solver {new!r} active since t = {self.sim.state.t:.3f} s"

    def _start(self) -> None:
        """A new run: the factory's controller from its initial state, or the error."""
        self.sim.set_forces(())
        self.controller = self.loop = None
        self._debt, self.ended, self.error = 0.0, None, None
        try:
            controller = self._factory(self.settings)
            controller.set_params(self.settings.walking_params())
            loop = ClosedLoop(controller, self.sim)
            loop.reset(initial_state(controller))
        except Exception as exc:
            self._fail(f"the walking controller cannot start: {type(exc).__name__}: {exc}", exc)
            return
        self.controller, self.loop, self.slip = controller, loop, controller.slip
        self.notice = ""

    def _push(self, s: LiveSettings) -> None:
        if self.loop is None:
            self.notice = "no run to push"
            return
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

    def _push_now(self, t: float) -> np.ndarray | None:
        on = [f.force for f in self.sim.forces if f.t_start <= t < f.t_end]
        return np.sum(on, axis=0) if on else None

    def _swing_path(self, s: SimState, com: np.ndarray) -> np.ndarray | None:
        """The planned foot path: Pi(beta) added to the CoM swept on its current radius.

        The swing task plans the foot's offset from the CoM as a function of the stance
        leg angle beta (eq. (13)); sweeping the CoM about the stance foot at its present
        distance gives the world path the foot will follow if the CoM keeps that radius.
        """
        swing = None if self.controller is None else self.controller.swing
        if s.mode is not Mode.SINGLE or swing is None or swing.beta_start is None:
            return None
        d = com - np.asarray(s.stance_foot)
        r = float(np.linalg.norm(d))
        betas = swing.beta_start + self._path_s * (swing.beta_td - swing.beta_start)
        pts = [r * np.array([math.cos(b), math.sin(b)]) + swing.shape(b)[0] for b in betas]
        return np.asarray(s.stance_foot) + np.array(pts)


def _why(end: Event) -> str:
    """Why a run ended, from its END event (with the controller's error, if any)."""
    d = end.details
    why = f"{d['outcome']} at t = {end.t:.3f} s"
    return f"{why}: {d['error']}: {d.get('message', '')}" if "error" in d else why
