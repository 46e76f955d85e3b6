"""Per-step gait analysis of a biped run: VLO crossings, step metrics, the robot's Poincare section.

A *step* runs from one vertical-leg-orientation (VLO) instant to the next, as for
the SLIP (`wbc.sim.slip_poincare`): VLO is the CoM passing over the stance foot in
single support (x_G - x_stance rising through 0), located by linear interpolation
between logged rows (0.1 ms apart at every control sample: the error is below 1e-7 m
at 1 m/s; a log thinned to every N-th sample, `SimConfig.record`, gives about N^2 times it).
The section coordinates are the CoM height above the stance foot z and the angle of
the CoM velocity theta = atan2(zdot, xdot), as in the paper's Fig. 13-14.

This module reads a `SimLog` only; it knows no controller.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from itertools import pairwise

import numpy as np

from wbc.sim.hybrid_types import EventKind
from wbc.sim.interface import Mode
from wbc.sim.sim_log import SimLog
from wbc.sim.slip_model import SlipParams, slip_energy


@dataclass(frozen=True)
class StepMetrics:
    """One step of the robot, VLO to VLO (SI units).

    Attributes:
        index: 0-based step number; t_start, t_end: the two VLO times [s].
        step_length: distance between the stance feet of the two VLOs [m].
        step_time: t_end - t_start [s].
        double_support_time: touchdown to take-off within the step [s].
        z_min, z_max: CoM height above the ground extrema over the step [m].
        vlo_z, vlo_theta: the section coordinates at t_end [m], [rad].
        slip_energy_vlo: SLIP energy of the CoM state at t_end (one spring) [J].
        robot_energy_vlo: the robot's kinetic + potential energy at t_end [J].
        impact_energy_loss: kinetic energy lost at the step's touchdown, eq. (6) [J].
        touchdown_leg_angle: angle from +x of the vector new foot -> CoM at touchdown
            [rad] (the SLIP's is pi - alpha).
        touchdown_leg_length: length of that vector [m] (the SLIP's is l0: its new
            spring engages unloaded).
    """

    index: int
    t_start: float
    t_end: float
    step_length: float
    step_time: float
    double_support_time: float
    z_min: float
    z_max: float
    vlo_z: float
    vlo_theta: float
    slip_energy_vlo: float
    robot_energy_vlo: float
    impact_energy_loss: float
    touchdown_leg_angle: float
    touchdown_leg_length: float

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def vlo_crossings(log: SimLog) -> list[tuple[int, float]]:
    """(row i, fraction s) of each VLO: the crossing lies between rows i and i+1 at s."""
    rel = log.com[:, 0] - log.stance_foot[:, 0]
    mode = log.mode
    same_foot = np.diff(log.stance_foot[:, 0]) == 0.0
    hits = np.flatnonzero(
        (rel[:-1] < 0.0) & (rel[1:] >= 0.0) & (mode[:-1] == Mode.SINGLE) & same_foot
    )
    out = [(int(i), float(-rel[i] / (rel[i + 1] - rel[i]))) for i in hits]
    # a run started at a VLO (CLIK puts the CoM over the foot to round-off)
    if len(rel) > 1 and abs(rel[0]) < 1e-9 and mode[0] == Mode.SINGLE and (not out or out[0][0]):
        out.insert(0, (0, 0.0))
    return out


def _at(a: np.ndarray, i: int, s: float) -> np.ndarray:
    return a[i] + s * (a[i + 1] - a[i])


def step_metrics(log: SimLog, slip: SlipParams | None = None) -> list[StepMetrics]:
    """Metrics of every complete VLO-to-VLO step of a run.

    Args:
        log: the run's log.
        slip: the template's parameters, for the SLIP energy at VLO (Table I default).
    """
    slip = slip or SlipParams()
    if len(log) < 2:
        return []
    t, com, vel = log.t, log.com, log.com_vel
    foot, energy = log.stance_foot, log.total_energy
    touchdowns = log.events_of(EventKind.TOUCHDOWN)
    takeoffs = [e.t for e in log.events_of(EventKind.TAKEOFF)]
    vlos = vlo_crossings(log)
    steps: list[StepMetrics] = []
    for k, ((i0, s0), (i1, s1)) in enumerate(pairwise(vlos)):
        ta, tb = float(_at(t, i0, s0)), float(_at(t, i1, s1))
        x_end, v_end, f_end = _at(com, i1, s1), _at(vel, i1, s1), foot[i1]
        td = [e for e in touchdowns if ta < e.t <= tb]
        to = [x for x in takeoffs if ta < x <= tb]
        window = slice(i0, i1 + 2)
        ground = foot[window, 1]
        angle = length = math.nan
        if td:
            j = min(int(np.searchsorted(t, td[0].t)), len(t) - 1)
            d = com[j] - np.asarray(td[0].details["foot"])
            angle, length = math.atan2(d[1], d[0]), math.hypot(d[0], d[1])
        rel_end = x_end - f_end
        steps.append(
            StepMetrics(
                index=k,
                t_start=ta,
                t_end=tb,
                step_length=float(f_end[0] - foot[i0][0]),
                step_time=tb - ta,
                # the last take-off: a re-contact (`SimConfig.recontact`) undoes earlier ones
                double_support_time=(to[-1] - td[0].t) if td and to else 0.0,
                z_min=float(np.min(com[window, 1] - ground)),
                z_max=float(np.max(com[window, 1] - ground)),
                vlo_z=float(rel_end[1]),
                vlo_theta=math.atan2(v_end[1], v_end[0]),
                slip_energy_vlo=slip_energy(slip, rel_end, v_end, [np.zeros(2)]),
                robot_energy_vlo=float(_at(energy, i1, s1)),
                impact_energy_loss=float(td[0].details["energy_loss"]) if td else 0.0,
                touchdown_leg_angle=angle,
                touchdown_leg_length=length,
            )
        )
    return steps


def phase_profiles(
    t: np.ndarray, y: np.ndarray, steps: list[StepMetrics], points: int = 101
) -> np.ndarray:
    """`y(t)` over each step at equal phase (time / step time), for comparing steps of
    different durations (the robot's with the SLIP's, without their phase drift).

    Returns:
        (len(steps), points): row k is y at t_start + phi (t_end - t_start) of step k,
        phi = linspace(0, 1, points), interpolated linearly in the samples (t, y).
    """
    phi = np.linspace(0.0, 1.0, points)
    return np.array([np.interp(s.t_start + phi * s.step_time, t, y) for s in steps]).reshape(
        len(steps), points
    )


def converged_fixed_point(steps: list[StepMetrics], last: int = 5) -> dict[str, float] | None:
    """Mean VLO point of the last `last` steps, with its spread (None without steps)."""
    if not steps:
        return None
    tail = steps[-last:]
    z = np.array([s.vlo_z for s in tail])
    th = np.array([s.vlo_theta for s in tail])
    return {
        "z": float(z.mean()),
        "theta": float(th.mean()),
        "z_spread": float(z.max() - z.min()),
        "theta_spread": float(th.max() - th.min()),
        "steps_used": len(tail),
    }
