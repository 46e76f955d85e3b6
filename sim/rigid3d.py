"""3-D rigid-body plants on pinocchio alone, for examples and tests (no controller here).

* `FixedBasePlant`: an arm. ``step(q, v, tau) -> (q, v)``, forward dynamics by
  `pin.aba` (M qdd + h = tau - D v, D the optional joint damping, 0 by default),
  integrated on the configuration manifold with `pin.integrate`:

  - ``"euler"`` (default): semi-implicit Euler, v+ = v + dt qdd, q+ = q (+) dt v+;
    first order (energy error O(dt)), one `aba` per step.
  - ``"rk4"``: the classical Runge-Kutta 4, its four stages taken in the tangent space
    at q (q_i = q (+) c_i dt k_i): fourth order where the configuration space is a
    vector space or abelian (1-DoF joints, continuous ones included; a spherical joint
    would mix tangent spaces); four `aba` per step.

* `FloatingBasePlant`: a free-flyer robot standing on rigid surface contacts, each a
  frame with a rectangular sole and a friction coefficient (`wbc.contacts.SurfaceContact`,
  the controller's own contact type; the plant reads its frame, length, width, mu). Every
  contact is a 6-D constraint that welds the frame to where it was established
  (`establish`): pinocchio's constraint dynamics (`pin.RigidConstraintModel` of type
  CONTACT_6D in the frame's LOCAL axes, `pin.initConstraintDynamics`,
  `pin.constraintDynamics`) solve

      M a + h = S tau - D v + sum_i J_i^T f_i,   J_i a + Jdot_i v = -Kp e_i - Kd edot_i,

  with J_i the frame's LOCAL Jacobian, f_i = (force, torque) the wrench of the ground
  on the foot in the contact frame at its origin [N, N m], S = [0; I], and e_i, edot_i
  the frame's placement error log6 and its velocity relative to the established
  placement. (Kp, Kd) is Baumgarte's corrector (`baumgarte`); by default it is
  critically damped at omega = 0.1 / dt, Kp = omega^2, Kd = 2 omega (1e4 1/s^2,
  200 1/s at dt = 1 ms): a drift decays over ~10 steps, and the discrete error
  dynamics of the Euler step (z^2 - (2 - Kd dt - Kp dt^2) z + 1 - Kd dt = 0, roots 0.86
  and 0.93) are stable and not oscillating. It only corrects integration drift: the
  contact is rigid, the forces are those that keep it. Semi-implicit Euler leaves a
  position drift of dt^2 / 2 Jdot v per step, which the corrector holds at about
  (Kd / Kp) (dt / 2) |Jdot v| (tests/test_rigid3d.py: a Talos waving its arms slips
  2.5e-6 m in 0.5 s without it, 2.5e-7 m with it). The step is semi-implicit Euler, so
  the wrench reported for a step is exactly the one integrated (dt f is the step's
  contact impulse).

Each `FloatingBasePlant.step` reports, per contact (`ContactReport`): the wrench, the
centre of pressure in the sole frame (cop = (-tau_y, tau_x) / f_z, the point of the
sole plane z = 0 about which the wrench has no tangential moment), the friction ratio
|f_t| / (mu f_n) (the circular Coulomb cone, f_n = f_z, f_t = (f_x, f_y)), the CoP ratio
max(|cop_x| / (L / 2), |cop_y| / (W / 2)) (1 = on the edge of the sole, a rectangle of
length L along the frame's x and width W along its y, centred on the frame), the slip
(the frame's distance [m] and angle [rad] from where the contact was established, at
the step's start) and the dynamics residual |M a + h - S tau + D v - sum J^T f|_inf
[N, N m] (recomputed from pinocchio's crba, nonLinearEffects and frame Jacobians).

A step that would integrate what a rigid contact cannot do does not. Checked in this
order: non-finite accelerations or forces, or a residual above `residual_tol` (a
failed solve), are DIVERGED; a normal force <= 0 is CONTACT_LOST (the ground would
pull); a CoP ratio > 1 is TIPPING (the foot would turn about an edge); a friction
ratio > 1 is SLIPPING (it would slide; the moment about the normal, torsional
friction, is not checked). The `StepResult` then has that `Outcome` and the step's
start state, never NaN; `FloatingBasePlant.run` stops there. Non-finite q, v or tau
raise `NonFiniteError`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
import pinocchio as pin

from wbc import checks
from wbc.contacts import SurfaceContact
from wbc.exceptions import (
    InvalidParameterError,
    ShapeError,
    SimulationError,
    UnknownNameError,
    UnsupportedModelError,
)

__all__ = [
    "ContactReport",
    "DivergedError",
    "FixedBasePlant",
    "FloatingBasePlant",
    "Integrator",
    "NonFiniteError",
    "Outcome",
    "Run",
    "StepResult",
    "SurfaceContact",
]

#: Baumgarte's default corrector frequency times dt (omega = BAUMGARTE_OMEGA_DT / dt)
BAUMGARTE_OMEGA_DT = 0.1
#: a step whose dynamics residual exceeds this times the scale of the dynamics' terms
#: (max(1, |M a|, |h|, |S tau - D v|, |sum J^T f|), inf-norms) is DIVERGED: the solve failed
RESIDUAL_TOL = 1e-9
#: tolerance of the norm of a free flyer's quaternion in q
QUATERNION_TOL = 1e-6


class NonFiniteError(InvalidParameterError):
    """A plant was given a non-finite q, v or tau; the message names the entry."""


class DivergedError(SimulationError):
    """A fixed-base step produced a non-finite state from finite inputs."""


class Integrator(Enum):
    """How `FixedBasePlant` integrates (module docstring)."""

    EULER = "euler"  #: semi-implicit Euler, first order
    RK4 = "rk4"  #: classical Runge-Kutta 4 in the tangent space at q


class Outcome(Enum):
    """How a `FloatingBasePlant` step (and a run) ended."""

    OK = "ok"  #: integrated
    CONTACT_LOST = "contact_lost"  #: a normal force <= 0: the ground would pull
    TIPPING = "tipping"  #: a CoP ratio > 1: the CoP would leave the sole
    SLIPPING = "slipping"  #: a friction ratio > 1: the force leaves the friction cone
    DIVERGED = "diverged"  #: non-finite accelerations/forces, or a failed solve


def _is_free_flyer(model: pin.Model) -> bool:
    return model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"


def _finite(x: np.ndarray) -> bool:
    """All entries of x finite (max |x| propagates NaN and cannot overflow; ~2 us)."""
    return x.size == 0 or math.isfinite(np.abs(x).max())


def _vector(name: str, value: object, n: int) -> np.ndarray:
    """`value` as a float (n,) array; ShapeError for a wrong shape, NonFiniteError
    naming the first non-finite entry."""
    if type(value) is not np.ndarray or value.dtype != np.float64:
        if isinstance(value, str | bytes):
            raise ShapeError(f"{name} must be a numeric array of shape ({n},), got {value!r}")
        try:
            value = np.asarray(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ShapeError(
                f"{name} must be a numeric array of shape ({n},), got {checks._short(value)}"
            ) from None
    if value.shape != (n,):
        raise ShapeError(f"{name} must have shape ({n},), got {value.shape}")
    if not _finite(value):
        i = int(np.flatnonzero(~np.isfinite(value))[0])
        raise NonFiniteError(
            f"{name} must be finite, got {float(value[i])!r} at index {i} "
            f"({name} = {checks._short(value.tolist())})"
        )
    return value


def _damping(value: float | Sequence[float], n: int) -> np.ndarray:
    """Joint damping [N m s/rad] per actuated coordinate (a number or (n,)), each >= 0."""
    return checks.vector("damping", value, n, minimum=0.0)


def _integrator(value: str | Integrator) -> Integrator:
    if isinstance(value, Integrator):
        return value
    names = [i.value for i in Integrator]
    return Integrator(checks.choice("integrator", value, names))


def _advance(
    model: pin.Model,
    q: np.ndarray,
    v: np.ndarray,
    dt: float,
    accel: Callable[[np.ndarray, np.ndarray], np.ndarray],
    method: Integrator,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of `method` (module docstring) of qdd = accel(q, v) from (q, v)."""
    if method is Integrator.EULER:
        v1 = v + dt * accel(q, v)
        return pin.integrate(model, q, dt * v1), v1
    a1 = accel(q, v)
    v2 = v + 0.5 * dt * a1
    a2 = accel(pin.integrate(model, q, 0.5 * dt * v), v2)
    v3 = v + 0.5 * dt * a2
    a3 = accel(pin.integrate(model, q, 0.5 * dt * v2), v3)
    v4 = v + dt * a3
    a4 = accel(pin.integrate(model, q, dt * v3), v4)
    dq = (dt / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
    return pin.integrate(model, q, dq), v + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)


def _symmetric(M: np.ndarray) -> np.ndarray:
    """crba fills the upper triangle; the full symmetric matrix."""
    return np.triu(M) + np.triu(M, 1).T


class FixedBasePlant:
    """A fixed-base robot integrated with `pin.aba` (module docstring).

    Args:
        model: a pinocchio Model whose root joint is not a free flyer.
        dt: step [s] (> 0).
        integrator: ``"euler"`` (semi-implicit, default) or ``"rk4"``.
        damping: viscous joint damping D [N m s/rad] (a number or (nv,), >= 0; 0 by
            default: the URDF's `model.damping` is not applied unless passed here).
    """

    def __init__(
        self,
        model: pin.Model,
        dt: float = 1e-3,
        integrator: str | Integrator = "euler",
        damping: float | Sequence[float] = 0.0,
    ) -> None:
        if not isinstance(model, pin.Model):
            raise InvalidParameterError(
                f"model must be a pinocchio Model, got {type(model).__name__}"
            )
        if _is_free_flyer(model):
            raise UnsupportedModelError(
                "FixedBasePlant needs a fixed base, the model's root joint is a free "
                "flyer: use FloatingBasePlant"
            )
        self.model, self.data = model, model.createData()
        self.nq, self.nv = model.nq, model.nv
        self.dt = checks.positive("dt", dt, "[s]")
        self.integrator = _integrator(integrator)
        self.damping = _damping(damping, self.nv)
        self._damped = bool(np.any(self.damping))

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """qdd = M^-1 (tau - D v - h) [rad/s^2] by `pin.aba` (inputs not checked)."""
        if self._damped:
            tau = tau - self.damping * v
        return pin.aba(self.model, self.data, q, v, tau)

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) after one step of dt under the torques tau (nv,) [N m], held.

        NonFiniteError for a non-finite input, DivergedError for a non-finite result.
        """
        q = _vector("q", q, self.nq)
        v = _vector("v", v, self.nv)
        tau = _vector("tau", tau, self.nv)
        q1, v1 = _advance(
            self.model, q, v, self.dt, lambda x, y: self.acceleration(x, y, tau), self.integrator
        )
        if not (_finite(q1) and _finite(v1)):
            raise DivergedError(
                f"the step from q = {checks._short(q.tolist())}, v = {checks._short(v.tolist())}"
                f" under tau = {checks._short(tau.tolist())} is not finite"
            )
        return q1, v1

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Total energy 1/2 v^T M(q) v + U(q) [J] (M with the model's armature, as aba
        uses it; U = pinocchio's potential energy in the model's gravity)."""
        q = _vector("q", q, self.nq)
        v = _vector("v", v, self.nv)
        M = _symmetric(pin.crba(self.model, self.data, q))
        return float(0.5 * v @ M @ v + pin.computePotentialEnergy(self.model, self.data, q))


@dataclass(frozen=True)
class ContactReport:
    """One contact at one step (module docstring).

    Attributes:
        frame: the contact frame.
        force, torque: the ground's wrench on the foot in the contact frame at its
            origin (3,) [N], (3,) [N m].
        cop: centre of pressure in the sole frame (x, y) [m]; NaN when f_n <= 0.
        friction_ratio: |f_t| / (mu f_n) (inf when f_n <= 0).
        cop_ratio: max(|cop_x| / (L/2), |cop_y| / (W/2)) (inf when f_n <= 0).
        slip: distance [m] of the frame from its established position.
        slip_angle: angle [rad] of the frame's rotation from its established orientation.
    """

    frame: str
    force: np.ndarray
    torque: np.ndarray
    cop: np.ndarray
    friction_ratio: float
    cop_ratio: float
    slip: float
    slip_angle: float

    @property
    def normal_force(self) -> float:
        """f_n = f_z [N]."""
        return float(self.force[2])


@dataclass(frozen=True)
class StepResult:
    """What `FloatingBasePlant.step` returns.

    Attributes:
        q, v: the state after the step, or the step's start state when the outcome is
            not OK (the step was not integrated).
        a: the accelerations of the step [m/s^2, rad/s^2] (nv,).
        outcome: `Outcome.OK`, or why the step was not integrated.
        contacts: one `ContactReport` per contact, in the plant's order.
        residual: |M a + h - S tau + D v - sum J^T f|_inf [N, N m].
    """

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    outcome: Outcome
    contacts: tuple[ContactReport, ...]
    residual: float


@dataclass
class Run:
    """A `FloatingBasePlant.run`: the states it reached and the report of every step.

    Attributes:
        t: times of the states (n + 1,) [s]; q (n + 1, nq), v (n + 1, nv): the states.
        tau: the torques of the steps attempted (m, na), m = n, or n + 1 when the last
            step was refused (then outcome is not OK and the run ends at q[-1]).
        frames: the contact frames (the second axis of the per-contact arrays).
        force, torque (m, nc, 3), cop (m, nc, 2), friction_ratio, cop_ratio, slip,
        slip_angle (m, nc): the steps' `ContactReport` fields; residual (m,).
        outcome: OK if the duration was reached, else the refused step's outcome.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    frames: tuple[str, ...]
    force: np.ndarray
    torque: np.ndarray
    cop: np.ndarray
    friction_ratio: np.ndarray
    cop_ratio: np.ndarray
    slip: np.ndarray
    slip_angle: np.ndarray
    residual: np.ndarray
    outcome: Outcome


class FloatingBasePlant:
    """A free-flyer robot on rigid surface contacts (module docstring).

    Args:
        model: a pinocchio Model whose root joint is a free flyer; tau has its
            nv - 6 actuated coordinates (S = [0; I]).
        contacts: the `SurfaceContact`s (distinct frames; none: free flight by aba).
        dt: step [s] (> 0).
        baumgarte: Baumgarte's (Kp [1/s^2], Kd [1/s]), each >= 0; None: critically
            damped at omega = 0.1 / dt (module docstring).
        damping: viscous damping of the actuated joints [N m s/rad] (a number or
            (nv - 6,), >= 0).
        residual_tol: a dynamics residual above this, relative to the scale of the
            dynamics' terms (`RESIDUAL_TOL`), makes a step DIVERGED.

    Call `establish(q)` to weld the contacts where their frames are, then `step` or
    `run`.
    """

    def __init__(
        self,
        model: pin.Model,
        contacts: Sequence[SurfaceContact],
        dt: float = 1e-3,
        baumgarte: tuple[float, float] | None = None,
        damping: float | Sequence[float] = 0.0,
        residual_tol: float = RESIDUAL_TOL,
    ) -> None:
        if not isinstance(model, pin.Model):
            raise InvalidParameterError(
                f"model must be a pinocchio Model, got {type(model).__name__}"
            )
        if not _is_free_flyer(model):
            root = model.joints[1].shortname() if model.njoints > 1 else "none"
            raise UnsupportedModelError(
                f"FloatingBasePlant needs a free-flyer root joint, the model's is {root}: "
                f"use FixedBasePlant"
            )
        self.model, self.data = model, model.createData()
        self._check = model.createData()  # the residual's own sweep
        self.nq, self.nv, self.na = model.nq, model.nv, model.nv - 6
        self.dt = checks.positive("dt", dt, "[s]")
        self.damping = _damping(damping, self.na)
        self.residual_tol = checks.positive("residual_tol", residual_tol)
        if baumgarte is None:
            omega = BAUMGARTE_OMEGA_DT / self.dt
            baumgarte = (omega * omega, 2.0 * omega)
        gains = checks.array("baumgarte", baumgarte, (2,))
        if np.any(gains < 0.0):
            raise InvalidParameterError(
                f"baumgarte gains (Kp [1/s^2], Kd [1/s]) must be >= 0, got {gains.tolist()}"
            )
        self.baumgarte = (float(gains[0]), float(gains[1]))
        if isinstance(contacts, SurfaceContact) or not isinstance(contacts, Sequence):
            raise InvalidParameterError(
                f"contacts must be a sequence of SurfaceContact, got {checks._short(contacts)}"
            )
        contacts = tuple(contacts)
        frames = [f.name for f in model.frames]
        for c in contacts:
            if not isinstance(c, SurfaceContact):
                raise InvalidParameterError(
                    f"contacts must be SurfaceContact objects, got {checks._short(c)}"
                )
            if not model.existFrame(c.frame):
                raise UnknownNameError("frame", c.frame, frames)
        names = [c.frame for c in contacts]
        if len(set(names)) != len(names):
            raise InvalidParameterError(f"contact frames must be distinct, got {names}")
        self.contacts = contacts
        self.frames = tuple(names)
        self._frame_ids = tuple(model.getFrameId(n) for n in names)
        self._origin: tuple[pin.SE3, ...] | None = None
        self._models: list = []
        self._datas: list = []
        self._settings = pin.ProximalSettings(1e-12, 0.0, 1)  # one exact KKT solve

    # ---------------------------------------------------------------- contacts
    def establish(self, q: np.ndarray) -> None:
        """Weld every contact frame where it is at q (the reference of slip and of
        Baumgarte's placement error)."""
        q = self._configuration(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        self._origin = tuple(self.data.oMf[f].copy() for f in self._frame_ids)
        self._models, self._datas = [], []
        Kp, Kd = self.baumgarte
        for fid, origin in zip(self._frame_ids, self._origin, strict=True):
            frame = self.model.frames[fid]
            cm = pin.RigidConstraintModel(
                pin.ContactType.CONTACT_6D, self.model, frame.parentJoint, frame.placement,
                0, origin, pin.ReferenceFrame.LOCAL,
            )  # fmt: skip
            cm.m_baumgarte_parameters.Kp = Kp
            cm.m_baumgarte_parameters.Kd = Kd
            self._models.append(cm)
            self._datas.append(cm.createData())
        if self._models:
            pin.initConstraintDynamics(self.model, self.data, self._models, self._datas)

    @property
    def origins(self) -> tuple[pin.SE3, ...]:
        """The established placements of the contact frames in the world."""
        return self._require()

    def slip(self, q: np.ndarray) -> np.ndarray:
        """(distance [m], angle [rad]) of each contact frame from its established
        placement at q, (nc, 2)."""
        q = self._configuration(q)
        pin.framesForwardKinematics(self.model, self._check, q)
        return self._slip(self._check)

    def _slip(self, data: pin.Data) -> np.ndarray:
        out = np.zeros((len(self.contacts), 2))
        for i, (fid, origin) in enumerate(zip(self._frame_ids, self._require(), strict=True)):
            M = data.oMf[fid]
            out[i, 0] = np.linalg.norm(M.translation - origin.translation)
            out[i, 1] = np.linalg.norm(pin.log3(origin.rotation.T @ M.rotation))
        return out

    def _require(self) -> tuple[pin.SE3, ...]:
        if self._origin is None:
            raise SimulationError(
                "the contacts are not established: call establish(q) before step or slip"
            )
        return self._origin

    def _configuration(self, q: object) -> np.ndarray:
        q = _vector("q", q, self.nq)
        norm = float(np.linalg.norm(q[3:7]))
        if abs(norm - 1.0) > QUATERNION_TOL:
            raise InvalidParameterError(
                f"q[3:7], the base quaternion (x, y, z, w), must have unit norm (to "
                f"{QUATERNION_TOL:g}), got {q[3:7].tolist()} of norm {norm!r}"
            )
        return q

    # ---------------------------------------------------------------- dynamics
    def generalized_torque(self, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """S tau - D v (nv,) [N m]: the actuated joints' torques, damped."""
        out = np.zeros(self.nv)
        out[6:] = tau - self.damping * v[6:]
        return out

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> StepResult:
        """One semi-implicit Euler step under the torques tau (na,) [N m], held, unless
        a contact would be impossible (module docstring)."""
        self._require()
        q = self._configuration(q)
        v = _vector("v", v, self.nv)
        tau = _vector("tau", tau, self.na)
        u = self.generalized_torque(v, tau)
        with np.errstate(all="ignore"):
            if self._models:
                a = np.array(
                    pin.constraintDynamics(
                        self.model, self.data, q, v, u, self._models, self._datas, self._settings
                    )
                )
                lam = np.array(self.data.lambda_c).reshape(-1, 6)
            else:
                a = np.array(pin.aba(self.model, self.data, q, v, u))
                lam = np.zeros((0, 6))
        finite = _finite(a) and _finite(lam.ravel())
        if finite:
            residual, scale, slips = self._residual(q, v, u, a, lam)
        else:
            residual, scale, slips = math.inf, 1.0, np.full((len(self.contacts), 2), math.inf)
        reports = tuple(_report(c, w, s) for c, w, s in zip(self.contacts, lam, slips, strict=True))
        outcome = Outcome.OK
        if not residual <= self.residual_tol * scale:
            outcome = Outcome.DIVERGED
        else:
            for check, bad in (
                (lambda r: not r.normal_force > 0.0, Outcome.CONTACT_LOST),
                (lambda r: r.cop_ratio > 1.0, Outcome.TIPPING),
                (lambda r: r.friction_ratio > 1.0, Outcome.SLIPPING),
            ):
                if any(check(r) for r in reports):
                    outcome = bad
                    break
        if outcome is Outcome.OK:
            v1 = v + self.dt * a
            q1 = pin.integrate(self.model, q, self.dt * v1)
            if _finite(q1) and _finite(v1):
                return StepResult(q1, v1, a, outcome, reports, residual)
            outcome = Outcome.DIVERGED
        return StepResult(q.copy(), v.copy(), a, outcome, reports, residual)

    def _residual(
        self, q: np.ndarray, v: np.ndarray, u: np.ndarray, a: np.ndarray, lam: np.ndarray
    ) -> tuple[float, float, np.ndarray]:
        """|M a + h - u - sum J^T f|_inf from a separate sweep, the scale of its terms
        (`RESIDUAL_TOL`) and the slips at q."""
        m, d = self.model, self._check
        Ma = _symmetric(pin.crba(m, d, q)) @ a
        h = pin.nonLinearEffects(m, d, q, v)
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        Jf = np.zeros(self.nv)
        for fid, f in zip(self._frame_ids, lam, strict=True):
            Jf += pin.getFrameJacobian(m, d, fid, pin.ReferenceFrame.LOCAL).T @ f
        r = Ma + h - u - Jf
        scale = max(1.0, *(float(np.abs(x).max()) for x in (Ma, h, u, Jf)))
        return float(np.abs(r).max()), scale, self._slip(d)

    def run(
        self,
        q: np.ndarray,
        v: np.ndarray,
        torques: np.ndarray | Callable[[float, np.ndarray, np.ndarray], np.ndarray],
        duration: float,
        establish: bool = True,
    ) -> Run:
        """Step from (q, v) for `duration` [s] or until a step is refused.

        Args:
            torques: the torques (na,) [N m], constant, or a function tau(t, q, v)
                called at every step.
            establish: weld the contacts at q first (else keep the established ones).
        """
        duration = checks.positive("duration", duration, "[s]")
        if establish:
            self.establish(q)
        n = max(1, round(duration / self.dt))
        control = torques if callable(torques) else (lambda t, q, v, tau=torques: tau)
        qs, vs, taus, results = [np.array(q, float)], [np.array(v, float)], [], []
        outcome = Outcome.OK
        for k in range(n):
            tau = control(k * self.dt, qs[-1], vs[-1])
            res = self.step(qs[-1], vs[-1], tau)
            taus.append(np.array(tau, float))
            results.append(res)
            if res.outcome is not Outcome.OK:
                outcome = res.outcome
                break
            qs.append(res.q)
            vs.append(res.v)
        nc = len(self.contacts)

        def field(name: str, shape: tuple[int, ...]) -> np.ndarray:
            out = np.array([[getattr(c, name) for c in r.contacts] for r in results], float)
            return out.reshape((len(results), nc, *shape))

        return Run(
            t=self.dt * np.arange(len(qs)),
            q=np.array(qs),
            v=np.array(vs),
            tau=np.array(taus),
            frames=self.frames,
            force=field("force", (3,)),
            torque=field("torque", (3,)),
            cop=field("cop", (2,)),
            friction_ratio=field("friction_ratio", ()),
            cop_ratio=field("cop_ratio", ()),
            slip=field("slip", ()),
            slip_angle=field("slip_angle", ()),
            residual=np.array([r.residual for r in results]),
            outcome=outcome,
        )


def _report(contact: SurfaceContact, wrench: np.ndarray, slip: np.ndarray) -> ContactReport:
    """The `ContactReport` of one contact's wrench (6,) in its frame (module docstring)."""
    f, tq = wrench[:3].copy(), wrench[3:].copy()
    fn = float(f[2])
    if fn > 0.0:
        cop = np.array([-tq[1] / fn, tq[0] / fn])
        friction = math.hypot(f[0], f[1]) / (contact.mu * fn)
        cop_ratio = max(abs(cop[0]) / (0.5 * contact.length), abs(cop[1]) / (0.5 * contact.width))
    else:
        cop = np.full(2, np.nan)
        friction = cop_ratio = math.inf
    return ContactReport(
        contact.frame, f, tq, cop, float(friction), float(cop_ratio), float(slip[0]),
        float(slip[1]),
    )  # fmt: skip
