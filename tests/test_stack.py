"""Tests of wbc.stack: levels, weights, projected flags, dict configs, the task registry."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.apps.bench import biped_scenario
from wbc.constraints import FrictionCone, TorqueLimit
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.solvers import get_solver
from wbc.stack import Stack, register_task
from wbc.task import Task, TaskEquation
from wbc.tasks.generic import ComTask, FrameTask, OrientationTask, TorqueTask

CONFIG = {
    "tasks": [
        {"type": "com", "name": "com", "axes": [0, 2], "kp": 100.0, "kd": 20.0, "level": 0},
        {
            "type": "frame",
            "name": "foot",
            "frame": "swing_foot",
            "axes": [0, 2],
            "kp": 400.0,
            "kd": 40.0,
            "level": 1,
            "weight": 2.0,
        },
        {
            "type": "orientation",
            "name": "trunk",
            "frame": "hip",
            "target": 1.5708,
            "kp": 200.0,
            "kd": 30.0,
            "level": 1,
        },
        {
            "type": "torque",
            "name": "torque",
            "weights": [10, 1, 1, 1, 1],
            "level": 2,
            "weight": 1e-4,
            "projected": False,
        },
    ],
    "constraints": [
        {"type": "torque_limit", "upper": 400.0},
        {"type": "friction_cone", "mu": 0.7},
    ],
}


def code_stack() -> Stack:
    return (
        Stack()
        .add(ComTask("com", axes=(0, 2), kp=100.0, kd=20.0), level=0)
        .add(FrameTask("foot", frame="swing_foot", axes=(0, 2), kp=400.0, kd=40.0), 1, 2.0)
        .add(OrientationTask("trunk", frame="hip", target=1.5708, kp=200.0, kd=30.0), level=1)
        .add(TorqueTask("torque", weights=(10, 1, 1, 1, 1)), 2, 1e-4, projected=False)
        .constrain(TorqueLimit(400.0))
        .constrain(FrictionCone(0.7))
    )


def test_levels_weights_and_flags() -> None:
    stack = code_stack()
    assert [lev.index for lev in stack.levels] == [0, 1, 2]
    assert [t.name for t in stack.tasks] == ["com", "foot", "trunk", "torque"]
    assert stack.levels[1].weights == [2.0, 1.0]
    assert [lev.projected for lev in stack.levels] == [True, True, False]
    assert stack.task("foot").frame == "swing_foot"
    version = stack.version
    removed = stack.remove("foot")
    assert removed.name == "foot" and stack.version > version
    assert [t.name for t in stack.levels[1].tasks] == ["trunk"]
    stack.remove("trunk")
    assert [lev.index for lev in stack.levels] == [0, 2]
    assert "com" in repr(stack)


def test_add_validation() -> None:
    stack = Stack().add(ComTask("com"), level=3)
    with pytest.raises(InvalidParameterError, match="already"):
        stack.add(ComTask("com"))
    with pytest.raises(InvalidParameterError, match="level"):
        stack.add(ComTask("c2"), level=-1)
    with pytest.raises(InvalidParameterError, match="weight"):
        stack.add(ComTask("c3"), weight=0.0)
    with pytest.raises(InvalidParameterError, match="projected"):
        stack.add(ComTask("c4"), level=3, projected=False)
    with pytest.raises(InvalidParameterError, match="Task"):
        stack.add("com")  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="Constraint"):
        stack.constrain(object())  # type: ignore[arg-type]
    with pytest.raises(UnknownNameError, match="com"):
        stack.task("nope")
    with pytest.raises(UnknownNameError):
        stack.remove("nope")


@pytest.mark.filterwarnings("ignore::wbc.exceptions.ConstraintIgnoredWarning")  # nullspace
def test_dict_stack_equals_code_stack() -> None:
    from_dict, from_code = Stack.from_dict(CONFIG), code_stack()
    assert from_dict.describe() == from_code.describe()
    sc = biped_scenario(constraints=False)
    state = sc.robot.update(*sc.states["single"][3])
    for name in ("nullspace", "wqp", "hqp"):
        a = get_solver(name).solve(from_dict, state)
        b = get_solver(name).solve(from_code, state)
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-9)  # BLAS: alignment


def test_unknown_types_list_the_registered_ones() -> None:
    with pytest.raises(UnknownNameError) as err:
        Stack.from_dict({"tasks": [{"type": "teleport", "name": "t"}]})
    assert "com" in err.value.available and "teleport" in str(err.value)
    with pytest.raises(UnknownNameError, match="torque_limit"):
        Stack.from_dict({"constraints": [{"type": "gravity_off"}]})


def test_bad_configs() -> None:
    with pytest.raises(InvalidParameterError, match="mapping"):
        Stack.from_dict([])  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="levels"):
        Stack.from_dict({"levels": []})
    with pytest.raises(InvalidParameterError, match=r"'com'.*kq"):
        Stack.from_dict({"tasks": [{"type": "com", "kq": 1.0}]})
    with pytest.raises(InvalidParameterError, match="tasks\\[0\\]"):
        Stack.from_dict({"tasks": ["com"]})
    with pytest.raises(InvalidParameterError, match="torque_limit"):
        Stack.from_dict({"constraints": [{"type": "torque_limit", "uper": 1.0}]})


def test_register_task() -> None:
    with pytest.raises(InvalidParameterError, match="already registered"):

        @register_task("com")
        class Other(ComTask):
            pass

    with pytest.raises(InvalidParameterError, match="Task subclass"):
        register_task("x")(int)


class Sometimes(Task):
    """Active only when the CoM is above 2 m (never, for the biped)."""

    def __init__(self) -> None:
        super().__init__("sometimes", 1)

    def is_active(self, state) -> bool:
        return bool(state.com[2] > 2.0)

    def residual(self, state):
        return np.zeros(1), state.J_com[2:], state.com_drift[2:]


def test_compute_skips_inactive_tasks_and_empty_levels() -> None:
    sc = biped_scenario()
    state = sc.robot.update(*sc.states["single"][0])
    stack = Stack().add(ComTask("com", axes=(0, 2))).add(Sometimes(), level=4)
    levels = stack.compute(state)
    assert [lev.index for lev in levels] == [0]
    assert [eq.name for eq in levels[0].equations] == ["com"]


class Custom(Task):
    """An acceleration task with its own `compute` (references not from the PD law)."""

    def __init__(self) -> None:
        super().__init__("custom", 1, kp=50.0)

    def residual(self, state):
        return state.com[2:] - 1.0, state.J_com[2:], state.com_drift[2:]

    def compute(self, state):
        eq = super().compute(state)
        return TaskEquation(eq.name, eq.J, eq.bias, eq.acc_ref + 1.0, eq.force_ref - 2.0,
                            eq.error)  # fmt: skip


def _assert_batched_equals_per_task(stack: Stack, state) -> None:
    eqs = stack.compute(state)
    by_name = {eq.name: eq for eq in eqs.equations}
    row = 0
    for lev in eqs:
        for task in lev.tasks:
            ref = task.compute(state)
            got = by_name[task.name]
            for attr in ("J", "bias", "acc_ref", "force_ref", "error"):
                np.testing.assert_allclose(getattr(got, attr), getattr(ref, attr), atol=1e-12)
            if task.space == "acceleration":
                sl = slice(row, row + task.dim)
                np.testing.assert_allclose(eqs.acc_ref[sl], ref.acc_ref, atol=1e-12)
                np.testing.assert_allclose(eqs.J[sl], ref.J, atol=1e-12)
                row += task.dim
    assert row == eqs.J.shape[0]


def test_batched_references_equal_each_tasks_own_and_follow_changes() -> None:
    """The stacked PD evaluation equals Task.compute task by task, also after gains,
    row weights, targets or activity change (the cached layout must see them)."""
    sc = biped_scenario()
    state = sc.robot.update(*sc.states["single"][3])
    com = ComTask("com", axes=(0, 2), kp=100.0, kd=20.0, force_kp=900.0, target=(0.05, 0.9))
    trunk = OrientationTask("trunk", frame="hip", target=1.5, kp=200.0, kd=30.0)
    foot = FrameTask("foot", frame="swing_foot", axes=(0, 2), kp=40.0, target=(0.2, 0.1))
    stack = Stack().add(com).add(Custom(), 0, 2.0).add(foot, 1).add(trunk, 1)
    stack.add(TorqueTask("torque", weights=(10, 1, 1, 1, 1)), 2, 1e-4)
    _assert_batched_equals_per_task(stack, state)
    assert stack.compute(state).row_weights.tolist() == [1.0, 1.0, 2.0, 1.0, 1.0, 1.0]
    before = stack.compute(state).acc_ref.copy()
    com.kp, com.force_kd = 10.0, 5.0
    foot.target = (0.3, 0.2)
    _assert_batched_equals_per_task(stack, state)
    assert np.abs(stack.compute(state).acc_ref - before)[:2].min() > 1.0
    foot.weights = np.array([3.0, 4.0])
    assert stack.compute(state).row_weights.tolist() == [1.0, 1.0, 2.0, 3.0, 4.0, 1.0]
    # a task that switches off drops its rows; one that switches on gets them back
    sometimes = Sometimes()
    stack.add(sometimes, level=1)
    assert stack.compute(state).J.shape[0] == 6
    sometimes.is_active = lambda s: True  # asked every tick (Sometimes overrides is_active)
    eqs = stack.compute(state)
    assert eqs.J.shape[0] == 7 and [t.name for t in eqs[1].tasks][-1] == "sometimes"
    _assert_batched_equals_per_task(stack, state)


# The paper's walking stack for `nullspace` in single support (as WalkingController
# builds it), once from a dict (e.g. a parsed TOML file) and once in code.
PAPER_CONFIG = {
    "tasks": [
        {
            "type": "slip_com",
            "slip": {"k": 16000.0, "alpha": 1.15},
            "energy": {"k_E": 5.0, "E_d": 830.0},
        },
        {
            "type": "singularity_avoidance",
            "name": "sa_stance",
            "m0": 0.06,
            "level": 1,
            "projected": False,
        },
        {
            "type": "singularity_avoidance",
            "name": "sa_swing",
            "foot": "swing_foot",
            "knee": "swing_knee_frame",
            "level": 1,
        },
        {"type": "swing_foot", "alpha": 1.15, "beta_td": 1.15, "clearance": 0.07, "level": 2},
        {"type": "trunk_orientation", "theta_d": 1.5, "kp": 300.0, "level": 2},
        {"type": "torque_distribution", "weights": [5.0, 1.0, 1.0, 1.0, 1.0], "level": 2},
    ]
}


def paper_code_stack() -> Stack:
    from wbc.sim.slip import SlipParams
    from wbc.tasks import (
        EnergyController,
        SingularityAvoidanceTask,
        SlipComTask,
        SwingFootTask,
        TorqueDistributionTask,
        TrunkOrientationTask,
    )

    slip = SlipParams(k=16000.0, alpha=1.15)
    return (
        Stack()
        .add(SlipComTask(slip=slip, energy=EnergyController(5.0, 830.0)))
        .add(SingularityAvoidanceTask("sa_stance", m0=0.06), 1, projected=False)
        .add(SingularityAvoidanceTask("sa_swing", foot="swing_foot", knee="swing_knee_frame"), 1)
        .add(SwingFootTask(alpha=1.15, beta_td=1.15, clearance=0.07), 2)
        .add(TrunkOrientationTask(theta_d=1.5, kp=300.0), 2)
        .add(TorqueDistributionTask(weights=(5.0, 1.0, 1.0, 1.0, 1.0)), 2)
    )


def test_paper_tasks_build_from_dicts() -> None:
    from wbc.model import RobotModel
    from wbc.sim import biped

    from_dict, from_code = Stack.from_dict(PAPER_CONFIG), paper_code_stack()
    assert from_dict.describe() == from_code.describe()
    robot = RobotModel(biped.build_model(), frames=biped.FRAMES)
    q = np.array([np.pi / 2 - 0.1, 0.3, np.pi + 0.2, -0.5, -0.1])
    state = robot.update(q, np.array([-1.0, 0.3, 1.5, -1.0, 0.2]))
    for stack in (from_dict, from_code):
        stack.task("swing_foot").plan(np.array([-0.35, -0.93]), 2.0)
    a, b = from_dict.compute(state), from_code.compute(state)
    assert a.J.shape[0] >= 5  # CoM 2 + swing 2 + trunk 1 (+ SA rows when active)
    for attr in ("J", "bias", "acc_ref", "force_ref"):
        np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr))
    ns = get_solver("nullspace")
    ta, tb = ns.solve(from_dict, state), ns.solve(from_code, state)
    np.testing.assert_array_equal(ta.tau, tb.tau)
    assert np.linalg.norm(ta.tau) > 1.0  # the law acts (not an empty stack)


@pytest.mark.parametrize(
    "entry, match",
    [
        ({"type": "slip_com", "slip": {"kk": 1.0}}, "slip"),
        ({"type": "slip_com", "energy": {"k_E": 1.0}}, "energy"),
        ({"type": "slip_com", "slip": {"k": -1.0}}, "k"),
    ],
)
def test_paper_task_dicts_with_bad_values_raise(entry, match) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        Stack.from_dict({"tasks": [entry]})


def test_task_with_wrong_shapes_is_named() -> None:
    class Short(Task):  # claims 2 rows, returns 1
        def residual(self, state):
            return np.zeros(1), np.zeros((1, state.nv)), np.zeros(1)

    sc = biped_scenario(constraints=False)
    state = sc.robot.update(*sc.states["single"][3])
    stack = Stack().add(ComTask("com", axes=(0, 2))).add(Short("short", 2), level=1)
    with pytest.raises(InvalidParameterError, match=r"'short' \(dim 2\) returned e \(1,\)"):
        stack.compute(state)
