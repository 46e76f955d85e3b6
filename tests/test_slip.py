"""Tests of wbc.sim.slip: parameters, eq. (1) and (16), hybrid simulation, events, failures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wbc.exceptions import InvalidParameterError, SimulationError
from wbc.sim.slip import (
    EnergyControl,
    EventKind,
    Mode,
    Outcome,
    SlipParams,
    SlipState,
    energy_gravity_offset,
    min_vlo_energy,
    simulate,
    slip_acceleration,
    slip_energy,
    spring_force,
    vlo_potential,
    vlo_state,
)

P = SlipParams()
#: close to the stable symmetric fixed point of Table I (z* = 0.979000857 m, theta* = 0)
U_GAIT = (0.979, 0.0)


@pytest.fixture(scope="module")
def walk20():
    """20 steps of the unforced SLIP from near the stable limit cycle."""
    return simulate(P, vlo_state(P, *U_GAIT), steps=20)


# ---------------------------------------------------------------- parameters


def test_defaults_are_table_1():
    assert (P.m, P.alpha, P.l0, P.k, P.E, P.g) == (80.0, 1.2, 1.0, 15696.0, 824.0, 9.81)
    assert P.z_touchdown == pytest.approx(math.sin(1.2))


@pytest.mark.parametrize(
    ("kwargs", "text"),
    [
        ({"k": -15696.0}, "-15696"),
        ({"k": 0.0}, "k must be > 0"),
        ({"m": -1.0}, "-1.0"),
        ({"l0": 0.0}, "l0"),
        ({"alpha": 0.0}, "0.0"),
        ({"alpha": math.pi / 2}, "1.5707963"),
        ({"alpha": 2.0}, "(0, 1.5708)"),
        ({"g": float("nan")}, "nan"),
        ({"E": 700.0}, "700.0"),
        ({"k": "stiff"}, "'stiff'"),
    ],
)
def test_bad_parameters_raise_with_value(kwargs, text):
    with pytest.raises(InvalidParameterError) as info:
        SlipParams(**kwargs)
    assert text in str(info.value)


def test_energy_bound_is_least_vlo_potential():
    # for Table I the least VLO potential is at the static sag z = l0 - m g / k = 0.95 m
    e_min = min_vlo_energy(P)
    assert e_min == pytest.approx(P.m * P.g * 0.95 + 0.5 * P.k * 0.05**2, rel=1e-12)
    assert e_min > P.m * P.g * P.z_touchdown
    SlipParams(E=e_min + 1e-6)
    with pytest.raises(InvalidParameterError, match=r"765\.18"):
        SlipParams(E=e_min)


@pytest.mark.parametrize(
    ("z", "theta", "text"),
    [
        (0.90, 0.0, "0.9"),  # below touchdown height
        (1.0, 0.0, "1.0"),  # stance spring at l0: not in (l0 sin(alpha), l0)
        (0.98, math.pi / 2, "1.5707963"),
    ],
)
def test_vlo_state_off_domain_raises(z, theta, text):
    with pytest.raises(InvalidParameterError) as info:
        vlo_state(P, z, theta)
    assert text in str(info.value)


def test_vlo_state_energy_too_low_for_height():
    p = SlipParams(E=770.0)  # admits VLOs near z = 0.95, not at z = 0.99
    assert vlo_potential(p, 0.99) > 770.0
    with pytest.raises(InvalidParameterError, match=r"E = 770.0 J is too low .* z = 0.99"):
        vlo_state(p, 0.99, 0.0)


def test_vlo_state_has_the_energy():
    s = vlo_state(P, 0.97, 0.2, x=1.5)
    assert s.mode is Mode.SINGLE and s.feet[0].tolist() == [1.5, 0.0]
    assert math.atan2(s.v[1], s.v[0]) == pytest.approx(0.2, abs=1e-15)
    assert s.energy(P) == pytest.approx(P.E, rel=1e-14)


# ------------------------------------------------------------------ physics


def test_spring_force_eq1():
    f = spring_force(P, [0.3, 0.8], [0.0, 0.0])
    length = math.hypot(0.3, 0.8)
    np.testing.assert_allclose(f, P.k * (1.0 - length) * np.array([0.3, 0.8]) / length)
    np.testing.assert_array_equal(spring_force(P, [0.6, 0.8], [0.0, 0.0]), [0.0, 0.0])
    assert spring_force(P, [0.0, 1.2], [0.0, 0.0])[1] < 0.0  # stretched spring pulls
    with pytest.raises(InvalidParameterError, match="leg length"):
        spring_force(P, [0.1, 0.0], [0.1, 0.0])


def test_acceleration_static_sag_and_double_support():
    sag = P.l0 - P.m * P.g / P.k
    np.testing.assert_allclose(slip_acceleration(P, [0.0, sag], [[0.0, 0.0]]), 0.0, atol=1e-12)
    x, feet = np.array([0.2, 0.93]), [np.array([0.0, 0.0]), np.array([0.45, 0.0])]
    expected = (spring_force(P, x, feet[0]) + spring_force(P, x, feet[1])) / P.m + [0, -P.g]
    np.testing.assert_allclose(slip_acceleration(P, x, feet), expected, rtol=1e-14)
    np.testing.assert_allclose(slip_acceleration(P, x, [], g_vec=[1.0, -2.0]), [1.0, -2.0])


def test_energy_formula():
    x, v, foot = np.array([0.1, 0.95]), np.array([1.0, -0.2]), np.array([0.0, 0.0])
    length = math.hypot(0.1, 0.95)
    expected = 0.5 * 80 * 1.04 + 80 * 9.81 * 0.95 + 0.5 * P.k * (1 - length) ** 2
    assert slip_energy(P, x, v, [foot]) == pytest.approx(expected, rel=1e-14)


def test_energy_gravity_offset_power_eq15_and_regularization():
    v = np.array([1.1, -0.3])
    dg = energy_gravity_offset(P, v, energy=820.0, energy_desired=824.0, k_E=5.0)
    # along v, with power m v . dg = k_E (E_d - E)
    assert abs(dg[0] * v[1] - dg[1] * v[0]) < 1e-15
    assert P.m * v @ dg == pytest.approx(5.0 * 4.0, rel=1e-14)
    # below v_min the magnitude is capped at k_E |E_d - E| / (m v_min), and 0 at v = 0
    slow = energy_gravity_offset(P, [0.01, 0.0], 820.0, 824.0, 5.0, v_min=0.1)
    assert np.linalg.norm(slow) == pytest.approx(5.0 * 4.0 * 0.01 / (P.m * 0.1**2))
    assert np.linalg.norm(slow) < 5.0 * 4.0 / (P.m * 0.1)
    np.testing.assert_array_equal(energy_gravity_offset(P, [0, 0], 820.0, 824.0, 5.0), 0.0)
    with pytest.raises(InvalidParameterError, match="-1"):
        energy_gravity_offset(P, v, 820.0, 824.0, k_E=-1.0)
    with pytest.raises(InvalidParameterError, match="v_min"):
        EnergyControl(k_E=1.0, E_d=824.0, v_min=0.0)


# --------------------------------------------------------------- simulation


def test_unforced_energy_conserved_over_20_steps(walk20):
    assert walk20.outcome is Outcome.COMPLETED and len(walk20.steps) == 20
    # tolerance: 1e-9 relative (0.8 uJ); the integration (rtol 1e-10) drifts ~1e-10
    assert np.max(np.abs(walk20.energy - P.E)) / P.E < 1e-9


def test_trajectory_arrays_are_consistent(walk20):
    r = walk20
    n = len(r.t)
    assert r.x.shape == r.v.shape == (n, 2) and r.feet.shape == (n, 2, 2)
    assert r.grf_z.shape == (n, 2) and r.mode.shape == r.energy.shape == (n,)
    assert np.all(np.diff(r.t) >= 0.0) and np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.v))
    in_contact = np.isfinite(r.feet[:, :, 0])
    np.testing.assert_array_equal(in_contact.sum(axis=1), r.mode)
    assert np.all(r.grf_z[~in_contact] == 0.0)
    # the per-leg GRF is the spring force's z component
    i = n // 3
    for leg in np.flatnonzero(in_contact[i]):
        fz = spring_force(P, r.x[i], r.feet[i, leg])[1]
        # abs: at a touchdown sample the spring is at rest length and both are round-off
        assert r.grf_z[i, leg] == pytest.approx(fz, rel=1e-12, abs=1e-9)
    # legs alternate: step k ends on leg (k + 1) % 2 ... via VLO states
    assert [s.vlo.leg for s in r.steps[:4]] == [1, 0, 1, 0]
    for s in r.steps:
        assert s.t_touchdown < s.t_takeoff < s.t_end
        assert 0.0 < s.double_support_time < s.duration
        assert s.step_length == pytest.approx(0.533, abs=2e-3)


def test_event_sequence_and_states(walk20):
    kinds = [e.kind for e in walk20.events]
    assert kinds == [EventKind.TOUCHDOWN, EventKind.TAKEOFF, EventKind.VLO] * 20
    for e in walk20.events:
        s = e.state
        if e.kind is EventKind.TOUCHDOWN:
            assert s.mode is Mode.SINGLE and s.v[1] < 0.0
            assert abs(s.x[1] - P.z_touchdown) < 1e-9
            # time error of the event = height error / vertical speed
            assert abs(s.x[1] - P.z_touchdown) / abs(s.v[1]) < 1e-9
        elif e.kind is EventKind.TAKEOFF:
            rear = np.linalg.norm(s.x - s.feet[0])
            assert abs(rear - P.l0) < 1e-9
            assert np.linalg.norm(s.x - s.feet[1]) < P.l0  # front spring compressed
        else:
            assert abs(s.x[0] - s.feet[0][0]) < 1e-9


def test_event_times_do_not_depend_on_tolerance():
    s = vlo_state(P, *U_GAIT)
    a = simulate(P, s, steps=3, sample_dt=None)
    b = simulate(P, s, steps=3, sample_dt=None, rtol=1e-13, atol=1e-15)
    ta, tb = (np.array([e.t for e in r.events]) for r in (a, b))
    assert len(ta) == len(tb) == 9
    assert np.max(np.abs(ta - tb)) < 1e-9


@pytest.mark.parametrize(("e0", "e_d"), [(814.0, 824.0), (834.0, 824.0)])
def test_energy_control_follows_exponential(e0, e_d):
    p = SlipParams(E=e0)
    control = EnergyControl(k_E=5.0, E_d=e_d)
    r = simulate(p, vlo_state(p, *U_GAIT), steps=4, energy_control=control)
    assert r.outcome is Outcome.COMPLETED and r.t[-1] > 1.5
    expected = e_d + (e0 - e_d) * np.exp(-control.k_E * r.t)
    assert np.max(np.abs(r.energy - expected)) < 1e-6  # J; the error is ~3e-8 J
    assert abs(r.energy[-1] - e_d) < 0.01 * abs(e0 - e_d)


def test_zero_gain_is_the_unforced_slip():
    s = vlo_state(P, *U_GAIT)
    a = simulate(P, s, steps=1, sample_dt=None)
    b = simulate(P, s, steps=1, sample_dt=None, energy_control=EnergyControl(0.0, 900.0))
    np.testing.assert_allclose(b.final.x, a.final.x, rtol=0, atol=1e-12)


# ------------------------------------------------------------------ failures


def _vlo_run(p: SlipParams, z: float, theta: float, **kwargs):
    return simulate(p, vlo_state(p, z, theta), steps=3, **kwargs)


def _assert_failure(r, outcome: Outcome) -> None:
    assert r.outcome is outcome, r.message
    assert r.events[-1].kind is EventKind[outcome.name]
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.energy))


def test_too_much_energy_flies():
    r = _vlo_run(SlipParams(E=1000.0), 0.98, 0.0)
    _assert_failure(r, Outcome.FLIGHT)
    s = r.events[-1].state
    assert s.mode is Mode.SINGLE and abs(np.linalg.norm(s.x - s.feet[0]) - 1.0) < 1e-9


def test_steep_descent_lifts_the_front_leg():
    r = _vlo_run(P, 0.94, -1.0)
    _assert_failure(r, Outcome.FRONT_LIFTOFF)
    s = r.events[-1].state
    assert s.mode is Mode.DOUBLE
    assert abs(np.linalg.norm(s.x - s.feet[1]) - P.l0) < 1e-9
    assert np.linalg.norm(s.x - s.feet[0]) < P.l0  # the rear leg is still loaded


def test_too_little_energy_walks_backward():
    r = _vlo_run(SlipParams(E=766.0), 0.93985, -0.75)
    _assert_failure(r, Outcome.BACKWARD)
    assert abs(r.events[-1].state.v[0]) < 1e-9


def test_falls_below_z_fall():
    # the limit cycle dips to z = 0.909 m in double support
    r = _vlo_run(P, *U_GAIT, z_fall=0.92)
    _assert_failure(r, Outcome.FALL)
    assert abs(r.events[-1].state.x[1] - 0.92) < 1e-9


def test_start_below_z_fall_or_moving_backward():
    s = SlipState([0.0, 0.95], [0.5, 0.0], ([0.0, 0.0],))
    _assert_failure(simulate(P, s, z_fall=0.96), Outcome.FALL)
    s = SlipState([0.0, 0.95], [-0.1, 0.0], ([0.0, 0.0],))
    _assert_failure(simulate(P, s), Outcome.BACKWARD)


def test_time_limit():
    r = _vlo_run(P, *U_GAIT, t_max=0.1)
    assert r.outcome is Outcome.LIMIT and r.t[-1] == pytest.approx(0.1) and not r.steps


def test_inconsistent_start_raises():
    with pytest.raises(SimulationError, match=r"1\.1"):
        simulate(P, SlipState([0.0, 1.1], [1.0, 0.0], ([0.0, 0.0],)))
    with pytest.raises(InvalidParameterError, match="3"):
        SlipState([0.0, 0.9], [1.0, 0.0], ([0, 0], [1, 0], [2, 0]))
    with pytest.raises(InvalidParameterError, match="method"):
        simulate(P, vlo_state(P, *U_GAIT), method="Euler")


# ---------------------------------------------------------------- mutation-testing pass


def test_energy_sums_every_leg_with_its_own_foot_height():
    """Two springs, one foot off the ground: each adds k (l0 - l_i)^2 / 2 with its own
    length. Kills in slip_energy: `=` for `+=` and z + p_z for z - p_z."""
    x, v = np.array([0.1, 0.95]), np.array([1.0, 0.2])
    feet = [np.array([0.0, 0.0]), np.array([0.5, 0.1])]
    lengths = [np.hypot(*(x - f)) for f in feet]
    spring = sum(0.5 * P.k * (P.l0 - length) ** 2 for length in lengths)
    expected = 0.5 * P.m * (v @ v) + P.m * P.g * x[1] + spring
    assert slip_energy(P, x, v, feet) == pytest.approx(expected, rel=1e-14)


def test_spring_force_from_a_foot_off_the_ground():
    """The CoM task evaluates the springs at the robot's feet, which need not be on the
    ground: f = k (l0 - |d|) d / |d| with d = x_com - x_foot. Kills: z + p_z in
    _leg_force."""
    x, foot = np.array([0.1, 0.9]), np.array([0.3, 0.15])
    d = x - foot
    expected = P.k * (P.l0 - np.hypot(*d)) * d / np.hypot(*d)
    np.testing.assert_allclose(spring_force(P, x, foot), expected, rtol=1e-13)
    np.testing.assert_allclose(
        slip_acceleration(P, x, [foot]), expected / P.m + [0.0, -P.g], rtol=1e-13
    )
