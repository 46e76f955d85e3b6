"""The walking controller's double-support kernel (`wbc.tasks.walking_kernels`) against
its Python form: the eq. (27) shift to the front spring's force and the base's force map.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wbc.sim.hybrid import HybridSimulator, Mode
from wbc.sim.loop import ClosedLoop
from wbc.sim.slip_model import spring_force
from wbc.tasks import kinds
from wbc.tasks.walking import WalkingController, WalkingParams, initial_state


def _oracle(c: WalkingController, state, x: np.ndarray, front, slip: bool):
    """(tau, rear normal force) as the controller computed them in Python before."""
    nv = state.nv
    if slip:
        com = state.com
        f_ref = np.zeros(2)
        if math.hypot(com[0] - front[0], com[2] - front[1]) < c.slip.l0:
            f_ref = spring_force(c.slip, com[[0, 2]], front)
        tau = x[nv : 2 * nv] + state.Jc.T.dot(x[2 * nv :] - f_ref)
        x = np.concatenate((x[:nv], tau, f_ref))
    A, b = state.force_map(state.base_contact.frame)
    return x[nv : 2 * nv], float(A[-1].dot(x) + b[-1])


def _double_support_states(solver: str, n: int = 12):
    """(controller, [(state, x, front foot)]) of the double support of a closed-loop walk."""
    c = WalkingController(WalkingParams.for_solver(solver))
    seen, pending = [], []
    tick_of = c._tick

    def spy(mode, state):
        tick = tick_of(mode, state)
        if mode is Mode.DOUBLE:  # its x is read after the tick, the front foot now
            pending.append((tick, c._feet[3][1].copy()))
        return tick

    c._tick = spy
    loop = ClosedLoop(c, HybridSimulator())
    loop.reset(initial_state(c))
    while len(seen) < 400 and loop.outcome is None:
        loop.tick()
        seen += [(tick.state, np.array(tick.x), front) for tick, front in pending]
        pending.clear()
    assert len(seen) >= 400, loop.outcome
    return c, seen[:: 400 // n]


@pytest.mark.parametrize("solver", ["fl", "wqp"])
def test_double_support_kernel_equals_its_python_form(solver):
    c, states = _double_support_states(solver)
    slip = solver == "fl"
    assert c._ds_par[kinds.WALK_SLIP] == float(slip)
    for state, x, front in states:
        for foot in (front, front + np.array([-0.9, 0.0])):  # the front leg active, then not
            c._ds_par[kinds.WALK_FRONT_X : kinds.WALK_FRONT_Z + 1] = foot
            tau = np.empty(state.nv)
            rear = c._double_support(state.buf, x, c._ds_tab, c._ds_par, tau)
            want_tau, want_rear = _oracle(c, state, x, foot, slip)
            np.testing.assert_allclose(tau, want_tau, rtol=1e-12, atol=1e-9)
            assert rear == pytest.approx(want_rear, rel=1e-12, abs=1e-9)


def test_the_front_spring_is_inactive_beyond_l0():
    """With the front foot 0.9 m behind, the front leg is longer than l0 and its force
    is zero: the shifted torques put the whole load on the rear foot."""
    c, states = _double_support_states("fl", n=2)
    state, x, front = states[-1]
    far = front + np.array([-0.9, 0.0])
    com = state.com
    assert math.hypot(com[0] - far[0], com[2] - far[1]) > c.slip.l0
    c._ds_par[kinds.WALK_FRONT_X : kinds.WALK_FRONT_Z + 1] = far
    tau = np.empty(state.nv)
    rear = c._double_support(state.buf, x, c._ds_tab, c._ds_par, tau)
    nv = state.nv
    shifted = np.concatenate((x[:nv], tau, np.zeros(2)))
    A, b = state.force_map(state.base_contact.frame)
    assert rear == pytest.approx(float(A[-1].dot(shifted) + b[-1]), rel=1e-12)
    # the dynamics hold with the new torques and no front force: M qdd + h = tau
    np.testing.assert_allclose(state.M.dot(x[:nv]) + state.h, tau, rtol=1e-9, atol=1e-6)
