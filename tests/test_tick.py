"""`wbc.tick.Tick`: the prepared tick gives `Solver.solve`'s torques bit for bit.

The oracle is `solve` itself, run by a second solver instance over the same states in the
same order (a QP solver's warm start then matches), and, closed loop, the walking
controller with its solver wrapped so that the Tick runs `solve` each tick.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from wbc.apps.bench import biped_scenario
from wbc.apps.walk import walk
from wbc.exceptions import InvalidParameterError, NoSolutionFound, SingularStackError
from wbc.solvers import get_solver
from wbc.tasks.generic import OrientationTask
from wbc.tasks.walking import WalkingParams, slip_gait
from wbc.tick import Tick

SOLVERS = ("fl", "nullspace", "wqp", "hqp")


@pytest.fixture(scope="module")
def scenario():
    return biped_scenario(n_states=12)


def _pairs(scenario, phase, name):
    """(solve's tau, the Tick's tau) per state of `phase`, in order, two ticks each."""
    stack, robot = scenario.stacks[phase], scenario.robot
    oracle, tick = get_solver(name), Tick(get_solver(name), stack)
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # fl and nullspace ignore the constraints
        for i, (q, v, contacts) in enumerate(scenario.states[phase] * 2):
            scenario.set_targets(phase, i % len(scenario.states[phase]))
            state = robot.update(q, v, contacts)
            out.append((oracle.solve(stack, state).tau, tick(state), tick.x.copy(), state))
    return out


@pytest.mark.parametrize("phase", ["single", "double"])
@pytest.mark.parametrize("name", SOLVERS)
def test_tick_torques_equal_solve_bit_for_bit(scenario, name, phase):
    pairs = _pairs(scenario, phase, name)
    for k, (expected, tau, x, state) in enumerate(pairs):
        assert np.array_equal(tau, expected), (k, tau - expected)
        np.testing.assert_array_equal(x[state.nv : 2 * state.nv], tau)
    tick = Tick(get_solver(name), scenario.stacks[phase])  # a new array, not a view of x
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tau = tick(pairs[0][3])
    assert not np.shares_memory(tau, tick.x)


@pytest.mark.parametrize("name", ["fl", "wqp"])
def test_tick_follows_gains_tasks_and_contacts(scenario, name):
    """A change of gains (the layout's epoch), of the stack's tasks and of the active
    contacts lays the tick out again: still solve's torques."""
    robot = scenario.robot
    single, double = scenario.stacks["single"], scenario.stacks["double"]
    oracle, solver = get_solver(name), get_solver(name)
    ticks = {id(single): Tick(solver, single), id(double): Tick(solver, double)}
    extra = OrientationTask("extra", frame="hip", target=1.5, kp=10.0, kd=5.0)

    def check(stack, phase, i):
        q, v, contacts = scenario.states[phase][i]
        scenario.set_targets(phase, i)
        state = robot.update(q, v, contacts)
        expected = oracle.solve(stack, state).tau
        np.testing.assert_array_equal(ticks[id(stack)](state), expected)
        return expected

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        before = check(single, "single", 0)
        trunk = single.task("trunk")
        kp = trunk.kp
        try:
            trunk.kp = 3.0 * kp  # the same layout but new gains
            assert not np.array_equal(check(single, "single", 0), before)
        finally:
            trunk.kp = kp
        check(double, "double", 1)  # the other phase, then back
        check(single, "single", 2)
        if name == "wqp":  # fl needs a square stack
            double.add(extra, level=1)
            try:
                check(double, "double", 3)
            finally:
                double.remove("extra")
            check(double, "double", 4)


@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_a_qp_tick_the_kernel_hands_to_the_fallback_is_solves(scenario, name, monkeypatch):
    """When the one-call kernel of every level gives up in the tick (None: a level for
    DAQP from Python or the fallback backend), the tick is `solve`'s, level by level."""
    from wbc.solvers.qp_formulation import Workspace

    in_tick, gave_up = [False], []
    real = Workspace.solve_levels

    def gives_up_in_the_tick(self, *args):
        done = real(self, *args)  # the rows are filled either way
        if in_tick[0]:
            gave_up.append(done is not None)
            return None
        return done

    monkeypatch.setattr(Workspace, "solve_levels", gives_up_in_the_tick)
    stack, robot, states = scenario.stacks["double"], scenario.robot, scenario.states["double"]
    oracle, tick = get_solver(name), Tick(get_solver(name), stack)
    for i, (q, v, contacts) in enumerate(states):
        scenario.set_targets("double", i)
        state = robot.update(q, v, contacts)
        expected = oracle.solve(stack, state).tau
        np.testing.assert_array_equal(tick(state), expected)
        if i == 0:  # laid out: from now on the prepared call gives up
            run = tick._run

            def flagged(s, run=run):
                in_tick[0] = True
                try:
                    return run(s)
                finally:
                    in_tick[0] = False

            tick._run = flagged
    assert len(gave_up) == len(states) - 1 and all(gave_up)


def test_a_tick_the_kernel_cannot_finish_raises_solves_error(scenario):
    """After a good tick, a state whose torques overflow: the kernel's status sends the
    tick to `solve`, which raises its typed error; a singular stack is refused at once."""
    robot, stack = scenario.robot, scenario.stacks["single"]
    tick = Tick(get_solver("fl"), stack)
    q, v, contacts = scenario.states["single"][0]
    scenario.set_targets("single", 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        state = robot.update(q, v, contacts)
        tick(state)
        com = stack.task("com")
        target = com.target
        com.target = np.array([1e307, 1e307])  # the same layout: Kp e overflows
        try:
            with pytest.raises(NoSolutionFound, match="not finite"):
                tick(state)
        finally:
            com.target = target
        np.testing.assert_array_equal(tick(state), get_solver("fl").solve(stack, state).tau)
        # not square: 3 rows for 5 joints
        short = Tick(get_solver("fl"), scenario.stacks["double"])
        with pytest.raises(SingularStackError, match="square"):
            short(robot.update(q, v, contacts))


@pytest.mark.parametrize("surfaces", [False, True])
@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_tick_on_a_floating_base_humanoid_equals_solve(name, surfaces):
    """pinocchio's sample humanoid, under-actuated (S = [0; I]), standing on two point
    contacts or on two soles of four corners each: the Tick's torques are solve's."""
    import pinocchio as pin
    from test_floating_base import FEET, HAND
    from test_floating_base import stack as humanoid_stack

    from wbc.contacts import SurfaceContact
    from wbc.model import Contact, RobotModel

    model = pin.buildSampleModelHumanoid()
    na = model.nv - 6
    feet = [SurfaceContact(f, 0.2, 0.1) if surfaces else Contact(f, mu=0.8) for f in FEET]
    robot = RobotModel(model, frames=(*FEET, HAND), contacts=feet,
                       actuation=np.vstack((np.zeros((6, na)), np.eye(na))))  # fmt: skip
    rng = np.random.default_rng(5)
    q0 = pin.neutral(model)
    q0[7:] += rng.uniform(-0.2, 0.2, na)
    stack = humanoid_stack(robot.update(q0, np.zeros(model.nv)))
    oracle, tick = get_solver(name), Tick(get_solver(name), stack)
    for _ in range(6):
        state = robot.update(q0, rng.uniform(-0.3, 0.3, model.nv))
        np.testing.assert_array_equal(tick(state), oracle.solve(stack, state).tau)


def test_bad_arguments_are_refused(scenario):
    with pytest.raises(InvalidParameterError, match="solver"):
        Tick("fl", scenario.stacks["single"])
    with pytest.raises(InvalidParameterError, match="stack"):
        Tick(get_solver("fl"), [])
    with pytest.raises(InvalidParameterError, match="state"):
        Tick(get_solver("fl"), scenario.stacks["single"])((np.zeros(5), np.zeros(5)))


class _Passthrough:
    """A solver wrapper: the controller's Tick then runs `solve` each tick."""

    def __init__(self, inner) -> None:
        self.inner, self.calls = inner, 0

    def solve(self, stack, state):
        self.calls += 1
        return self.inner.solve(stack, state)


@pytest.mark.parametrize("name", SOLVERS)
def test_walks_with_the_tick_equal_walks_with_solve(name):
    """One step closed loop (single support, touchdown, double support, take-off): the
    plant's log is the same bit for bit."""
    gait, params = slip_gait(), WalkingParams.for_solver(name)
    wrapped = []

    def wrap(controller):
        controller.solver = _Passthrough(controller.solver)
        wrapped.append(controller.solver)
        return controller

    a = walk(params, 1, gait=gait, progress=lambda _line: None)
    b = walk(params, 1, gait=gait, progress=lambda _line: None, disturbances=[wrap])
    assert a.steps_completed == b.steps_completed >= 1
    assert wrapped[0].calls >= len(b.log) - 1  # every tick went through solve (some twice)
    for field in ("t", "q", "v", "tau", "stance_force", "front_force"):
        np.testing.assert_array_equal(getattr(a.log, field), getattr(b.log, field), field)


def test_a_solver_without_a_kernel_tick_runs_solve_each_tick(scenario):
    """Solver.prepare_tick's default: a Solver subclass of its own (no kernel) ticks
    through its solve, at every state."""
    from wbc.solvers.base import Solver

    class Wrapped(Solver):
        def __init__(self):
            self.inner = get_solver("wqp")

        def _solve(self, stack, state):
            return self.inner.solve(stack, state)

    stack, robot = scenario.stacks["single"], scenario.robot
    oracle, tick = get_solver("wqp"), Tick(Wrapped(), stack)
    for i, (q, v, contacts) in enumerate(scenario.states["single"][:3]):
        scenario.set_targets("single", i)
        state = robot.update(q, v, contacts)
        assert np.array_equal(tick(state), oracle.solve(stack, state).tau)


@pytest.mark.parametrize("name", ["fl", "nullspace"])
def test_kernel_tick_distributes_toward_a_torque_target(scenario, name):
    """In double support with a torque target, the prepared tick gives solve's torques
    (the eq. (27) distribution about tau_d)."""
    from wbc.tasks.generic import TorqueTask

    stack, robot = scenario.stacks["double"], scenario.robot
    q, v, contacts = scenario.states["double"][0]
    scenario.set_targets("double", 0)
    state = robot.update(q, v, contacts)
    target = np.array([5.0, -3.0, 2.0, 1.0, -4.0])
    stack.add(TorqueTask("tau_target", weights=(10.0, 1.0, 1.0, 1.0, 1.0), target=target), 9)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            expected = get_solver(name).solve(stack, state).tau
            tau = Tick(get_solver(name), stack)(state)
    finally:
        stack.remove("tau_target")
    assert np.array_equal(tau, expected)
