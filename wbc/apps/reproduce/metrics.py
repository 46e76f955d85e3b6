"""Numbers of the paper reproduction computed from a walking run: the converged gait,
contact-force violations, the SLIP energy across touchdowns (and what makes it jump)
and its rate, and the CoM motion and spring forces compared with the SLIP's at equal
phase, with the phase lag as a number of its own."""

from __future__ import annotations

import math

import numpy as np

from wbc.apps.walk import WalkResult
from wbc.sim.gait import phase_profiles
from wbc.sim.hybrid import EventKind
from wbc.sim.slip import SlipResult
from wbc.sim.slip_poincare import GaitMetrics

#: contact-force violations up to this are round-off, not physics [N]
FORCE_TOL = 1.0
#: steps averaged for the converged gait (fixed point, step length, speed)
LAST = 5


def mean_gait(result: WalkResult, last: int = LAST) -> dict[str, float]:
    """Step length [m], step time [s] and speed [m/s] averaged over the last steps."""
    tail = result.steps[-last:]
    if not tail:
        return {"step_length": math.nan, "step_time": math.nan, "speed": math.nan}
    return {
        "step_length": float(np.mean([s.step_length for s in tail])),
        "step_time": float(np.mean([s.step_time for s in tail])),
        "speed": float(np.mean([s.step_length / s.step_time for s in tail])),
    }


def violations(
    result: WalkResult,
    kind: EventKind = EventKind.UNILATERAL_VIOLATION,
    tol: float = FORCE_TOL,
    held: bool = False,
) -> tuple[float, float]:
    """Duration [s] and peak [N] of the plant's violation episodes of one kind.

    Uses the plant's own episodes (`wbc.sim.hybrid.EventKind`): a pulling contact
    (UNILATERAL_VIOLATION, peak = the pull) or a force outside the friction cone
    (FRICTION_VIOLATION, peak = the excess). Episodes whose peak is at most `tol`
    [N] are round-off of the constrained solve and are left out. So are (unless
    `held`, which selects only them) the one-sample episodes of a touchdown's control
    period: its torque was computed for single support and is held (zero-order hold)
    after the impact, before the controller sees the new contact.
    """
    log = result.log
    dt = log.meta.get("config", {}).get("control_period") or float(np.median(np.diff(log.t)))
    touchdowns = [e.t for e in log.events_of(EventKind.TOUCHDOWN)]

    def in_touchdown_period(e) -> bool:
        return int(e.details["samples"]) == 1 and any(0.0 <= e.t - t < dt for t in touchdowns)

    episodes = [
        e for e in log.events_of(kind) if e.details["peak"] > tol and in_touchdown_period(e) == held
    ]
    peak = max((float(e.details["peak"]) for e in episodes), default=0.0)
    return dt * sum(int(e.details["samples"]) for e in episodes), peak


def touchdown_rows(result: WalkResult) -> list[int]:
    """Rows of the controller log at each touchdown (those with a row before and after)."""
    t = result.controller_log["t"]
    rows = [int(np.searchsorted(t, e.t)) for e in result.log.events_of(EventKind.TOUCHDOWN)]
    return [j for j in rows if 2 <= j < len(t) - 1]


def energy_jumps(result: WalkResult) -> np.ndarray:
    """Change of the SLIP energy of the CoM state across each touchdown [J].

    The impulse changes the CoM velocity, so this differs from the robot's
    kinetic-energy loss of eq. (6) (`StepMetrics.impact_energy_loss`).
    """
    e = result.controller_log["slip_energy"]
    return np.array([e[j + 1] - e[j - 2] for j in touchdown_rows(result)])


def energy_rate(result: WalkResult, guard: float = 2e-3) -> float:
    """Least-squares rate k of dE/dt = k (E_d - E) away from contact events [1/s].

    Eq. (15) makes it k_E when the CoM follows the template exactly; `guard` [s]
    around each touchdown and take-off is left out (the jumps of the impacts).
    """
    c, p = result.controller_log, result.params
    t, e = c["t"], c["slip_energy"]
    if len(t) < 3:
        return math.nan
    err = (p.E_d if p.E_d is not None else result.gait.params.E) - e
    rate = np.gradient(e, t)
    keep = np.ones(len(t), dtype=bool)
    for ev in result.log.events:
        if ev.kind in (EventKind.TOUCHDOWN, EventKind.TAKEOFF):
            keep &= np.abs(t - ev.t) > guard
    den = float(err[keep] @ err[keep])
    return float(rate[keep] @ err[keep]) / den if den > 0 else math.nan


def new_spring_potential(result: WalkResult) -> np.ndarray:
    """Potential of the new leg's virtual spring as it engages, per touchdown of
    `touchdown_rows` (aligned with `energy_jumps`) [J]: 0.5 k (l0 - l)^2 for a leg
    (new foot to CoM) of length l < l0 at the touchdown, else 0.

    The SLIP's leg lands at exactly l0 (no potential); a robot foot that lands closer to
    the CoM starts its spring compressed, which adds this much to the SLIP energy of the
    CoM state at the touchdown.
    """
    p, log = result.gait.params, result.log
    t = result.controller_log["t"]
    rows = set(touchdown_rows(result))
    out = []
    for e in log.events_of(EventKind.TOUCHDOWN):
        if int(np.searchsorted(t, e.t)) not in rows:
            continue
        j = min(int(np.searchsorted(log.t, e.t)), len(log.t) - 1)
        length = float(np.linalg.norm(log.com[j] - np.asarray(e.details["foot"])))
        out.append(0.5 * p.k * max(p.l0 - length, 0.0) ** 2)
    return np.array(out)


def slip_phase_profile(slip: SlipResult, y: np.ndarray, step_time: float, points: int = 101):
    """The SLIP's `y` over its first step (from the VLO at t = 0) at equal phase."""
    phi = np.linspace(0.0, 1.0, points)
    return np.interp(phi * step_time, slip.t, y)


def phase_deviation(
    result: WalkResult, slip: SlipResult, slip_gm: GaitMetrics, last: int = LAST
) -> dict[str, float]:
    """The robot's CoM height and total vertical spring force against the SLIP's at equal
    phase (time / step time), over its last `last` steps (NaN without steps).

    Returns:
        ``z_rms``, ``z_max`` [m]: |z - z_SLIP|; ``force_rms``, ``force_max`` [N]: the
        total vertical virtual spring force against the SLIP's total vertical GRF.
    """
    steps = result.steps[-last:]
    if not steps:
        return dict.fromkeys(("z_rms", "z_max", "force_rms", "force_max"), math.nan)
    dz = phase_profiles(result.log.t, result.log.com[:, 1], steps) - slip_phase_profile(
        slip, slip.x[:, 1], slip_gm.step_time
    )
    c = result.controller_log
    df = phase_profiles(c["t"], c["leg_force"].sum(axis=1), steps) - slip_phase_profile(
        slip, slip.grf_total, slip_gm.step_time
    )
    return {
        "z_rms": float(np.sqrt(np.mean(dz**2))),
        "z_max": float(np.max(np.abs(dz))),
        "force_rms": float(np.sqrt(np.mean(df**2))),
        "force_max": float(np.max(np.abs(df))),
    }


def phase_lag(result: WalkResult, slip_gm: GaitMetrics) -> float:
    """How far the robot's last VLO is behind the SLIP's after as many steps [s] (NaN
    without steps): the phase drift of a step time longer than the SLIP's."""
    if not result.steps:
        return math.nan
    return float(result.steps[-1].t_end - len(result.steps) * slip_gm.step_time)


def height_deviation(result: WalkResult, slip: SlipResult) -> tuple[float, float]:
    """RMS and max of |z - z_SLIP| at equal times over the run [m] (phase lag included)."""
    t, z = result.log.t, result.log.com[:, 1]
    inside = t <= slip.t[-1]
    dz = z[inside] - np.interp(t[inside], slip.t, slip.x[:, 1])
    return float(np.sqrt(np.mean(dz**2))), float(np.max(np.abs(dz)))
