"""The walking controller: the SLIP template, its energy law, a task stack per phase and a solver.

This is the glue of the paper's Fig. 2: template, energy law, tasks and solver, one
object per block. Per control tick:

1. the template state: which virtual legs are active and their feet. A new virtual
   leg engages at the robot's physical touchdown (the new foot is the robot's
   actual contact point); the rear virtual leg lets go when its spring reaches l0,
   and then the controller requests the robot's take-off;
2. the energy law of eq. (14)-(16) on the SLIP energy of the robot's CoM state
   (`wbc.tasks.energy.EnergyController`);
3. the task stack of the phase: single support = SLIP CoM + swing-foot virtual
   constraint + trunk (+ singularity avoidance); double support = SLIP CoM + trunk +
   the torque distribution of eq. (27);
4. a solver by name (``fl``, ``nullspace``, ``wqp``, ``hqp``) over those same task
   objects.

Choices the paper leaves open (all parameters of `WalkingParams`):

* the swing spline starts with the foot's velocity relative to the CoM at take-off
  (``match_takeoff_velocity``): with a zero start slope the constraint would ask the
  foot to jump to the CoM's speed at once; the rear foot is at rest at take-off, so
  its offset's rate is (0, lift_speed) - xdot_G: a small upward speed, so that the
  foot leaves the ground instead of being pressed into it;
* the swing is the paper's design (sec. III-C): it ends at beta_td, the stance-leg
  angle of the SLIP fixed point at touchdown, at rest relative to the CoM
  (``landing="com"``, the default): from there the foot is held at the touchdown
  offset (l0 at the angle of attack) and carried by the CoM until it lands, as the
  SLIP's massless leg is, so the leg lands at pi - alpha with the CoM's velocity and
  the impact, eq. (5)-(6), takes a few joules per step, which the energy law
  restores. ``touchdown_lead`` > 0 ends the swing earlier, at beta_td +
  touchdown_lead. ``landing="ground"`` is an extension beyond the paper: the spline
  ends with a slope that makes the foot land with a small downward speed relative to
  the ground (``landing_speed``), which cuts the impact loss to about 1 J but lands
  the leg a little off the angle of attack;
* before the swing's start phase (a noisy state right after take-off) the spline
  carries on with its start rate and eases into a hold (``swing_lead_in``,
  `SwingFootTask`), so xi_dot does not jump;
* virtual springs only push: a leg whose spring is longer than l0 carries no force.

Per-solver settings (`WalkingParams.for_solver`, `SOLVER_DEFAULTS`). The field
defaults are those of ``fl``/``wqp``/``hqp``, which realize the SLIP's CoM
acceleration exactly. The ``nullspace`` law (eq. (22)-(26)) realizes only
m J_G M^-1 J_G^T (about diag(0.97, 0.90) at VLO, less in double support) of the
SLIP's CoM acceleration and none of the velocity-product terms; its CoM reaches the
template's touchdown angle a few millimetres higher than the SLIP's, and its
Jacobian-transpose swing law has no feedforward of the spline's acceleration.
``for_solver("nullspace")`` therefore (i) ends the swing 0.03 rad early
(``touchdown_lead``), so that the foot is at its touchdown offset before the
touchdown comes; (ii) raises the eq. (23) swing gains to 3e4 N/m, 5e3 N s/m (with
2000 N/m, 150 N s/m the foot lags the constraint by centimetres). The control law
itself stays eq. (26).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields, replace

import numpy as np

from wbc import checks, compiled
from wbc.constraints import FrictionCone, NormalForce, TorqueLimit
from wbc.exceptions import InvalidParameterError, SimulationError, UnknownNameError
from wbc.kernels import memory
from wbc.model import Contact, RobotModel
from wbc.sim.biped import Biped
from wbc.sim.biped_model import FRAMES, BipedParams, build_model
from wbc.sim.clik import initial_state as clik_initial_state
from wbc.sim.interface import ControlOutput, Mode, SimState, takeoff_state
from wbc.sim.row_store import RowStore
from wbc.sim.slip import simulate
from wbc.sim.slip_model import EnergyControl, SlipParams, spring_kernel, vlo_state
from wbc.sim.slip_poincare import FixedPoint, find_fixed_points
from wbc.solvers import available_backends, available_solvers, get_solver
from wbc.stack import Stack
from wbc.task import PD_GAINS
from wbc.tasks import kinds
from wbc.tasks.energy import EnergyController
from wbc.tasks.singularity import SingularityAvoidanceTask
from wbc.tasks.slip_com import SlipComTask
from wbc.tasks.swing_foot import SwingFootTask
from wbc.tasks.torque_distribution import TorqueDistributionTask
from wbc.tasks.trunk import TrunkOrientationTask
from wbc.tick import Tick

_DOUBLE, _SINGLE = ("swing_foot",), ()  # the active contacts of each phase
_NO_FOOT = (math.nan, math.nan)  # the front foot of a single-support log row
_ORIGIN = checks.readonly(np.zeros(2))  # the stance foot: the model frame's origin
#: the registered solvers (`wbc.solvers.available_solvers`), in table order
SOLVER_NAMES = tuple(available_solvers())
DISTRIBUTIONS = ("slip", "weighted")
LANDINGS = ("ground", "com")

#: WalkingParams fields that `WalkingParams.for_solver` sets per solver (module
#: docstring); a solver not listed uses the field defaults.
SOLVER_DEFAULTS: dict[str, dict[str, object]] = {
    "nullspace": {
        "swing_force_kp": 3e4,
        "swing_force_kd": 5e3,
        "touchdown_lead": 0.03,
    },
}


# ------------------------------------------------------------------ the template gait


@dataclass(frozen=True)
class SlipGait:
    """The SLIP limit cycle the robot is asked to reproduce.

    Attributes:
        params: the SLIP parameters (Table I).
        fixed_point: the VLO fixed point (z, theta) with its Floquet analysis.
        speed: CoM speed at VLO [m/s].
        beta_touchdown: angle from +x of the stance foot -> CoM line when the other
            leg touches down [rad].
        beta_takeoff: same angle for the new stance leg when the rear leg takes off.
        takeoff_offset: rear foot minus CoM at take-off (x, z) [m].
        touchdown_angle: angle from +x of the vector new foot -> CoM at touchdown
            (pi - alpha) [rad].
    """

    params: SlipParams
    fixed_point: FixedPoint
    speed: float
    beta_touchdown: float
    beta_takeoff: float
    takeoff_offset: np.ndarray
    touchdown_angle: float
    com_touchdown: np.ndarray
    vel_touchdown: np.ndarray
    com_takeoff: np.ndarray
    vel_takeoff: np.ndarray


def beta_rate(rel: np.ndarray, vel: np.ndarray) -> float:
    """d/dt of beta = atan2(z, x) for the stance foot -> CoM vector `rel` [rad/s]."""
    return float((rel[0] * vel[1] - rel[1] * vel[0]) / rel.dot(rel))


def slip_gait(params: SlipParams | None = None, fixed_point: FixedPoint | None = None) -> SlipGait:
    """The gait of the SLIP's period-1 fixed point (the stable one with the smallest |theta|).

    Raises:
        SimulationError: the SLIP has no period-1 walking gait at these parameters.
    """
    p = params or SlipParams()
    if fixed_point is None:
        fps = find_fixed_points(p, metrics=False)
        if not fps:
            raise SimulationError(f"the SLIP has no period-1 walking gait at {p}")
        fixed_point = min(fps, key=lambda f: (not f.stable, abs(f.theta)))
    s0 = vlo_state(p, fixed_point.z, fixed_point.theta)
    run = simulate(p, s0, steps=1, sample_dt=None)
    if not run.outcome.ok:
        raise SimulationError(f"the SLIP fixed point does not step: {run.message}")
    td = next(e.state for e in run.events if e.kind.name == "TOUCHDOWN")
    to = next(e.state for e in run.events if e.kind.name == "TAKEOFF")
    rel_td = td.x - td.feet[0]  # the event state is the one before the new leg lands
    rel_to = to.x - to.feet[-1]
    return SlipGait(
        params=p,
        fixed_point=fixed_point,
        speed=float(np.linalg.norm(s0.v)),
        beta_touchdown=math.atan2(rel_td[1], rel_td[0]),
        beta_takeoff=math.atan2(rel_to[1], rel_to[0]),
        takeoff_offset=np.asarray(to.feet[0] - to.x, dtype=float),
        touchdown_angle=math.pi - p.alpha,  # the new foot is at x_G + l0 cos(alpha)
        com_touchdown=np.asarray(rel_td, dtype=float),
        vel_touchdown=np.asarray(td.v, dtype=float),
        com_takeoff=np.asarray(rel_to, dtype=float),
        vel_takeoff=np.asarray(to.v, dtype=float),
    )


# ------------------------------------------------------------------------ parameters


@dataclass(frozen=True)
class WalkingParams:
    """Settings of the walking controller (defaults reproduce the paper's setup).

    Attributes:
        solver: ``fl``, ``nullspace``, ``wqp`` or ``hqp``.
        backend: QP backend of ``wqp``/``hqp`` (``daqp``, the solvers' default; ``proxqp``;
            or any qpsolvers name).
        k_E: energy gain of eq. (15) [1/s]; 0 disables the energy law.
        E_d: desired SLIP energy [J]; None = the template's energy (Table I).
        clearance: swing-foot raise at mid swing [m].
        via_phase: phase of the swing's via point in (0, 1).
        match_takeoff_velocity: start the swing spline with the foot's rate at take-off.
        landing_speed: downward foot speed relative to the ground at touchdown [m/s]
            (``landing="ground"``).
        touchdown_lead: the swing reaches its touchdown offset at beta_td +
            touchdown_lead [rad] (beta_td: the template's stance-leg angle at
            touchdown); from there the foot is held at that offset until it lands.
        landing: end slope of the swing spline: ``"com"`` (default, the paper's
            design) ends the swing at rest relative to the CoM (dPi/ds = 0), so the
            foot lands with the CoM's velocity, as the SLIP's leg; ``"ground"`` (an
            extension) makes the foot land at (0, -landing_speed) relative to the
            ground if the CoM moves as the template's at touchdown (module docstring).
        lift_speed: upward foot speed the swing starts with at take-off [m/s].
        swing_lead_in: phase width of the swing spline's lead-in before its start
            (`SwingFootTask`, lead_in): a phase that noise pushes below 0 keeps the
            start rate; 0 holds the start (xi_dot then jumps).
        swing_kp, swing_kd: eq. (21) gains of the swing task [1/s^2], [1/s].
        swing_force_kp, swing_force_kd: eq. (23) gains [N/m], [N s/m].
        trunk_kp, trunk_kd: eq. (21) trunk gains; trunk_force_kp, trunk_force_kd: eq. (23).
        trunk_angle: desired trunk orientation theta_Td [rad] (pi/2 upright).
        m0: manipulability threshold of eq. (25) [m^2].
        sa_force_kp, sa_force_kd: eq. (25) gains; sa_kp, sa_kd: acceleration form.
        singularity_avoidance: add eq. (25) to the stacks (not to ``fl``'s square one).
        ankle_weight: W_11 of eq. (27) (the other joints weigh 1).
        distribution: double-support torques of ``fl``/``nullspace``: ``"weighted"`` is
            eq. (27) alone; ``"slip"`` (default) then picks, within the same family of
            torques (same motion), the one whose front-foot force equals the front
            virtual spring's, so the front foot never pulls (the paper's eq. (27)
            ignores unilateral contact).
        mu: friction coefficient of the QP's cones; min_normal_force [N] of the QP's
            unilateral contacts (a little above 0, so solver round-off never pulls).
        torque_limit: symmetric joint torque bound [N m] of the QPs (None = none).
        w_com, w_swing, w_trunk, w_sa, w_torque: ``wqp`` task weights.
    """

    solver: str = "fl"
    backend: str = "daqp"
    k_E: float = 5.0
    E_d: float | None = None
    clearance: float = 0.05
    via_phase: float = 0.5
    match_takeoff_velocity: bool = True
    landing_speed: float = 0.05
    lift_speed: float = 0.1
    swing_lead_in: float = 0.25
    touchdown_lead: float = 0.0
    landing: str = "com"
    swing_kp: float = 400.0
    swing_kd: float = 40.0
    swing_force_kp: float = 2000.0
    swing_force_kd: float = 150.0
    trunk_kp: float = 400.0
    trunk_kd: float = 40.0
    trunk_force_kp: float = 1500.0
    trunk_force_kd: float = 150.0
    trunk_angle: float = math.pi / 2
    m0: float = 0.03
    sa_force_kp: float = 2e4
    sa_force_kd: float = 1e3
    sa_kp: float = 100.0
    sa_kd: float = 20.0
    singularity_avoidance: bool = True
    ankle_weight: float = 10.0
    distribution: str = "slip"
    mu: float = 1.0
    min_normal_force: float = 1.0
    torque_limit: float | None = None
    w_com: float = 100.0
    w_swing: float = 10.0
    w_trunk: float = 10.0
    w_sa: float = 1.0
    w_torque: float = 1e-6

    def __post_init__(self) -> None:
        checks.choice("solver", self.solver, SOLVER_NAMES)
        checks.choice("QP backend", self.backend, available_backends())
        checks.nonnegative("k_E", self.k_E, "[1/s]")
        if self.E_d is not None:
            checks.positive("E_d", self.E_d, "[J]")
        for name in (
            "clearance",
            "landing_speed",
            "lift_speed",
            "swing_lead_in",
            "min_normal_force",
            "mu",
        ):
            checks.nonnegative(name, getattr(self, name))
        checks.in_range("via_phase", self.via_phase, 0.0, 1.0)
        checks.nonnegative("touchdown_lead", self.touchdown_lead, "[rad]")
        checks.choice("landing", self.landing, LANDINGS)
        checks.flag("match_takeoff_velocity", self.match_takeoff_velocity)
        checks.flag("singularity_avoidance", self.singularity_avoidance)
        checks.positive("m0", self.m0, "[m^2]")
        checks.positive("ankle_weight", self.ankle_weight)
        checks.choice("distribution", self.distribution, DISTRIBUTIONS)
        if self.torque_limit is not None:
            checks.positive("torque_limit", self.torque_limit, "[N m]")
        for f in fields(self):
            if f.name.endswith(("_kp", "_kd")):
                checks.nonnegative(f.name, getattr(self, f.name))
            elif f.name.startswith("w_"):
                checks.positive(f.name, getattr(self, f.name))
        checks.finite("trunk_angle", self.trunk_angle)

    def with_(self, **changes) -> WalkingParams:
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)

    @classmethod
    def for_solver(cls, solver: str, **changes) -> WalkingParams:
        """The settings for `solver`: the field defaults, then its `SOLVER_DEFAULTS`,
        then `changes`.

        ``for_solver("fl")`` (and ``wqp``, ``hqp``) equals ``WalkingParams(solver=...)``;
        ``for_solver("nullspace")`` adds the swing settings the Jacobian-transpose
        law needs to walk (module docstring).

        Raises:
            UnknownNameError: an unknown solver.
        """
        if solver not in SOLVER_NAMES:
            raise UnknownNameError("solver", solver, SOLVER_NAMES)
        return cls(**{**SOLVER_DEFAULTS.get(solver, {}), **changes, "solver": solver})

    def with_solver(self, solver: str, **changes) -> WalkingParams:
        """The same settings for another solver: every field that differs from this
        solver's defaults is kept, the others take `solver`'s defaults (`for_solver`)."""
        own = WalkingParams.for_solver(self.solver)
        kept = {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name != "solver" and getattr(self, f.name) != getattr(own, f.name)
        }
        return WalkingParams.for_solver(solver, **{**kept, **changes})


# ------------------------------------------------------------------------ controller


class ControllerLog:
    """Per-tick record of the controller (the plant logs its own).

    Each tick appends one row of what the controller saw (time, phase, stance leg, the
    CoM state and the front virtual foot) and its solve time; which springs were active,
    the SLIP energy and the spring forces are derived from those rows on access, after
    the run, not in the control loop.

    Fields (arrays, one entry per tick): t [s]; phase (1 single, 2 double);
    slip_energy [J] of the robot's CoM state with its active springs (`slip_energy`);
    leg_force (n, 2) vertical virtual spring force per physical leg [N] (eq. (1));
    solve_time [s].

    Args:
        slip: the template, for the springs and the energy.
        max_len: keep only the last `max_len` ticks (None: all).
    """

    FIELDS = ("t", "phase", "slip_energy", "leg_force", "solve_time")
    #: columns of a row: t, phase, stance leg, x, z, vx, vz, the front foot (x, z) (NaN
    #: in single support), the solve time; the stance foot is the model frame's origin
    _T, _PHASE, _LEG, _X, _V, _FRONT, _SOLVE = 0, 1, 2, slice(3, 5), slice(5, 7), slice(7, 9), 9
    _WIDTH = 10

    def __init__(self, slip: SlipParams, max_len: int | None = None) -> None:
        self.slip = slip
        self._rows = RowStore(self._WIDTH, max_rows=max_len)  # preallocated float64 rows

    def append(self, row: tuple[float, ...]) -> None:
        """One tick's row (column layout above)."""
        self._rows.row()[:] = row

    def __len__(self) -> int:
        return len(self._rows)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every field as an array (derived quantities computed here, vectorized).

        A virtual leg is active while it is shorter than l0 (the springs push only: the
        rule of the SLIP task, `SlipComTask.push_only`)."""
        rows = self._rows.table()
        p = self.slip
        (x, z), (vx, vz) = rows[:, self._X].T, rows[:, self._V].T
        energy = 0.5 * p.m * (vx * vx + vz * vz) + p.m * p.g * z
        force = np.zeros((len(rows), 2))
        stance = rows[:, self._LEG].astype(int)
        feet = (np.zeros((len(rows), 2)), rows[:, self._FRONT])  # stance, front
        for foot, leg in zip(feet, (stance, 1 - stance), strict=True):
            dx, dz = x - foot[:, 0], z - foot[:, 1]
            with np.errstate(invalid="ignore"):  # NaN: no front foot
                on = np.hypot(dx, dz) < p.l0
            _, f_z, elastic = spring_kernel(p.k, p.l0, dx[on], dz[on])
            force[np.flatnonzero(on), leg[on]] = f_z
            energy[on] += elastic
        return {
            "t": rows[:, self._T].copy(),
            "phase": rows[:, self._PHASE].astype(int),
            "slip_energy": energy,
            "leg_force": force,
            "solve_time": rows[:, self._SOLVE].copy(),
        }

    def __getattr__(self, name: str) -> np.ndarray:
        if name in ControllerLog.FIELDS:
            return self.arrays()[name]
        raise AttributeError(name)


class WalkingController:
    """Makes the biped behave like the (energy-controlled) bipedal SLIP.

    Call it as the simulator's controller: ``controller(t, sim_state) ->
    ControlOutput``. The controller's own robot model can differ from the plant's
    (``biped``), for model-mismatch studies.

    Args:
        params: controller settings.
        gait: the SLIP gait to reproduce; computed from Table I when None.
        biped: the controller's model of the robot (Table II by default).
        log_length: keep only the last ticks in `log` (None keeps all), for live use.
    """

    def __init__(
        self,
        params: WalkingParams | None = None,
        gait: SlipGait | None = None,
        biped: BipedParams | None = None,
        log_length: int | None = None,
    ) -> None:
        self.params = p = params or WalkingParams()
        self.gait = gait or slip_gait()
        self.slip = self.gait.params
        self.biped = biped or BipedParams()
        if abs(self.biped.total_mass - self.slip.m) > 1e-9 * self.slip.m:
            raise InvalidParameterError(
                f"the SLIP mass m = {self.slip.m:g} kg must equal the robot's mass"
                f" {self.biped.total_mass:g} kg"
            )
        self.robot = RobotModel(
            build_model(self.biped),
            frames=FRAMES,
            contacts=[Contact("swing_foot", axes=(0, 2), mu=p.mu)],
            base_contact=Contact("stance_foot", axes=(0, 2), mu=p.mu),
        )
        self.energy = EnergyController(p.k_E, self.slip.E if p.E_d is None else p.E_d)
        self.com = SlipComTask(slip=self.slip, energy=self.energy, push_only=True)
        self.swing = SwingFootTask(
            alpha=self.slip.alpha, l0=self.slip.l0, beta_td=self.gait.beta_touchdown
        )
        self.trunk = TrunkOrientationTask()
        self.sa_stance = SingularityAvoidanceTask("sa_stance")
        self.sa_swing = SingularityAvoidanceTask(
            "sa_swing", foot="swing_foot", knee="swing_knee_frame"
        )
        self.distribution = TorqueDistributionTask()
        self.log = ControllerLog(self.slip, max_len=log_length)
        self._double_support = compiled.kernel("wbc.tasks.walking_kernels:double_support")
        cs, lay = self.robot.contact_set(_DOUBLE), self.robot.layout
        self._ds_tab = np.array([lay.nv, cs.k, len(cs.contacts), memory.address(cs.kernel_table),
                                 lay.com.start, lay.J_com.start, lay.com_drift.start],
                                dtype=np.int64)  # fmt: skip
        self._ds_par = np.zeros(kinds.WALK_SIZE)
        self._com_at = lay.com.start  # `_record`
        self._ds_par[kinds.WALK_M : kinds.WALK_L0 + 1] = (self.slip.m, self.slip.g, self.slip.k,
                                                          self.slip.l0)  # fmt: skip
        self._mode: Mode | None = None  # the phase of the last tick's stack
        self._leg = 0  # physical stance leg of the last tick's stack (`SimState.stance_leg`)
        self._feet: tuple = (None, None, None, None)  # `virtual_feet`: front, stance, mode, feet
        self.solver = None
        self.set_params(p)
        self._plan_initial_swing()

    def set_params(self, params: WalkingParams | None = None, **changes) -> WalkingParams:
        """Apply new settings between ticks (gains, k_E, E_d, solver, weights...).

        The task objects, and so the current swing plan, are kept; a new solver or
        new stack weights rebuild the stacks. Returns the settings now in force.
        """
        old = None if self.solver is None else self.params
        p = (params or self.params).with_(**changes) if changes else (params or self.params)
        self.params = p
        self.energy.settings = EnergyControl(
            k_E=p.k_E, E_d=self.slip.E if p.E_d is None else p.E_d, v_min=self.energy.settings.v_min
        )
        roles = {
            self.swing: "swing",
            self.trunk: "trunk",
            self.sa_stance: "sa",
            self.sa_swing: "sa",
        }
        for task, role in roles.items():  # params.<role>_kp etc.
            for gain in PD_GAINS:
                setattr(task, gain, getattr(p, f"{role}_{gain}"))
        self.swing.clearance, self.swing.via_phase = p.clearance, p.via_phase
        self.swing.lead_in = p.swing_lead_in
        self.trunk.set_reference(p.trunk_angle)
        for t in (self.sa_stance, self.sa_swing):
            t.m0 = p.m0
        weights = np.ones(self.robot.nv)
        weights[0] = p.ankle_weight
        self.distribution.weights = weights
        if old is None or (old.solver, old.backend) != (p.solver, p.backend):
            options = {"backend": p.backend} if p.solver in ("wqp", "hqp") else {}
            self.solver = get_solver(p.solver, **options)
        self.stacks = {m: self._stack(m) for m in (Mode.SINGLE, Mode.DOUBLE)}
        self._ticks = {m: Tick(self.solver, st) for m, st in self.stacks.items()}
        slip = p.distribution == "slip" and p.solver in ("fl", "nullspace")
        self._ds_par[kinds.WALK_SLIP] = float(slip)
        return p

    # -------------------------------------------------------------- stacks per phase
    def _stack(self, mode: Mode) -> Stack:
        p, name = self.params, self.params.solver
        single = mode is Mode.SINGLE
        stack = Stack()
        sa_tasks = [self.sa_stance, self.sa_swing] if single else [self.sa_stance]
        use_sa = p.singularity_avoidance and name != "fl"
        if name == "fl":  # square stack, eq. (20)-(21)
            stack.add(self.com, level=0)
            if single:
                stack.add(self.swing, level=0)
            stack.add(self.trunk, level=0)
        elif name == "nullspace":  # eq. (26): CoM, SA unprojected, PD tasks in N_G^T
            stack.add(self.com, level=0)
            if use_sa:
                for t in sa_tasks:
                    stack.add(t, level=1, projected=False)
            if single:
                stack.add(self.swing, level=2)
            stack.add(self.trunk, level=2)
        elif name == "wqp":
            stack.add(self.com, level=0, weight=p.w_com)
            if single:
                stack.add(self.swing, level=0, weight=p.w_swing)
            stack.add(self.trunk, level=0, weight=p.w_trunk)
            if use_sa:
                for t in sa_tasks:
                    stack.add(t, level=0, weight=p.w_sa)
        else:  # hqp: CoM, then swing + trunk (+ SA), then the torque regularization
            stack.add(self.com, level=0)
            if single:
                stack.add(self.swing, level=1)
            stack.add(self.trunk, level=1)
            if use_sa:
                for t in sa_tasks:
                    stack.add(t, level=1, weight=p.w_sa)
        if not single or name in ("wqp", "hqp"):
            level = 0 if name == "wqp" else (2 if name == "hqp" else 0)
            stack.add(self.distribution, level=level, weight=p.w_torque if name == "wqp" else 1.0)
        if name in ("wqp", "hqp"):
            self._add_constraints(stack)
        return stack

    def _add_constraints(self, stack: Stack) -> None:
        p = self.params
        stack.constrain(NormalForce(min_force=p.min_normal_force))
        stack.constrain(FrictionCone(mu=p.mu))
        if p.torque_limit is not None:
            stack.constrain(TorqueLimit(upper=p.torque_limit))

    # ------------------------------------------------------------------ the swing plan
    def _plan_swing(self, offset: np.ndarray, rel: np.ndarray, vel: np.ndarray) -> None:
        """Plan Pi from the take-off offset, with the end slopes of the module docstring.

        Args:
            offset: swing foot minus CoM at take-off [m].
            rel, vel: CoM minus stance foot [m] and CoM velocity [m/s] at take-off.
        """
        p, g = self.params, self.gait
        beta0 = math.atan2(rel[1], rel[0])
        beta_end = g.beta_touchdown + p.touchdown_lead
        span = beta0 - beta_end
        ds_dt = -beta_rate(rel, vel) / span
        start = np.zeros(2)
        if p.match_takeoff_velocity and ds_dt > 1e-6:
            start = (np.array([0.0, p.lift_speed]) - vel) / ds_dt
        end = np.zeros(2)  # landing "com": at rest relative to the CoM
        if p.landing == "ground":
            # at the template's touchdown: foot velocity (0, -landing_speed) in the world
            ds_dt_td = -beta_rate(g.com_touchdown, g.vel_touchdown) / span
            if ds_dt_td > 1e-6:
                end = (np.array([0.0, -p.landing_speed]) - g.vel_touchdown) / ds_dt_td
        self.swing.start_slope, self.swing.end_slope = start, end
        self.swing.plan(offset, beta0, beta_td=beta_end)

    def _plan_initial_swing(self) -> None:
        """Plan the first swing as if the robot had taken off on the SLIP cycle."""
        g = self.gait
        self._plan_swing(g.takeoff_offset, g.com_takeoff, g.vel_takeoff)

    def _start_swing(self, state) -> None:
        x, v = state.com[[0, 2]], state.com_vel[[0, 2]]
        foot = state.frame("swing_foot").pos[[0, 2]]
        self._plan_swing(foot - x, x, v)

    # ---------------------------------------------------------------------- per tick
    def virtual_feet(self, s: SimState) -> list[np.ndarray]:
        """Feet of the virtual legs in the model frame (stance foot first): the SLIP
        task's feet (`SlipComTask.set_feet`, set when they change; its springs push
        only, so a leg as long as l0 is inactive)."""
        last = self._feet
        if s.front_foot is last[0] and s.stance_foot is last[1] and s.mode is last[2]:
            return last[3]
        feet = [_ORIGIN]
        if s.mode is Mode.DOUBLE and s.front_foot is not None:
            feet.append(np.asarray(s.front_foot) - np.asarray(s.stance_foot))
            self._ds_par[kinds.WALK_FRONT_X : kinds.WALK_FRONT_Z + 1] = feet[1]
        self.com.set_feet(feet)
        self._feet = (s.front_foot, s.stance_foot, s.mode, feet)
        return feet

    def __call__(self, t: float, s: SimState) -> ControlOutput:
        """Torques for the next control period (and the take-off request).

        When the rear virtual spring reaches l0 in double support, the controller
        requests the take-off and returns the torques of the single-support stack in
        the relabelled coordinates the plant switches to (`takeoff_state`): torques
        of the double-support stack would act on a robot that no longer stands on
        its rear foot. Per-leg logs follow the measured `SimState.stance_leg`.
        """
        t0 = time.perf_counter()
        takeoff = False
        if s.mode is Mode.DOUBLE:
            feet = self.virtual_feet(s)
            state = self.robot.update(s.q, s.v, _DOUBLE, t)
            takeoff = self._length(state, _ORIGIN) >= self.slip.l0
            if not takeoff:
                self._leg = s.stance_leg
                tau, rear = self._solve_double(state)
                # the rear foot lets go when the ground would have to pull it
                takeoff = rear < self.params.min_normal_force
        if takeoff:  # relabelled: the front foot becomes the stance foot, the origin
            s = takeoff_state(s)
        if s.mode is Mode.SINGLE:
            self._leg, feet = s.stance_leg, self.virtual_feet(s)
            state = self.robot.update(s.q, s.v, _SINGLE, t)
            tau = self._solve(state, Mode.SINGLE)
        self._record(t, state, feet, time.perf_counter() - t0)
        return ControlOutput(tau, takeoff)  # positional: half the cost

    def _tick(self, mode: Mode, state) -> Tick:
        """The phase's `Tick` (a new swing planned at a take-off)."""
        if self._mode is Mode.DOUBLE and mode is Mode.SINGLE:  # a take-off: new swing
            self._start_swing(state)
        self._mode = mode
        tick = self._ticks[mode]
        if tick.solver is not self.solver:  # the solver was replaced (e.g. wrapped)
            tick = self._ticks[mode] = Tick(self.solver, self.stacks[mode])
        return tick

    def _solve(self, state, mode: Mode) -> np.ndarray:
        """The torques of the phase's stack at `state`."""
        return self._tick(mode, state)(state)

    def _solve_double(self, state) -> tuple[np.ndarray, float]:
        """(tau, the rear foot's normal force [N]) in double support.

        The rear (base) foot's force follows from the motion and the front foot's force
        (`State.force_map`): the QP solvers' x holds both (it satisfies the dynamics);
        for `fl` and `nullspace` they are those of their torques (x of `Solution`, `Tick`), and the
        "slip" distribution shifts tau within the family of eq. (27) so that the front
        foot's ground force equals the front virtual spring's (the SLIP's own GRF:
        never pulling, zero at touchdown). Both in `wbc.tasks.walking_kernels`.
        """
        x = self._tick(Mode.DOUBLE, state).solve_x(state)  # its torques come from x
        tau = np.empty(state.nv)
        rear = self._double_support(state.buf, x, self._ds_tab, self._ds_par, tau)
        return tau, rear

    @staticmethod
    def _length(state, foot: np.ndarray) -> float:
        """Virtual leg length from `foot` (model frame) to the CoM of `state` [m]."""
        com = state.com
        return math.hypot(com[0] - foot[0], com[2] - foot[1])

    def _record(self, t, state, feet, solve_time) -> None:
        """One row of `ControllerLog`: the phase, the stance leg, the CoM state and the
        front virtual foot (NaN in single support), in the model frame."""
        o = self._com_at  # com (3) then com_vel (3) in the State's buffer
        x, _, z, vx, _, vz = state.buf[o : o + 6].tolist()
        fx, fz = feet[1].tolist() if len(feet) > 1 else _NO_FOOT
        self.log.append((t, float(self._mode), float(self._leg), x, z, vx, vz, fx, fz,
                         solve_time))  # fmt: skip


def initial_state(controller: WalkingController) -> SimState:
    """The robot at the SLIP's VLO fixed point, placed by CLIK (paper Sec. V).

    The CoM is above the stance foot at the fixed point's height with the template's
    VLO velocity, the trunk at its desired angle, and the swing foot on its planned
    path, Pi(pi/2), moving along it (xi = 0 and xi_dot = 0).
    """
    g, swing = controller.gait, controller.swing
    com = np.array([0.0, g.fixed_point.z])
    vel = g.speed * np.array([math.cos(g.fixed_point.theta), math.sin(g.fixed_point.theta)])
    offset, dpi, _ = swing.shape(math.pi / 2)
    q, v = clik_initial_state(
        com,
        vel,
        offset,
        trunk=controller.params.trunk_angle,
        swing_velocity=dpi * beta_rate(com, vel),
        biped=Biped(controller.biped),
    )
    return SimState(q=q, v=v)
