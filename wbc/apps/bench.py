"""Timing one control step of every solver on the paper's biped (`wbc bench`).

A control step is what a controller pays every tick: ``RobotModel.update`` (the
dynamics sweep) plus ``Solver.solve`` (tasks, constraints, the law or the QPs). It is
timed over a smooth sequence of representative states (a swinging single support, a
double support with both feet on the ground), consecutive states close as in a
control loop, so QP warm starts act as they would.

`biped_scenario` (the robot, the stacks and the states) is shared with the example
`examples/compare_solvers.py`, the peer benchmark and the tests; `fused_fl_single` is
the floor (the single-support fl step by hand, no framework).
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import platform
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from wbc import constraints as C
from wbc.exceptions import ConstraintIgnoredWarning, NoSolutionFound
from wbc.model import Contact, RobotModel
from wbc.reduced import nullspace_basis
from wbc.sim.biped import Biped, build_model
from wbc.solvers import get_solver
from wbc.stack import Stack
from wbc.tasks.generic import ComTask, FrameTask, OrientationTask, TorqueTask

PHASES = ("single", "double")


@dataclass
class Scenario:
    """The biped, a stack per phase, and per phase a sequence of states (q, v, contacts)
    with the task targets of each state (task name -> (target, target_vel))."""

    robot: RobotModel
    stacks: dict[str, Stack]
    states: dict[str, list[tuple[np.ndarray, np.ndarray, tuple[str, ...]]]]
    targets: dict[str, list[dict[str, tuple[Any, Any]]]]

    def set_targets(self, phase: str, i: int) -> None:
        """Give the tasks of `phase` the targets of state i."""
        stack = self.stacks[phase]
        for name, (target, target_vel) in self.targets[phase][i].items():
            task = stack.task(name)
            task.target, task.target_vel = target, target_vel


def biped_stacks(single: bool, constraints: bool = True) -> Stack:
    """The generic-task stack of one phase (targets are set per state).

    Single support: CoM (x, z) at level 0; swing foot (x, z) and trunk angle at
    level 1 (5 rows: square). Double support: CoM and trunk angle (3 rows + 2 contact
    rows: square) and a torque regularization W = diag(10, 1, 1, 1, 1) at level 2.
    Force gains make the tasks drive `nullspace` too; the CoM force compensates gravity.
    Constraints: |tau| <= 400 N m, friction cones (mu 0.7) and unilateral normal
    forces on every contact, and a 0.25 m foot for the stance ankle (CoP).
    """


    stack = Stack()
    com = ComTask(
        "com",
        axes=(0, 2),
        kp=100.0,
        kd=20.0,
        force_kp=4000.0,
        force_kd=600.0,
        gravity_compensation=True,
    )
    trunk = OrientationTask(
        "trunk", frame="hip", target=np.pi / 2, kp=200.0, kd=30.0, force_kp=800.0, force_kd=80.0
    )
    stack.add(com, level=0)
    if single:
        foot = FrameTask(
            "swing_foot",
            frame="swing_foot",
            axes=(0, 2),
            kp=400.0,
            kd=40.0,
            force_kp=600.0,
            force_kd=60.0,
        )
        stack.add(foot, level=1).add(trunk, level=1)
    else:
        torque = TorqueTask("torque", weights=(10.0, 1.0, 1.0, 1.0, 1.0))
        stack.add(trunk, level=1).add(torque, level=2, weight=1e-4)
    if constraints:
        stack.constrain(C.TorqueLimit(400.0))
        stack.constrain(C.FrictionCone(0.7)).constrain(C.NormalForce(0.0))
        stack.constrain(C.CopLimit(foot_length=0.25, joint=0))
    return stack


def biped_scenario(n_states: int = 50, constraints: bool = True) -> Scenario:
    """The robot, stacks and `n_states` states per phase along one smooth cycle.

    Single support: mid-stance, swing leg moving forward (q, v on a sinusoid).
    Double support: stance leg and trunk on a sinusoid, the front leg closing the
    chain with its foot 0.3 m ahead (`Biped.front_leg_ik`), v projected onto
    Jc v = 0. Each state has its task targets (`Scenario.set_targets`): 1-2 cm and
    0.02 rad off the current pose, moving with it.
    """


    robot = RobotModel(
        build_model(),
        frames=("hip", "swing_foot"),
        contacts=[Contact("swing_foot", axes=(0, 2), mu=0.7)],
        base_contact=Contact("stance_foot", axes=(0, 2), mu=0.7),
    )
    phase = 2.0 * np.pi * np.arange(n_states) / n_states
    single, double = [], []
    q_ss = np.array([1.45, 0.25, 2.75, -0.6, -0.15])
    v_ss = np.array([-1.0, 0.3, 1.5, -1.0, 0.2])
    for p in phase:
        q = q_ss + 0.05 * np.array([np.sin(p), np.cos(p), np.sin(2 * p), np.cos(p), np.sin(p)])
        v = v_ss + 0.2 * np.array([np.cos(p), np.sin(p), np.cos(2 * p), np.sin(p), np.cos(p)])
        single.append((q, v, ()))
    biped = Biped()
    q_ds = np.array([1.2, 0.35, 3.5, -0.4, 0.02])
    v_ds = np.array([-0.9, 0.2, 0.8, -0.5, 0.3])
    for p in phase:
        q = q_ds + 0.03 * np.array([np.sin(p), np.cos(p), 0.0, 0.0, np.sin(p)])
        q = biped.front_leg_ik(q, np.array([0.3, 0.0]))
        Jc = robot.update(q, np.zeros(5), ("swing_foot",)).Jc
        G = nullspace_basis(Jc)
        v = G @ (G.T @ (v_ds + 0.2 * np.array([np.cos(p), np.sin(p), 0, 0, np.cos(p)])))
        double.append((q, v, ("swing_foot",)))
    stacks = {"single": biped_stacks(True, constraints), "double": biped_stacks(False, constraints)}
    targets = {
        phase: [_targets(robot, stacks[phase], st) for st in seq]
        for phase, seq in (("single", single), ("double", double))
    }
    return Scenario(robot, stacks, {"single": single, "double": double}, targets)


def _targets(robot: RobotModel, stack: Stack, state: tuple) -> dict[str, tuple[Any, Any]]:
    """Targets a little off the pose at `state`, moving with it (a tracking controller)."""
    s = robot.update(*state)
    out: dict[str, tuple[Any, Any]] = {}
    for task in stack.tasks:
        kind = type(task).__name__
        if kind == "ComTask":
            out[task.name] = (s.com[[0, 2]] + [0.01, -0.01], s.com_vel[[0, 2]])
        elif kind == "FrameTask":
            f = s.frame(task.frame)
            out[task.name] = (f.pos[[0, 2]] + [0.02, 0.01], f.vel[[0, 2]])
        elif kind == "OrientationTask":
            rate = float((task.residual(s)[1] @ s.v)[0])
            out[task.name] = (task.angle(s) + 0.02, rate)
    return out


def fused_fl_single(scenario: Scenario) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The single-support `fl` step of `biped_stacks` written out by hand: the floor.

    Same pinocchio calls as `RobotModel.update`, then the fewest numpy calls that
    give eq. (20) for this one stack (CoM x, z; swing foot x, z; trunk angle): no State,
    tasks, Stack, checks or Solution, every lookup hoisted out of the step. Its time
    is what Python call overhead alone costs on the machine, the floor under any
    framework step (`time_floor`). Returns step(q, v) -> tau; it reads the tasks'
    gains and their targets at call time (so `Scenario.set_targets` drives it) and
    equals `fl` (tests/test_bench.py).
    """

    model, data = scenario.robot.model, scenario.robot.data
    stack = scenario.stacks["single"]
    tasks = [stack.task(n) for n in ("com", "swing_foot", "trunk")]
    kp = np.concatenate([t.kp for t in tasks])
    kd = np.concatenate([t.kd for t in tasks])
    foot, hip = model.getFrameId("swing_foot"), model.getFrameId("hip")
    M, nle, com, acom, Jcom = data.M, data.nle, data.com[0], data.acom[0], data.Jcom
    p_foot, R_hip = data.oMf[foot].translation, data.oMf[hip].rotation
    all_terms, placements = pin.computeAllTerms, pin.updateFramePlacements
    center_of_mass, ACC = pin.centerOfMass, pin.ACCELERATION
    jacobian, acceleration = pin.getFrameJacobian, pin.getFrameClassicalAcceleration
    LWA = pin.LOCAL_WORLD_ALIGNED
    dgesv, concatenate, array, atan2 = lapack.dgesv, np.concatenate, np.array, math.atan2

    def step(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        all_terms(model, data, q, v)
        placements(model, data)
        center_of_mass(model, data, ACC, False)
        J_foot, a_foot = jacobian(model, data, foot, LWA), acceleration(model, data, foot, LWA)
        J_hip, a_hip = jacobian(model, data, hip, LWA), acceleration(model, data, hip, LWA)
        a_foot, a_hip = a_foot.vector, a_hip.vector
        # trunk angle atan2(R[2, 0], R[0, 0]), rate -omega_y (normal (0, -1, 0)); the
        # error is not wrapped to (-pi, pi] (it is 0.02 rad here)
        J = concatenate((Jcom[0:3:2], J_foot[0:3:2], -J_hip[4:5]))
        bias = array([acom[0], acom[2], a_foot[0], a_foot[2], -a_hip[4]])
        pos = array([com[0], com[2], p_foot[0], p_foot[2], atan2(R_hip[2, 0], R_hip[0, 0])])
        c, f, t = tasks
        target = concatenate((c._target, f._target, t._target))
        target_vel = concatenate((c._target_vel, f._target_vel, t._target_vel))
        rhs = kd * (target_vel - J.dot(v)) - kp * (pos - target) - bias
        return M.dot(dgesv(J, rhs)[2]) + nle

    return step


def time_floor(scenario: Scenario, samples: int, warmup: int = 50) -> dict[str, float]:
    """Median and p90 [us] of `fused_fl_single` over the single-support states, timed as
    `time_solvers` times a solver."""
    step, seq = fused_fl_single(scenario), scenario.states["single"]
    clock, ns = time.perf_counter_ns, []
    for i in range(warmup + samples):
        q, v, _ = seq[i % len(seq)]
        scenario.set_targets("single", i % len(seq))
        t0 = clock()
        step(q, v)
        t1 = clock()
        if i >= warmup:
            ns.append(t1 - t0)
    return {"median_us": _percentile_us(ns, 50), "p90_us": _percentile_us(ns, 90)}


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off inside (and restored after).

    A control step creates no reference cycles (tests/test_solvers.py), so nothing
    accumulates; this keeps the collector's passes over the bench's own objects out of
    the samples (they showed as p99 and max outliers; the README gives the figures).
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _percentile_us(ns: list[int], pct: float) -> float:

    return float(np.percentile(np.asarray(ns, dtype=float), pct) / 1e3)


def _stats(ns: list[int], cpu: list[int]) -> dict[str, float]:
    return {
        "median_us": _percentile_us(ns, 50),
        "p90_us": _percentile_us(ns, 90),
        "p99_us": _percentile_us(ns, 99),
        "max_us": max(ns) / 1e3,
        "cpu_median_us": _percentile_us(cpu, 50),
    }


@contextlib.contextmanager
def same_stacks_for_every_solver() -> Iterator[None]:
    """No ConstraintIgnoredWarning inside: the bench times every solver on the same
    stacks, so fl and nullspace ignoring the QPs' constraints is by design here."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConstraintIgnoredWarning)
        yield


@same_stacks_for_every_solver()
def time_solvers(
    scenario: Scenario, names: Sequence[str], samples: int, warmup: int = 50
) -> dict[str, Any]:
    """Per-phase and overall median, p90, p99 and max of one control step [us] of each
    solver (the tail shows slow QP solves; it also catches garbage-collection pauses).

    Solver by solver, as a controller runs one, over the state sequences of both
    phases; "model_update" times `RobotModel.update` alone the same way, and
    "set_targets" the tasks' new targets and rates of each state (`Scenario.set_targets`,
    done before each step and outside its time, as a controller's references). Wall time
    (perf_counter) is the figure; the median of the thread's CPU time is beside it.
    After each solver's steps a fixed numpy workload is timed ("reference_us": 20
    products ``A @ A`` of 5 x 5 matrices, 200 times): it gauges how loaded the machine
    was around that solver's run. It runs apart from the steps: interleaved with them
    it made every step ~2.5 us slower (a colder cache), which TSID's loop
    (`benchmarks/tsid_peer.py`) does not pay either.
    """
    robot = scenario.robot
    A = np.eye(5) + 0.01
    clock, thread = time.perf_counter_ns, time.thread_time_ns
    out: dict[str, Any] = {}
    targets: list[int] = []
    for name in ["model_update", *names]:
        solver = None if name == "model_update" else get_solver(name)
        all_ns: list[int] = []
        all_cpu: list[int] = []
        ref: list[int] = []
        phases: dict[str, Any] = {}
        for phase in PHASES:
            stack, seq = scenario.stacks[phase], scenario.states[phase]
            ns, cpu, failures = [], [], 0
            for i in range(warmup + samples):
                q, v, contacts = seq[i % len(seq)]
                t0 = clock()
                scenario.set_targets(phase, i % len(seq))
                if i >= warmup and solver is None:
                    targets.append(clock() - t0)
                c0, t0 = thread(), clock()
                state = robot.update(q, v, contacts)
                if solver is not None:
                    try:
                        solver.solve(stack, state)
                    except NoSolutionFound:
                        failures += 1
                t1, c1 = clock(), thread()
                if i >= warmup:
                    ns.append(t1 - t0)
                    cpu.append(c1 - c0)
            phases[phase] = {**_stats(ns, cpu), "failures": failures}
            all_ns += ns
            all_cpu += cpu
        for _ in range(200):
            t1 = clock()
            for _ in range(20):
                A @ A
            ref.append(clock() - t1)
        out[name] = {**_stats(all_ns, all_cpu), "reference_us": _percentile_us(ref, 50)}
        if solver is not None:
            out[name]["phases"] = phases
    out["set_targets"] = _stats(targets, targets)
    return out


class _TimedBackend:
    """Wraps a QP backend and adds up the wall time of its `solve` calls [ns] (reset
    `ns` before a step: hqp calls it once per level)."""

    def __init__(self, backend: Any) -> None:
        self.inner, self.ns = backend, 0

    def solve(self, key: Any, problem: Any) -> Any:
        t0 = time.perf_counter_ns()
        try:
            return self.inner.solve(key, problem)
        finally:
            self.ns += time.perf_counter_ns() - t0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


@contextlib.contextmanager
def _timed_levels(timed: _TimedBackend) -> Iterator[None]:
    """Also add the calls of `Workspace.solve_levels` (every QP level built and solved
    in one kernel call, DAQP included) to `timed.ns` while in the block."""
    from wbc.solvers.qp_formulation import Workspace

    inner = Workspace.solve_levels

    def solve_levels(ws: Workspace, *args: Any) -> Any:
        t0 = time.perf_counter_ns()
        try:
            return inner(ws, *args)
        finally:
            timed.ns += time.perf_counter_ns() - t0

    Workspace.solve_levels = solve_levels
    try:
        yield
    finally:
        Workspace.solve_levels = inner


STAGES = ("update", "tasks", "backend", "rest")


@same_stacks_for_every_solver()
def time_stages(scenario: Scenario, names: Sequence[str], samples: int) -> dict[str, Any]:
    """Median cost of each stage of one control step [us], per solver and phase.

    Stages: "update" (`RobotModel.update`), "tasks" (`Stack.compute` plus the PD
    references the solver reads: force_ref for nullspace, acc_ref otherwise), "backend"
    (the QP backend's calls, all levels for hqp: the kernel call that builds and solves
    them with DAQP, or ProxQP's update + solve; 0 for fl and nullspace) and "rest" (the
    solver's own work: the law, or building the QP and the Solution). Each tick runs
    the stack linearization once more than a controller would, to time it alone;
    "rest" is the solve minus the two others, tick by tick.
    """
    out: dict[str, Any] = {}
    for name in names:
        solver = get_solver(name)
        timed = None
        if hasattr(solver, "backend"):
            timed = solver.backend = _TimedBackend(solver.backend)
        ref = "force_ref" if name == "nullspace" else "acc_ref"
        with _timed_levels(timed) if timed is not None else contextlib.nullcontext():
            out[name] = _stage_medians(scenario, solver, timed, ref, samples)
    return out


def _stage_medians(scenario: Scenario, solver: Any, timed: Any, ref: str, samples: int) -> dict:
    """`time_stages` of one solver: per phase, the median of each stage [us]."""
    robot, clock = scenario.robot, time.perf_counter_ns
    out: dict[str, Any] = {}
    for phase in PHASES:
        stack, seq = scenario.stacks[phase], scenario.states[phase]
        rows = []
        for i in range(50 + samples):
            q, v, contacts = seq[i % len(seq)]
            scenario.set_targets(phase, i % len(seq))
            t0 = clock()
            state = robot.update(q, v, contacts)
            t1 = clock()
            getattr(stack.compute(state), ref)
            if timed is not None:
                timed.ns = 0
            t2 = clock()
            solver.solve(stack, state)
            t3 = clock()
            backend = timed.ns if timed is not None else 0
            if i >= 50:
                rows.append((t1 - t0, t2 - t1, backend, t3 - t2 - (t2 - t1) - backend))
        med = np.median(np.asarray(rows, dtype=float), axis=0) / 1e3
        out[phase] = dict(zip(STAGES, (float(x) for x in med), strict=True))
    return out


def machine() -> dict[str, Any]:
    """CPU, core count and the versions that matter for the timings."""
    import pinocchio
    import proxsuite
    import qpsolvers

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pinocchio": pinocchio.__version__,
        "proxsuite": proxsuite.__version__,
        "qpsolvers": qpsolvers.__version__,
    }


def simulator(quick: bool) -> dict[str, Any]:
    """The simulator benchmark's result, or a note why it was skipped."""
    try:
        from wbc.sim.bench import simulator_benchmark
    except ImportError as exc:
        return {"skipped": f"wbc.sim.bench.simulator_benchmark unavailable ({exc})"}
    return simulator_benchmark(1.0 if quick else 10.0)


def walk_rtf(
    solvers: list[str], seconds: float, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Closed-loop real-time factor (simulated / wall time) of each solver walking from
    the SLIP fixed point at the paper's 0.1 ms control period; `progress` gets a line
    per solver."""
    from wbc.apps.walk import walk
    from wbc.tasks.walking import WalkingParams, slip_gait

    gait = slip_gait()
    out: dict[str, Any] = {}
    for name in solvers:
        r = walk(
            WalkingParams.for_solver(name),
            100,
            gait=gait,
            max_time=seconds,
            progress=lambda _line: None,
        )
        out[name] = {
            "rtf": r.sim_time / r.wall_time,
            "sim_time": r.sim_time,
            "wall_time": r.wall_time,
            "outcome": r.outcome.value,
        }
        if progress is not None:
            progress(f"{name}: real-time factor {out[name]['rtf']:.3f}")
    return out
