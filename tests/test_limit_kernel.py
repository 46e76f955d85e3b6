"""The joint-limit kernel (`wbc.kernels.limits`) against its numpy oracle.

The oracle is the numpy code `JointLimits.bounds` ran before the kernel (del Prete's
position and viability bounds, TSID's resolution of conflicting bounds), kept here;
the kernel must give the same bits on random arm states, near and beyond the limits,
with and without acceleration limits (the viability bound).
"""

from __future__ import annotations

import numpy as np
import pytest

from wbc.constraints import JointLimits
from wbc.robots import load_robot, reference_configuration

pytest.importorskip("example_robot_data")


def position_bound(q, v, q_max, dt):
    gap = q_max - q
    stop = v * (-1.0 / dt)
    bound = (gap - dt * v) * (2.0 / (dt * dt))
    near = (v > 0.0) & (bound <= stop)
    if near.any():
        g, s, w = gap[near], stop[near], v[near]
        bound[near] = np.minimum(np.divide(-w * w, 2.0 * g, out=s.copy(), where=g > 0.0), s)
    return bound


def viability_bound(q, v, q_max, a_max, dt):
    finite = np.isfinite(q_max) & np.isfinite(a_max)
    a = np.where(finite, a_max, 0.0)
    gap = np.where(finite, q_max - q - dt * v, 0.0)
    b = 2.0 * dt * v + a * (dt * dt)
    delta = b * b - (4.0 * dt * dt) * (v * v - 2.0 * a * gap)
    stop = v * (-1.0 / dt)
    root = (np.sqrt(np.maximum(delta, 0.0)) - b) / (2.0 * dt * dt)
    bound = np.maximum(np.where(delta >= 0.0, root, stop), stop)
    return np.where(finite, bound, np.inf)


def oracle_bounds(jl: JointLimits, state) -> tuple[np.ndarray, np.ndarray]:
    t = jl.table(state)
    dt = jl.dt
    q = state.q[t.q_index] * t.sign
    v = state.v[t.v_index] * t.sign
    pos = position_bound(q, v, t.q_max, dt)
    up = np.minimum(np.minimum(pos, (t.v_max - v) * (1.0 / dt)), t.a_max)
    if t.viable:
        up = np.minimum(up, viability_bound(q, v, t.q_max, t.a_max, dt))
    n = t.n
    hi, lo = up[:n], -up[n:]
    conflict = lo > hi
    if conflict.any():
        keep = conflict & (hi == pos[:n])
        lo = np.where(keep, hi, lo)
        hi = np.where(conflict & ~keep, lo, hi)
    return lo, hi


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.mark.parametrize("acceleration", [None, 20.0])
def test_kernel_bounds_equal_the_numpy_oracle_bitwise(panda, acceleration):
    rng = np.random.default_rng(7)
    model = panda.model
    lo_q, hi_q = np.asarray(model.lowerPositionLimit), np.asarray(model.upperPositionLimit)
    jl = JointLimits(0.002, acceleration=acceleration)
    q0 = reference_configuration(panda)
    kinds = {"conflict": 0, "near": 0}
    for k in range(400):
        # inside, at and beyond the limits, fast or slow: every branch of the bounds
        span = rng.uniform(-0.1, 1.1, panda.nq)
        q = np.where(rng.random(panda.nq) < 0.5, lo_q + span * (hi_q - lo_q), q0)
        v = rng.normal(0.0, [0.1, 1.0, 5.0][k % 3], panda.nv)
        state = panda.update(q, v)
        lo, hi = jl.bounds(state)
        lo_o, hi_o = oracle_bounds(jl, state)
        np.testing.assert_array_equal(lo, lo_o)
        np.testing.assert_array_equal(hi, hi_o)
        kinds["conflict"] += int(np.any(lo == hi))
        t = jl.table(state)
        qs, vs = state.q[t.q_index] * t.sign, state.v[t.v_index] * t.sign
        near = (vs > 0) & ((t.q_max - qs - jl.dt * vs) * (2 / jl.dt**2) <= -vs / jl.dt)
        kinds["near"] += int(near.any())
    assert kinds["conflict"] > 10 and kinds["near"] > 10  # the rare branches were taken


def test_kernel_bounds_of_a_still_arm_at_its_reference(panda):
    """A sanity value: at rest the bounds are the position ones (the fingers rest on
    a limit: 0 there), and they hold qdd = 0."""
    q = reference_configuration(panda)
    state = panda.update(q, np.zeros(panda.nv))
    jl = JointLimits(0.01, velocity=1e9)
    lo, hi = jl.bounds(state)
    t = jl.table(state)
    gap_hi = np.asarray(panda.model.upperPositionLimit)[t.q_index[: t.n]] - q[t.q_index[: t.n]]
    np.testing.assert_allclose(hi, 2.0 * gap_hi / 0.01**2, rtol=1e-15)
    assert np.all(lo <= 0.0) and np.all(hi >= 0.0) and np.sum(hi > 0.0) >= 7
