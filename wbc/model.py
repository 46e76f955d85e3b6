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
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc import checks, compiled
from wbc.contacts import SurfaceContact
from wbc.exceptions import InvalidParameterError, UnknownNameError, WbcError
from wbc.state import FrameState, State, StateLayout, identity  # noqa: F401 (re-exported)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_F64 = np.dtype(np.float64)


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
