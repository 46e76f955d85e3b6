"""CLIK initialization of the robot from a SLIP state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wbc.exceptions import IKError, InvalidParameterError, ShapeError
from wbc.sim import biped as B
from wbc.sim import clik
from wbc.sim.hybrid import HybridSimulator, SimState

BIPED = B.Biped()

# VLO-like targets: CoM above the stance foot, swing foot behind / below / ahead of it
TARGETS = [
    ((0.0, 0.95), (1.1, 0.0), (-0.25, -0.90), math.pi / 2),
    ((0.0, 0.90), (0.8, 0.1), (0.10, -0.85), math.pi / 2),
    ((0.05, 0.97), (1.3, -0.2), (0.30, -0.92), math.pi / 2 - 0.1),
    ((-0.05, 0.85), (0.5, 0.0), (-0.40, -0.78), math.pi / 2 + 0.2),
]


@pytest.mark.parametrize(("com", "com_vel", "offset", "trunk"), TARGETS)
def test_initial_state_reaches_the_slip_state(com, com_vel, offset, trunk):
    swing_vel = (0.3, -0.1)
    q, v = clik.initial_state(
        com, com_vel, offset, trunk=trunk, trunk_rate=0.2, swing_velocity=swing_vel
    )
    np.testing.assert_allclose(BIPED.com(q), com, atol=1e-12)
    np.testing.assert_allclose(BIPED.swing_foot(q) - BIPED.com(q), offset, atol=1e-12)
    assert B.trunk_angle(q) == pytest.approx(trunk, abs=1e-12)
    assert q[1] > 0 and q[3] < 0  # knee branches
    jg, jf = BIPED.com_jacobian(q), BIPED.swing_foot_jacobian(q)
    np.testing.assert_allclose(jg @ v, com_vel, atol=1e-12)
    np.testing.assert_allclose((jf - jg) @ v, swing_vel, atol=1e-12)
    assert v[0] + v[1] + v[4] == pytest.approx(0.2, abs=1e-12)


def test_default_velocities_and_a_simulator_start():
    q, v = clik.initial_state((0.0, 0.95), (1.1, 0.0), (-0.25, -0.9))
    np.testing.assert_allclose(BIPED.swing_foot_jacobian(q) @ v, [1.1, 0.0], atol=1e-12)
    assert v[0] + v[1] + v[4] == pytest.approx(0.0, abs=1e-12)
    # the state is a valid single-support start for the simulator
    state = HybridSimulator().reset(SimState(q=q, v=v, stance_foot=(2.0, 0.0)))
    np.testing.assert_allclose(state.q, q)


@pytest.mark.parametrize(
    ("com", "offset"),
    [((0.0, 1.3), (0.3, -0.85)), ((0.0, 0.95), (1.5, -0.9)), ((0.0, 0.9), (0.0, -2.0))],
)
def test_unreachable_target_raises_with_target_and_residual(com, offset):
    with pytest.raises(IKError, match=r"did not reach the target .*residual \d"):
        clik.solve_configuration(com, offset)


def test_straight_knee_target_is_not_reached_through_the_singularity():
    """Full stance-leg extension would need q2 <= 0: refused, not crossed."""
    with pytest.raises(IKError) as info:
        clik.solve_configuration((0.0, 1.04), (0.3, -0.85))
    assert info.value.residual > 1e-3
    assert info.value.q[1] > 0 and info.value.q[3] < 0


def test_bad_inputs():
    with pytest.raises(ShapeError):
        clik.solve_configuration((0.0, 0.9, 1.0), (0.0, -0.9))
    with pytest.raises(InvalidParameterError, match="q_guess"):
        clik.solve_configuration((0.0, 0.9), (0.0, -0.9), q_guess=B.STANDING)
    with pytest.raises(IKError, match="singular"):
        clik.solve_velocity(B.STANDING, (1.0, 0.0))
