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
leaving the friction cone (|f_x| > mu f_z), by more than `force_tolerance` (1e-9 N: a
QP controller's force on the cone's edge lands there to round-off), is recorded as an
episode event (start, end, peak past the tolerance); it ends the run only with
`strict_unilateral` / `strict_friction`, since the paper's model holds the feet
bilaterally.

Cost. Each period is a few pinocchio calls (per RK4 stage ABA, or computeAllTerms and
the foot's Jacobian; the CoM at the sample, the guards' kinematics) with the algebra
between them compiled (`wbc.sim.plant_kernels`, on one workspace that holds the state;
the foot's drift, the kinetic energy and the guards' CoM are derived there from
pinocchio's joint data, equal to its own functions). The common periods take a fast
path each (`_plain_period` in single support, `_plain_double_period` in double
support): the general path's operations in that case, in one method.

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

from wbc import checks, compiled
from wbc.exceptions import InvalidParameterError, SimulationError
from wbc.sim.biped import LWA, NQ, Biped
from wbc.sim.contacts import (
    ViolationEpisodes,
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
    snapshot,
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

_WORLD = pin.Convention.WORLD  # ABA without loads: the cheaper of pinocchio's two conventions
_frombuffer = np.frombuffer  # of bytes: a read-only array
_F64 = np.dtype(np.float64)
_TAU_SHAPE = (NQ,)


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


# the kernels' codes used on every period (`wbc.sim.plant_kernels`; checked at load)
_XN = 24  # offset of the step-end state
_FELL = (1 << len(_GUARD_NAMES)) - 1  # `guards` bits of guards that fell through 0
_DIVERGED = 1 << (len(_GUARD_NAMES) + 1)  # `rk4_finish`: the step's end is not finite
_STANCE_PULLS, _VIOLATED = 2, 4  # `forces` status bits
_KEEP, _PREPARE, _GUARDS, _HOLD = 1, 2, 4, 8  # `sample` flags
_NOT_HELD = 8  # `sample` status: its torque was not finite
_WITH_FORCES, _COM = 1 << 18, 1 << 19  # `guard_code`'s forces and CoM flags
_STORE, _CACHED, _FRAME_DRIFT = 1, 2, 4  # `double_solve` flags
_NO_DRIFT = np.zeros(0)  # `double_solve`'s drift with FRAME_DRIFT (unused)


def _plant_kernels():
    """`wbc.sim.plant_kernels`, after `wbc.compiled.load` (compiled once, announced)."""
    compiled.load()
    from wbc.sim import plant_kernels as pk

    assert (_XN, _STANCE_PULLS, _VIOLATED) == (pk.XN, pk.STANCE_PULLS, pk.VIOLATED)
    assert (_KEEP, _PREPARE, _GUARDS, _HOLD) == (pk.KEEP, pk.PREPARE, pk.GUARDS, pk.HOLD)
    assert (_FELL, _NOT_HELD, _DIVERGED) == (pk.ARMED - 1, pk.NOT_HELD, pk.DIVERGED)
    assert (_WITH_FORCES, _COM) == (pk.guard_code(0, 0, 0, True), pk.guard_code(0, 0, 0, com=True))
    assert (_STORE, _CACHED, _FRAME_DRIFT) == (pk.STORE, pk.CACHED, pk.FRAME_DRIFT)
    return pk


class HybridSimulator:
    """Hybrid simulation of the biped under a zero-order-hold torque controller.

    Step-wise use: ``sim.reset(state0)``, then ``events = sim.step(tau_or_output)``
    once per control period, reading ``sim.state``; ``sim.finish()`` closes the log.
    `wbc.sim.loop.ClosedLoop` does exactly that with a controller. The settings of
    `config` and the `terrain` are read at `reset`.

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
        self._started = False
        self._bind_kernels()
        self.set_forces(forces)
        c = self.config
        self._T, self._h = c.control_period, c.control_period / c.substeps
        self._xtol = c.event_time_tol / self._h
        self._fast, self._sw = self.biped.fast, self.biped.frame_ids["swing_foot"]
        self._outcome: Outcome | None = None
        self._log = SimLog(max_rows=c.max_rows)
        self._every = c.record_every  # control samples per logged row (0: none)

    def _bind_kernels(self) -> None:
        """The workspace (state, torque, forces, guards live there), its views and kernels."""
        pk = self._pk = _plant_kernels()
        ws = self._ws = pk.Workspace(self.biped)
        self._w, self._tab = ws.w, ws.tab_address
        self._x, self._q, self._v = ws.x, ws.q, ws.v
        self._qs, self._vs, self._qn, self._vn = ws.qs, ws.vs, ws.qn, ws.vn
        self._tau, self._fs, self._ff = ws.tau, ws.forces[:2], ws.forces[2:]
        self._xf = ws.w[pk.X : pk.F + 4]  # x and the sample's forces, one snapshot
        self._ddq, self._nle, self._qdd_double = ws.ddq, ws.nle, ws.qdd_double
        self._states = {pk.X: (ws.q, ws.v), pk.XN: (ws.qn, ws.vn)}
        self._model, self._data = self.biped.model, self.biped.data
        self._zero = np.zeros(NQ)
        self._cached = self._terms_x = self._terms_stored = False
        self._prepared: float | None = None  # the step of h [s] the sample has begun
        self._row_address = 0  # the log row reserved for the current sample (0: none)
        self._hold_torque, self._hold_solve, self._sample = pk.hold_torque, pk.hold_solve, pk.sample
        self._rk4_begin, self._rk4_stage = pk.rk4_begin, pk.rk4_stage
        self._double_solve = pk.double_solve
        self._guards_k, self._chain_rates = pk.guards, pk.close_chain_rates
        self._stage_chain = pk.chain_code(pk.XS, True)  # close a stage state's chain
        self._end_chain = pk.chain_code(pk.XN, True)
        self._step_end = pk.guard_code(pk.XN, pk.FG, 1)  # guards of a step, adopted if none fell
        self._step_end_forces = pk.guard_code(pk.XN, pk.FG, 1, True)  # ... with its forces
        self._at_sample = pk.guard_code(pk.X, pk.F, 2)  # new guards at a sample's forces
        self._at_x = pk.guard_code(pk.X, pk.FG, 2)  # new guards at x
        self._probe_x = pk.guard_code(pk.X, pk.FG, 0)  # values at x only
        self._probe_end = pk.guard_code(pk.XN, pk.FG, 0)
        self._plain_refs = (
            self._model, self._data, ws.q, ws.v, ws.tau, self._tab, ws.qs, ws.vs, ws.qn,
            pk.sample, pk.rk4_stage, pk.rk4_finish,
        )  # fmt: skip
        self._double_refs = (
            self._model, self._data, ws.q, ws.v, ws.qn, ws.vn, ws.qdd_double, self._tab,
        )  # fmt: skip
        self._stage_refs = (
            self._model, self._data, ws.qs, ws.vs, ws.qn, self.biped.frame_ids["swing_foot"],
            self._tab, ws.nle, pk.rk4_stage_double, pk.close_chain_rates,
        )  # fmt: skip

    # ------------------------------------------------------------------ public API
    def set_forces(self, forces: Sequence[ExternalForce]) -> None:
        """Replace the external forces (also between two `step` calls, e.g. a live push).

        The forces active at the next control sample take effect from that sample.
        """
        self._loads = ForceSchedule(forces, self.biped)
        self._loads_changed()
        if self._started:
            self._set_plain()

    @property
    def forces(self) -> tuple[ExternalForce, ...]:
        """The external forces (`set_forces`)."""
        return self._loads.forces

    @property
    def state(self) -> SimState:
        """The measured state a controller reads (`wbc.sim.interface`; read-only arrays)."""
        if not self._started:
            raise SimulationError("no state yet: call reset(state0) first")
        state = self._state
        if state is None:
            # one read-only copy of x and the forces; the other arrays are never mutated
            xf = _frombuffer(self._xf.tobytes())
            state = self._state = snapshot(
                xf[:NQ],
                xf[NQ : 2 * NQ],
                self._t,
                self._mode,
                self._stance,
                self._front,
                self._step,
                xf[2 * NQ : 2 * NQ + 2],
                xf[2 * NQ + 2 :],
                self._armed,
                self._leg,
            )
        return state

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
        self._ws.set_config(c)
        self._ws.set_terrain(self.terrain.edges, self.terrain.heights)
        self._strict = c.strict_unilateral or c.strict_friction
        self._mu, self._force_tol = c.mu, c.force_tolerance
        self._set_x(np.concatenate([q, v]))
        stance.setflags(write=False)
        self._set_stance(stance)
        self._set_mode(mode)
        self._front = None
        if mode is Mode.DOUBLE:
            self._enter_double(state0.front_foot)
        self._t0 = self._t = checks.finite("state0.t", state0.t)
        self._k, self._leg = 0, s0.stance_leg
        self._set_step(s0.step)
        self._tau[:] = 0.0
        self._fs[:] = self._ff[:] = 0.0
        self._fstatus, self._row_address = 0, 0
        self._loads.clear()
        self._switch_loads(self._t)
        self._outcome, self._state = None, None
        self._episodes = ViolationEpisodes(self._event)
        self._log = SimLog(max_rows=c.max_rows)
        self._every = c.record_every
        self._substeps = c.substeps
        self._log.meta = {
            "config": {k: getattr(c, k) for k in c.__dataclass_fields__},
            "params": self.biped.params.to_dict(),
            "terrain": {"edges": list(self.terrain.edges), "heights": list(self.terrain.heights)},
        }
        height = self._swing_height(q)
        self._set_armed(bool(height > c.clearance) if state0.armed is None else bool(state0.armed))
        self._started = True
        self._guards(self._pk.X, self._at_x)
        self._g_valid = True
        g = self._ws.guard_values()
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
        tau, request = (u.tau, bool(u.request_takeoff)) if type(u) is ControlOutput else (u, False)
        if not (type(tau) is np.ndarray and tau.dtype is _F64 and tau.shape == _TAU_SHAPE):
            tau, request = parse_output(u)  # else what a control loop passes, used as is
        events = self._log.events
        first = len(events)
        plain = 0 if request else self._plain
        if plain == 2 and not self._terms_x:  # no kept terms at x (after a touchdown)
            plain = 0
        if not plain and not self._hold_torque(self._tab, tau):  # held only if finite
            self._end(Outcome.DIVERGED, source="controller", tau=tau.tolist())
            return events[first:]
        self._state = None
        every = self._every
        if every != 0 and self._k % every == 0:  # the sample's row, filled with its forces
            self._row_address = self._log.row_address()
        if plain == 1:
            self._plain_period(tau)
        elif plain == 2:
            self._plain_double_period(tau)
        else:
            if request and self._mode is Mode.DOUBLE:
                self._takeoff("requested")
            if self._loads.forces:
                self._switch_loads(self._t)
            self._settle()
            if self._outcome is None:
                self._record_sample()
                for _ in range(self._substeps):
                    self._integrate(self._h)
                    if self._outcome is not None:
                        break
        if self._outcome is None:
            self._k += 1
            self._t = self._t0 + self._k * self._T  # no accumulated round-off
        self._state = None
        return events[first:]

    def _plain_period(self, u: np.ndarray) -> None:
        """The period of `step` in single support's common case (`_plain` 1) under the
        torque u: the operations of `_settle`, `_record_sample` and `_integrate` there,
        without their other cases (u is held by the sample's kernel, if finite)."""
        model, data, q, v, tau, tab, qs, vs, qn, sample, stage, finish = self._plain_refs
        # the sample (`_contact_forces`), with the first RK4 stage
        pin.aba(model, data, q, v, u, _WORLD)
        pin.centerOfMass(model, data, q, v, self._ddq, False)
        row, t = self._row_address, self._t
        h = (t + self._h) - t  # the step `_integrate` takes
        status = sample(tab, u, _PREPARE | _HOLD, row, t, h)
        if status & _NOT_HELD:
            self._end(Outcome.DIVERGED, source="controller", tau=u.tolist())
            return
        self._fstatus, self._row_address, self._cached = status, 0, True
        if not self._g_valid:  # after an event: new guards, at the sample's kinematics
            pin.updateFramePlacement(model, data, self._sw)
            self._guards_k(tab, self._at_sample)
            self._g_valid = True
        if status & _VIOLATED or self._episodes.open:
            self._episodes.sample(t, self._feet(), self._mu, self._force_tol)
        # the RK4 step (`_rk4`), from the prepared first stage
        pin.aba(model, data, qs, vs, tau, _WORLD)
        stage(tab)
        pin.aba(model, data, qs, vs, tau, _WORLD)
        stage(tab)  # ... and XN's q
        pin.aba(model, data, qs, vs, tau, _WORLD)
        # XN and its guards (`_guards`), the step adopted if none fell through 0
        pin.framesForwardKinematics(model, data, qn)
        bits = finish(tab, self._step_end | _COM)
        if bits & _DIVERGED:
            self._end(Outcome.DIVERGED, source="integrator")
            return
        if bits & _FELL:
            self._step_event(h, bits)
            self._integrate_to(t + self._h, self._h)
            return
        self._cached = False
        self._t = t + h
        if bits:  # the touchdown has just been armed
            self._armed = True

    def _plain_double_period(self, u: np.ndarray) -> None:
        """The period of `step` in double support's common case (`_plain` 2, the closed
        chain's terms at x kept by the last step's end) under the torque u: the
        operations of `_settle`, `_record_sample` and `_integrate` there.

        Skipped, as they do nothing here: the loads' switch and resolution (no external
        forces), the strict checks (off) and the cases of `_contact_forces`,
        `_dynamics` and `_guards` that this one excludes: the sample solves from the
        kept terms (`hold_solve`, as `_contact_forces` does with `_terms_x`), the
        step's guards need XN's forces (its terms kept for the next sample,
        `_end_terms`). The plant's take-off at the sample and the events within the
        step go the general way (`_forced_takeoff`, `_step_event`).
        """
        model, data, q, v, qn, vn, acc, tab = self._double_refs
        if not self._hold_solve(tab, u):  # held only if finite
            self._end(Outcome.DIVERGED, source="controller", tau=u.tolist())
            return
        # the sample (`_contact_forces`), with the first RK4 stage and the guards at x
        pin.centerOfMass(model, data, q, v, acc, False)
        row, t = self._row_address, self._t
        h = (t + self._h) - t  # the step `_integrate` takes
        status = self._sample(tab, u, _PREPARE | _GUARDS, row, t, h)
        self._fstatus, self._cached, self._prepared, self._g_valid = status, True, None, True
        if status & _STANCE_PULLS:  # `_settle`'s take-off, then the period as `step`'s
            self._forced_takeoff()
            self._record_sample()
            self._integrate(self._h)
            return
        self._record_sample()
        # the RK4 step (`_rk4`) from the prepared first stage, XN's guards with its forces
        if not self._double_stages(3):
            self._end(Outcome.DIVERGED, source="integrator")
            return
        pin.centerOfMass(model, data, qn, vn, self._end_terms(True), False)
        bits = self._guards_k(tab, self._step_end_forces)
        if bits & _FELL:
            self._step_event(h, bits)
            self._integrate_to(t + self._h, self._h)
            return
        self._cached = False  # the step adopted (x = XN, its terms kept: `_terms_x`)
        self._t = t + h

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

    # ------------------------------------------------------------------ discrete state
    # mirrored into the workspace, which the kernels read
    def _set_x(self, x: np.ndarray) -> None:
        """Adopt x = (q, v) as the continuous state (copied into the workspace)."""
        self._x[:] = x
        # the sample's qdd (and first RK4 stage), a step end's terms: of another state
        self._cached, self._prepared, self._terms_x = False, None, False

    def _set_mode(self, mode: Mode) -> None:
        pk, w = self._pk, self._w
        self._mode = mode
        w[pk.DOUBLE], w[pk.MODE_VALUE] = mode is Mode.DOUBLE, int(mode)
        c = self.config
        force_takeoff = c.force_takeoff and mode is Mode.DOUBLE
        self._force_guards_on = c.strict_unilateral or c.strict_friction or force_takeoff
        self._loads_changed()
        self._set_plain()

    def _set_plain(self) -> None:
        """The fast period `step` takes (0: none): without external forces, with one RK4
        step per period and no strict contact checks, 1 (`_plain_period`) in single
        support, 2 (`_plain_double_period`) in double support with the forced take-off
        on (its guard needs the step end's forces, whose terms the next sample reuses)."""
        c = self.config
        plain = not self._loads.forces and c.substeps == 1
        plain = plain and not (c.strict_unilateral or c.strict_friction)
        if self._mode is Mode.SINGLE:
            self._plain = 1 if plain else 0
        else:
            self._plain = 2 if plain and c.force_takeoff else 0

    def _set_armed(self, armed: bool) -> None:
        self._armed = armed
        self._w[self._pk.ARMED_FLAG] = armed

    def _set_step(self, step: int) -> None:
        self._step = step
        self._w[self._pk.STEP] = step

    def _set_stance(self, stance: np.ndarray) -> None:
        self._stance = stance
        self._w[self._pk.STANCE : self._pk.STANCE + 2] = stance

    def _set_front(self, front: np.ndarray) -> None:
        front.setflags(write=False)
        self._front = front
        self._w[self._pk.FRONT : self._pk.FRONT + 2] = front - self._stance  # model frame

    def _switch_loads(self, t: float) -> bool:
        """`ForceSchedule.switch` at t [s]; True if the active loads changed."""
        changed = self._loads.switch(t)
        self._loads_changed()
        return changed

    def _loads_changed(self) -> None:
        """The loads' total force and flags for the kernels (with loads, a double-support
        stage state's chain is closed after they are resolved there, in Python)."""
        pk, w = self._pk, self._w
        w[pk.LOAD : pk.LOAD + 2] = self._loads.total
        loaded = bool(self._loads.active)
        w[pk.LOADED] = loaded
        w[pk.IK] = w[pk.DOUBLE] != 0.0 and not loaded

    # ------------------------------------------------------------------ discrete dynamics
    def _enter_double(self, front: Any) -> None:
        """Initial double support: fix the front foot (`initial_front_foot`) and close
        the chain exactly."""
        c = self.config
        args = (self._q, self._v, self._stance, front, self.terrain, c.ground_tolerance)
        self._set_front(initial_front_foot(self.biped, *args))
        self._complete()

    def _complete(self) -> None:
        """Front-leg coordinates and rates of x from the independent ones (IK, eq. (9))."""
        pk = self._pk
        pk.close_chain_ik(self._tab, pk.X)
        jac = pin.computeFrameJacobian(self._model, self._data, self._q, self._sw, LWA)
        self._chain_rates(self._tab, jac, pk.chain_code(pk.X, True))
        self._cached, self._prepared, self._terms_x = False, None, False

    def _takeoff(self, reason: str, **details: Any) -> None:
        self._episodes.close_all(self._t)
        self._g_valid = False
        self._set_x(np.concatenate(relabel(self._q, self._v)))
        self._leg = other_leg(self._leg)
        if reason != "requested":
            # The torque held over the rest of this period was computed for double
            # support in the old coordinates: keep the physical joint torques
            # (`relabel_torque`). A requested take-off comes with torques already in
            # the new coordinates.
            self._tau[:] = relabel_torque(self._tau)
        old = self._stance
        self._set_stance(self._front)
        self._front = None
        self._set_mode(Mode.SINGLE)
        self._set_armed(False)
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
        self._g_valid = False
        front, details = land_swing_foot(self.biped, self._q, self._v, self._stance, self.terrain)
        self._cached, self._prepared, self._terms_x = False, None, False  # x changed in place
        self._set_front(front)
        return {**details, "guard_residual": residual}

    def _touchdown(self, residual: float) -> None:
        details = self._land_swing_foot(residual)
        self._set_mode(Mode.DOUBLE)
        self._complete()
        self._set_step(self._step + 1)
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
        self._tau[:] = relabel_torque(self._tau)  # the held torque, as at a forced take-off
        rear, front = self._front, self._stance
        self._set_stance(rear)
        self._set_front(front.copy())
        self._set_mode(Mode.DOUBLE)
        self._complete()
        self._event(EventKind.RECONTACT, **details)

    def _settle(self) -> None:
        """Instantaneous transitions at the current time: forced take-off, strict checks."""
        # new guards at the sample: with its forces, in double support in the same kernel
        renew = not self._g_valid or self._force_guards_on
        merged = renew and self._mode is Mode.DOUBLE
        status = self._contact_forces(guards=merged)
        if status & _STANCE_PULLS and self._mode is Mode.DOUBLE and self.config.force_takeoff:
            self._forced_takeoff()
        elif renew and not merged:  # else the last step's values still hold
            self._guards(self._pk.X, self._at_sample)
        self._g_valid = True
        if self._strict:
            c = self.config
            tol = c.force_tolerance
            for foot, f in self._feet():
                if c.strict_unilateral and f[1] < -tol:
                    self._end(Outcome.UNILATERAL_VIOLATION, foot=foot, force=f.tolist())
                    return
                if c.strict_friction and f[1] > 0.0 and abs(f[0]) > c.mu * f[1] + tol:
                    self._end(Outcome.FRICTION_VIOLATION, foot=foot, force=f.tolist())
                    return

    def _forced_takeoff(self) -> None:
        """The stance (rear) normal force fell through 0 at the sample (`force_takeoff`):
        take off, then the sample again in single support, with new guards there."""
        self._takeoff("stance normal force", stance_force=self._fs.tolist())
        self._contact_forces()
        self._guards(self._pk.X, self._at_sample)
        self._g_valid = True

    def _end(self, outcome: Outcome, **details: Any) -> None:
        """Log the final row (forces at the end state, if finite) and close the run."""
        if self._every != 0 and not self._row_address:  # else the sample's, rewritten
            self._row_address = self._log.row_address()
        self._contact_forces(keep=True)
        self._record_sample()
        self._episodes.close_all(self._t)
        self._outcome = self._log.outcome = outcome
        self._event(EventKind.END, outcome=outcome.value, **details)
        self._state = None

    def _event(self, kind: EventKind, t: float | None = None, **details: Any) -> None:
        self._log.events.append(Event.make(kind, self._t if t is None else t, **details))

    # ------------------------------------------------------------------ contact forces
    def _feet(self):
        """(name, force (x, z) [N]) of the feet in contact at the last sample (views)."""
        if self._mode is Mode.DOUBLE:
            return (("stance", self._fs), ("front", self._ff))
        return (("stance", self._fs),)

    def _contact_forces(self, keep: bool = False, guards: bool = False) -> int:
        """The sample: accelerations and ground forces at x under the held torque (into
        the workspace with the CoM, its velocity and the kinetic energy, and into the
        reserved log row if any; its qdd is the first slope of the next RK4 step, whose
        first stage is prepared), the last finite forces kept if `keep` (the end) and the
        new ones are not; `guards`: new guards there, in double support (`sample`'s
        GUARDS). Returns the status bits of `wbc.sim.plant_kernels.sample`. In double
        support the closed chain's terms of the step that ended here are reused."""
        model, data, q, v = self._model, self._data, self._q, self._v
        if self._mode is Mode.SINGLE and not self._loads.active:
            pin.aba(model, data, q, v, self._tau, _WORLD)
            qdd = self._ddq
        elif self._terms_x and not self._loads.active:
            self._double_solve(self._tab, self._zero, self._zero, _CACHED)
            qdd = self._qdd_double
        else:
            qdd = self._dynamics(q, v, self._pk.X, False)
        pin.centerOfMass(model, data, q, v, qdd, False)
        t = self._t
        h = (t + self._h) - t  # the first step `_integrate` takes from here
        flags = (_KEEP if keep else _PREPARE) | (_GUARDS if guards else 0)
        status = self._sample(self._tab, self._tau, flags, self._row_address, t, h)
        self._fstatus, self._cached, self._prepared = status, True, None if keep else h
        return status

    def _acceleration_at(self, s: int, store: bool = False) -> None:
        """Accelerations at the state at offset s (a guard's) and pinocchio's CoM with
        them, for its ground forces (`guards` with the forces flag); `store`: keep the
        closed chain's terms for a sample there (`_contact_forces`)."""
        q, v = self._states[s]
        qdd = self._dynamics(q, v, s, store)
        pin.centerOfMass(self._model, self._data, q, v, qdd, False)

    def _dynamics(self, q: np.ndarray, v: np.ndarray, s: int, store: bool) -> np.ndarray:
        """qdd at the state at offset s (views q, v) under the held torque and loads, by
        ABA or the closed chain (its state not modified; at XN, just completed, its
        Jacobian is the completion's); a view (data.ddq or ACC). `store`: keep the
        chain's terms (without loads)."""
        model, data = self._model, self._data
        active = self._loads.active
        fext = self._fast.fext_at(q, active) if active else None
        if self._mode is Mode.SINGLE:
            if fext is None:
                pin.aba(model, data, q, v, self._tau, _WORLD)
            else:
                pin.aba(model, data, q, v, self._tau, fext)
            return self._ddq
        if fext is None and s == _XN:
            return self._end_terms(store)
        drift, r = self._double_terms(q, v, s, False, fext, s != _XN)
        return self._double_qdd(drift.vector, r, _STORE if store and fext is None else 0)

    def _end_terms(self, store: bool) -> np.ndarray:
        """`_dynamics` at XN without loads: computeAllTerms there (the Jacobian is the
        completion's, `_rk4`), the drift from pinocchio's data (`FRAME_DRIFT`)."""
        pin.computeAllTerms(self._model, self._data, self._qn, self._vn)  # M, h, data.a
        flags = _FRAME_DRIFT | (_STORE if store else 0)
        return self._double_qdd(_NO_DRIFT, self._nle, flags)

    def _double_qdd(self, drift: np.ndarray, r: np.ndarray, flags: int) -> np.ndarray:
        """`double_solve` (drift, r, flags), its terms kept with `STORE` (`_terms_stored`);
        the qdd, a view of ACC."""
        self._double_solve(self._tab, drift, r, flags)
        self._terms_stored = bool(flags & _STORE)
        return self._qdd_double

    def _double_terms(
        self, q: np.ndarray, v: np.ndarray, s: int, write: bool, fext, jacobian: bool = True
    ):
        """`_chain_terms` and the foot drift Jdot qd: (its Motion, r or data.nle)."""
        r = self._chain_terms(q, v, s, write, fext, jacobian)
        return pin.getFrameClassicalAcceleration(self._model, self._data, self._sw, LWA), r

    def _chain_terms(
        self, q: np.ndarray, v: np.ndarray, s: int, write: bool, fext, jacobian: bool = True
    ) -> np.ndarray:
        """pinocchio's terms of the closed chain at the state at offset s: the foot
        Jacobian (if `jacobian`; `close_chain_rates`: JC, J34, and v3, v4 by eq. (9) if
        `write`), M and h (data.M, data.nle: computeAllTerms without loads), with loads
        r = rnea(q, v, 0, fext) = h - sum J^T f, and the joints' motion at qdd = 0 (for
        the drift, `_frame_drift`). Returns r or data.nle."""
        model, data = self._model, self._data
        if jacobian:
            jac = pin.computeFrameJacobian(model, data, q, self._sw, LWA)
            self._chain_rates(self._tab, jac, s | write << 8)  # `chain_code`
        if fext is None:
            pin.computeAllTerms(model, data, q, v)  # M, h, and data.a at qdd = 0
            return self._nle
        pin.crba(model, data, q)
        if self.config.double_support == "kkt":
            pin.nonLinearEffects(model, data, q, v)
        r = pin.rnea(model, data, q, v, self._zero, fext)
        pin.forwardKinematics(model, data, q, v, self._zero)
        return r

    def _record_sample(self) -> None:
        """Track violations at the sample (after `_contact_forces`, which filled its row)."""
        self._row_address = 0
        if self._fstatus & _VIOLATED or self._episodes.open:
            self._episodes.sample(self._t, self._feet(), self._mu, self._force_tol)

    # ------------------------------------------------------------------ flow and guards
    def _rk4(self, h: float) -> bool:
        """One classical RK4 step of length h [s] from x into XN, torque held (in double
        support each stage state is closed first, and XN at the end); False if XN is not
        finite."""
        tab, cached = self._tab, self._cached
        if self._prepared != h:  # else the sample has prepared the first stage
            self._rk4_begin(tab, h, cached)
        self._prepared = None
        if self._mode is Mode.DOUBLE:
            return self._double_stages(3 if cached else 4)
        qs, vs, active = self._qs, self._vs, self._loads.active
        model, data, tau, stage = self._model, self._data, self._tau, self._rk4_stage
        if active:
            fext_at = self._fast.fext_at
            for _ in range(3 if cached else 4):
                pin.aba(model, data, qs, vs, tau, fext_at(qs, active))
                sq = stage(tab)
            return math.isfinite(sq)
        if not cached:
            pin.aba(model, data, qs, vs, tau, _WORLD)
            stage(tab)
        pin.aba(model, data, qs, vs, tau, _WORLD)
        stage(tab)
        pin.aba(model, data, qs, vs, tau, _WORLD)
        stage(tab)
        pin.aba(model, data, qs, vs, tau, _WORLD)
        return math.isfinite(stage(tab))

    def _double_stages(self, n: int) -> bool:
        """The last n stages of an RK4 step in double support (`rk4_stage_double`), each
        stage state's chain closed first, then XN's rates (eq. (9)); False if XN is not
        finite."""
        model, data, qs, vs, qn, sw, tab, nle, stage, chain_rates = self._stage_refs
        active = self._loads.active
        if active:
            pk = self._pk
            for _ in range(n):
                fext = self._fast.fext_at(qs, active)  # at the stage state, before its IK
                pk.close_chain_ik(tab, pk.XS)
                stage(tab, self._chain_terms(qs, vs, pk.XS, True, fext))
        else:  # `_chain_terms` without loads, inline: the stage states' chains closed
            code = self._stage_chain
            for _ in range(n):
                chain_rates(tab, pin.computeFrameJacobian(model, data, qs, sw, LWA), code)
                pin.computeAllTerms(model, data, qs, vs)  # M, h, and data.a at qdd = 0
                stage(tab, nle)
        jac = pin.computeFrameJacobian(model, data, qn, sw, LWA)
        return math.isfinite(chain_rates(tab, jac, self._end_chain))

    def _swing_height(self, q: np.ndarray) -> float:
        """Swing-foot height above the terrain below it [m] (single support)."""
        foot = self._fast.point(self._sw, q)
        x, z = float(self._stance[0] + foot[0]), float(self._stance[1] + foot[1])
        return z - self.terrain.height(x)

    def _guards(self, s: int, code: int) -> int:
        """Guard values at the state at offset s (X or XN) in the current mode, each
        firing by falling through 0: pinocchio's kinematics there (and its contact forces
        if the guards need them), then `wbc.sim.plant_kernels.guards` (`guard_code`;
        returns its bits). At a sample (`code`) the kinematics and forces are the
        sample's."""
        model, data = self._model, self._data
        single = self._mode is Mode.SINGLE
        if code == self._at_sample:  # the sample's centerOfMass(q, v, qdd) was the last
            if single:
                pin.updateFramePlacement(model, data, self._sw)
        elif self._force_guards_on:  # the forces' centerOfMass gives kinematics and CoM
            self._acceleration_at(s, code == self._step_end)
            code |= _WITH_FORCES
            if single:
                pin.updateFramePlacement(model, data, self._sw)
        else:  # the kinematics, the CoM from them in the kernel
            q = self._states[s][0]
            if single:  # the swing foot's placement too
                pin.framesForwardKinematics(model, data, q)
            else:
                pin.forwardKinematics(model, data, q)
            code |= _COM
        return self._guards_k(self._tab, code)

    def _integrate(self, h: float) -> None:
        """Advance by h [s], splitting at force-window edges and firing events."""
        self._integrate_to(self._t + h, h)

    def _integrate_to(self, t_end: float, h: float) -> None:
        """`_integrate` up to t_end [s] (by steps of at most h [s])."""
        while self._outcome is None:
            dt = t_end - self._t
            if dt <= 1e-12 * h:
                break
            if self._loads.edges:
                edge = next((e for e in self._loads.edges if self._t + 1e-15 < e < t_end), None)
                if edge is not None:
                    dt = edge - self._t
                if self._switch_loads(self._t + 0.5 * dt):
                    self._settle()  # the forces jump at a window edge: re-check, new guards
                    if self._outcome is not None:
                        return
            if not self._rk4(dt):
                self._end(Outcome.DIVERGED, source="integrator")
                return
            self._terms_stored = False
            bits = self._guards(_XN, self._step_end)
            if bits & _FELL:
                self._step_event(dt, bits)
                continue
            # no sign change: the step was adopted (x = XN)
            self._cached, self._terms_x = False, self._terms_stored
            self._t += dt
            if bits:  # the touchdown has just been armed
                self._armed = True

    def _step_event(self, dt: float, bits: int) -> None:
        """Guards fell through 0 (`bits`) over the step of dt [s] from x: go to the
        earliest crossing and fire it."""
        s, i = self._locate(dt, [i for i in range(len(_GUARD_NAMES)) if bits >> i & 1])
        self._rk4(s * dt)
        self._set_x(self._ws.xn)
        self._t += s * dt
        self._fire(i)

    def _locate(self, dt: float, hits: list[int]) -> tuple[float, int]:
        """Earliest (step fraction, guard index) among the guards that changed sign.

        Each guard is a continuous function of the fraction s of the step (the state
        is re-integrated from x0 by one RK4 step of s dt), so Brent's method applies.
        """
        best = (2.0, hits[0])
        gn = self._pk.GN
        for i in hits:

            def guard(s: float, i: int = i) -> float:
                self._rk4(s * dt)
                self._guards(_XN, self._probe_end)
                return float(self._w[gn + i])

            try:
                s = brentq(guard, 0.0, 1.0, xtol=self._xtol, rtol=4 * np.finfo(float).eps)
            except (ValueError, RuntimeError):  # no clean bracket (non-finite values)
                s = 0.0 if not guard(0.0) > 0.0 else 1.0
            best = min(best, (s, i))
        return best

    def _fire(self, i: int) -> None:
        self._guards(self._pk.X, self._probe_x)
        residual = self._ws.guard_values()[i]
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
            self._takeoff("stance normal force", stance_force=self._fs.tolist())
            self._settle()
        else:
            self._end(_TERMINAL[i], guard=_GUARD_NAMES[i], residual=residual)


def _ro(x: np.ndarray) -> np.ndarray:
    y = x.copy()
    y.setflags(write=False)
    return y
