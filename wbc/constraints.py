"""Constraints, linear in the decision variables x = [qdd; tau; lambda]: lb <= A x <= ub.

Each constraint builds its rows (A, lb, ub) from a `State`. Contact constraints act on
contact forces through `State.force_map`, F = A_F x + b_F, which covers the active
contacts (F = their lambda block) and the base contact (F = the momentum balance,
see `wbc.model`) alike. So the friction cone of the biped's stance foot is a linear
constraint on (qdd, lambda) although its force is not a decision variable.

Types (registered for `Stack.from_dict` under the names in brackets):

* `TorqueLimit` [torque_limit]: lower <= tau <= upper.
* `NormalForce` [normal_force]: f_n >= min_force on each contact (unilateral contact);
  on a surface contact (`wbc.contacts`) each corner's f_n >= 0 (the CoP on the sole)
  and the total f_min <= sum f_n <= f_max.
* `FrictionCone` [friction_cone]: |f_t| <= mu' f_n per tangential axis (a surface
  contact: at each corner); in 3-D mu' = mu / sqrt 2 (the inscribed pyramid, inside
  the Coulomb cone: the default) or mu (the circumscribed one, TSID's), by `pyramid`.
* `CopLimit` [cop_limit]: |tau_joint| <= (L / 2) f_n, the centre of pressure of a foot
  of length L centred under its ankle joint stays on the sole (for a massless foot
  the ground moment about the ankle equals the ankle torque).
* `JointLimits` [joint_limits]: joint position, velocity and acceleration limits as
  bounds on qdd over a horizon dt (TSID's TaskJointPosVelAccBounds), defaults from
  the model (the URDF).

Speed. The built-in constraints are immutable and state-independent in the form
``lo <= D x + K F_c <= hi`` (`Constraint.affine`): `ConstraintRows` builds everything
once per set of active contacts, and per tick only maps the base contact's rows
through its force map. A custom constraint needs only `rows`. `JointLimits` depends on
(q, v), so it has only `rows`, evaluated every tick.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from wbc import checks, compiled
from wbc.contacts import SurfaceContact
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.kernels import memory
from wbc.model import Contact, State
from wbc.registry import TypeRegistry

Rows = tuple[np.ndarray, np.ndarray, np.ndarray]


class AffineRows(NamedTuple):
    """Rows lo <= D x + K F <= hi, F the force of `contact` (None: no force term)."""

    contact: str | None
    K: np.ndarray | None
    D: np.ndarray | None
    lo: np.ndarray
    hi: np.ndarray


class Constraint:
    """Base class: `rows(state)` gives (A (m, nx), lb (m,), ub (m,)), +-inf allowed.

    Subclasses implement `rows`, or `affine` (then `rows` follows and the rows are
    cached per set of active contacts). Built-in constraints are immutable: build a
    new one to change a limit.
    """

    type_name = "constraint"

    def __init__(self, name: str | None = None) -> None:
        self.name = self.type_name if name is None else checks.text("constraint name", name)

    def affine(self, state: State) -> list[AffineRows] | None:
        """The rows as `AffineRows` blocks that depend only on the layout of x and the
        active contacts, or None if they depend on the state otherwise."""
        return None

    def rows(self, state: State) -> Rows:
        """The constraint's rows at `state` over x = [qdd; tau; lambda]."""
        blocks = self.affine(state)
        if blocks is None:
            raise NotImplementedError(f"{type(self).__name__} implements neither rows nor affine")
        return _concat([_evaluate(blk, state) for blk in blocks], state.nx)

    def __setattr__(self, key: str, value: Any) -> None:
        if getattr(self, "_frozen", False):
            raise InvalidParameterError(
                f"{type(self).__name__} is immutable: build a new one to change {key!r}"
            )
        object.__setattr__(self, key, value)

    def _freeze(self) -> None:
        self._frozen = True

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


_TYPES = TypeRegistry("constraint type", Constraint, attr="type_name")
#: class decorator registering a Constraint subclass under a type name
register_constraint = _TYPES.register
#: names of the registered constraint types
constraint_types = _TYPES.names
#: a constraint from a dict ``{"type": ..., **constructor arguments}``
build_constraint = _TYPES.build


def _evaluate(blk: AffineRows, state: State) -> Rows:
    """D x + K (A_F x + b_F) in [lo, hi] as plain rows."""
    C = np.zeros((blk.lo.shape[0], state.nx)) if blk.D is None else blk.D.copy()
    lo, hi = blk.lo, blk.hi
    if blk.contact is not None:
        A, b = state.force_map(blk.contact)
        C += blk.K @ A
        Kb = blk.K @ b
        lo, hi = lo - Kb, hi - Kb
    return C, lo, hi


def _concat(blocks: list[Rows], nx: int) -> Rows:
    blocks = [b for b in blocks if b[0].shape[0]]
    if not blocks:
        return np.zeros((0, nx)), np.zeros(0), np.zeros(0)
    if len(blocks) == 1:
        return blocks[0]
    return tuple(np.concatenate(parts) for parts in zip(*blocks, strict=True))  # type: ignore[return-value]


def _bounds(name: str, value: float | Sequence[float] | None, default: float) -> np.ndarray:
    """A bound: one number or a 1-D array (+-inf allowed, NaN not), `default` if None."""
    if value is None:
        return np.array([default])
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError, OverflowError):
        a = np.array([np.nan])
    if a.ndim != 1 or a.size == 0 or np.any(np.isnan(a)) or isinstance(value, str | bytes):
        raise InvalidParameterError(f"{name} must be a number or a 1-D array, got {value!r}")
    return a


@register_constraint("torque_limit")
class TorqueLimit(Constraint):
    """lower <= tau <= upper [N m] (scalars or (na,)); lower defaults to -upper.

    Args:
        upper: upper limits [N m]; None for none.
        lower: lower limits [N m]; None for -upper.
    """

    def __init__(
        self,
        upper: float | Sequence[float] | None = None,
        lower: float | Sequence[float] | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(name)
        self.upper = _bounds("upper", upper, np.inf)
        self.lower = -self.upper if lower is None else _bounds("lower", lower, -np.inf)
        try:
            bad = bool(np.any(self.lower > self.upper))
        except ValueError:  # sizes that do not broadcast
            bad = True
        if bad:
            raise InvalidParameterError(
                "torque limits need lower <= upper of matching sizes, "
                f"got lower={self.lower}, upper={self.upper}"
            )
        self._freeze()

    def affine(self, state: State) -> list[AffineRows]:
        nv, na = state.nv, state.na
        for b in (self.lower, self.upper):
            if b.size not in (1, na):
                raise InvalidParameterError(
                    f"{self.name}: limits have {b.size} entries, the robot has {na} torques"
                )
        D = np.zeros((na, state.nx))
        D[:, nv : nv + na] = np.eye(na)
        lo = np.broadcast_to(self.lower, (na,)).copy()
        return [AffineRows(None, None, D, lo, np.broadcast_to(self.upper, (na,)).copy())]


class ContactConstraint(Constraint, ABC):
    """Rows per contact, from `force_rows`; `contacts` None = every contact with a force.

    A surface contact (`wbc.contacts.SurfaceContact`) is one contact here: its rows come
    from `surface_rows`, over its 12 corner forces (by default `force_rows` of each
    corner; the built-in constraints bound the whole contact, see each one).

    Args:
        contacts: contact frames it applies to (active or base); a named contact that
            is not active at a tick has no force and no rows then.
    """

    def __init__(self, contacts: Sequence[str] | None = None, name: str | None = None) -> None:
        super().__init__(name)
        if isinstance(contacts, str):
            contacts = (contacts,)
        self.contacts = None if contacts is None else checks.names("contacts", contacts)

    def _applies_to(self, state: State) -> list[Contact | SurfaceContact]:
        cs = state.contact_set
        present: dict[str, Contact | SurfaceContact] = {c.frame: c for c in cs.active}
        for c in state.contacts:  # the corners of surface contacts by name too
            present.setdefault(c.frame, c)
        if state.base_contact is not None:
            present[state.base_contact.frame] = state.base_contact
        if self.contacts is None:
            return [c for c in [*cs.active, state.base_contact] if c is not None]
        known = cs.known
        for name in self.contacts:
            if name not in known:
                raise UnknownNameError("contact", name, sorted(known))
        return [present[n] for n in self.contacts if n in present]

    def affine(self, state: State) -> list[AffineRows]:
        return [
            self.surface_rows(c, state) if isinstance(c, SurfaceContact)
            else self.force_rows(c, state)
            for c in self._applies_to(state)
        ]  # fmt: skip

    @abstractmethod
    def force_rows(self, contact: Contact, state: State) -> AffineRows:
        """The rows of one point contact (constant for a given layout of x)."""

    def surface_rows(self, contact: SurfaceContact, state: State) -> AffineRows:
        """The rows of a surface contact over its corner forces (12,): `force_rows` of
        each corner, side by side."""
        blocks = [self.force_rows(c, state) for c in state.robot._corners[contact.frame]]
        m = sum(b.lo.shape[0] for b in blocks)
        K = np.zeros((m, contact.dim))
        row = 0
        for i, b in enumerate(blocks):
            K[row : row + b.lo.shape[0], 3 * i : 3 * i + 3] = b.K
            row += b.lo.shape[0]
        if any(b.D is not None for b in blocks):
            raise InvalidParameterError(
                f"{self.name}: rows over x are not defined per corner of {contact.frame!r}"
            )
        lo = np.concatenate([b.lo for b in blocks])
        hi = np.concatenate([b.hi for b in blocks])
        return AffineRows(contact.frame, K, None, lo, hi)


@register_constraint("normal_force")
class NormalForce(ContactConstraint):
    """Unilateral contact: f_n >= min_force [N] on each contact.

    On a surface contact: every corner's f_n >= 0, which keeps the centre of pressure on
    the sole (`wbc.contacts`), and the whole contact's max(min_force, f_min) <= sum f_n
    <= f_max (the contact's own bounds; min_force applies to the sum, not per corner).

    Args:
        min_force: minimum normal force [N] (>= 0).
        contacts: contact frames it applies to; None = all (active and base).
    """

    def __init__(
        self,
        min_force: float = 0.0,
        contacts: Sequence[str] | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(contacts, name)
        self.min_force = checks.nonnegative("min_force", min_force, "[N]")
        self._freeze()

    def force_rows(self, contact: Contact, state: State) -> AffineRows:
        K = np.zeros((1, contact.dim))
        K[0, contact.normal_index] = 1.0
        return AffineRows(contact.frame, K, None, np.array([self.min_force]), np.array([np.inf]))

    def surface_rows(self, contact: SurfaceContact, state: State) -> AffineRows:
        # rows 0-3: corner i's f_n >= 0; row 4: f_min' <= sum of the corners' f_n <= f_max
        K = np.zeros((5, contact.dim))
        for i in range(4):
            K[i, 3 * i + contact.normal_axis] = 1.0
            K[4, 3 * i + contact.normal_axis] = 1.0
        f_max = np.inf if contact.f_max is None else contact.f_max
        f_min = max(self.min_force, contact.f_min)
        if f_min > f_max:
            raise InvalidParameterError(
                f"{self.name}: min_force {self.min_force!r} exceeds f_max {f_max!r} [N] of "
                f"the surface contact {contact.frame!r}"
            )
        lo = np.array([0.0, 0.0, 0.0, 0.0, f_min])
        return AffineRows(contact.frame, K, None, lo, np.array([np.inf] * 4 + [f_max]))


#: the friction pyramids of `FrictionCone` in 3-D
PYRAMIDS = ("inscribed", "circumscribed")


@register_constraint("friction_cone")
class FrictionCone(ContactConstraint):
    """Linearized Coulomb cone: -mu' f_n <= f_t <= mu' f_n per tangential axis.

    With one tangential axis (a planar contact) mu' = mu, exact. With two (3-D) the cone
    |f_t| <= mu f_n is replaced by a pyramid: `pyramid="inscribed"` (default) mu' =
    mu / sqrt(2), the largest one inside the cone (every force it allows is inside the
    cone: |f_t| <= sqrt(2) mu' f_n = mu f_n); "circumscribed" mu' = mu, the smallest
    one containing the cone (TSID's Contact6d), which allows |f_t| up to sqrt(2) mu f_n
    along a diagonal. A surface contact gets the pyramid at each of its corners, so
    its net force lies in the same pyramid (`wbc.contacts`).

    Args:
        mu: friction coefficient; None uses each contact's own `mu`.
        contacts: contact frames it applies to; None = all (active and base).
        pyramid: "inscribed" or "circumscribed" (3-D contacts only).
    """

    def __init__(
        self,
        mu: float | None = None,
        contacts: Sequence[str] | None = None,
        name: str | None = None,
        pyramid: str = "inscribed",
    ) -> None:
        super().__init__(contacts, name)
        self.mu = None if mu is None else checks.nonnegative("mu", mu)
        self.pyramid = checks.choice("friction pyramid", pyramid, PYRAMIDS)
        self._freeze()

    def force_rows(self, contact: Contact, state: State) -> AffineRows:
        tangents = contact.tangent_indices
        mu = contact.mu if self.mu is None else self.mu
        if len(tangents) == 2 and self.pyramid == "inscribed":
            mu = mu / np.sqrt(2.0)
        # f_t - mu f_n <= 0 and -f_t - mu f_n <= 0
        K = np.zeros((2 * len(tangents), contact.dim))
        for i, t in enumerate(tangents):
            K[2 * i, t], K[2 * i + 1, t] = 1.0, -1.0
        K[:, contact.normal_index] = -mu
        m = K.shape[0]
        return AffineRows(contact.frame, K, None, np.full(m, -np.inf), np.zeros(m))


@register_constraint("cop_limit")
class CopLimit(ContactConstraint):
    """Centre of pressure on the sole: |tau[joint]| <= (foot_length / 2) f_n.

    Args:
        foot_length: sole length L [m], centred under the ankle.
        joint: index of the ankle torque in tau.
        contact: the foot's contact frame; None = the base contact.
    """

    def __init__(
        self,
        foot_length: float,
        joint: int = 0,
        contact: str | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(None if contact is None else (contact,), name)
        self.foot_length = checks.positive("foot_length", foot_length, "[m]")
        if isinstance(joint, bool) or not isinstance(joint, int) or joint < 0:
            raise InvalidParameterError(f"joint must be a torque index >= 0, got {joint!r}")
        self.joint = joint
        self._freeze()

    def _applies_to(self, state: State) -> list[Contact]:
        if self.contacts is None:
            if state.base_contact is None:
                raise InvalidParameterError(
                    f"{self.name}: no contact given and the robot has no base contact"
                )
            return [state.base_contact]
        return super()._applies_to(state)

    def surface_rows(self, contact: SurfaceContact, state: State) -> AffineRows:
        raise InvalidParameterError(
            f"{self.name}: {contact.frame!r} is a surface contact, whose centre of pressure "
            "its corner forces keep on the sole (NormalForce); CopLimit is the sagittal "
            "limit of a point foot"
        )

    def force_rows(self, contact: Contact, state: State) -> AffineRows:
        if self.joint >= state.na:
            raise InvalidParameterError(
                f"{self.name}: joint {self.joint} out of range for {state.na} torques"
            )
        half = 0.5 * self.foot_length
        # tau_j - (L/2) f_n <= 0 and tau_j + (L/2) f_n >= 0
        D = np.zeros((2, state.nx))
        D[:, state.nv + self.joint] = 1.0
        K = np.zeros((2, contact.dim))
        K[:, contact.normal_index] = (-half, half)
        return AffineRows(contact.frame, K, D, np.array([-np.inf, 0.0]), np.array([0.0, np.inf]))


#: limits at or beyond this magnitude count as none (pinocchio's stand-in for "no limit"
#: is the largest float, TSID's is 1e10)
NO_LIMIT = 1e10


def _limit_values(name: str, value: float | Sequence[float] | None) -> np.ndarray | None:
    """A user's limit: None, or a number or 1-D array (+-inf allowed, NaN not)."""
    return None if value is None else _bounds(name, value, np.inf)


def _no_limit(a: np.ndarray) -> np.ndarray:
    """`a` with the entries at or beyond NO_LIMIT in magnitude set to +-inf."""
    return np.where(np.abs(a) >= NO_LIMIT, np.copysign(np.inf, a), a)


class _JointTable(NamedTuple):
    """What `JointLimits` needs of one robot, per side (the upper limits of the n rows'
    coordinates, then their lower limits as upper limits of -q): each side's velocity
    and q index (0 where the coordinate has no position limit), its sign and limits,
    whether any side has a viability bound, the rows' A per nx, and the table of
    `wbc.kernels.limits` pointing to those arrays."""

    n: int
    v_index: np.ndarray
    q_index: np.ndarray
    sign: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    viable: bool
    A: dict[int, np.ndarray]
    tab: np.ndarray


@register_constraint("joint_limits")
class JointLimits(Constraint):
    """Joint limits as bounds on qdd [rad/s^2 or m/s^2] over a horizon dt [s], per
    velocity coordinate i (TSID's TaskJointPosVelAccBounds, after del Prete, "Joint
    position and velocity bounds in discrete-time acceleration/torque control of robot
    manipulators", RA-L 2018); each coordinate's bounds are the tightest of

        position       q(t) = q + v t + qdd t^2 / 2 in [q_min, q_max] for t in [0, dt]:
                       the position after dt, or the joint's peak where it stops within
                       dt (`_upper_position_bound`)
        viability      (with `acceleration`) the state after dt can still stop before
                       the limit braking at a_max (`_upper_viability_bound`)
        velocity       |v + dt qdd| <= v_max
        acceleration   |qdd| <= a_max

    The position bound alone never lets q cross a limit under constant acceleration
    (it brakes with exactly -v^2 / (2 (q_max - q)) when it must); viability bounds the
    braking itself, which position bounds alone may ask to be large. A state already
    outside what the limits allow (lower > upper bound) gets TSID's resolution: the
    upper bound if it is the position one, else the lower.

    Defaults come from the model: `lowerPositionLimit`, `upperPositionLimit` and
    `velocityLimit` (the URDF's). A free flyer's coordinates are skipped; continuous
    (and other nq != nv) joints get no position limit. Values at or beyond NO_LIMIT
    (1e10) mean none, URDF velocity limits <= 0 mean none, and a URDF joint with
    lower >= upper (URDF's unset 0, 0) has no position limit.

    The bounds assume constant qdd over dt, so dt must be at least twice the control
    period h (TSID's constructor doubles its dt): a semi-implicit Euler step moves the
    joint by h v + h^2 qdd, twice the h^2 / 2 the bound allows for, and with dt = h the
    sample arm of tests/test_joint_limits.py overshoots its limit by 4e-5 rad and
    diverges; with dt = 2 h to 50 h it holds to 1e-15 rad.

    Args:
        dt: horizon [s] (> 0), at least twice the control period.
        lower, upper: position limits [rad or m], one number or an array over the
            velocity coordinates (nv,) or in the model's q layout (nq,) (entries of
            coordinates without a position limit are ignored); None: the model's.
        velocity: |v| limits [rad/s or m/s] (> 0, inf allowed), number or (nv,);
            None: the model's.
        acceleration: |qdd| limits (> 0, inf allowed), number or (nv,); None: none.
    """

    def __init__(
        self,
        dt: float,
        lower: float | Sequence[float] | None = None,
        upper: float | Sequence[float] | None = None,
        velocity: float | Sequence[float] | None = None,
        acceleration: float | Sequence[float] | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(name)
        self.dt = checks.positive("dt", dt, "[s]")
        self.lower = _limit_values("lower", lower)
        self.upper = _limit_values("upper", upper)
        self.velocity = _limit_values("velocity", velocity)
        self.acceleration = _limit_values("acceleration", acceleration)
        for key in ("velocity", "acceleration"):
            a = getattr(self, key)
            if a is not None and np.any(a <= 0.0):
                raise InvalidParameterError(f"{key} limits must be > 0 (inf allowed), got {a}")
        if self.lower is not None and self.upper is not None:
            try:
                bad = bool(np.any(self.lower >= self.upper))
            except ValueError:  # sizes that do not broadcast
                bad = True
            if bad:
                raise InvalidParameterError(
                    "joint position limits need lower < upper of matching sizes, "
                    f"got lower={self.lower}, upper={self.upper}"
                )
        self._tables: dict[int, tuple[Any, _JointTable]] = {}
        self._kernel = compiled.kernel("wbc.kernels.limits:joint_limit_bounds")
        self._freeze()

    def table(self, state: State) -> _JointTable:
        """The robot's limited coordinates and limits (built once per robot)."""
        robot = state.robot
        hit = self._tables.get(id(robot))
        if hit is None or hit[0] is not robot:
            hit = self._tables[id(robot)] = (robot, self._build(robot.model))
        return hit[1]

    def _user(self, key: str, value: np.ndarray, nv: int,
              q_map: tuple[int, np.ndarray, np.ndarray] | None = None) -> np.ndarray:  # fmt: skip
        """A user's limits over the velocity coordinates, from one number, (nv,) or, with
        q_map = (nq, q indices, their v indices), the model's q layout (nq,)."""
        if value.size == 1:
            return np.full(nv, value[0])
        if value.size == nv:
            return value.copy()
        if q_map is not None and value.size == q_map[0]:
            out = np.full(nv, np.nan)  # coordinates without a position limit
            out[q_map[2]] = value[q_map[1]]
            return out
        sizes = f"{nv}" + ("" if q_map is None else f" or {q_map[0]} (q layout)")
        raise InvalidParameterError(
            f"{self.name}: {key} has {value.size} entries, expected 1 or {sizes}"
        )

    def _build(self, model: Any) -> _JointTable:
        nv, nq = model.nv, model.nq
        q_of_v = np.full(nv, -1, dtype=np.int64)
        limited = np.ones(nv, dtype=bool)
        for joint in list(model.joints)[1:]:
            iv, iq, n = joint.idx_v, joint.idx_q, joint.nv
            if joint.shortname() == "JointModelFreeFlyer":
                limited[iv : iv + n] = False
            elif joint.nq == n:
                q_of_v[iv : iv + n] = np.arange(iq, iq + n)
        has_q = q_of_v >= 0
        q_layout, v_layout = q_of_v[has_q], np.flatnonzero(has_q)
        lo, hi = np.full(nv, -np.inf), np.full(nv, np.inf)
        lo[has_q] = np.asarray(model.lowerPositionLimit, float)[q_layout]
        hi[has_q] = np.asarray(model.upperPositionLimit, float)[q_layout]
        vel = np.asarray(model.velocityLimit, float).copy()
        for key, arr in (("lowerPositionLimit", lo), ("upperPositionLimit", hi),
                         ("velocityLimit", vel)):  # fmt: skip
            bad = np.flatnonzero(np.isnan(arr) & limited)
            if bad.size:
                raise InvalidParameterError(
                    f"{self.name}: the model's {key} is NaN at velocity coordinate "
                    f"{int(bad[0])}; give the limits explicitly"
                )
        unset = lo >= hi  # URDF's lower = upper = 0
        lo[unset], hi[unset] = -np.inf, np.inf
        vel[vel <= 0.0] = np.inf
        acc = np.full(nv, np.inf)
        q_map = (nq, q_layout, v_layout)
        if self.lower is not None:
            lo = self._user("lower", self.lower, nv, q_map)
        if self.upper is not None:
            hi = self._user("upper", self.upper, nv, q_map)
        if self.velocity is not None:
            vel = self._user("velocity", self.velocity, nv)
        if self.acceleration is not None:
            acc = self._user("acceleration", self.acceleration, nv)
        lo, hi = np.where(has_q, lo, -np.inf), np.where(has_q, hi, np.inf)
        lo, hi, vel, acc = (_no_limit(a) for a in (lo, hi, vel, acc))
        if np.any(lo >= hi):
            i = int(np.flatnonzero(lo >= hi)[0])
            raise InvalidParameterError(
                f"{self.name}: position limits need lower < upper, got [{lo[i]}, {hi[i]}] "
                f"at velocity coordinate {i}"
            )
        finite = np.isfinite(lo) | np.isfinite(hi) | np.isfinite(vel) | np.isfinite(acc)
        rows = np.flatnonzero(limited & finite)
        two = np.concatenate((rows, rows))
        q_max = np.concatenate((hi[rows], -lo[rows]))
        viable = bool(np.any(np.isfinite(q_max) & np.isfinite(acc[two])))
        arrays = (two, np.maximum(q_of_v[two], 0), np.repeat((1.0, -1.0), rows.size),
                  q_max, vel[two], acc[two])  # fmt: skip
        arrays = tuple(checks.readonly(np.ascontiguousarray(a)) for a in arrays)
        tab = np.array([rows.size, viable, *map(memory.address, arrays)], dtype=np.int64)
        return _JointTable(rows.size, *arrays, viable, {}, tab)

    def bounds(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """The bounds (lo, hi) on qdd of the limited coordinates at `state` [rad/s^2]
        (the tightest of the class docstring's, conflicts resolved), in one kernel call
        (`wbc.kernels.limits`)."""
        t = self.table(state)
        lo, hi = np.empty(t.n), np.empty(t.n)
        self._kernel(state.buf, state.layout.nq, t.tab, self.dt, lo, hi)
        return lo, hi

    def rows(self, state: State) -> Rows:
        """lo <= qdd_i <= hi for the limited coordinates (`bounds`)."""
        t = self.table(state)
        A = t.A.get(state.nx)
        if A is None:  # selection of qdd_i in x = [qdd; tau; lambda], per layout of x
            A = np.zeros((t.n, state.nx))
            A[np.arange(t.n), t.v_index[: t.n]] = 1.0
            A = t.A[state.nx] = checks.readonly(A)
        lo, hi = self.bounds(state)
        return A, lo, hi


def stack_rows(constraints: Sequence[Constraint], state: State) -> Rows:
    """All constraints' rows at `state`, stacked (m may be 0); no caching."""
    return _concat([c.rows(state) for c in constraints], state.nx)


class _Plan:
    """Rows of a constraint list for one set of active contacts (see `ConstraintRows`)."""

    __slots__ = ("K", "base", "constraints", "generic", "hi", "lo", "rows", "start")

    def __init__(self, constraints: Sequence[Constraint], state: State) -> None:
        self.constraints = tuple(constraints)  # keeps the ids of the cache key alive
        base_name = state.base_contact.frame if state.base_contact is not None else None
        fixed: list[Rows] = []
        base: list[AffineRows] = []
        self.generic: list[Constraint] = []
        for c in constraints:
            blocks = c.affine(state)
            if blocks is None:
                self.generic.append(c)
                continue
            for blk in blocks:
                # Only the base reaction's force map changes from tick to tick.
                if blk.contact is not None and blk.contact == base_name:
                    base.append(blk)
                else:
                    fixed.append(_evaluate(blk, state))
        nx = state.nx
        # The base rows go last, as one block: D x + K F_base with K stacked.
        fixed += [(np.zeros((b.lo.shape[0], nx)) if b.D is None else b.D, b.lo, b.hi) for b in base]
        self.rows, self.lo, self.hi = _concat(fixed, nx)
        self.base = base_name if base else None
        self.K = np.vstack([b.K for b in base]) if base else None
        self.start = self.rows.shape[0] - (self.K.shape[0] if base else 0)

    def __call__(self, state: State) -> Rows:
        C, lo, hi = self.rows.copy(), self.lo.copy(), self.hi.copy()
        if self.base is not None:
            A, b = state.force_map(self.base)
            i = self.start
            C[i:] += self.K.dot(A)
            Kb = self.K.dot(b)
            lo[i:] -= Kb
            hi[i:] -= Kb
        if self.generic:
            return _concat([(C, lo, hi), *(c.rows(state) for c in self.generic)], state.nx)
        return C, lo, hi


class ConstraintRows:
    """Stacks the rows of a constraint list per tick, built once per set of active
    contacts and layout of x (the built-in constraints are immutable).

    Row order: the rows that do not depend on the state, then the base contact's,
    then those of constraints without `affine` (evaluated every tick).
    """

    def __init__(self) -> None:
        self._plans: dict[tuple, _Plan] = {}

    def __call__(self, constraints: Sequence[Constraint], state: State) -> Rows:
        key = (state.contact_set, state.nv, state.na, *map(id, constraints))
        plan = self._plans.get(key)
        if plan is None:
            plan = self._plans[key] = _Plan(constraints, state)
        return plan(state)


def violation(rows: Rows, x: np.ndarray) -> float:
    """Largest violation max(lb - A x, A x - ub, 0) of `rows` at x."""
    A, lb, ub = rows
    if not A.shape[0]:
        return 0.0
    Ax = A @ x
    return float(max(0.0, np.max(lb - Ax), np.max(Ax - ub)))
