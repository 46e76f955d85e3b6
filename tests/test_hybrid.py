"""The hybrid simulator: flows, events, guards, contact forces, external forces, log."""

from __future__ import annotations

import math
import runpy
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

from wbc.exceptions import InvalidParameterError, ShapeError, SimulationError, UnknownNameError
from wbc.sim import biped as B
from wbc.sim.bench import HOLD_POSTURE, WALK_POSTURE, HoldPD, SteppingPD
from wbc.sim.contacts import ViolationEpisodes, contact_forces
from wbc.sim.hybrid import (
    ControlOutput,
    EventKind,
    ExternalForce,
    HybridSimulator,
    Mode,
    Outcome,
    SimConfig,
    SimLog,
    SimState,
    Terrain,
)
from wbc.sim.interface import takeoff_state
from wbc.sim.loop import ClosedLoop

BIPED = B.Biped()
MG = BIPED.mass * 9.81
ZERO = np.zeros(5)


def zero_torque(t, state):
    return ZERO


def ds_state(dx: float = 0.1) -> np.ndarray:
    """WALK_POSTURE with the swing foot put on the ground dx ahead of where it is."""
    q = WALK_POSTURE.copy()
    return BIPED.front_leg_ik(q, [BIPED.swing_foot(q)[0] + dx, 0.0])


def static_torque(q: np.ndarray, lam) -> np.ndarray:
    """Torque holding the double-support robot at rest with front-foot force `lam`."""
    return BIPED.gravity_torque(q) - BIPED.swing_foot_jacobian(q).T @ np.asarray(lam, float)


def run(controller, state, t_final, config=None, **kw):
    return ClosedLoop(controller, HybridSimulator(config=config, **kw)).run(state, t_final)


@pytest.fixture(scope="module")
def stepping_log() -> SimLog:
    """1.2 s of `SteppingPD`: two touchdowns, two requested take-offs."""
    return run(SteppingPD(), SimState(q=WALK_POSTURE, v=ZERO), 1.2)


# ------------------------------------------------------------------------ energy, drift


def test_single_support_conserves_energy_without_torque():
    """tau = 0 for 1 s: a chaotic 5-link pendulum hanging from the stance foot.

    Measured |E - E0| = 6.5e-9 J with KE up to 222 J (RK4, h = 0.1 ms); tolerance 1e-7 J.
    The guards are off because the hanging robot is under its ground.
    """
    phi = -math.pi / 2 + np.array([0.3, 0.8, 1.5, 0.9, 0.5])
    state = SimState(q=B.from_segment_angles(phi), v=np.array([1.0, -0.5, 2.0, -1.0, 1.5]))
    log = run(zero_torque, state, 1.0, SimConfig(terminal_guards=False))
    assert log.outcome is Outcome.OK and log.t[-1] == pytest.approx(1.0)
    assert log.kinetic.max() > 100.0  # a demanding motion, not a rest state
    energy = log.total_energy
    assert np.abs(energy - energy[0]).max() < 1e-7


@pytest.mark.parametrize("method", ["kkt", "gamma"])
def test_double_support_conserves_energy_and_holds_the_chain(method):
    """tau = 0 for 1 s in double support: the constraint does no work, the feet stay.

    Under full gravity an unactuated closed chain folds or stretches a knee into the
    singularity within a fraction of a second, so this runs at g = 1 m/s^2: the hip
    is thrown up at 0.5 m/s and comes back down after ~1 s. Measured |E - E0| =
    1.6e-13 J and foot drift 1.6e-15 m; tolerances 1e-10 J and 1e-12 m.
    """
    biped = B.Biped(B.BipedParams(gravity=1.0))

    def hip_error(x):
        return biped.hip(np.array([x[0], x[1], math.pi, -1.0, 0.0])) - [0.15, 0.75]

    sol = fsolve(hip_error, [1.2, 1.0])
    q = np.array([sol[0], sol[1], math.pi, -1.0, math.pi / 2 - sol[0] - sol[1]])
    q = biped.front_leg_ik(q, [0.3, 0.0])
    v12 = np.linalg.solve(biped.hip_jacobian(q)[:, :2], [0.0, 0.5])
    v = biped.closed_chain(q, ZERO)[0] @ np.array([v12[0], v12[1], -v12.sum()])
    sim = HybridSimulator(biped, SimConfig(double_support=method, terminal_guards=False))
    log = ClosedLoop(zero_torque, sim).run(SimState(q=q, v=v, mode=Mode.DOUBLE), 1.0)
    assert log.outcome is Outcome.OK and np.all(log.mode == Mode.DOUBLE)
    assert log.kinetic.max() > 5.0
    energy = log.total_energy
    assert np.abs(energy - energy[0]).max() < 1e-10
    feet = np.array([biped.swing_foot(x) for x in log.q])
    assert np.abs(feet - [0.3, 0.0]).max() < 1e-12


def test_work_energy_balance_under_control(stepping_log):
    """E(k+1) - E(k) = tau_k . (q(k+1) - q(k)) per period (zero-order hold), in both modes.

    Periods with an impact or take-off are left out. Measured 5e-13 J; tolerance 1e-9 J.
    """
    log = stepping_log
    d_energy = np.diff(log.total_energy)
    work = np.sum(log.tau[:-1] * np.diff(log.q, axis=0), axis=1)
    keep = np.ones(len(work), bool)
    for e in log.events_of(EventKind.TOUCHDOWN) + log.events_of(EventKind.TAKEOFF):
        k = np.searchsorted(log.t, e.t) - 1
        keep[max(k - 1, 0) : k + 2] = False
    assert keep[log.mode[:-1] == Mode.DOUBLE].sum() > 500  # double support is covered
    assert np.abs(d_energy - work)[keep].max() < 1e-9


def test_double_support_drift_during_walking(stepping_log):
    log = stepping_log
    touchdowns = log.events_of(EventKind.TOUCHDOWN)
    assert len(touchdowns) == 2
    for e in touchdowns:
        rows = (log.t > e.t) & (log.mode == Mode.DOUBLE) & (log.step == e.details["step"])
        feet = log.stance_foot[rows] + np.array([BIPED.swing_foot(x) for x in log.q[rows]])
        assert rows.sum() > 500
        assert np.abs(feet - e.details["foot"]).max() < 1e-9


def test_gamma_and_kkt_simulations_agree():
    logs = [
        run(SteppingPD(), SimState(q=WALK_POSTURE, v=ZERO), 0.6, SimConfig(double_support=m))
        for m in ("gamma", "kkt")
    ]
    assert (logs[0].mode == Mode.DOUBLE).sum() > 400
    np.testing.assert_allclose(logs[0].q, logs[1].q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(logs[0].front_force, logs[1].front_force, rtol=0, atol=1e-6)
    np.testing.assert_allclose(logs[0].stance_force, logs[1].stance_force, rtol=0, atol=1e-6)


# ------------------------------------------------------------------------ impact, take-off


def test_touchdown_impact_and_requested_takeoff(stepping_log):
    log = stepping_log
    tds, tos = log.events_of(EventKind.TOUCHDOWN), log.events_of(EventKind.TAKEOFF)
    assert [e.details["reason"] for e in tos] == ["requested", "requested"]
    for td, to in zip(tds, tos, strict=True):
        d = td.details
        assert d["foot_velocity"][1] < 0  # moving down
        assert abs(d["guard_residual"]) < 1e-10
        assert d["kinetic_before"] - d["kinetic_after"] == pytest.approx(d["energy_loss"], rel=1e-9)
        assert d["energy_loss"] > 0
        # just after the impact the front foot is still (eq. (5))
        k = np.searchsorted(log.t, td.t)
        assert log.mode[k] == Mode.DOUBLE
        np.testing.assert_allclose(BIPED.swing_foot_jacobian(log.q[k]) @ log.v[k], 0, atol=1e-12)
        # take-off relabels: the front foot becomes the stance foot, the CoM does not move
        assert to.t > td.t
        np.testing.assert_allclose(to.details["stance_foot"], d["foot"], atol=1e-15)
        j = np.searchsorted(log.t, to.t)
        assert log.mode[j] == Mode.SINGLE
        np.testing.assert_allclose(log.stance_foot[j], d["foot"], atol=1e-15)
        assert np.abs(np.diff(log.com[j - 2 : j + 2], axis=0)).max() < 1e-3  # continuous
    assert log.step[-1] == 2


def test_stance_leg_and_takeoff_state_are_the_plants():
    """The plant flips `SimState.stance_leg` at every take-off, not at a touchdown; the
    state it switches to at a requested take-off is `takeoff_state` of the measurement."""
    sim, control = HybridSimulator(), SteppingPD()
    s = sim.reset(SimState(q=WALK_POSTURE, v=ZERO, stance_leg=1))
    assert s.stance_leg == 1 and s.swing_leg == 0
    legs, requested = [1], 0
    while sim.outcome is None and s.t < 1.2:
        out = control(s.t, s)
        kinds = {e.kind for e in sim.step(out)}
        after = sim.state
        assert (after.stance_leg != s.stance_leg) == (EventKind.TAKEOFF in kinds)
        if out.request_takeoff and s.mode is Mode.DOUBLE:
            expected, requested = takeoff_state(s), requested + 1
            log = sim.log  # its last row: the sample, just after the relabelling
            np.testing.assert_array_equal(log.q[-1], expected.q)
            np.testing.assert_array_equal(log.v[-1], expected.v)
            np.testing.assert_array_equal(log.stance_foot[-1], expected.stance_foot)
            assert after.stance_leg == expected.stance_leg and expected.mode is Mode.SINGLE
        legs.append(after.stance_leg)
        s = after
    assert requested == 2 and legs[-1] == 1  # two take-offs: the labels are back
    with pytest.raises(InvalidParameterError, match="stance_leg"):
        sim.reset(SimState(q=WALK_POSTURE, v=ZERO, stance_leg=2))


def test_impact_loss_matches_eq6_at_the_event():
    """A free fall onto the ground under constant torque; loss compared with Biped.impact."""
    tau = BIPED.gravity_torque(HOLD_POSTURE) + np.array([0, 0, -5.0, 0, 0])
    sim = HybridSimulator()
    log = ClosedLoop(lambda t, s: tau, sim).run(SimState(q=HOLD_POSTURE, v=ZERO), 0.5, max_steps=1)
    (td,) = log.events_of(EventKind.TOUCHDOWN)
    assert log.outcome is Outcome.OK and sim.state.mode is Mode.DOUBLE and sim.state.step == 1
    d = td.details
    assert d["kinetic_after"] < d["kinetic_before"]
    assert d["energy_loss"] == pytest.approx(d["kinetic_before"] - d["kinetic_after"], rel=1e-9)


def test_touchdown_is_located_precisely():
    """Touchdown time against an independent DOP853 solution (rtol = atol = 1e-13).

    Measured: 4.4e-12 s apart, guard residual 7.7e-13 m.
    """
    tau = BIPED.gravity_torque(HOLD_POSTURE) + np.array([0, 0, -5.0, 0, 0])

    def flow(t, x):
        return np.concatenate([x[5:], BIPED.forward_dynamics(x[:5], x[5:], tau)])

    def height(t, x):
        return BIPED.swing_foot(x[:5])[1]

    height.terminal, height.direction = True, -1
    x0 = np.concatenate([HOLD_POSTURE, ZERO])
    ref = solve_ivp(flow, (0, 0.5), x0, "DOP853", rtol=1e-13, atol=1e-13, events=height)
    log = run(lambda t, s: tau, SimState(q=HOLD_POSTURE, v=ZERO), 0.5)
    (td,) = log.events_of(EventKind.TOUCHDOWN)
    assert abs(td.t - ref.t_events[0][0]) < 1e-9
    assert abs(td.details["guard_residual"]) < 1e-10


def tipping(config=None) -> SimLog:
    """Double support, trunk tipping forward under a torque that leaves 3 N on the rear
    foot at rest: the rear normal force falls through 0 at ~22 ms, inside a step."""
    q = ds_state()
    v = BIPED.closed_chain(q, ZERO)[0] @ np.array([0.0, 0.0, -2.0])
    tau = static_torque(q, [0.0, MG - 3.0])
    return run(lambda t, s: tau, SimState(q=q, v=v, mode=Mode.DOUBLE), 0.05, config)


def inside_a_step(t: float, period: float = 1e-4) -> bool:
    return abs(t / period - round(t / period)) > 1e-3


def test_forced_takeoff_keeps_the_physical_joint_torques():
    """The torque held after a plant-forced take-off is the old one in the relabelled
    coordinates, without the lifted ankle's torque: the same joint power."""
    from wbc.sim.interface import RELABEL_MATRIX

    q = ds_state()
    v = BIPED.closed_chain(q, ZERO)[0] @ np.array([0.0, 0.0, -2.0])
    tau = static_torque(q, [0.0, MG - 3.0])
    sim = HybridSimulator(BIPED)
    sim.reset(SimState(q=q, v=v, mode=Mode.DOUBLE))
    while not any(e.kind is EventKind.TAKEOFF for e in sim.step(tau)):
        assert sim.outcome is None and sim.state.t < 0.05
    held = np.concatenate(([0.0], tau[1:]))
    np.testing.assert_allclose(sim.tau, RELABEL_MATRIX.T @ held, atol=1e-12)
    v_old = RELABEL_MATRIX @ sim.state.v  # R = R^-1
    assert sim.tau @ sim.state.v == pytest.approx(held @ v_old, rel=1e-12, abs=1e-9)


class PushDownAfterTakeoff:
    """Tipping torque until the plant forces the take-off, then a torque that pushes the
    lifted (rear) foot back into the ground with 50 N."""

    def __init__(self, q0: np.ndarray) -> None:
        self.tau = static_torque(q0, [0.0, MG - 3.0])

    def __call__(self, t, s):
        if s.mode is Mode.SINGLE:
            return BIPED.gravity_torque(s.q) + BIPED.swing_foot_jacobian(s.q).T @ [0.0, -50.0]
        return self.tau


@pytest.mark.parametrize("recontact", [True, False])
def test_a_lifted_foot_pushed_down_lands_again(recontact):
    """Re-contact: impact eq. (5) on the lifted foot, the take-off undone (same footholds,
    same coordinates up to the impact), no new step; off, the run ends."""
    q = ds_state(0.6)  # the front foot 0.17 m ahead of the rear (base) foot
    v = BIPED.closed_chain(q, ZERO)[0] @ np.array([0.0, 0.0, -2.0])
    rear, front = np.zeros(2), BIPED.swing_foot(q)
    sim = HybridSimulator(BIPED, config=SimConfig(recontact=recontact))
    sim.reset(SimState(q=q, v=v, mode=Mode.DOUBLE))
    control = PushDownAfterTakeoff(q)
    events = []
    while (
        sim.outcome is None
        and sim.state.t < 0.08
        and not any(e.kind is EventKind.RECONTACT for e in events)
    ):
        events += sim.step(control(sim.state.t, sim.state))
    kinds = [e.kind for e in events if e.kind is not EventKind.FRICTION_VIOLATION]
    assert kinds[0] is EventKind.TAKEOFF
    if not recontact:
        assert sim.outcome is Outcome.FOOT_BELOW_GROUND and sim.state.stance_leg == 1
        assert sim.state.mode is Mode.SINGLE and sim.state.front_foot is None  # lifted
        return
    assert sim.outcome is None and kinds[-1] is EventKind.RECONTACT
    (rc,) = [e for e in events if e.kind is EventKind.RECONTACT]
    s = sim.state
    assert s.mode is Mode.DOUBLE and s.step == 0
    assert s.stance_leg == 0  # flipped at the take-off, back at the re-contact
    np.testing.assert_allclose(s.stance_foot, rear, atol=2e-6)
    np.testing.assert_allclose(s.front_foot, front, atol=1e-12)
    np.testing.assert_allclose(BIPED.swing_foot(s.q), front - s.stance_foot, atol=1e-12)
    np.testing.assert_allclose(BIPED.swing_foot_jacobian(s.q) @ s.v, 0.0, atol=1e-12)
    assert rc.details["foot_velocity"][1] < 0.0  # it was moving down
    assert 0.0 <= rc.details["energy_loss"] < 1.0
    ke0, ke1 = rc.details["kinetic_before"], rc.details["kinetic_after"]
    assert ke1 < ke0  # loss = eq. (6) at the foot put back on the ground (moved <= 1 um)
    assert ke0 - ke1 == pytest.approx(rc.details["energy_loss"], abs=1e-6 * ke0)


def test_forced_takeoff_when_the_rear_foot_would_pull():
    front = BIPED.swing_foot(ds_state())
    log = tipping()
    to = log.events_of(EventKind.TAKEOFF)[0]
    assert to.details["reason"] == "stance normal force"
    assert abs(to.details["stance_force"][1]) < 1e-6  # located on the guard
    assert 0.005 < to.t < 0.045 and inside_a_step(to.t)
    np.testing.assert_allclose(to.details["stance_foot"], front, atol=1e-15)
    # without forced take-off the pulling rear foot is recorded instead ...
    log = tipping(SimConfig(force_takeoff=False))
    assert log.outcome is Outcome.OK and np.all(log.mode == Mode.DOUBLE)
    (pull,) = log.events_of(EventKind.UNILATERAL_VIOLATION)
    assert pull.details["foot"] == "stance" and pull.t == pytest.approx(to.t, abs=1e-4)
    # ... or, if strict, ends the run where it starts
    log = tipping(SimConfig(force_takeoff=False, strict_unilateral=True))
    assert log.outcome is Outcome.UNILATERAL_VIOLATION and log.t[-1] == pytest.approx(
        to.t, abs=1e-9
    )
    assert abs(log.stance_force[-1, 1]) < 1e-6


def test_strict_friction_ends_the_run_inside_a_step():
    """While the rear normal force decreases, |f_x| = mu f_z is reached first."""
    log = tipping(SimConfig(strict_friction=True))
    assert log.outcome is Outcome.FRICTION_VIOLATION and inside_a_step(log.t[-1])
    fx, fz = log.stance_force[-1]
    assert fz > 0 and abs(abs(fx) - fz) < 1e-6
    lax = tipping()
    assert lax.events_of(EventKind.FRICTION_VIOLATION)[0].t == pytest.approx(log.t[-1], abs=1e-4)


def test_touchdown_is_armed_only_after_clearance():
    """A foot starting on the ground and lifted less than `clearance` cannot touch down."""
    q = ds_state()

    def lift(height, config=None):
        ctl = HoldPD(q, kp=3000.0, kd=150.0)

        def controller(t, s):
            z = height * math.sin(math.pi * t / 0.2)
            q_ref = BIPED.front_leg_ik(q, BIPED.swing_foot(q) + np.array([0.0, z]))
            return ctl.torque(s.q, s.v, q_ref)

        return run(controller, SimState(q=q, v=ZERO), 0.3, config)

    # 5 mm < clearance 1 cm: the foot (behind the stance foot) coming down again is a
    # re-contact, not a touchdown; without re-contacts, a penetration
    low = lift(0.005)
    assert not low.events_of(EventKind.TOUCHDOWN)
    rc = low.events_of(EventKind.RECONTACT)
    assert rc and rc[0].t > 0.15 and low.step[-1] == 0
    low = lift(0.005, SimConfig(recontact=False))
    assert low.outcome is Outcome.FOOT_BELOW_GROUND and not low.events_of(EventKind.TOUCHDOWN)
    assert low.t[-1] > 0.15
    high = lift(0.03)
    (td,) = high.events_of(EventKind.TOUCHDOWN)
    assert 0.15 < td.t < 0.25


# ------------------------------------------------------------------------ contact forces


@pytest.mark.parametrize("lam", [(0.0, 300.0), (50.0, 300.0), (-80.0, 500.0)])
def test_static_contact_forces(lam):
    """At rest the front foot carries the prescribed lambda, the rear foot the rest of m g."""
    q = ds_state()
    log = run(lambda t, s: static_torque(q, lam), SimState(q=q, v=ZERO, mode=Mode.DOUBLE), 0.01)
    assert log.outcome is Outcome.OK
    np.testing.assert_allclose(log.front_force, np.tile(lam, (len(log), 1)), atol=1e-8)
    rear = np.tile([-lam[0], MG - lam[1]], (len(log), 1))
    np.testing.assert_allclose(log.stance_force, rear, atol=1e-8)
    np.testing.assert_allclose(log.q, np.tile(q, (len(log), 1)), atol=1e-12)
    g = BIPED.gravity_torque(HOLD_POSTURE)
    hold = run(lambda t, s: g, SimState(q=HOLD_POSTURE, v=ZERO), 0.01)
    np.testing.assert_allclose(hold.stance_force[0], [0.0, MG], atol=1e-9)
    np.testing.assert_allclose(hold.front_force, 0.0)


@pytest.mark.parametrize("method", ["kkt", "gamma"])
def test_contact_forces_of_a_robot_held_still_under_a_push(method):
    """tau = g - J_c^T lambda - J_p^T f holds the robot still under the push f: qdd = 0,
    the front foot carries lambda and the stance foot the rest of m g and of -f."""
    push = B.PointForce("hip", (60.0, -40.0))
    f, loads = np.array(push.force), BIPED.resolve_loads((push,))
    q = HOLD_POSTURE
    tau = BIPED.gravity_torque(q) - BIPED.point_jacobian("hip", q).T @ f
    qdd, f_stance, f_front = contact_forces(BIPED, q, ZERO, tau, Mode.SINGLE, method, loads, f)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-9)
    np.testing.assert_allclose(f_stance, [-f[0], MG - f[1]], atol=1e-8)
    np.testing.assert_array_equal(f_front, 0.0)
    q, lam = ds_state(), np.array([30.0, 200.0])
    tau = static_torque(q, lam) - BIPED.point_jacobian("hip", q).T @ f
    qdd, f_stance, f_front = contact_forces(BIPED, q, ZERO, tau, Mode.DOUBLE, method, loads, f)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-9)
    np.testing.assert_allclose(f_front, lam, atol=1e-8)
    np.testing.assert_allclose(f_stance, [-lam[0] - f[0], MG - lam[1] - f[1]], atol=1e-8)


def test_initial_double_support_on_a_raised_floor_with_a_given_front_foot():
    """The front foot of an initial double support is checked against the ground under
    its x, here 5 cm up, and may be given (it must be where the swing foot is)."""
    q = ds_state()
    terrain = Terrain(edges=(0.06,), heights=(0.0, 0.05))  # ground z = 0 only below x = 0.06
    stance = np.array([0.5, 0.05])
    front = stance + BIPED.swing_foot(q)
    assert front[0] > 0.06
    for given in (None, front):
        sim = HybridSimulator(terrain=terrain)
        state = sim.reset(SimState(q=q, v=ZERO, mode=Mode.DOUBLE, stance_foot=stance,
                                   front_foot=given))  # fmt: skip
        np.testing.assert_allclose(state.front_foot, front, atol=1e-12)
    with pytest.raises(SimulationError, match="differs from the swing foot"):
        HybridSimulator(terrain=terrain).reset(
            SimState(q=q, v=ZERO, mode=Mode.DOUBLE, stance_foot=stance, front_foot=front + 1e-3)
        )


def test_a_small_pull_opens_a_violation_episode():
    """Any pulling force (f_z < 0) is a unilateral violation, however small."""
    events = []
    episodes = ViolationEpisodes(lambda kind, **details: events.append((kind, details)))
    assert not episodes
    episodes.sample(0.0, [("stance", np.array([0.0, -0.5]))], 1.0)
    assert episodes
    episodes.sample(0.1, [("stance", np.array([0.0, 10.0]))], 1.0)
    assert not episodes
    assert events == [
        (
            EventKind.UNILATERAL_VIOLATION,
            {"t": 0.0, "samples": 1, "foot": "stance", "t_end": 0.1, "peak": 0.5, "t_peak": 0.0},
        )
    ]


def test_a_force_within_the_tolerance_of_the_cone_is_no_violation():
    """Round-off past the cone's edge or through zero (where a QP solver puts the force
    it limits) opens no episode; past the tolerance it does, its peak the excess beyond."""
    events = []
    episodes = ViolationEpisodes(lambda kind, **details: events.append((kind, details)))
    tol = SimConfig().force_tolerance
    assert tol == 1e-9
    episodes.sample(0.0, [("front", np.array([-1.0 - 0.5 * tol, 1.0]))], 1.0, tol)
    episodes.sample(0.0, [("front", np.array([0.0, -0.5 * tol]))], 1.0, tol)
    assert not episodes and not events
    episodes.sample(0.1, [("front", np.array([1.0 + 3.0 * tol, 1.0]))], 1.0, tol)
    assert episodes
    episodes.close_all(0.2)
    ((kind, details),) = events
    assert kind is EventKind.FRICTION_VIOLATION
    assert details["peak"] == pytest.approx(2.0 * tol, rel=1e-6)


def test_violations_are_recorded_or_strict():
    q = ds_state()
    state = SimState(q=q, v=ZERO, mode=Mode.DOUBLE)

    def hold(lam):
        return lambda t, s: static_torque(q, lam)

    log = run(hold((400.0, 300.0)), state, 0.01)  # front foot outside mu = 1
    assert log.outcome is Outcome.OK
    (slip,) = log.events_of(EventKind.FRICTION_VIOLATION)
    assert slip.details["foot"] == "front" and slip.t == 0.0
    assert slip.details["peak"] == pytest.approx(100.0, rel=1e-9)
    assert slip.details["t_end"] == pytest.approx(0.01) and slip.details["samples"] == 101
    log = run(hold((400.0, 300.0)), state, 0.01, SimConfig(mu=1.5))
    assert not log.events_of(EventKind.FRICTION_VIOLATION)
    log = run(hold((400.0, 300.0)), state, 0.01, SimConfig(strict_friction=True))
    assert log.outcome is Outcome.FRICTION_VIOLATION and log.events[-1].details["foot"] == "front"
    log = run(hold((0.0, -100.0)), state, 0.01)  # front foot pulls
    (pull,) = log.events_of(EventKind.UNILATERAL_VIOLATION)
    assert pull.details["peak"] == pytest.approx(100.0, rel=1e-9)
    assert not log.events_of(EventKind.FRICTION_VIOLATION)  # pulling is not slipping
    log = run(hold((0.0, -100.0)), state, 0.01, SimConfig(strict_unilateral=True))
    assert log.outcome is Outcome.UNILATERAL_VIOLATION and log.t[-1] == 0.0


def test_episodes_open_at_a_touchdown_close_there():
    """At mu = 0 any tangential force is outside the cone: the stance foot's episodes
    are open at the touchdowns and closed there, with the touchdown's time as t_end."""
    log = run(SteppingPD(), SimState(q=WALK_POSTURE, v=ZERO), 1.2, SimConfig(mu=0.0))
    touchdowns = [e.t for e in log.events_of(EventKind.TOUCHDOWN)]
    episodes = log.events_of(EventKind.FRICTION_VIOLATION)
    assert touchdowns and episodes
    assert all(isinstance(e.details["t_end"], float) for e in episodes)
    assert all(e.t <= e.details["t_peak"] <= e.details["t_end"] for e in episodes)
    assert set(touchdowns) <= {e.details["t_end"] for e in episodes}


def test_push_starting_between_samples_can_end_a_strict_run():
    """Lifting the stance knee unloads the stance foot at once, at the window's start."""
    up = ExternalForce("stance_knee_frame", (0.0, 1.5 * MG), t_start=0.01005, duration=0.01)
    ctl, state = HoldPD(HOLD_POSTURE), SimState(q=HOLD_POSTURE, v=ZERO)
    log = run(ctl, state, 0.05, SimConfig(strict_unilateral=True), forces=[up])
    assert log.outcome is Outcome.UNILATERAL_VIOLATION
    assert log.t[-1] == pytest.approx(0.01005, abs=1e-12) and log.stance_force[-1, 1] < 0
    lax = run(ctl, state, 0.05, forces=[up])
    assert lax.outcome is Outcome.OK
    (episode,) = lax.events_of(EventKind.UNILATERAL_VIOLATION)
    assert episode.t == pytest.approx(0.0101) and episode.details["t_end"] == pytest.approx(0.0201)
    assert episode.details["foot"] == "stance"  # single support: the one foot
    assert episode.details["peak"] > 50.0


# ------------------------------------------------------------------------ terminal guards


def test_fall_guard():
    target = HOLD_POSTURE + np.array([-0.3, 0.6, 0.0, -1.2, 0.0])  # crouch, swing foot up
    assert BIPED.com(HOLD_POSTURE)[1] > 1.0 and BIPED.com(target)[1] < 0.95
    log = run(HoldPD(target), SimState(q=HOLD_POSTURE, v=ZERO), 1.0, SimConfig(fall_height=0.95))
    assert log.outcome is Outcome.FALL
    assert log.com[-1, 1] == pytest.approx(0.95, abs=1e-9)
    assert log.events[-1].details["guard"] == "fall"


def test_knee_singular_guard():
    target = HOLD_POSTURE.copy()
    target[1] = -0.3  # straighten the stance knee through 0
    log = run(HoldPD(target), SimState(q=HOLD_POSTURE, v=ZERO), 1.0)
    assert log.outcome is Outcome.KNEE_SINGULAR
    assert abs(log.q[-1, 1]) < 1e-9 and log.events[-1].details["guard"] == "stance knee"


def test_foot_below_ground_and_riser():
    # the unarmed swing foot (on the ground at the start) is pushed into it; as it is
    # behind the stance foot, that is a re-contact unless they are switched off
    q = ds_state()
    push = static_torque(q, [0.0, 0.0]) + BIPED.swing_foot_jacobian(q).T @ [0.0, -50.0]
    log = run(lambda t, s: push, SimState(q=q, v=ZERO), 0.1, SimConfig(recontact=False))
    assert log.outcome is Outcome.FOOT_BELOW_GROUND
    assert BIPED.swing_foot(log.q[-1])[1] == pytest.approx(-1e-6, abs=1e-10)
    # a step 10 cm high just before the landing point: the descending foot hits its riser
    riser = Terrain(edges=(0.1,), heights=(0.0, 0.1))
    log = run(SteppingPD(), SimState(q=WALK_POSTURE, v=ZERO), 1.0, terrain=riser)
    assert log.outcome is Outcome.FOOT_BELOW_GROUND
    assert log.events[-1].details["guard"] == "terrain riser"
    x, z = log.events[-1].details["foot"]  # the world point where the foot meets the riser
    assert x == pytest.approx(0.1, abs=1e-6) and 0.0 < z < 0.1


def test_an_unarmed_foot_in_front_stumbles_even_with_recontact():
    """A re-contact is for a foot behind the stance foot; one 0.17 m in front that is
    pushed into the ground before it is armed ends the run (a stumble)."""
    q = ds_state(0.6)
    assert 0.1 < BIPED.swing_foot(q)[0] < 0.3
    push = static_torque(q, [0.0, 0.0]) + BIPED.swing_foot_jacobian(q).T @ [0.0, -50.0]
    log = run(lambda t, s: push, SimState(q=q, v=ZERO), 0.1)
    assert log.outcome is Outcome.FOOT_BELOW_GROUND
    assert not log.events_of(EventKind.RECONTACT)


def test_record_every_sample_and_a_one_row_log():
    """N = 1 is a valid thinning (every sample, as "all"), and max_rows = 1 a valid bound."""
    assert SimConfig(record=1).record_every == 1
    ctl, state = HoldPD(HOLD_POSTURE), SimState(q=HOLD_POSTURE, v=ZERO)
    every = run(ctl, state, 0.002, SimConfig(record=1))
    np.testing.assert_array_equal(every.t, run(ctl, state, 0.002).t)
    assert len(run(ctl, state, 0.002, SimConfig(max_rows=1))) == 1


def test_diverged_on_a_non_finite_torque():
    def controller(t, s):
        return np.full(5, np.nan) if t >= 0.01 else BIPED.gravity_torque(s.q)

    log = run(controller, SimState(q=HOLD_POSTURE, v=ZERO), 0.1)
    assert log.outcome is Outcome.DIVERGED and log.events[-1].details["source"] == "controller"
    assert np.isnan(log.events[-1].details["tau"]).all() and len(log.events[-1].details["tau"]) == 5
    assert log.t[-1] == pytest.approx(0.01)
    assert np.all(np.isfinite(log.table()))


@pytest.mark.parametrize("mode", [Mode.SINGLE, Mode.DOUBLE])
def test_diverged_in_the_fast_periods(mode):
    """After 10 ms of holding still (the fast periods of `step`), a NaN torque ends the
    run as the controller's, a finite but huge one as the integrator's."""
    q = HOLD_POSTURE if mode is Mode.SINGLE else ds_state()
    hold = BIPED.gravity_torque(q) if mode is Mode.SINGLE else static_torque(q, (0.0, 300.0))
    state = SimState(q=q, v=ZERO, mode=mode)
    for bad, source in ((np.full(5, np.nan), "controller"), (np.full(5, 1e40), "integrator")):
        log = run(lambda t, s, bad=bad: bad if t >= 0.01 else hold, state, 0.1)
        end = log.events[-1]
        assert log.outcome is Outcome.DIVERGED and end.details["source"] == source
        assert end.details["outcome"] == "diverged" and log.t[-1] == pytest.approx(0.01)
        if source == "controller":
            assert np.isnan(end.details["tau"]).all() and len(end.details["tau"]) == 5


# ------------------------------------------------------------------------ terrain, pushes


def test_steps_up_and_down():
    for height in (0.02, -0.02):  # the second step lands beyond the edge at x = 0.3
        terrain = Terrain(edges=(0.3,), heights=(0.0, height))
        log = run(SteppingPD(), SimState(q=WALK_POSTURE, v=ZERO), 1.25, terrain=terrain)
        assert log.outcome is Outcome.OK
        tds = log.events_of(EventKind.TOUCHDOWN)
        assert [e.details["foot"][1] for e in tds] == [0.0, height]
        assert tds[1].details["foot"][0] > 0.3 and log.stance_foot[-1, 1] == height
        # world CoM = stance foot + model CoM, continuous across the relabel
        k = np.searchsorted(log.t, log.events_of(EventKind.TAKEOFF)[1].t)
        assert abs(log.com[k, 1] - log.com[k - 1, 1]) < 1e-3
        np.testing.assert_allclose(log.com[k], log.stance_foot[k] + BIPED.com(log.q[k]), atol=1e-14)


def test_external_force_sign_and_window():
    """A horizontal push on the trunk tip for two control periods, from rest in balance:
    the velocity change is 2 T M^-1 J_tip^T f (the push starts between two samples)."""
    f = np.array([60.0, -30.0])
    push = ExternalForce("trunk_tip", f, t_start=0.5e-4, duration=2e-4)
    tau = BIPED.gravity_torque(HOLD_POSTURE)
    log = run(lambda t, s: tau, SimState(q=HOLD_POSTURE, v=ZERO), 4e-4, forces=[push])
    m = BIPED.mass_matrix(HOLD_POSTURE)
    expected = 2e-4 * np.linalg.solve(m, BIPED.point_jacobian("trunk_tip", HOLD_POSTURE).T @ f)
    np.testing.assert_allclose(log.v[-1], expected, rtol=1e-3, atol=1e-9)
    assert np.abs(log.v[0]).max() == 0.0
    # the stance foot takes the momentum rate minus gravity and the push
    k = 2  # t = 2e-4, inside the window
    q, v = log.q[k], log.v[k]
    qdd = BIPED.forward_dynamics(q, v, tau, loads=(push.load,))
    a_com = BIPED.com_jacobian(q) @ qdd + BIPED.com_drift(q, v)
    np.testing.assert_allclose(log.stance_force[k], BIPED.mass * a_com + [0, MG] - f, atol=1e-8)
    assert abs(log.stance_force[k, 0] + f[0]) > 1.0  # the push moves the robot at once


def test_set_forces_between_steps_equals_a_scheduled_push():
    push = ExternalForce("trunk_tip", (40.0, 0.0), t_start=0.02, duration=0.01)
    ctl, state = HoldPD(HOLD_POSTURE), SimState(q=HOLD_POSTURE, v=ZERO)
    scheduled = run(ctl, state, 0.05, forces=[push])
    sim = HybridSimulator()
    sim.reset(state)
    for k in range(500):
        if k == 200:  # t = 0.02: a live push
            sim.set_forces([push])
        sim.step(ctl(sim.state.t, sim.state))
    live = sim.finish()
    np.testing.assert_array_equal(live.q, scheduled.q)
    assert np.abs(live.v[300]).max() > 1e-3  # the push did act


# ------------------------------------------------------------------------ API, log


def test_stepwise_api_and_read_only_state():
    sim = HybridSimulator()
    state = sim.reset(SimState(q=HOLD_POSTURE, v=ZERO))
    assert state.t == 0.0 and state.mode is Mode.SINGLE and state.armed
    with pytest.raises(ValueError):
        state.q[0] = 1.0
    for _ in range(10):
        events = sim.step(ControlOutput(BIPED.gravity_torque(sim.state.q)))
        assert events == []
    assert sim.state.t == pytest.approx(1e-3)
    np.testing.assert_allclose(sim.state.stance_force, [0.0, MG], atol=1e-6)
    with pytest.raises(ValueError):
        sim.tau[0] = 1.0  # the held torque is the plant's, read-only
    log = sim.finish()
    assert log.outcome is Outcome.OK and len(log) == 11
    with pytest.raises(SimulationError, match="ended"):
        sim.step(ZERO)


def test_log_round_trip(stepping_log, tmp_path):
    path = stepping_log.save(tmp_path / "run.npz")
    loaded = SimLog.load(path)
    for name in SimLog.COLUMNS:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(stepping_log, name))
    assert loaded.events == stepping_log.events
    assert loaded.outcome is stepping_log.outcome
    assert loaded.meta == stepping_log.meta and loaded.meta["config"]["control_period"] == 1e-4


def test_log_can_be_thinned_bounded_or_switched_off(stepping_log):
    """`record` and `max_rows` change the rows kept, never the motion or the events."""
    full = stepping_log.table()
    state0 = SimState(q=WALK_POSTURE, v=ZERO)
    every = run(SteppingPD(), state0, 1.2, SimConfig(record=7))
    np.testing.assert_array_equal(every.table()[:-1], full[:-1][::7])
    np.testing.assert_array_equal(every.table()[-1], full[-1])  # the final state
    ring = run(SteppingPD(), state0, 1.2, SimConfig(max_rows=1000))
    assert len(ring) == 1000
    np.testing.assert_array_equal(ring.table(), full[-1000:])
    off = run(SteppingPD(), state0, 1.2, SimConfig(record="none"))
    assert len(off) == 0 and off.t.shape == (0,)
    for log in (every, ring, off):
        assert log.events == stepping_log.events and log.outcome is Outcome.OK
    # the ring drops whole chunks once they hold only rows older than the last max_rows
    log = SimLog(chunk=4, max_rows=6)
    for i in range(23):
        log.append(*(float(i) if w == 1 else np.full(w, float(i)) for w in SimLog.WIDTHS))
    assert len(log) == 6 and log.capacity <= 3 * 4  # two full chunks and the current one
    np.testing.assert_array_equal(log.t, np.arange(17, 23))
    for bad in ({"record": 0}, {"record": "some"}, {"record": True}, {"max_rows": 0}):
        with pytest.raises(InvalidParameterError, match=next(iter(bad))):
            SimConfig(**bad)


def test_substeps_and_control_period():
    cfg = SimConfig(control_period=1e-3, substeps=10)
    log = run(HoldPD(HOLD_POSTURE), SimState(q=HOLD_POSTURE, v=ZERO), 0.1, cfg)
    assert len(log) == 101 and np.allclose(np.diff(log.t), 1e-3)


def test_bad_setups_raise():
    q = ds_state()
    with pytest.raises(SimulationError, match="not on the ground"):
        HybridSimulator().reset(SimState(q=HOLD_POSTURE, v=ZERO, stance_foot=(0.0, 0.1)))
    with pytest.raises(SimulationError, match="branches"):
        HybridSimulator().reset(SimState(q=B.STANDING, v=ZERO))
    with pytest.raises(SimulationError, match="still front foot"):
        HybridSimulator().reset(SimState(q=q, v=np.ones(5), mode=Mode.DOUBLE))
    with pytest.raises(SimulationError, match="differs from the swing foot"):
        HybridSimulator().reset(SimState(q=q, v=ZERO, mode=Mode.DOUBLE, front_foot=(9.0, 0.0)))
    with pytest.raises(SimulationError, match="fall"):
        HybridSimulator(config=SimConfig(fall_height=2.0)).reset(SimState(q=q, v=ZERO))
    sim = HybridSimulator()
    sim.reset(SimState(q=HOLD_POSTURE, v=ZERO))
    with pytest.raises(ShapeError, match=r"tau must have shape \(5,\)"):
        sim.step(np.zeros(4))
    with pytest.raises(UnknownNameError, match="gamma, kkt"):
        SimConfig(double_support="lu")
    with pytest.raises(InvalidParameterError, match="substeps"):
        SimConfig(substeps=0)
    with pytest.raises(InvalidParameterError, match="strictly increasing"):
        Terrain(edges=(1.0, 0.5), heights=(0, 0, 0))
    with pytest.raises(UnknownNameError, match="frame 'nose'"):
        HybridSimulator(forces=[ExternalForce("nose", (1.0, 0.0), 0.0, 1.0)])
    with pytest.raises(InvalidParameterError, match="duration"):
        ExternalForce("hip", (1.0, 0.0), 0.0, 0.0)
    with pytest.raises(ShapeError, match="offset"):  # at construction, not at the run
        ExternalForce("hip", (1.0, 0.0), 0.0, 1.0, offset=(0.0, 0.0, 1.0))
    with pytest.raises(SimulationError, match="reset"):
        HybridSimulator().step(ZERO)


def test_example_runs(capsys):
    """Smoke test of examples/simulate_biped.py (short, headless)."""
    path = Path(__file__).resolve().parents[1] / "examples" / "simulate_biped.py"
    namespace = runpy.run_path(str(path))
    namespace["main"](["--duration", "0.5"])
    out = capsys.readouterr().out
    assert "touchdown #1" in out and "balance error" in out


@pytest.mark.parametrize("mu", [0.8, 1.2])
def test_strict_friction_guard_uses_mu(mu):
    """The strict guard stops exactly where |f_x| = mu f_z, for mu other than 1: a guard
    that ignores mu (or uses 1/mu) stops early at 1.2 and late at 0.8."""
    log = tipping(SimConfig(strict_friction=True, mu=mu))
    assert log.outcome is Outcome.FRICTION_VIOLATION and inside_a_step(log.t[-1])
    fx, fz = log.stance_force[-1]
    assert fz > 0 and abs(fx) / fz == pytest.approx(mu, rel=1e-6)
    # the ratio |f_x|/f_z rises as the rear foot unloads: mu = 1 is reached between
    t_one = tipping(SimConfig(strict_friction=True)).t[-1]
    assert (log.t[-1] > t_one) == (mu > 1.0)


def test_strict_friction_with_mu_holds_inside_the_cone():
    q = ds_state()
    state = SimState(q=q, v=ZERO, mode=Mode.DOUBLE)
    tau = static_torque(q, (400.0, 300.0))  # front foot at |f_x|/f_z = 1.33
    strict = SimConfig(strict_friction=True, mu=1.4)
    assert run(lambda t, s: tau, state, 0.01, strict).outcome is Outcome.OK
    log = run(lambda t, s: tau, state, 0.01, SimConfig(strict_friction=True, mu=1.3))
    assert log.outcome is Outcome.FRICTION_VIOLATION and log.t[-1] == 0.0
