"""Surface contacts (wbc.contacts) on Talos: the corner frames, the wrench of the corner
forces against pinocchio's frame Jacobians, the corner rows as the sole's 6-D
acceleration, the CoP, the whole-contact normal-force bounds and the friction pyramids
binding at QP solutions, force references, declared contacts, and bad input.

The soles are levelled first (half sitting leaves them rolled by 1.7 mrad, the ankle
roll joints take it out): the constraints' normal is the world z, the wrench is in the
sole's axes, and the two agree when the sole lies flat, as the contact model assumes.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest

from wbc.constraints import CopLimit, FrictionCone, NormalForce
from wbc.contacts import SurfaceContact, corner_forces, generator_matrix, wrench
from wbc.exceptions import InvalidParameterError, UnknownNameError, WbcError
from wbc.model import Contact, RobotModel
from wbc.robots import TALOS_SOLE, TALOS_SOLES, load_robot, reference_configuration
from wbc.solvers import get_solver
from wbc.stack import Stack
from wbc.tasks.generic import ComTask, PostureTask

LENGTH, WIDTH = TALOS_SOLE
LWA, LOCAL = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED, pin.ReferenceFrame.LOCAL
RNG = np.random.default_rng(7)


@functools.cache
def talos(f_min: float = 0.0, f_max: float | None = None) -> RobotModel:
    soles = [SurfaceContact(s, LENGTH, WIDTH, f_min=f_min, f_max=f_max) for s in TALOS_SOLES]
    return load_robot("talos", contacts=soles)


@functools.cache
def level_soles() -> np.ndarray:
    """Half sitting with both soles level (roll and pitch of each sole taken out by its
    ankle joints leg_*_6 (roll) and leg_*_5 (pitch))."""
    robot = talos()
    m, d = robot.model, robot.model.createData()
    q = reference_configuration(robot)
    for _ in range(3):
        pin.framesForwardKinematics(m, d, q)
        for side in ("left", "right"):
            rpy = pin.rpy.matrixToRpy(d.oMf[m.getFrameId(f"{side}_sole_link")].rotation)
            q[m.joints[m.getJointId(f"leg_{side}_6_joint")].idx_q] -= rpy[0]
            q[m.joints[m.getJointId(f"leg_{side}_5_joint")].idx_q] -= rpy[1]
    pin.framesForwardKinematics(m, d, q)
    for s in TALOS_SOLES:
        assert np.abs(d.oMf[m.getFrameId(s)].rotation[2, :2]).max() < 1e-14
    return q


def standing_stack(robot: RobotModel, acc=(0.0, 0.0, 0.0), constraints=()) -> Stack:
    """The CoM asked to accelerate by `acc` [m/s^2] (level 0) above the half-sitting
    posture (level 1; weight 1e-4, for wqp, which flattens the levels)."""
    q0 = level_soles()
    state = robot.update(q0, np.zeros(robot.nv))
    joints = list(range(6, robot.nv))
    stack = Stack().add(ComTask(kp=0.0, kd=0.0, target=state.com, target_acc=list(acc)))
    stack.add(PostureTask(target=q0[7:], joints=joints, q_indices=[j + 1 for j in joints],
                          kp=10.0, kd=5.0), level=1, weight=1e-4)  # fmt: skip
    for c in constraints:
        stack.constrain(c)
    return stack


def corner_normals(sol, state) -> np.ndarray:
    """Each active sole's four corner forces (4, 3) in world axes, by sole."""
    lam = sol.x[state.nv + state.na :]
    return {s: lam[sl].reshape(4, 3) for s, (_, sl) in state.contact_set.surfaces.items()}


# ---------------------------------------------------------------- geometry and wrench


def test_corner_frames_sit_at_the_sole_corners_and_the_input_model_is_kept() -> None:
    """The corners are OP_FRAME children of the sole at (+-L/2, +-W/2, 0) in its axes, in
    TSID's order (-,-), (-,+), (+,-), (+,+); the model passed in gets no frame."""
    robot = talos()
    m, d = robot.model, robot.model.createData()
    q = pin.integrate(m, level_soles(), 0.1 * RNG.standard_normal(m.nv))
    pin.framesForwardKinematics(m, d, q)
    for sole in TALOS_SOLES:
        oMs = d.oMf[m.getFrameId(sole)]
        for i, (sx, sy) in enumerate(((-1, -1), (-1, 1), (1, -1), (1, 1))):
            name = f"{sole}/corner_{i}"
            frame = m.frames[m.getFrameId(name)]
            assert frame.type == pin.FrameType.OP_FRAME
            assert frame.parentJoint == m.frames[m.getFrameId(sole)].parentJoint
            expected = oMs.act(np.array([sx * LENGTH / 2, sy * WIDTH / 2, 0.0]))
            np.testing.assert_allclose(d.oMf[m.getFrameId(name)].translation, expected,
                                       atol=1e-15)  # fmt: skip
    model = pin.buildSampleModelHumanoid()
    before = model.nframes
    robot = RobotModel(model, contacts=[SurfaceContact("rleg_effector_body", 0.2, 0.1)])
    assert model.nframes == before and robot.model.nframes == before + 4
    assert robot.model.existFrame("rleg_effector_body/corner_3")


def test_wrench_of_the_corner_forces_is_what_the_frame_jacobian_transmits() -> None:
    """J_sole,LOCAL^T [F; tau] == sum_i J_corner_i,LWA,lin^T f_i (pinocchio's Jacobians)
    for random corner forces at a random state: the corner forces and the wrench act on
    the robot alike; G is TSID's generator matrix; the CoP is sum p_i f_zi / sum f_zi."""
    robot = talos()
    contact = robot.contacts["left_sole_link"]
    m, d = robot.model, robot.model.createData()
    q = pin.integrate(m, level_soles(), 0.2 * RNG.standard_normal(m.nv))
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    fid = m.getFrameId("left_sole_link")
    J_sole = pin.getFrameJacobian(m, d, fid, LOCAL)
    R = d.oMf[fid].rotation
    for _ in range(5):
        f = RNG.uniform(-50.0, 50.0, (4, 3)) + np.array([0.0, 0.0, 100.0])
        w = wrench(contact, R, f)
        tau_corners = sum(
            pin.getFrameJacobian(m, d, m.getFrameId(n), LWA)[:3].T @ f[i]
            for i, n in enumerate(contact.corner_frames)
        )
        np.testing.assert_allclose(J_sole.T @ np.concatenate((w.force, w.torque)),
                                   tau_corners, atol=1e-10)  # fmt: skip
        local = f @ R  # rows R^T f_i
        np.testing.assert_allclose(w.force, local.sum(0), atol=1e-12)
        P = contact.points
        np.testing.assert_allclose(w.torque, np.cross(P, local).sum(0), atol=1e-12)
        np.testing.assert_allclose(w.cop, (P[:, :2] * local[:, 2:]).sum(0) / local[:, 2].sum(),
                                   atol=1e-14)  # fmt: skip
    G = generator_matrix(contact.points)
    for i, p in enumerate(contact.points):  # [I; [p]x] blocks, [p]x y = p x y
        y = RNG.standard_normal(3)
        np.testing.assert_array_equal(G[:3, 3 * i : 3 * i + 3], np.eye(3))
        np.testing.assert_allclose(G[3:, 3 * i : 3 * i + 3] @ y, np.cross(p, y), atol=1e-15)
    # the least-norm corner forces of a wrench give back that wrench
    F, tau = np.array([10.0, -5.0, 400.0]), np.array([3.0, -8.0, 1.0])
    back = wrench(contact, R, corner_forces(contact, R, F, tau))
    np.testing.assert_allclose(np.concatenate(back[:2]), np.concatenate((F, tau)), atol=1e-10)


def test_state_rows_are_the_corners_and_hold_the_soles_6d_acceleration() -> None:
    """The State's Jc rows are pinocchio's corner Jacobians; the 12 rows of a sole are
    consistent (rank 6) even while it turns, and any qdd meeting them leaves the sole's
    classical acceleration (linear and angular, pinocchio) at zero."""
    robot = talos()
    m, d = robot.model, robot.model.createData()
    q = pin.integrate(m, level_soles(), 0.1 * RNG.standard_normal(m.nv))
    v = RNG.standard_normal(m.nv)  # the soles turn at ~1 rad/s
    state = robot.update(q, v)
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    for name, sl in zip(state.contact_set.names, state.contact_set.offsets.values(), strict=True):
        np.testing.assert_allclose(state.Jc[sl], pin.getFrameJacobian(m, d, m.getFrameId(name),
                                   LWA)[:3], atol=1e-12)  # fmt: skip
    qdd, *_ = np.linalg.lstsq(state.Jc, -state.contact_drift, rcond=None)
    np.testing.assert_allclose(state.Jc @ qdd, -state.contact_drift, atol=1e-12)
    assert np.linalg.matrix_rank(state.Jc) == 12
    pin.forwardKinematics(m, d, q, v, qdd)
    for sole in TALOS_SOLES:
        a = pin.getFrameClassicalAcceleration(m, d, m.getFrameId(sole), LWA)
        np.testing.assert_allclose(a.vector, 0.0, atol=1e-10)
        w = pin.getFrameVelocity(m, d, m.getFrameId(sole), LWA).angular
        assert np.linalg.norm(w) > 0.3


# ---------------------------------------------------------------- at QP solutions


def test_talos_stands_on_its_soles_with_the_contact_forces_as_wrenches() -> None:
    """hqp, both soles: the dynamics hold with the corner forces, whose torques are the
    soles' wrenches through their frame Jacobians; the normal forces carry m (g + a_z);
    each CoP is on its sole; forces are the corners' sums."""
    robot = talos()
    q0 = level_soles()
    state = robot.update(q0, np.zeros(robot.nv))
    stack = standing_stack(robot, (0.0, 0.0, -1.0), [FrictionCone(0.7), NormalForce()])
    sol = get_solver("hqp").solve(stack, state)
    lam = sol.x[state.nv + state.na :]
    np.testing.assert_allclose(state.M @ sol.qdd + state.h,
                               robot.actuation @ sol.tau + state.Jc.T @ lam, atol=1e-8)  # fmt: skip
    m, d = robot.model, robot.model.createData()
    pin.computeJointJacobians(m, d, q0)
    pin.updateFramePlacements(m, d)
    transmitted = sum(pin.getFrameJacobian(m, d, m.getFrameId(s), LOCAL).T
                      @ np.concatenate(sol.wrenches[s][:2]) for s in TALOS_SOLES)  # fmt: skip
    np.testing.assert_allclose(transmitted, state.Jc.T @ lam, atol=1e-8)
    total = sum(sol.forces[s][2] for s in TALOS_SOLES)  # momentum: m (g + com_ddot_z)
    assert total == pytest.approx(state.mass * (9.81 + (state.J_com @ sol.qdd)[2]), rel=1e-12)
    assert np.abs(sol.residuals["com"]).max() < 1e-6  # com_ddot = (0, 0, -1)
    for s in TALOS_SOLES:
        w = sol.wrenches[s]
        np.testing.assert_allclose(sol.forces[s], w.force, atol=1e-9)  # the sole is level
        assert abs(w.cop[0]) <= LENGTH / 2 and abs(w.cop[1]) <= WIDTH / 2
    assert sol.violation <= 1e-9


@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_cop_stays_on_the_sole_when_the_corner_forces_are_unilateral(name: str) -> None:
    """A CoM accelerating forward at 2 m/s^2 needs a CoP behind the heels (about 0.21 m
    back) without constraints; with NormalForce every corner pushes, both CoPs are on
    their soles and the heels' edge binds."""
    robot = talos()
    state = robot.update(level_soles(), np.zeros(robot.nv))
    free = get_solver(name).solve(standing_stack(robot, (2.0, 0.0, 0.0)), state)
    assert min(free.wrenches[s].cop[0] for s in TALOS_SOLES) < -LENGTH / 2 - 0.05
    sol = get_solver(name).solve(standing_stack(robot, (2.0, 0.0, 0.0), [NormalForce()]), state)
    for s, f in corner_normals(sol, state).items():
        assert f[:, 2].min() >= -1e-9
        cop = sol.wrenches[s].cop
        assert abs(cop[0]) <= LENGTH / 2 + 1e-9 and abs(cop[1]) <= WIDTH / 2 + 1e-9
        assert cop[0] == pytest.approx(-LENGTH / 2, abs=1e-9)  # on the heels' edge
    assert sol.violation <= 1e-9


@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_normal_force_bounds_bind_on_the_whole_contact(name: str) -> None:
    """f_max = 300 N per sole (the robot weighs 886 N): the sum of each sole's corner
    normal forces is 300 N while a corner carries more than 300 / 4 N (the bound is on
    the sum, not per corner), and the CoM sinks. f_min = 600 N with f_max = 1000 N:
    each sole's sum >= 600 N, which a CoM held still (886 N) cannot give both: they
    push to 600 N, the CoM rises."""
    robot = talos(f_max=300.0)
    state = robot.update(level_soles(), np.zeros(robot.nv))
    sol = get_solver(name).solve(standing_stack(robot, constraints=[NormalForce()]), state)
    for f in corner_normals(sol, state).values():
        assert f[:, 2].sum() == pytest.approx(300.0, abs=1e-7)
        assert f[:, 2].max() > 300.0 / 4 + 1.0
    assert sol.residuals["com"][2] < -2.0  # sinking, m (g + a_z) = 600 N
    assert sol.violation <= 1e-9
    robot = talos(f_min=600.0, f_max=1000.0)
    state = robot.update(level_soles(), np.zeros(robot.nv))
    sol = get_solver(name).solve(standing_stack(robot, constraints=[NormalForce()]), state)
    for s in TALOS_SOLES:
        assert sol.forces[s][2] == pytest.approx(600.0, abs=1e-7)
    assert sol.residuals["com"][2] > 3.0
    assert sol.violation <= 1e-9


@pytest.mark.parametrize("pyramid", ["inscribed", "circumscribed"])
def test_friction_pyramids_bind_and_hold_the_net_force(pyramid: str) -> None:
    """The CoM asked 4 m/s^2 forward at mu = 0.3: friction binds. Inscribed: at each
    corner |f_x|, |f_y| <= mu/sqrt2 f_z, so the friction ratio |F_t| / (mu F_z) of each
    sole's net force is <= 1. Circumscribed (TSID's): |f_x|, |f_y| <= mu f_z at each
    corner and on the net force, and a corner binds at mu exactly."""
    robot, mu = talos(), 0.3
    state = robot.update(level_soles(), np.zeros(robot.nv))
    cone = FrictionCone(mu, pyramid=pyramid)
    stack = standing_stack(robot, (4.0, 0.0, 0.0), [NormalForce(), cone])
    sol = get_solver("hqp").solve(stack, state)
    assert np.abs(sol.residuals["com"]).max() > 0.1  # the cone keeps the CoM from it
    side = mu / np.sqrt(2.0) if pyramid == "inscribed" else mu
    binding = 0.0
    for s, f in corner_normals(sol, state).items():
        assert f[:, 2].min() >= -1e-9
        f = f[f[:, 2] > 1e-6]  # the unloaded corners (f = 0 to rounding) have no ratio
        ratio = np.abs(f[:, :2]).max(axis=1) / f[:, 2]
        assert ratio.max() <= side * (1 + 1e-9)
        binding = max(binding, ratio.max())
        F = sol.forces[s]
        if pyramid == "inscribed":
            assert np.hypot(F[0], F[1]) / (mu * F[2]) <= 1.0 + 1e-9
        else:
            assert np.abs(F[:2]).max() / F[2] <= mu * (1 + 1e-9)
            assert np.hypot(F[0], F[1]) / F[2] <= np.sqrt(2.0) * mu * (1 + 1e-9)
    assert binding == pytest.approx(side, rel=1e-9)
    assert sol.violation <= 1e-9


def test_the_force_term_picks_the_least_norm_split_and_references_move_it() -> None:
    """The contact-force term acts on the internal forces (P: the projector onto
    null(U^T Jc^T), computed here by SVD) only: without inequalities and torque tasks
    the split is the least-norm one, P lambda = 0; a reference (70 % of the weight on
    the left sole, 30 % on the right, each sole's centred) moves it to P (lambda -
    lambda_ref) = 0 and leaves the motion (qdd) and the net wrench unchanged. So the
    left sole's share moves toward 70 % only as far as internal forces can take it:
    the net roll moment, which the motion fixes, ties the soles' vertical forces."""
    robot = talos()
    state = robot.update(level_soles(), np.zeros(robot.nv))
    S = robot.actuation
    U = np.linalg.svd(S)[0][:, S.shape[1] :]
    A = U.T @ state.Jc.T
    _, sv, Vt = np.linalg.svd(A)
    N = Vt[int(np.sum(sv > 1e-10 * sv[0])) :].T
    P = N @ N.T
    solver = get_solver("hqp")
    plain = solver.solve(standing_stack(robot), state)
    lam = plain.x[state.nv + state.na :]
    assert np.abs(P @ lam).max() <= 1e-6 * np.abs(lam).max()
    weight = state.mass * 9.81
    solver.set_force_reference("left_sole_link", [0.0, 0.0, 0.7 * weight])
    solver.set_force_reference("right_sole_link", [0.0, 0.0, 0.3 * weight])
    moved = solver.solve(standing_stack(robot), state)
    lam2 = moved.x[state.nv + state.na :]
    ref = np.concatenate([np.tile([0.0, 0.0, share * weight / 4], 4) for share in (0.7, 0.3)])
    assert np.abs(P @ (lam2 - ref)).max() <= 1e-6 * np.abs(lam2).max()
    share = [sol.forces["left_sole_link"][2] / sum(f[2] for f in sol.forces.values())
             for sol in (plain, moved)]  # fmt: skip
    assert share[0] == pytest.approx(0.5, abs=0.02) and share[1] > share[0] + 0.05
    np.testing.assert_allclose(moved.qdd, plain.qdd, atol=1e-9)
    np.testing.assert_allclose(sum(moved.forces.values()), sum(plain.forces.values()),
                               atol=1e-7)  # fmt: skip
    # the kernel's term is P W P
    ws = next(ws for e in solver.formulation._workspaces.values() for ws in e[1].values())
    np.testing.assert_allclose(ws.arrays["Hl"], 1e-5 * P, atol=1e-18)
    solver.set_force_reference("left_sole_link", None)  # back to the least-norm split
    solver.set_force_reference("right_sole_link", None)
    again = solver.solve(standing_stack(robot), state)
    np.testing.assert_allclose(again.x, plain.x, atol=1e-9)


# ---------------------------------------------------------------- declared once


def test_declared_contacts_are_active_unless_the_update_says_otherwise() -> None:
    robot = talos()
    q, v = level_soles(), np.zeros(robot.nv)
    assert robot.update(q, v).nk == 24  # both soles, four 3-D corners each
    assert robot.update(q, v, ()).nk == 0  # flight
    left = robot.update(q, v, ("left_sole_link",))
    assert left.nk == 12 and tuple(left.contact_set.surfaces) == ("left_sole_link",)
    sol = get_solver("wqp").solve(standing_stack(robot), robot.update(q, v))
    assert set(sol.forces) == set(TALOS_SOLES) and set(sol.wrenches) == set(TALOS_SOLES)
    assert sum(f[2] for f in sol.forces.values()) == pytest.approx(886.0, abs=1.0)
    assert not get_solver("wqp").solve(standing_stack(robot), robot.update(q, v, ())).forces


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"length": 0.0}, "length must be > 0 [m], got 0.0"),
        ({"length": -0.2}, "length must be > 0 [m], got -0.2"),
        ({"width": float("nan")}, "width must be finite, got nan"),
        ({"width": float("inf")}, "width must be finite, got inf"),
        ({"length": "long"}, "length must be a real number, got 'long'"),
        ({"mu": 0.0}, "mu must be > 0, got 0.0"),
        ({"mu": float("nan")}, "mu must be finite, got nan"),
        ({"f_min": -1.0}, "f_min must be >= 0 [N], got -1.0"),
        ({"f_min": float("inf")}, "f_min must be finite, got inf"),
        ({"f_max": 0.0}, "f_max must be > 0 [N], got 0.0"),
        ({"f_max": float("inf")}, "f_max must be finite, got inf"),
        ({"f_max": float("nan")}, "f_max must be finite, got nan"),
        ({"f_min": 500.0, "f_max": 400.0}, "f_min must be <= f_max, got f_min=500.0 > f_max=400.0"),
        ({"normal_axis": 3}, "normal_axis must be 0, 1 or 2, got 3"),
    ],
)
def test_bad_surface_contacts_name_the_value(kwargs, needle) -> None:
    args = {"length": 0.2, "width": 0.1, **kwargs}
    with pytest.raises(InvalidParameterError) as err:
        SurfaceContact("left_sole_link", **args)
    assert isinstance(err.value, WbcError) and needle in str(err.value)


def test_unknown_names_list_the_close_matches() -> None:
    model = talos().model
    with pytest.raises(UnknownNameError, match="did you mean 'left_sole_link'"):
        RobotModel(model, contacts=[SurfaceContact("left_sole_lnk", 0.2, 0.1)])
    robot = talos()
    q, v = level_soles(), np.zeros(robot.nv)
    with pytest.raises(UnknownNameError, match="did you mean 'left_sole_link'"):
        robot.update(q, v, ("left_sole",))
    with pytest.raises(UnknownNameError, match="did you mean 'leg_left_4_joint'"):
        robot.joint_indices(["leg_left4_joint"])
    assert robot.joint_indices(["leg_left_4_joint"]) == ([9], [10])
    with pytest.raises(InvalidParameterError, match="root_joint"):
        robot.joint_indices(["root_joint"])
    solver = get_solver("wqp")
    solver.set_force_reference("right_sole", [0.0, 0.0, 400.0])
    with pytest.raises(UnknownNameError, match="did you mean 'right_sole_link'"):
        solver.solve(standing_stack(robot), robot.update(q, v))
    solver = get_solver("wqp")
    solver.set_force_reference("right_sole_link", [0.0, 400.0])
    with pytest.raises(InvalidParameterError, match="has 2 entries, the contact 12"):
        solver.solve(standing_stack(robot), robot.update(q, v))
    with pytest.raises(InvalidParameterError, match="weight must be >= 0"):
        solver.set_force_reference("right_sole_link", None, weight=-1.0)
    with pytest.raises(UnknownNameError, match="circumscribed"):
        FrictionCone(0.5, pyramid="outer")
    with pytest.raises(InvalidParameterError, match="surface contact"):
        get_solver("wqp").solve(standing_stack(robot, constraints=[CopLimit(0.2, 0,
                                "left_sole_link")]), robot.update(q, v))  # fmt: skip
    with pytest.raises(InvalidParameterError, match="point"):
        RobotModel(model, base_contact=SurfaceContact("left_sole_link", 0.2, 0.1))
    with pytest.raises(InvalidParameterError, match="already has a frame"):
        RobotModel(model, contacts=[SurfaceContact("left_sole_link", 0.2, 0.1)])
    with pytest.raises(InvalidParameterError, match="Contact or SurfaceContact"):
        RobotModel(model, contacts=["left_sole_link"])
    with pytest.raises(InvalidParameterError, match="exceeds f_max"):
        get_solver("wqp").solve(standing_stack(talos(f_max=300.0), constraints=[NormalForce(
            400.0)]), talos(f_max=300.0).update(q, v))  # fmt: skip
    # a point contact still takes a point force reference
    points = load_robot("talos", contact_type="point")
    solver = get_solver("wqp")
    solver.set_force_reference("left_sole_link", [0.0, 0.0, 600.0])
    solver.solve(standing_stack(points), points.update(reference_configuration(points),
                                                       np.zeros(38)))  # fmt: skip
    assert isinstance(points.contacts["left_sole_link"], Contact)


def test_generator_matrix_is_the_sum_and_the_moment_of_the_forces():
    """G f = [sum f_i; sum p_i x f_i] for points off the sole plane too (z != 0)."""
    rng = np.random.default_rng(8)
    points, forces = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    w = generator_matrix(points) @ forces.ravel()
    np.testing.assert_allclose(w[:3], forces.sum(axis=0), atol=1e-14)
    np.testing.assert_allclose(w[3:], np.cross(points, forces).sum(axis=0), atol=1e-14)


def test_wrench_cop_of_a_light_contact_and_nan_when_it_does_not_push() -> None:
    """The CoP is sum f_zi p_i / F_z for any F_z > 0 (0.5 N here), and a (2,) float NaN
    when the corners' net normal force is 0 or pulls."""
    contact = SurfaceContact("s", 0.2, 0.1)
    corners = np.array([(-0.1, -0.05), (-0.1, 0.05), (0.1, -0.05), (0.1, 0.05)])
    fz = np.array([0.05, 0.1, 0.15, 0.2])  # 0.5 N in all
    forces = np.column_stack((np.full(4, 0.01), np.full(4, -0.02), fz))
    w = wrench(contact, np.eye(3), forces)
    np.testing.assert_allclose(w.force, forces.sum(axis=0), atol=1e-15)
    np.testing.assert_allclose(w.cop, fz @ corners / fz.sum(), atol=1e-15)
    for total in (0.0, -0.5):
        pull = forces.copy()
        pull[:, 2] = total / 4
        cop = wrench(contact, np.eye(3), pull).cop
        assert cop.shape == (2,) and cop.dtype == np.float64 and np.isnan(cop).all()


def test_surface_contact_stores_its_checked_values_as_floats() -> None:
    """Integers in, floats stored (the checked values replace the given ones); f_min may
    equal f_max."""
    c = SurfaceContact("s", 1, 2, mu=3, f_min=400, f_max=400)
    values = (c.length, c.width, c.mu, c.f_min, c.f_max)
    assert values == (1.0, 2.0, 3.0, 400.0, 400.0)
    assert all(type(x) is float for x in values)


@pytest.mark.parametrize("normal_axis", [0, 1, 2])
def test_corner_contacts_carry_the_normal_axis_and_mu(normal_axis: int) -> None:
    """Every world axis may be the normal; the four corner contacts hold 3-D forces with
    the surface contact's normal axis and mu."""
    for mu in (0.3, 1.0):
        c = SurfaceContact("s", 0.2, 0.1, mu=mu, normal_axis=normal_axis)
        corners = c.corner_contacts()
        assert [k.frame for k in corners] == list(c.corner_frames)
        for k in corners:
            assert (k.axes, k.normal_axis, k.mu) == ((0, 1, 2), normal_axis, mu)


@pytest.mark.parametrize("pyramid", ["inscribed", "circumscribed"])
def test_friction_rows_of_a_sole_are_its_corners_pyramids_side_by_side(pyramid: str) -> None:
    """FrictionCone's rows over a sole's 12 corner forces: corner i's pyramid rows act
    on corner i's force only, in corner order."""
    robot = talos()
    state = robot.update(level_soles(), np.zeros(robot.nv))
    cone = FrictionCone(0.6, pyramid=pyramid)
    contact = robot.contacts["left_sole_link"]
    rows = cone.surface_rows(contact, state)
    corners = [cone.force_rows(c, state) for c in state.robot._corners[contact.frame]]
    f = RNG.normal(size=(4, 3))
    np.testing.assert_allclose(rows.K @ f.ravel(),
                               np.concatenate([c.K @ fi for c, fi in zip(corners, f, strict=True)]),
                               atol=1e-15)  # fmt: skip
    np.testing.assert_array_equal(rows.hi, np.concatenate([c.hi for c in corners]))
    assert all(np.abs(c.K).sum() > 0 for c in corners)


def test_normal_force_rows_of_a_sole_and_a_fixed_total() -> None:
    """NormalForce on a sole: each corner's f_n >= 0 (rows 0-3), and f_min <= the sum <=
    f_max (row 4), which may fix the total (f_min = f_max)."""
    robot = talos()
    state = robot.update(level_soles(), np.zeros(robot.nv))
    contact = SurfaceContact("left_sole_link", LENGTH, WIDTH, f_min=400.0, f_max=400.0)
    rows = NormalForce(0.0).surface_rows(contact, state)
    np.testing.assert_array_equal(rows.lo, [0.0, 0.0, 0.0, 0.0, 400.0])
    np.testing.assert_array_equal(rows.hi, [np.inf] * 4 + [400.0])
    f = RNG.normal(size=(4, 3))
    np.testing.assert_allclose(rows.K @ f.ravel(), np.r_[f[:, 2], f[:, 2].sum()], atol=1e-14)
