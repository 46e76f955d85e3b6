"""Bipedal SLIP template: hybrid simulation (`simulate`), its events and results.

The paper's Sec. II-A (eq. (1)) and Sec. IV-A (eq. (14)-(17)); the model itself
(parameters, springs, energy, the energy law, states) is `wbc.sim.slip_model`,
re-exported here.

Hybrid simulation (`simulate`). Modes are single support (one foot) and double
support (rear foot, front foot). Guards, all terminal `solve_ivp` events:

================  ====================================  ==============================
mode              guard                                 effect
================  ====================================  ==============================
single support    z falls to l0 sin(alpha)              touchdown -> double support
single support    x - x_foot rises through 0            VLO: one step done
single support    stance length rises to l0             failure `Outcome.FLIGHT`
double support    rear length rises to l0               take-off -> single support on
                                                        the front leg
double support    front length rises to l0              failure `Outcome.FRONT_LIFTOFF`
both              z falls to z_fall                     failure `Outcome.FALL`
both              xdot falls through 0                  failure `Outcome.BACKWARD`
================  ====================================  ==============================

Touchdown is a downward crossing, as the convention says ("falls to"): a CoM that
leaves double support below l0 sin(alpha) and rising lands its swing leg only when it
falls through that height again.

A *step* ends at a VLO (vertical leg orientation: CoM vertically above the stance foot
in single support). The VLO guard is armed only while the CoM is still behind the
stance foot, so a run started at a VLO does not stop at t = 0.

Events are located by scipy on the integrator's dense output with Brent's method
(``xtol = 4 eps``), so the state at an event lies on its guard to round-off (tested:
touchdown height within 1e-9 m of l0 sin(alpha)); no extra refinement is needed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from scipy.integrate import solve_ivp

from wbc import checks
from wbc.exceptions import InvalidParameterError, SimulationError
from wbc.sim.slip_model import (
    V_MIN,
    EnergyControl,
    Mode,
    SlipParams,
    SlipState,
    energy_gravity_offset,
    min_vlo_energy,
    slip_acceleration,
    slip_energy,
    slip_flow,
    spring_force,
    spring_kernel,
    vlo_potential,
    vlo_state,
    vlo_violation,
)

__all__ = [
    "V_MIN",
    "EnergyControl",
    "Event",
    "EventKind",
    "Mode",
    "Outcome",
    "SlipParams",
    "SlipResult",
    "SlipState",
    "StepRecord",
    "energy_gravity_offset",
    "min_vlo_energy",
    "simulate",
    "slip_acceleration",
    "slip_energy",
    "spring_force",
    "vlo_potential",
    "vlo_state",
    "vlo_violation",
]

_METHODS = ("DOP853", "RK45", "Radau")


class EventKind(Enum):
    """Guards of the hybrid SLIP (see the module docstring)."""

    TOUCHDOWN = "touchdown"
    TAKEOFF = "takeoff"
    VLO = "vlo"
    FLIGHT = "flight"
    FRONT_LIFTOFF = "front_liftoff"
    FALL = "fall"
    BACKWARD = "backward"


class Outcome(Enum):
    """How a run (or a Poincare map evaluation) ended."""

    COMPLETED = "completed"  # the requested number of steps (VLOs) was reached
    FLIGHT = "flight"  # stance spring reached l0 in single support
    FRONT_LIFTOFF = "front_liftoff"  # front spring reached l0 first in double support
    FALL = "fall"  # CoM fell to z_fall
    BACKWARD = "backward"  # forward velocity xdot became negative
    LIMIT = "limit"  # t_max (or the cap on mode switches) reached first
    SOLVER_FAILURE = "solver_failure"  # solve_ivp gave up (step size underflow)
    INADMISSIBLE = "inadmissible"  # start state outside the admissible domain

    @property
    def ok(self) -> bool:
        """True only for `COMPLETED`."""
        return self is Outcome.COMPLETED


_FAILURES = {
    EventKind.FLIGHT: Outcome.FLIGHT,
    EventKind.FRONT_LIFTOFF: Outcome.FRONT_LIFTOFF,
    EventKind.FALL: Outcome.FALL,
    EventKind.BACKWARD: Outcome.BACKWARD,
}


@dataclass(frozen=True)
class Event:
    """A guard crossing: its kind, time [s] and the state just before the reset."""

    kind: EventKind
    t: float
    state: SlipState


@dataclass(frozen=True)
class StepRecord:
    """One step, from the previous VLO (or the start) to a VLO.

    Attributes:
        index: 0-based step number.
        t_start, t_end: start and end times [s].
        t_touchdown, t_takeoff: times of the step's touchdown and take-off [s], None if
            the step had none (a run started in double support has no touchdown).
        foot_start: x of the stance foot at the start (rear foot if the run starts in
            double support) [m].
        foot_end: x of the stance foot at the end VLO [m].
        vlo: the state at the end VLO.
    """

    index: int
    t_start: float
    t_end: float
    t_touchdown: float | None
    t_takeoff: float | None
    foot_start: float
    foot_end: float
    vlo: SlipState

    @property
    def duration(self) -> float:
        """Step time [s]."""
        return self.t_end - self.t_start

    @property
    def step_length(self) -> float:
        """Distance between the two stance feet [m]."""
        return self.foot_end - self.foot_start

    @property
    def double_support_time(self) -> float:
        """Time between touchdown (or a start in double support) and take-off [s]."""
        if self.t_takeoff is None:
            return 0.0
        return self.t_takeoff - (self.t_start if self.t_touchdown is None else self.t_touchdown)


@dataclass(frozen=True)
class SlipResult:
    """Trajectory of a hybrid SLIP run.

    Sample arrays have one row per sample, N samples in time order; each mode switch
    appears twice (end of one segment, start of the next, same t).

    Attributes:
        t: times (N,) [s].
        x: CoM positions (N, 2) [m].
        v: CoM velocities (N, 2) [m/s].
        mode: `Mode` value per sample (N,) (1 single, 2 double support).
        feet: foot point of leg 0 and leg 1 per sample (N, 2, 2) [m], NaN for a leg in
            swing.
        grf_z: vertical ground reaction force of leg 0 and leg 1 (the spring force's z
            component) (N, 2) [N], 0 in swing.
        energy: total energy with the real gravity g0 (N,) [J].
        events: guard crossings in time order.
        steps: completed steps.
        outcome: how the run ended.
        final: the last state.
        message: a human-readable reason for the outcome.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    mode: np.ndarray
    feet: np.ndarray
    grf_z: np.ndarray
    energy: np.ndarray
    events: list[Event]
    steps: list[StepRecord]
    outcome: Outcome
    final: SlipState
    message: str = ""

    @property
    def grf_total(self) -> np.ndarray:
        """Summed vertical ground reaction force (N,) [N]."""
        return self.grf_z.sum(axis=1)

    def events_of(self, kind: EventKind) -> list[Event]:
        """The events of one kind."""
        return [e for e in self.events if e.kind is kind]


@dataclass
class _Samples:
    """Accumulates per-segment sample arrays of a run."""

    params: SlipParams
    chunks: list[tuple[np.ndarray, ...]] = field(default_factory=list)

    def add(self, ts: np.ndarray, ys: np.ndarray, feet: list[np.ndarray], leg: int) -> None:
        p, n = self.params, len(ts)
        x, z, xd, zd = ys
        feet_by_leg = np.full((n, 2, 2), np.nan)
        grf = np.zeros((n, 2))
        elastic = np.zeros(n)
        for i, foot in enumerate(feet):
            leg_id = leg if i == 0 else 1 - leg
            _, fz, e = spring_kernel(p.k, p.l0, x - foot[0], z - foot[1])
            feet_by_leg[:, leg_id] = foot
            grf[:, leg_id] = fz
            elastic += e
        energy = 0.5 * p.m * (xd * xd + zd * zd) + p.m * p.g * z + elastic
        mode = np.full(n, len(feet), dtype=int)
        self.chunks.append((ts, ys[:2].T, ys[2:].T, mode, feet_by_leg, grf, energy))

    def arrays(self) -> tuple[np.ndarray, ...]:
        return tuple(np.concatenate(parts) for parts in zip(*self.chunks, strict=True))


def _guard(fn: Callable[[float, np.ndarray], float], direction: int) -> Callable:
    fn.terminal, fn.direction = True, direction
    return fn


def _guards(
    params: SlipParams, feet: list[np.ndarray], z_fall: float, arm_vlo: bool
) -> list[tuple[EventKind, Callable]]:
    """The terminal events of the current mode (see the module docstring)."""
    l0, z_td = params.l0, params.z_touchdown
    (ax, az), *front = [(float(f[0]), float(f[1])) for f in feet]
    guards = [
        (EventKind.FALL, _guard(lambda t, y: y[1] - z_fall, -1)),
        (EventKind.BACKWARD, _guard(lambda t, y: y[2], -1)),
    ]
    # feet[0] is the stance foot in single support, the rear foot in double support
    first_leg_at_l0 = _guard(lambda t, y: math.hypot(y[0] - ax, y[1] - az) - l0, +1)
    if not front:
        guards += [
            (EventKind.TOUCHDOWN, _guard(lambda t, y: y[1] - z_td, -1)),
            (EventKind.FLIGHT, first_leg_at_l0),
        ]
        if arm_vlo:
            guards.append((EventKind.VLO, _guard(lambda t, y: y[0] - ax, +1)))
    else:
        (bx, bz) = front[0]
        guards += [
            (EventKind.TAKEOFF, first_leg_at_l0),
            (
                EventKind.FRONT_LIFTOFF,
                _guard(lambda t, y: math.hypot(y[0] - bx, y[1] - bz) - l0, +1),
            ),
        ]
    return guards


def simulate(
    params: SlipParams,
    state0: SlipState,
    *,
    steps: int = 1,
    t_max: float | None = None,
    energy_control: EnergyControl | None = None,
    z_fall: float | None = None,
    sample_dt: float | None = 1e-3,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    method: str = "DOP853",
) -> SlipResult:
    """Simulate the hybrid bipedal SLIP, eq. (1) (or eq. (17) with energy control).

    Runs until `steps` VLOs have been crossed (the start does not count, even at a
    VLO), or a failure guard fires, or t reaches `t_max`. Failures are returned as
    the result's `outcome`, never raised.

    Args:
        params: SLIP parameters (params.E is not used: the energy is the state's).
        state0: initial state, at t = 0.
        steps: number of steps (VLO crossings) to run, >= 1.
        t_max: time limit [s]; default 5 s per requested step.
        energy_control: if given, the energy-controlled SLIP g_v = g0 + Delta g,
            eq. (16)-(17), so that dE/dt = k_E (E_d - E).
        z_fall: CoM height [m] below which the run is a `Outcome.FALL`; default l0 / 2.
        sample_dt: sampling period of the returned trajectory [s]; None returns the
            integrator's own steps only (faster; used by the Poincare map).
        rtol, atol: `solve_ivp` tolerances.
        method: `solve_ivp` method, one of "DOP853", "RK45", "Radau".

    Returns:
        The trajectory, events, step records and outcome.

    Raises:
        InvalidParameterError: a setting is out of range.
        SimulationError: the initial state is inconsistent (a leg longer than l0).
    """
    steps = int(checks.positive("steps", steps))
    t_max = 5.0 * steps if t_max is None else checks.positive("t_max", t_max, "s")
    z_fall = 0.5 * params.l0 if z_fall is None else checks.finite("z_fall", z_fall)
    if sample_dt is not None:
        sample_dt = checks.positive("sample_dt", sample_dt, "s")
    rtol, atol = checks.positive("rtol", rtol), checks.positive("atol", atol)
    if method not in _METHODS:
        raise InvalidParameterError(f"method must be one of {', '.join(_METHODS)}, got {method!r}")
    for i, foot in enumerate(state0.feet):
        length = float(np.linalg.norm(state0.x - foot))
        if not 0.0 < length <= params.l0 * (1.0 + 1e-9):
            raise SimulationError(
                f"leg {i} of the initial state has length {length:.9g} m; a foot on the"
                f" ground needs a length in (0, l0 = {params.l0:g}] m"
            )

    t, y = 0.0, np.concatenate([state0.x, state0.v])
    feet, leg = list(state0.feet), state0.leg
    events: list[Event] = []
    records: list[StepRecord] = []
    samples = _Samples(params)
    step_t0, step_foot0, t_td, t_to = 0.0, float(feet[0][0]), None, None
    arm_vlo = len(feet) == 1 and y[0] < feet[0][0]
    outcome, message = None, ""
    if y[1] <= z_fall:
        outcome, message = Outcome.FALL, f"initial height {y[1]:.6g} m <= z_fall {z_fall:g} m"
    elif y[2] < 0.0:
        outcome, message = Outcome.BACKWARD, f"initial forward velocity {y[2]:.6g} m/s < 0"
    if outcome is not None:
        events.append(Event(EventKind[outcome.name], t, state0))
        samples.add(np.array([t]), y[:, None], feet, leg)

    # a step needs at most 3 segments; the cap is a safety net against a Zeno loop
    for _ in range(4 * steps + 4):
        if outcome is not None:
            break
        guards = _guards(params, feet, z_fall, arm_vlo)
        t_eval = None
        if sample_dt is not None:
            t_eval = np.arange(math.floor(t / sample_dt) + 1, t_max / sample_dt) * sample_dt
            t_eval = np.append(t_eval, t_max)  # so that a run hitting t_max ends there
        sol = solve_ivp(
            slip_flow(params, feet, energy_control),
            (t, t_max),
            y,
            method=method,
            rtol=rtol,
            atol=atol,
            t_eval=t_eval,
            events=[fn for _, fn in guards],
        )
        fired = [(te[0], i) for i, te in enumerate(sol.t_events) if len(te)]
        if sol.status == 1 and fired:
            t_e, i = min(fired)
            kind, y_e = guards[i][0], sol.y_events[i][0]
        else:
            t_e, kind, y_e = float(sol.t[-1]), None, sol.y[:, -1]
        if t_eval is None:  # the solver's steps, from t to t_e
            samples.add(sol.t, sol.y, feet, leg)
        else:  # t_eval lacks the segment's start and its terminal event
            ts, ys = np.append(t, sol.t), np.column_stack([y, sol.y])
            if kind is not None:
                ts, ys = np.append(ts, t_e), np.column_stack([ys, y_e])
            samples.add(ts, ys, feet, leg)
        t, y = float(t_e), np.array(y_e)
        state = SlipState(y[:2], y[2:], tuple(feet), leg)

        if kind is None:
            outcome = Outcome.SOLVER_FAILURE if sol.status == -1 else Outcome.LIMIT
            message = sol.message if sol.status == -1 else f"t_max = {t_max:g} s reached"
            break
        events.append(Event(kind, t, state))
        if kind in _FAILURES:
            outcome, message = _FAILURES[kind], f"{kind.value} at t = {t:.6f} s"
        elif kind is EventKind.TOUCHDOWN:
            feet.append(np.array([y[0] + params.l0 * math.cos(params.alpha), 0.0]))
            t_td = t
        elif kind is EventKind.TAKEOFF:
            feet, leg, t_to = [feet[1]], 1 - leg, t
            arm_vlo = y[0] < feet[0][0]
        else:  # VLO
            foot = float(feet[0][0])
            records.append(
                StepRecord(len(records), step_t0, t, t_td, t_to, step_foot0, foot, state)
            )
            step_t0, step_foot0, t_td, t_to, arm_vlo = t, foot, None, None, False
            if len(records) >= steps:
                outcome, message = Outcome.COMPLETED, f"{steps} step(s) completed"
    if outcome is None:
        outcome, message = Outcome.LIMIT, "too many mode switches without completing the steps"

    tt, xx, vv, mode, feet_arr, grf, energy = samples.arrays()
    return SlipResult(
        t=tt,
        x=xx,
        v=vv,
        mode=mode,
        feet=feet_arr,
        grf_z=grf,
        energy=energy,
        events=events,
        steps=records,
        outcome=outcome,
        final=SlipState(y[:2], y[2:], tuple(feet), leg),
        message=message,
    )
