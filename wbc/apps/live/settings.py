"""What the user of the live view can change (`LiveSettings`).

The settings are a thin layer over the controller's own: the controller fields
(solver, k_E, E_d, gains) are `WalkingParams` fields and the gait fields (alpha,
energy) are `SlipParams` fields. Their defaults, their validation (and its messages)
and each solver's default gains are those classes' (`WalkingParams.for_solver`), so
the view cannot drift from the controller it drives.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from wbc import checks
from wbc.sim.slip import SlipParams
from wbc.tasks.walking import WalkingParams

__all__ = ["GAINS", "LiveSettings"]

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


@dataclass(frozen=True)
class LiveSettings:
    """What the user of the live view can change (frozen; validated on construction).

    Attributes:
        solver: a registered solver (``wbc.solvers.available_solvers()``); it takes
            over at the next touchdown, or on reset.
        k_E: energy gain of eq. (15) [1/s]; E_d: desired SLIP energy [J], None = the
            gait's `energy`. Both apply at the next control period.
        alpha: SLIP angle of attack [rad]; energy: SLIP gait energy [J] (`SlipParams`
            alpha and E). They define the gait, so they apply on reset.
        swing_kp ... trunk_force_kd: the task gains of `GAINS`, in WalkingParams'
            units. None (the default) takes the solver's own
            (`WalkingParams.for_solver`: nullspace has a stiffer swing), also after a
            solver switch; see `gain`.
        speed: simulated seconds per wall-clock second wished for, in (0, 10).
        push_force: push magnitude [N]; push_angle: its direction [deg] from +x
            (forward) towards +z (up); push_duration [s]. The push acts at the trunk CoM.

    Raises:
        WbcError: a bad value; for the controller and gait fields the error is the one
            `WalkingParams` or `SlipParams` raises for it.
    """

    solver: str = WalkingParams.solver
    k_E: float = WalkingParams.k_E
    E_d: float | None = WalkingParams.E_d
    alpha: float = SlipParams.alpha
    energy: float = SlipParams.E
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
        self.walking_params()  # validates the controller fields as the controller does
        self.slip_params()  # and the gait fields as the template does
        checks.in_range("speed", self.speed, 0.0, 10.0, unit="(real-time factor)")
        checks.nonnegative("push_force", self.push_force, "[N]")
        checks.finite("push_angle", self.push_angle)
        checks.positive("push_duration", self.push_duration, "[s]")

    def walking_params(self) -> WalkingParams:
        """The controller settings these map to: `WalkingParams.for_solver(solver)` with
        k_E, E_d and the gains that are set (the unset ones are the solver's)."""
        gains = {name: getattr(self, name) for name in GAINS if getattr(self, name) is not None}
        return WalkingParams.for_solver(self.solver, k_E=self.k_E, E_d=self.E_d, **gains)

    def slip_params(self) -> SlipParams:
        """The template of the gait (Table I with these alpha and energy)."""
        return SlipParams(alpha=self.alpha, E=self.energy)

    def gain(self, name: str) -> float:
        """The gain `name` of `GAINS` in force: the set value, or the solver's default."""
        return float(getattr(self.walking_params(), name))

    def with_(self, **changes) -> LiveSettings:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)
