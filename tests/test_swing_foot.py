"""Tests of the swing-foot virtual constraint, eq. (12)-(13), (21), (23)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import taskcheck

from wbc.exceptions import InvalidParameterError, WbcError
from wbc.model import RobotModel
from wbc.sim import biped
from wbc.tasks import SwingFootTask
from wbc.tasks.slip_com import gravity_projection

ROBOT = RobotModel(biped.build_model(), frames=biped.FRAMES)
RNG = np.random.default_rng(11)
WALKING = np.array([np.pi / 2 - 0.1, 0.3, np.pi + 0.2, -0.5, -0.1])
P0 = np.array([-0.35, -0.93])  # a take-off offset: foot behind and below the CoM [m]


def random_qv() -> tuple[np.ndarray, np.ndarray]:
    return WALKING + 0.15 * RNG.standard_normal(5), RNG.standard_normal(5)


def fd_errors(task, q, v, h=1e-6, **update) -> tuple[float, float]:
    return taskcheck.fd_errors(ROBOT, task, q, v, RNG, h, **update)


def planned(beta_start=2.0, beta_td=1.2, **kw) -> SwingFootTask:
    task = SwingFootTask(beta_td=beta_td, **kw)
    task.plan(P0, beta_start)
    return task


def test_beta_is_the_angle_of_the_stance_leg_from_x():
    q, v = random_qv()
    state = ROBOT.update(q, v)
    x, z = state.com[0], state.com[2]
    assert SwingFootTask().beta(state) == pytest.approx(math.atan2(z, x))


def test_spline_hits_its_end_points_and_slopes():
    task = planned(start_slope=(0.2, 0.5), end_slope=(-0.1, -0.3))
    _, d0, _ = task.shape(2.0 - 1e-12)
    np.testing.assert_allclose(task.shape(2.0)[0], P0, atol=1e-12)
    np.testing.assert_allclose(task.shape(1.2)[0], task.touchdown_offset(), atol=1e-12)
    np.testing.assert_allclose(task.touchdown_offset(), [math.cos(1.2), -math.sin(1.2)])
    ds_dbeta = -1.0 / (2.0 - 1.2)
    np.testing.assert_allclose(d0 / ds_dbeta, [0.2, 0.5], atol=1e-9)
    np.testing.assert_allclose(task.shape(1.2 + 1e-12)[1] / ds_dbeta, [-0.1, -0.3], atol=1e-9)


def test_hold_beyond_touchdown_angle():
    task = planned()
    for beta in (1.1, 0.5, 2.3):
        pi, dpi, ddpi = task.shape(beta)
        end = task.touchdown_offset() if beta < 1.2 else P0
        np.testing.assert_allclose(pi, end, atol=1e-12)
        np.testing.assert_array_equal(dpi, 0.0)
        np.testing.assert_array_equal(ddpi, 0.0)


def test_lead_in_before_the_start_is_c1_and_eases_into_a_hold():
    slope = np.array([-0.3, 0.2])
    task = planned(start_slope=slope, lead_in=0.25)  # beta_start 2.0, span 0.8
    ds_dbeta = -1.0 / 0.8
    eps = 1e-9
    (p_in, d_in, _), (p_out, d_out, _) = task.shape(2.0 + eps), task.shape(2.0 - eps)
    np.testing.assert_allclose(p_in, p_out, atol=1e-8)
    np.testing.assert_allclose(d_in, d_out, atol=1e-7)  # the start rate carries on
    np.testing.assert_allclose(d_in, slope * ds_dbeta, atol=1e-7)
    h = 1e-6
    for s in (-0.01, -0.1, -0.2):  # inside the lead-in: derivatives by differences
        beta = 2.0 - 0.8 * s
        _, dpi, ddpi = task.shape(beta)
        (pp, dp, _), (pm, dm, _) = task.shape(beta + h), task.shape(beta - h)
        np.testing.assert_allclose((pp - pm) / (2 * h), dpi, atol=1e-7)
        np.testing.assert_allclose((dp - dm) / (2 * h), ddpi, atol=1e-5)
    for s in (-0.25 - 1e-9, -0.5, -3.0):  # beyond it: held at p0 - m0 w / 2
        pi, dpi, ddpi = task.shape(2.0 - 0.8 * s)
        np.testing.assert_allclose(pi, P0 - 0.125 * slope, atol=1e-9)
        np.testing.assert_array_equal(dpi, 0.0)
        np.testing.assert_array_equal(ddpi, 0.0)
    held = planned(start_slope=slope, lead_in=0.0)  # w = 0: the start is held
    pi, dpi, _ = held.shape(2.0 + 1e-6)
    np.testing.assert_array_equal(pi, P0)
    np.testing.assert_array_equal(dpi, 0.0)


def test_lead_in_must_be_nonnegative():
    with pytest.raises(InvalidParameterError, match="lead_in"):
        SwingFootTask(lead_in=-0.1)


@pytest.mark.parametrize("via_phase", [0.3, 0.5, 0.7])
def test_clearance_above_the_chord(via_phase):
    task = planned(clearance=0.06, via_phase=via_phase)
    s = np.linspace(0.0, 1.0, 401)
    pi_z = np.array([task.shape(2.0 - si * 0.8)[0][1] for si in s])
    chord = P0[1] + s * (task.touchdown_offset()[1] - P0[1])
    k = round(via_phase * 400)
    assert pi_z[k] - chord[k] == pytest.approx(0.06, abs=1e-12)
    assert np.all(pi_z - chord >= -1e-3)  # zero end slopes: at most a mm below the chord
    assert np.max(pi_z - chord) >= 0.06 - 1e-12


def test_end_slopes_along_the_chord_keep_the_foot_above_it():
    dz = math.sin(-1.2) - P0[1]  # chord slope in z [m per unit phase]
    task = planned(clearance=0.06, start_slope=(0.0, dz), end_slope=(0.0, dz))
    s = np.linspace(0.0, 1.0, 401)
    pi_z = np.array([task.shape(2.0 - si * 0.8)[0][1] for si in s])
    assert np.all(pi_z - (P0[1] + s * dz) >= -1e-12)


def test_shape_derivatives_by_finite_differences():
    task = planned(start_slope=(0.1, 0.4))
    h = 1e-6
    for beta in np.linspace(1.25, 1.95, 8):
        _, dpi, ddpi = task.shape(beta)
        (pp, dp, _), (pm, dm, _) = task.shape(beta + h), task.shape(beta - h)
        np.testing.assert_allclose((pp - pm) / (2 * h), dpi, atol=1e-7)
        np.testing.assert_allclose((dp - dm) / (2 * h), ddpi, atol=1e-5)


def test_jacobian_and_drift_by_finite_differences():
    for _ in range(6):
        q, v = random_qv()
        task = SwingFootTask()
        state = ROBOT.update(q, v)
        beta = task.beta(state)
        task.plan(P0, beta + 0.4, beta_td=beta - 0.3)  # mid-swing: the spline terms count
        assert 0.0 < task.phase(beta) < 1.0
        assert np.linalg.norm(task.shape(beta)[1]) > 0.05
        err_J, err_bias = fd_errors(task, q, v)
        assert err_J < 1e-7 and err_bias < 1e-6
        task.plan(P0, beta + 0.4, beta_td=beta + 0.1)  # past touchdown angle: held
        err_J, err_bias = fd_errors(task, q, v)
        assert err_J < 1e-7 and err_bias < 1e-6


def test_start_swing_zeroes_the_error_and_laws():
    q, v = random_qv()
    state = ROBOT.update(q, v)
    task = SwingFootTask(kp=100.0, kd=20.0, force_kp=900.0, force_kd=60.0)
    assert not task.is_active(state)
    with pytest.raises(WbcError, match="start_swing"):
        task.compute(state)
    task.start_swing(state, beta_td=task.beta(state) - 0.5, alpha=1.1)
    assert task.alpha == 1.1 and task.is_active(state)
    eq = task.compute(state)
    np.testing.assert_allclose(eq.error, 0.0, atol=1e-12)
    later = ROBOT.update(q + 0.05 * RNG.standard_normal(5), v)
    eq = task.compute(later)
    xi_dot = eq.J @ later.v
    np.testing.assert_allclose(eq.acc_ref, -100.0 * eq.error - 20.0 * xi_dot)  # eq. (21)
    g_xi = gravity_projection(later, eq.J, "nullspace")
    np.testing.assert_allclose(eq.force_ref, -900.0 * eq.error - 60.0 * xi_dot + g_xi)  # (23)
    dyn = SwingFootTask(gravity_projection="dynamic", force_kp=0.0, force_kd=0.0)
    dyn.start_swing(state, beta_td=task.beta_td, alpha=1.1)
    np.testing.assert_allclose(
        dyn.compute(later).force_ref, gravity_projection(later, eq.J, "dynamic")
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"clearance": -0.01}, "clearance.*-0.01"),
        ({"via_phase": 1.0}, "via_phase.*1.0"),
        ({"alpha": 2.0}, "alpha.*2.0"),
        ({"l0": 0.0}, "l0.*0.0"),
        ({"start_slope": (1.0, 2.0, 3.0)}, "start_slope"),
        ({"kp": -1.0}, "kp.*-1.0"),
    ],
)
def test_invalid_parameters_raise_naming_the_value(kwargs, match):
    with pytest.raises(WbcError, match=match):
        SwingFootTask(**kwargs)


def test_degenerate_swing_raises():
    task = SwingFootTask(beta_td=1.2)
    with pytest.raises(InvalidParameterError, match=r"beta_start.*1\.2"):
        task.plan(P0, 1.2)


# ---------------------------------------------------------------- mutation-testing pass


def test_beta_is_measured_from_the_stance_frame_wherever_it_is():
    """beta uses x_G - x_S also when S is not at the origin (here the swing foot stands
    in for S). Kills: x_G + x_S in SwingFootTask.beta."""
    state = ROBOT.update(WALKING, np.zeros(5))
    task = SwingFootTask(stance_frame="swing_foot")
    s = state.frame("swing_foot").pos
    assert np.abs(s[[0, 2]]).max() > 0.05
    d = state.com[[0, 2]] - s[[0, 2]]
    assert task.beta(state) == pytest.approx(math.atan2(d[1], d[0]), abs=1e-12)


def test_jacobian_and_drift_with_a_moving_stance_frame():
    """The stance point's own motion enters xi (J_d = J_G - J_S, its drift): checked by
    finite differences with the hip as stance frame. Kills: J_G + J_S, x_G + x_S and
    b_G + b_S in SwingFootTask.residual."""
    for _ in range(3):
        q, v = random_qv()
        task = SwingFootTask(stance_frame="hip")
        beta = task.beta(ROBOT.update(q, v))
        task.plan(P0, beta + 0.4, beta_td=beta - 0.3)
        err_J, err_bias = fd_errors(task, q, v)
        assert err_J < 1e-7 and err_bias < 1e-6


def test_start_swing_passes_beta_td_and_the_plane_and_subtree_gravity():
    """Kills: start_swing dropping beta_td or using the default plane for the CoM, and
    SwingFootTask.feedforward dropping subtree_joints (the "subtree" projection)."""
    q, v = random_qv()
    state = ROBOT.update(q, v)
    task = SwingFootTask()
    task.start_swing(state, beta_td=1.1)
    assert task.beta_td == 1.1
    flipped = SwingFootTask(plane=(2, 0))  # the axes in the other order
    flipped.start_swing(state, beta_td=task.beta(state) - 0.5)
    np.testing.assert_allclose(flipped.residual(state)[0], 0.0, atol=1e-12)
    sub = SwingFootTask(gravity_projection="subtree", subtree_joints=(2, 3))
    sub.start_swing(state)
    J = sub.residual(state)[1]
    np.testing.assert_allclose(
        sub.feedforward(state)[1], gravity_projection(state, J, "subtree", subtree=(2, 3))
    )


def test_shape_at_the_take_off_phase_is_the_splines():
    """At s = 0 exactly (the tick of start_swing: beta = beta_start) Pi and its two
    derivatives are the spline's, not the lead-in's. Kills: `s <= 0.0` in shape."""
    task = planned(beta_start=2.0, beta_td=1.2, start_slope=(0.3, 0.4))
    c = -1.0 / (2.0 - 1.2)
    pi, dpi, ddpi = task.shape(2.0)
    np.testing.assert_allclose(pi, task._spline(0.0), atol=1e-12)
    np.testing.assert_allclose(dpi, task._spline(0.0, 1) * c, atol=1e-12)
    np.testing.assert_allclose(ddpi, task._spline(0.0, 2) * c * c, atol=1e-9)


def test_plan_checks_a_new_angle_of_attack_and_touchdown_offset_takes_one():
    """Kills: plan's bounds of a new alpha (0 -> 1, pi/2 -> 2 pi) and touchdown_offset
    ignoring its argument (`... or True`)."""
    task = SwingFootTask(l0=0.9)
    task.plan(P0, 2.0, alpha=0.5, beta_td=1.2)
    assert task.alpha == 0.5
    with pytest.raises(InvalidParameterError, match="alpha"):
        task.plan(P0, 2.0, alpha=2.0)
    np.testing.assert_allclose(
        task.touchdown_offset(0.7), [0.9 * math.cos(0.7), -0.9 * math.sin(0.7)]
    )
    np.testing.assert_allclose(task.touchdown_offset(), [0.9 * math.cos(0.5), -0.9 * math.sin(0.5)])


def test_documented_defaults_and_given_values():
    """The signature's defaults (the starting gains, shape and subtree of the Table II
    biped) and given values kept. Kills: the defaults of SwingFootTask.__init__, a given
    beta_td ignored (`... or True`), alpha's lower bound 0 -> 1, beta_start not None
    before a plan, subtree_joints dropped for the other projections, check_plane
    refusing axis 1."""
    task = SwingFootTask()
    assert (task.alpha, task.l0, task.beta_td, task.clearance) == (1.2, 1.0, 1.2, 0.05)
    assert (task.via_phase, task.lead_in, task.beta_start) == (0.5, 0.25, None)
    np.testing.assert_array_equal(
        [task.kp, task.kd, task.force_kp, task.force_kd],
        [[400.0, 400.0], [40.0, 40.0], [2000.0, 2000.0], [150.0, 150.0]],
    )
    assert task.subtree_joints == (2, 3) and task.gravity_mode == "nullspace"
    assert SwingFootTask(beta_td=1.0).beta_td == 1.0
    assert SwingFootTask(alpha=0.5).alpha == 0.5
    assert SwingFootTask(plane=(0, 1)).plane == (0, 1)


def test_shape_rows_are_planar_in_every_phase():
    """Pi and its derivatives are (2,) before, during and after the swing. Kills:
    np.zeros(3) for the derivatives of the hold before the lead-in."""
    task = planned(beta_start=2.0, beta_td=1.2)
    for beta in (2.5, 2.05, 1.6, 1.0):  # hold, lead-in, spline, past touchdown
        assert [a.shape for a in task.shape(beta)] == [(2,), (2,), (2,)], beta
