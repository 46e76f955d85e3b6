"""The biped's planar kinematics and dynamics (`Biped`), on the model of `wbc.sim.biped_model`.

`Biped` gives energies, CoM, hip and foot points with their 2x5 Jacobians and drifts
``Jdot qd``, the closed chain of double support (eq. (7)-(10): the front-leg IK and
Gamma) and the inelastic impact map (eq. (5)-(6)). Planar vectors are (x, z) in the
model frame, whose origin is the stance foot.

Two entry points to the same computations: the `Biped` methods validate their inputs
and return fresh arrays; ``Biped.fast`` (`BipedKernels`) skips both, for inner loops
(controllers; the simulator's own per-period path is `wbc.sim.plant_kernels`, whose
compiled front-leg IK and impact map `BipedKernels` also uses).

The model's names (`BipedParams`, `build_model`, the joint conventions, the URDF) are
re-exported here from `wbc.sim.biped_model`; the leg relabelling is
`wbc.sim.interface.relabel`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dposv

from wbc import checks, compiled
from wbc.exceptions import IKError, InvalidParameterError, UnknownNameError
from wbc.sim.biped_model import (
    AXIS,
    FRAMES,
    JOINTS,
    LINKS,
    NQ,
    PLANE,
    STANDING,
    URDF_PATH,
    BipedParams,
    build_model,
    from_segment_angles,
    load_urdf_model,
    segment_angles,
    to_urdf,
    trunk_angle,
    write_urdf,
)

__all__ = [
    "AXIS",
    "DS_METHODS",
    "FRAMES",
    "JOINTS",
    "LINKS",
    "LWA",
    "NQ",
    "PLANE",
    "STANDING",
    "URDF_PATH",
    "XZ",
    "Biped",
    "BipedKernels",
    "BipedParams",
    "PointForce",
    "build_model",
    "from_segment_angles",
    "load_urdf_model",
    "segment_angles",
    "to_urdf",
    "trunk_angle",
    "write_urdf",
]

_F64 = np.dtype(np.float64)


def _vector(name: str, x: object) -> np.ndarray:
    """`checks.array(name, x, (NQ,))`, with a fast path for what a control loop passes.

    A finite float64 array of shape (5,) is returned as is (as `checks.array` does);
    its sum of squares is non-finite exactly when an entry is (or |x| > 1e154, which
    then takes the general check).
    """
    if type(x) is np.ndarray and x.dtype is _F64 and x.shape == (NQ,) and math.isfinite(x @ x):
        return x
    return checks.array(name, x, (NQ,))


# ----------------------------------------------------------------- kinematics/dynamics

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: x and z of a 3-vector (or the x and z rows of a 6xN Jacobian): a view, no copy
XZ = slice(0, 3, 2)


@dataclass(frozen=True)
class PointForce:
    """A world-frame planar force applied at a point fixed to a frame.

    Attributes:
        frame: name of a model frame (e.g. ``"trunk_tip"``; the trunk CoM is
            ``"hip"`` with ``offset=(com_ratio * trunk_length, 0)``).
        force: (fx, fz) in the world axes [N].
        offset: the point in the frame's own (x, z) axes [m].
    """

    frame: str
    force: tuple[float, float]
    offset: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if not isinstance(self.frame, str):
            raise InvalidParameterError(f"frame must be a frame name, got {self.frame!r}")
        object.__setattr__(self, "force", tuple(checks.array("force", self.force, (2,))))
        object.__setattr__(self, "offset", tuple(checks.array("offset", self.offset, (2,))))


class BipedKernels:
    """The unchecked entry points of the biped's dynamics, for inner loops (``Biped.fast``).

    The same quantities as the `Biped` methods of the same names, for the simulator's
    RK4 stages and scripted controllers, without their costs. The contract, which
    nothing checks: q, v, tau are finite float64 arrays of shape (5,); frames are ids
    (`Biped.frame_ids`); results may be views into `data`, valid until the next call;
    `front_leg_ik` and `chain_velocity` (and so `closed_chain_dynamics`) write into
    their q or v argument. Not thread-safe: they share `data` with the `Biped`.

    Args:
        params: the robot's segment parameters (leg lengths of the closed-form IK).
        model, data: the `Biped`'s pinocchio model and Data.
    """

    def __init__(self, params: BipedParams, model: pin.Model, data: pin.Data):
        self.params, self.model, self.data = params, model, data
        self._zero = np.zeros(NQ)
        self._sw = model.getFrameId("swing_foot")
        self._jc = np.zeros((2, NQ))  # the foot Jacobian's x, z rows at the last chain_velocity
        self._fext = pin.StdVec_Force()
        self._fext.extend([pin.Force.Zero() for _ in range(model.njoints)])
        # Gamma of eq. (10) in q order: rows q1, q2, q5 are the identity on qa = (q1, q2, q5)
        self._gamma = np.zeros((NQ, 3))
        self._gamma[0, 0] = self._gamma[1, 1] = self._gamma[4, 2] = 1.0
        self._legs = (params.shank_length, params.thigh_length)
        compiled.load()
        from wbc.sim import plant_kernels

        self._leg_ik, self._impact = plant_kernels.leg_ik, plant_kernels.impact

    # ------------------------------------------------------------------ dynamics, eq. (2)
    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic energy qd^T M qd / 2 [J]."""
        return float(pin.computeKineticEnergy(self.model, self.data, q, v))

    def fext_at(self, q: np.ndarray, resolved: list):
        """Joint-local spatial forces of `resolved` loads (`Biped.resolve_loads`) at q,
        or None if there are none.

        pinocchio wants each force in its joint's local frame (LOCAL convention):
        linear part R^T f, angular part p x R^T f about the joint origin.
        """
        if not resolved:
            return None
        pin.forwardKinematics(self.model, self.data, q)
        fext = self._fext
        for jid in range(len(fext)):  # clear loads of an earlier call, on other joints too
            fext[jid] = pin.Force.Zero()
        for jid, point, force in resolved:
            f_local = self.data.oMi[jid].rotation.T @ force
            fext[jid] = fext[jid] + pin.Force(f_local, np.cross(point, f_local))
        return fext

    def aba(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, fext=None) -> np.ndarray:
        """Single-support qdd of eq. (2) by ABA under `fext` (`fext_at`, None: no loads)."""
        if fext is None:
            return pin.aba(self.model, self.data, q, v, tau)
        return pin.aba(self.model, self.data, q, v, tau, fext)

    # ------------------------------------------------------------------ frame points
    def point(self, fid: int, q: np.ndarray) -> np.ndarray:
        """Position (x, z) [m] of frame `fid`'s origin relative to the stance foot (a copy)."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, fid).translation[XZ].copy()

    def point_jacobian(self, fid: int, q: np.ndarray) -> np.ndarray:
        """(2, 5) Jacobian [m/rad] of frame `fid`'s origin, world (x, z) axes."""
        return pin.computeFrameJacobian(self.model, self.data, q, fid, LWA)[XZ]

    def drift(self, fid: int, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Jdot qd of frame `fid`'s origin [m/s^2]."""
        pin.forwardKinematics(self.model, self.data, q, v, self._zero)
        return pin.getFrameClassicalAcceleration(self.model, self.data, fid, LWA).linear[XZ]

    # ------------------------------------------------------------------ impact, eq. (3)-(6)
    def impact(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(qd^+, impulse on the swing foot, Delta E) of the impact eq. (5)-(6)
        (`wbc.sim.plant_kernels.impact` on pinocchio's M^-1 and foot Jacobian)."""
        minv = np.ascontiguousarray(pin.computeMinverse(self.model, self.data, q))
        jc = np.ascontiguousarray(self.point_jacobian(self._sw, q))
        v_plus, lam = np.empty(NQ), np.empty(2)
        delta_e = self._impact(minv, jc, np.ascontiguousarray(v, dtype=float), v_plus, lam)
        return v_plus, lam, delta_e

    # ------------------------------------------------------------------ double support
    def front_leg_reach(self, q: np.ndarray, fx: float, fz: float):
        """(cos q4 by the law of cosines, hip-to-foot dx, dz, q1 + q2) for a foot at (fx, fz)."""
        p = self.params
        ls, lt = p.shank_length, p.thigh_length
        q1 = float(q[0])
        a12 = q1 + float(q[1])
        dx = fx - ls * math.cos(q1) - lt * math.cos(a12)
        dz = fz - ls * math.sin(q1) - lt * math.sin(a12)
        return (dx * dx + dz * dz - lt * lt - ls * ls) / (2.0 * lt * ls), dx, dz, a12

    def front_leg_ik(self, q: np.ndarray, fx: float, fz: float) -> float:
        """Set q[2], q[3] in place (`Biped.front_leg_ik`, the foot at (fx, fz) [m]);
        return the unclipped cos(q4) (> 1: out of reach, the leg is then stretched).

        The compiled `wbc.sim.plant_kernels.leg_ik` (the plant's own): from the
        `front_leg_reach` quantities, q4 = -acos(clip(c)), q3 = atan2(dz, dx) -
        atan2(ls sin q4, lt + ls cos q4) - (q1 + q2), on the branch nearest q3.
        """
        return self._leg_ik(q, fx, fz, *self._legs)

    def chain_velocity(self, q: np.ndarray, v: np.ndarray) -> tuple[float, ...]:
        """Set v[2:4] by eq. (9) in place; return the foot Jacobian's entries.

        Returns:
            (a1, a2, a, b, c1, c2, c, d, det): J_c = [[a1, a2, a, b, 0], [c1, c2, c, d, 0]],
            so J_34 = [[a, b], [c, d]] with determinant det (zero: front knee straight).
        """
        pin.computeJointJacobians(self.model, self.data, q)
        jc = pin.getFrameJacobian(self.model, self.data, self._sw, LWA)
        self._jc = jc[XZ]
        (a1, a2, a, b, _), _, (c1, c2, c, d, _) = jc[:3].tolist()
        det = a * d - b * c
        if det == 0.0:  # front knee exactly straight (clipped IK): no solution, let NaN flag it
            det = math.nan
        v1, v2 = v[:2].tolist()
        w1, w2 = a1 * v1 + a2 * v2, c1 * v1 + c2 * v2  # J_12 qd_12
        # scalar 2x2 algebra: on arrays this small numpy's per-call overhead dominates
        v[2] = (b * w2 - d * w1) / det
        v[3] = (c * w1 - a * w2) / det
        return a1, a2, a, b, c1, c2, c, d, det

    def fill_gamma(
        self, j34: tuple[float, ...], drift: np.ndarray
    ) -> tuple[np.ndarray, float, float]:
        """Gamma of eq. (10) from `chain_velocity`'s entries (a view, rows 3, 4 = -J_34^-1
        J_12) and the two entries of Gammadot qda = -J_34^-1 Jdot_c qd (`drift`: Jdot_c qd)."""
        a1, a2, a, b, c1, c2, c, d, det = j34
        g = self._gamma
        g[2, 0], g[2, 1] = (b * c1 - d * a1) / det, (b * c2 - d * a2) / det
        g[3, 0], g[3, 1] = (c * a1 - a * c1) / det, (c * a2 - a * c2) / det
        dx, dz = drift.tolist()
        return g, (b * dz - d * dx) / det, (c * dx - a * dz) / det

    def closed_chain_dynamics(self, q, v, tau, method, fext=None):
        """(qdd, lambda) of `Biped.closed_chain_dynamics` under `fext` (`fext_at`).

        v[2:4] is overwritten by eq. (9). "kkt": lambda is a view into data.
        """
        model, data = self.model, self.data
        j34 = self.chain_velocity(q, v)
        if method == "kkt":
            # [[M, J_c^T], [J_c, 0]] [qdd; -lambda] = [tau - h; -Jdot_c qd], solved by
            # pinocchio (Cholesky of M and of J_c M^-1 J_c^T) from data.M and data.nle
            pin.crba(model, data, q)
            h = pin.nonLinearEffects(model, data, q, v)
            if fext is not None:  # rnea(q, v, 0, fext) = h - sum J^T f: fold the loads into tau
                tau = tau + h - pin.rnea(model, data, q, v, self._zero, fext)
            qdd = pin.forwardDynamics(model, data, tau, self._jc, self.drift(self._sw, q, v))
            return qdd, data.lambda_c
        # "gamma", eq. (11): Gamma^T (M (Gamma qdda + Gammadot qda) + h - tau) = 0
        m = pin.crba(model, data, q)
        if fext is None:
            h = pin.nonLinearEffects(model, data, q, v)
        else:  # rnea(q, v, 0, fext) = h - sum J^T f
            h = pin.rnea(model, data, q, v, self._zero, fext)
        drift = self.drift(self._sw, q, v)
        gamma, g3, g4 = self.fill_gamma(j34, drift)
        gt = gamma.T
        rhs = gt @ (tau - h - m[:, 2] * g3 - m[:, 3] * g4)
        qdd = gamma @ _solve_spd(gt @ m @ gamma, rhs)
        qdd[2] += g3
        qdd[3] += g4
        # rows 3, 4 of M qdd + h = tau + J_c^T lambda give J_34^T lambda = e
        e3, e4 = (m[2:4] @ qdd + h[2:4] - tau[2:4]).tolist()
        _, _, a, b, _, _, c, d, det = j34
        return qdd, np.array(((d * e3 - c * e4) / det, (a * e4 - b * e3) / det))


class Biped:
    """The biped's pinocchio model with one reusable Data and its planar quantities.

    Its methods validate their inputs and return fresh arrays. The same quantities
    without checks or copies, for inner loops, are `fast` (`BipedKernels`, on the same
    model and Data). Not thread-safe: all methods share `data`.

    Args:
        params: segment parameters; Table II by default.
        model: a model of the same robot to use instead of `build_model(params)`,
            e.g. `load_urdf_model()`; it must have 5 joints and the frames `FRAMES`.

    Attributes:
        frame_ids: index of each frame of `FRAMES` (the ids `fast` takes).
        mass: total mass [kg]; g: gravity magnitude [m/s^2].
        fast: the unchecked entry points (`BipedKernels`).
    """

    def __init__(self, params: BipedParams | None = None, model: pin.Model | None = None):
        self.params = params or BipedParams()
        if not isinstance(self.params, BipedParams):
            raise InvalidParameterError(
                f"params must be a BipedParams, got {type(self.params).__name__}"
            )
        self.model = build_model(self.params) if model is None else model
        if self.model.nq != NQ or self.model.nv != NQ:
            raise InvalidParameterError(
                f"model must have nq = nv = {NQ}, got {self.model.nq}, {self.model.nv}"
            )
        self.data = self.model.createData()
        self.frame_ids = {name: self.frame_id(name) for name in FRAMES}
        self.mass = float(sum(inertia.mass for inertia in self.model.inertias))
        self.g = float(-self.model.gravity.linear[2])
        self.fast = BipedKernels(self.params, self.model, self.data)
        self._zero = np.zeros(NQ)
        self._sw = self.frame_ids["swing_foot"]

    # ------------------------------------------------------------------ helpers
    def frame_id(self, name: str) -> int:
        """Index of the frame `name`; raises UnknownNameError listing the frames."""
        fid = self.model.getFrameId(name) if isinstance(name, str) else self.model.nframes
        if fid >= self.model.nframes:
            names = sorted({f.name for f in self.model.frames})
            raise UnknownNameError("frame", str(name), names)
        return fid

    @staticmethod
    def _q(q: np.ndarray) -> np.ndarray:
        return _vector("q", q)

    @staticmethod
    def _v(v: np.ndarray) -> np.ndarray:
        return _vector("v", v)

    # ------------------------------------------------------------------ dynamics, eq. (2)
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) of eq. (2), (5, 5) [kg m^2]."""
        return pin.crba(self.model, self.data, self._q(q)).copy()

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h(q, qd) = C(q, qd) qd + g(q) of eq. (2), (5,) [N m]."""
        return pin.nonLinearEffects(self.model, self.data, self._q(q), self._v(v)).copy()

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """g(q) of eq. (2), (5,) [N m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, self._q(q)).copy()

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic energy qd^T M qd / 2 [J]."""
        return self.fast.kinetic_energy(self._q(q), self._v(v))

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational energy m g z_G [J], relative to the stance foot's ground z = 0."""
        return float(pin.computePotentialEnergy(self.model, self.data, self._q(q)))

    def forward_dynamics(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, loads: tuple[PointForce, ...] = ()
    ) -> np.ndarray:
        """Single-support accelerations of eq. (2) by ABA, with optional external forces.

        Args:
            q: joint angles [rad]; v: joint rates [rad/s]; tau: joint torques [N m].
            loads: external point forces (world axes), added as J^T f.

        Returns:
            qdd (5,) [rad/s^2].
        """
        q, v = self._q(q), self._v(v)
        tau = checks.array("tau", tau, (NQ,))
        return self.fast.aba(q, v, tau, self.fast.fext_at(q, self.resolve_loads(loads)))

    def resolve_loads(self, loads: tuple[PointForce, ...]) -> list:
        """Turn `PointForce`s into (joint id, point in joint frame (3,), force (3,)) triples."""
        out = []
        for load in loads:
            if not isinstance(load, PointForce):
                raise InvalidParameterError(f"loads must be PointForce objects, got {load!r}")
            frame = self.model.frames[self.frame_id(load.frame)]
            point = frame.placement.act(np.array([load.offset[0], 0.0, load.offset[1]]))
            out.append((frame.parentJoint, point, np.array([load.force[0], 0.0, load.force[1]])))
        return out

    # ------------------------------------------------------------------ CoM
    def com(self, q: np.ndarray) -> np.ndarray:
        """CoM position (x, z) [m] relative to the stance foot."""
        return pin.centerOfMass(self.model, self.data, self._q(q), False)[XZ].copy()

    def com_velocity(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """CoM velocity (x, z) [m/s]."""
        pin.centerOfMass(self.model, self.data, self._q(q), self._v(v), False)
        return self.data.vcom[0][XZ].copy()

    def com_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_G, the (2, 5) CoM Jacobian [m/rad]."""
        return pin.jacobianCenterOfMass(self.model, self.data, self._q(q), False)[XZ].copy()

    def com_drift(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Jdot_G qd, the CoM acceleration at qdd = 0, (2,) [m/s^2]."""
        pin.centerOfMass(self.model, self.data, self._q(q), self._v(v), self._zero, False)
        return self.data.acom[0][XZ].copy()

    # ------------------------------------------------------------------ frame points
    def point(self, frame: str, q: np.ndarray) -> np.ndarray:
        """Position (x, z) [m] of a frame's origin relative to the stance foot."""
        return self.fast.point(self.frame_id(frame), self._q(q))

    def point_velocity(self, frame: str, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Velocity (x, z) [m/s] of a frame's origin."""
        fid, q, v = self.frame_id(frame), self._q(q), self._v(v)
        pin.forwardKinematics(self.model, self.data, q, v)
        return pin.getFrameVelocity(self.model, self.data, fid, LWA).linear[XZ].copy()

    def point_jacobian(self, frame: str, q: np.ndarray) -> np.ndarray:
        """(2, 5) Jacobian [m/rad] of a frame's origin, world (x, z) axes."""
        return self.fast.point_jacobian(self.frame_id(frame), self._q(q)).copy()

    def point_drift(self, frame: str, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Jdot qd of a frame's origin: its classical acceleration at qdd = 0 [m/s^2]."""
        fid, q, v = self.frame_id(frame), self._q(q), self._v(v)
        return self.fast.drift(fid, q, v).copy()

    def hip(self, q: np.ndarray) -> np.ndarray:
        """Hip position (x, z) [m] relative to the stance foot."""
        return self.point("hip", q)

    def hip_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_H, the (2, 5) hip Jacobian [m/rad] (only q1, q2 enter)."""
        return self.point_jacobian("hip", q)

    def hip_drift(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Jdot_H qd of the hip [m/s^2]."""
        return self.point_drift("hip", q, v)

    def swing_foot(self, q: np.ndarray) -> np.ndarray:
        """Swing-foot position (x, z) [m] relative to the stance foot."""
        return self.point("swing_foot", q)

    def swing_foot_jacobian(self, q: np.ndarray) -> np.ndarray:
        """(2, 5) swing-foot Jacobian [m/rad]; J_c of eq. (3)-(7)."""
        return self.point_jacobian("swing_foot", q)

    def swing_foot_drift(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Jdot_c qd of the swing foot [m/s^2]."""
        return self.point_drift("swing_foot", q, v)

    # ------------------------------------------------------------------ impact, eq. (3)-(6)
    def impact(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Inelastic impact of the swing foot, eq. (5): both foot velocity components to 0.

        Args:
            q: configuration at touchdown [rad]; v: pre-impact rates qd^- [rad/s].

        Returns:
            (qd^+ [rad/s], impulse lambda on the foot, world (x, z) [N s],
            Delta E of eq. (6) [J], <= 0).
        """
        return self.fast.impact(self._q(q), self._v(v))

    # ------------------------------------------------------------------ double support
    def front_leg_ik(self, q: np.ndarray, foot: np.ndarray) -> np.ndarray:
        """Close the chain: q3, q4 that put the swing foot at `foot`, knee branch q4 < 0.

        The hip is fixed by (q1, q2); the swing leg is a 2-link arm from it (law of
        cosines). q3 is taken on the branch nearest the given q3.

        Args:
            q: joint angles; q1, q2, q5 are kept [rad].
            foot: target swing-foot position (x, z) relative to the stance foot [m].

        Returns:
            The completed joint angles.

        Raises:
            IKError: the foot is out of the leg's reach from the hip.
        """
        q = self._q(q).copy()
        foot = checks.array("foot", foot, (2,))
        c = self.fast.front_leg_ik(q, float(foot[0]), float(foot[1]))
        if not -1.0 <= c <= 1.0:
            p = self.params
            raise IKError(
                f"swing foot target {foot.tolist()} is out of reach from the hip: "
                f"cos(q4) would be {c:.6g} (must be in [-1, 1]); leg lengths "
                f"{p.thigh_length:g} + {p.shank_length:g} m"
            )
        return q

    def closed_chain(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gamma(q) of eq. (10) and the Gamma-dot term for the swing foot held fixed.

        The independent coordinates are qa = (q1, q2, q5) (stance leg and trunk); the
        swing leg follows by eq. (9), qd_{3,4} = -J_{34}^{-1} J_{12} qd_{1,2}, where
        J_{12}, J_{34} are the foot Jacobian's columns. Differentiating qd = Gamma qda
        gives qdd = Gamma qdda + Gammadot qda with J_c Gammadot qda = -Jdot_c qd.

        Args:
            q: joint angles [rad]; v: joint rates [rad/s] (only qd1, qd2, qd5 are used).

        Returns:
            (Gamma (5, 3), Gammadot qda (5,) [rad/s^2]).
        """
        fast = self.fast
        q, v = self._q(q), self._v(v).copy()
        j34 = fast.chain_velocity(q, v)
        gamma, g3, g4 = fast.fill_gamma(j34, fast.drift(self._sw, q, v))
        gd = np.zeros(NQ)
        gd[2:4] = g3, g4
        return gamma.copy(), gd

    def closed_chain_dynamics(
        self,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        method: str = "gamma",
        loads: tuple[PointForce, ...] = (),
    ) -> tuple[np.ndarray, np.ndarray]:
        """Double-support accelerations and front-foot force, the swing foot held fixed.

        Args:
            q: joint angles [rad]; v: joint rates satisfying J_c v = 0, eq. (7) [rad/s].
            tau: joint torques [N m].
            method: ``"gamma"``: reduced model eq. (11) in qa = (q1, q2, q5);
                ``"kkt"``: the constrained system [[M, J_c^T], [J_c, 0]].
            loads: external point forces (world axes).

        Returns:
            (qdd (5,) [rad/s^2], lambda (2,) [N]: the ground's force on the front foot,
            world (x, z), entering the dynamics as + J_c^T lambda).
        """
        q, v = self._q(q), self._v(v)
        tau = checks.array("tau", tau, (NQ,))
        if method not in DS_METHODS:
            raise UnknownNameError("double-support method", method, DS_METHODS)
        fast = self.fast
        jc = fast.point_jacobian(self._sw, q)
        if np.abs(jc @ v).max() > 1e-8 * max(1.0, np.abs(v).max()):
            raise InvalidParameterError(
                f"v must satisfy J_c v = 0 (eq. (7)); the swing foot moves at {(jc @ v).tolist()}"
            )
        qdd, lam = fast.closed_chain_dynamics(
            q, v.copy(), tau, method, fast.fext_at(q, self.resolve_loads(loads))
        )
        return qdd.copy(), lam.copy()


#: formulations of the double-support dynamics (`Biped.closed_chain_dynamics`)
DS_METHODS = ("gamma", "kkt")


def _solve_spd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # LAPACK directly: np.linalg.solve's per-call overhead dominates on a 3x3 system
    _, x, info = dposv(a, b)
    return x if info == 0 else np.full_like(b, np.nan)
