"""Contact mechanics of the hybrid plant: ground forces, the touchdown impact, violation episodes.

Used by `wbc.sim.hybrid.HybridSimulator`, which owns the state and decides when each
applies; these functions compute, they hold no run state.

* `contact_forces`: the accelerations under a torque and the ground forces on both
  feet. The front foot's force is lambda of the closed-chain dynamics (eq. (7)-(11));
  the stance (base) foot's is the momentum balance f_stance = m a_G - m g0 - lambda -
  sum(f_ext). The plant evaluates the same at every sample with its compiled kernels
  (`wbc.sim.plant_kernels.sample`); this function is their reference (tested equal).
* `initial_front_foot`: the checks of an initial double-support state.
* `land_swing_foot`: the swing foot is put on the ground where it is (the front leg's
  IK moves it by the guard's residual) and the inelastic impact eq. (5)-(6) zeroes
  its velocity.
* `ViolationEpisodes`: pulling (f_z < 0) or leaving the friction cone (|f_x| > mu f_z)
  is recorded as an episode (start, end, peak, samples) per foot, since the paper's
  model holds the feet bilaterally.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import pinocchio as pin

from wbc import checks
from wbc.exceptions import SimulationError
from wbc.sim.biped import XZ, Biped
from wbc.sim.hybrid_types import EventKind, Terrain
from wbc.sim.interface import Mode

__all__ = ["ViolationEpisodes", "contact_forces", "initial_front_foot", "land_swing_foot"]

_ZERO2 = np.zeros(2)
_ZERO2.setflags(write=False)


def contact_forces(
    biped: Biped,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    mode: Mode,
    method: str,
    loads: list,
    load_sum: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Accelerations and ground forces at (q, v) under the torque tau.

    Args:
        biped: the plant's robot (its Data is overwritten).
        q, v: joint angles [rad] and rates [rad/s]; in double support v must satisfy
            eq. (7) (it is not modified).
        tau: joint torques [N m].
        mode: contact mode; method: double-support formulation (`SimConfig`).
        loads: the active external loads, resolved (`Biped.resolve_loads`).
        load_sum: their total force, world (x, z) [N].

    Returns:
        (qdd (5,) [rad/s^2], stance-foot force (2,) [N], front-foot force (2,) [N],
        zero and read-only in single support).
    """
    fast = biped.fast
    fext = fast.fext_at(q, loads)
    if mode is Mode.SINGLE:
        qdd, lam = fast.aba(q, v, tau, fext), _ZERO2
    else:
        qdd, lam = fast.closed_chain_dynamics(q, v.copy(), tau, method, fext)
        lam = lam.copy()
    pin.centerOfMass(biped.model, biped.data, q, v, qdd, False)
    f = biped.mass * biped.data.acom[0][XZ] - lam - load_sum
    f[1] += biped.mass * biped.g
    return qdd, f, lam


def initial_front_foot(
    biped: Biped,
    q: np.ndarray,
    v: np.ndarray,
    stance: np.ndarray,
    front: object,
    terrain: Terrain,
    tol: float,
) -> np.ndarray:
    """The front foot of an initial double-support state, checked: on the ground, still.

    Args:
        biped: the plant's robot; q, v: joint angles [rad] and rates [rad/s].
        stance: world (x, z) of the stance foot [m].
        front: world (x, z) of the front foot [m], or None: where the swing foot is.
        terrain: the ground; tol: the ground tolerance [m] (`SimConfig`).

    Returns:
        The front foot's world (x, z) [m], its z set to the ground's.

    Raises:
        SimulationError: the foot is not the swing foot, not on the ground, or moves
            (eq. (7)).
    """
    fast, sw = biped.fast, biped.frame_ids["swing_foot"]
    here = stance + fast.point(sw, q)
    if front is None:
        foot = here
    else:
        foot = checks.array("state0.front_foot", front, (2,)).copy()
        if np.abs(foot - here).max() > tol:
            raise SimulationError(
                f"front foot {foot.tolist()} differs from the swing foot {here.tolist()}"
            )
    ground = terrain.height(foot[0])
    if abs(foot[1] - ground) > tol:
        raise SimulationError(
            f"front foot {foot.tolist()} is not on the ground (z = {ground:g} there)"
        )
    foot[1] = ground
    foot_v = fast.point_jacobian(sw, q) @ v
    if np.abs(foot_v).max() > tol:
        raise SimulationError(
            f"double support needs a still front foot (eq. (7)); it moves at {foot_v.tolist()} m/s"
        )
    return foot


def land_swing_foot(
    biped: Biped, q: np.ndarray, v: np.ndarray, stance: np.ndarray, terrain: Terrain
) -> tuple[np.ndarray, dict[str, Any]]:
    """Put the swing foot on the ground below it and apply the impact eq. (5), in place.

    Args:
        biped: the plant's robot.
        q, v: joint angles and pre-impact rates; q3, q4 are set by the front-leg IK
            to the foot on the ground, v to the post-impact rates.
        stance: world (x, z) of the stance foot [m].
        terrain: the ground.

    Returns:
        (world (x, z) of the landed foot [m], the touchdown event's details: foot,
        foot_velocity, impulse, energy_loss, kinetic_before, kinetic_after).
    """
    fast, sw = biped.fast, biped.frame_ids["swing_foot"]
    foot = stance + fast.point(sw, q)
    foot_v = fast.point_jacobian(sw, q) @ v
    ke = fast.kinetic_energy(q, v)
    front = np.array([foot[0], terrain.height(foot[0])])
    fx, fz = (front - stance).tolist()  # in the model frame
    fast.front_leg_ik(q, fx, fz)  # moves the foot by ~the guard's residual
    v_plus, impulse, delta_e = fast.impact(q, v)
    v[:] = v_plus
    return front, {
        "foot": front.tolist(),
        "foot_velocity": foot_v.tolist(),
        "impulse": impulse.tolist(),
        "energy_loss": -delta_e,
        "kinetic_before": ke,
        "kinetic_after": fast.kinetic_energy(q, v),
    }


class ViolationEpisodes:
    """Open episodes of pulling or sliding contact forces, one per (kind, foot).

    Args:
        emit: called as ``emit(kind, t=start, samples=n, foot=..., t_end=...,
            peak=..., t_peak=...)`` when an episode closes (peaks in [N]).
    """

    def __init__(self, emit: Callable[..., None]) -> None:
        self._emit = emit
        #: the open episodes by (kind, foot) (empty: none; `sample` then does nothing
        #: unless a force violates)
        self.open: dict[tuple[EventKind, str], dict[str, Any]] = {}

    def __bool__(self) -> bool:
        """Whether an episode is open."""
        return bool(self.open)

    def sample(
        self, t: float, feet: Iterable[tuple[str, np.ndarray]], mu: float, tol: float = 0.0
    ) -> None:
        """Track the forces (x, z) [N] of the feet in contact at time t [s]; a force
        violates only by more than `tol` [N] (`SimConfig.force_tolerance`)."""
        for foot, f in feet:
            fx, fz = f.tolist()
            # > 0: violated, by that much past the tolerance [N]; a pulling contact
            # counts as unilateral only
            pull, slip = -fz - tol, (abs(fx) - mu * fz - tol if fz > 0.0 else 0.0)
            if pull > 0.0 or slip > 0.0 or self.open:
                self._track(EventKind.UNILATERAL_VIOLATION, foot, pull, t)
                self._track(EventKind.FRICTION_VIOLATION, foot, slip, t)

    def close_all(self, t: float) -> None:
        """Close every open episode at time t [s] (a mode change or the end of the run)."""
        for key in list(self.open):
            self._close(key, t)

    def _track(self, kind: EventKind, foot: str, excess: float, t: float) -> None:
        """Open, extend or close a violation episode (excess > 0: violated, in [N])."""
        key = (kind, foot)
        ep = self.open.get(key)
        if excess > 0.0:
            if ep is None:
                self.open[key] = {"t": t, "peak": excess, "t_peak": t, "n": 1}
            else:
                ep["n"] += 1
                if excess > ep["peak"]:
                    ep["peak"], ep["t_peak"] = excess, t
        elif ep is not None:
            self._close(key, t)

    def _close(self, key: tuple[EventKind, str], t: float) -> None:
        ep = self.open.pop(key)
        kind, foot = key
        details = {"foot": foot, "t_end": t, "peak": ep["peak"], "t_peak": ep["t_peak"]}
        self._emit(kind, t=ep["t"], samples=ep["n"], **details)
