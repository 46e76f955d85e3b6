"""Tests of `wbc.constraints.JointLimits`: its bounds against their definitions, the
model's defaults (URDF quirks, free flyer), the QP solvers holding the limits in a
closed loop on pinocchio's sample 6-DoF arm, and bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.constraints import JointLimits, build_constraint
from wbc.exceptions import InvalidParameterError, WbcError
from wbc.model import RobotModel
from wbc.solvers import get_solver
from wbc.stack import Stack
from wbc.tasks.generic import PostureTask, TorqueTask

ARM = pin.buildSampleModelManipulator()  # 6 revolute joints, |q| <= 3.14, |v| <= 10
ROBOT = RobotModel(ARM)
RNG = np.random.default_rng(11)


def arm_state(q0: float, v0: float):
    """The arm with joint 0 at (q0, v0), the others at rest at 0."""
    q, v = np.zeros(6), np.zeros(6)
    q[0], v[0] = q0, v0
    return ROBOT.update(q, v)


# ---------------------------------------------------------------- the bounds


def test_rows_select_qdd_and_match_hand_computed_bounds() -> None:
    """dt = 0.1, q_max = 1: far (the position after dt), near (the peak of a joint that
    stops within dt), beyond the limit (stop), the velocity bound, and the mirror."""
    jl = JointLimits(0.1, lower=-1.0, upper=1.0, velocity=np.inf)
    cases = [  # (q, v, qdd_max): the upper bound of joint 0
        (0.0, 1.0, 2.0 * (1.0 - 0.1) / 0.01),  # 180: q(dt) = q_max
        (0.99, 1.0, -1.0 / (2.0 * 0.01)),  # -50: brakes to rest at q_max
        (1.0, 1.0, -10.0),  # at the limit, moving out: stop within dt
        (0.5, -2.0, 2.0 * (0.5 + 0.2) / 0.01),  # moving away: the position after dt
    ]
    for q0, v0, hi in cases:
        state = arm_state(q0, v0)
        A, lo_, hi_ = jl.rows(state)
        assert A.shape == (6, state.nx)
        np.testing.assert_array_equal(A[:, :6], np.eye(6))
        assert hi_[0] == pytest.approx(hi)
        # the lower limit is the mirror image: -(upper bound of (-q, -v))
        mirror = jl.rows(arm_state(-q0, -v0))[1]
        assert mirror[0] == pytest.approx(-hi)
        # the joints at rest at 0: 2 (1 - 0) / dt^2 either way
        np.testing.assert_allclose(hi_[1:], 200.0)
        np.testing.assert_allclose(lo_[1:], -200.0)
    lo_, hi_ = JointLimits(0.1, velocity=3.0, lower=-10, upper=10).bounds(arm_state(0.0, 1.0))
    assert (lo_[0], hi_[0]) == pytest.approx(((-3.0 - 1.0) / 0.1, (3.0 - 1.0) / 0.1))
    lo_, hi_ = JointLimits(0.1, velocity=3.0, acceleration=7.0).bounds(arm_state(0.0, 0.0))
    np.testing.assert_allclose((lo_, hi_), (np.full(6, -7.0), np.full(6, 7.0)))


def _largest_safe(q, v, dt, q_max, v_max, a_max, qdd) -> bool:
    """Whether constant qdd over [0, dt] keeps every limit (an oracle from the
    definitions, independent of the bounds' closed forms)."""
    t = np.linspace(0.0, dt, 2001)
    path = q + v * t + 0.5 * qdd * t * t
    if qdd < 0 and 0 < -v / qdd < dt:
        path = np.append(path, q - v * v / (2 * qdd))  # the exact peak
    v1 = v + dt * qdd
    q1 = q + dt * v + 0.5 * dt * dt * qdd
    tol = 1e-9 * max(1.0, abs(qdd))
    return bool(
        path.max() <= q_max + 1e-12
        and abs(v1) <= v_max + tol
        and abs(qdd) <= a_max + tol
        and (v1 <= tol or np.isinf(a_max) or v1 * v1 <= 2 * a_max * (q_max - q1) + tol)
    )


@pytest.mark.parametrize("acceleration", [np.inf, 40.0])
def test_the_upper_bound_is_the_largest_qdd_that_keeps_every_limit(acceleration) -> None:
    """For random viable states: qdd = hi keeps the position (on the whole horizon),
    velocity, acceleration and viability limits, and 1 % more breaks one of them."""
    dt, q_max, v_max = 0.05, 1.0, 4.0
    jl = JointLimits(dt, lower=-5.0, upper=q_max, velocity=v_max, acceleration=acceleration)
    checked = 0
    while checked < 60:
        q0, v0 = RNG.uniform(0.0, 1.0), RNG.uniform(-v_max, v_max)
        if np.isfinite(acceleration) and v0 > np.sqrt(2 * acceleration * (q_max - q0)):
            continue  # not viable: no qdd can keep the limits
        hi = jl.bounds(arm_state(q0, v0))[1][0]
        args = (q0, v0, dt, q_max, v_max, acceleration)
        assert _largest_safe(*args, hi), (q0, v0, hi)
        assert not _largest_safe(*args, hi + 0.01 * abs(hi) + 1e-6), (q0, v0, hi)
        checked += 1


def test_a_state_beyond_its_limits_gets_tsids_resolution() -> None:
    """Past q_max and faster than v_max outward: the position bound (stop within dt)
    and the velocity bound (back under v_max within dt) conflict with a small
    acceleration limit; the upper (position) bound wins, lo = hi."""
    jl = JointLimits(0.1, lower=-1.0, upper=1.0, velocity=1.0, acceleration=2.0)
    lo, hi = jl.bounds(arm_state(1.2, 3.0))
    assert hi[0] == lo[0] == pytest.approx(-30.0)  # -v / dt, beyond a_max: infeasible asks
    lo, hi = jl.bounds(arm_state(0.0, 0.0))
    assert (lo[0], hi[0]) == pytest.approx((-2.0, 2.0))


# ---------------------------------------------------------------- defaults from the model

URDF = """<robot name="quirks">
  <link name="base"/>
  <link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/>
  <joint name="limited" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1.5" upper="2.0" velocity="3.0" effort="10"/></joint>
  <joint name="unset" type="revolute"><parent link="l1"/><child link="l2"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="0" velocity="0" effort="10"/></joint>
  <joint name="wheel" type="continuous"><parent link="l2"/><child link="l3"/>
    <axis xyz="0 1 0"/><limit velocity="5.0" effort="10"/></joint>
  <joint name="slider" type="prismatic"><parent link="l3"/><child link="l4"/>
    <axis xyz="1 0 0"/><limit lower="-0.1" upper="0.2" velocity="1e12" effort="10"/></joint>
</robot>"""


def test_defaults_from_a_urdf_with_its_quirks() -> None:
    """A revolute joint's limits; a joint whose URDF limits are unset (0, 0, velocity 0)
    has none; a continuous joint (nq = 2) only its velocity limit; an absurd velocity
    limit (1e12) counts as none."""
    model = pin.buildModelFromXML(URDF)
    robot = RobotModel(model)
    assert (model.nq, model.nv) == (5, 4)
    jl = JointLimits(0.1)
    t = jl.table(robot.update(pin.neutral(model), np.zeros(4)))
    assert t.v_index[: t.n].tolist() == [0, 2, 3]  # "unset" has no limit at all
    np.testing.assert_allclose(t.q_max[: t.n], [2.0, np.inf, 0.2])  # upper limits
    np.testing.assert_allclose(-t.q_max[t.n :], [-1.5, -np.inf, -0.1])  # lower limits
    np.testing.assert_allclose(t.v_max[: t.n], [3.0, 5.0, np.inf])
    # user limits in the q layout (nq = 5) reach the right coordinates
    jl = JointLimits(0.1, upper=[1.0, 9.0, 9.0, 9.0, 0.1], lower=-3.0)
    t = jl.table(robot.update(pin.neutral(model), np.zeros(4)))
    np.testing.assert_allclose(t.q_max[: t.n], [1.0, 9.0, np.inf, 0.1])


def test_a_free_flyer_is_skipped() -> None:
    """The sample humanoid: 28 joint rows on the columns after the free flyer's six,
    even when the model gives the free flyer finite limits."""
    model = pin.buildSampleModelHumanoid()
    model.velocityLimit[:6] = 1.0
    model.lowerPositionLimit[:7], model.upperPositionLimit[:7] = -1.0, 1.0
    na = model.nv - 6
    robot = RobotModel(model, actuation=np.vstack((np.zeros((6, na)), np.eye(na))))
    q = pin.neutral(model)
    q[7] = 3.0  # the first joint near its limit (3.14), moving towards it
    v = np.zeros(model.nv)
    v[6] = 5.0
    A, _, hi = JointLimits(0.01).rows(robot.update(q, v))
    assert A.shape == (na, model.nv + na)
    np.testing.assert_array_equal(A[:, 6 : model.nv], np.eye(na))
    assert not A[:, :6].any() and not A[:, model.nv :].any()
    assert hi[0] == pytest.approx((10.0 - 5.0) / 0.01)  # the velocity bound binds


def test_from_dict() -> None:
    c = build_constraint({"type": "joint_limits", "dt": 0.01, "velocity": 2.0, "name": "jl"})
    assert isinstance(c, JointLimits) and c.name == "jl" and c.velocity.tolist() == [2.0]


# ---------------------------------------------------------------- the closed loop


def simulate(name: str, constraint: JointLimits | None, T: float = 2.0, h: float = 1e-3):
    """2 s of the arm driven by a posture task towards q = (4, -4, 0, ...), beyond both
    joints' limits (+-3.14) and fast (|v| would reach ~15 rad/s > 10): pin.aba of the
    solver's torques, semi-implicit Euler at 1 ms. Returns the path of (q, v, qdd)."""
    target = np.array([4.0, -4.0, 0.0, 0.0, 0.0, 0.0])
    stack = Stack().add(PostureTask(target=target, kp=100.0, kd=20.0), level=0)
    torque = TorqueTask(weights=1.0, na=6)
    if name == "hqp":
        stack.add(torque, level=1)
    else:
        stack.add(torque, level=0, weight=1e-6)
    if constraint is not None:
        stack.constrain(constraint)
    solver = get_solver(name)
    data = ARM.createData()
    q, v = pin.neutral(ARM), np.zeros(6)
    path = []
    for _ in range(round(T / h)):
        sol = solver.solve(stack, ROBOT.update(q, v))
        a = pin.aba(ARM, data, q, v, sol.tau)
        v = v + h * a
        q = pin.integrate(ARM, q, h * v)
        path.append(np.concatenate((q, v, a)))
    return np.array(path)


@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_the_qp_solvers_keep_the_urdf_limits_in_a_closed_loop(name: str) -> None:
    free = simulate(name, None)
    assert free[:, 0].max() > 3.9 and free[:, 1].min() < -3.9  # crosses without
    assert np.abs(free[:, 6:8]).max() > 14.0
    held = simulate(name, JointLimits(dt=0.01))  # the model's limits
    assert held[:, 0].max() <= 3.14 + 1e-9 and held[:, 1].min() >= -3.14 - 1e-9
    assert held[:, 0].max() > 3.14 - 1e-3  # it reaches the limit, and stays there
    assert np.abs(held[:, 6:12]).max() <= 10.0 + 1e-6


def test_an_acceleration_limit_adds_viability() -> None:
    """With |qdd| <= 30 the arm still stops before the limit: it brakes early enough."""
    held = simulate("wqp", JointLimits(dt=0.01, acceleration=30.0))
    assert held[:, 0].max() <= 3.14 + 1e-9 and held[:, 1].min() >= -3.14 - 1e-9
    assert np.abs(held[:, 12:14]).max() <= 30.0 + 1e-6
    position_only = simulate("wqp", JointLimits(dt=0.01))
    assert np.abs(position_only[:, 12:14]).max() > 100.0  # braking hard at the limit


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"dt": 0.0}, InvalidParameterError, r"dt must be > 0 \[s\]"),
        ({"dt": float("nan")}, InvalidParameterError, "dt must be finite"),
        ({"dt": "fast"}, InvalidParameterError, "dt must be a real number"),
        ({"dt": 0.01, "lower": 1.0, "upper": 0.5}, InvalidParameterError, "lower < upper"),
        ({"dt": 0.01, "lower": [0, 0], "upper": [1, 1, 1]}, InvalidParameterError, "matching"),
        ({"dt": 0.01, "upper": [[1.0]]}, InvalidParameterError, "upper must be a number or"),
        ({"dt": 0.01, "lower": float("nan")}, InvalidParameterError, "lower must be a number"),
        ({"dt": 0.01, "velocity": 0.0}, InvalidParameterError, "velocity limits must be > 0"),
        ({"dt": 0.01, "acceleration": -1}, InvalidParameterError, "acceleration limits"),
        ({"dt": 0.01, "velocity": "x"}, InvalidParameterError, "velocity must be a number"),
    ],
)
def test_bad_arguments(kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        JointLimits(**kwargs)


def test_bad_sizes_and_models_are_named_at_the_first_rows() -> None:
    state = arm_state(0.0, 0.0)
    with pytest.raises(InvalidParameterError, match="velocity has 4 entries, expected 1 or 6"):
        JointLimits(0.01, velocity=[1.0] * 4).rows(state)
    with pytest.raises(InvalidParameterError, match="upper has 2 entries"):
        JointLimits(0.01, upper=[1.0, 2.0]).rows(state)
    with pytest.raises(InvalidParameterError, match=r"lower < upper, got \[4.0, 3.14\]"):
        JointLimits(0.01, lower=4.0).rows(state)  # above the model's upper limit
    model = pin.buildSampleModelManipulator()
    model.upperPositionLimit[2] = np.nan
    with pytest.raises(WbcError, match="upperPositionLimit is NaN at velocity coordinate 2"):
        JointLimits(0.01).rows(RobotModel(model).update(np.zeros(6), np.zeros(6)))
    with pytest.raises(InvalidParameterError, match="immutable"):
        JointLimits(0.01).dt = 0.02
