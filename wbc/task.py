"""Tasks and the equation each one hands to a solver.

A task linearizes one objective at the current `State` into a `TaskEquation`

    J qdd + bias = acc_ref          (acceleration form: fl, wqp, hqp)
    tau_task = J^T force_ref        (force form: the nullspace law, eq. (22)-(23))

A task does not choose its role: the `Stack` gives it a level and a weight.
Subclasses implement `residual` (error e, its Jacobian and Jdot*v) and optionally
`feedforward`; the base class adds the PD terms
``acc_ref = a_ff - Kp e - Kd edot`` and ``force_ref = f_ff - Kp_f e - Kd_f edot``.

Torque-space tasks (e.g. the torque distribution of eq. (27)) set
``space = "torque"``: J (k, na) selects torques and `acc_ref` is the desired torque.
Their per-row `weights` (the diagonal of W) and `acc_ref` (tau_d) define the weighted
norm ``(J tau - acc_ref)^T diag(weights) (J tau - acc_ref)``: the torque cost of the
QP solvers and the W, tau_d of the eq. (27) distribution in `fl` and `nullspace`.
Any task may set `weights` (None = all rows weigh 1); the stack's weight multiplies it.

Compiled rows. A task type may bring a compiled row kernel (`Task.row_kernel`, see
`wbc.program`): the stack then evaluates all its tasks of that type in one call per
tick, from the State's buffer, into the stacked rows ``[J | e | bias | a_ff | f_ff |
v_d]`` (v_d: the target rate; the law is ``acc_ref = a_ff - Kp e - Kd (J v - v_d)``,
``force_ref = f_ff - Kp_f e - Kd_f (J v - v_d)``). A task without one is evaluated by
its Python `residual` and `feedforward`, with the same result.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from wbc import checks
from wbc.exceptions import InvalidParameterError
from wbc.model import State

SPACES = ("acceleration", "torque")

#: the largest task dimension accepted (a bound on what a user value can allocate)
MAX_DIM = 10_000

#: the PD gains every task has (`Task` attributes)
PD_GAINS = ("kp", "kd", "force_kp", "force_kd")

#: bumped by every change of a task's gains or row weights, so that a `Stack` can cache
#: its per-row gains and weights and still see such changes (one int compare per tick)
_EPOCH = [0]


class TaskEquation:
    """One task, linearized at a State (read-only by convention).

    Attributes:
        name: the task's name (for reports and errors).
        J: task Jacobian (k, nv) (for torque tasks: torque selection (k, na)).
        bias: Jdot v (k,) (zero for torque tasks).
        acc_ref: desired task acceleration (k,) (desired torque for torque tasks).
        force_ref: desired task-space force (k,) for Jacobian-transpose laws.
        error: current task error e (k,), for logs.
        space: "acceleration" or "torque".

    An equation made by `Task.compute` evaluates acc_ref and force_ref from the PD
    law on first access (each solver reads one of them; the inputs are fixed at
    compute time, so the result is the same as computing both eagerly).
    """

    __slots__ = ("J", "_acc_ref", "_force_ref", "_pd", "bias", "error", "name", "space")

    def __init__(
        self,
        name: str,
        J: np.ndarray,
        bias: np.ndarray,
        acc_ref: np.ndarray,
        force_ref: np.ndarray,
        error: np.ndarray,
        space: str = "acceleration",
    ) -> None:
        self.name, self.J, self.bias, self.error, self.space = name, J, bias, error, space
        self._acc_ref, self._force_ref, self._pd = acc_ref, force_ref, None

    @classmethod
    def from_pd(cls, task: Task, e: np.ndarray, J: np.ndarray, bias: np.ndarray, state: State):
        """The equation of `task`'s PD law (module docstring), references evaluated lazily."""
        eq = cls.__new__(cls)
        eq.name, eq.J, eq.bias, eq.error, eq.space = task.name, J, bias, e, task.space
        eq._acc_ref = eq._force_ref = None
        acc_ff, force_ff = task.feedforward(state)
        # Zero force gains (the common case for QP stacks) make force_ref = force_ff.
        fkp, fkd = (task._force_kp, task._force_kd) if task._force_pd else (None, None)
        eq._pd = (J.dot(state.v), acc_ff, force_ff, task._kp, task._kd, fkp, fkd)
        return eq

    @property
    def acc_ref(self) -> np.ndarray:
        """Desired task acceleration a_ff - Kp e - Kd edot (k,)."""
        if self._acc_ref is None:
            edot, acc_ff, _, kp, kd, _, _ = self._pd
            self._acc_ref = acc_ff - kp * self.error - kd * edot
        return self._acc_ref

    @property
    def force_ref(self) -> np.ndarray:
        """Desired task force f_ff - Kp_f e - Kd_f edot (k,)."""
        if self._force_ref is None:
            edot, _, force_ff, _, _, fkp, fkd = self._pd
            self._force_ref = force_ff if fkp is None else force_ff - fkp * self.error - fkd * edot
        return self._force_ref

    @property
    def dim(self) -> int:
        """Number of task rows k."""
        return self.J.shape[0]

    def residual(self, x: np.ndarray) -> np.ndarray:
        """J x + bias - acc_ref, x = qdd (acceleration tasks) or tau (torque tasks)."""
        return self.J @ x + self.bias - self.acc_ref

    def __repr__(self) -> str:
        return f"TaskEquation(name={self.name!r}, dim={self.dim}, space={self.space!r})"


def _gain(name: str, value: float | np.ndarray, dim: int) -> np.ndarray:
    return checks.readonly(checks.vector(name, value, dim, minimum=0.0))


class _Gain:
    """A validated PD gain (k,); setting a force gain updates `Task._force_pd`."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name, self.attr = name, "_" + name

    def __get__(self, task: Task | None, owner: type | None = None) -> np.ndarray:
        return self if task is None else getattr(task, self.attr)

    def __set__(self, task: Task, value: float | np.ndarray) -> None:
        setattr(task, self.attr, _gain(self.name, value, task.dim))
        # Checked here, not per tick: a reduction costs ~1 us.
        f = [getattr(task, a, None) for a in ("_force_kp", "_force_kd")]
        task._force_pd = any(x is not None and x.any() for x in f)
        _EPOCH[0] += 1


class Task(ABC):
    """Base class of every task.

    Args:
        name: unique name within a stack.
        dim: task dimension k.
        kp, kd: acceleration-form PD gains [1/s^2], [1/s] (scalar or (k,)).
        force_kp, force_kd: force-form PD gains (units of force per error).

    Attributes:
        weights: per-row weights (k,) of the task's cost, or None for all ones
            (module docstring).
    """

    space = "acceleration"
    _weights: np.ndarray | None = None
    #: the compiled row kernel of the task's type, "module:function" (`wbc.program`),
    #: or None (rows from `residual` and `feedforward`)
    row_kernel: str | None = None
    kp, kd, force_kp, force_kd = _Gain(), _Gain(), _Gain(), _Gain()

    def __init__(
        self,
        name: str,
        dim: int,
        kp: float | np.ndarray = 0.0,
        kd: float | np.ndarray = 0.0,
        force_kp: float | np.ndarray = 0.0,
        force_kd: float | np.ndarray = 0.0,
    ) -> None:
        self.name = checks.text("task name", name)
        self.dim = checks.integer("task dim", dim, 1, MAX_DIM)
        self.kp, self.kd, self.force_kp, self.force_kd = kp, kd, force_kp, force_kd
        self._zero = checks.readonly(np.zeros(self.dim))

    @property
    def weights(self) -> np.ndarray | None:
        """Per-row weights (k,) of the task's cost, or None for all ones."""
        return self._weights

    @weights.setter
    def weights(self, value: np.ndarray | None) -> None:
        self._weights = value
        _EPOCH[0] += 1

    @abstractmethod
    def residual(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Task error and its derivatives at `state`.

        Returns:
            (e, J, bias): error e (k,), Jacobian de/dq (k, nv), and Jdot v (k,),
            so that edot = J v and eddot = J qdd + bias.
        """

    def feedforward(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """Feed-forward task acceleration and force (k,), zero by default."""
        return self._zero, self._zero

    def kernel_spec(self, robot) -> tuple[int, Sequence[int], np.ndarray] | None:
        """(kind, int parameters, constant floats) of this task for `row_kernel` on
        `robot` (a `RobotModel`), or None when this configuration is evaluated in
        Python; with `row_kernel` only (`wbc.program`)."""
        raise NotImplementedError(f"{type(self).__name__} has no row kernel")

    #: float64 parameters the row kernel reads each tick (targets...), kept current in
    #: place by the task's setters (their address must not change); with `row_kernel`
    kernel_params: np.ndarray

    def kernel_prepare(self, state: State) -> None:
        """Per-tick hook before the row kernel runs (e.g. to write per-tick inputs from
        `State.info` into `kernel_params`); nothing by default."""
        return None

    def is_active(self, state: State) -> bool:
        """Whether the task takes part at this tick (e.g. singularity avoidance)."""
        return True

    def compute(self, state: State) -> TaskEquation:
        """Linearize the task at `state` (see the module docstring)."""
        e, J, bias = self.residual(state)
        return TaskEquation.from_pd(self, e, J, bias, state)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, dim={self.dim})"


def check_equation(eq: TaskEquation, nv: int) -> TaskEquation:
    """Validate shapes and finiteness of a task equation (for tests and debugging).

    Args:
        eq: the equation; nv: columns J must have (na for torque tasks).
    """
    k = eq.J.shape[0]
    checks.array(f"{eq.name}.J", eq.J, (k, nv))
    for attr in ("bias", "acc_ref", "force_ref"):
        checks.array(f"{eq.name}.{attr}", getattr(eq, attr), (k,))
    if eq.space not in SPACES:
        raise InvalidParameterError(f"{eq.name}.space must be one of {SPACES}, got {eq.space!r}")
    return eq
