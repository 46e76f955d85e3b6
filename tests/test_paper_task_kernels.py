"""Compiled rows of the paper's tasks (`wbc.tasks.paper_kernels`) equal their Python `compute`.

`Task.compute` (residual + feedforward + the PD law, in numpy) is the oracle of each
row kernel; `Stack.compute` evaluates the same tasks through the kernel. The states are
those of closed-loop walks (`wbc.apps.walk.walk`): an exact one with ``fl`` and a noisy
one with ``nullspace`` (whose stacks hold the singularity-avoidance tasks, and whose
sensor noise pushes the swing phase below 0 after a take-off). At every control tick
the controller's own stack is compared row by row; every few ticks probe tasks cover
what the walk alone may not reach: every region of the swing spline (hold before the
lead-in, lead-in, s = 0, both pieces, s >= 1, no lead-in, a backward span), the energy
law on, off and regularized (|v| < v_min), the feet from ``state.info`` and from the
State's frames, trunk references with a rate and an acceleration and at the wrap, and
the singularity tasks at the activation boundary m = m0 (active) and just below it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import pinocchio as pin
import pytest

from wbc.apps.walk import walk
from wbc.exceptions import InvalidParameterError
from wbc.model import Contact, RobotModel
from wbc.sim.biped import FRAMES, build_model
from wbc.sim.disturbances import SensorNoise
from wbc.sim.slip_model import EnergyControl, SlipParams
from wbc.stack import Stack
from wbc.tasks import (
    EnergyController,
    SingularityAvoidanceTask,
    SlipComTask,
    SwingFootTask,
    TrunkOrientationTask,
    kinds,
)
from wbc.tasks.walking import WalkingParams, slip_gait

PAPER = (SlipComTask, SwingFootTask, TrunkOrientationTask, SingularityAvoidanceTask)
RTOL = ATOL = 1e-12
QUIET = {"progress": lambda _line: None}
GAINS = {"kp": 30.0, "kd": 7.0, "force_kp": 300.0, "force_kd": 20.0}
#: swing phases the probes are planned at: hold, lead-in, start, both pieces, the via
#: knot, the end, the hold after it
PHASES = (-0.6, -0.1, 0.0, 0.2, 0.5, 0.8, 1.0, 1.3)


def _region(task: SwingFootTask, s: float) -> str:
    if s < 0.0:
        return "hold before" if s <= -task.lead_in else "lead-in"
    if s >= 1.0:
        return "hold after"
    return "piece 0" if s < task._knots[1] else "piece 1"


def _layout(stack: Stack, state):
    mask = tuple(t.is_active(state) for t in stack._toggling)
    return stack._layouts[mask]


@dataclass
class Record:
    """What the checks saw: failures (messages) and coverage counts."""

    failures: list[str] = field(default_factory=list)
    seen: dict[str, int] = field(default_factory=dict)
    rows: int = 0

    def count(self, key: str) -> None:
        self.seen[key] = self.seen.get(key, 0) + 1

    def compare(self, label: str, stack: Stack, state, python_ok: bool = False) -> None:
        """Stack.compute (kernels) against each active task's compute; the kernel path
        must have been taken for the paper's tasks unless `python_ok`."""
        eqs = stack.compute(state)
        lay = _layout(stack, state)
        if not python_ok:
            for task, _, _ in lay.python:
                if isinstance(task, PAPER):
                    self.failures.append(f"{label}: {task.name} evaluated in Python")
        for task, rows, _ in lay.acc:
            got, want, tol = _columns(eqs, rows), *_reference(task, state)
            self.rows += task.dim
            if got.shape != want.shape or not np.all(np.abs(got - want) <= tol):
                bad = tuple(np.argwhere(~(np.abs(got - want) <= tol))[0])
                attr = _ATTR[bad[1] - state.nv] if bad[1] >= state.nv else "J"
                self.failures.append(
                    f"{label} t={state.t:.4f}: {task.name}.{attr} row {bad[0]}: kernel "
                    f"{got[bad]!r}, python {want[bad]!r}, tol {tol[bad]:.3g}"
                )


#: the columns of `_columns` after J's nv
_ATTR = ("bias", "error", "acc_ref", "force_ref")


def _columns(eqs, rows) -> np.ndarray:
    """The kernel path's rows [J | bias | e | acc_ref | force_ref] of one task."""
    cols = (eqs.bias[rows], eqs.error[rows], eqs.acc_ref[rows], eqs.force_ref[rows])
    return np.column_stack((eqs.J[rows], *cols))


def _reference(task, state) -> tuple[np.ndarray, np.ndarray]:
    """`task.compute`'s rows as `_columns`, and their tolerances: RTOL times the size of
    each entry, or for acc_ref and force_ref the sum of the sizes of their terms
    (a_ff, Kp e, Kd J v: the PD law rounds at that scale)."""
    eq = task.compute(state)
    ref = np.column_stack((eq.J, eq.bias, eq.error, eq.acc_ref, eq.force_ref))
    a_ff, f_ff = task.feedforward(state)
    e, edot = np.abs(eq.error), np.abs(eq.J).dot(np.abs(state.v))
    scale = np.abs(ref)
    scale[:, -2] = np.abs(a_ff) + task.kp * e + task.kd * edot
    scale[:, -1] = np.abs(f_ff) + task.force_kp * e + task.force_kd * edot
    return ref, ATOL + RTOL * scale


class Probes:
    """Probe tasks and their single-task stacks, evaluated at the walk's states."""

    def __init__(self, controller) -> None:
        c = self.c = controller
        slip = c.slip
        self.slips = {
            "slip controller": c.com,
            "slip pure": SlipComTask("pure", slip=slip),
            "slip k_E = 0": SlipComTask("k0", slip=slip, energy=EnergyController(0.0, slip.E)),
            "slip gains": SlipComTask(
                "gains", slip=slip, energy=EnergyController(3.0, slip.E + 40.0)
            ),
        }
        for key, value in GAINS.items():
            setattr(self.slips["slip gains"], key, value)
        sw = c.swing
        shape = {"alpha": sw.alpha, "l0": sw.l0, "clearance": 0.07, "via_phase": 0.4}
        self.swings = {
            "swing": SwingFootTask("p_swing", start_slope=(-1.1, 0.4), **shape, **GAINS),
            "swing no lead-in": SwingFootTask("p_w0", lead_in=0.0, **shape, **GAINS),
            "swing none": SwingFootTask("p_none", gravity_projection="none", **shape),
        }
        self.swings["swing"].end_slope = np.array([0.3, -0.2])
        self.trunks = {
            "trunk": TrunkOrientationTask(
                "p_trunk", theta_d=1.3, theta_d_dot=0.7, theta_d_ddot=-1.3, **GAINS
            ),
            "trunk none": TrunkOrientationTask("p_trunk0", gravity_projection="none", **GAINS),
        }
        self.sas = [
            SingularityAvoidanceTask(f"p_sa{i}", knee_side=side, **kw, **GAINS)
            for i, (side, kw) in enumerate(
                (side, kw)
                for side in (None, 1, -1)
                for kw in ({}, {"foot": "swing_foot", "knee": "swing_knee_frame"})
            )
        ]
        self.stacks = {
            id(t): Stack().add(t)
            for t in (*self.slips.values(), *self.swings.values(), *self.trunks.values(), *self.sas)
        }

    calls = 0

    def stack(self, task) -> Stack:
        return self.stacks[id(task)]

    def run(self, rec: Record, state) -> None:
        self._slip(rec, state)
        self._swing(rec, state)
        self._trunk(rec, state)
        self._singularity(rec, state)

    def _slip(self, rec: Record, state) -> None:
        """Each SLIP task with each source of feet: the contact frames, `State.info`, and
        the controller's virtual feet set on the task (with and without push-only)."""
        slow = state.robot.update(
            state.q, 0.01 * state.v, contacts=state.contact_set.names, t=state.t, info=state.info
        )
        if np.linalg.norm(slow.com_vel[[0, 2]]) < 0.1:
            rec.count("slip |v| < v_min")
        feet = self.c.com.feet(state)  # the controller's (set_feet, push-only)
        for s in (state, slow):
            x, z = s.com[[0, 2]]
            inactive = sum(math.hypot(x - f[0], z - f[1]) >= self.c.slip.l0 for f in feet)
            for label, task in self.slips.items():
                rec.compare(label, self.stack(task), s)
                if task is self.c.com:
                    continue
                rec.count(f"slip frames, {1 + s.nk // 2} feet")
                s.info["slip_feet"] = feet
                rec.compare(label + " (info)", self.stack(task), s)
                rec.count(f"slip info, {len(feet)} feet")
                del s.info["slip_feet"]
                task.set_feet(feet)
                for push in (False, True):
                    task.push_only = push
                    rec.compare(f"{label} (set feet, push only {push})", self.stack(task), s)
                rec.count(f"slip set, {len(feet)} feet, {inactive} inactive")
                task.set_feet(None)
                task.push_only = False

    def _swing(self, rec: Record, state) -> None:
        beta = self.c.swing.beta(state)
        self.calls += 1
        span = (0.8, -0.6)[self.calls % 2]  # forward, and backward every other call
        for label, task in self.swings.items():
            stack = self.stack(task)
            for s in PHASES:
                b0 = beta + s * span  # the phase of `state` is then ~s
                task.plan([-0.35, -0.93], b0, beta_td=b0 - span)
                rec.count(f"{label}: {_region(task, task.phase(beta))}")
                rec.compare(f"{label} s={s} span={span}", stack, state)

    def _trunk(self, rec: Record, state) -> None:
        for label, task in self.trunks.items():
            angle = task.angle(state)
            for theta in (math.pi / 2, angle + 3.0, angle - 3.0, angle + math.pi, angle):
                task.theta_d = theta
                rec.compare(f"{label} theta_d={theta:.3f}", self.stack(task), state)

    def _singularity(self, rec: Record, state) -> None:
        for task in self.sas:
            stack = self.stack(task)
            m = task.manipulability(state)[0]
            for m0 in (m, np.nextafter(m, -np.inf), 10.0, 1e-6):
                if m0 <= 0.0:
                    continue
                task.m0 = m0
                on = task.is_active(state)
                if on != (task.manipulability(state)[0] <= m0):
                    rec.failures.append(f"{task.name}: is_active {on} at m = {m!r}, m0 = {m0!r}")
                rec.count(f"sa {'active' if on else 'inactive'}")
                rec.compare(f"{task.name} m0={m0!r}", stack, state)
                if not on and _layout(stack, state).acc:
                    rec.failures.append(f"{task.name}: inactive but in the layout")


class Recorder:
    """The controller's solver, checking every stack it is asked to solve first."""

    def __init__(self, controller, rec: Record, every: int) -> None:
        self.inner, self.controller, self.rec, self.every = (
            controller.solver,
            controller,
            rec,
            every,
        )
        self.probes = Probes(controller)
        self.ticks = 0
        self.last_mode: int | None = None

    def __getattr__(self, name: str):
        return getattr(self.inner, name)

    def solve(self, stack, state):
        rec, c = self.rec, self.controller
        mode = 2 if state.nk else 1
        changed = self.last_mode is not None and mode != self.last_mode
        if changed:
            rec.count("take-off" if mode == 1 else "touchdown")
        self.last_mode = mode
        rec.count("double support" if mode == 2 else "single support")
        if mode == 1:
            rec.count(f"controller swing: {_region(c.swing, c.swing.phase(c.swing.beta(state)))}")
        for t in (c.sa_stance, c.sa_swing):
            if t in stack.tasks:
                rec.count(f"controller sa {'active' if t.is_active(state) else 'inactive'}")
        rec.compare(f"controller {c.params.solver} mode {mode}", stack, state)
        if changed or self.ticks % self.every == 0:
            self.probes.run(rec, state)
        self.ticks += 1
        return self.inner.solve(stack, state)


def _walk(params: WalkingParams, gait, every: int, disturbances=()) -> Record:
    """One step of a closed-loop walk (VLO, touchdown, double support, take-off, single
    support to the next touchdown), every stack checked, the probes every `every` ticks
    and at every change of phase."""
    rec = Record()

    def record(controller):
        controller.solver = Recorder(controller, rec, every)
        return controller

    result = walk(params, 1, gait=gait, disturbances=[record, *disturbances], **QUIET)
    assert result.steps_completed >= 1, result.outcome
    return rec


@pytest.fixture(scope="module")
def walks() -> dict[str, Record]:
    gait = slip_gait()
    noise = partial(SensorNoise, std_q=2e-3, std_v=1e-2, seed=3)
    return {
        "fl": _walk(WalkingParams(), gait, every=40),
        "nullspace": _walk(
            WalkingParams.for_solver("nullspace"), gait, every=40, disturbances=[noise]
        ),
    }


@pytest.mark.parametrize("solver", ["fl", "nullspace"])
def test_kernel_rows_equal_python_on_a_walk(walks, solver) -> None:
    rec = walks[solver]
    assert rec.rows > 1000
    assert not rec.failures, "\n".join(rec.failures[:10]) + f"\n({len(rec.failures)} in all)"


def test_the_walks_cover_the_cases(walks) -> None:
    seen = {k: walks["fl"].seen.get(k, 0) + walks["nullspace"].seen.get(k, 0) for k in
            {*walks["fl"].seen, *walks["nullspace"].seen}}  # fmt: skip
    need = [
        "single support", "double support", "take-off", "touchdown",
        "controller swing: piece 0", "controller swing: piece 1", "controller swing: lead-in",
        "controller sa inactive", "sa active", "sa inactive",
        "slip info, 1 feet", "slip info, 2 feet", "slip frames, 1 feet", "slip frames, 2 feet",
        "slip set, 1 feet, 0 inactive", "slip set, 2 feet, 0 inactive",
        "slip set, 2 feet, 1 inactive",
        "slip |v| < v_min",
    ]  # fmt: skip
    for label in ("swing", "swing no lead-in", "swing none"):
        regions = ("hold before", "piece 0", "piece 1", "hold after")
        need += [f"{label}: {r}" for r in regions]
        if label != "swing no lead-in":
            need.append(f"{label}: lead-in")
    missing = [k for k in need if not seen.get(k)]
    assert not missing, f"not covered: {missing}; seen {sorted(seen)}"


# ------------------------------------------------------------ single states, the Python path


def _state(contacts=(), info=None, scale=1.0, robot=None):
    robot = robot or RobotModel(build_model(), frames=FRAMES, contacts=_contacts())
    q = np.array([1.45, 0.35, 2.95, -0.45, -0.2])
    v = scale * np.array([0.8, -0.4, 1.1, 0.5, -0.3])
    return robot.update(q, v, contacts=contacts, info=info)


def _contacts():
    return [Contact("swing_foot", axes=(0, 2))]


def _planned(task: SwingFootTask, state) -> SwingFootTask:
    task.plan([-0.3, -0.9], task.beta(state) + 0.3, beta_td=task.beta(state) - 0.4)
    return task


def _check(stack: Stack, state, python: bool) -> None:
    rec = Record()
    rec.compare("state", stack, state, python_ok=True)
    assert not rec.failures, rec.failures
    assert bool(_layout(stack, state).python) is python


@pytest.mark.parametrize("mode", ["dynamic", "subtree"])
def test_other_gravity_projections_are_evaluated_in_python(mode) -> None:
    state = _state(info={"slip_feet": [(0.0, 0.0)]})
    swing = _planned(SwingFootTask(gravity_projection=mode, **GAINS), state)
    _check(Stack().add(swing), state, python=True)
    _check(Stack().add(TrunkOrientationTask(gravity_projection=mode)), state, python=True)
    swing.gravity_mode = "none"  # a change rebuilds the layout: now the kernel's
    _check(Stack().add(swing), state, python=False)


def test_gravity_off_the_plane_is_evaluated_in_python() -> None:
    model = build_model()
    model.gravity = pin.Motion(np.array([0.0, 0.8, -9.78]), np.zeros(3))
    robot = RobotModel(model, frames=FRAMES, contacts=_contacts())
    state = _state(robot=robot)
    swing = _planned(SwingFootTask(**GAINS), state)
    for task in (swing, TrunkOrientationTask(**GAINS)):
        _check(Stack().add(task), state, python=True)
        assert np.abs(task.compute(state).force_ref).max() > 1e-6  # "nullspace" is not 0
        task.gravity_mode = "none"
        _check(Stack().add(task), state, python=False)


def test_subclasses_with_their_own_formulas_are_evaluated_in_python() -> None:
    class Shape(SwingFootTask):
        def shape(self, beta):
            pi, d, dd = super().shape(beta)
            return pi + 0.01, d, dd

    class Feet(SlipComTask):
        def feet(self, state):
            return [np.array([0.1, 0.0])]

    class Angle(TrunkOrientationTask):
        def angle(self, state):
            return super().angle(state) + 0.1

    class Manip(SingularityAvoidanceTask):
        def manipulability(self, state):
            m, J, d = super().manipulability(state)
            return m - 1.0, J, d

    class Energy(EnergyController):
        def offset(self, slip, x, v, feet):
            return super().offset(slip, x, v, feet) + 1.0

    state = _state(info={"slip_feet": [(0.0, 0.0)]})
    for task in (
        _planned(Shape(), state), Feet(), Angle(), Manip(),
        SlipComTask(energy=Energy(2.0, 900.0)),
    ):  # fmt: skip
        _check(Stack().add(task), state, python=True)
    assert Manip().is_active(state)  # m - 1 <= m0: its own manipulability decides


def test_changed_settings_reach_the_kernel() -> None:
    """Settings changed between ticks (energy law, references, thresholds, the feet)."""
    state = _state(contacts=("swing_foot",), info={"slip_feet": [(0.0, 0.0), (0.6, 0.0)]})
    energy = EnergyController(2.0, 900.0)
    com = SlipComTask(energy=energy)
    trunk = TrunkOrientationTask(**GAINS)
    sa = SingularityAvoidanceTask(**GAINS)
    swing = _planned(SwingFootTask(**GAINS), state)
    stack = Stack().add(com).add(trunk, level=1).add(sa, level=1).add(swing, level=2)
    _check(stack, state, python=False)
    energy.settings = EnergyControl(k_E=7.0, E_d=700.0, v_min=0.5)
    com.slip = SlipParams(k=12000.0, l0=1.05)
    trunk.set_reference(1.2, 0.4, -2.0)
    sa.m0, sa.knee_side = 10.0, -1
    swing.lead_in = 0.0
    _check(stack, state, python=False)
    state.info["slip_feet"] = [(0.1, 0.0)]
    _check(stack, state, python=False)
    del state.info["slip_feet"]
    _check(stack, state, python=False)  # the stance foot and the contact
    com.energy = None
    _check(stack, state, python=False)


def test_bad_feet_are_refused() -> None:
    """As the Python path refuses them: too many feet, a non-finite or misshaped foot."""
    n = kinds.SLIP_MAX_FEET + 1
    for feet, match in (
        ([(0.1 * i, 0.0) for i in range(n)], "feet"),
        ([np.array([0.1, np.nan])], "x_foot"),
        ([(0.1, 0.0, 0.0)], "x_foot"),
    ):
        state = _state(info={"slip_feet": feet})
        with pytest.raises(InvalidParameterError, match=match):
            Stack().add(SlipComTask()).compute(state)
        if len(feet) == 1:
            with pytest.raises(InvalidParameterError, match=match):
                SlipComTask().compute(state)
