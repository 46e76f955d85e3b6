"""RobotModel wraps a pinocchio model; `update` computes the per-tick `State` once.

Everything a task or solver needs at a control tick (M, h, gravity torques, CoM and
its Jacobian, tracked frames' placements, Jacobians and Jdot*v, active contact
Jacobians) comes from one `computeAllTerms` sweep and is stored in a `State`. Tasks
read the State; they do not call pinocchio for anything the State already holds.

Decision variables. Solvers and constraints share one layout,

    x = [qdd (nv); tau (na); lambda (k)],

with the dynamics ``M qdd + h = S tau + Jc^T lambda`` (S = `actuation`, (nv, na)) and
lambda the world-frame forces of the *active* contacts along their axes. A fixed-base
robot that stands on the ground through its base (the biped's stance foot) has a
`base_contact`: its reaction is not a decision variable but the affine function of x
given by the momentum balance (`State.force_map`):

    F_base = m (J_com qdd + Jcom_dot v) - m g - sum_i F_i,

restricted to the base contact's axes (F_i: the active contacts' forces in world axes).

The core knows no robot: frames and contacts are named by the user. A floating base
only changes `actuation` (S = [0; I]) and forbids a base contact; the QP solvers take
S as given (tests/test_floating_base.py: pinocchio's sample humanoid).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from wbc import checks
from wbc.exceptions import InvalidParameterError, UnknownNameError, WbcError

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_F64 = np.dtype(np.float64)


@functools.cache
def identity(n: int) -> np.ndarray:
    """The read-only n x n identity (cached: np.eye costs ~1 us per call)."""
    return checks.readonly(np.eye(n))


def axis_selector(axes: Sequence[int]) -> slice | np.ndarray:
    """Index selecting `axes` (rows of a vector or matrix); a slice when evenly spaced.

    A slice gives a view (no copy, ~0.15 us); (0, 2) becomes ``slice(0, 3, 2)``.
    """
    axes = tuple(int(a) for a in axes)
    if len(axes) == 1:
        return slice(axes[0], axes[0] + 1)
    step = axes[1] - axes[0]
    if step > 0 and all(b - a == step for a, b in itertools.pairwise(axes)):
        return slice(axes[0], axes[-1] + 1, step)
    return np.array(axes)


@dataclass(frozen=True)
class Contact:
    """A point contact of a frame with the environment.

    Attributes:
        frame: name of the contact frame.
        axes: translational world axes (indices into x, y, z) that the contact holds,
            e.g. (0, 2) for a planar robot in the x-z plane.
        normal_axis: world axis of the contact normal (2 = z).
        mu: Coulomb friction coefficient used by friction-cone constraints.
    """

    frame: str
    axes: tuple[int, ...] = (0, 1, 2)
    normal_axis: int = 2
    mu: float = 1.0

    def __post_init__(self) -> None:
        axes = tuple(self.axes)
        if not axes or len(set(axes)) != len(axes) or any(a not in (0, 1, 2) for a in axes):
            raise InvalidParameterError(
                f"contact axes must be distinct elements of (0, 1, 2), got {self.axes}"
            )
        if self.normal_axis not in axes:
            raise InvalidParameterError(
                f"contact normal_axis {self.normal_axis} must be one of axes {axes}"
            )
        object.__setattr__(self, "axes", tuple(sorted(axes)))
        checks.nonnegative("mu", self.mu)

    @property
    def dim(self) -> int:
        """Number of force components (len(axes))."""
        return len(self.axes)

    @property
    def normal_index(self) -> int:
        """Position of the normal component in the contact's force vector."""
        return self.axes.index(self.normal_axis)

    @property
    def tangent_indices(self) -> tuple[int, ...]:
        """Positions of the tangential components in the contact's force vector."""
        return tuple(i for i, a in enumerate(self.axes) if a != self.normal_axis)


@dataclass(slots=True, eq=False)
class FrameState:
    """Kinematics of one tracked frame, all in the world frame (read-only by convention).

    Attributes:
        pos: position (3,) [m]; rot: orientation (3, 3).
        J: 6 x nv Jacobian, LOCAL_WORLD_ALIGNED (rows: linear xyz, angular xyz).
        drift: Jdot*v (6,), classical acceleration at zero joint acceleration
            [m/s^2, rad/s^2].
    """

    pos: np.ndarray
    rot: np.ndarray
    J: np.ndarray
    drift: np.ndarray
    _v: np.ndarray = field(repr=False)

    @property
    def vel(self) -> np.ndarray:
        """Frame velocity J v (6,) [m/s, rad/s] (computed on access)."""
        return self.J @ self._v


class ContactSet:
    """What depends only on which contacts are active (built once per set, then cached):
    the stacking of Jc and lambda, and the constant parts of the contacts' force maps."""

    __slots__ = ("base_A0", "base_mg", "base_sel", "contacts", "k", "known", "maps", "names")
    __slots__ += ("offsets", "selectors", "single")

    def __init__(self, model: RobotModel, contacts: tuple[Contact, ...]) -> None:
        base = model.base_contact
        self.contacts = contacts
        self.known = frozenset([*model.contacts, *([base.frame] if base else [])])
        self.names = tuple(c.frame for c in contacts)
        self.selectors = tuple(axis_selector(c.axes) for c in contacts)
        offs = np.cumsum([0, *(c.dim for c in contacts)])
        self.offsets = {
            c.frame: slice(int(a), int(b))
            for c, a, b in zip(contacts, offs, offs[1:], strict=False)
        }
        self.k = int(offs[-1])
        self.single = len(contacts) == 1
        nv, na = model.nv, model.actuation.shape[1]
        nx = nv + na + self.k
        # Active contacts: F = lambda block, a constant selection.
        self.maps: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for c in contacts:
            sl = self.offsets[c.frame]
            A = np.zeros((c.dim, nx))
            A[:, nv + na + sl.start : nv + na + sl.stop] = np.eye(c.dim)
            self.maps[c.frame] = (checks.readonly(A), checks.readonly(np.zeros(c.dim)))
        # Base: F = m J_com qdd + m (Jcom_dot v - g) - E lambda on its axes, with E
        # mapping lambda onto the base axes; all but the J_com and drift terms constant.
        self.base_A0 = self.base_sel = self.base_mg = None
        if base is not None:
            A = np.zeros((base.dim, nx))
            for c in contacts:
                for j, axis in enumerate(c.axes):
                    if axis in base.axes:
                        A[base.axes.index(axis), nv + na + self.offsets[c.frame].start + j] = -1.0
            self.base_A0 = A
            self.base_sel = axis_selector(base.axes)
            self.base_mg = model.mass * model.gravity[self.base_sel]


@dataclass(slots=True, eq=False)
class State:
    """Everything computed once per control tick (arrays are owned; read-only by convention).

    Derived quantities (M^-1, force maps, the closed-chain terms of `wbc.reduced`) are
    computed on first use and cached on the State, so mutating a field would make them
    stale: build a new State with `RobotModel.update` instead.

    Attributes:
        t: time [s]; q, v: configuration and velocity.
        M: joint-space inertia (nv, nv), full symmetric; h: C(q, v) v + g(q) (nv,) [N m];
        g: gravity torques (nv,) [N m].
        mass: total mass [kg]; gravity: gravity vector (3,) [m/s^2].
        com, com_vel, com_drift: CoM position [m], velocity [m/s] and Jcom_dot v
            [m/s^2] (3,); J_com: CoM Jacobian (3, nv).
        frames: tracked frames by name.
        contacts: active contacts (not the base) in stacking order;
        Jc: stacked contact Jacobian (rows = the contacts' axes) (k, nv);
        contact_drift: Jc_dot v (k,) [m/s^2].
        actuation: S (nv, na), generalized forces of the actuators are S tau; identity
            for a fixed base.
        base_contact: the contact through the fixed base, or None.
        info: free-form per-tick data from the caller (e.g. the gait phase).
        contact_set: the active contacts' layout (`ContactSet`: stacking of Jc and
            lambda, force maps), shared by every State with the same contacts.
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    M: np.ndarray
    h: np.ndarray
    g: np.ndarray
    mass: float
    gravity: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    com_drift: np.ndarray
    J_com: np.ndarray
    frames: dict[str, FrameState]
    contacts: tuple[Contact, ...]
    Jc: np.ndarray
    contact_drift: np.ndarray
    actuation: np.ndarray
    base_contact: Contact | None = None
    info: dict = field(default_factory=dict)
    contact_set: ContactSet | None = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def nv(self) -> int:
        """Number of velocity coordinates."""
        return self.v.shape[0]

    @property
    def na(self) -> int:
        """Number of actuated torques (columns of `actuation`)."""
        return self.actuation.shape[1]

    @property
    def nk(self) -> int:
        """Number of active contact force components (rows of Jc)."""
        return self.Jc.shape[0]

    @property
    def nx(self) -> int:
        """Size of the decision vector x = [qdd; tau; lambda]."""
        return self.v.shape[0] + self.actuation.shape[1] + self.Jc.shape[0]

    def memo(self, key: str, compute: Callable[[State], Any]) -> Any:
        """`compute(self)`, evaluated at most once per State (for derived quantities)."""
        try:
            return self._cache[key]
        except KeyError:
            value = self._cache[key] = compute(self)
            return value

    def frame(self, name: str) -> FrameState:
        """The tracked frame `name`; raises UnknownNameError listing the tracked ones."""
        try:
            return self.frames[name]
        except KeyError:
            raise UnknownNameError("frame", name, list(self.frames)) from None

    @property
    def Minv(self) -> np.ndarray:
        """M^-1 (nv, nv), by one Cholesky solve (LAPACK dposv), cached."""
        return self.memo("Minv", _inverse_inertia)

    def solve_M(self, b: np.ndarray) -> np.ndarray:
        """M^-1 b (uses the cached M^-1)."""
        return self.Minv.dot(b)

    @property
    def contact_names(self) -> tuple[str, ...]:
        """Names of the contacts with a force: the active ones, then the base contact."""
        names = tuple(c.frame for c in self.contacts)
        return names if self.base_contact is None else (*names, self.base_contact.frame)

    def force_map(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """The force of contact `name` as an affine function of x: F = A x + b.

        Args:
            name: an active contact's frame, or the base contact's frame.

        Returns:
            (A (dim, nx), b (dim,)): world-frame force on the robot along the contact's
            axes [N]. For the base contact this is the momentum balance of the module
            docstring; for an active contact A selects its lambda block and b = 0.
        """
        return self.memo("force:" + name, lambda s: _force_map(s, name))

    def contact_forces(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Every contact's force [N] (active contacts, then the base) at x."""
        forces: dict[str, np.ndarray] = {}
        lam = x[self.nv + self.na :]
        for name, sl in self.contact_set.offsets.items():
            forces[name] = lam[sl]
        if self.base_contact is not None:
            A, b = self.force_map(self.base_contact.frame)
            forces[self.base_contact.frame] = A @ x + b
        return forces


def _inverse_inertia(state: State) -> np.ndarray:
    _, Minv, info = lapack.dposv(state.M, identity(state.nv))
    if info != 0:
        raise WbcError(f"the inertia matrix M is not positive definite (LAPACK info {info})")
    return Minv


def _force_map(state: State, name: str) -> tuple[np.ndarray, np.ndarray]:
    cs = state.contact_set
    fixed = cs.maps.get(name)
    if fixed is not None:
        return fixed
    base = state.base_contact
    if base is None or name != base.frame:
        raise UnknownNameError("contact", name, list(state.contact_names))
    A = cs.base_A0.copy()
    sel = cs.base_sel
    np.multiply(state.J_com[sel], state.mass, out=A[:, : state.nv])
    return A, state.mass * state.com_drift[sel] - cs.base_mg


class RobotModel:
    """A pinocchio model plus the frames and contacts the controller tracks.

    Args:
        model: a pinocchio Model.
        frames: names of frames whose kinematics every `State` carries.
        contacts: contacts that can be activated by name in `update`.
        base_contact: the contact through the fixed base (its frame must be fixed to
            the universe), whose reaction is the momentum balance (module docstring);
            None if the robot does not stand on its base.
        actuation: S (nv, na), generalized actuator forces S tau: the identity (full
            actuation, the default; then na == nv means S = I) or na < nv columns.
    """

    def __init__(
        self,
        model: pin.Model,
        frames: Sequence[str] = (),
        contacts: Sequence[Contact] = (),
        base_contact: Contact | None = None,
        actuation: np.ndarray | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.nq, self.nv = model.nq, model.nv
        self.mass = float(pin.computeTotalMass(model))
        self.gravity = checks.readonly(np.array(model.gravity.linear, dtype=float))
        self.contacts = {c.frame: c for c in contacts}
        if len(self.contacts) != len(contacts):
            raise InvalidParameterError(f"contact frames must be distinct, got {contacts}")
        available = [f.name for f in model.frames]
        names = list(dict.fromkeys([*frames, *self.contacts]))
        for name in [*names, *([base_contact.frame] if base_contact else [])]:
            if not model.existFrame(name):
                raise UnknownNameError("frame", name, available)
        if base_contact is not None:
            if model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer":
                raise InvalidParameterError("a floating-base model cannot have a base_contact")
            if model.frames[model.getFrameId(base_contact.frame)].parentJoint != 0:
                raise InvalidParameterError(
                    f"base_contact frame {base_contact.frame!r} must be fixed to the universe"
                )
            if base_contact.frame in self.contacts:
                raise InvalidParameterError(
                    f"{base_contact.frame!r} cannot be both the base contact and a contact"
                )
        self.base_contact = base_contact
        self.frame_names = tuple(names)
        self._frame_ids = tuple(model.getFrameId(n) for n in names)
        if actuation is None:
            actuation = np.eye(self.nv)
        self.actuation = checks.array("actuation", actuation, (self.nv, None))
        na = self.actuation.shape[1]
        if na > self.nv or (na == self.nv and not np.array_equal(self.actuation, np.eye(na))):
            raise InvalidParameterError(
                f"actuation must be (nv, na) with na < nv, or the identity (full actuation); "
                f"got shape {self.actuation.shape}"
            )
        checks.readonly(self.actuation)
        self._contact_sets: dict[tuple[str, ...], ContactSet] = {}
        self._no_contact = (checks.readonly(np.zeros((0, self.nv))), checks.readonly(np.zeros(0)))
        # pinocchio >= 4 returns the full symmetric M; older bindings only the upper
        # triangle. Checked once here, so update() pays nothing when M is full.
        pin.crba(
            model, self.data, pin.randomConfiguration(model, -np.ones(self.nq), np.ones(self.nq))
        )
        self._lower = (
            None if np.array_equal(self.data.M, self.data.M.T) else np.tril_indices(self.nv, -1)
        )
        # Views into `data` (pinocchio writes in place), fetched once: each attribute
        # access on Data costs ~0.2 us, a copy of a view ~0.1 us.
        d = self.data
        self._views = (d.M, d.nle, d.g, d.com[0], d.vcom[0], d.acom[0], d.Jcom)
        # oMf's translation and rotation are views that pinocchio updates in place
        self._frame_items = tuple(
            (name, fid, d.oMf[fid].translation, d.oMf[fid].rotation)
            for name, fid in zip(names, self._frame_ids, strict=True)
        )

    def contact_set(self, names: Sequence[str]) -> ContactSet:
        """The cached description of the active contacts `names` (validated once)."""
        try:
            key = tuple(names)
            cs = self._contact_sets.get(key)
        except TypeError:  # not iterable, or unhashable names
            cs, key = None, None
        if cs is None:
            if key is None or isinstance(names, str):
                raise InvalidParameterError(
                    f"contacts must be a sequence of contact names, got {names!r}"
                    f" (known: {', '.join(self.contacts) or 'none'})"
                )
            for name in key:
                if name not in self.contacts:
                    raise UnknownNameError("contact", name, list(self.contacts))
            if len(set(key)) != len(key):
                raise InvalidParameterError(f"active contacts must be distinct, got {key}")
            cs = self._contact_sets[key] = ContactSet(self, tuple(self.contacts[n] for n in key))
        return cs

    @staticmethod
    def _vector(name: str, x: object, n: int) -> np.ndarray:
        # Fast path for what a control loop passes (a float64 array of the right shape);
        # its finiteness is checked on the dynamics (`update`), one check for q and v.
        if type(x) is np.ndarray and x.dtype is _F64 and x.shape == (n,):
            return x.copy()
        return np.array(checks.array(name, x, (n,)))

    def update(
        self,
        q: np.ndarray,
        v: np.ndarray,
        contacts: Sequence[str] = (),
        t: float = 0.0,
        info: dict | None = None,
    ) -> State:
        """Compute the State at (q, v) with the named contacts active.

        Args:
            q: configuration (nq,); v: velocity (nv,) (finite, else InvalidParameterError).
            contacts: names of the active contacts (frames given at construction).
            t: time [s], carried for time-dependent tasks.
            info: free-form data passed to tasks (e.g. gait phase).
        """
        q = self._vector("q", q, self.nq)
        v = self._vector("v", v, self.nv)
        cs = self.contact_set(contacts)
        model, data = self.model, self.data
        # One sweep: M, nle, g, joint Jacobians, CoM, and data.a at qdd = 0 (so the
        # frames' classical accelerations below are Jdot v).
        pin.computeAllTerms(model, data, q, v)
        M, nle, g, com, vcom, acom, Jcom = self._views
        # nle = C(q, v) v + g(q) is NaN or inf when an entry of q or v is (or overflows)
        if not math.isfinite(nle.dot(nle)):
            checks.array("q", q, (self.nq,))
            checks.array("v", v, (self.nv,))
            raise InvalidParameterError(f"the dynamics at q = {q}, v = {v} are not finite")
        pin.updateFramePlacements(model, data)
        pin.centerOfMass(model, data, pin.ACCELERATION, False)
        M = M.copy()
        if self._lower is not None:
            M[self._lower] = M.T[self._lower]
        frames = {}
        for name, fid, pos, rot in self._frame_items:
            frames[name] = FrameState(
                pos.copy(),
                rot.copy(),
                pin.getFrameJacobian(model, data, fid, _LWA),
                # .vector refers to the temporary Motion's memory: copy it
                pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector.copy(),
                v,
            )
        if cs.single:
            f, sel = frames[cs.names[0]], cs.selectors[0]
            Jc, drift_c = f.J[sel], f.drift[sel]
        elif cs.k:
            Jc = np.concatenate(
                [frames[n].J[s] for n, s in zip(cs.names, cs.selectors, strict=True)]
            )
            drift_c = np.concatenate(
                [frames[n].drift[s] for n, s in zip(cs.names, cs.selectors, strict=True)]
            )
        else:
            Jc, drift_c = self._no_contact
        # Positional: keyword construction of this 21-field State costs 2x more.
        if type(t) is not float or not math.isfinite(t):
            t = checks.finite("t", t)
        return State(
            t, q, v, M, nle.copy(), g.copy(), self.mass, self.gravity,
            com.copy(), vcom.copy(), acom.copy(), Jcom.copy(), frames, cs.contacts, Jc,
            drift_c, self.actuation, self.base_contact, {} if info is None else dict(info), cs,
        )  # fmt: skip
