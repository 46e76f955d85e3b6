"""Tests of the SLIP CoM task, eq. (17), (21), (22), and of the gravity projections of eq. (23)."""

from __future__ import annotations

import numpy as np
import pytest
import taskcheck

from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.model import Contact, RobotModel
from wbc.sim import biped
from wbc.sim.slip import SlipParams, energy_gravity_offset, slip_acceleration, slip_energy
from wbc.tasks import EnergyController, SlipComTask, SwingFootTask, TrunkOrientationTask
from wbc.tasks.slip_com import gravity_projection

ROBOT = RobotModel(
    biped.build_model(), frames=biped.FRAMES, contacts=[Contact("swing_foot", axes=(0, 2))]
)
RNG = np.random.default_rng(7)
WALKING = np.array([np.pi / 2 - 0.1, 0.3, np.pi + 0.2, -0.5, -0.1])


def random_qv(v_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A biped configuration near walking postures (knees bent) and a random velocity."""
    return WALKING + 0.15 * RNG.standard_normal(5), v_scale * RNG.standard_normal(5)


def fd_errors(task, q, v, h=1e-6, **update) -> tuple[float, float]:
    return taskcheck.fd_errors(ROBOT, task, q, v, RNG, h, **update)


@pytest.mark.parametrize("contacts", [(), ("swing_foot",)])
def test_jacobian_and_drift_by_finite_differences(contacts):
    task = SlipComTask()
    for _ in range(5):
        q, v = random_qv()
        err_J, err_bias = fd_errors(task, q, v, contacts=contacts)
        assert err_J < 1e-7 and err_bias < 1e-6


def test_acceleration_is_the_energy_controlled_slip():
    slip = SlipParams()
    energy = EnergyController(k_E=2.0, E_d=900.0)
    task = SlipComTask(slip=slip, energy=energy)
    pure = SlipComTask(slip=slip)
    for contacts in ((), ("swing_foot",)):
        q, v = random_qv()
        state = ROBOT.update(q, v, contacts=contacts)
        x, xd = state.com[[0, 2]], state.com_vel[[0, 2]]
        feet = task.feet(state)
        assert len(feet) == 1 + len(contacts)
        np.testing.assert_allclose(feet[0], 0.0, atol=1e-15)  # the stance foot is the origin
        dg = energy_gravity_offset(slip, xd, slip_energy(slip, x, xd, feet), 900.0, 2.0)
        assert np.linalg.norm(dg) > 1e-3
        acc_ff, force_ff = task.feedforward(state)
        np.testing.assert_allclose(acc_ff, slip_acceleration(slip, x, feet) + dg, atol=1e-12)
        springs = slip.m * (slip_acceleration(slip, x, feet) - [0.0, -slip.g])
        np.testing.assert_allclose(force_ff, springs + slip.m * dg, atol=1e-9)  # eq. (22)
        np.testing.assert_allclose(pure.feedforward(state)[0], slip_acceleration(slip, x, feet))
        eq = task.compute(state)  # no PD: the references are the feed-forward terms
        np.testing.assert_allclose(eq.acc_ref, acc_ff)
        np.testing.assert_allclose(eq.force_ref, force_ff)
        np.testing.assert_allclose(eq.J, state.J_com[[0, 2]])
        np.testing.assert_allclose(eq.bias, state.com_drift[[0, 2]])


def test_feet_from_state_info_override_the_contacts():
    q, v = random_qv()
    feet = [(-0.3, 0.0), (0.4, 0.0)]
    state = ROBOT.update(q, v, info={"slip_feet": feet})
    task = SlipComTask()
    np.testing.assert_allclose(task.feet(state), feet)
    x = state.com[[0, 2]]
    np.testing.assert_allclose(
        task.feedforward(state)[0], slip_acceleration(task.slip, x, feet), atol=1e-12
    )


def test_invalid_arguments_raise():
    with pytest.raises(InvalidParameterError, match="plane"):
        SlipComTask(plane=(0, 0))
    with pytest.raises(InvalidParameterError, match="EnergyController"):
        SlipComTask(energy=2.0)


# ------------------------------------------------- gravity projections, eq. (23)


def _static_setup():
    q, _ = random_qv()
    state = ROBOT.update(q, np.zeros(5))
    swing = SwingFootTask()
    swing.start_swing(state, beta_td=swing.beta(state) - 0.3)
    J_G = state.J_com[[0, 2]]
    MinvJt = state.solve_M(J_G.T)
    NT = np.eye(5) - J_G.T @ np.linalg.solve(J_G @ MinvJt, MinvJt.T)  # eq. (26)
    return state, J_G, NT, swing.residual(state)[1], TrunkOrientationTask().residual(state)[1]


def test_gravity_is_a_pure_com_force():
    for _ in range(3):
        state, J_G, NT, _, _ = _static_setup()
        np.testing.assert_allclose(J_G.T @ [0.0, state.mass * 9.81], state.g, atol=1e-10)
        np.testing.assert_allclose(NT @ state.g, 0.0, atol=1e-10)


def _qdd_under_eq26(state, J_G, NT, J_xi, J_th, mode):
    """Joint accelerations at rest under eq. (26), springs carrying the weight, no PD."""
    g_xi = gravity_projection(state, J_xi, mode, subtree=(2, 3))
    g_th = gravity_projection(state, J_th, mode, subtree=(4,))
    tau = J_G.T @ [0.0, state.mass * 9.81] + NT @ (J_xi.T @ g_xi + J_th.T @ g_th)
    return state.solve_M(tau - state.g)


def test_nullspace_projection_holds_the_robot_with_the_com_task():
    for _ in range(3):
        state, J_G, NT, J_xi, J_th = _static_setup()
        for J in (J_xi, J_th):
            np.testing.assert_allclose(gravity_projection(state, J, "nullspace"), 0.0, atol=1e-9)
        qdd = _qdd_under_eq26(state, J_G, NT, J_xi, J_th, "nullspace")
        np.testing.assert_allclose(qdd, 0.0, atol=1e-9)


def test_nullspace_projection_of_gravity_the_com_rows_do_not_carry():
    """With a CoM task on x alone, N_G^T g keeps the weight: the explicit eq. (26) formula."""
    state, _, _, J_xi, J_th = _static_setup()
    J_G = state.J_com[[0]]
    MinvJt = state.solve_M(J_G.T)
    g_N = state.g - J_G.T @ np.linalg.solve(J_G @ MinvJt, MinvJt.T @ state.g)
    assert np.abs(g_N).max() > 1.0
    for J in (J_xi, J_th):
        MinvJt = state.solve_M(J.T)
        expected = np.linalg.solve(J @ MinvJt, MinvJt.T @ g_N)
        got = gravity_projection(state, J, "nullspace", plane=(0,))
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("mode", ["dynamic", "subtree"])
def test_other_projections_count_gravity_twice_under_eq26(mode):
    state, J_G, NT, J_xi, J_th = _static_setup()
    qdd = _qdd_under_eq26(state, J_G, NT, J_xi, J_th, mode)
    np.testing.assert_allclose(J_G @ qdd, 0.0, atol=1e-9)  # N^T never moves the CoM
    # but the swing foot and the trunk are pushed (> 1 m/s^2 or rad/s^2)
    assert np.linalg.norm(np.concatenate([J_xi @ qdd, J_th @ qdd])) > 1.0


def test_dynamic_projection_holds_a_task_acting_alone():
    state, _, _, J_xi, J_th = _static_setup()
    for J in (J_xi, J_th):
        g_x = gravity_projection(state, J, "dynamic")
        qdd = state.solve_M(J.T @ g_x - state.g)
        np.testing.assert_allclose(J @ qdd, 0.0, atol=1e-9)


def test_subtree_projection_holds_the_swing_leg_with_the_rest_held():
    state, _, _, J_xi, J_th = _static_setup()
    for J, sub in ((J_xi, [2, 3]), (J_th, [4])):
        tau = state.g.copy()  # the proximal joints hold the rest of the robot
        tau[sub] = (J.T @ gravity_projection(state, J, "subtree", subtree=sub))[sub]
        np.testing.assert_allclose(state.solve_M(tau - state.g), 0.0, atol=1e-9)


def test_unknown_projection_raises():
    state, _, _, J_xi, _ = _static_setup()
    with pytest.raises((InvalidParameterError, UnknownNameError), match="'literal'"):
        gravity_projection(state, J_xi, "literal")
    with pytest.raises(UnknownNameError, match="'literal'"):
        SwingFootTask(gravity_projection="literal")
    with pytest.raises(InvalidParameterError, match="subtree"):
        TrunkOrientationTask(gravity_projection="subtree", subtree_joints=())


# ---------------------------------------------------------------- mutation-testing pass


def test_gravity_projection_none_and_per_plane_memo():
    """Kills in gravity_projection: the "none" branch (its name, np.zeros of the wrong
    size) and the memo of the off-plane gravity keyed without the plane."""
    q, v = random_qv()
    state = ROBOT.update(q, v)
    J = state.frame("swing_foot").J[[0, 2]]
    np.testing.assert_array_equal(gravity_projection(state, J, "none"), np.zeros(2))
    np.testing.assert_allclose(gravity_projection(state, J, "nullspace"), 0.0, atol=1e-9)
    only_x = gravity_projection(state, J, "nullspace", plane=(0,))  # same State, other rows
    fresh = gravity_projection(ROBOT.update(q, v), J, "nullspace", plane=(0,))
    np.testing.assert_allclose(only_x, fresh)
    assert np.abs(fresh).max() > 1e-3


def test_slip_com_task_name_params_and_plane():
    """Kills in SlipComTask: the default name, given SlipParams ignored (`... and False`),
    and residual using the default plane."""
    q, v = random_qv()
    state = ROBOT.update(q, v)
    assert SlipComTask().name == "slip_com"
    params = SlipParams(k=12345.0)
    assert SlipComTask(slip=params).slip is params
    x, J, _ = SlipComTask(plane=(2, 0)).residual(state)
    np.testing.assert_allclose(x, state.com[[2, 0]])
    np.testing.assert_allclose(J, state.J_com[[2, 0]])


def test_plane_rows_index_the_given_axes():
    """plane_rows gives the rows of the axes in their order, as a slice when it can.
    Kills the mutants of its one-axis and increasing-two-axes slices and of the test
    that chooses between them."""
    from wbc.tasks.slip_com import plane_rows

    rows = np.arange(3)
    for plane in [(0,), (1,), (2,), (0, 1), (1, 2), (0, 2), [0, 2], (2, 0), (1, 0)]:
        r = plane_rows(plane)
        assert rows[r].tolist() == list(plane), plane
        assert isinstance(r, slice) == (len(plane) == 1 or plane[1] > plane[0]), plane
