"""Tests of the energy controller, eq. (14)-(16), evaluated on the robot's CoM state."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.exceptions import InvalidParameterError
from wbc.model import Contact, RobotModel
from wbc.sim import biped
from wbc.sim.slip import SlipParams, slip_acceleration, slip_energy
from wbc.tasks import EnergyController, SlipComTask

ROBOT = RobotModel(
    biped.build_model(), frames=biped.FRAMES, contacts=[Contact("swing_foot", axes=(0, 2))]
)
RNG = np.random.default_rng(3)
SLIP = SlipParams()


def test_power_of_the_offset_is_the_energy_law():
    """m xdot . Delta g = k_E (E_d - E), eq. (15)-(16)."""
    for k_E, E_d in ((0.5, 700.0), (5.0, 824.0), (20.0, 1000.0)):
        ctrl = EnergyController(k_E=k_E, E_d=E_d)
        for _ in range(5):
            x = np.array([0.1, 0.95]) + 0.05 * RNG.standard_normal(2)
            v = np.array([1.0, 0.0]) + 0.3 * RNG.standard_normal(2)
            feet = [np.zeros(2)] if RNG.random() < 0.5 else [np.zeros(2), np.array([0.6, 0.0])]
            dg = ctrl.offset(SLIP, x, v, feet)
            E = slip_energy(SLIP, x, v, feet)
            assert ctrl.energy(SLIP, x, v, feet) == E
            assert SLIP.m * v @ dg == pytest.approx(k_E * (E_d - E), rel=1e-12)
            np.testing.assert_allclose(np.cross(np.append(dg, 0), np.append(v, 0)), 0, atol=1e-12)


def test_zero_gain_is_the_pure_slip():
    ctrl = EnergyController(k_E=0.0, E_d=824.0)
    np.testing.assert_array_equal(ctrl.offset(SLIP, [0.0, 0.9], [1.0, 0.1], [[0.0, 0.0]]), 0.0)
    q = np.array([np.pi / 2 - 0.1, 0.3, np.pi + 0.2, -0.5, -0.1])
    state = ROBOT.update(q, RNG.standard_normal(5))
    with_zero = SlipComTask(slip=SLIP, energy=ctrl).feedforward(state)
    np.testing.assert_allclose(with_zero[0], SlipComTask(slip=SLIP).feedforward(state)[0])


def test_com_task_adds_the_offset_of_the_robot_com_state():
    ctrl = EnergyController(k_E=3.0, E_d=900.0)
    q = np.array([np.pi / 2 - 0.1, 0.3, np.pi + 0.2, -0.5, -0.1])
    state = ROBOT.update(q, RNG.standard_normal(5), contacts=("swing_foot",))
    task = SlipComTask(slip=SLIP, energy=ctrl)
    x, v = state.com[[0, 2]], state.com_vel[[0, 2]]
    feet = task.feet(state)
    dg = ctrl.offset(SLIP, x, v, feet)
    np.testing.assert_allclose(task.feedforward(state)[0] - slip_acceleration(SLIP, x, feet), dg)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"k_E": -1.0, "E_d": 824.0}, "k_E.*-1.0"),
        ({"k_E": 1.0, "E_d": float("nan")}, "E_d.*nan"),
        ({"k_E": 1.0, "E_d": 824.0, "v_min": 0.0}, "v_min.*0.0"),
        ({"k_E": "fast", "E_d": 824.0}, "k_E.*'fast'"),
    ],
)
def test_invalid_parameters_raise_naming_the_value(kwargs, match):
    with pytest.raises(InvalidParameterError, match=match):
        EnergyController(**kwargs)


# ---------------------------------------------------------------- mutation-testing pass


def test_offset_uses_the_controllers_v_min():
    """Kills: EnergyController.offset dropping v_min (the default V_MIN instead)."""
    from wbc.sim.slip import energy_gravity_offset

    ctrl = EnergyController(k_E=5.0, E_d=900.0, v_min=0.8)
    x, v = np.array([0.1, 0.95]), np.array([0.3, 0.05])  # slower than v_min
    feet = [np.zeros(2)]
    e = ctrl.energy(SLIP, x, v, feet)
    np.testing.assert_allclose(
        ctrl.offset(SLIP, x, v, feet), energy_gravity_offset(SLIP, v, e, 900.0, 5.0, 0.8)
    )
    default = EnergyController(k_E=5.0, E_d=900.0)
    assert np.abs(ctrl.offset(SLIP, x, v, feet) - default.offset(SLIP, x, v, feet)).max() > 1e-3
