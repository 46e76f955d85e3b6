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

Contacts are declared once, on the RobotModel: point contacts (`Contact`) and surface
contacts (`wbc.contacts.SurfaceContact`, a rectangular sole whose four corners the
model adds to its pinocchio model and activates as four 3-D point contacts). Which of
them are active is said per tick: `update(q, v)` (contacts=None) activates every
declared contact, `update(q, v, contacts=())` none (flight), and a sequence of names
those contacts. So a robot that declares its feet stands on them unless told
otherwise; it never falls freely by omission.
"""

from __future__ import annotations

import ctypes
import functools
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from wbc import checks, compiled
from wbc.contacts import SurfaceContact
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
            [m/s^2, rad/s^2] (a surface contact's corner: its sole's rigid motion, without
            the centripetal term; `wbc.model._rigid_points`).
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
    the stacking of Jc and lambda, and the constant parts of the contacts' force maps.

    Attributes:
        active: the active contacts as declared (point and surface contacts).
        contacts: the active point contacts in stacking order, a surface contact's four
            corners in its place; names: their frames; offsets: their lambda slices.
        surfaces: per active surface contact, (the contact, its 12 corner forces' slice
            of lambda).
        known: every contact name a constraint may refer to (declared, corners, base).
    """

    __slots__ = ("active", "base_A0", "base_mg", "base_sel", "contacts", "k", "kernel_table")
    __slots__ += ("known", "maps", "names", "offsets", "selectors", "single", "surfaces")

    def __init__(self, model: RobotModel, contacts: tuple[Contact | SurfaceContact, ...]) -> None:
        base = model.base_contact
        self.active = contacts
        points: list[Contact] = []
        for c in contacts:
            points += model._corners[c.frame] if isinstance(c, SurfaceContact) else [c]
        corners = [name for pts in model._corners.values() for name in (p.frame for p in pts)]
        self.known = frozenset([*model.contacts, *corners, *([base.frame] if base else [])])
        contacts = tuple(points)
        self.contacts = contacts
        self.names = tuple(c.frame for c in contacts)
        self.selectors = tuple(axis_selector(c.axes) for c in contacts)
        offs = np.cumsum([0, *(c.dim for c in contacts)])
        self.offsets = {
            c.frame: slice(int(a), int(b))
            for c, a, b in zip(contacts, offs, offs[1:], strict=False)
        }
        self.surfaces: dict[str, tuple[SurfaceContact, slice]] = {}
        for c in self.active:
            if isinstance(c, SurfaceContact):
                first, last = (self.offsets[p.frame] for p in model._corners[c.frame][::3])
                self.surfaces[c.frame] = (c, slice(first.start, last.stop))
        self.k = int(offs[-1])
        self.single = len(contacts) == 1
        # for `wbc.kernels.contacts.contact_rows`: (frame offset, dim, axes) per contact
        self.kernel_table = np.zeros((len(contacts), 5), dtype=np.int64)
        for row, c in zip(self.kernel_table, contacts, strict=True):
            row[: 2 + c.dim] = (model.layout.frames[c.frame], c.dim, *c.axes)
        nv, na = model.nv, model.actuation.shape[1]
        nx = nv + na + self.k
        # Active contacts: F = lambda block, a constant selection (a surface contact's:
        # its 12 corner forces).
        self.maps: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        blocks = [(c.frame, self.offsets[c.frame]) for c in contacts]
        blocks += [(name, sl) for name, (_, sl) in self.surfaces.items()]
        for name, sl in blocks:
            dim = sl.stop - sl.start
            A = np.zeros((dim, nx))
            A[:, nv + na + sl.start : nv + na + sl.stop] = np.eye(dim)
            self.maps[name] = (checks.readonly(A), checks.readonly(np.zeros(dim)))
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


class StateLayout:
    """Where each quantity lies in a State's buffer (`wbc.kernels.state`), per model.

    Attributes:
        size: buffer length; q, v, M, h, g, com, com_vel, com_drift, J_com: slices;
        frames: per tracked frame name, the offset of its block (pos 3, rot 9, J 6 nv,
        drift 6); frame_size: that block's length.
    """

    def __init__(self, nq: int, nv: int, frames: Sequence[str]) -> None:
        o = 0
        self.nq, self.nv = nq, nv
        for name, n in (("q", nq), ("v", nv), ("M", nv * nv), ("h", nv), ("g", nv)):
            setattr(self, name, slice(o, o + n))
            o += n
        for name, n in (("com", 3), ("com_vel", 3), ("com_drift", 3), ("J_com", 3 * nv)):
            setattr(self, name, slice(o, o + n))
            o += n
        self.frame_size = 12 + 6 * nv + 6
        self.frames = {name: o + i * self.frame_size for i, name in enumerate(frames)}
        self.size = o + len(self.frames) * self.frame_size


class _Frames(Mapping):
    """The tracked frames of a State by name, each `FrameState` built on first access
    (it refers to the State's buffer, not the State: no reference cycle)."""

    __slots__ = ("_buf", "_layout", "_made", "_v")

    def __init__(self, buf: np.ndarray, layout: StateLayout, v: np.ndarray) -> None:
        self._buf, self._layout, self._v, self._made = buf, layout, v, {}

    def __getitem__(self, name: str) -> FrameState:
        f = self._made.get(name)
        if f is None:
            o = self._layout.frames[name]  # KeyError for an untracked name
            buf, nv = self._buf, self._layout.nv
            f = self._made[name] = FrameState(
                buf[o : o + 3],
                buf[o + 3 : o + 12].reshape(3, 3),
                buf[o + 12 : o + 12 + 6 * nv].reshape(6, nv),
                buf[o + 12 + 6 * nv : o + 18 + 6 * nv],
                self._v,
            )
        return f

    def __iter__(self):
        return iter(self._layout.frames)

    def __len__(self) -> int:
        return len(self._layout.frames)


class _lazy:
    """A State attribute computed on first access, then an instance attribute.

    functools.cached_property takes a lock per access in Python < 3.12 (~0.5 us);
    this non-data descriptor costs nothing after the first access.
    """

    def __init__(self, func: Callable) -> None:
        self.func, self.name, self.__doc__ = func, func.__name__, func.__doc__

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        value = obj.__dict__[self.name] = self.func(obj)
        return value


def _view(name: str, shape: Callable[[StateLayout], tuple[int, ...]] | None = None):
    """A State attribute: a view of its buffer (module docstring), built on first access."""

    def get(self: State) -> np.ndarray:
        lay = self.layout
        view = self.buf[getattr(lay, name)]
        return view if shape is None else view.reshape(shape(lay))

    get.__name__ = name
    return _lazy(get)


class State:
    """Everything computed once per control tick (read-only by convention).

    The numbers live in one float64 buffer `buf` (what the compiled kernels read; its
    layout `StateLayout`), filled by `RobotModel.update`; the attributes below are
    views of it, built on first access. Derived quantities (M^-1, force maps, the
    closed-chain terms of `wbc.reduced`) are computed on first use and cached on the
    State, so mutating a field would make them stale: build a new State with
    `RobotModel.update` instead.

    Attributes:
        t: time [s]; q, v: configuration and velocity.
        M: joint-space inertia (nv, nv), full symmetric; h: C(q, v) v + g(q) (nv,) [N m];
        g: gravity torques (nv,) [N m].
        mass: total mass [kg]; gravity: gravity vector (3,) [m/s^2].
        com, com_vel, com_drift: CoM position [m], velocity [m/s] and Jcom_dot v
            [m/s^2] (3,); J_com: CoM Jacobian (3, nv).
        frames: tracked frames by name (`FrameState`).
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

    def __init__(
        self,
        t: float,
        buf: np.ndarray,
        robot: RobotModel,
        contact_set: ContactSet,
        info: dict | None = None,
    ) -> None:
        self.t, self.buf, self.robot, self.contact_set = t, buf, robot, contact_set
        self.layout = robot.layout
        self.info = {} if info is None else info
        self._cache: dict = {}

    q = _view("q")
    v = _view("v")
    M = _view("M", lambda lay: (lay.nv, lay.nv))
    h = _view("h")
    g = _view("g")
    com = _view("com")
    com_vel = _view("com_vel")
    com_drift = _view("com_drift")
    J_com = _view("J_com", lambda lay: (3, lay.nv))

    @_lazy
    def frames(self) -> Mapping[str, FrameState]:
        """Tracked frames by name (each built on first access)."""
        return _Frames(self.buf, self.layout, self.v)

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        return self.robot.mass

    @property
    def gravity(self) -> np.ndarray:
        """Gravity (3,) [m/s^2]."""
        return self.robot.gravity

    @property
    def actuation(self) -> np.ndarray:
        """S (nv, na)."""
        return self.robot.actuation

    @property
    def base_contact(self) -> Contact | None:
        """The contact through the fixed base, or None."""
        return self.robot.base_contact

    @property
    def contacts(self) -> tuple[Contact, ...]:
        """The active contacts (not the base), in stacking order."""
        return self.contact_set.contacts

    @_lazy
    def Jc(self) -> np.ndarray:
        """Stacked contact Jacobian (k, nv)."""
        return self._contact_rows(0)

    @_lazy
    def contact_drift(self) -> np.ndarray:
        """Jc_dot v (k,) [m/s^2]."""
        return self._contact_rows(1)

    def _contact_rows(self, which: int) -> np.ndarray:
        cs = self.contact_set
        if not cs.k:
            return self.robot._no_contact[which]
        parts = []
        for name, sel in zip(cs.names, cs.selectors, strict=True):
            f = self.frames[name]
            parts.append((f.J if which == 0 else f.drift)[sel])
        return parts[0] if cs.single else np.concatenate(parts)

    @property
    def nv(self) -> int:
        """Number of velocity coordinates."""
        return self.layout.nv

    @property
    def na(self) -> int:
        """Number of actuated torques (columns of `actuation`)."""
        return self.robot.actuation.shape[1]

    @property
    def nk(self) -> int:
        """Number of active contact force components (rows of Jc)."""
        return self.contact_set.k

    @property
    def nx(self) -> int:
        """Size of the decision vector x = [qdd; tau; lambda]."""
        return self.layout.nv + self.robot.actuation.shape[1] + self.contact_set.k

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
            raise UnknownNameError("frame", name, list(self.layout.frames)) from None

    @property
    def Minv(self) -> np.ndarray:
        """M^-1 (nv, nv), by one Cholesky solve (LAPACK dposv), cached."""
        return self.memo("Minv", _inverse_inertia)

    def solve_M(self, b: np.ndarray) -> np.ndarray:
        """M^-1 b (uses the cached M^-1)."""
        return self.Minv.dot(b)

    @property
    def contact_names(self) -> tuple[str, ...]:
        """Names of the contacts with a force: the active ones (point contacts, and the
        corners of the active surface contacts), then the base contact."""
        cs = self.contact_set
        names = (*cs.names, *cs.surfaces)
        base = self.robot.base_contact
        return names if base is None else (*names, base.frame)

    def force_map(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """The force of contact `name` as an affine function of x: F = A x + b.

        Args:
            name: an active contact's frame (a point contact, a surface contact or one
                of its corners), or the base contact's frame.

        Returns:
            (A (dim, nx), b (dim,)): world-frame force on the robot along the contact's
            axes [N]. For the base contact this is the momentum balance of the module
            docstring; for an active contact A selects its lambda block and b = 0 (a
            surface contact's: its four corner forces, dim 12).
        """
        return self.memo("force:" + name, lambda s: _force_map(s, name))

    def contact_forces(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Every contact's force [N] on the robot, world axes (active contacts, then the
        base) at x: a point contact's along its axes, a surface contact's net force (3,),
        the sum of its corner forces (its wrench: `wbc.contacts.wrenches`)."""
        forces: dict[str, np.ndarray] = {}
        lam = x[self.nv + self.na :]
        cs = self.contact_set
        corners = self.robot._corner_names
        for name, sl in cs.offsets.items():
            if name not in corners:
                forces[name] = lam[sl]
        for name, (_, sl) in cs.surfaces.items():
            forces[name] = lam[sl].reshape(4, 3).sum(axis=0)
        if self.base_contact is not None:
            A, b = self.force_map(self.base_contact.frame)
            forces[self.base_contact.frame] = A @ x + b
        return forces

    def __repr__(self) -> str:
        return f"State(t={self.t}, q={self.q.tolist()}, contacts={self.contact_set.names})"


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
        model: a pinocchio Model. With surface contacts, `RobotModel.model` is a copy of
            it with each sole's four corner frames added (OP_FRAME children of the
            contact frame at (+-length/2, +-width/2, 0) in it, no inertia; their names
            `SurfaceContact.corner_frames`); the model passed in is left unchanged.
        frames: names of frames whose kinematics every `State` carries.
        contacts: the robot's contacts (`Contact` points, `SurfaceContact` soles),
            active in `update` unless it names others (module docstring).
        base_contact: the contact through the fixed base (its frame must be fixed to
            the universe), whose reaction is the momentum balance (module docstring);
            None if the robot does not stand on its base.
        actuation: S (nv, na), generalized actuator forces S tau: the identity (full
            actuation, the default; then na == nv means S = I) or na < nv columns.

    A frame that the model does not have raises UnknownNameError listing close matches.
    """

    def __init__(
        self,
        model: pin.Model,
        frames: Sequence[str] = (),
        contacts: Sequence[Contact | SurfaceContact] = (),
        base_contact: Contact | None = None,
        actuation: np.ndarray | None = None,
    ) -> None:
        if isinstance(contacts, Contact | SurfaceContact | str):
            contacts = (contacts,)  # type: ignore[assignment]
        for c in contacts:
            if not isinstance(c, Contact | SurfaceContact):
                raise InvalidParameterError(
                    f"contacts must be Contact or SurfaceContact objects, got {c!r}"
                )
        if base_contact is not None and not isinstance(base_contact, Contact):
            raise InvalidParameterError(
                f"base_contact must be a (point) Contact, got {base_contact!r}"
            )
        self.contacts: dict[str, Contact | SurfaceContact] = {c.frame: c for c in contacts}
        if len(self.contacts) != len(contacts):
            raise InvalidParameterError(f"contact frames must be distinct, got {contacts}")
        available = [f.name for f in model.frames]
        names = list(dict.fromkeys([*frames, *self.contacts]))
        for name in [*names, *([base_contact.frame] if base_contact else [])]:
            if not model.existFrame(name):
                raise UnknownNameError("frame", name, available)
        surfaces = [c for c in contacts if isinstance(c, SurfaceContact)]
        if surfaces:
            model = _with_corners(model, surfaces)
        #: per surface contact, the four point contacts of its corners
        self._corners: dict[str, tuple[Contact, ...]] = {
            c.frame: c.corner_contacts() for c in surfaces
        }
        self._corner_names = frozenset(p.frame for pts in self._corners.values() for p in pts)
        self.model = model
        self.data = model.createData()
        self.nq, self.nv = model.nq, model.nv
        self.mass = float(pin.computeTotalMass(model))
        self.gravity = checks.readonly(np.array(model.gravity.linear, dtype=float))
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
        names += [p.frame for c in surfaces for p in self._corners[c.frame]]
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
        self.layout = StateLayout(self.nq, self.nv, names)
        compiled.load()
        from wbc.kernels.state import gather

        self._gather = gather
        self._q_shape, self._v_shape = (self.nq,), (self.nv,)
        self._last_contacts: tuple = (None, None)  # (names as passed, their ContactSet)
        # a corner's drift is its sole's rigid motion (`_rigid_points`)
        rigid = _rigid_points(model, surfaces)
        self._gather_table = _gather_table(model, self.data, self._frame_ids, rigid)
        #: the ContactSet of `update(contacts=None)`: every declared contact
        self._declared = self.contact_set(tuple(self.contacts))

    def joint_indices(self, names: Sequence[str]) -> tuple[list[int], list[int]]:
        """The velocity and configuration indices of the named one-coordinate joints
        (revolute, prismatic), as `PostureTask(joints=..., q_indices=...)` takes them.
        A name the model does not have raises UnknownNameError listing close matches;
        a joint of several coordinates (a free flyer, a continuous joint's cos/sin)
        InvalidParameterError."""
        model = self.model
        joints = [n for n in model.names[1:]]
        v_idx, q_idx = [], []
        for name in checks.names("joint names", names):
            if name not in joints:
                raise UnknownNameError("joint", name, joints)
            j = model.joints[model.getJointId(name)]
            if j.nv != 1 or j.nq != 1:
                raise InvalidParameterError(
                    f"joint {name!r} has {j.nq} configuration and {j.nv} velocity coordinates;"
                    " only one-coordinate joints have a joint index"
                )
            v_idx.append(int(j.idx_v))
            q_idx.append(int(j.idx_q))
        return v_idx, q_idx

    def _contact_set(self, names: Sequence[str]) -> ContactSet:
        cs = self.contact_set(names)
        if type(names) is tuple:  # immutable: the same object means the same contacts
            self._last_contacts = (names, cs)
        return cs

    def contact_set(self, names: Sequence[str] | None) -> ContactSet:
        """The cached description of the active contacts `names` (validated once; None:
        every declared contact)."""
        if names is None:
            names = tuple(self.contacts)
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
        # finiteness is checked on the dynamics (`update`), one check for q and v
        return np.array(checks.array(name, x, (n,)))

    def update(
        self,
        q: np.ndarray,
        v: np.ndarray,
        contacts: Sequence[str] | None = None,
        t: float = 0.0,
        info: dict | None = None,
    ) -> State:
        """Compute the State at (q, v) with the named contacts active.

        Args:
            q: configuration (nq,); v: velocity (nv,) (finite, else InvalidParameterError).
            contacts: names of the active contacts (declared at construction); None (the
                default): every declared contact; () none (flight).
            t: time [s], carried for time-dependent tasks.
            info: free-form data passed to tasks (e.g. gait phase).
        """
        # fast paths for what a control loop passes: float64 arrays, the same contacts
        if type(q) is not np.ndarray or q.dtype is not _F64 or q.shape != self._q_shape:
            q = self._vector("q", q, self.nq)
        if type(v) is not np.ndarray or v.dtype is not _F64 or v.shape != self._v_shape:
            v = self._vector("v", v, self.nv)
        if contacts is None:
            cs = self._declared
        else:
            last = self._last_contacts
            cs = last[1] if contacts is last[0] else self._contact_set(contacts)
        # One sweep: M, nle, g, joint placements, Jacobians, velocities, CoM, and data.a
        # at qdd = 0; the kernel copies them and completes the frames and Jcom_dot v.
        pin.computeAllTerms(self.model, self.data, q, v)
        buf = np.empty(self.layout.size)
        hh = self._gather(buf, q, v, self._gather_table[0])
        # nle = C(q, v) v + g(q) is NaN or inf when an entry of q or v is (or overflows)
        if not math.isfinite(hh):
            checks.array("q", q, (self.nq,))
            checks.array("v", v, (self.nv,))
            raise InvalidParameterError(f"the dynamics at q = {q}, v = {v} are not finite")
        if type(t) is not float or not math.isfinite(t):
            t = checks.finite("t", t)
        return State(t, buf, self, cs, None if info is None else dict(info))


def _rigid_points(model: pin.Model, surfaces: Sequence[SurfaceContact]) -> dict[int, np.ndarray]:
    """Per corner frame id, its sole's origin in their parent joint's frame: the corner's
    drift (Jdot v) is then d_o + alpha x r_i, the sole's drift at its origin plus the
    angular acceleration's share, not the classical acceleration, which also has the
    centripetal term w x (w x r_i) (`wbc.kernels.state`). So the four corner constraints
    J_i qdd + d_i = 0 say exactly that the sole's 6-D acceleration (its origin's
    classical acceleration and its angular acceleration) is zero, as TSID's Contact6d
    holds its frame: consistent equalities of rank 6. The corners' true accelerations
    then differ from zero by w x (w x r_i), second order in the sole's rotation rate
    (small in contact); with the classical drifts the 12 rows are inconsistent by as
    much (2e-2 m/s^2 at |w| = 0.43 rad/s on Talos), which the QP cannot meet."""
    out = {}
    for c in surfaces:
        origin = np.array(model.frames[model.getFrameId(c.frame)].placement.translation)
        for name in c.corner_frames:
            out[model.getFrameId(name)] = origin
    return out


def _with_corners(model: pin.Model, surfaces: Sequence[SurfaceContact]) -> pin.Model:
    """A copy of `model` with each surface contact's corner frames added: OP_FRAME
    children of the contact frame (same parent joint, placement oMf * (I, p_i)), no
    inertia. A corner name the model already has is refused."""
    model = pin.Model(model)
    for c in surfaces:
        fid = model.getFrameId(c.frame)
        parent = model.frames[fid]
        for name, p in zip(c.corner_frames, c.points, strict=True):
            if model.existFrame(name):
                raise InvalidParameterError(
                    f"surface contact {c.frame!r}: the model already has a frame {name!r}"
                    " (the name of one of its corners)"
                )
            placement = parent.placement * pin.SE3(np.eye(3), p)
            model.addFrame(
                pin.Frame(name, parent.parentJoint, fid, placement, pin.FrameType.OP_FRAME),
                False,
            )
    return model


def _gather_table(
    model: pin.Model, data: pin.Data, frame_ids: Sequence[int], rigid: Mapping | None = None
) -> tuple:
    """The int64 address table of `wbc.kernels.state.gather` and the arrays it points to.

    `rigid` maps a frame id to the point t_c (in its parent joint's frame) whose drift its
    own is derived from rigidly (a surface contact's corner: its sole's origin; the
    kernel's docstring); the other frames get their classical acceleration.

    pinocchio's per-joint records (oMi: SE3, v and a: Motion) are contiguous std::vectors;
    their stride and field order are checked here against pinocchio's own accessors at
    a random state, so the kernel reads them in place.
    """
    from wbc.kernels import memory

    rigid = {} if rigid is None else rigid
    nj, nv = model.njoints, model.nv
    pin.computeAllTerms(
        model, data, pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq)),
        np.linspace(-1.0, 1.0, nv),
    )  # fmt: skip
    records = []
    for vec, width, parts in (
        (data.oMi, 12, lambda x: (x.rotation.T.ravel(), x.translation)),
        (data.v, 6, lambda x: (x.linear, x.angular)),
        (data.a, 6, lambda x: (x.linear, x.angular)),
    ):
        first = vec[0].rotation if width == 12 else vec[0].linear
        start = first.__array_interface__["data"][0]
        block = np.ctypeslib.as_array(
            ctypes.cast(start, ctypes.POINTER(ctypes.c_double)), shape=(nj * width,)
        )
        expected = np.concatenate([np.concatenate(parts(vec[j])) for j in range(nj)])
        if not np.array_equal(block, expected):
            raise WbcError("pinocchio's Data layout is not the one wbc's kernels read")
        records.append(start)
    spec = np.array([model.nq, nv, nj, len(frame_ids)] + [
        model.frames[f].parentJoint for f in frame_ids
    ], dtype=np.int64)  # fmt: skip
    const = [float(pin.computeTotalMass(model))]
    for j in range(nj):
        const += [model.inertias[j].mass, *model.inertias[j].lever]
    for f in frame_ids:
        fr = model.frames[f]
        mask = np.zeros(nv)
        for j in model.supports[fr.parentJoint]:
            if j > 0:
                mask[model.idx_vs[j] : model.idx_vs[j] + model.nvs[j]] = 1.0
        t = fr.placement.translation
        tc = rigid.get(f, t)  # the rigid point of a corner frame, else the frame itself
        const += [*t, *fr.placement.rotation.ravel(), *tc, *mask]
    const = np.array(const)
    d = data
    arrays = (d.M, d.nle, d.g, d.com[0], d.vcom[0], d.Jcom, d.J)
    tab = np.array([memory.address(x) for x in arrays] + records
                   + [memory.address(spec), memory.address(const)], dtype=np.int64)  # fmt: skip
    return tab, arrays, spec, const
