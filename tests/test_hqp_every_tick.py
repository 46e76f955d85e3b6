"""hqp on the default backend (DAQP on the reduced form) solves every tick of two 3-D
cases, the force split of a standing Talos is determinate (the same across processes
and BLAS thread counts), and a level without a solution is named.

* Talos standing on its soles' surface contacts (24 corner forces, 18 of them left free
  by the dynamics), 1 s at 1 kHz at slightly varying states, CoM / posture / torque
  levels under joint limits, friction pyramids and unilateral corners: before the
  contact-force term the first two levels had no unique solution (DAQP refused them,
  ProxQP's fallback decided the split, from its warm start).
* Panda in a closed loop at 1 kHz, its hand's pose asked 0.87 m away at stiff gains,
  under its torque and joint limits (URDF): the arm runs into its velocity limits, a
  finger sits at its joint limit. Before, a locked level's rows held at the level
  above's solution to rounding only (1e-14), DAQP dropped rows of norm^2 < 1e-11 and
  tested rows normalized in v (1e5 looser along the regularization's directions):
  levels reported infeasible (up to every tick), or solved 7e-5 outside a limit.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pinocchio as pin
import pytest

from wbc.constraints import FrictionCone, JointLimits, NormalForce, TorqueLimit, stack_rows
from wbc.exceptions import InfeasibleLevelError, NoSolutionFound
from wbc.robots import TALOS_SOLES, load_robot, reference_configuration
from wbc.solvers import get_solver
from wbc.solvers import qp_backends as qb
from wbc.stack import Stack
from wbc.tasks import PoseTask
from wbc.tasks.generic import ComTask, PostureTask, TorqueTask


@functools.cache
def talos():
    return load_robot("talos")


def talos_stack(robot, state0, constraints=None) -> Stack:
    q0 = reference_configuration(robot)
    joints = list(range(6, 38))
    stack = Stack().add(ComTask(kp=50.0, kd=10.0, target=state0.com - [0.0, 0.0, 0.02]))
    stack.add(PostureTask(target=q0[7:], joints=joints, q_indices=[j + 1 for j in joints],
                          kp=10.0, kd=5.0), level=1)  # fmt: skip
    stack.add(TorqueTask(weights=1.0, na=32), level=2)
    if constraints is None:
        constraints = [JointLimits(dt=0.01), FrictionCone(0.7), NormalForce()]
    for c in constraints:
        stack.constrain(c)
    return stack


def talos_states(robot, n: int, rate: float = 0.01):
    """Half sitting, the joints swaying by 0.01 rad at 0.02 rad/s (period dt = 1 ms)."""
    q0 = reference_configuration(robot)
    for i in range(n):
        q = q0.copy()
        q[7:] += 0.01 * np.sin(rate * i + np.arange(32))
        v = np.zeros(38)
        v[6:] = 0.02 * np.cos(rate * i + np.arange(32))
        yield robot.update(q, v)


@pytest.fixture
def no_fallback(monkeypatch):
    """Counts the levels DAQP leaves to its ProxQP fallback."""
    calls: list[str] = []
    inner = qb.DaqpBackend._fallback

    def spy(self, key, full, reason):
        calls.append(reason)
        return inner(self, key, full, reason)

    monkeypatch.setattr(qb.DaqpBackend, "_fallback", spy)
    return calls


def test_hqp_solves_every_tick_of_a_standing_talos(no_fallback) -> None:
    robot = talos()
    state0 = robot.update(reference_configuration(robot), np.zeros(38))
    stack, solver = talos_stack(robot, state0), get_solver("hqp")
    solved, worst = 0, 0.0
    for state in talos_states(robot, 1000):
        sol = solver.solve(stack, state)
        solved += 1
        worst = max(worst, sol.violation)
        assert np.abs(sol.residuals["com"]).max() < 1e-6  # level 0 met exactly
    assert solved == 1000 and not no_fallback
    assert worst <= 1e-9


def test_hqp_solves_every_tick_of_the_panda_at_its_limits(no_fallback) -> None:
    panda = load_robot("panda")
    model = panda.model
    q0 = reference_configuration(panda)
    hand = panda.update(q0, np.zeros(9)).frame("panda_hand_tcp")
    pose = PoseTask("pose", frame="panda_hand_tcp", kp=1000.0, kd=2.0 * np.sqrt(1000.0),
                    target=pin.SE3(hand.rot, hand.pos + 0.5))  # fmt: skip
    stack = Stack().add(pose).add(PostureTask(target=q0, kp=10.0, kd=5.0), level=1)
    stack.add(TorqueTask(weights=1.0, na=9), level=2)
    stack.constrain(TorqueLimit(np.asarray(model.effortLimit))).constrain(JointLimits(dt=0.002))
    solver = get_solver("hqp")
    q, v, dt = q0.copy(), np.zeros(9), 1e-3
    worst, at_velocity_limit = 0.0, 0
    for _ in range(1000):
        state = panda.update(q, v)
        sol = solver.solve(stack, state)
        C, lo, hi = stack_rows(stack.constraints, state)  # each row to 1e-9 (1 + |bound|)
        Cx = C @ sol.x
        scale = 1.0 + np.maximum(np.abs(np.nan_to_num(lo)), np.abs(np.nan_to_num(hi)))
        worst = max(worst, float(np.max(np.maximum(lo - Cx, Cx - hi) / scale)))
        v = v + dt * sol.qdd
        q = pin.integrate(model, q, dt * v)
        at_velocity_limit += bool(np.any(np.abs(v[:7]) >= model.velocityLimit[:7] - 1e-9))
    assert not no_fallback and worst <= 1e-9
    assert at_velocity_limit > 100  # the limits were active, not idle
    assert np.all(np.abs(v) <= model.velocityLimit + 1e-9)


_SPLIT = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    from test_hqp_every_tick import talos, talos_stack, talos_states
    from wbc.solvers import get_solver
    robot = talos()
    state0 = robot.update(talos_states.__globals__["reference_configuration"](robot),
                          np.zeros(38))
    out = {{}}
    for name in ("wqp", "hqp"):
        solver, stack = get_solver(name), talos_stack(robot, state0)
        forces = [solver.solve(stack, s).x[38 + 32:] for s in talos_states(robot, 200, 0.05)]
        out[name] = np.array(forces).tobytes().hex()
    print(json.dumps(out))
    """
)


def test_the_force_split_is_the_same_in_processes_with_other_thread_counts() -> None:
    """Two processes, OMP / OpenBLAS / MKL at 1 and at 2 threads, each a fresh solver
    over 200 ticks: the corner forces are bitwise equal (both soles carry, and their
    split varies along the ticks, so the comparison sees it)."""
    tests = os.path.dirname(os.path.abspath(__file__))
    runs = []
    for threads in ("1", "2"):
        env = dict(os.environ)
        for key in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            env[key] = threads
        done = subprocess.run([sys.executable, "-c", _SPLIT.format(tests=tests)], env=env,
                              capture_output=True, text=True, timeout=300, check=True)  # fmt: skip
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    for name in ("wqp", "hqp"):
        a, b = (np.frombuffer(bytes.fromhex(r[name])).reshape(200, 24) for r in runs)
        np.testing.assert_array_equal(a, b)
        left, right = a[:, 2:12:3].sum(1), a[:, 14:24:3].sum(1)  # the soles' f_z sums
        assert min(left.min(), right.min()) > 300.0 and np.ptp(left - right) > 1.0


def test_the_force_split_does_not_depend_on_the_solver_history() -> None:
    """A solver that solved other states first (warm starts, cached workspaces) gives the
    fresh solver's forces to 1e-9 N: the split is the unique minimizer."""
    robot = talos()
    state0 = robot.update(reference_configuration(robot), np.zeros(38))
    states = list(talos_states(robot, 30, 0.3))
    for name in ("wqp", "hqp"):
        stack, used = talos_stack(robot, state0), get_solver(name, warm_start=True)
        for s in states[::-1]:
            used.solve(stack, s)
        for s in states[:5]:
            fresh = get_solver(name).solve(talos_stack(robot, state0), s).forces
            again = used.solve(stack, s).forces
            for sole in TALOS_SOLES:
                np.testing.assert_allclose(again[sole], fresh[sole], rtol=0, atol=1e-9)


def test_a_level_without_a_solution_names_itself_its_rows_and_other_backends() -> None:
    """1 N m of torque cannot make the soles push 2 kN each: the first level has no
    solution. The error names the level and its tasks, the rows that cannot all hold
    (at the least-violation point: the knees' torque limits, by the ~337 N m that
    standing takes) and the backends to try, and is still a NoSolutionFound. (wqp's
    message is tested on the biped, tests/test_qp_kernels.py: on Talos ProxQP's
    fallback takes ~12 s to give up.)"""
    robot = talos()
    state = robot.update(reference_configuration(robot), np.zeros(38))
    stack = talos_stack(robot, state, [TorqueLimit(1.0), NormalForce(2000.0)])
    with pytest.raises(InfeasibleLevelError) as err:
        get_solver("hqp").solve(stack, state)
    e = err.value
    assert isinstance(e, NoSolutionFound) and e.level == 0 and e.tasks == ["com"]
    msg = str(e)
    assert msg.startswith("hqp: level 0 of 3 (tasks: com) has no solution (daqp: INFEASIBLE")
    knees = [robot.joint_indices([f"leg_{s}_4_joint"])[0][0] - 6 for s in ("left", "right")]
    assert [label for label, _ in e.violated] == [f"torque_limit[row {j}]" for j in knees]
    assert all(300.0 < v < 400.0 for _, v in e.violated)
    assert "proxqp" in e.backends and "backend='proxqp'" in msg and "osqp" in msg
    # the other backends: not the one that failed, not the qpsolvers: routes
    assert "daqp" not in e.backends and not any(b.startswith("qpsolvers:") for b in e.backends)
    assert np.abs(e.problem.A @ e.x - e.problem.b).max() < 1e-6  # the point meets the dynamics
