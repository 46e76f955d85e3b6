"""Swing-foot virtual constraint, eq. (12)-(13), (21) middle row and (23).

    xi = x_F - x_G - Pi(beta(x_G))                                            (13)

x_F is the swing foot, x_G the CoM, both planar (x, z) in the model frame, and

    beta = atan2(z_G - z_S, x_G - x_S)

the angle of the line from the stance foot S to the CoM, from +x towards +z (Fig. 4):
pi/2 with the CoM above the stance foot, decreasing as the CoM moves forward. The
foot offset is parameterized by beta instead of time, so no step duration is needed.

Shape. With the phase s = (beta_0 - beta) / (beta_0 - beta_td) in [0, 1], Pi is a
clamped cubic spline in s (scipy `CubicSpline`, end slopes imposed: the
"two virtual points" of Siciliano et al.) through three knots:

* s = 0: the offset at take-off p_0 = x_F - x_G (`start_swing`), beta = beta_0;
* s = `via_phase`: the straight chord p_0 -> p_td, raised by `clearance` in z;
* s = 1: the touchdown offset p_td = (l0 cos(alpha), -l0 sin(alpha)) (the SLIP's
  next foot, at the angle of attack alpha), reached at beta_td (the stance-leg angle
  of the SLIP fixed point at touchdown).

End slopes dPi/ds are parameters [m per unit phase] (default 0: the foot leaves
without a kick and arrives without overshoot). Before s = 0 (the CoM behind its
take-off angle: sensor noise right after a take-off, a backward push) Pi leads in
with the start slope m_0 and eases into a hold over the phase width w (`lead_in`):

    Pi(s) = p_0 + m_0 (s + s^2 / (2 w))  on [-w, 0],   p_0 - m_0 w / 2  below -w,

so Pi and dPi/ds are continuous at s = 0. A plain hold (w = 0) makes xi_dot jump by
m_0 ds/dt whenever a noisy phase dips below 0: about 1.2 m/s for the walking swing
(the rear foot at rest, the CoM at 1.2 m/s), which the `nullspace` swing gain
(5e3 N s/m) turned into ~6 kN on the lifted foot, pressing it back into the ground
(measured: ~1000 re-contacts in a 30-step run at 0.001 rad of angle noise). Angle
noise of 0.003 rad moves the walking phase by up to ~0.05 right after take-off, so
the default w = 0.25 keeps >= 80 % of the start rate there. In the noise-free walks
the phase does not go below 0 (their trajectories are unchanged by the lead-in).
From s = 1 on Pi(beta_td) is held with zero derivatives, so a robot whose CoM is
still above the template's touchdown height brings the foot down with the CoM and
lands.

Clearance. The CoM height in single support arcs above the chord between its
take-off and touchdown heights, so the foot's height above the ground is at least
about the raise of Pi_z above its chord; `clearance` is that raise at `via_phase`.
The raise is itself a clamped spline through (0, clearance, 0) with end slopes
start_slope_z - dz and end_slope_z - dz (dz = p_td,z - p_0,z, the chord's slope):
with start_slope_z >= dz >= end_slope_z it leaves and arrives above the chord; with
zero end slopes it may dip slightly below near one end (sub-millimetre for walking
offsets, where |dz| is a few centimetres or less). The rear leg is almost straight
at take-off and single support is short, so the foot must reverse within
centimetres: an earlier `via_phase` and a positive start slope in z lift it sooner.

Control: acceleration form xi_dd = -K_P xi - K_D xi_dot (21); force form
F = -K_P xi - K_D xi_dot + g_xi (23), g_xi from `gravity_projection`.

Compiled rows. The stack evaluates the task by the SWING_FOOT row kernel of
`wbc.tasks.paper_kernels` when g_xi is zero for every State ("none", or the default
"nullspace" with gravity in the plane: `gravity_kernel_ok`), else by `residual` and
`feedforward`; `plan` writes the spline's pieces into `kernel_params`, with beta_0,
beta_td and the lead-in width (kept current by their setters).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.interpolate import CubicSpline

from wbc import checks
from wbc.exceptions import InvalidParameterError, WbcError
from wbc.model import State
from wbc.program import frame_offset
from wbc.stack import register_task
from wbc.task import Task
from wbc.tasks import kinds
from wbc.tasks.slip_com import (
    PLANE,
    _GravityMode,
    check_gravity_projection,
    check_plane,
    com_rows,
    gravity_kernel_ok,
    gravity_projection,
    plane_rows,
)


@register_task("swing_foot")
class SwingFootTask(Task):
    """Virtual constraint xi = 0 of the swing foot relative to the CoM, eq. (13).

    Args:
        name: task name.
        alpha: angle of attack [rad] in (0, pi/2), measured from the ground.
        l0: SLIP rest length [m]: touchdown offset (l0 cos alpha, -l0 sin alpha).
        beta_td: beta at which the touchdown offset is reached [rad]; default alpha
            (a symmetric double support). The walking controller should pass the
            stance-leg angle of the SLIP fixed point at touchdown.
        clearance: raise of Pi_z above the chord at `via_phase` [m], >= 0.
        via_phase: phase s of the via point, in (0, 1).
        start_slope, end_slope: dPi/ds at s = 0 and 1 [m per unit phase], (x, z).
        lead_in: phase width w >= 0 of the lead-in before s = 0 (module docstring);
            0 holds the start.
        kp, kd: acceleration gains K_P [1/s^2], K_D [1/s] of eq. (21).
        force_kp, force_kd: force gains [N/m], [N s/m] of eq. (23).
        gravity_projection: g_xi of eq. (23), see `gravity_projection`.
        subtree_joints: velocity indices of the swing leg's joints (for "subtree").
        foot_frame, stance_frame: swing and stance foot frames (tracked by the State).
        plane: axes (horizontal, vertical) of the sagittal plane.

    Gains are starting values for the Table II biped, not the paper's.
    """

    def __init__(
        self,
        name: str = "swing_foot",
        *,
        alpha: float = 1.2,
        l0: float = 1.0,
        beta_td: float | None = None,
        clearance: float = 0.05,
        via_phase: float = 0.5,
        start_slope: Sequence[float] = (0.0, 0.0),
        end_slope: Sequence[float] = (0.0, 0.0),
        lead_in: float = 0.25,
        kp: float = 400.0,
        kd: float = 40.0,
        force_kp: float = 2000.0,
        force_kd: float = 150.0,
        gravity_projection: str = "nullspace",
        subtree_joints: Sequence[int] = (2, 3),
        foot_frame: str = "swing_foot",
        stance_frame: str = "stance_foot",
        plane: Sequence[int] = PLANE,
    ) -> None:
        super().__init__(name, 2, kp, kd, force_kp, force_kd)
        self.kernel_params = np.zeros(kinds.SWING_SIZE)
        self.alpha = checks.in_range("alpha", alpha, 0.0, math.pi / 2, unit="[rad]")
        self.l0 = checks.positive("l0", l0, "[m]")
        self.beta_td = self.alpha if beta_td is None else checks.finite("beta_td", beta_td)
        self.clearance = checks.nonnegative("clearance", clearance, "[m]")
        self.via_phase = checks.in_range("via_phase", via_phase, 0.0, 1.0)
        self.start_slope = checks.array("start_slope", start_slope, (2,))
        self.end_slope = checks.array("end_slope", end_slope, (2,))
        self.lead_in = checks.nonnegative("lead_in", lead_in)
        self.gravity_mode, self.subtree_joints = check_gravity_projection(
            gravity_projection, subtree_joints
        )
        self.foot_frame = checks.text("foot_frame", foot_frame)
        self.stance_frame = checks.text("stance_frame", stance_frame)
        self.plane = check_plane(plane)
        self.beta_start: float | None = None
        self._spline: CubicSpline | None = None
        self._last: tuple[State, tuple] | None = None

    row_kernel = "wbc.tasks.paper_kernels:rows"
    gravity_mode = _GravityMode()

    # the values the row kernel reads, kept in kernel_params (`wbc.tasks.kinds`)
    @property
    def beta_td(self) -> float:
        """beta at which the touchdown offset is reached [rad]."""
        return self._beta_td

    @beta_td.setter
    def beta_td(self, value: float) -> None:
        self._beta_td = self.kernel_params[kinds.SWING_BETA_TD] = checks.finite("beta_td", value)

    @property
    def beta_start(self) -> float | None:
        """beta at take-off [rad] (None before a plan)."""
        return self._beta_start

    @beta_start.setter
    def beta_start(self, value: float | None) -> None:
        self._beta_start = None if value is None else checks.finite("beta_start", value)
        self.kernel_params[kinds.SWING_BETA0] = math.nan if value is None else value

    @property
    def lead_in(self) -> float:
        """Phase width w >= 0 of the lead-in before s = 0 (module docstring)."""
        return self._lead_in

    @lead_in.setter
    def lead_in(self, value: float) -> None:
        w = self._lead_in = checks.nonnegative("lead_in", value)
        self.kernel_params[kinds.SWING_LEAD] = w

    # ------------------------------------------------------------------ planning

    def touchdown_offset(self, alpha: float | None = None) -> np.ndarray:
        """Foot offset from the CoM at touchdown, (l0 cos alpha, -l0 sin alpha) [m]."""
        a = self.alpha if alpha is None else alpha
        return self.l0 * np.array([math.cos(a), -math.sin(a)])

    def beta(self, state: State) -> float:
        """Angle of the line stance foot -> CoM from +x [rad] (module docstring)."""
        d = com_rows(state, self.plane)[0] - state.frame(self.stance_frame).pos[list(self.plane)]
        return math.atan2(d[1], d[0])

    def plan(
        self,
        p_start: Sequence[float],
        beta_start: float,
        *,
        beta_td: float | None = None,
        alpha: float | None = None,
    ) -> None:
        """Build Pi from a take-off offset p_start [m] at beta_start [rad].

        Args:
            p_start: swing foot offset from the CoM at take-off (x, z) [m].
            beta_start: beta at take-off [rad].
            beta_td: new touchdown angle [rad] (kept for later swings).
            alpha: new angle of attack [rad] (kept for later swings).

        Raises:
            InvalidParameterError: beta_start and beta_td (nearly) coincide, or a
                value is out of range.
        """
        if alpha is not None:
            self.alpha = checks.in_range("alpha", alpha, 0.0, math.pi / 2, unit="[rad]")
        if beta_td is not None:
            self.beta_td = checks.finite("beta_td", beta_td)
        p0 = checks.array("p_start", p_start, (2,))
        b0 = checks.finite("beta_start", beta_start)
        if abs(b0 - self.beta_td) < 1e-3:
            raise InvalidParameterError(
                f"beta_start must differ from beta_td = {self.beta_td:.6g} rad by >= 1e-3"
                f" rad, got {b0!r}"
            )
        p1 = self.touchdown_offset()
        via = p0 + self.via_phase * (p1 - p0) + np.array([0.0, self.clearance])
        self.beta_start = b0
        self._spline = CubicSpline(
            [0.0, self.via_phase, 1.0],
            np.vstack([p0, via, p1]),
            bc_type=((1, self.start_slope), (1, self.end_slope)),
        )
        # Per tick the pieces are evaluated directly (a scipy call costs ~5 us): the
        # knots, and each piece's coefficients of (t^3, t^2, t, 1), t = s - knot, (4, 2).
        self._knots = tuple(float(k) for k in self._spline.x)
        self._coeffs = tuple(self._spline.c[:, i, :].copy() for i in range(2))
        self._ends = (self._spline(0.0), self._spline(1.0))
        self._start_rate = self._spline(0.0, 1)  # dPi/ds at s = 0: the start slope
        self._last = None
        p = self.kernel_params
        p[kinds.SWING_KNOT0], p[kinds.SWING_KNOT1] = self._knots[:2]
        p[kinds.SWING_END0 : kinds.SWING_END0 + 2] = self._ends[0]
        p[kinds.SWING_END1 : kinds.SWING_END1 + 2] = self._ends[1]
        p[kinds.SWING_RATE : kinds.SWING_RATE + 2] = self._start_rate
        p[kinds.SWING_COEF : kinds.SWING_COEF + 16] = np.concatenate(self._coeffs[:2]).ravel()

    def start_swing(
        self, state: State, *, beta_td: float | None = None, alpha: float | None = None
    ) -> None:
        """Plan the swing from the State at take-off (see `plan`)."""
        p = list(self.plane)
        p_start = state.frame(self.foot_frame).pos[p] - com_rows(state, self.plane)[0]
        self.plan(p_start, self.beta(state), beta_td=beta_td, alpha=alpha)

    def phase(self, beta: float) -> float:
        """Phase s = (beta_0 - beta) / (beta_0 - beta_td), unclipped."""
        self._require_plan()
        return (self.beta_start - beta) / (self.beta_start - self.beta_td)

    def shape(self, beta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pi(beta) [m] and its first two derivatives in beta [m/rad], [m/rad^2]."""
        s = self.phase(beta)
        c = -1.0 / (self.beta_start - self.beta_td)  # ds/dbeta
        if s < 0.0:  # before the swing: the lead-in, then a hold
            w, m0 = self.lead_in, self._start_rate
            if s <= -w:
                return self._ends[0] - (0.5 * w) * m0, np.zeros(2), np.zeros(2)
            return (
                self._ends[0] + (s + 0.5 * s * s / w) * m0,
                ((1.0 + s / w) * c) * m0,
                (c * c / w) * m0,
            )
        if s >= 1.0:  # past beta_td: hold, the foot comes down with the CoM and lands
            return self._ends[1].copy(), np.zeros(2), np.zeros(2)
        pi, dpi, ddpi = self._spline_rows(s)
        return pi, dpi * c, ddpi * c * c

    def _spline_rows(self, s: float) -> np.ndarray:
        """Rows Pi, dPi/ds, d2Pi/ds2 (3, 2) at 0 <= s < 1: the CubicSpline, evaluated."""
        i = 0 if s < self._knots[1] else 1  # the piece of s, as scipy picks it
        t = s - self._knots[i]
        t2 = t * t
        powers = ((t2 * t, t2, t, 1.0), (3.0 * t2, 2.0 * t, 1.0, 0.0), (6.0 * t, 2.0, 0.0, 0.0))
        return np.array(powers).dot(self._coeffs[i])

    def _require_plan(self) -> None:
        if self._spline is None:
            raise WbcError(f"task {self.name!r}: call start_swing() or plan() before use")

    # ------------------------------------------------------------------ task

    def is_active(self, state: State) -> bool:
        """Active once a swing has been planned."""
        return self._spline is not None

    def residual(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """xi, J_xi = J_F - J_G - Pi' dbeta/dq, and Jdot_xi v (incl. Pi'', beta'')."""
        if self._last is not None and self._last[0] is state:
            return self._last[1]
        self._require_plan()
        p = plane_rows(self.plane)  # views: the State's arrays are only read
        foot, stance = state.frame(self.foot_frame), state.frame(self.stance_frame)
        x_G, J_G, b_G = state.com[p], state.J_com[p], state.com_drift[p]
        J_d = J_G - stance.J[p]
        # d = x_G - x_S, its rate and Jdot_d v as floats (x, z): numpy costs ~1 us a call
        dx, dz = (x_G - stance.pos[p]).tolist()
        vx, vz = J_d.dot(state.v).tolist()
        bx, bz = (b_G - stance.drift[p]).tolist()
        r2 = dx * dx + dz * dz
        # dbeta/dd = (-d_z, d_x) / r^2; beta_dd = cross(d, d_dd)/r^2 - 2 beta_dot (d.d_dot)/r^2
        J_beta = (dx * J_d[1] - dz * J_d[0]) / r2
        beta_dot = (dx * vz - dz * vx) / r2
        bias_beta = (dx * bz - dz * bx - 2.0 * beta_dot * (dx * vx + dz * vz)) / r2
        pi, dpi, ddpi = self.shape(math.atan2(dz, dx))
        xi = foot.pos[p] - x_G - pi
        J = foot.J[p] - J_G - np.outer(dpi, J_beta)
        bias = foot.drift[p] - b_G - dpi * bias_beta - ddpi * beta_dot**2
        self._last = (state, (xi, J, bias))
        return xi, J, bias

    def kernel_spec(self, robot) -> tuple[int, list[int], np.ndarray] | None:
        """The SWING_FOOT rows (`wbc.tasks.paper_kernels`) when the gravity projection is
        zero on `robot` (`gravity_kernel_ok`); None (Python) otherwise, or for a subclass
        with its own shape."""
        cls = type(self)
        if not gravity_kernel_ok(robot, self.gravity_mode, self.plane) or any(
            getattr(cls, m) is not getattr(SwingFootTask, m)
            for m in ("shape", "phase", "_spline_rows")
        ):
            return None
        lay = robot.layout
        ints = [lay.com.start, lay.com_drift.start, lay.J_com.start, lay.v.start, *self.plane]
        ints += [frame_offset(robot, self.foot_frame), frame_offset(robot, self.stance_frame)]
        return kinds.SWING_FOOT, ints, np.zeros(1)

    def feedforward(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """Zero acceleration; force g_xi of eq. (23)."""
        J = self.residual(state)[1]
        g = gravity_projection(
            state, J, self.gravity_mode, subtree=self.subtree_joints, plane=self.plane
        )
        return np.zeros(2), g
