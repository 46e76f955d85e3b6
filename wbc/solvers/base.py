"""The solver contract: `Solver.solve(stack, state) -> Solution`, and what solvers share.

A solver is registered by name (`register_solver`) and built by
`wbc.solvers.get_solver(name, **options)`. It keeps whatever it can reuse between
ticks (QP objects, warm starts), so build it once and call `solve` every tick.

The QP solvers enforce a stack's constraints; the laws of `IGNORES_CONSTRAINTS` (`fl`,
`nullspace`) have no place for them: `make_solution` then warns once per stack and
constraint list (`ConstraintIgnoredWarning`), and `Solution.violation` says by how much.
"""

from __future__ import annotations

import math
import time
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar, TypeVar

import numpy as np
from scipy.linalg import lapack

from wbc import checks, compiled
from wbc.constraints import Constraint, Rows, stack_rows, violation
from wbc.contacts import Wrench, wrenches
from wbc.exceptions import ConstraintIgnoredWarning, NoSolutionFound, SingularStackError
from wbc.kernels import memory
from wbc.model import State
from wbc.registry import TypeRegistry
from wbc.stack import Stack, StackEquations
from wbc.task import TaskEquation

T = TypeVar("T", bound=type)


@dataclass(slots=True, eq=False)
class Solution:
    """What a solver returns (it raises NoSolutionFound instead of returning nothing).

    Attributes:
        tau: joint torques (na,) [N m].
        qdd: joint accelerations (nv,) [rad/s^2] (for `nullspace`, those the torques
            produce with the contacts, by forward dynamics).
        forces: contact forces [N] by contact frame, world axes along each contact's
            axes: the active contacts' lambda (a surface contact's net force (3,), the
            sum of its corners') and the base reaction (computed on first access, like
            residuals, wrenches and violation).
        wrenches: per active surface contact, its `wbc.contacts.Wrench` in the contact
            frame: force (3,) [N], torque (3,) about the frame's origin [N m], centre
            of pressure (2,) [m].
        status: "solved" or the backend's status.
        solve_time: wall time of `solve` [s] (tasks + solver, not the model update).
        solver: the solver's name; iterations: QP iterations (0 for fl, nullspace).
        x: the decision vector [qdd; tau; lambda].
    """

    tau: np.ndarray
    status: str
    solve_time: float
    solver: str
    iterations: int
    _x: np.ndarray = field(repr=False)
    _equations: StackEquations = field(repr=False)
    _rows: Rows | None = field(repr=False)
    _constraints: Sequence[Constraint] = field(repr=False)
    _state: State = field(repr=False)
    _residuals: dict[str, np.ndarray] | None = field(default=None, repr=False)
    _forces: dict[str, np.ndarray] | None = field(default=None, repr=False)
    _wrenches: dict[str, Wrench] | None = field(default=None, repr=False)

    @property
    def x(self) -> np.ndarray:
        """The decision vector [qdd; tau; lambda] (nx,)."""
        return self._x

    @property
    def qdd(self) -> np.ndarray:
        """Joint accelerations (nv,) [rad/s^2] (see the class docstring)."""
        return self.x[: self._state.nv]

    @property
    def forces(self) -> dict[str, np.ndarray]:
        """Contact forces [N] by contact frame (see the class docstring)."""
        if self._forces is None:
            self._forces = self._state.contact_forces(self.x)
        return self._forces

    @property
    def wrenches(self) -> dict[str, Wrench]:
        """Wrench (force, torque, CoP) of each active surface contact in its frame."""
        if self._wrenches is None:
            self._wrenches = wrenches(self._state, self.x)
        return self._wrenches

    @property
    def residuals(self) -> dict[str, np.ndarray]:
        """Task residuals by task name: J qdd + bias - acc_ref (J tau - acc_ref for torque
        tasks). Computed on first access: diagnostics stay out of the control loop."""
        if self._residuals is None:
            self._residuals = {
                eq.name: eq.residual(self.tau if eq.space == "torque" else self.qdd)
                for eq in self._equations.equations
            }
        return self._residuals

    @property
    def violation(self) -> float:
        """Largest violation of the stack's constraints at x (0 when all hold)."""
        if self._rows is None:
            self._rows = stack_rows(self._constraints, self._state)
        return violation(self._rows, self.x)

    @property
    def equations(self) -> list[TaskEquation]:
        """The task equations the solution was computed from, highest level first."""
        return self._equations.equations


#: solvers whose law cannot enforce constraints (they solve without them)
IGNORES_CONSTRAINTS = frozenset({"fl", "nullspace"})


def warn_ignored_constraints(solver: str, stack: Stack) -> None:
    """One ConstraintIgnoredWarning per stack and solver of `IGNORES_CONSTRAINTS` (again
    when constraints are added); nothing for a stack without constraints. The stack
    keeps the number of constraints each solver warned about (`Stack.warned`)."""
    n = len(stack.constraints)
    if not n or stack.warned.get(solver) == n:
        return
    stack.warned[solver] = n  # for the others too: `make_solution` then skips the call
    if solver not in IGNORES_CONSTRAINTS:
        return
    names = ", ".join(f"{c.name} ({type(c).__name__})" for c in stack.constraints)
    warnings.warn(
        f"{solver} cannot enforce constraints and ignores {names}: Solution.violation "
        "reports how far they are violated (wqp and hqp enforce them)",
        ConstraintIgnoredWarning,
        stacklevel=5,  # the caller of Solver.solve
    )


def make_solution(
    solver: str,
    stack: Stack,
    state: State,
    equations: StackEquations,
    x: np.ndarray,
    status: str = "solved",
    iterations: int = 0,
    rows: Rows | None = None,
    finite: bool = False,
) -> Solution:
    """A Solution from the decision vector x = [qdd; tau; lambda]; warns if `solver`
    ignores the stack's constraints (`warn_ignored_constraints`). Its torques must be
    finite (NoSolutionFound, `torques_not_finite`), unless the caller's kernel checked
    them (`finite`)."""
    constraints = stack.constraints
    if constraints and stack.warned.get(solver) != len(constraints):
        warn_ignored_constraints(solver, stack)
    nv = state.nv
    tau = x[nv : nv + state.na]
    if not finite and not math.isfinite(tau.dot(tau)):  # overflow of a huge state or target
        raise torques_not_finite(solver, tau)
    return Solution(
        tau, status, 0.0, solver, iterations, x, equations, rows, tuple(constraints), state
    )


def torques_not_finite(solver: str, tau: np.ndarray) -> NoSolutionFound:
    """The error of a solve whose torques are not finite (an overflow)."""
    return NoSolutionFound(
        f"{solver}: the torques are not finite ({tau.tolist()}); the state or a task"
        " target is out of range",
        status="non-finite",
    )


class Solver(ABC):
    """Base class: `solve` times `_solve`, which subclasses implement (their Solution
    comes from `make_solution`, which refuses torques that are not finite)."""

    name: ClassVar[str] = "solver"

    def solve(self, stack: Stack, state: State) -> Solution:
        """Torques realizing `stack` at `state` (see the subclass for the law)."""
        t0 = time.perf_counter()
        sol = self._solve(stack, state)
        sol.solve_time = time.perf_counter() - t0
        return sol

    @abstractmethod
    def _solve(self, stack: Stack, state: State) -> Solution: ...

    def prepare_tick(self, stack: Stack, state: State) -> tuple[Callable, np.ndarray]:
        """`wbc.tick.Tick`'s run for the layout of `stack` at `state` (x at a State of
        the same layout, or None when the kernels cannot finish it), and x at `state`
        (solved by `solve`). This default runs `solve` each tick."""
        return self._solve_each_tick(stack), self.solve(stack, state).x

    def _solve_each_tick(self, stack: Stack) -> Callable:
        def run(s: State) -> np.ndarray:
            return self.solve(stack, s).x

        return run

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class KernelLaw(Solver):
    """A solver whose law is one kernel call over the State and the task rows (`fl`,
    `nullspace`): ``kernel(buf, R, builtin rows, table, param, x) -> status``, the
    table from `KernelTables`, `param` the scalar attribute named by `PARAM`."""

    KERNEL: ClassVar[str] = ""  #: "module:function" of the kernel
    PARAM: ClassVar[str] = ""  #: the solver attribute passed as the kernel's scalar

    def __init__(self) -> None:
        self._tables = KernelTables()
        self._kernel = compiled.kernel(self.KERNEL)

    def prepare_tick(self, stack: Stack, state: State) -> tuple[Callable, np.ndarray]:
        """The kernel call of `_solve` on preallocated rows and x (`wbc.tick.Tick`)."""
        sol = self.solve(stack, state)
        eqs, nv = sol._equations, state.nv
        W, tau_d = torque_norm(eqs.torque, nv) if state.nk else (None, None)
        tab = self._tables(eqs, state, W, tau_d)
        R, x = np.empty_like(eqs.R), np.empty_like(sol.x)
        lay, builtin, kernel, param = eqs._lay, eqs.builtin, self._kernel, self.PARAM

        def run(s: State) -> np.ndarray | None:
            lay.fill(s, R)
            return None if kernel(s.buf, R, builtin, tab, getattr(self, param), x) else x

        return run, sol.x


_NO_ARRAY = checks.readonly(np.zeros(1))


class KernelTables:
    """The int64 table of the `fl` and `nullspace` kernels per (layout, active contacts,
    W, tau_d), kept with the arrays it points to (their addresses are in it):

        nq, nv, k, contacts, W kind (0: identity, 1: diagonal, 2: full), Kp, Kd,
        contact table, W, tau_d, Kp_f, Kd_f, levels, level table (start, stop, projected)
    """

    def __init__(self) -> None:
        self._cache: dict[tuple, tuple] = {}
        self._last: tuple = (None, None, None, None, None)

    def __call__(
        self, eqs: StackEquations, state: State, W: np.ndarray | None, tau_d: np.ndarray | None
    ) -> np.ndarray:
        lay, cs = eqs._lay, state.contact_set
        last = self._last  # the common case: the same as the last tick
        if last[0] is lay and last[1] is cs and last[2] is W and last[3] is tau_d:
            return last[4]
        key = (id(lay), id(cs), id(W), id(tau_d))
        hit = self._cache.get(key)
        if hit is None:
            if len(self._cache) >= 64:  # layouts or W rebuilt often: start again
                self._cache.clear()
            kind = 0 if W is None else (1 if W.ndim == 1 else 2)
            Wa = _NO_ARRAY if W is None else np.ascontiguousarray(W, dtype=float)
            td = _NO_ARRAY if tau_d is None else np.ascontiguousarray(tau_d, dtype=float)
            levels = np.array(
                [(rows.start, rows.stop, lev.projected) for lev, rows, *_ in lay.levels],
                dtype=np.int64,
            ).reshape(-1, 3)
            arrays = (lay.kp, lay.kd, cs.kernel_table, Wa, td, lay.fkp, lay.fkd)
            head = [state.layout.nq, state.nv, cs.k, len(cs.contacts), kind]
            addr = [memory.address(a) for a in arrays]
            tab = np.array([*head, *addr, len(levels), memory.address(levels)], dtype=np.int64)
            hit = self._cache[key] = (tab, (lay, cs, W, tau_d, arrays, levels))
        self._last = (lay, cs, W, tau_d, hit[0])
        return hit[0]


#: a task equation with its stack weight and row weights
Weighted = tuple[TaskEquation, float, np.ndarray | None]


_EYES: dict[int, bytes] = {}


def _eye_bytes(n: int) -> bytes:
    eye = _EYES.get(n)
    if eye is None:
        eye = _EYES[n] = np.eye(n).tobytes()
    return eye


_TORQUE_TERMS: dict[tuple, tuple] = {}


def _per_equations(compute: Callable) -> Callable:
    """Cache `compute(torque, na)` per identity of the torque tasks' equations.

    A torque task's equation is usually the same object tick after tick (`TorqueTask`
    rebuilds it only when its target changes), so its W and tau_d are computed once.
    The entry holds the equations, so their ids cannot be reused while it lives
    (equations are read-only by convention).
    """

    last: list = [None, 0, None]  # the last call's list object, na and result

    def cached(torque: Sequence[Weighted], na: int):
        if not torque:
            return None, None
        if torque is last[0] and na == last[1]:  # the same list (`_Layout.weighted_torque`)
            return last[2]
        key = (compute, na, *[(id(eq), w, id(rw)) for eq, w, rw in torque])
        hit = _TORQUE_TERMS.get(key)
        if hit is None:
            if len(_TORQUE_TERMS) >= 64:  # tasks that build a new equation every tick
                _TORQUE_TERMS.clear()
            hit = _TORQUE_TERMS[key] = (tuple(torque), compute(torque, na))
        last[:] = torque, na, hit[1]
        return hit[1]

    cached.__doc__, cached.__name__ = compute.__doc__, compute.__name__
    return cached


@_per_equations
def torque_quadratic(
    torque: Sequence[Weighted], na: int
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The torque-space tasks' cost as 1/2 tau^T W tau - (W tau_d)^T tau: (W, W tau_d).

    sum_i w_i ||J_i tau - ref_i||^2_{diag(weights_i)} gives W = sum_i w_i J_i^T diag J_i
    and W tau_d = sum_i w_i J_i^T diag ref_i. One task with J = I (the usual torque
    regularization) gives W as its diagonal (na,). (None, None) without torque tasks.
    Computed once per set of equations (`_per_equations`); the arrays are read-only.
    """
    if len(torque) == 1:
        eq, w, rw = torque[0]
        # bitwise comparison: 0.2 us, where np.array_equal takes 3 us
        if eq.J.shape == (na, na) and eq.J.tobytes() == _eye_bytes(na):
            W = np.full(na, w) if rw is None else w * rw
            return checks.readonly(W), checks.readonly(W * eq.acc_ref)
    W, Wt = np.zeros((na, na)), np.zeros(na)
    for eq, w, rw in torque:
        JT = eq.J.T * (w if rw is None else w * rw)
        W += JT.dot(eq.J)
        Wt += JT.dot(eq.acc_ref)
    return checks.readonly(W), checks.readonly(Wt)


@_per_equations
def torque_norm(torque: Sequence[Weighted], na: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """W and tau_d of eq. (27) from the torque-space tasks (None, None if there are none).

    W is (na,) (a diagonal) or (na, na), from `torque_quadratic`; it must be positive
    definite, else SingularStackError. Computed once per set of equations.
    """
    W, Wt = torque_quadratic(torque, na)
    if W.ndim == 1:
        if min(W.tolist()) > 0.0:
            return W, checks.readonly(Wt / W)
        info = 1
    else:
        _, tau_d, info = lapack.dposv(W, Wt)
    if info != 0:
        names = [eq.name for eq, _, _ in torque]
        raise SingularStackError(
            f"the torque tasks {names} do not weigh every torque: their W is singular"
        )
    return W, checks.readonly(tau_d)


#: the solvers by name; `register_solver` adds to it and refuses a taken name
SOLVERS = TypeRegistry("solver", Solver, attr="name")


def register_solver(name: str) -> Callable[[T], T]:
    """Class decorator registering a Solver subclass under `name`."""
    return SOLVERS.register(name)
