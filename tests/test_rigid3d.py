"""Tests of wbc.sim.rigid3d: the fixed-base plant (energy, aba against M^-1 (tau - h),
the integrators' orders, damping's power) on the UR5, the floating-base plant on Talos
(standing on its soles with the torques of an independent static solve: feet, forces,
wrench and CoP, residual; Baumgarte's corrector on a moving robot; planted outcomes)
and bad input."""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest

from wbc.exceptions import (
    InvalidParameterError,
    ShapeError,
    SimulationError,
    UnknownNameError,
    UnsupportedModelError,
    WbcError,
)
from wbc.robots import TALOS_SOLES, load_robot, reference_configuration
from wbc.sim.rigid3d import (
    DivergedError,
    FixedBasePlant,
    FloatingBasePlant,
    Integrator,
    NonFiniteError,
    Outcome,
    SurfaceContact,
)

#: a UR5 configuration away from singularities and joint limits [rad]
UR5_Q = np.array([0.3, -1.0, 1.2, -0.5, 0.8, 0.0])
#: Talos's soles as rectangles (length, width [m], mu)
SOLE = (0.2, 0.13, 0.7)


@functools.cache
def ur5() -> pin.Model:
    return load_robot("ur5").model


@functools.cache
def talos() -> tuple[pin.Model, np.ndarray, np.ndarray, np.ndarray]:
    """Talos half sitting, and the torques and sole wrenches of its static solve:
    g(q) = S tau + J_l^T f_l + J_r^T f_r (LOCAL sole Jacobians), the least-norm
    (tau, f) by numpy's lstsq, independent of the plant."""
    robot = load_robot("talos")
    model, q0 = robot.model, reference_configuration(robot)
    data = model.createData()
    pin.computeJointJacobians(model, data, q0)
    pin.updateFramePlacements(model, data)
    J = np.vstack([pin.getFrameJacobian(model, data, model.getFrameId(s), pin.LOCAL)
                   for s in TALOS_SOLES])  # fmt: skip
    g = pin.computeGeneralizedGravity(model, data, q0)
    na = model.nv - 6
    S = np.vstack((np.zeros((6, na)), np.eye(na)))
    x = np.linalg.lstsq(np.hstack((S, J.T)), g, rcond=None)[0]
    np.testing.assert_allclose(S @ x[:na] + J.T @ x[na:], g, atol=1e-9)
    return model, q0, x[:na], x[na:].reshape(2, 6)


def talos_plant(model: pin.Model | None = None, sole=SOLE, **kwargs) -> FloatingBasePlant:
    model = talos()[0] if model is None else model
    return FloatingBasePlant(model, [SurfaceContact(s, *sole) for s in TALOS_SOLES], **kwargs)


# ---------------------------------------------------------------- fixed base


def fall(integrator: str, dt: float, T: float = 0.4) -> tuple[float, float]:
    """The UR5 falling from UR5_Q at rest, tau = 0: (max |E(t) - E(0)|, max kinetic
    energy) [J] over T [s]."""
    plant = FixedBasePlant(ur5(), dt=dt, integrator=integrator)
    q, v = UR5_Q.copy(), np.zeros(6)
    E0 = plant.energy(q, v)
    potential0 = pin.computePotentialEnergy(ur5(), ur5().createData(), q)
    err = kinetic = 0.0
    for _ in range(round(T / dt)):
        q, v = plant.step(q, v, np.zeros(6))
        E = plant.energy(q, v)
        err = max(err, abs(E - E0))
        kinetic = max(kinetic, E - pin.computePotentialEnergy(ur5(), plant.data, q))
    assert potential0 - pin.computePotentialEnergy(ur5(), plant.data, q) > 10.0  # it fell
    return err, kinetic


@pytest.mark.parametrize(
    ("integrator", "order", "bound"),
    # bound: |dE| / max KE at dt = 1 ms, C dt^p with C measured ~3.5 (euler) and
    # ~6e4 1/s^3 (rk4) here; the bound is 3x that
    [("euler", 1, 1e-2), ("rk4", 4, 2e-7)],
)
def test_unforced_ur5_conserves_energy_to_its_integrators_order(
    integrator: str, order: int, bound: float
) -> None:
    """200 and 400 steps of the falling UR5 (its kinetic energy reaches ~60 J): the
    energy error is small at 1 ms and halves (euler) or falls 16-fold (rk4) with dt."""
    coarse, _ = fall(integrator, 2e-3)
    fine, kinetic = fall(integrator, 1e-3)
    assert kinetic > 50.0
    assert fine / kinetic < bound
    ratio = coarse / fine
    assert 2**order * 0.8 < ratio < 2**order * 1.25, ratio


def test_a_step_integrates_minv_of_tau_minus_h() -> None:
    """One step of each integrator equals the same scheme written with numpy's solve of
    M qdd = tau - h (crba, nonLinearEffects), at random states and torques."""
    model = ur5()
    data = model.createData()
    rng = np.random.default_rng(5)

    def qdd(q, v, tau):
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        return np.linalg.solve(M, tau - pin.nonLinearEffects(model, data, q, v))

    dt = 2e-3
    for _ in range(5):
        q = pin.randomConfiguration(model, -np.pi * np.ones(6), np.pi * np.ones(6))
        v, tau = rng.uniform(-2, 2, 6), rng.uniform(-30, 30, 6)
        v1 = v + dt * qdd(q, v, tau)
        euler = FixedBasePlant(model, dt=dt).step(q, v, tau)
        np.testing.assert_allclose(euler[1], v1, rtol=0, atol=1e-11)
        np.testing.assert_allclose(euler[0], q + dt * v1, rtol=0, atol=1e-13)
        k1 = (v, qdd(q, v, tau))
        k2 = (v + dt / 2 * k1[1], qdd(q + dt / 2 * k1[0], v + dt / 2 * k1[1], tau))
        k3 = (v + dt / 2 * k2[1], qdd(q + dt / 2 * k2[0], v + dt / 2 * k2[1], tau))
        k4 = (v + dt * k3[1], qdd(q + dt * k3[0], v + dt * k3[1], tau))
        rk = [x + dt / 6 * (a[i] + 2 * b[i] + 2 * c[i] + d[i])
              for i, x, a, b, c, d in ((0, q, k1, k2, k3, k4), (1, v, k1, k2, k3, k4))]  # fmt: skip
        rk4 = FixedBasePlant(model, dt=dt, integrator=Integrator.RK4).step(q, v, tau)
        np.testing.assert_allclose(rk4[0], rk[0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(rk4[1], rk[1], rtol=0, atol=1e-11)


def test_damping_dissipates_its_power() -> None:
    """tau = 0, D = 0.8 N m s/rad on every joint: E(T) - E(0) = -int v^T D v dt
    (trapezoid over the rk4 samples, error O(dt^2) ~ 1e-5 of the loss)."""
    plant = FixedBasePlant(ur5(), dt=1e-3, integrator="rk4", damping=0.8)
    q, v = UR5_Q.copy(), np.zeros(6)
    E0, power = plant.energy(q, v), [0.0]
    for _ in range(400):
        q, v = plant.step(q, v, np.zeros(6))
        power.append(0.8 * v @ v)
    power = np.array(power)
    loss = 1e-3 * (power.sum() - 0.5 * (power[0] + power[-1]))  # trapezoid
    assert loss > 1.0
    assert plant.energy(q, v) - E0 == pytest.approx(-loss, rel=1e-4)


def test_fixed_base_bad_input() -> None:
    model = ur5()
    plant = FixedBasePlant(model)
    q, v = UR5_Q.copy(), np.zeros(6)
    for name, args in (("tau", (q, v, [0, 0, np.nan, 0, 0, 0])), ("v", (q, [np.inf] * 6, v)),
                       ("q", ([0, 0, 0, 0, 0, -np.inf], v, v))):  # fmt: skip
        with pytest.raises(NonFiniteError, match=rf"^{name} must be finite, got .* at index"):
            plant.step(*args)
    with pytest.raises(ShapeError, match=r"tau must have shape \(6,\), got \(5,\)"):
        plant.step(q, v, np.zeros(5))
    with pytest.raises(InvalidParameterError, match=r"dt must be > 0 \[s\], got 0"):
        FixedBasePlant(model, dt=0)
    with pytest.raises(InvalidParameterError, match="dt must be finite"):
        FixedBasePlant(model, dt=float("nan"))
    with pytest.raises(UnknownNameError, match=r"unknown integrator 'rk5' .*euler, rk4"):
        FixedBasePlant(model, integrator="rk5")
    with pytest.raises(InvalidParameterError, match="damping must be >= 0"):
        FixedBasePlant(model, damping=-1.0)
    with pytest.raises(UnsupportedModelError, match="free flyer: use FloatingBasePlant"):
        FixedBasePlant(talos()[0])
    with pytest.raises(InvalidParameterError, match="pinocchio Model"):
        FixedBasePlant("ur5")


# ---------------------------------------------------------------- floating base


def world_wrenches(plant: FloatingBasePlant, q: np.ndarray, force, torque):
    """Each contact's wrench as a pin.Force in world axes at the world origin, from the
    frame's placement at q (pinocchio's SE3 action, not the plant's formulas)."""
    model = plant.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return [data.oMf[model.getFrameId(name)].act(pin.Force(f, t))
            for name, f, t in zip(plant.frames, force, torque, strict=True)]  # fmt: skip


def pressure_centre(oMf: pin.SE3, world: pin.Force) -> np.ndarray:
    """The point of the sole plane (through the frame, normal z_f) where the world
    wrench's moment is along z_f, in the sole's (x, y) [m]: p = o + s, s in the plane,
    tau_O - p x f parallel to n."""
    n, o = oMf.rotation[:, 2], oMf.translation
    f, tau_o = world.linear, world.angular
    tau_at_o = tau_o - np.cross(o, f)  # moment about the frame's origin
    s = np.cross(n, tau_at_o) / (n @ f)  # s x f = tau_at_o - (tau.n) n, s.n = 0
    return (oMf.rotation.T @ s)[:2]


def test_talos_stands_on_the_torques_of_a_static_solve() -> None:
    """0.5 s under the static torques: the feet stay to 1e-6 m, the contact forces sum
    to m g (1e-6 relative) and carry no moment about the CoM, they equal the static
    solve's wrenches, and the dynamics residual is round-off."""
    model, q0, tau, wrenches = talos()
    plant = talos_plant()
    run = plant.run(q0, np.zeros(model.nv), tau, 0.5)
    assert run.outcome is Outcome.OK and len(run.t) == 501
    assert run.slip.max() < 1e-6 and run.slip_angle.max() < 1e-6
    assert np.abs(plant.slip(run.q[-1])).max() < 1e-6
    assert run.residual.max() < 1e-9
    np.testing.assert_allclose(run.force[0], wrenches[:, :3], rtol=0, atol=1e-6)
    np.testing.assert_allclose(run.torque[0], wrenches[:, 3:], rtol=0, atol=1e-6)
    mg = pin.computeTotalMass(model) * -np.array(model.gravity.linear)
    data = model.createData()
    for k in (0, 250, 499):
        world = world_wrenches(plant, run.q[k], run.force[k], run.torque[k])
        total = world[0] + world[1]
        np.testing.assert_allclose(total.linear, mg, rtol=0, atol=1e-6 * mg[2])
        com = pin.centerOfMass(model, data, run.q[k])
        moment = total.angular - np.cross(com, total.linear)  # about the CoM
        np.testing.assert_allclose(moment, 0.0, atol=1e-6 * mg[2] * 0.1)


def wave(model: pin.Model, q0: np.ndarray, tau0: np.ndarray):
    """Torques that wave Talos's arms (0.3 rad at 1 Hz, five joints) by a joint PD at
    30 rad/s (gains scaled by M's diagonal) about half sitting, plus the static torques."""
    M = pin.crba(model, model.createData(), q0)
    inertia = np.diag(M)[6:].copy()
    amp = np.zeros(model.nv - 6)
    for name in ("arm_left_1_joint", "arm_left_2_joint", "arm_left_4_joint",
                 "arm_right_1_joint", "arm_right_4_joint"):  # fmt: skip
        amp[model.joints[model.getJointId(name)].idx_v - 6] = 0.3
    w = 30.0

    def torques(t, q, v):
        qd = q0[7:] + amp * np.sin(2 * np.pi * t)
        return tau0 + inertia * (w * w * (qd - q[7:]) - 2 * w * v[6:])

    return torques


def test_baumgarte_keeps_the_feet_of_a_moving_robot() -> None:
    """Waving arms (the base sways at up to ~0.4 m/s): the default corrector holds the
    soles to < 1e-6 m; without it Euler's drift moves them several times more. The
    CoP, friction and CoP ratios equal their definitions computed independently (world
    wrench, pressure centre of the sole plane) at every step."""
    model, q0, tau0, _ = talos()
    held = talos_plant().run(q0, np.zeros(model.nv), wave(model, q0, tau0), 0.5)
    free = talos_plant(baumgarte=(0.0, 0.0)).run(q0, np.zeros(model.nv), wave(model, q0, tau0), 0.5)
    assert held.outcome is Outcome.OK and free.outcome is Outcome.OK
    assert np.abs(held.v[:, :3]).max() > 0.05  # the base moves
    assert held.slip.max() < 1e-6 < free.slip.max()
    assert free.slip.max() > 4 * held.slip.max()
    assert held.residual.max() < 1e-9
    plant = talos_plant()
    plant.establish(q0)
    data = model.createData()
    cops = []
    for k in range(0, 500, 25):
        pin.framesForwardKinematics(model, data, held.q[k])
        world = world_wrenches(plant, held.q[k], held.force[k], held.torque[k])
        for i, name in enumerate(TALOS_SOLES):
            cop = pressure_centre(data.oMf[model.getFrameId(name)], world[i])
            np.testing.assert_allclose(held.cop[k, i], cop, rtol=0, atol=1e-12)
            cops.append(cop)
            f = held.force[k, i]
            assert held.friction_ratio[k, i] == pytest.approx(np.hypot(f[0], f[1]) / (0.7 * f[2]))
            ratio = max(abs(cop[0]) / 0.1, abs(cop[1]) / 0.065)
            assert held.cop_ratio[k, i] == pytest.approx(ratio)
    assert np.ptp(np.array(cops), axis=0).min() > 1e-3  # the CoPs moved


def test_free_flight_falls_at_g() -> None:
    """No contact: one step from rest gives every body the acceleration g (the base's
    linear acceleration in its axes is R^T g, no joint moves)."""
    model, q0, _, _ = talos()
    plant = FloatingBasePlant(model, [])
    plant.establish(q0)
    res = plant.step(q0, np.zeros(model.nv), np.zeros(model.nv - 6))
    assert res.outcome is Outcome.OK and res.contacts == ()
    R = pin.Quaternion(q0[6], *q0[3:6]).toRotationMatrix()
    np.testing.assert_allclose(res.a[:3], R.T @ model.gravity.linear, atol=1e-9)
    np.testing.assert_allclose(res.a[3:], 0.0, atol=1e-9)


def test_floating_base_damping_opposes_the_joint_rates() -> None:
    """S tau - D v: the base gets no torque, each joint tau_j - d v_j (damping d)."""
    model = talos()[0]
    plant = FloatingBasePlant(model, [], damping=2.0)
    rng = np.random.default_rng(4)
    v, tau = rng.normal(size=model.nv), rng.normal(size=model.nv - 6)
    u = plant.generalized_torque(v, tau)
    np.testing.assert_array_equal(u[:6], 0.0)
    np.testing.assert_allclose(u[6:], tau - 2.0 * v[6:], rtol=1e-15)
    assert np.dot(u[6:] - tau, v[6:]) < 0.0  # it takes power


def flipped_gravity() -> pin.Model:
    model = pin.Model(talos()[0])
    model.gravity = pin.Motion(-talos()[0].gravity.vector)
    return model


@pytest.mark.parametrize(
    ("case", "outcome", "first"),
    [
        ("no torque", Outcome.TIPPING, False),  # the knees buckle, the CoP reaches an edge
        ("30x torques", Outcome.SLIPPING, False),  # a hard kick: the feet would slide
        ("mu 0.001", Outcome.SLIPPING, True),  # the stance's 1-3 N of lateral force
        ("sole 5 mm", Outcome.TIPPING, True),  # the CoPs, 6 mm off centre, leave it
        ("gravity up", Outcome.CONTACT_LOST, True),  # the soles would have to pull
        ("residual tol 1e-30", Outcome.DIVERGED, True),  # round-off counts as failure
        ("torques 1e308", Outcome.DIVERGED, True),  # accelerations overflow
    ],
)
def test_planted_outcomes_stop_the_run_before_integrating(case, outcome, first) -> None:
    """Each planted cause gives its outcome; the run stops at the refused step with the
    state before it (finite: never NaN) and that step's report."""
    model, q0, tau0, _ = talos()
    plant, tau = talos_plant(), tau0
    if case == "no torque":
        tau = np.zeros_like(tau0)
    elif case == "30x torques":
        tau = 30.0 * tau0
    elif case == "mu 0.001":
        plant = talos_plant(sole=(0.2, 0.13, 1e-3))
    elif case == "sole 5 mm":
        plant = talos_plant(sole=(0.005, 0.005, 0.7))
    elif case == "gravity up":
        plant, tau = talos_plant(flipped_gravity()), -tau0
    elif case == "residual tol 1e-30":
        plant = talos_plant(residual_tol=1e-30)
    else:
        tau = np.full_like(tau0, 1e308)
    run = plant.run(q0, np.zeros(model.nv), tau, 0.5)
    assert run.outcome is outcome
    assert (len(run.t) == 1) == first and len(run.t) < 501
    assert len(run.tau) == len(run.t)  # the refused step's torques and report
    assert np.isfinite(run.q).all() and np.isfinite(run.v).all()
    res = plant.step(run.q[-1], run.v[-1], run.tau[-1])  # the refused step, again
    assert res.outcome is outcome
    np.testing.assert_array_equal(res.q, run.q[-1])
    np.testing.assert_array_equal(res.v, run.v[-1])
    last = {"force": run.force[-1, :, 2], "cop": run.cop_ratio[-1], "mu": run.friction_ratio[-1]}
    if outcome is Outcome.CONTACT_LOST:
        assert (last["force"] <= 0).any()
    elif outcome is Outcome.TIPPING:
        assert (last["cop"] > 1).any()
    elif outcome is Outcome.SLIPPING:
        assert (last["mu"] > 1).any() and (last["cop"] <= 1).all()


def test_floating_base_bad_input() -> None:
    model, q0, tau0, _ = talos()
    v0 = np.zeros(model.nv)
    with pytest.raises(UnknownNameError, match="unknown frame 'left_sole_lnk' "
                       r"\(did you mean 'left_sole_link'"):  # fmt: skip
        FloatingBasePlant(model, [SurfaceContact("left_sole_lnk", *SOLE)])
    for i, key in enumerate(("length", "width", "mu")):
        for bad in (0.0, -0.1, float("nan")):
            sole = list(SOLE)
            sole[i] = bad
            with pytest.raises(InvalidParameterError, match=f"'left_sole_link': {key} must be"):
                SurfaceContact("left_sole_link", *sole)
    with pytest.raises(InvalidParameterError, match=r"dt must be > 0 \[s\], got -0.001"):
        talos_plant(dt=-1e-3)
    with pytest.raises(InvalidParameterError, match=r"baumgarte gains .* must be >= 0"):
        talos_plant(baumgarte=(-1.0, 0.0))
    with pytest.raises(InvalidParameterError, match="distinct"):
        FloatingBasePlant(model, [SurfaceContact("left_sole_link", *SOLE)] * 2)
    with pytest.raises(InvalidParameterError, match="sequence of SurfaceContact"):
        FloatingBasePlant(model, SurfaceContact("left_sole_link", *SOLE))
    with pytest.raises(UnsupportedModelError, match=r"free-flyer root joint.*FixedBasePlant"):
        FloatingBasePlant(ur5(), [])
    plant = talos_plant()
    with pytest.raises(SimulationError, match=r"call establish\(q\)"):
        plant.step(q0, v0, tau0)
    plant.establish(q0)
    bad_tau = tau0.copy()
    bad_tau[4] = np.nan
    with pytest.raises(NonFiniteError, match="tau must be finite, got nan at index 4"):
        plant.step(q0, v0, bad_tau)
    with pytest.raises(NonFiniteError, match="v must be finite"):
        plant.step(q0, np.full(model.nv, np.inf), tau0)
    with pytest.raises(ShapeError, match=r"tau must have shape \(32,\), got \(38,\)"):
        plant.step(q0, v0, np.zeros(38))
    q = q0.copy()
    q[3:7] = (0.0, 0.0, 0.0, 2.0)
    with pytest.raises(InvalidParameterError, match=r"base quaternion .* unit norm"):
        plant.step(q, v0, tau0)
    with pytest.raises(InvalidParameterError, match=r"duration must be > 0 \[s\]"):
        plant.run(q0, v0, tau0, 0.0)
    assert issubclass(NonFiniteError, WbcError)


# ---------------------------------------------------------------- one light body


def box(mass: float = 0.05, dx: float = 0.02) -> pin.Model:
    """A single free-flyer body of `mass` [kg], its CoM dx [m] ahead of a frame "sole"
    3 cm below the joint (a 10 x 6 cm sole in the tests)."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(j, pin.Inertia(mass, np.array([dx, 0.0, 0.0]), 1e-4 * np.eye(3)),
                            pin.SE3.Identity())  # fmt: skip
    sole = pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.03]))
    model.addFrame(pin.Frame("sole", j, 0, sole, pin.FrameType.OP_FRAME))
    return model


BOX_Q = np.array([0.0, 0.0, 0.03, 0.0, 0.0, 0.0, 1.0])  # the sole at z = 0, level


def box_plant(model: pin.Model | None = None, **kwargs) -> FloatingBasePlant:
    model = box() if model is None else model
    return FloatingBasePlant(model, [SurfaceContact("sole", 0.1, 0.06, mu=0.5)], **kwargs)


def test_a_50_g_box_stands_with_its_cop_under_its_com() -> None:
    """A body of one free flyer and no actuated joint (the root is its only joint): the
    sole carries m g, well below 1 N, at the point under the CoM; the run's times,
    frames and reports follow the steps."""
    model = box()
    plant = box_plant(model)
    mg = 0.05 * np.linalg.norm(model.gravity.linear)
    run = plant.run(BOX_Q, np.zeros(6), [], 5e-3)
    assert run.outcome is Outcome.OK and run.frames == ("sole",)
    np.testing.assert_allclose(run.t, 1e-3 * np.arange(6), rtol=0, atol=1e-15)
    np.testing.assert_allclose(run.force[:, 0], np.tile([0.0, 0.0, mg], (5, 1)), atol=1e-12)
    np.testing.assert_allclose(run.cop[:, 0], np.tile([0.02, 0.0], (5, 1)), atol=1e-12)
    np.testing.assert_allclose(run.cop_ratio[:, 0], 0.02 / 0.05, rtol=1e-12)
    assert run.friction_ratio.max() < 1e-12 and run.slip.max() < 1e-12
    assert len(plant.run(BOX_Q, np.zeros(6), [], 1e-3).t) == 2  # a duration of one step
    res = plant.step(BOX_Q, np.zeros(6), [])
    assert res.outcome is Outcome.OK and [r.frame for r in res.contacts] == ["sole"]
    assert res.contacts[0].normal_force == pytest.approx(mg, rel=1e-12)
    with pytest.raises(UnsupportedModelError, match="free flyer"):
        FixedBasePlant(model)


def test_the_diverged_threshold_is_relative_to_one_or_the_largest_term() -> None:
    """residual_tol scales with max(1, |M a|, |h|, |u|, |J^T f|): on the 50 g box every
    term is below 1 (|h| = m g = 0.49 N), so a tolerance just above the step's residual
    r passes and one just below fails."""
    model = box()
    h = pin.nonLinearEffects(model, model.createData(), BOX_Q, np.zeros(6))
    assert 0.4 < np.abs(h).max() < 0.5
    plant = box_plant(model)
    plant.establish(BOX_Q)
    r = plant.step(BOX_Q, np.zeros(6), []).residual
    assert 0.0 < r < 1e-15  # round-off
    u = plant.generalized_torque(np.zeros(6), np.zeros(0))
    res = plant.step(BOX_Q, np.zeros(6), [])
    lam = np.concatenate((res.contacts[0].force, res.contacts[0].torque))[None]
    assert plant._residual(BOX_Q, np.zeros(6), u, res.a, lam)[1] == 1.0  # the floor
    for tol, outcome in ((r / 0.7, Outcome.OK), (r / 1.5, Outcome.DIVERGED)):
        strict = box_plant(model, residual_tol=tol)
        strict.establish(BOX_Q)
        assert strict.step(BOX_Q, np.zeros(6), []).outcome is outcome


def test_slip_is_the_distance_and_angle_from_the_established_sole() -> None:
    """Shifted by 1 cm along x and turned by 0.02 rad about the vertical through the
    sole: slip() is (nc, 2) = (0.01, 0.02), and a step's report has the same slip."""
    plant = box_plant()
    plant.establish(BOX_Q)
    q = BOX_Q.copy()
    q[0] = 0.01
    q[3:7] = pin.Quaternion(pin.exp3(np.array([0.0, 0.0, 0.02]))).coeffs()
    slip = plant.slip(q)
    assert slip.shape == (1, 2)
    np.testing.assert_allclose(slip, [[0.01, 0.02]], rtol=1e-12)
    report = plant.step(q, np.zeros(6), []).contacts[0]
    assert (report.slip, report.slip_angle) == pytest.approx((0.01, 0.02), rel=1e-12)


def test_a_refused_step_reports_its_accelerations_and_the_start_state_as_floats() -> None:
    """The CoM 8 cm ahead on a 10 cm sole: TIPPING. The step's a and contact wrench
    satisfy M a + h = J^T f (pinocchio's crba, nonLinearEffects, LOCAL Jacobian), its
    residual is reported, and the start state comes back as float arrays even when v is
    given as integers."""
    model = box(dx=0.08)
    plant = box_plant(model)
    plant.establish(BOX_Q)
    for v in ([0] * 6, np.zeros(6, dtype=int)):
        res = plant.step(BOX_Q, v, [])
        assert res.outcome is Outcome.TIPPING and res.contacts[0].cop_ratio > 1.0
        assert res.v.dtype == np.float64 and res.q.dtype == np.float64
        np.testing.assert_array_equal(res.v, 0.0)
        np.testing.assert_array_equal(res.q, BOX_Q)
    data = model.createData()
    M = pin.crba(model, data, BOX_Q)
    M = np.triu(M) + np.triu(M, 1).T
    pin.computeJointJacobians(model, data, BOX_Q)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, model.getFrameId("sole"), pin.LOCAL)
    c = res.contacts[0]
    f = np.concatenate((c.force, c.torque))
    h = pin.nonLinearEffects(model, data, BOX_Q, np.zeros(6))
    np.testing.assert_allclose(M @ res.a + h, J.T @ f, rtol=0, atol=1e-12)
    assert 0.0 <= res.residual < 1e-12


def test_an_unloaded_contact_reports_nan_cop_and_infinite_ratios() -> None:
    """Gravity up: the sole would pull (CONTACT_LOST); its report's CoP is a float NaN
    pair, the friction and CoP ratios are inf."""
    model = box()
    model.gravity = pin.Motion(-model.gravity.vector)
    plant = box_plant(model)
    plant.establish(BOX_Q)
    res = plant.step(BOX_Q, np.zeros(6), [])
    c = res.contacts[0]
    assert res.outcome is Outcome.CONTACT_LOST and c.normal_force < 0.0
    assert c.cop.dtype == np.float64 and c.cop.shape == (2,) and np.isnan(c.cop).all()
    assert c.friction_ratio == c.cop_ratio == np.inf


def test_free_flight_run_has_per_contact_arrays_with_no_contact() -> None:
    """No contact: the per-contact arrays keep their trailing shapes with nc = 0."""
    run = FloatingBasePlant(box(), []).run(BOX_Q, np.zeros(6), [], 3e-3)
    assert run.outcome is Outcome.OK and run.frames == ()
    assert run.force.shape == run.torque.shape == (3, 0, 3) and run.cop.shape == (3, 0, 2)
    assert run.slip.shape == run.cop_ratio.shape == (3, 0)
    np.testing.assert_allclose(run.v[-1, :3], 3e-3 * box().gravity.linear, atol=1e-12)


def test_a_finite_step_that_overflows_is_diverged() -> None:
    """Huge finite states whose step overflows only the position (dt = 1 s, x = v =
    1.7e308): DivergedError on a fixed-base pendulum, DIVERGED with the start state on
    the free box; the velocity stays finite (one joint: no Coriolis term; the box
    translates)."""
    pendulum = pin.Model()
    j = pendulum.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "hinge")
    pendulum.appendBodyToJoint(j, pin.Inertia(1.0, np.array([0.0, 0.0, -0.5]),
                                              0.01 * np.eye(3)), pin.SE3.Identity())  # fmt: skip
    fixed = FixedBasePlant(pendulum, dt=1.0)
    with pytest.raises(DivergedError, match="is not finite"):
        fixed.step([1.7e308], [1.7e308], [0.0])
    assert np.isfinite(fixed.step([0.3], [0.2], [0.0])).all()
    plant = FloatingBasePlant(box(), [], dt=1.0)
    plant.establish(BOX_Q)
    q, v = BOX_Q.copy(), np.zeros(6)
    q[0] = v[0] = 1.7e308
    res = plant.step(q, v, [])
    assert res.outcome is Outcome.DIVERGED and np.isfinite(res.a).all()
    np.testing.assert_array_equal(res.q, q)
    np.testing.assert_array_equal(res.v, v)


def test_non_finite_accelerations_report_an_infinite_residual() -> None:
    """Talos in free flight under torques of 1e308: non-finite accelerations, DIVERGED
    with residual inf (not evaluated)."""
    model, q0, _, _ = talos()
    plant = FloatingBasePlant(model, [])
    plant.establish(q0)
    res = plant.step(q0, np.zeros(model.nv), np.full(model.nv - 6, 1e308))
    assert res.outcome is Outcome.DIVERGED and not np.isfinite(res.a).all()
    assert res.residual == np.inf


def test_plant_defaults_and_refused_contact_arguments() -> None:
    """The documented defaults (dt 1 ms, Euler, no damping; Baumgarte critically damped
    at omega = 0.1 / dt: (1e4 1/s^2, 200 1/s) at 1 ms); a model without joints has no
    root joint; contacts must be a sequence."""
    fixed = FixedBasePlant(ur5())
    assert fixed.dt == 1e-3 and fixed.integrator is Integrator.EULER
    np.testing.assert_array_equal(fixed.damping, np.zeros(6))
    model, _, tau0, _ = talos()
    plant = FloatingBasePlant(model, [])
    np.testing.assert_array_equal(plant.damping, np.zeros(model.nv - 6))
    v = np.random.default_rng(2).normal(size=model.nv)
    np.testing.assert_array_equal(plant.generalized_torque(v, tau0)[6:], tau0)
    assert plant.baumgarte == pytest.approx((1e4, 200.0), rel=1e-12)
    for dt in (2e-3, 5e-4):
        omega = 0.1 / dt
        gains = FloatingBasePlant(model, [], dt=dt).baumgarte
        assert gains == pytest.approx((omega * omega, 2.0 * omega), rel=1e-12)
    with pytest.raises(UnsupportedModelError, match="the model's is none"):
        FloatingBasePlant(pin.Model(), [])
    sole = SurfaceContact("left_sole_link", *SOLE)
    for bad in (None, (s for s in [sole]), {sole}):
        with pytest.raises(InvalidParameterError, match="sequence of SurfaceContact"):
            FloatingBasePlant(model, bad)


def test_run_stores_the_torques_as_floats() -> None:
    """Torques given as a list of integers are stored as floats."""
    model, q0, tau0, _ = talos()
    ints = [round(float(x)) for x in tau0]
    run = talos_plant().run(q0, np.zeros(model.nv), lambda t, q, v: ints, 1e-3)
    assert run.tau.dtype == np.float64
    np.testing.assert_array_equal(run.tau, [ints])
