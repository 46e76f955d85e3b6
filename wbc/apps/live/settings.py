"""The live view's settings: what the user can change (`LiveSettings`)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

from wbc import checks
from wbc.exceptions import UnknownNameError

SOLVER_NAMES = ("fl", "nullspace", "wqp", "hqp")
#: WalkingParams gains shown as sliders: field -> (label, slider max)
GAINS = {
    "swing_kp": ("swing kp [1/s²]", 1000.0),
    "swing_kd": ("swing kd [1/s]", 100.0),
    "trunk_kp": ("trunk kp [1/s²]", 1000.0),
    "trunk_kd": ("trunk kd [1/s]", 100.0),
    "swing_force_kp": ("swing force kp [N/m]", 50000.0),
    "swing_force_kd": ("swing force kd [N s/m]", 10000.0),
    "trunk_force_kp": ("trunk force kp [N m/rad]", 5000.0),
    "trunk_force_kd": ("trunk force kd [N m s/rad]", 500.0),
}


# ------------------------------------------------------------------------ settings


@dataclass(frozen=True)
class LiveSettings:
    """What the user of the live view can change; defaults are WalkingParams' and Table I's.

    Attributes:
        solver: ``fl``, ``nullspace``, ``wqp`` or ``hqp`` (next touchdown, or reset).
        k_E: energy gain of eq. (15) [1/s]; E_d: desired SLIP energy [J], None = `energy`.
        alpha: SLIP angle of attack [rad]; energy: SLIP gait energy [J] (both on reset).
        swing_kp ... trunk_force_kd: the task gains of `GAINS` (WalkingParams' units);
            None (the default) takes the solver's own (`WalkingParams.for_solver`, so
            nullspace gets its stiffer swing), also after a solver switch (`gain`).
        speed: simulated seconds per wall-clock second wished for.
        push_force: push magnitude [N]; push_angle: its direction [deg] from +x
            (forward) towards +z (up); push_duration [s]. The push acts at the trunk CoM.
    """

    solver: str = "fl"
    k_E: float = 5.0
    E_d: float | None = None
    alpha: float = 1.2
    energy: float = 824.0
    swing_kp: float | None = None
    swing_kd: float | None = None
    trunk_kp: float | None = None
    trunk_kd: float | None = None
    swing_force_kp: float | None = None
    swing_force_kd: float | None = None
    trunk_force_kp: float | None = None
    trunk_force_kd: float | None = None
    speed: float = 1.0
    push_force: float = 300.0
    push_angle: float = 0.0
    push_duration: float = 0.1

    def __post_init__(self) -> None:
        if self.solver not in SOLVER_NAMES:
            raise UnknownNameError("solver", self.solver, SOLVER_NAMES)
        checks.nonnegative("k_E", self.k_E, "[1/s]")
        if self.E_d is not None:
            checks.positive("E_d", self.E_d, "[J]")
        checks.in_range("alpha", self.alpha, 0.0, math.pi / 2, unit="[rad]")
        checks.positive("energy", self.energy, "[J]")
        for name in GAINS:
            if getattr(self, name) is not None:
                checks.nonnegative(name, getattr(self, name))
        checks.in_range("speed", self.speed, 0.0, 10.0, unit="(real-time factor)")
        checks.nonnegative("push_force", self.push_force, "[N]")
        checks.finite("push_angle", self.push_angle)
        checks.positive("push_duration", self.push_duration, "[s]")

    def gain(self, name: str) -> float:
        """The gain `name` of `GAINS` in force: the set value, or the solver's default."""
        value = getattr(self, name)
        return solver_gains(self.solver)[name] if value is None else float(value)

    def walking_params(self) -> dict[str, Any]:
        """The WalkingParams fields these settings set (gains only where set)."""
        gains = {name: getattr(self, name) for name in GAINS if getattr(self, name) is not None}
        return {"solver": self.solver, "k_E": self.k_E, "E_d": self.E_d} | gains


#: the gains of WalkingParams' field defaults (the posture fallback's, without pinocchio)
_DEFAULT_GAINS = {
    "swing_kp": 400.0,
    "swing_kd": 40.0,
    "trunk_kp": 400.0,
    "trunk_kd": 40.0,
    "swing_force_kp": 2000.0,
    "swing_force_kd": 150.0,
    "trunk_force_kp": 1500.0,
    "trunk_force_kd": 150.0,
}


@functools.cache
def solver_gains(solver: str) -> dict[str, float]:
    """The `GAINS` of `WalkingParams.for_solver(solver)` (`_DEFAULT_GAINS` if the walking
    controller cannot run here)."""
    if not walking_available():
        return dict(_DEFAULT_GAINS)
    from wbc.tasks.walking import WalkingParams

    params = WalkingParams.for_solver(solver)
    return {name: float(getattr(params, name)) for name in GAINS}


def walking_available() -> bool:
    """Whether the walking controller can run (its solvers and `initial_state` exist)."""
    try:
        from wbc.tasks import walking
    except ImportError:  # wbc.solvers has no get_solver yet
        return False
    return hasattr(walking, "initial_state")
