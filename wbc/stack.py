"""A stack: prioritized levels of weighted tasks, plus constraints.

Build it in Python::

    stack = Stack().add(com, level=0).add(foot, level=1, weight=10.0).constrain(limits)

or from a plain dict (a parsed TOML/YAML file)::

    Stack.from_dict({
        "tasks": [{"type": "com", "name": "com", "level": 0, "weight": 1.0, "kp": 100.0}],
        "constraints": [{"type": "torque_limit", "upper": 300.0}],
    })

Each task entry names a registered task type (`register_task`; importing `wbc.tasks`
registers the standard ones); the remaining keys except ``level``, ``weight`` and
``projected`` are the task's constructor arguments. Constraint entries likewise name
a type registered in `wbc.constraints`.

How the solvers read a stack:

* **level**: an integer priority, 0 highest. `hqp` and `nullspace` honour it strictly;
  `wqp` flattens all levels into one weighted sum; `fl` stacks every acceleration task
  (the stack must be square).
* **weight**: scales the task's cost in `wqp`/`hqp` (and its W in the eq. (27)
  distribution). `fl` and `nullspace` stack a level's tasks unweighted.
* **projected** (per level, default True): used by `nullspace` only. A level with
  ``projected=False`` adds its torques J^T f without a null-space projection and does
  not constrain the levels below it: the singularity-avoidance terms of eq. (26).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wbc import checks, program
from wbc.constraints import Constraint, build_constraint
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.model import State
from wbc.registry import TypeRegistry
from wbc.task import _EPOCH, PD_GAINS, Task, TaskEquation

_TYPES = TypeRegistry("task type", Task)
#: class decorator registering a Task subclass under a type name for `from_dict`
register_task = _TYPES.register
#: names of the registered task types
task_types = _TYPES.names
#: a task from a dict ``{"type": ..., **constructor arguments}``
build_task = _TYPES.build


@dataclass(slots=True, eq=False)
class Level:
    """One priority level: tasks with their weights.

    Attributes:
        index: priority (0 highest).
        tasks: the level's tasks, in insertion order; weights: their weights.
        projected: whether `nullspace` projects this level (module docstring).
    """

    index: int
    tasks: list[Task] = field(default_factory=list)
    weights: list[float] = field(default_factory=list)
    projected: bool = True


class _Rows:
    """The level's rows of one of the stacked arrays of `StackEquations` (a view)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, lev: LevelEquations | None, owner: type | None = None) -> Any:
        return self if lev is None else getattr(lev._all, self.name)[lev.rows]


class LevelEquations:
    """One level's active tasks linearized at a State: a view into `StackEquations`.

    Attributes:
        index: the level's priority; projected: its `nullspace` flag.
        tasks, weights: its active tasks and their stack weights, in insertion order.
        rows: its acceleration tasks' rows in the stack's arrays.
        torque: its torque-space tasks as (equation, stack weight, row weights).
        J, bias, acc_ref, force_ref: those rows of the stacked arrays.
    """

    J, bias, acc_ref, force_ref = _Rows(), _Rows(), _Rows(), _Rows()

    __slots__ = ("_all", "index", "projected", "rows", "tasks", "torque", "weights")

    def __init__(
        self,
        all_: StackEquations,
        index: int,
        projected: bool,
        rows: slice,
        tasks: list[Task],
        weights: list[float],
        torque: list,
    ) -> None:
        self._all, self.index, self.projected, self.rows = all_, index, projected, rows
        self.tasks, self.weights, self.torque = tasks, weights, torque

    @property
    def dim(self) -> int:
        """Number of acceleration-task rows."""
        return self.rows.stop - self.rows.start

    @property
    def row_weights(self) -> np.ndarray | float:
        """Stack weight times row weights of each row (dim,), or one float if uniform."""
        w = self._all.row_weights
        return w if type(w) is float else w[self.rows]

    @property
    def equations(self) -> list[TaskEquation]:
        """The level's task equations, in insertion order (for diagnostics)."""
        return [eq for eq in self._all.equations if eq.name in {t.name for t in self.tasks}]


class _Layout:
    """What depends only on which tasks are active and on their gains and weights: the
    row of every acceleration task and the stacked gains and row weights.

    An acceleration task that overrides `Task.compute` (its own references) gets zero
    gains here, and its acc_ref / force_ref enter as the feed-forward terms."""

    __slots__ = ("acc", "builtin", "epoch", "fkd", "fkp", "force_pd", "groups", "kd", "kp")
    __slots__ += ("levels", "m")
    __slots__ += ("prepare", "python", "robot", "row_weights", "torque", "_torque_last")

    def __init__(self, levels: list[tuple[Level, list[bool]]], epoch: int, robot) -> None:
        self.epoch, self.robot = epoch, robot
        self.acc: list[tuple[Task, slice, bool]] = []  # (task, rows, custom), row order
        self.torque: list[tuple[Task, float, int]] = []  # (task, weight, level position)
        self._torque_last: tuple = ((), [])  # `weighted_torque`'s last equations and list
        # per level: (level, rows, active tasks, their weights, its indices in torque)
        self.levels: list[tuple[Level, slice, list[Task], list[float], list[int]]] = []
        kp, kd, fkp, fkd, w = [], [], [], [], []
        m = 0
        for lev, active in levels:
            start = m
            tasks, weights = [], []
            for task, weight, on in zip(lev.tasks, lev.weights, active, strict=True):
                if not on:
                    continue
                tasks.append(task)
                weights.append(weight)
                if task.space == "torque":
                    self.torque.append((task, weight, len(self.levels)))
                    continue
                custom = type(task).compute is not Task.compute
                self.acc.append((task, slice(m, m + task.dim), custom))
                m += task.dim
                for out, gain in zip((kp, kd, fkp, fkd), PD_GAINS, strict=True):
                    out.append(np.zeros(task.dim) if custom else getattr(task, gain))
                rw = task.weights
                w.append(np.full(task.dim, weight) if rw is None else weight * np.asarray(rw))
            if tasks:
                k = len(self.levels)
                mine = [i for i, (_, _, j) in enumerate(self.torque) if j == k]
                self.levels.append((lev, slice(start, m), tasks, weights, mine))
        self.m = m
        self.groups, self.builtin, self.python = program.build_groups(self.acc, robot)
        # tasks with a per-tick hook (`Task.kernel_prepare` overridden)
        self.prepare = tuple(
            t.kernel_prepare
            for t, _, custom in self.acc
            if not custom and type(t).kernel_prepare is not Task.kernel_prepare
        )

        def cat(parts: list) -> np.ndarray:
            return checks.readonly(np.concatenate(parts) if m else np.zeros(0))

        self.kp, self.kd, self.fkp, self.fkd = cat(kp), cat(kd), cat(fkp), cat(fkd)
        self.force_pd = bool(self.fkp.any() or self.fkd.any())
        weights_ = cat(w)
        # uniform weights are one float: the solvers then skip a product
        self.row_weights = float(weights_[0]) if m and np.all(weights_ == weights_[0]) else weights_

    def fill(self, state: State, R: np.ndarray) -> None:
        """The per-tick part of `Stack.begin` into R (m, nv + EXTRA): the tasks' hooks
        (`Task.kernel_prepare`), then the rows of the generic row kernels and of the
        Python tasks; the built-in tasks' rows are left to the solver's kernel."""
        for prepare in self.prepare:
            prepare(state)
        for group in self.groups:
            group.kernel(state.buf, R, group.table)
        if self.python:
            program.fill_python(R, self.python, state, _linearize)

    def weighted_torque(self, state: State) -> list:
        """The torque tasks' (equation, stack weight, row weights) at `state`: the same
        list object as last time when every task returned the same equation (a torque
        task rebuilds it only when its target changes), so the solvers' caches keyed by
        it hit at once."""
        eqs = [task.compute(state) for task, _, _ in self.torque]
        last = self._torque_last
        if len(eqs) == len(last[0]):
            if len(eqs) == 1:  # the common case
                if eqs[0] is last[0][0]:
                    return last[1]
            elif all(a is b for a, b in zip(eqs, last[0], strict=True)):
                return last[1]
        pairs = zip(self.torque, eqs, strict=True)
        weighted = [(eq, w, task.weights) for (task, w, _), eq in pairs]
        self._torque_last = (eqs, weighted)
        return weighted


def _linearize(task: Task, custom: bool, state: State) -> tuple:
    """(e, J, bias, (a_ff, f_ff)) of an acceleration task (`_Layout`)."""
    if custom:
        eq = task.compute(state)
        return eq.error, eq.J, eq.bias, (eq.acc_ref, eq.force_ref)
    e, J, bias = task.residual(state)
    return e, J, bias, task.feedforward(state)


class StackEquations:
    """Every active task of a stack linearized at one State (what solvers consume).

    The acceleration tasks of all levels are stacked, highest level first, into the
    rows R = [J | e | bias | a_ff | f_ff | v_d] of `wbc.program`; the PD laws of
    `wbc.task` are evaluated for all rows at once, on first access:

        acc_ref = a_ff - Kp e - Kd (J v - v_d),  force_ref = f_ff - Kp_f e - Kd_f (J v - v_d).

    Attributes:
        R: the stacked rows (m, nv + 5) (the compiled solvers read it whole).
        J (m, nv), bias (m,), error (m,): views of R.
        row_weights: stack weight x row weights per row (m,), or one float if uniform.
        torque: the torque-space tasks as (equation, stack weight, row weights).
        levels: the non-empty levels (`LevelEquations` views), highest first; iterating
            over a StackEquations iterates over them.
    """

    __slots__ = ("R", "_acc_ref", "_edot", "_equations", "_force_ref", "_lay", "_v")
    __slots__ += ("row_weights", "torque")

    def __init__(self, lay: _Layout, v: np.ndarray, R: np.ndarray, torque: list) -> None:
        self._lay, self._v, self.R = lay, v, R
        self._acc_ref = self._force_ref = self._equations = self._edot = None
        self.row_weights = lay.row_weights
        self.torque = torque  # `_Layout.weighted_torque`

    @property
    def builtin(self) -> np.ndarray:
        """The table of the built-in row kernels' groups (`wbc.kernels.rows`)."""
        return self._lay.builtin.table

    @property
    def J(self) -> np.ndarray:
        """Stacked task Jacobian (m, nv) (a view of R)."""
        return self.R[:, : self._v.shape[0]]

    @property
    def error(self) -> np.ndarray:
        """Stacked task errors e (m,)."""
        return self.R[:, self._v.shape[0] + program.E]

    @property
    def bias(self) -> np.ndarray:
        """Stacked Jdot v (m,)."""
        return self.R[:, self._v.shape[0] + program.BIAS]

    @property
    def levels(self) -> list[LevelEquations]:
        """The non-empty levels as `LevelEquations` views, highest first.

        Built on each access and not kept: a view refers to this object, so keeping
        them would make a reference cycle per tick, garbage only the cyclic collector
        frees (a control loop can then run with `gc` disabled without growing).
        """
        torque = self.torque
        return [
            LevelEquations(
                self, lev.index, lev.projected, rows, tasks, weights,
                [torque[i] for i in mine] if mine else [],
            )
            for lev, rows, tasks, weights, mine in self._lay.levels
        ]  # fmt: skip

    def _rate_error(self) -> np.ndarray:
        """J v - v_d (m,), computed once for both references."""
        if self._edot is None:
            nv = self._v.shape[0]
            self._edot = self.J.dot(self._v) - self.R[:, nv + program.V_D]
        return self._edot

    @property
    def acc_ref(self) -> np.ndarray:
        """Desired accelerations a_ff - Kp e - Kd (J v - v_d) of every row (m,)."""
        if self._acc_ref is None:
            lay, nv = self._lay, self._v.shape[0]
            a_ff = self.R[:, nv + program.A_FF]
            self._acc_ref = a_ff - lay.kp * self.error - lay.kd * self._rate_error()
        return self._acc_ref

    @property
    def force_ref(self) -> np.ndarray:
        """Desired task forces f_ff - Kp_f e - Kd_f (J v - v_d) of every row (m,)."""
        if self._force_ref is None:
            lay, f = self._lay, self.R[:, self._v.shape[0] + program.F_FF]
            if lay.force_pd:
                f = f - lay.fkp * self.error - lay.fkd * self._rate_error()
            self._force_ref = f
        return self._force_ref

    @property
    def equations(self) -> list[TaskEquation]:
        """One TaskEquation per active task (acceleration tasks as views), for diagnostics."""
        if self._equations is None:
            acc, force = self.acc_ref, self.force_ref
            J, bias, error = self.J, self.bias, self.error
            eqs = {
                task.name: TaskEquation(task.name, J[sl], bias[sl], acc[sl], force[sl], error[sl])
                for task, sl, _ in self._lay.acc
            }
            eqs.update({eq.name: eq for eq, _, _ in self.torque})
            self._equations = [eqs[t.name] for lev in self.levels for t in lev.tasks]
        return self._equations

    def __iter__(self):
        return iter(self.levels)

    def __len__(self) -> int:
        return len(self._lay.levels)

    def __getitem__(self, i: int) -> LevelEquations:
        return self.levels[i]


class Stack:
    """Levels of weighted tasks plus constraints (module docstring).

    Args:
        constraints: constraints to start with.
    """

    def __init__(self, constraints: Iterable[Constraint] = ()) -> None:
        self._levels: dict[int, Level] = {}
        self._sorted: tuple[Level, ...] = ()
        self._toggling: tuple[Task, ...] = ()
        self._layouts: dict[tuple[bool, ...], _Layout] = {}
        self._by_name: dict[str, Task] = {}
        self.constraints: list[Constraint] = []
        #: solver name -> number of constraints it warned it ignores (`wbc.solvers.base`)
        self.warned: dict[str, int] = {}
        #: incremented by every change, so solvers can cache what depends on the layout
        self.version = 0
        for c in constraints:
            self.constrain(c)

    def add(
        self,
        task: Task,
        level: int = 0,
        weight: float = 1.0,
        projected: bool | None = None,
    ) -> Stack:
        """Add `task` at priority `level` with `weight`; returns the stack (chainable).

        Args:
            task: a Task whose name is new in the stack.
            level: priority, 0 highest (an int >= 0).
            weight: cost weight (> 0) within the QP solvers.
            projected: the level's `nullspace` projection flag; None keeps the level's
                current setting (True for a new level). Tasks of one level share it.
        """
        if not isinstance(task, Task):
            raise InvalidParameterError(f"expected a Task, got {type(task).__name__}")
        if any(task.name == t.name for t in self.tasks):
            raise InvalidParameterError(f"the stack already has a task named {task.name!r}")
        if isinstance(level, bool) or not isinstance(level, int) or level < 0:
            raise InvalidParameterError(f"level must be an int >= 0, got {level!r}")
        weight = checks.positive(f"weight of task {task.name!r}", weight)
        lev = self._levels.get(level)
        if projected is not None:
            checks.flag("projected", projected)
        if lev is None:
            lev = self._levels[level] = Level(level)
        elif projected is not None and lev.tasks and projected != lev.projected:
            raise InvalidParameterError(
                f"level {level} has projected={lev.projected}; task {task.name!r} asks "
                f"projected={projected} (tasks of one level share the flag)"
            )
        if projected is not None:
            lev.projected = bool(projected)
        lev.tasks.append(task)
        lev.weights.append(weight)
        self._changed()
        return self

    def constrain(self, constraint: Constraint) -> Stack:
        """Add a constraint (applied by the QP solvers); returns the stack."""
        if not isinstance(constraint, Constraint):
            raise InvalidParameterError(f"expected a Constraint, got {type(constraint).__name__}")
        self.constraints.append(constraint)
        self._changed()
        return self

    def remove(self, name: str) -> Task:
        """Remove and return the task `name`."""
        for lev in self._levels.values():
            for i, t in enumerate(lev.tasks):
                if t.name == name:
                    del lev.tasks[i], lev.weights[i]
                    if not lev.tasks:
                        del self._levels[lev.index]
                    self._changed()
                    return t
        raise UnknownNameError("task", name, [t.name for t in self.tasks])

    def _changed(self) -> None:
        self._sorted = tuple(self._levels[i] for i in sorted(self._levels))
        self.version += 1
        # tasks whose activity can change per tick (they override `Task.is_active`)
        self._toggling = tuple(t for t in self.tasks if type(t).is_active is not Task.is_active)
        self._layouts: dict[tuple[bool, ...], _Layout] = {}
        self._by_name = {t.name: t for t in self.tasks}  # `task`

    @property
    def levels(self) -> tuple[Level, ...]:
        """The levels, highest priority first."""
        return self._sorted

    @property
    def tasks(self) -> list[Task]:
        """Every task, highest priority first."""
        return [t for lev in self._sorted for t in lev.tasks]

    def task(self, name: str) -> Task:
        """The task `name`; raises UnknownNameError listing the stack's tasks."""
        try:
            return self._by_name[name]
        except (KeyError, TypeError):  # TypeError: an unhashable name
            raise UnknownNameError("task", name, [t.name for t in self.tasks]) from None

    def compute(self, state: State) -> StackEquations:
        """Linearize every active task at `state` (`StackEquations`; empty levels dropped).

        The layout (rows, stacked gains and weights) is cached per set of active tasks;
        a change of a task's gains or weights (`wbc.task._EPOCH`) or of the stack
        rebuilds it.
        """
        eqs = self.begin(state)
        builtin = eqs._lay.builtin
        builtin.kernel(state.buf, eqs.R, builtin.table)
        return eqs

    def begin(self, state: State) -> StackEquations:
        """`compute` but for the rows of wbc's own task kernels, left to the caller: a
        solver's kernel fills them (`wbc.kernels.rows`, from `StackEquations.builtin`),
        in the same call as its law."""
        lay = self.layout(state)
        R = np.empty((lay.m, state.nv + program.EXTRA))
        lay.fill(state, R)
        return StackEquations(lay, state.v, R, lay.weighted_torque(state) if lay.torque else [])

    def layout(self, state: State) -> _Layout:
        """The layout of the tasks active at `state` (their `is_active`), cached per set
        of active tasks; rebuilt when a task's gains or weights changed (`_EPOCH`), for
        another robot, or when the stack changed. `begin` and `wbc.tick.Tick` start here."""
        toggling = self._toggling
        mask = tuple([t.is_active(state) for t in toggling]) if toggling else ()
        lay = self._layouts.get(mask)
        if lay is None or lay.epoch != _EPOCH[0] or lay.robot is not state.robot:
            lay = self._layouts[mask] = self._layout(state, mask)
        return lay

    def _layout(self, state: State, mask: tuple[bool, ...]) -> _Layout:
        on = dict(zip(self._toggling, mask, strict=True))
        levels = [(lev, [on.get(t, True) for t in lev.tasks]) for lev in self._sorted]
        return _Layout(levels, _EPOCH[0], state.robot)

    def describe(self) -> list[dict[str, Any]]:
        """One dict per task (level, name, type, weight, projected) and per constraint."""
        rows: list[dict[str, Any]] = [
            {
                "level": lev.index,
                "name": t.name,
                "type": type(t).__name__,
                "weight": w,
                "projected": lev.projected,
            }
            for lev in self._sorted
            for t, w in zip(lev.tasks, lev.weights, strict=True)
        ]
        rows += [{"constraint": type(c).__name__, "name": c.name} for c in self.constraints]
        return rows

    def __repr__(self) -> str:
        levels = ", ".join(f"{lev.index}: {[t.name for t in lev.tasks]}" for lev in self._sorted)
        return f"Stack({{{levels}}}, constraints={[c.name for c in self.constraints]})"

    @classmethod
    def from_dict(cls, config: Mapping[str, Any]) -> Stack:
        """Build a stack from ``{"tasks": [...], "constraints": [...]}`` (module docstring)."""
        if not isinstance(config, Mapping):
            raise InvalidParameterError(
                f"stack config must be a mapping, got {type(config).__name__}"
            )
        unknown = set(config) - {"tasks", "constraints"}
        if unknown:
            raise InvalidParameterError(
                f"unknown stack config keys {sorted(unknown)}; expected 'tasks', 'constraints'"
            )
        stack = cls()
        for i, entry in enumerate(config.get("tasks", ())):
            if not isinstance(entry, Mapping):
                raise InvalidParameterError(f"tasks[{i}] must be a mapping, got {entry!r}")
            spec = dict(entry)
            level = spec.pop("level", 0)
            weight = spec.pop("weight", 1.0)
            projected = spec.pop("projected", None)
            stack.add(build_task(spec), level=level, weight=weight, projected=projected)
        for i, entry in enumerate(config.get("constraints", ())):
            if not isinstance(entry, Mapping):
                raise InvalidParameterError(f"constraints[{i}] must be a mapping, got {entry!r}")
            stack.constrain(build_constraint(entry))
        return stack
