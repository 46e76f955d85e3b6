"""Constraints, linear in the decision variables x = [qdd; tau; lambda]: lb <= A x <= ub.

Each constraint builds its rows (A, lb, ub) from a `State`. Contact constraints act on
contact forces through `State.force_map`, F = A_F x + b_F, which covers the active
contacts (F = their lambda block) and the base contact (F = the momentum balance,
see `wbc.model`) alike. So the friction cone of the biped's stance foot is a linear
constraint on (qdd, lambda) although its force is not a decision variable.

Types (registered for `Stack.from_dict` under the names in brackets):

* `TorqueLimit` [torque_limit]: lower <= tau <= upper.
* `NormalForce` [normal_force]: f_n >= min_force on each contact (unilateral contact).
* `FrictionCone` [friction_cone]: |f_t| <= mu f_n per tangential axis; in 3-D the
  inscribed pyramid |f_x|, |f_y| <= (mu / sqrt 2) f_n.
* `CopLimit` [cop_limit]: |tau_joint| <= (L / 2) f_n, the centre of pressure of a foot
  of length L centred under its ankle joint stays on the sole (for a massless foot
  the ground moment about the ankle equals the ankle torque).

Speed. The built-in constraints are immutable and state-independent in the form
``lo <= D x + K F_c <= hi`` (`Constraint.affine`): `ConstraintRows` builds everything
once per set of active contacts, and per tick only maps the base contact's rows
through its force map. A custom constraint needs only `rows`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from wbc import checks
from wbc.exceptions import InvalidParameterError, UnknownNameError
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

    Args:
        contacts: contact frames it applies to (active or base); a named contact that
            is not active at a tick has no force and no rows then.
    """

    def __init__(self, contacts: Sequence[str] | None = None, name: str | None = None) -> None:
        super().__init__(name)
        if isinstance(contacts, str):
            contacts = (contacts,)
        self.contacts = None if contacts is None else checks.names("contacts", contacts)

    def _applies_to(self, state: State) -> list[Contact]:
        present = {c.frame: c for c in state.contacts}
        if state.base_contact is not None:
            present[state.base_contact.frame] = state.base_contact
        if self.contacts is None:
            return list(present.values())
        known = state.contact_set.known
        for name in self.contacts:
            if name not in known:
                raise UnknownNameError("contact", name, sorted(known))
        return [present[n] for n in self.contacts if n in present]

    def affine(self, state: State) -> list[AffineRows]:
        return [self.force_rows(c, state) for c in self._applies_to(state)]

    @abstractmethod
    def force_rows(self, contact: Contact, state: State) -> AffineRows:
        """The rows of one contact (constant for a given layout of x)."""


@register_constraint("normal_force")
class NormalForce(ContactConstraint):
    """Unilateral contact: f_n >= min_force [N] on each contact.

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


@register_constraint("friction_cone")
class FrictionCone(ContactConstraint):
    """Linearized Coulomb cone: -mu f_n <= f_t <= mu f_n per tangential axis.

    Args:
        mu: friction coefficient; None uses each contact's own `Contact.mu`.
        contacts: contact frames it applies to; None = all (active and base).
    """

    def __init__(
        self,
        mu: float | None = None,
        contacts: Sequence[str] | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(contacts, name)
        self.mu = None if mu is None else checks.nonnegative("mu", mu)
        self._freeze()

    def force_rows(self, contact: Contact, state: State) -> AffineRows:
        tangents = contact.tangent_indices
        mu = contact.mu if self.mu is None else self.mu
        if len(tangents) == 2:
            mu = mu / np.sqrt(2.0)  # inscribed pyramid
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
