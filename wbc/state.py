"""The per-tick `State` that `wbc.model.RobotModel.update` computes, and its buffer's layout.

Every number of a tick (q, v, M, h, g, the CoM and its Jacobian, the tracked frames'
placements, Jacobians and Jdot v) lives in one float64 buffer, the compiled kernels'
input (`wbc.kernels.state.gather` fills it, `StateLayout` says where each quantity
lies); a `State` wraps it with views built on first access and caches what is derived
from it (M^-1, the force maps). `FrameState` is one tracked frame's block of it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.linalg import lapack

from wbc import checks
from wbc.exceptions import UnknownNameError, WbcError

if TYPE_CHECKING:
    from wbc.model import Contact, ContactSet, RobotModel

__all__ = ["FrameState", "State", "StateLayout", "identity"]


@functools.cache
def identity(n: int) -> np.ndarray:
    """The read-only n x n identity (cached: np.eye costs ~1 us per call)."""
    return checks.readonly(np.eye(n))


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
