"""The core on a floating-base robot: pinocchio's sample humanoid (free flyer, nv = 34).

A floating base changes only the actuation S = [0; I] (the QP solvers take it as
given); `fl` and `nullspace` need full actuation and say so; a base contact is
refused. Checked on the QP solutions: the dynamics (2) with S, the contact
constraint (7), the tasks, and the constraints.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.constraints import FrictionCone, NormalForce, TorqueLimit
from wbc.exceptions import InvalidParameterError
from wbc.model import Contact, RobotModel
from wbc.solvers import get_solver
from wbc.stack import Stack
from wbc.tasks.generic import ComTask, FrameTask, PostureTask, TorqueTask

FEET = ("rleg_effector_body", "lleg_effector_body")
HAND = "rarm_effector_body"


def humanoid() -> tuple[RobotModel, np.ndarray, np.ndarray]:
    model = pin.buildSampleModelHumanoid()
    na = model.nv - 6
    S = np.vstack((np.zeros((6, na)), np.eye(na)))
    robot = RobotModel(
        model, frames=(*FEET, HAND), contacts=[Contact(f, mu=0.8) for f in FEET], actuation=S
    )
    rng = np.random.default_rng(3)
    q = pin.neutral(model)
    q[7:] += rng.uniform(-0.2, 0.2, na)
    v = rng.uniform(-0.3, 0.3, model.nv)
    return robot, q, v


def stack(state) -> Stack:
    com = ComTask(axes=(0, 1, 2), kp=50.0, kd=10.0, target=state.com + np.array([0.01, 0.0, -0.02]))
    hand = FrameTask("hand", frame=HAND, kp=50.0, kd=10.0, target=state.frame(HAND).pos + 0.05)
    torque = TorqueTask(weights=1.0, na=state.na)
    # wqp trades this torque cost against the tasks: they miss by O(weight) (5e-4 m/s^2
    # at 1e-6), so the weight is small enough for the 1e-5 check below
    s = Stack().add(com, level=0).add(hand, level=1).add(torque, level=2, weight=1e-9)
    s.constrain(TorqueLimit(300.0)).constrain(FrictionCone(0.8)).constrain(NormalForce(10.0))
    return s


@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_qp_solvers_on_a_floating_base(name: str) -> None:
    robot, q, v = humanoid()
    state = robot.update(q, v, FEET)
    assert (state.nv, state.na, state.nk) == (34, 28, 6)
    st = stack(state)
    sol = get_solver(name).solve(st, state)
    qdd, tau, lam = sol.qdd, sol.tau, sol.x[state.nv + state.na :]
    scale = np.abs(state.h).max()
    # dynamics with the unactuated base: M qdd + h = S tau + Jc^T lambda
    lhs = state.M @ qdd + state.h
    np.testing.assert_allclose(lhs, state.actuation @ tau + state.Jc.T @ lam, atol=1e-6 * scale)
    # the base rows carry no torque: the contacts alone move the base
    np.testing.assert_allclose(lhs[:6], (state.Jc.T @ lam)[:6], atol=1e-6 * scale)
    np.testing.assert_allclose(state.Jc @ qdd, -state.contact_drift, atol=1e-6)
    # the redundant robot meets both tasks; the constraints hold
    for task in ("com", "hand"):
        np.testing.assert_allclose(sol.residuals[task], 0.0, atol=1e-5)
    assert sol.violation <= 1e-6
    for foot in FEET:
        assert sol.forces[foot][2] >= 10.0 - 1e-6


@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_qp_solvers_with_geared_actuation(name: str) -> None:
    """S = [0; G], G = diag(2, 0.5, ...) (gear ratios): S^+ is not a selection, so the
    kernels multiply by it (`wbc.kernels.dense.selection` refuses it) and the dynamics
    hold with the geared torques."""
    robot, q, v = humanoid()
    na = robot.model.nv - 6
    S = np.vstack((np.zeros((6, na)), np.diag(np.where(np.arange(na) % 2, 0.5, 2.0))))
    geared = RobotModel(robot.model, frames=(*FEET, HAND),
                        contacts=[Contact(f, mu=0.8) for f in FEET], actuation=S)  # fmt: skip
    state = geared.update(q, v, FEET)
    sol = get_solver(name).solve(stack(state), state)
    lam = sol.x[state.nv + state.na :]
    scale = np.abs(state.h).max()
    np.testing.assert_allclose(state.M @ sol.qdd + state.h, S @ sol.tau + state.Jc.T @ lam,
                               atol=1e-6 * scale)  # fmt: skip
    for task in ("com", "hand"):
        np.testing.assert_allclose(sol.residuals[task], 0.0, atol=1e-5)


def test_full_actuation_laws_refuse_a_floating_base() -> None:
    robot, q, v = humanoid()
    state = robot.update(q, v, FEET)
    for name in ("fl", "nullspace"):
        with pytest.raises(InvalidParameterError, match="full actuation"):
            get_solver(name).solve(stack(state), state)


def test_a_floating_base_has_no_base_contact() -> None:
    with pytest.raises(InvalidParameterError, match="floating-base"):
        RobotModel(pin.buildSampleModelHumanoid(), base_contact=Contact("universe"))


@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_friction_cones_bind_on_a_floating_base(name: str) -> None:
    """At mu = 0.3 (the unconstrained forces lean to 0.48) the cones bind and hold: the
    inscribed pyramid of a 3-D contact, |f_x|, |f_y| <= mu / sqrt(2) f_n."""
    robot, q, v = humanoid()
    state = robot.update(q, v, FEET)
    st = stack(state)
    st.constraints = [c for c in st.constraints if not isinstance(c, FrictionCone)]
    st.constrain(FrictionCone(0.3))
    sol = get_solver(name).solve(st, state)
    ratios = [np.abs(f[:2]).max() / f[2] for f in sol.forces.values()]
    assert max(ratios) == pytest.approx(0.3 / np.sqrt(2.0), abs=1e-6)
    assert sol.violation <= 1e-6


def test_posture_of_a_floating_base_robot() -> None:
    """PostureTask with q_indices (a joint's q index = its v index + 1 after the free
    flyer): e = q[q_indices] - target, and J v is its rate (finite differences along
    pin.integrate); without q_indices nq != nv is refused."""
    robot, q, v = humanoid()
    model = robot.model
    joints = [model.joints[j].idx_v for j in range(2, model.njoints)]
    q_indices = [model.joints[j].idx_q for j in range(2, model.njoints)]
    assert q_indices == [i + 1 for i in joints]
    target = pin.neutral(model)[q_indices]
    task = PostureTask(joints=joints, q_indices=q_indices, target=target, kp=1.0)
    e, J, bias = task.residual(robot.update(q, v))
    np.testing.assert_array_equal(e, q[q_indices] - target)
    dt = 1e-7
    e2, _, _ = task.residual(robot.update(pin.integrate(model, q, v * dt), v))
    np.testing.assert_allclose((e2 - e) / dt, J @ v, atol=1e-6)
    assert not bias.any()
    with pytest.raises(InvalidParameterError, match="q_indices"):
        PostureTask(joints=joints, target=target).residual(robot.update(q, v))
