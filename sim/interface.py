"""The controller/plant boundary: contact mode, measured state, control output, relabelling.

The plant (`wbc.sim.hybrid.HybridSimulator`) produces a `SimState` every control
period; a controller reads it and returns torques or a `ControlOutput`. The model is
fixed-base at the stance foot, so at a take-off (and at a re-contact, which undoes one)
the plant relabels the legs: `relabel` maps the coordinates, `relabel_torque` a
held torque.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from wbc import checks
from wbc.sim.biped_model import NQ, STANDING

__all__ = ["RELABEL_MATRIX", "ControlOutput", "Mode", "SimState", "relabel", "relabel_torque"]


class Mode(IntEnum):
    """Contact mode (logged as its integer value)."""

    SINGLE = 1
    DOUBLE = 2


@dataclass(frozen=True)
class ControlOutput:
    """What a controller may return instead of a bare torque vector.

    Attributes:
        tau: joint torques (5,) [N m], held over the control period.
        request_takeoff: in double support, lift the rear foot now (ignored otherwise).
    """

    tau: np.ndarray
    request_takeoff: bool = False


def _zero2() -> np.ndarray:
    return np.zeros(2)


@dataclass(frozen=True, slots=True)
class SimState:
    """A read-only snapshot of the hybrid state (also the initial state of `reset`).

    Attributes:
        q: joint angles (5,) [rad]; v: joint rates (5,) [rad/s].
        t: time [s].
        mode: contact mode.
        stance_foot: world (x, z) of the stance foot [m]; world = stance_foot + model.
        front_foot: world (x, z) of the front foot in double support [m], else None
            (for `reset`, None means: wherever the swing foot is).
        step: number of touchdowns so far.
        stance_force, front_force: ground forces (x, z) [N] on the stance and front
            feet at the last control sample (zero before the first one).
        armed: touchdown armed (swing foot has cleared `clearance`); None in `reset`
            means: armed iff the swing foot is above the clearance now.
    """

    q: np.ndarray
    v: np.ndarray
    t: float = 0.0
    mode: Mode = Mode.SINGLE
    stance_foot: np.ndarray = field(default_factory=_zero2)
    front_foot: np.ndarray | None = None
    step: int = 0
    stance_force: np.ndarray = field(default_factory=_zero2)
    front_force: np.ndarray = field(default_factory=_zero2)
    armed: bool | None = None


def _wrap(x: float, center: float) -> float:
    return float(center + (x - center + np.pi) % (2 * np.pi) - np.pi)


#: linear part of the leg relabelling q -> q' (see `relabel`)
RELABEL_MATRIX = np.array(
    [
        [1.0, 1.0, 1.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, -1.0, 0.0],
        [0.0, 0.0, -1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, -1.0, 0.0, 1.0],
    ]
)


def relabel(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Swap the roles of the legs: the swing leg becomes the stance leg.

    The physical state is unchanged; only its coordinates change. With the old
    segment angles, the new stance shank points from the new stance foot (the old
    swing foot) up to its knee: q1' = q1+q2+q3+q4+pi, q2' = -q4, q3' = -q3,
    q4' = -q2, q5' = q5 - q3 - pi; velocities map by the linear part. Angles are
    wrapped to the branches around `STANDING` so that no coordinate jumps.

    Args:
        q: joint angles [rad]; v: joint velocities [rad/s].

    Returns:
        (q', v') in the relabelled coordinates.
    """
    q = checks.array("q", q, (NQ,))
    v = checks.array("v", v, (NQ,))
    qn = RELABEL_MATRIX @ q + np.array([np.pi, 0.0, 0.0, 0.0, -np.pi])
    qn = np.array([_wrap(x, c) for x, c in zip(qn, STANDING, strict=True)])
    return qn, RELABEL_MATRIX @ v


def relabel_torque(tau: np.ndarray) -> np.ndarray:
    """Joint torques of the old labelling in the relabelled coordinates (at a take-off).

    The physical knee and hip torques are kept, expressed in the new coordinates
    (power-consistent: tau' = R^-T tau = R^T tau, as R is orthogonal and R = R^-1); the
    lifted foot's ankle torque acts on nothing any more and is dropped.
    """
    return RELABEL_MATRIX.T @ np.concatenate(([0.0], np.asarray(tau, dtype=float)[1:]))
