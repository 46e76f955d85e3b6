"""Tests of the 3-D pose and rotation tasks (wbc.tasks.pose) and the log maps (wbc.kernels.lie).

Oracles: pinocchio's log3, log6, Jlog3, Jlog6 and frame accelerations; the tasks' own
error differentiated numerically along q(t) = q (+) t v of pinocchio's 3-D sample
humanoid (free flyer); the Python `residual` for the compiled rows.
"""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest

from wbc.exceptions import InvalidParameterError, ShapeError, UnknownNameError
from wbc.kernels.lie import log3, log6
from wbc.model import RobotModel
from wbc.stack import Stack
from wbc.tasks import PoseTask, RotationTask

RNG = np.random.default_rng(7)
ANGLES = (0.0, 1e-8, 1e-4, 1.0, np.pi - 1e-6)
FRAME = "rarm_effector_body"
MODEL = pin.buildSampleModelHumanoid()
ROBOT = RobotModel(MODEL, frames=(FRAME, "chest2_body"))


def _state(q=None, v=None):
    q = pin.randomConfiguration(MODEL, -np.ones(MODEL.nq), np.ones(MODEL.nq)) if q is None else q
    v = RNG.uniform(-1.0, 1.0, MODEL.nv) if v is None else v
    return q, v


def _pose(state, frame=FRAME) -> pin.SE3:
    f = state.frame(frame)
    return pin.SE3(f.rot.copy(), f.pos.copy())


def _near(M: pin.SE3, angle: float) -> pin.SE3:
    """M moved by a random twist whose rotation is `angle` [rad]."""
    axis = RNG.normal(size=3)
    xi = np.concatenate((RNG.normal(size=3) * 0.3, axis / np.linalg.norm(axis) * angle))
    return M * pin.exp6(xi)


def _tasks(target: pin.SE3 | None, **kw):
    """Every task type x reference frame, with `target` (its rotation for RotationTask)."""
    for ref in ("local", "world"):
        yield PoseTask("pose", frame=FRAME, reference_frame=ref, target=target, **kw)
        rot = None if target is None else target.rotation
        yield RotationTask("rot", frame=FRAME, reference_frame=ref, target=rot, **kw)


# ------------------------------------------------------------------------- log maps


@pytest.mark.parametrize("angle", ANGLES)
def test_log_maps_equal_pinocchio(angle: float) -> None:
    """log3 and log6 equal pinocchio's to 1e-12 on both sides of its series branches."""
    for _ in range(50):
        axis = RNG.normal(size=3)
        R = pin.exp3(axis / np.linalg.norm(axis) * angle)
        p = RNG.normal(size=3)
        w, out = np.empty(3), np.empty(6)
        theta = log3(np.ascontiguousarray(R).ravel(), w)
        np.testing.assert_allclose(w, pin.log3(R), rtol=0, atol=1e-12)
        if angle >= 1e-4:  # below, theta = sqrt(2 (1 - cos)) is round-off (as pinocchio's)
            assert theta == pytest.approx(np.linalg.norm(w), rel=1e-6)
        log6(np.ascontiguousarray(R).ravel(), p, out)
        np.testing.assert_allclose(out, pin.log6(pin.SE3(R, p)).vector, rtol=0, atol=1e-12)


def test_log3_of_a_slightly_non_orthonormal_matrix() -> None:
    """pinocchio re-orthonormalizes R first; so does the kernel."""
    R = pin.exp3(np.array([0.3, -0.2, 0.9])) + 1e-7 * RNG.normal(size=(3, 3))
    w = np.empty(3)
    log3(np.ascontiguousarray(R).ravel(), w)
    np.testing.assert_allclose(w, pin.log3(R), rtol=0, atol=1e-12)


# ----------------------------------------------------------- compiled rows = Python


@pytest.mark.parametrize("angle", [*ANGLES, None])
def test_row_kernels_equal_the_python_tasks(angle) -> None:
    """Every task x frame x mask x reference combination; targets at the test angles
    from the frame's pose (None: a random far target)."""
    state = ROBOT.update(*_state())
    T = pin.SE3.Random() if angle is None else _near(_pose(state), angle)
    masks = {6: ((1,) * 6, (1, 0, 1, 0, 1, 1), (0, 0, 0, 1, 0, 0), (0, 1, 0, 0, 0, 0)),
             3: ((1, 1, 1), (1, 0, 1), (0, 0, 1))}  # fmt: skip
    for cls, ref in itertools.product((PoseTask, RotationTask), ("local", "world")):
        n = cls._n
        for mask, has in itertools.product(masks[n], itertools.product((0, 1), repeat=3)):
            task = cls(
                "t", frame=FRAME, reference_frame=ref, mask=mask, kp=RNG.uniform(1, 50, n),
                kd=7.0, force_kp=300.0, force_kd=20.0,
                target=(T if n == 6 else T.rotation) if has[0] else None,
                target_vel=RNG.normal(size=n) if has[1] else None,
                target_acc=RNG.normal(size=n) if has[2] else None,
            )  # fmt: skip
            stack = Stack().add(task)
            eqs = stack.compute(state)
            assert not stack._layouts[()].python, "the kernel path was not taken"
            ref_eq = task.compute(state)
            for attr in ("J", "bias", "error", "acc_ref", "force_ref"):
                np.testing.assert_allclose(
                    getattr(eqs, attr), getattr(ref_eq, attr), rtol=1e-12, atol=1e-12,
                    err_msg=f"{task} {ref} {mask} {attr} {has}",
                )  # fmt: skip


def test_python_error_is_the_log_of_the_relative_motion() -> None:
    """e_local = log6(T^-1 M) (pinocchio), e_world = diag(R, R) e_local; the rotation
    task's error is the angular part; the kernels follow (previous test)."""
    state = ROBOT.update(*_state())
    M, T = _pose(state), pin.SE3.Random()
    xi = pin.log6(T.inverse() * M).vector
    R = M.rotation
    local = PoseTask("p", frame=FRAME, target=T).residual(state)[0]
    world = PoseTask("p", frame=FRAME, target=T, reference_frame="world").residual(state)[0]
    np.testing.assert_allclose(local, xi, atol=1e-12)
    np.testing.assert_allclose(world, np.concatenate((R @ xi[:3], R @ xi[3:])), atol=1e-12)
    rot = RotationTask("r", frame=FRAME, target=T.rotation, reference_frame="world")
    np.testing.assert_allclose(rot.residual(state)[0], pin.log3(R @ T.rotation.T), atol=1e-12)


# --------------------------------------------------- derivatives (finite differences)


def _along(q, v, t):
    return pin.integrate(MODEL, q, t * v)


def _errors(task, q, v, h):
    return [task.residual(ROBOT.update(_along(q, v, s), v))[0] for s in (-h, 0.0, h)]


def test_jacobian_is_the_twist_and_the_error_rate() -> None:
    """J v is the frame's twist in the task's axes (pinocchio's LOCAL or LWA frame
    velocity), and the error moves with edot = Jlog(E) J v (local; world: diag(R, R) of
    it plus omega x e per block): J v = edot at the target."""
    h = 1e-6
    for _ in range(3):
        q, v = _state()
        state = ROBOT.update(q, v)
        M, fid = _pose(state), MODEL.getFrameId(FRAME)
        data = MODEL.createData()
        pin.forwardKinematics(MODEL, data, q, v)
        twist = {
            "local": pin.getFrameVelocity(MODEL, data, fid, pin.LOCAL).vector,
            "world": pin.getFrameVelocity(MODEL, data, fid, pin.LOCAL_WORLD_ALIGNED).vector,
        }
        for target in (M, pin.SE3.Random()):
            for task in _tasks(target):
                e, J, _ = task.residual(state)
                rows = list(task.rows)
                np.testing.assert_allclose(J @ v, twist[task.reference_frame][rows], atol=1e-12)
                em, _, ep = _errors(task, q, v, h)
                edot = (ep - em) / (2 * h)
                E = target.inverse() * M
                if task._n == 6:
                    jl = pin.Jlog6(E) @ twist["local"]
                else:
                    jl = np.concatenate((np.zeros(3), pin.Jlog3(E.rotation) @ twist["local"][3:]))
                if task.local:
                    expected = jl
                else:
                    R, w = M.rotation, twist["world"][3:]
                    e6 = np.zeros(6)
                    e6[rows] = e
                    expected = np.concatenate(
                        [R @ jl[b : b + 3] + np.cross(w, e6[b : b + 3]) for b in (0, 3)]
                    )
                np.testing.assert_allclose(edot, expected[rows], atol=2e-6, err_msg=str(task))
                if target is M:
                    np.testing.assert_allclose(edot, J @ v, atol=2e-6)


def test_bias_is_the_derivative_of_J_v() -> None:
    """bias = d/dt (J) v along q (+) t v (qdd = 0): pinocchio's LOCAL spatial
    acceleration for local axes, the classical LWA acceleration for world axes."""
    h = 1e-6
    for _ in range(3):
        q, v = _state()
        state = ROBOT.update(q, v)
        data, fid = MODEL.createData(), MODEL.getFrameId(FRAME)
        pin.forwardKinematics(MODEL, data, q, v, np.zeros(MODEL.nv))
        acc = {
            "local": pin.getFrameAcceleration(MODEL, data, fid, pin.LOCAL).vector,
            "world": pin.getFrameClassicalAcceleration(
                MODEL, data, fid, pin.LOCAL_WORLD_ALIGNED
            ).vector,
        }
        for task in _tasks(pin.SE3.Random()):
            _, _, bias = task.residual(state)
            Jm = task.residual(ROBOT.update(_along(q, v, -h), v))[1]
            Jp = task.residual(ROBOT.update(_along(q, v, h), v))[1]
            np.testing.assert_allclose((Jp - Jm) @ v / (2 * h), bias, atol=2e-5, err_msg=str(task))
            np.testing.assert_allclose(
                bias, acc[task.reference_frame][list(task.rows)], atol=1e-10
            )


def test_second_derivative_of_the_local_error_at_the_target() -> None:
    """At the target (e = 0, Jlog = I, its rate times the twist = 0) the local error's
    second derivative along q (+) t v is J qdd + bias with qdd = 0: the bias."""
    h = 1e-4
    q, v = _state()
    state = ROBOT.update(q, v)
    for task in _tasks(_pose(state)):
        if not task.local:
            continue
        em, e0, ep = _errors(task, q, v, h)
        np.testing.assert_allclose(
            (ep - 2 * e0 + em) / h**2, task.residual(state)[2], atol=1e-5, err_msg=str(task)
        )


# ------------------------------------------------------------- masks and references


def test_mask_selects_rows_and_references_enter_the_law() -> None:
    """Masked rows of e, J, bias; 6-entry gains, rate and acceleration masked too:
    acc_ref = a_d - Kp e - Kd (J v - v_d), force_ref = a_d - Kp_f e - Kd_f (J v - v_d)."""
    q, v = _state()
    state = ROBOT.update(q, v)
    T = pin.SE3.Random()
    kp, kd = np.arange(1.0, 7.0), np.arange(10.0, 16.0)
    vd, ad = RNG.normal(size=6), RNG.normal(size=6)
    for ref in ("local", "world"):
        full = PoseTask("f", frame=FRAME, target=T, reference_frame=ref)
        e6, J6, b6 = full.residual(state)
        mask = (0, 1, 1, 0, 0, 1)
        rows = [1, 2, 5]
        task = PoseTask(
            "m", frame=FRAME, target=T, reference_frame=ref, mask=mask, kp=kp, kd=kd,
            force_kp=2 * kp, force_kd=kd, weights=np.arange(6.0), target_vel=vd,
            target_acc=pin.Motion(ad),
        )  # fmt: skip
        assert task.dim == 3 and task.rows == (1, 2, 5)
        np.testing.assert_array_equal(task.weights, [1.0, 2.0, 5.0])
        np.testing.assert_array_equal(task.target_vel, vd[rows])
        for eqs in (task.compute(state), Stack().add(task).compute(state)):
            np.testing.assert_allclose(eqs.error, e6[rows], atol=1e-12)
            np.testing.assert_allclose(eqs.J, J6[rows], atol=1e-12)
            np.testing.assert_allclose(eqs.bias, b6[rows], atol=1e-12)
            de = J6[rows] @ v - vd[rows]
            np.testing.assert_allclose(
                eqs.acc_ref, ad[rows] - kp[rows] * e6[rows] - kd[rows] * de, atol=1e-10
            )
            np.testing.assert_allclose(
                eqs.force_ref, ad[rows] - 2 * kp[rows] * e6[rows] - kd[rows] * de, atol=1e-10
            )
    rot = RotationTask("r", frame=FRAME, target=T.rotation, mask=(1, 0, 1), target_vel=vd[3:])
    e_rot = pin.log3(T.rotation.T @ state.frame(FRAME).rot)
    np.testing.assert_allclose(rot.residual(state)[0], e_rot[[0, 2]], atol=1e-12)
    np.testing.assert_array_equal(rot.target_vel, vd[[3, 5]])
    quat = RotationTask("q", frame=FRAME, target=pin.Quaternion(T.rotation))
    np.testing.assert_allclose(quat.target, T.rotation, atol=1e-15)


def test_no_target_means_no_error() -> None:
    state = ROBOT.update(*_state())
    for task in _tasks(None, kp=10.0):
        eqs = Stack().add(task).compute(state)
        np.testing.assert_array_equal(eqs.error, 0.0)
        np.testing.assert_array_equal(task.compute(state).error, 0.0)


def test_built_from_a_dict() -> None:
    """from_dict: a 4 x 4 homogeneous target, a nested-list rotation, mask, frames."""
    state = ROBOT.update(*_state())
    T = pin.SE3.Random()
    stack = Stack.from_dict({"tasks": [
        {"type": "pose", "name": "p", "frame": FRAME, "target": T.homogeneous.tolist(),
         "mask": [1, 1, 1, 0, 0, 1], "reference_frame": "world", "kp": 10.0},
        {"type": "rotation", "name": "r", "frame": FRAME, "target": T.rotation.tolist(),
         "kp": [1.0, 2.0, 3.0], "level": 1},
    ]})  # fmt: skip
    direct = (
        Stack()
        .add(PoseTask("p", frame=FRAME, target=T, mask=(1, 1, 1, 0, 0, 1),
                      reference_frame="world", kp=10.0))
        .add(RotationTask("r", frame=FRAME, target=T.rotation, kp=(1.0, 2.0, 3.0)), level=1)
    )  # fmt: skip
    a, b = stack.compute(state), direct.compute(state)
    for attr in ("J", "bias", "error", "acc_ref"):
        np.testing.assert_allclose(getattr(a, attr), getattr(b, attr), atol=1e-14)


# ------------------------------------------------------------------------ closed loop


@pytest.mark.parametrize("kind", ["pose local", "pose world", "rotation local", "rotation world"])
def test_pd_on_the_pose_converges(kind: str) -> None:
    """A 6-DoF fixed-base arm (pinocchio's sample manipulator) driven by
    qdd = J^+ (acc_ref - bias) for 2 s: the pose error drops more than 100x."""
    model = pin.buildSampleModelManipulator()
    robot = RobotModel(model, frames=("effector_body",))
    q0 = np.array([0.3, -0.6, 0.8, 0.4, -0.5, 0.2])
    # ~0.6 rad and 0.2 m away, on a path clear of the arm's singularities (J^+ needs them)
    goal = robot.update(q0 + np.array([0.3, 0.2, -0.25, 0.35, 0.25, -0.3]), np.zeros(6))
    T = _pose(goal, "effector_body")
    name, ref = kind.split()
    cls = PoseTask if name == "pose" else RotationTask
    task = cls("t", frame="effector_body", reference_frame=ref, kp=100.0, kd=20.0,
               target=T if name == "pose" else T.rotation)  # fmt: skip
    stack = Stack().add(task)
    q, v, dt = q0.copy(), np.zeros(6), 1e-3
    e0 = np.linalg.norm(stack.compute(robot.update(q, v)).error)
    for _ in range(2000):
        eqs = stack.compute(robot.update(q, v))
        qdd = np.linalg.pinv(eqs.J) @ (eqs.acc_ref - eqs.bias)
        v = v + dt * qdd
        q = pin.integrate(model, q, dt * v)
    e1 = np.linalg.norm(stack.compute(robot.update(q, v)).error)
    assert e0 > 0.5 and e1 < e0 / 1e4, (e0, e1)


# -------------------------------------------------------------------------- bad input


def test_bad_input_names_the_value() -> None:
    T = pin.SE3.Random()
    IPE = InvalidParameterError
    nan_p = pin.SE3(T.rotation, np.array([0, np.nan, 0]))
    scaled = pin.SE3(2 * T.rotation, T.translation)
    cases = [
        (InvalidParameterError, "pin.SE3 or a 4 x 4", dict(target="home")),
        (InvalidParameterError, "pin.SE3 or a 4 x 4", dict(target=pin.Quaternion(1, 0, 0, 0))),
        (ShapeError, r"shape \(4, 4\), got \(3, 3\)", dict(target=np.eye(3))),
        (InvalidParameterError, "last row", dict(target=np.eye(4) * 2)),
        (IPE, "finite", dict(target=nan_p)),
        (IPE, "rotation matrix", dict(target=scaled)),
        (IPE, r"mask must be 6 entries of 0 or 1.*0\.5", dict(mask=(1, 0.5, 0, 0, 0, 0))),
        (InvalidParameterError, "at least one 1", dict(mask=(0,) * 6)),
        (ShapeError, r"mask must have shape \(6\)", dict(mask=(1, 1, 1))),
        (UnknownNameError, "'body'", dict(reference_frame="body")),
        (ShapeError, "target_vel must have 6 entries", dict(target_vel=1.0)),
        (ShapeError, r"target_acc must be a number or 6 entries.*\[1, 2\]", {"target_acc": [1, 2]}),
        (IPE, "target_vel must be finite", dict(target_vel=[0, 0, np.nan, 0, 0, 0])),
        (ShapeError, r"kp must be a number or 6 entries", dict(kp=[1.0, 2.0])),
        (InvalidParameterError, "kd must be >= 0", dict(kd=-1.0)),
    ]  # fmt: skip
    for err, match, kw in cases:
        with pytest.raises(err, match=match):
            PoseTask("p", frame=FRAME, **kw)
    rot_cases = [
        (InvalidParameterError, "3 x 3 rotation matrix or a pin.Quaternion", dict(target=T)),
        (IPE, "unit norm.*normalize", dict(target=pin.Quaternion(0.7, 0.7, 0, 0))),
        (InvalidParameterError, "rotation matrix", dict(target=np.diag([1.0, 1.0, -1.0]))),
        (InvalidParameterError, "finite", dict(target=np.full((3, 3), np.nan))),
        (ShapeError, r"mask must have shape \(3\)", dict(mask=(1,) * 6)),
    ]  # fmt: skip
    for err, match, kw in rot_cases:
        with pytest.raises(err, match=match):
            RotationTask("r", frame=FRAME, **kw)
    task = PoseTask("p", frame=FRAME, target=T)
    with pytest.raises(ShapeError, match=r"target must have shape \(4, 4\)"):
        task.target = T.rotation.tolist()
    np.testing.assert_array_equal(task.target.homogeneous, T.homogeneous)  # unchanged


def test_an_untracked_frame_is_named() -> None:
    state = ROBOT.update(*_state())
    with pytest.raises(UnknownNameError, match="larm_effector_body"):
        Stack().add(PoseTask("p", frame="larm_effector_body")).compute(state)
