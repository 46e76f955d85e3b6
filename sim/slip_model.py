"""Bipedal SLIP template: parameters, springs, energy, the energy law and states.

The paper's Sec. II-A (eq. (1)) and Sec. IV-A (eq. (14)-(17)). Planar, x forward,
z up, SI units, flat ground at z = 0. The mass m sits at the hip; each leg is a
massless linear spring (k, l0) between the CoM and a fixed foot point. The angle of
attack alpha is measured from the ground: the swing leg touches down when the CoM
height falls to l0 sin(alpha), with its foot at x_G + l0 cos(alpha).

The hybrid simulation of the model is `wbc.sim.slip.simulate`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from wbc import checks
from wbc.exceptions import InvalidParameterError

__all__ = [
    "V_MIN",
    "EnergyControl",
    "Mode",
    "SlipParams",
    "SlipState",
    "energy_gravity_offset",
    "min_vlo_energy",
    "slip_acceleration",
    "slip_energy",
    "slip_flow",
    "spring_force",
    "spring_kernel",
    "vlo_potential",
    "vlo_state",
    "vlo_violation",
]

#: Default regularization speed of eq. (16) [m/s]; see `energy_gravity_offset`.
V_MIN = 0.1


# --------------------------------------------------------------------------- model


@dataclass(frozen=True)
class SlipParams:
    """Bipedal SLIP parameters, defaults from the paper's Table I.

    Attributes:
        m: total mass [kg].
        alpha: angle of attack, measured from the ground [rad], in (0, pi/2).
        l0: spring rest length [m].
        k: spring stiffness [N/m].
        E: total energy of the gait, used to build VLO states [J]. It must exceed
            `min_vlo_energy` (the least potential energy of any VLO state, which is
            itself above m g l0 sin(alpha), the touchdown height's potential energy).
        g: magnitude of the Earth's gravity g0 [m/s^2].

    Raises:
        InvalidParameterError: a value is non-finite or out of its range.
    """

    m: float = 80.0
    alpha: float = 1.2
    l0: float = 1.0
    k: float = 15696.0
    E: float = 824.0
    g: float = 9.81

    def __post_init__(self) -> None:
        for name, unit in (("m", "kg"), ("l0", "m"), ("k", "N/m"), ("g", "m/s^2")):
            object.__setattr__(self, name, checks.positive(name, getattr(self, name), unit))
        object.__setattr__(
            self, "alpha", checks.in_range("alpha", self.alpha, 0.0, math.pi / 2, unit="rad")
        )
        object.__setattr__(self, "E", checks.finite("E", self.E))
        e_min = min_vlo_energy(self)
        if self.E <= e_min:
            raise InvalidParameterError(
                f"E must be > {e_min:.6g} J (the least potential energy m g z + k (l0 - z)^2 / 2"
                f" of a VLO state with z in [l0 sin(alpha), l0] = [{self.z_touchdown:.6g},"
                f" {self.l0:g}] m; m g l0 sin(alpha) = {self.m * self.g * self.z_touchdown:.6g}"
                f" J), got {self.E!r}"
            )

    @property
    def z_touchdown(self) -> float:
        """CoM height at touchdown, l0 sin(alpha) [m]."""
        return self.l0 * math.sin(self.alpha)


def vlo_potential(params: SlipParams, z: float) -> float:
    """Potential energy at a VLO of height z, m g z + k (l0 - z)^2 / 2 [J].

    At VLO the stance leg is vertical, so its length equals the CoM height z [m].
    """
    return params.m * params.g * z + 0.5 * params.k * (params.l0 - z) ** 2


def min_vlo_energy(params: SlipParams) -> float:
    """Least potential energy of a VLO state over z in [l0 sin(alpha), l0] [J].

    `vlo_potential` is a parabola with its minimum at z = l0 - m g / k (the static
    sag); the least value over the interval is at that z clipped to it.
    """
    z = min(max(params.l0 - params.m * params.g / params.k, params.z_touchdown), params.l0)
    return vlo_potential(params, z)


# ---------------------------------------------------------------- scalar kernels
# The right-hand side runs a few hundred times per step and ~10^5 times per fixed-point
# search, so the physics is written once on plain floats (`spring_kernel` also
# broadcasts over numpy arrays, for sampled trajectories); the public functions below
# validate their inputs and call these, and so does the flow (`slip_flow`).


def spring_kernel(k: float, l0: float, dx, dz):
    """(fx, fz, elastic energy) of one leg spring (k [N/m], l0 [m]) for the offset
    d = x_com - x_foot [m]: floats or numpy arrays, unchecked (`spring_force` checks)."""
    length = (dx * dx + dz * dz) ** 0.5
    s = k * (l0 - length) / length
    return s * dx, s * dz, 0.5 * k * (l0 - length) ** 2


def _springs(k: float, l0: float, x, z, feet: Sequence[tuple[float, float]]):
    """Sum of the spring forces of all active legs and their elastic energy."""
    fx = fz = elastic = 0.0
    for px, pz in feet:
        f_x, f_z, e = spring_kernel(k, l0, x - px, z - pz)
        fx, fz, elastic = fx + f_x, fz + f_z, elastic + e
    return fx, fz, elastic


def _dg_scale(
    m: float, v2: float, energy: float, energy_desired: float, k_e: float, v_min: float
) -> float:
    """Factor s with Delta g = s v, eq. (16) with |v|^2 regularized to max(|v|^2, v_min^2)."""
    return k_e * (energy_desired - energy) / (m * max(v2, v_min * v_min))


_F64 = np.dtype(np.float64)


def _xz(name: str, value: object) -> tuple[float, float]:
    """A validated planar vector (x, z) as two floats (raises as `checks.array` does).

    The control loop passes finite float64 arrays of shape (2,): those take a fast
    path that skips the general check's overhead (which runs otherwise).
    """
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (2,):
        x, z = value.tolist()
        if math.isfinite(x) and math.isfinite(z):
            return x, z
    a = checks.array(name, value, (2,))
    return float(a[0]), float(a[1])


# ------------------------------------------------------------- public physics


def spring_force(params: SlipParams, x_com: Sequence[float], x_foot: Sequence[float]) -> np.ndarray:
    """Force of one leg spring on the CoM, eq. (1): f = k (l0 - |d|) d / |d|, d = x_com - x_foot.

    It also equals the ground reaction force on that foot (the leg is massless).

    Args:
        params: SLIP parameters.
        x_com: CoM position (x, z) [m].
        x_foot: foot contact point (x, z) [m].

    Returns:
        The force (fx, fz) [N]; positive fz pushes the CoM up (compressed spring).

    Raises:
        InvalidParameterError: the CoM is on the foot (zero leg length).
    """
    (x, z), (px, pz) = _xz("x_com", x_com), _xz("x_foot", x_foot)
    fx, fz = _leg_force(params, x, z, px, pz, x_com)
    return np.array([fx, fz])


def _leg_force(params: SlipParams, x: float, z: float, px: float, pz: float, x_com: object):
    """`spring_force` on validated floats; `x_com` only names the point in the error."""
    dx, dz = x - px, z - pz
    if dx == 0.0 and dz == 0.0:
        raise InvalidParameterError(f"leg length must be > 0 m, got x_com = x_foot = {x_com}")
    fx, fz, _ = spring_kernel(params.k, params.l0, dx, dz)
    return fx, fz


def slip_acceleration(
    params: SlipParams,
    x_com: Sequence[float],
    feet: Sequence[Sequence[float]],
    g_vec: Sequence[float] | None = None,
) -> np.ndarray:
    """CoM acceleration of the SLIP, eq. (1), or of the controlled SLIP, eq. (17).

    Args:
        params: SLIP parameters.
        x_com: CoM position (x, z) [m].
        feet: the active foot points, each (x, z) [m] (none, one or two).
        g_vec: gravity field [m/s^2]; default g0 = (0, -g). Pass g0 + Delta g
            (`energy_gravity_offset`) for the energy-controlled SLIP g_v of eq. (17).

    Returns:
        The acceleration (xdd, zdd) [m/s^2].
    """
    x, z = _xz("x_com", x_com)
    gx, gz = (0.0, -params.g) if g_vec is None else _xz("g_vec", g_vec)
    fx = fz = 0.0
    for foot in feet:
        px, pz = _xz("x_foot", foot)
        f_x, f_z = _leg_force(params, x, z, px, pz, x_com)
        fx, fz = fx + f_x, fz + f_z
    return np.array([fx / params.m + gx, fz / params.m + gz])


def slip_energy(
    params: SlipParams,
    x_com: Sequence[float],
    v_com: Sequence[float],
    feet: Sequence[Sequence[float]],
) -> float:
    """Total energy, m |v|^2 / 2 + m g z + sum_i k (l0 - l_i)^2 / 2 over active legs [J].

    Uses the real gravity g0 (not g_v), so that it is the quantity the energy law of
    eq. (14)-(16) regulates.

    Args:
        params: SLIP parameters.
        x_com: CoM position (x, z) [m].
        v_com: CoM velocity (xd, zd) [m/s].
        feet: the active foot points, each (x, z) [m].
    """
    x, z = _xz("x_com", x_com)
    vx, vz = _xz("v_com", v_com)
    elastic = 0.0
    for foot in feet:  # k (l0 - l)^2 / 2 alone: it is finite at l = 0, the force is not
        px, pz = _xz("foot", foot)
        elastic += 0.5 * params.k * (params.l0 - math.hypot(x - px, z - pz)) ** 2
    return 0.5 * params.m * (vx * vx + vz * vz) + params.m * params.g * z + elastic


def energy_gravity_offset(
    params: SlipParams,
    v_com: Sequence[float],
    energy: float,
    energy_desired: float,
    k_E: float,
    v_min: float = V_MIN,
) -> np.ndarray:
    """Virtual gravity offset of the energy controller, eq. (16).

    Delta g = (1/m) v / max(|v|^2, v_min^2) k_E (E_d - E). With g_v = g0 + Delta g in
    eq. (17) the power of the extra field is m v . Delta g = k_E (E_d - E) (eq. (15)),
    so E -> E_d with time constant 1/k_E, as long as |v| >= v_min.

    Eq. (16) is singular at v = 0. The regularization replaces |v|^2 by
    max(|v|^2, v_min^2): below v_min the law stays in the direction of v but its
    magnitude is capped at k_E |E_d - E| / (m v_min) instead of diverging (and it is
    0 at v = 0). The default v_min = 0.1 m/s is an order of magnitude below SLIP
    walking speeds (~1 m/s), so on a gait the law is exact.

    Args:
        params: SLIP parameters (uses m).
        v_com: CoM velocity (xd, zd) [m/s].
        energy: current total energy E (`slip_energy`) [J].
        energy_desired: desired energy E_d [J].
        k_E: gain [1/s], >= 0.
        v_min: regularization speed [m/s], > 0.

    Returns:
        Delta g (x, z) [m/s^2].
    """
    vx, vz = _xz("v_com", v_com)
    s = _dg_scale(
        params.m,
        vx * vx + vz * vz,
        checks.finite("energy", energy),
        checks.finite("energy_desired", energy_desired),
        checks.nonnegative("k_E", k_E, "1/s"),
        checks.positive("v_min", v_min, "m/s"),
    )
    return np.array([s * vx, s * vz])


@dataclass(frozen=True)
class EnergyControl:
    """Settings of the energy-controlled SLIP, eq. (15)-(17).

    Attributes:
        k_E: gain of P = k_E (E_d - E) [1/s], >= 0.
        E_d: desired total energy [J].
        v_min: regularization speed of eq. (16) [m/s] (see `energy_gravity_offset`).
    """

    k_E: float
    E_d: float
    v_min: float = V_MIN

    def __post_init__(self) -> None:
        object.__setattr__(self, "k_E", checks.nonnegative("k_E", self.k_E, "1/s"))
        object.__setattr__(self, "E_d", checks.finite("E_d", self.E_d))
        object.__setattr__(self, "v_min", checks.positive("v_min", self.v_min, "m/s"))


# ----------------------------------------------------------------------- states


class Mode(IntEnum):
    """Contact mode; the value is the number of feet on the ground."""

    SINGLE = 1
    DOUBLE = 2


@dataclass(frozen=True)
class SlipState:
    """A SLIP state: CoM position and velocity and the feet on the ground.

    Attributes:
        x: CoM position (x, z) [m].
        v: CoM velocity (xd, zd) [m/s].
        feet: active foot points, each (x, z) [m]: one in single support, two in
            double support ordered (rear, front).
        leg: id (0 or 1) of the leg of ``feet[0]``; the other foot is leg ``1 - leg``.
            Ids alternate left/right and label the per-leg ground reaction forces.
    """

    x: np.ndarray
    v: np.ndarray
    feet: tuple[np.ndarray, ...]
    leg: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", checks.array("x", self.x, (2,)))
        object.__setattr__(self, "v", checks.array("v", self.v, (2,)))
        feet = tuple(checks.array(f"feet[{i}]", f, (2,)) for i, f in enumerate(self.feet))
        if len(feet) not in (1, 2):
            raise InvalidParameterError(f"a SLIP state needs 1 or 2 feet, got {len(feet)}")
        object.__setattr__(self, "feet", feet)
        if self.leg not in (0, 1):
            raise InvalidParameterError(f"leg must be 0 or 1, got {self.leg!r}")

    @property
    def mode(self) -> Mode:
        """Single or double support."""
        return Mode(len(self.feet))

    def energy(self, params: SlipParams) -> float:
        """Total energy (`slip_energy`) [J]."""
        return slip_energy(params, self.x, self.v, self.feet)


def vlo_violation(params: SlipParams, z: float, theta: float) -> str | None:
    """Why (z, theta) is not an admissible VLO state at energy params.E, or None.

    Admissible: l0 sin(alpha) < z < l0 (above touchdown height, stance spring not
    longer than l0), |theta| < pi/2 (moving forward), E > `vlo_potential` (z)
    (positive kinetic energy).
    """
    if not (math.isfinite(z) and math.isfinite(theta)):
        return f"VLO state must be finite, got z={z!r}, theta={theta!r}"
    if not params.z_touchdown < z < params.l0:
        return (
            f"VLO height z must be in (l0 sin(alpha), l0) = ({params.z_touchdown:.6g},"
            f" {params.l0:g}) m, got {z!r}"
        )
    if not abs(theta) < math.pi / 2:
        return f"VLO velocity angle theta must be in (-pi/2, pi/2) rad, got {theta!r}"
    potential = vlo_potential(params, z)
    if params.E <= potential:
        return (
            f"E = {params.E!r} J is too low for a VLO at z = {z!r} m: it must exceed the"
            f" potential energy m g z + k (l0 - z)^2 / 2 = {potential:.6g} J"
        )
    return None


def vlo_state(params: SlipParams, z: float, theta: float, x: float = 0.0) -> SlipState:
    """The VLO state of height z and velocity angle theta at energy params.E.

    The foot is at (x, 0) and the CoM at (x, z); the speed follows from the energy,
    |v| = sqrt(2 (E - m g z - k (l0 - z)^2 / 2) / m), v = |v| (cos theta, sin theta).

    Args:
        params: SLIP parameters (the energy is params.E).
        z: CoM height [m].
        theta: angle of the CoM velocity from +x, atan2(zd, xd) [rad].
        x: horizontal position of the CoM and the stance foot [m].

    Raises:
        InvalidParameterError: the state is not admissible (`vlo_violation`).
    """
    z, theta, x = checks.finite("z", z), checks.finite("theta", theta), checks.finite("x", x)
    problem = vlo_violation(params, z, theta)
    if problem is not None:
        raise InvalidParameterError(problem)
    speed = math.sqrt(2.0 * (params.E - vlo_potential(params, z)) / params.m)
    v = speed * np.array([math.cos(theta), math.sin(theta)])
    return SlipState(np.array([x, z]), v, (np.array([x, 0.0]),))


def slip_flow(
    params: SlipParams, feet: list[np.ndarray], control: EnergyControl | None
) -> Callable[[float, np.ndarray], list[float]]:
    """The flow f(t, y) of eq. (1), or of eq. (17) with eq. (16) when `control` is given.

    Args:
        params: SLIP parameters.
        feet: the active foot points (x, z) [m].
        control: the energy law's settings, or None.

    Returns:
        ``f(t, y) -> [xd, zd, xdd, zdd]`` for y = (x, z, xd, zd), as `solve_ivp` takes it.
    """
    m, k, l0, g = params.m, params.k, params.l0, params.g
    pts = [(float(f[0]), float(f[1])) for f in feet]

    def rhs(_t: float, y: np.ndarray) -> list[float]:
        x, z, xd, zd = y.tolist()
        fx, fz, elastic = _springs(k, l0, x, z, pts)
        ax, az = fx / m, fz / m - g
        if control is not None:
            v2 = xd * xd + zd * zd
            energy = 0.5 * m * v2 + m * g * z + elastic
            s = _dg_scale(m, v2, energy, control.E_d, control.k_E, control.v_min)
            ax, az = ax + s * xd, az + s * zd
        return [xd, zd, ax, az]

    return rhs
