"""Hybrid multibody simulation of the 5-link biped (Sec. II-B): modes, flows, guards, resets.

The model is fixed-base at the stance foot (`wbc.sim.biped_model`); the discrete state
holds the stance foot's world position, so world = stance foot + model frame, and the
physical leg that is the stance leg (`SimState.stance_leg`, flipped at every
`relabel`). The controller reads a `SimState` and returns torques or a
`ControlOutput` (`wbc.sim.interface`). Modes:

================  ==========================  =========================================
mode              flow                        guard -> reset
================  ==========================  =========================================
single support    eq. (2), pinocchio ABA      touchdown: swing-foot height above the
                                              terrain falls through 0, armed once the
                                              foot has cleared `clearance` -> impact
                                              eq. (5) -> double support, step += 1
double support    closed chain, eq. (7)-(11)  take-off: requested by the controller, or
                  (Gamma or KKT)              the stance (rear) normal force falls
                                              through 0 (`force_takeoff`) -> `relabel`,
                                              the front foot becomes the stance foot
single support    (as above)                  re-contact: the lifted rear foot, still
                                              unarmed and behind the stance foot,
                                              reaches the ground -> impact eq. (5) ->
                                              `relabel` back -> double support on the
                                              same footholds (`recontact`)
both              (terminal)                  FALL (CoM less than `fall_height` above
                                              the stance foot), FOOT_BELOW_GROUND
                                              (swing foot under the ground before it is
                                              armed and not a re-contact, or striking
                                              a terrain riser),
                                              KNEE_SINGULAR (q2 <= 0, q4 >= 0; in
                                              double support the front leg stretched),
                                              DIVERGED (a non-finite torque or state),
                                              strict UNILATERAL / FRICTION violations
================  ==========================  =========================================

Time. Torques are held (zero-order hold) over each control period; each period is
`substeps` fixed RK4 steps, split at the edges of external-force windows. Guards are
evaluated at every step end; a sign change is located by Brent's method on the step
fraction, re-integrating from the step start (`event_time_tol`, 1e-10 s by default).
Guards that jump at a sample (a new torque) or a window edge (a new force) are
checked there, as instantaneous transitions. Fixed-step RK4 at the control period
(``substeps=1``) is fourth order and accurate enough for the study (energy drift
and touchdown times against a DOP853 reference: ``docs/simulator.md``).

Impact. Eq. (5) zeroes both velocity components of the landing foot, as the paper
does; the impulse may have a pulling normal component (a grazing landing), which is
reported in the touchdown event but not prevented.

Double support. The integrated coordinates are qa = (q1, q2, q5); at every RK stage
the front leg (q3, q4) is recomputed by closed-form 2-link IK from the hip to the
fixed front foot and its rates by eq. (9). The closed chain therefore holds to
round-off (no Baumgarte term, no drift) and the independent coordinates follow the
reduced dynamics exactly.

Contact forces, at every control sample (`wbc.sim.contacts`): the front foot's
lambda from the closed-chain dynamics, and the stance (base) foot's reaction from the
momentum balance, f_stance = m a_G - m g0 - lambda - sum(f_ext). Pulling (f_z < 0) or
leaving the friction cone (|f_x| > mu f_z) is recorded as an episode event (start,
end, peak); it ends the run only with `strict_unilateral` / `strict_friction`, since
the paper's model holds the feet bilaterally.

Re-exported here: the plant's types (`wbc.sim.hybrid_types`), its log
(`wbc.sim.sim_log`) and the controller interface (`wbc.sim.interface`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq

from wbc import checks
from wbc.exceptions import InvalidParameterError, SimulationError
from wbc.sim.biped import NQ, XZ, Biped
from wbc.sim.contacts import (
    ViolationEpisodes,
    contact_forces,
    initial_front_foot,
    land_swing_foot,
)
from wbc.sim.hybrid_types import (
    Event,
    EventKind,
    ExternalForce,
    ForceSchedule,
    Outcome,
    SimConfig,
    Terrain,
)
from wbc.sim.interface import (
    ControlOutput,
    Mode,
    SimState,
    other_leg,
    parse_output,
    relabel,
    relabel_torque,
)
from wbc.sim.sim_log import SimLog

__all__ = [
    "ControlOutput",
    "Event",
    "EventKind",
    "ExternalForce",
    "HybridSimulator",
    "Mode",
    "Outcome",
    "SimConfig",
    "SimLog",
    "SimState",
    "Terrain",
]

_POSITION = pin.KinematicLevel.POSITION


# guard indices; every guard triggers when it falls from > 0 to <= 0
_G_TOUCHDOWN, _G_BELOW, _G_FALL, _G_KNEE_STANCE, _G_KNEE_SWING = range(5)
_G_TAKEOFF, _G_UNI_STANCE, _G_UNI_FRONT, _G_FRIC_STANCE, _G_FRIC_FRONT = range(5, 10)
_GUARD_NAMES = (
    "touchdown",
    "swing foot below ground",
    "fall",
    "stance knee",
    "swing knee",
    "take-off",
    "stance unilateral",
    "front unilateral",
    "stance friction",
    "front friction",
)
_INACTIVE = 1.0
_TERMINAL = {
    _G_BELOW: Outcome.FOOT_BELOW_GROUND,
    _G_FALL: Outcome.FALL,
    _G_KNEE_STANCE: Outcome.KNEE_SINGULAR,
    _G_KNEE_SWING: Outcome.KNEE_SINGULAR,
    _G_UNI_STANCE: Outcome.UNILATERAL_VIOLATION,
    _G_UNI_FRONT: Outcome.UNILATERAL_VIOLATION,
    _G_FRIC_STANCE: Outcome.FRICTION_VIOLATION,
    _G_FRIC_FRONT: Outcome.FRICTION_VIOLATION,
}


class HybridSimulator:
    """Hybrid simulation of the biped under a zero-order-hold torque controller.

    Step-wise use: ``sim.reset(state0)``, then ``events = sim.step(tau_or_output)``
    once per control period, reading ``sim.state``; ``sim.finish()`` closes the log.
    `wbc.sim.loop.ClosedLoop` does exactly that with a controller.

    Args:
        biped: the robot (its Data is used by the simulator alone); Table II by default.
        config: settings; defaults as documented in `SimConfig`.
        terrain: the ground; flat z = 0 by default.
        forces: external forces with their time windows.
    """

    def __init__(
        self,
        biped: Biped | None = None,
        config: SimConfig | None = None,
        terrain: Terrain | None = None,
        forces: Sequence[ExternalForce] = (),
    ):
        self.biped = biped if biped is not None else Biped()
        self.config = config if config is not None else SimConfig()
        self.terrain = terrain if terrain is not None else Terrain()
        for name, value, cls in (
            ("biped", self.biped, Biped),
            ("config", self.config, SimConfig),
            ("terrain", self.terrain, Terrain),
        ):
            if not isinstance(value, cls):
                raise InvalidParameterError(f"{name} must be a {cls.__name__}, got {value!r}")
        self.set_forces(forces)
        c = self.config
        self._T, self._h = c.control_period, c.control_period / c.substeps
        self._xtol = c.event_time_tol / self._h
        self._stages = np.empty((4, 2 * NQ))  # RK4 slopes, reused
        self._qdd_at: tuple = (None, None)  # (state, its qdd under the held tau)
        self._model, self._data = self.biped.model, self.biped.data
        self._fast, self._sw = self.biped.fast, self.biped.frame_ids["swing_foot"]
        self._mg = self.biped.mass * self.biped.g
        self._outcome: Outcome | None = None
        self._log = SimLog(max_rows=c.max_rows)
        self._every = c.record_every  # control samples per logged row (0: none)
        self._started = False

    # ------------------------------------------------------------------ public API
    def set_forces(self, forces: Sequence[ExternalForce]) -> None:
        """Replace the external forces (also between two `step` calls, e.g. a live push).

        The forces active at the next control sample take effect from that sample.
        """
        self._loads = ForceSchedule(forces, self.biped)

    @property
    def forces(self) -> tuple[ExternalForce, ...]:
        """The external forces (`set_forces`)."""
        return self._loads.forces

    @property
    def state(self) -> SimState:
        """The measured state a controller reads (`wbc.sim.interface`; read-only arrays)."""
        if not self._started:
            raise SimulationError("no state yet: call reset(state0) first")
        if self._state is None:
            # one read-only copy of x; the other arrays are read-only and never mutated
            x = _ro(self._x)
            self._state = SimState(
                x[:NQ],
                x[NQ:],
                self._t,
                self._mode,
                self._stance,
                self._front,
                self._step,
                self._f_stance,
                self._f_front,
                self._armed,
                self._leg,
            )
        return self._state

    @property
    def tau(self) -> np.ndarray:
        """The torque (5,) [N m] held now, in the current coordinates (read-only copy).

        After a take-off forced within a period it is the controller's torque mapped by
        `relabel_torque`.
        """
        if not self._started:
            raise SimulationError("no torque yet: call reset(state0) first")
        return _ro(self._tau)

    @property
    def log(self) -> SimLog:
        return self._log

    @property
    def outcome(self) -> Outcome | None:
        """How the run ended; None while it can still be stepped."""
        return self._outcome

    def reset(self, state0: SimState) -> SimState:
        """Start a new run from `state0`; returns the (projected) initial state.

        Raises:
            SimulationError: the state is inconsistent (stance foot off the ground, a
                knee off its branch, double-support feet or rates violating eq. (7),
                or a terminal guard already violated).
        """
        if not isinstance(state0, SimState):
            raise InvalidParameterError(f"state0 must be a SimState, got {type(state0).__name__}")
        c, tol = self.config, self.config.ground_tolerance
        s0 = state0.checked("state0")
        q, v, stance, mode = s0.q, s0.v, s0.stance_foot, s0.mode
        ground = self.terrain.height(stance[0])
        if abs(stance[1] - ground) > tol:
            raise SimulationError(
                f"stance foot {stance.tolist()} is not on the ground (z = {ground:g} there)"
            )
        stance[1] = ground
        if not (q[1] > 0.0 and q[3] < 0.0):
            raise SimulationError(
                f"knees must be on their branches q2 > 0, q4 < 0; got q2 = {q[1]:g}, q4 = {q[3]:g}"
            )
        self._set_x(np.concatenate([q, v]))
        stance.setflags(write=False)
        self._stance, self._mode = stance, mode
        self._front = None
        if mode is Mode.DOUBLE:
            self._enter_double(state0.front_foot)
        self._t0 = self._t = checks.finite("state0.t", state0.t)
        self._k, self._step, self._leg = 0, s0.step, s0.stance_leg
        self._tau = np.zeros(NQ)
        self._f_stance = self._f_front = _ZERO2
        self._qdd_at = (None, None)
        self._loads.clear()
        self._loads.switch(self._t)
        self._outcome, self._state = None, None
        self._episodes = ViolationEpisodes(self._event)
        self._log = SimLog(max_rows=c.max_rows)
        self._every = c.record_every
        self._log.meta = {
            "config": {k: getattr(c, k) for k in c.__dataclass_fields__},
            "params": self.biped.params.to_dict(),
            "terrain": {"edges": list(self.terrain.edges), "heights": list(self.terrain.heights)},
        }
        height = self._swing_height(q)
        self._armed = bool(height > c.clearance) if state0.armed is None else bool(state0.armed)
        self._started = True
        self._g = g = self._guards(self._q, self._v)
        for i in (_G_BELOW, _G_FALL, _G_KNEE_STANCE, _G_KNEE_SWING):
            if g[i] <= 0.0:
                raise SimulationError(
                    f"initial state already violates the {_GUARD_NAMES[i]} guard ({g[i]:g})"
                )
        return self.state

    def step(self, u: np.ndarray | ControlOutput) -> list[Event]:
        """Hold the torques `u` over one control period; return the events of the period.

        Args:
            u: torques (5,) [N m], or a `ControlOutput`. A non-finite torque ends the
                run with `Outcome.DIVERGED` (it is never integrated).
        """
        if not self._started:
            raise SimulationError("call reset(state0) before step()")
        if self._outcome is not None:
            raise SimulationError(f"the run has ended ({self._outcome.name}); call reset()")
        tau, request = parse_output(u)
        first = len(self._log.events)
        if not math.isfinite(float(tau @ tau)):
            self._end(Outcome.DIVERGED, source="controller", tau=tau.tolist())
            return self._log.events[first:]
        self._tau = tau
        self._state = None
        if request and self._mode is Mode.DOUBLE:
            self._takeoff("requested")
        self._loads.switch(self._t)
        self._settle()
        if self._outcome is None:
            self._record_sample(self._every != 0 and self._k % self._every == 0)
            for _ in range(self.config.substeps):
                self._integrate(self._h)
                if self._outcome is not None:
                    break
        if self._outcome is None:
            self._k += 1
            self._t = self._t0 + self._k * self._T  # no accumulated round-off
        self._state = None
        return self._log.events[first:]

    def abort(self, outcome: Outcome = Outcome.CONTROLLER_FAILURE, **details: Any) -> SimLog:
        """End the run now with `outcome` (e.g. the controller found no solution)."""
        if not self._started:
            raise SimulationError("no run to abort: call reset(state0) first")
        if self._outcome is None:
            self._end(outcome, **details)
        return self._log

    def finish(self) -> SimLog:
        """End the run with `Outcome.OK` (if still running): log the final state, close episodes."""
        if self._started and self._outcome is None:
            self._end(Outcome.OK)
        return self._log

    # ------------------------------------------------------------------ discrete dynamics
    def _enter_double(self, front: Any) -> None:
        """Initial double support: fix the front foot (`initial_front_foot`) and close
        the chain exactly."""
        c = self.config
        args = (self._q, self._v, self._stance, front, self.terrain, c.ground_tolerance)
        self._set_front(initial_front_foot(self.biped, *args))
        self._complete(self._q, self._v)

    def _set_front(self, front: np.ndarray) -> None:
        front.setflags(write=False)
        self._front = front
        self._fx, self._fz = (front - self._stance).tolist()  # in the model frame

    def _complete(self, q: np.ndarray, v: np.ndarray) -> None:
        """Front-leg coordinates and rates from the independent ones (IK, eq. (9))."""
        self._fast.front_leg_ik(q, self._fx, self._fz)
        self._fast.chain_velocity(q, v)

    def _takeoff(self, reason: str, **details: Any) -> None:
        self._episodes.close_all(self._t)
        self._g = None
        self._set_x(np.concatenate(relabel(self._q, self._v)))
        self._leg = other_leg(self._leg)
        if reason != "requested":
            # The torque held over the rest of this period was computed for double
            # support in the old coordinates: keep the physical joint torques
            # (`relabel_torque`). A requested take-off comes with torques already in
            # the new coordinates.
            self._tau = relabel_torque(self._tau)
        old = self._stance
        self._stance, self._front = self._front, None
        self._mode, self._armed = Mode.SINGLE, False
        self._event(
            EventKind.TAKEOFF,
            reason=reason,
            lifted_foot=old.tolist(),
            stance_foot=self._stance.tolist(),
            **details,
        )

    def _land_swing_foot(self, residual: float) -> dict[str, Any]:
        """Put the swing foot on the ground where it is and apply the impact eq. (5)
        (the front foot is then that point); returns the event details."""
        self._episodes.close_all(self._t)
        self._g = None
        front, details = land_swing_foot(self.biped, self._q, self._v, self._stance, self.terrain)
        self._set_front(front)
        return {**details, "guard_residual": residual}

    def _touchdown(self, residual: float) -> None:
        details = self._land_swing_foot(residual)
        self._mode = Mode.DOUBLE
        self._complete(self._q, self._v)
        self._step += 1
        self._event(EventKind.TOUCHDOWN, **details, step=self._step)

    def _behind_stance(self) -> bool:
        """Whether the swing foot is behind (x below) the stance foot."""
        return float(self._fast.point(self._sw, self._q)[0]) < 0.0

    def _recontact(self, residual: float) -> None:
        """The lifted rear foot lands again: impact eq. (5) on it, then the take-off is
        undone (`relabel` back, it is the stance foot again); `step` is unchanged."""
        details = self._land_swing_foot(residual)
        self._set_x(np.concatenate(relabel(self._q, self._v)))
        self._leg = other_leg(self._leg)
        self._tau = relabel_torque(self._tau)  # the held torque, as at a forced take-off
        rear, front = self._front, self._stance
        self._stance = rear
        self._set_front(front.copy())
        self._mode = Mode.DOUBLE
        self._complete(self._q, self._v)
        self._event(EventKind.RECONTACT, **details)

    def _settle(self) -> None:
        """Instantaneous transitions at the current time: forced take-off, strict checks."""
        c = self.config
        self._contact_forces()
        if c.force_takeoff and self._mode is Mode.DOUBLE and self._f_stance[1] < 0.0:
            self._takeoff("stance normal force", stance_force=self._f_stance.tolist())
            self._contact_forces()
        for foot, f in self._feet():
            if c.strict_unilateral and f[1] < 0.0:
                self._end(Outcome.UNILATERAL_VIOLATION, foot=foot, force=f.tolist())
                return
            if c.strict_friction and f[1] > 0.0 and abs(f[0]) > c.mu * f[1]:
                self._end(Outcome.FRICTION_VIOLATION, foot=foot, force=f.tolist())
                return
        if self._g is None or self._force_guards():  # else the last step's values still hold
            self._g = self._guards(self._q, self._v, (self._f_stance, self._f_front))

    def _end(self, outcome: Outcome, **details: Any) -> None:
        """Log the final row (forces at the end state, if finite) and close the run."""
        f_stance, f_front = self._forces_at(self._q, self._v)
        if math.isfinite(float(f_stance @ f_stance + f_front @ f_front)):
            self._f_stance, self._f_front = f_stance, f_front  # else keep the last finite ones
        self._record_sample(self._every != 0)
        self._episodes.close_all(self._t)
        self._outcome = self._log.outcome = outcome
        self._event(EventKind.END, outcome=outcome.value, **details)
        self._state = None

    def _event(self, kind: EventKind, t: float | None = None, **details: Any) -> None:
        self._log.events.append(Event.make(kind, self._t if t is None else t, **details))

    # ------------------------------------------------------------------ contact forces
    def _feet(self):
        if self._mode is Mode.DOUBLE:
            return (("stance", self._f_stance), ("front", self._f_front))
        return (("stance", self._f_stance),)

    def _contact_forces(self) -> None:
        """Forces at the current state and torque (its qdd is kept as the next RK4 slope)."""
        self._f_stance, self._f_front = self._forces_at(self._q, self._v)
        self._f_stance.setflags(write=False)
        self._f_front.setflags(write=False)
        self._qdd_at = self._x, self._qdd

    def _forces_at(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(stance-foot force, front-foot force) [N] at (q, v) under the held torque
        (`contact_forces`); its qdd is kept in `_qdd`."""
        self._qdd, f_stance, f_front = contact_forces(
            self.biped,
            q,
            v,
            self._tau,
            self._mode,
            self.config.double_support,
            self._loads.active,
            self._loads.total,
        )
        return f_stance, f_front

    def _record_sample(self, row: bool = True) -> None:
        """Track violations at the current state (after `_contact_forces`); log a row if `row`."""
        if row:
            self._write_row()
        self._episodes.sample(self._t, self._feet(), self.config.mu)

    def _write_row(self) -> None:
        d = self._data
        pin.centerOfMass(self._model, d, self._q, self._v, False)  # also sets data.v
        com = self._stance + d.com[0][XZ]
        self._log.append(
            self._t,
            self._q,
            self._v,
            self._tau,
            self._mode,
            self._step,
            com,
            d.vcom[0][XZ],
            self._f_stance,
            self._f_front,
            pin.computeKineticEnergy(self._model, d),  # from data.v
            self._mg * com[1],
            self._stance,
        )

    # ------------------------------------------------------------------ flow and guards
    def _acc(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The flow's qdd; in double support q, v are first completed in place."""
        fast, active = self._fast, self._loads.active
        fext = fast.fext_at(q, active) if active else None
        if self._mode is Mode.SINGLE:
            return fast.aba(q, v, self._tau, fext)
        fast.front_leg_ik(q, self._fx, self._fz)
        return fast.closed_chain_dynamics(q, v, self._tau, self.config.double_support, fext)[0]

    def _set_x(self, x: np.ndarray) -> None:
        """Adopt x = (q, v) as the continuous state; q and v are views into it."""
        self._x, self._q, self._v = x, x[:NQ], x[NQ:]

    def _rk4(self, x0: np.ndarray, h: float) -> np.ndarray:
        """One classical RK4 step of length h [s] from x0 = (q, v), torque held."""
        k = self._stages
        x = x0.copy()
        for i, c in enumerate(_RK4_NODES):
            if i:
                x = x0 + (c * h) * k[i - 1]
                a = self._acc(x[:NQ], x[NQ:])  # in double support this completes x first
            elif self._qdd_at[0] is x0:  # the sample's forces were computed at x0, same tau
                a = self._qdd_at[1]
            else:
                a = self._acc(x[:NQ], x[NQ:])
            k[i, :NQ] = x[NQ:]
            k[i, NQ:] = a
        x = x0 + (h / 6.0) * (_RK4_WEIGHTS @ k)
        if self._mode is Mode.DOUBLE:
            self._complete(x[:NQ], x[NQ:])
        return x

    def _swing_height(self, q: np.ndarray) -> float:
        """Swing-foot height above the terrain below it [m] (single support).

        Leaves the forward kinematics of q in `data` (used by `_guards`).
        """
        foot = self._fast.point(self._sw, q)
        x, z = float(self._stance[0] + foot[0]), float(self._stance[1] + foot[1])
        return z - self.terrain.height(x)

    def _force_guards(self) -> bool:
        """Whether the current mode's guards include contact forces (so depend on tau)."""
        c = self.config
        strict = c.strict_unilateral or c.strict_friction
        return strict or (c.force_takeoff and self._mode is Mode.DOUBLE)

    def _guards(self, q: np.ndarray, v: np.ndarray, forces: tuple | None = None) -> list[float]:
        """Guard values at (q, v) in the current mode; each fires by falling through 0.

        `forces` (stance, front) may be passed when already known at (q, v).
        """
        c = self.config
        g = [_INACTIVE] * len(_GUARD_NAMES)
        double = self._mode is Mode.DOUBLE
        if double:
            pin.forwardKinematics(self._model, self._data, q)
        else:
            self._height = height = self._swing_height(q)
            if self._armed:
                g[_G_TOUCHDOWN] = height
            elif c.terminal_guards:
                g[_G_BELOW] = height + c.ground_tolerance
        if c.terminal_guards:
            com = pin.centerOfMass(self._model, self._data, _POSITION, False)
            g[_G_FALL] = float(com[2]) - c.fall_height
            g[_G_KNEE_STANCE] = float(q[1])
            if double:  # the front leg stretched: cos(q4) reaches 1
                g[_G_KNEE_SWING] = 1.0 - self._fast.front_leg_reach(q, self._fx, self._fz)[0]
            else:
                g[_G_KNEE_SWING] = -float(q[3])
        if self._force_guards():
            f_stance, lam = self._forces_at(q, v) if forces is None else forces
            feet = [(_G_UNI_STANCE, _G_FRIC_STANCE, f_stance)]
            if double:
                feet.append((_G_UNI_FRONT, _G_FRIC_FRONT, lam))
                if c.force_takeoff:
                    g[_G_TAKEOFF] = float(f_stance[1])
            for i_uni, i_fric, f in feet:
                fx, fz = f.tolist()
                rear_takes_off = c.force_takeoff and double and i_uni == _G_UNI_STANCE
                if c.strict_unilateral and not rear_takes_off:
                    g[i_uni] = fz
                if c.strict_friction and fz > 0.0:  # pulling is the unilateral guard's
                    g[i_fric] = c.mu * fz - abs(fx)
        return g

    def _integrate(self, h: float) -> None:
        """Advance by h [s], splitting at force-window edges and firing events."""
        t_end = self._t + h
        while self._outcome is None:
            dt = t_end - self._t
            if dt <= 1e-12 * h:
                break
            if self._loads.edges:
                edge = next((e for e in self._loads.edges if self._t + 1e-15 < e < t_end), None)
                if edge is not None:
                    dt = edge - self._t
                if self._loads.switch(self._t + 0.5 * dt):
                    self._settle()  # the forces jump at a window edge: re-check, new guards
                    if self._outcome is not None:
                        return
            x0, g0 = self._x, self._g
            x = self._rk4(x0, dt)
            if not math.isfinite(float(x @ x)):
                self._end(Outcome.DIVERGED, source="integrator")
                return
            g = self._guards(x[:NQ], x[NQ:])
            hits = [i for i, (a, b) in enumerate(zip(g0, g, strict=True)) if a > 0.0 >= b]
            if not hits:
                self._set_x(x)
                self._g, self._t = g, self._t + dt
                if self._mode is Mode.SINGLE and not self._armed:
                    if self._height > self.config.clearance:
                        self._armed = True
                        self._g = self._guards(self._q, self._v)
                continue
            s, i = self._locate(x0, dt, hits)
            self._set_x(self._rk4(x0, s * dt))
            self._t += s * dt
            self._fire(i)

    def _locate(self, x0: np.ndarray, dt: float, hits: list[int]) -> tuple[float, int]:
        """Earliest (step fraction, guard index) among the guards that changed sign.

        Each guard is a continuous function of the fraction s of the step (the state
        is re-integrated from x0 by one RK4 step of s dt), so Brent's method applies.
        """
        best = (2.0, hits[0])
        for i in hits:

            def guard(s: float, i: int = i) -> float:
                x = self._rk4(x0, s * dt)
                return self._guards(x[:NQ], x[NQ:])[i]

            try:
                s = brentq(guard, 0.0, 1.0, xtol=self._xtol, rtol=4 * np.finfo(float).eps)
            except (ValueError, RuntimeError):  # no clean bracket (non-finite values)
                s = 0.0 if not guard(0.0) > 0.0 else 1.0
            best = min(best, (s, i))
        return best

    def _fire(self, i: int) -> None:
        g = self._guards(self._q, self._v)
        residual = g[i]
        if i == _G_TOUCHDOWN:
            if abs(residual) > self.config.ground_tolerance:  # the guard jumped: a riser
                self._end(
                    Outcome.FOOT_BELOW_GROUND,
                    guard="terrain riser",
                    foot=(self._stance + self._fast.point(self._sw, self._q)).tolist(),
                )
                return
            self._touchdown(residual)
            self._settle()
        elif i == _G_BELOW and self.config.recontact and self._behind_stance():
            self._recontact(residual)
            self._settle()
        elif i == _G_TAKEOFF:
            self._contact_forces()
            self._takeoff("stance normal force", stance_force=self._f_stance.tolist())
            self._settle()
        else:
            self._end(_TERMINAL[i], guard=_GUARD_NAMES[i], residual=residual)


_ZERO2 = np.zeros(2)
_ZERO2.setflags(write=False)
_RK4_NODES = (0.0, 0.5, 0.5, 1.0)
_RK4_WEIGHTS = np.array([1.0, 2.0, 2.0, 1.0])


def _ro(x: np.ndarray) -> np.ndarray:
    y = x.copy()
    y.setflags(write=False)
    return y
