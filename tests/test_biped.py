"""The 5-link biped model: dynamics, kinematics, URDF, closed chain, impact, relabelling."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from wbc.exceptions import IKError, InvalidParameterError, ShapeError, UnknownNameError
from wbc.sim import biped as B
from wbc.sim.interface import relabel

BIPED = B.Biped()
URDF_BIPED = B.Biped(model=B.load_urdf_model())
RNG_SEED = 20240611
ZERO5 = np.zeros(5)
POINTS = ("hip", "swing_foot", "trunk_tip", "stance_knee_frame", "swing_knee_frame")


def random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A walking-like configuration (knees on their branches) and random rates."""
    q = B.STANDING + rng.uniform(-0.6, 0.6, 5)
    q[1] = rng.uniform(0.1, 1.5)
    q[3] = -rng.uniform(0.1, 1.5)
    return q, rng.normal(scale=2.0, size=5)


def states(n: int = 8):
    rng = np.random.default_rng(RNG_SEED)
    return [random_state(rng) for _ in range(n)]


def double_support_state(rng: np.random.Generator, z: float = 0.0):
    """A consistent double-support (q, v): front foot on z (0: level), v = Gamma qda."""
    for _ in range(100):
        q, v = random_state(rng)
        hip = BIPED.hip(q)
        if hip[1] < 0.5 + max(z, 0.0):
            continue
        foot = np.array([hip[0] + rng.uniform(-0.3, 0.4), z])
        try:
            q = BIPED.front_leg_ik(q, foot)
        except IKError:
            continue
        if q[3] > -0.1:  # keep clear of the straight-knee singularity
            continue
        gamma, _ = BIPED.closed_chain(q, v)
        return q, gamma @ v[[0, 1, 4]]
    raise AssertionError("no double-support state found")


def fd_jacobian(f, q: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = [(f(q + eps * e) - f(q - eps * e)) / (2 * eps) for e in np.eye(5)]
    return np.array(cols).T


# ------------------------------------------------------------------------ dynamics


@pytest.mark.parametrize(("q", "v"), states())
def test_mass_matrix_is_symmetric_positive_definite(q, v):
    m = BIPED.mass_matrix(q)
    np.testing.assert_allclose(m, m.T, rtol=0, atol=1e-12)
    assert np.linalg.eigvalsh(m).min() > 1e-4
    assert BIPED.kinetic_energy(q, v) == pytest.approx(0.5 * v @ m @ v, rel=1e-12)


@pytest.mark.parametrize(("q", "v"), states(4))
def test_nonlinear_effects_split_into_coriolis_and_gravity(q, v):
    h = BIPED.nonlinear_effects(q, v)
    g = BIPED.gravity_torque(q)
    # at zero rates only gravity is left; the Coriolis part is quadratic in v
    np.testing.assert_allclose(BIPED.nonlinear_effects(q, np.zeros(5)), g, atol=1e-12)
    np.testing.assert_allclose(BIPED.nonlinear_effects(q, 2 * v) - g, 4 * (h - g), atol=1e-9)


def test_potential_energy_is_m_g_com_height():
    q, _ = states(1)[0]
    m = B.BipedParams().total_mass
    assert BIPED.potential_energy(q) == pytest.approx(m * 9.81 * BIPED.com(q)[1], rel=1e-13)
    assert BIPED.mass == pytest.approx(m)


def test_standing_geometry():
    """STANDING is upright: hip straight above the stance foot at leg length."""
    p = B.BipedParams()
    np.testing.assert_allclose(
        BIPED.hip(B.STANDING), [0, p.shank_length + p.thigh_length], atol=1e-15
    )
    np.testing.assert_allclose(BIPED.swing_foot(B.STANDING), [0, 0], atol=1e-15)
    assert B.trunk_angle(B.STANDING) == pytest.approx(math.pi / 2)


# ------------------------------------------------------------------------ URDF


def test_shipped_urdf_is_generated_from_the_defaults(tmp_path, monkeypatch):
    shipped = Path(B.__file__).parent / B.URDF_PATH
    assert shipped.read_text() == B.to_urdf(B.BipedParams())
    # the defaults of load_urdf_model and write_urdf are that file (built here, not at import)
    model = B.load_urdf_model()
    assert model.name == B.build_model().name == "biped5"
    assert {f.name for f in model.frames} >= set(B.FRAMES)
    from wbc.sim import biped_model

    target = tmp_path / "shipped.urdf"
    monkeypatch.setattr(biped_model, "_shipped_urdf", lambda: target)
    assert B.write_urdf() == target and target.read_text() == shipped.read_text()


@pytest.mark.parametrize(("q", "v"), states())
def test_urdf_model_matches_code_model(q, v):
    a, b = BIPED, URDF_BIPED
    np.testing.assert_allclose(b.mass_matrix(q), a.mass_matrix(q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.nonlinear_effects(q, v), a.nonlinear_effects(q, v), atol=1e-11)
    np.testing.assert_allclose(b.com(q), a.com(q), atol=1e-14)
    np.testing.assert_allclose(b.com_jacobian(q), a.com_jacobian(q), atol=1e-14)
    for frame in POINTS:
        np.testing.assert_allclose(
            b.point_jacobian(frame, q), a.point_jacobian(frame, q), atol=1e-14
        )


def test_urdf_of_other_parameters(tmp_path):
    params = B.BipedParams(trunk_mass=50.0, shank_length=0.5, com_ratio=0.4, thigh_inertia=0.02)
    path = tmp_path / "robot.urdf"
    B.write_urdf(path, params)
    a, b = B.Biped(params), B.Biped(params, model=B.load_urdf_model(path))
    q, v = states(1)[0]
    np.testing.assert_allclose(b.mass_matrix(q), a.mass_matrix(q), atol=1e-12)
    np.testing.assert_allclose(b.nonlinear_effects(q, v), a.nonlinear_effects(q, v), atol=1e-11)


# ------------------------------------------------------------------------ kinematics


@pytest.mark.parametrize(("q", "v"), states(4))
def test_jacobians_match_finite_differences(q, v):
    np.testing.assert_allclose(BIPED.com_jacobian(q), fd_jacobian(BIPED.com, q), atol=1e-8)
    np.testing.assert_allclose(BIPED.hip_jacobian(q), fd_jacobian(BIPED.hip, q), atol=1e-8)
    np.testing.assert_allclose(
        BIPED.swing_foot_jacobian(q), fd_jacobian(BIPED.swing_foot, q), atol=1e-8
    )
    tip = fd_jacobian(lambda x: BIPED.point("trunk_tip", x), q)
    np.testing.assert_allclose(BIPED.point_jacobian("trunk_tip", q), tip, atol=1e-8)
    np.testing.assert_allclose(
        BIPED.point_velocity("swing_foot", q, v), BIPED.swing_foot_jacobian(q) @ v
    )
    np.testing.assert_allclose(BIPED.com_velocity(q, v), BIPED.com_jacobian(q) @ v, atol=1e-13)


@pytest.mark.parametrize(("q", "v"), states(4))
def test_drifts_match_finite_differences(q, v):
    eps = 1e-6
    for jac, drift in (
        (BIPED.com_jacobian, BIPED.com_drift),
        (BIPED.hip_jacobian, BIPED.hip_drift),
        (BIPED.swing_foot_jacobian, BIPED.swing_foot_drift),
    ):
        fd = (jac(q + eps * v) - jac(q - eps * v)) @ v / (2 * eps)  # d/dt J(q(t)) qd
        np.testing.assert_allclose(drift(q, v), fd, atol=1e-6 * max(1.0, np.abs(fd).max()))


@settings(max_examples=50, deadline=None)
@given(arrays(float, 5, elements=st.floats(-10, 10)))
def test_segment_angles_round_trip(q):
    np.testing.assert_allclose(B.from_segment_angles(B.segment_angles(q)), q, atol=1e-12)
    phi = B.segment_angles(q)
    assert phi[4] == pytest.approx(B.trunk_angle(q))


# ------------------------------------------------------------------------ relabelling

state_seeds = st.integers(0, 2**32 - 1)


@settings(max_examples=60, deadline=None)
@given(state_seeds)
def test_relabel_preserves_com_position_velocity_and_energy(seed):
    """At a take-off the old swing foot is still: v = Gamma qda (eq. (10))."""
    q, v = double_support_state(np.random.default_rng(seed))
    qn, vn = relabel(q, v)
    new_stance = BIPED.swing_foot(q)  # the old swing foot, in the old frame
    np.testing.assert_allclose(new_stance + BIPED.com(qn), BIPED.com(q), atol=1e-12)
    np.testing.assert_allclose(new_stance + BIPED.hip(qn), BIPED.hip(q), atol=1e-12)
    np.testing.assert_allclose(BIPED.com_velocity(qn, vn), BIPED.com_velocity(q, v), atol=1e-11)
    assert BIPED.kinetic_energy(qn, vn) == pytest.approx(
        BIPED.kinetic_energy(q, v), rel=1e-11, abs=1e-12
    )
    turns = (B.trunk_angle(qn) - B.trunk_angle(q)) / (2 * math.pi)  # same angle mod 2 pi
    assert turns == pytest.approx(round(turns), abs=1e-12)
    # the knees stay on their branches and the new swing foot is the old stance foot
    assert qn[1] > 0 > qn[3]
    np.testing.assert_allclose(new_stance + BIPED.swing_foot(qn), [0, 0], atol=1e-12)


def test_fast_entry_points_compute_the_checked_ones_bitwise():
    """`Biped.fast` skips the checks and copies of the `Biped` methods, nothing else."""
    q, v = random_state(np.random.default_rng(RNG_SEED))
    fast, ids = BIPED.fast, BIPED.frame_ids
    tau = np.linspace(-20.0, 20.0, 5)
    for frame in POINTS:
        np.testing.assert_array_equal(fast.point(ids[frame], q), BIPED.point(frame, q))
        np.testing.assert_array_equal(
            fast.point_jacobian(ids[frame], q), BIPED.point_jacobian(frame, q)
        )
        np.testing.assert_array_equal(fast.drift(ids[frame], q, v), BIPED.point_drift(frame, q, v))
    assert fast.kinetic_energy(q, v) == BIPED.kinetic_energy(q, v)
    np.testing.assert_array_equal(fast.aba(q, v, tau), BIPED.forward_dynamics(q, v, tau))
    for a, b in zip(fast.impact(q, v), BIPED.impact(q, v), strict=True):
        np.testing.assert_array_equal(a, b)
    foot = BIPED.swing_foot(q) + np.array([0.05, -0.02])
    qf = q.copy()
    fast.front_leg_ik(qf, float(foot[0]), float(foot[1]))
    np.testing.assert_array_equal(qf, BIPED.front_leg_ik(q, foot))
    vc = v.copy()
    fast.chain_velocity(qf, vc)  # the chain's rates, eq. (9), in place
    for method in B.DS_METHODS:
        got = fast.closed_chain_dynamics(qf, vc.copy(), tau, method)
        for a, b in zip(got, BIPED.closed_chain_dynamics(qf, vc, tau, method), strict=True):
            np.testing.assert_array_equal(a, b)


# ------------------------------------------------------------------------ impact, eq. (5)-(6)


@settings(max_examples=80, deadline=None)
@given(state_seeds, arrays(float, 5, elements=st.floats(-5, 5)))
def test_impact_stops_the_foot_and_loses_eq6_energy(seed, v_minus):
    q, _ = random_state(np.random.default_rng(seed))
    v_plus, impulse, delta_e = BIPED.impact(q, v_minus)
    jc = BIPED.swing_foot_jacobian(q)
    np.testing.assert_allclose(jc @ v_plus, [0, 0], atol=1e-10 * max(1.0, np.abs(v_minus).max()))
    # eq. (6), computed independently: -1/2 u^T (J M^-1 J^T)^-1 u with u = J qd^-
    m = BIPED.mass_matrix(q)
    u = jc @ v_minus
    eq6 = -0.5 * u @ np.linalg.solve(jc @ np.linalg.solve(m, jc.T), u)
    ke_minus, ke_plus = BIPED.kinetic_energy(q, v_minus), BIPED.kinetic_energy(q, v_plus)
    scale = max(ke_minus, 1e-12)
    assert abs(delta_e - eq6) <= 1e-9 * scale
    assert abs((ke_plus - ke_minus) - eq6) <= 1e-9 * scale
    assert ke_plus <= ke_minus * (1 + 1e-12) + 1e-15  # kinetic energy never grows
    # eq. (3): the momentum jump is J^T lambda
    np.testing.assert_allclose(
        m @ (v_plus - v_minus), jc.T @ impulse, atol=1e-9 * (1 + abs(u).max())
    )


# ------------------------------------------------------------------------ closed chain


@pytest.mark.parametrize("seed", range(6))
def test_gamma_and_kkt_give_the_same_accelerations_and_forces(seed):
    rng = np.random.default_rng(seed)
    q, v = double_support_state(rng)
    tau = rng.normal(scale=50.0, size=5)
    loads = (B.PointForce("trunk_tip", rng.normal(scale=100.0, size=2)),)
    for kw in ({}, {"loads": loads}):
        a_g, l_g = BIPED.closed_chain_dynamics(q, v, tau, "gamma", **kw)
        a_k, l_k = BIPED.closed_chain_dynamics(q, v, tau, "kkt", **kw)
        np.testing.assert_allclose(a_g, a_k, rtol=0, atol=1e-9 * max(1.0, np.abs(a_k).max()))
        np.testing.assert_allclose(l_g, l_k, rtol=0, atol=1e-9 * max(1.0, np.abs(l_k).max()))
        # the foot does not accelerate (eq. (7) differentiated) and eq. (2) holds with J^T lambda
        jc = BIPED.swing_foot_jacobian(q)
        np.testing.assert_allclose(jc @ a_g + BIPED.swing_foot_drift(q, v), [0, 0], atol=1e-9)
        # eq. (2) with J_c^T lambda and the load's J_p^T f (both methods read the loads)
        lhs = BIPED.mass_matrix(q) @ a_g + BIPED.nonlinear_effects(q, v)
        push = BIPED.point_jacobian("trunk_tip", q).T @ loads[0].force if kw else 0.0
        np.testing.assert_allclose(lhs, tau + jc.T @ l_g + push, atol=1e-8)


@pytest.mark.parametrize("z", [0.12, -0.08])
def test_closed_chain_with_the_front_foot_on_a_step(z):
    """On level feet rotating q1 moves the front foot straight up (J_c[x, q1] = 0), so
    the terms of Gamma with J_c[x, q1] are tested here, with the front foot on a step."""
    rng = np.random.default_rng(3)
    for _ in range(3):
        q, v = double_support_state(rng, z)
        jc = BIPED.swing_foot_jacobian(q)
        assert abs(jc[0, 0]) > 0.05
        gamma, gd = BIPED.closed_chain(q, v)
        np.testing.assert_allclose(jc @ gamma, np.zeros((2, 3)), atol=1e-12)
        np.testing.assert_allclose(gamma[[0, 1, 4]], np.eye(3), atol=0)
        np.testing.assert_allclose(jc @ gd + BIPED.swing_foot_drift(q, v), 0.0, atol=1e-9)
        tau = rng.normal(scale=50.0, size=5)
        a_g, l_g = BIPED.closed_chain_dynamics(q, v, tau, "gamma")
        a_k, l_k = BIPED.closed_chain_dynamics(q, v, tau, "kkt")
        np.testing.assert_allclose(a_g, a_k, atol=1e-9 * max(1.0, np.abs(a_k).max()))
        np.testing.assert_allclose(l_g, l_k, atol=1e-9 * max(1.0, np.abs(l_k).max()))


def test_straight_front_knee_gives_nan_not_an_exception():
    """At an exactly straight front knee (det J_34 = 0) the chain has no solution: the
    rates, Gamma and the gamma dynamics are NaN (the plant's guards see it), no raise."""
    q = np.array([1.2, 0.3, 2.9, 0.0, 0.1])
    gamma, gd = BIPED.closed_chain(q, np.ones(5))
    assert np.isnan(gamma[2:4, :2]).all() and np.isnan(gd[2:4]).all()
    qdd, lam = BIPED.closed_chain_dynamics(q, ZERO5, np.ones(5), "gamma")
    assert np.isnan(qdd).all() and np.isnan(lam).all()


def test_the_eq7_check_is_relative_to_the_rates():
    """`closed_chain_dynamics` accepts J_c v up to 1e-8 max(1, |v|_inf): absolute for
    slow rates, relative for fast ones."""
    q, v = double_support_state(np.random.default_rng(1))
    jc = BIPED.swing_foot_jacobian(q)
    drift = np.linalg.pinv(jc) @ np.array([1.0, 0.0])  # moves the foot forward at 1 m/s
    slow = 0.5 * v / np.abs(v).max()
    BIPED.closed_chain_dynamics(q, slow + 0.5e-8 * drift, ZERO5)
    with pytest.raises(InvalidParameterError, match="J_c v = 0"):
        BIPED.closed_chain_dynamics(q, slow + 1.5e-8 * drift, ZERO5)
    fast = 20.0 * v / np.abs(v).max()
    BIPED.closed_chain_dynamics(q, fast + 1e-7 * drift, ZERO5)  # < 1e-8 * 20
    with pytest.raises(InvalidParameterError, match="J_c v = 0"):
        BIPED.closed_chain_dynamics(q, fast + 3e-7 * drift, ZERO5)


@pytest.mark.parametrize("seed", range(4))
def test_gamma_and_its_derivative(seed):
    q, v = double_support_state(np.random.default_rng(seed))
    gamma, gd = BIPED.closed_chain(q, v)
    qa_dot = v[[0, 1, 4]]
    np.testing.assert_allclose(gamma @ qa_dot, v, atol=1e-12)
    np.testing.assert_allclose(BIPED.swing_foot_jacobian(q) @ gamma, np.zeros((2, 3)), atol=1e-12)
    eps = 1e-6  # Gammadot qda = d/dt Gamma(q(t)) qda along qd
    fd = (BIPED.closed_chain(q + eps * v, v)[0] - BIPED.closed_chain(q - eps * v, v)[0]) / (2 * eps)
    np.testing.assert_allclose(gd, fd @ qa_dot, atol=1e-6 * max(1.0, np.abs(gd).max()))


def test_front_leg_ik_reaches_the_target_on_the_knee_branch():
    q = B.STANDING + np.array([-0.1, 0.5, -0.2, -0.4, -0.2])
    for foot in ([0.1, 0.0], [-0.3, 0.05], [0.2, 0.2]):
        qn = BIPED.front_leg_ik(q, foot)
        np.testing.assert_allclose(BIPED.swing_foot(qn), foot, atol=1e-14)
        assert qn[3] < 0
        np.testing.assert_array_equal(qn[[0, 1, 4]], q[[0, 1, 4]])
    with pytest.raises(IKError, match=r"out of reach.*cos\(q4\)"):
        BIPED.front_leg_ik(q, [1.5, 0.0])
    # a shank shorter than the thigh cannot reach a foot within 0.18 m of the hip
    short = B.Biped(B.BipedParams(shank_length=0.3))
    with pytest.raises(IKError, match="out of reach"):
        short.front_leg_ik(q, short.hip(q) + np.array([0.0, -0.1]))  # cos(q4) = -1.08
    # just beyond the stretched leg (0.96 m from the hip): cos(q4) = 1.17
    hip, down = BIPED.hip(q), np.array([0.3, -1.0]) / math.hypot(0.3, 1.0)
    BIPED.front_leg_ik(q, hip + 0.95 * down)
    with pytest.raises(IKError, match="out of reach"):
        BIPED.front_leg_ik(q, hip + 1.0 * down)


# ------------------------------------------------------------------------ external forces


@pytest.mark.parametrize("force", [(80.0, 0.0), (0.0, -150.0), (-40.0, 60.0)])
def test_external_force_acts_as_jacobian_transpose(force):
    """A static push: M qdd = J_p^T f, with J_p the world Jacobian of the pushed point."""
    q, _ = states(1)[0]
    f = np.array(force)
    v0, g = np.zeros(5), BIPED.gravity_torque(q)
    m = BIPED.mass_matrix(q)
    qdd = BIPED.forward_dynamics(q, v0, g, loads=(B.PointForce("trunk_tip", force),))
    np.testing.assert_allclose(m @ qdd, BIPED.point_jacobian("trunk_tip", q).T @ f, atol=1e-9)
    # a point off the frame origin: the trunk CoM, hip + offset along the trunk
    off = B.BipedParams().com_ratio * B.BipedParams().trunk_length

    def trunk_com(x):
        th = B.trunk_angle(x)
        return BIPED.hip(x) + off * np.array([math.cos(th), math.sin(th)])

    qdd = BIPED.forward_dynamics(q, v0, g, loads=(B.PointForce("hip", force, (off, 0.0)),))
    np.testing.assert_allclose(m @ qdd, fd_jacobian(trunk_com, q).T @ f, atol=1e-6)
    # a later call with a load on another joint carries nothing over from this one
    qdd = BIPED.forward_dynamics(q, v0, g, loads=(B.PointForce("swing_foot", force),))
    np.testing.assert_allclose(m @ qdd, BIPED.swing_foot_jacobian(q).T @ f, atol=1e-9)


def test_point_force_stores_the_checked_tuples():
    """force and offset are kept as float tuples (the frozen dataclass stays hashable)."""
    p = B.PointForce("hip", np.array([1, 2]), [0.1, 0])
    assert p.force == (1.0, 2.0) and type(p.force) is tuple
    assert p.offset == (0.1, 0.0) and type(p.offset) is tuple
    assert hash(p) == hash(B.PointForce("hip", (1.0, 2.0), (0.1, 0.0)))


# ------------------------------------------------------------------------ input checks


def test_bad_inputs_raise_package_errors():
    with pytest.raises(ShapeError, match=r"q must have shape \(5\), got \(4,\)"):
        BIPED.com(np.zeros(4))
    with pytest.raises(InvalidParameterError, match="finite"):
        BIPED.hip([0, 0, 0, np.nan, 0])
    with pytest.raises(UnknownNameError, match=r"unknown frame 'toe'.*swing_foot"):
        BIPED.point("toe", B.STANDING)
    with pytest.raises(InvalidParameterError, match="trunk_mass must be > 0"):
        B.BipedParams(trunk_mass=-1.0)
    with pytest.raises(InvalidParameterError, match="does not exist"):
        B.load_urdf_model("/nonexistent/robot.urdf")
    q, v = double_support_state(np.random.default_rng(0))
    with pytest.raises(UnknownNameError, match="gamma, kkt"):
        BIPED.closed_chain_dynamics(q, v, np.zeros(5), "lu")
    with pytest.raises(InvalidParameterError, match="J_c v = 0"):
        BIPED.closed_chain_dynamics(q, v + 1.0, np.zeros(5))
    with pytest.raises(InvalidParameterError, match="PointForce"):
        BIPED.forward_dynamics(q, v, np.zeros(5), loads=((1.0, 2.0),))
    with pytest.raises(InvalidParameterError, match="nq = nv = 5"):
        B.Biped(model=pin.buildSampleModelManipulator())
