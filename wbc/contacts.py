"""Surface contacts: a rectangular sole on a frame, held by the forces at its four corners.

A `SurfaceContact` is TSID's Contact6d (src/contacts/contact-6d.cpp) in wbc's variables:
the contact wrench is not a decision variable of its own but the image of four corner
forces f_i (3-D, world axes) under the generator matrix G (6 x 12),

    [F; tau] = G [f_0; f_1; f_2; f_3],   G = [I  I  I  I; [p_0]x [p_1]x [p_2]x [p_3]x],

with F, tau and the corner points p_i in the contact frame (p_i = (+-L/2, +-W/2, 0),
tau about the frame's origin). Design (no kernel change): `RobotModel` adds the four
corners to its pinocchio model as OP_FRAME children of the contact frame (named
`corner_frames`, in TSID's order (-,-), (-,+), (+,-), (+,+)), and activating the
surface contact activates the four corners as 3-D point contacts (`Contact`, 12 force
components). The point-contact machinery (Jacobian rows, drift, the QP kernels) then
serves surface contacts unchanged; the 12 corner rows of Jc have rank 6 (the sole is
rigid), which the QP's elimination handles (dependent rows dropped), and the corner
forces left free by the dynamics (6 per sole, 18 for two soles on a floating base) are
chosen by the QP's contact-force term (`wbc.solvers.wqp`).

Why corners and not a 6-D wrench: the inequalities are then constant in world axes on
flat ground (world z normal) whatever the sole's yaw, and

* CoP. With every corner's normal force f_zi >= 0 and F_z = sum f_zi > 0, the centre
  of pressure c = sum f_zi p_i / F_z is a convex combination of the corners, so it lies
  in their convex hull, the L x W sole; conversely any CoP on the sole is reachable. In
  wrench terms c = (-tau_y / F_z, tau_x / F_z) (moments of the normal forces about the
  frame's origin, the sole at z = 0 of the frame). `NormalForce` on a surface contact
  gives these corner rows.
* Friction. A pyramid at each corner, |f_xi|, |f_yi| <= mu' f_zi, bounds the net force
  too: |F_t| <= sum |f_ti| (triangle inequality), so the net force lies in the same
  pyramid. mu' = mu / sqrt(2) (inscribed pyramid, every force in it is inside the
  Coulomb cone |f_t| <= mu f_z: `FrictionCone(pyramid="inscribed")`, the default) or
  mu' = mu (circumscribed, TSID's choice: contains the cone, allows |f_t| up to
  sqrt(2) mu f_z along a diagonal).
* Normal force. `NormalForce` bounds the whole contact, f_min <= sum f_zi <= f_max (not
  each corner), as TSID's Contact6d does.

The normal is a world axis (`normal_axis`, z by default): the ground under a surface
contact is flat and level (the sole parallel to it); a tilted sole with its corners on
level ground is not modelled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from wbc import checks
from wbc.exceptions import InvalidParameterError

if TYPE_CHECKING:  # pragma: no cover
    from wbc.model import Contact, State

__all__ = ["SurfaceContact", "Wrench", "corner_forces", "generator_matrix", "wrenches"]

#: the corners' signs (x, y) in TSID's order (its talos demos: contact_Point[0] =
#: [-lxn, -lxn, lxp, lxp], contact_Point[1] = [-lyn, lyp, -lyn, lyp])
CORNER_SIGNS = ((-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0))


class Wrench(NamedTuple):
    """A contact wrench in the contact frame: the force on the robot F (3,) [N], its
    moment tau (3,) about the frame's origin [N m], and the centre of pressure cop (2,)
    [m] on the sole plane (x, y of the frame; NaN when F_z <= 0, e.g. unloaded)."""

    force: np.ndarray
    torque: np.ndarray
    cop: np.ndarray


def _size(name: str, value: object) -> float:
    """A sole dimension: positive and finite [m] (InvalidParameterError naming it)."""
    return checks.positive(name, value, "[m]")


@dataclass(frozen=True)
class SurfaceContact:
    """A rectangular contact of length x width centred on a frame (module docstring).

    Attributes:
        frame: name of the contact frame (the sole's centre, z its normal; the sole in
            its x-y plane).
        length: sole length along the frame's x [m] (> 0, finite).
        width: sole width along the frame's y [m] (> 0, finite).
        mu: Coulomb friction coefficient (> 0, finite), used by `FrictionCone`.
        f_min: least total normal force [N] (>= 0, finite), used by `NormalForce`.
        f_max: largest total normal force [N] (> 0, finite), or None for none.
        normal_axis: world axis of the ground normal (2 = z).
    """

    frame: str
    length: float
    width: float
    mu: float = 1.0
    f_min: float = 0.0
    f_max: float | None = None
    normal_axis: int = 2

    def __post_init__(self) -> None:
        checks.text("contact frame", self.frame)
        set_ = object.__setattr__
        who = f"contact {self.frame!r}: "  # the errors name the contact
        set_(self, "length", _size(who + "length", self.length))
        set_(self, "width", _size(who + "width", self.width))
        set_(self, "mu", checks.positive(who + "mu", self.mu))
        set_(self, "f_min", checks.nonnegative(who + "f_min", self.f_min, "[N]"))
        if self.f_max is not None:
            set_(self, "f_max", checks.positive(who + "f_max", self.f_max, "[N]"))
            if self.f_min > self.f_max:
                raise InvalidParameterError(
                    f"{self.frame}: f_min must be <= f_max, got f_min={self.f_min!r} > "
                    f"f_max={self.f_max!r} [N]"
                )
        if isinstance(self.normal_axis, bool) or self.normal_axis not in (0, 1, 2):
            raise InvalidParameterError(f"normal_axis must be 0, 1 or 2, got {self.normal_axis!r}")

    @property
    def points(self) -> np.ndarray:
        """The corners p_i (4, 3) in the contact frame [m], in `corner_frames` order."""
        hl, hw = 0.5 * self.length, 0.5 * self.width
        return np.array([(sx * hl, sy * hw, 0.0) for sx, sy in CORNER_SIGNS])

    @property
    def corner_frames(self) -> tuple[str, ...]:
        """The names of the four corner frames `RobotModel` adds (`frame/corner_i`)."""
        return tuple(f"{self.frame}/corner_{i}" for i in range(4))

    @property
    def dim(self) -> int:
        """Force components of the contact when active: 4 corners x 3."""
        return 12

    def corner_contacts(self) -> tuple[Contact, ...]:
        """The four 3-D point contacts that stand for the surface contact."""
        from wbc.model import Contact

        return tuple(Contact(name, (0, 1, 2), self.normal_axis, self.mu)
                     for name in self.corner_frames)  # fmt: skip

    @property
    def generator(self) -> np.ndarray:
        """G (6, 12): the wrench [F; tau] at the frame's origin of the corner forces, all
        in the contact frame (module docstring; TSID's m_forceGenMat)."""
        return generator_matrix(self.points)


def generator_matrix(points: np.ndarray) -> np.ndarray:
    """G (6, 3 n) = [I ... I; [p_0]x ... [p_n-1]x] for contact points p_i (n, 3): the
    wrench [sum f_i; sum p_i x f_i] of forces f_i at the points."""
    P = np.asarray(points, dtype=float)
    G = np.zeros((6, 3 * P.shape[0]))
    for i, (x, y, z) in enumerate(P):
        G[:3, 3 * i : 3 * i + 3] = np.eye(3)
        G[3:, 3 * i : 3 * i + 3] = ((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0))
    return G


def wrench(contact: SurfaceContact, rotation: np.ndarray, corners_world: np.ndarray) -> Wrench:
    """The `Wrench` in the contact frame of the corner forces (4, 3) in world axes, for
    the contact frame's orientation `rotation` (3, 3): f_i = R^T f_i,world, then G."""
    R = np.asarray(rotation, dtype=float)
    local = np.asarray(corners_world, dtype=float).reshape(4, 3) @ R  # rows R^T f_i
    w = contact.generator @ local.ravel()
    F, tau = w[:3], w[3:]
    cop = np.array([-tau[1], tau[0]]) / F[2] if F[2] > 0.0 else np.full(2, math.nan)
    return Wrench(F, tau, cop)


def wrenches(state: State, x: np.ndarray) -> dict[str, Wrench]:
    """The `Wrench` of every active surface contact at x = [qdd; tau; lambda]."""
    lam = x[state.nv + state.na :]
    out: dict[str, Wrench] = {}
    for name, (contact, sl) in state.contact_set.surfaces.items():
        out[name] = wrench(contact, state.frame(name).rot, lam[sl])
    return out


def corner_forces(
    contact: SurfaceContact, rotation: np.ndarray, force: np.ndarray, torque: np.ndarray
) -> np.ndarray:
    """Corner forces (4, 3) in world axes that exert the wrench (force, torque) given in
    the contact frame [N, N m], the least-norm ones (f = G^+ [F; tau], then rotated to
    the world): e.g. a force reference for `QpSolver.set_force_reference`."""
    F = checks.array("force", force, (3,))
    tau = checks.array("torque", torque, (3,))
    local = np.linalg.pinv(contact.generator) @ np.concatenate((F, tau))
    return local.reshape(4, 3) @ np.asarray(rotation, dtype=float).T
