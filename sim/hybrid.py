"""Hybrid multibody simulation of the 5-link biped (Sec. II-B): modes, flows, guards, resets.

The model is fixed-base at the stance foot (`wbc.sim.biped`); the discrete state
holds the stance foot's world position, so world = stance foot + model frame. Modes:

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
checked there, as instantaneous transitions. RK4 at 0.1 ms (``substeps=1``) was
measured on an unforced, chaotic single-support swing: energy drift 6.5e-9 J over
1 s, 4.2e-10 J with half the step (fourth order), touchdown time 4e-12 s from a
DOP853 reference.

Impact. Eq. (5) zeroes both velocity components of the landing foot, as the paper
does; the impulse may have a pulling normal component (a grazing landing), which is
reported in the touchdown event but not prevented.

Double support. The integrated coordinates are qa = (q1, q2, q5); at every RK stage
the front leg (q3, q4) is recomputed by closed-form 2-link IK from the hip to the
fixed front foot and its rates by eq. (9). The closed chain therefore holds to
round-off (no Baumgarte term, no drift) and the independent coordinates follow the
reduced dynamics exactly.

Contact forces, at every control sample: the front foot's lambda from the
closed-chain dynamics, and the stance (base) foot's reaction from the momentum
balance, f_stance = m a_G - m g0 - lambda - sum(f_ext). Pulling (f_z < 0) or leaving
the friction cone (|f_x| > mu f_z) is recorded as an episode event (start, end,
peak); it ends the run only with `strict_unilateral` / `strict_friction`, since the
paper's model holds the feet bilaterally.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq

from wbc import checks
from wbc.exceptions import InvalidParameterError, ShapeError, SimulationError
from wbc.sim.biped import NQ, XZ, Biped
from wbc.sim.hybrid_types import (
    Event,
    EventKind,
    ExternalForce,
    Outcome,
    SimConfig,
    Terrain,
)
from wbc.sim.interface import ControlOutput, Mode, SimState, relabel, relabel_torque
from wbc.sim.sim_log import (
    _C_COM,
    _C_COM_VEL,
    _C_F_FRONT,
    _C_F_STANCE,
    _C_KINETIC,
    _C_MODE,
    _C_POTENTIAL,
    _C_Q,
    _C_STANCE,
    _C_STEP,
    _C_TAU,
    _C_V,
    SimLog,
)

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


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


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
        forces = tuple(forces)
        for f in forces:
            if not isinstance(f, ExternalForce):
                raise InvalidParameterError(f"forces must be ExternalForce objects, got {f!r}")
        self._resolved = [self.biped.resolve_loads((f.load,))[0] for f in forces]
        self.forces = forces
        self._edges = sorted({e for f in forces for e in (float(f.t_start), f.t_end)})
        self._active: list = []  # resolved loads on now, set by `_set_loads`
        self._fsum = np.zeros(2)  # their sum, world (x, z) [N]

    @property
    def state(self) -> SimState:
        """The current state (read-only arrays)."""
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
            )
        return self._state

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
        q = checks.array("state0.q", state0.q, (NQ,)).copy()
        v = checks.array("state0.v", state0.v, (NQ,)).copy()
        stance = checks.array("state0.stance_foot", state0.stance_foot, (2,)).copy()
        try:
            mode = Mode(state0.mode)
        except ValueError:
            raise InvalidParameterError(
                f"state0.mode must be a Mode, got {state0.mode!r}"
            ) from None
        if not isinstance(state0.step, int) or state0.step < 0:
            raise InvalidParameterError(f"state0.step must be an int >= 0, got {state0.step!r}")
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
        self._k, self._step = 0, state0.step
        self._tau = np.zeros(NQ)
        self._f_stance = self._f_front = _ZERO2
        self._active, self._fsum, self._qdd_at = [], np.zeros(2), (None, None)
        self._set_loads(self._t)
        self._outcome, self._state, self._episodes = None, None, {}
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
        tau, request = self._parse(u)
        first = len(self._log.events)
        if not math.isfinite(float(tau @ tau)):
            self._end(Outcome.DIVERGED, source="controller", tau=tau.tolist())
            return self._log.events[first:]
        self._tau = tau
        self._state = None
        if request and self._mode is Mode.DOUBLE:
            self._takeoff("requested")
        self._set_loads(self._t)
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
    def _parse(self, u: Any) -> tuple[np.ndarray, bool]:
        request = False
        if isinstance(u, ControlOutput):
            u, request = u.tau, bool(u.request_takeoff)
        try:
            tau = np.array(u, dtype=float)
        except (TypeError, ValueError):
            raise ShapeError(f"tau must be a numeric array of shape ({NQ},), got {u!r}") from None
        if tau.shape != (NQ,):
            raise ShapeError(f"tau must have shape ({NQ},), got {tau.shape}")
        return tau, request

    def _enter_double(self, front_world: Any) -> None:
        """Initial double support: fix the front foot (given, or where the swing foot is),
        check that it is on the ground and still, and close the chain exactly."""
        b, tol = self.biped, self.config.ground_tolerance
        here = self._stance + b._point_xz(b._sw, self._q)
        if front_world is None:
            front = here
        else:
            front = checks.array("state0.front_foot", front_world, (2,)).copy()
            if np.abs(front - here).max() > tol:
                raise SimulationError(
                    f"front foot {front.tolist()} differs from the swing foot {here.tolist()}"
                )
        ground = self.terrain.height(front[0])
        if abs(front[1] - ground) > tol:
            raise SimulationError(
                f"front foot {front.tolist()} is not on the ground (z = {ground:g} there)"
            )
        front[1] = ground
        self._set_front(front)
        foot_v = b._point_jacobian(b._sw, self._q) @ self._v
        if np.abs(foot_v).max() > tol:
            raise SimulationError(
                f"double support needs a still front foot (eq. (7)); it moves at "
                f"{foot_v.tolist()} m/s"
            )
        self._complete(self._q, self._v)

    def _set_front(self, front: np.ndarray) -> None:
        front.setflags(write=False)
        self._front = front
        self._fx, self._fz = (front - self._stance).tolist()  # in the model frame

    def _complete(self, q: np.ndarray, v: np.ndarray) -> None:
        """Front-leg coordinates and rates from the independent ones (IK, eq. (9))."""
        self.biped._front_leg_ik(q, self._fx, self._fz)
        self.biped._chain_velocity(q, v)

    def _takeoff(self, reason: str, **details: Any) -> None:
        self._close_episodes()
        self._g = None
        self._set_x(np.concatenate(relabel(self._q, self._v)))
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
        b = self.biped
        self._close_episodes()
        self._g = None
        foot = self._stance + b._point_xz(b._sw, self._q)
        foot_v = b._point_jacobian(b._sw, self._q) @ self._v
        ke = b._kinetic(self._q, self._v)
        self._set_front(np.array([foot[0], self.terrain.height(foot[0])]))
        b._front_leg_ik(self._q, self._fx, self._fz)  # moves the foot by ~residual
        v_plus, impulse, delta_e = b._impact(self._q, self._v)
        self._v[:] = v_plus
        return {
            "foot": self._front.tolist(),
            "foot_velocity": foot_v.tolist(),
            "impulse": impulse.tolist(),
            "energy_loss": -delta_e,
            "kinetic_before": ke,
            "kinetic_after": b._kinetic(self._q, self._v),
            "guard_residual": residual,
        }

    def _touchdown(self, residual: float) -> None:
        details = self._land_swing_foot(residual)
        self._mode = Mode.DOUBLE
        self._complete(self._q, self._v)
        self._step += 1
        self._event(EventKind.TOUCHDOWN, **details, step=self._step)

    def _behind_stance(self) -> bool:
        """Whether the swing foot is behind (x below) the stance foot."""
        return float(self.biped._point_xz(self.biped._sw, self._q)[0]) < 0.0

    def _recontact(self, residual: float) -> None:
        """The lifted rear foot lands again: impact eq. (5) on it, then the take-off is
        undone (`relabel` back, it is the stance foot again); `step` is unchanged."""
        details = self._land_swing_foot(residual)
        self._set_x(np.concatenate(relabel(self._q, self._v)))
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
        self._close_episodes()
        self._outcome = self._log.outcome = outcome
        self._event(EventKind.END, outcome=outcome.value, **details)
        self._state = None

    def _event(self, kind: EventKind, t: float | None = None, **details: Any) -> None:
        details = {k: _jsonable(x) for k, x in details.items()}
        self._log.events.append(Event(kind, self._t if t is None else t, details))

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
        """(stance-foot force, front-foot force) [N] at (q, v) under the held torque.

        The stance (base) force is the total momentum rate minus gravity, the front
        foot's lambda and the external forces: m a_G - m g0 - lambda - sum(f_ext).
        """
        b = self.biped
        fext = b._fext_at(q, self._active)
        if self._mode is Mode.SINGLE:
            qdd, lam = b._aba(q, v, self._tau, fext), _ZERO2
        else:
            method = self.config.double_support
            qdd, lam = b._closed_chain_dynamics(q, v.copy(), self._tau, method, fext)
            lam = lam.copy()
        self._qdd = qdd
        pin.centerOfMass(self._model, self._data, q, v, qdd, False)
        f = self.biped.mass * self._data.acom[0][XZ] - lam - self._fsum
        f[1] += self._mg
        return f, lam

    def _record_sample(self, row: bool = True) -> None:
        """Track violations at the current state (after `_contact_forces`); log a row if `row`."""
        if row:
            self._write_row()
        mu = self.config.mu
        for foot, f in self._feet():
            fx, fz = f.tolist()
            # > 0: violated [N]; a pulling contact counts as unilateral only
            pull, slip = -fz, (abs(fx) - mu * fz if fz > 0.0 else 0.0)
            if pull > 0.0 or slip > 0.0 or self._episodes:
                self._track(EventKind.UNILATERAL_VIOLATION, foot, pull)
                self._track(EventKind.FRICTION_VIOLATION, foot, slip)

    def _write_row(self) -> None:
        d = self._data
        pin.centerOfMass(self._model, d, self._q, self._v, False)  # also sets data.v
        com = self._stance + d.com[0][XZ]
        row = self._log._row()
        row[0] = self._t
        row[_C_Q] = self._q
        row[_C_V] = self._v
        row[_C_TAU] = self._tau
        row[_C_MODE] = self._mode
        row[_C_STEP] = self._step
        row[_C_COM] = com
        row[_C_COM_VEL] = d.vcom[0][XZ]
        row[_C_F_STANCE] = self._f_stance
        row[_C_F_FRONT] = self._f_front
        row[_C_KINETIC] = pin.computeKineticEnergy(self._model, d)  # from data.v
        row[_C_POTENTIAL] = self._mg * com[1]
        row[_C_STANCE] = self._stance

    def _track(self, kind: EventKind, foot: str, excess: float) -> None:
        """Open, extend or close a violation episode (excess > 0: violated, in [N])."""
        key = (kind, foot)
        ep = self._episodes.get(key)
        if excess > 0.0:
            if ep is None:
                self._episodes[key] = {"t": self._t, "peak": excess, "t_peak": self._t, "n": 1}
            else:
                ep["n"] += 1
                if excess > ep["peak"]:
                    ep["peak"], ep["t_peak"] = excess, self._t
        elif ep is not None:
            self._close(key)

    def _close(self, key: tuple[EventKind, str]) -> None:
        ep = self._episodes.pop(key)
        kind, foot = key
        details = {"foot": foot, "t_end": self._t, "peak": ep["peak"], "t_peak": ep["t_peak"]}
        self._event(kind, t=ep["t"], samples=ep["n"], **details)

    def _close_episodes(self) -> None:
        for key in list(self._episodes):
            self._close(key)

    # ------------------------------------------------------------------ flow and guards
    def _set_loads(self, t: float) -> bool:
        """Switch to the external forces active at time t [s]; True if the set changed."""
        if not self.forces:
            return False
        on = [i for i, f in enumerate(self.forces) if f.t_start <= t < f.t_end]
        active = [self._resolved[i] for i in on]
        changed = len(active) != len(self._active) or any(
            a is not b for a, b in zip(active, self._active, strict=False)
        )
        self._active = active
        self._fsum = np.zeros(2)
        for i in on:
            self._fsum += self.forces[i].force
        return changed

    def _acc(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The flow's qdd; in double support q, v are first completed in place."""
        b = self.biped
        fext = b._fext_at(q, self._active) if self._active else None
        if self._mode is Mode.SINGLE:
            return b._aba(q, v, self._tau, fext)
        b._front_leg_ik(q, self._fx, self._fz)
        return b._closed_chain_dynamics(q, v, self._tau, self.config.double_support, fext)[0]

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
        foot = self.biped._point_xz(self.biped._sw, q)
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
        c, b = self.config, self.biped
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
                g[_G_KNEE_SWING] = 1.0 - b._front_leg_reach(q, self._fx, self._fz)[0]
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
            if self._edges:
                edge = next((e for e in self._edges if self._t + 1e-15 < e < t_end), None)
                if edge is not None:
                    dt = edge - self._t
                if self._set_loads(self._t + 0.5 * dt):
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
                    foot=(self._stance + self.biped._point_xz(self.biped._sw, self._q)).tolist(),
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
