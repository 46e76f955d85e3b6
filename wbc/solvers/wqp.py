"""`wqp`: one weighted QP over x = [qdd; tau; lambda], and the QP backends.

    min_x  sum_tasks w ||W_r^(1/2) (J qdd + bias - acc_ref)||^2     (torque tasks: J tau)
           + eps_qdd ||qdd||^2 + eps_tau ||tau||^2 + eps_lambda ||lambda||^2
           + rho ||Pi_W (tau - tau_d)||_W^2                         (contact distribution)
    s.t.   M qdd + h = S tau + Jc^T lambda                          (dynamics (2))
           Jc qdd = -Jc_dot v                                       (contacts (7))
           lb <= A x <= ub                                          (the stack's constraints)

w is the stack weight of the task, W_r its row `weights`. All levels are flattened into
the one sum: priorities come only from the weights (use `hqp` for strict ones).

Regularization. eps (default 1e-10 on qdd, 0 on tau and lambda) makes the problem
strictly convex where the tasks leave accelerations free; it biases a task that can be
met exactly by ~eps / sigma_min(J)^2 of its scale (~1e-6 on the biped). With active
contacts the tasks fix only Gamma^T tau; the contact-distribution term then picks the
contact forces as the eq. (27) distribution does: Pi_W = Jc^T (Jc W Jc^T)^-1 Jc W is
the W-orthogonal projector onto the torques that contact forces can change, and
(W, tau_d) come from the stack's torque tasks (as in `fl`; W = I, tau_d = 0 without
one; W normalized to mean diagonal 1). The term vanishes at the eq. (27) torque for
any motion, so unlike a torque cost it never pulls the accelerations: without active
inequalities and torque tasks, `wqp` on a square stack gives the `fl` torques and
forces. A torque task itself is a full torque cost w ||tau - tau_d||_W^2 (it trades
torque against the other tasks). Full actuation only; for S != I the term is left out.

Backends: "proxqp" (default) is proxsuite's dense ProxQP, built once per problem
structure (sizes and active contacts) and then updated and warm-started from the
previous tick's primal-dual solution. Any other name is a `qpsolvers` backend
(osqp, daqp, ...; "qpsolvers:NAME" forces that route, e.g. "qpsolvers:proxqp"), called
through `qpsolvers.solve_problem` with the previous x as initial guess (qpsolvers builds
the problem anew each call).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers
from proxsuite import proxqp

from wbc import checks
from wbc.constraints import ConstraintRows, Rows, violation
from wbc.exceptions import (
    InvalidParameterError,
    NoSolutionFound,
    SingularStackError,
    UnknownNameError,
)
from wbc.model import State
from wbc.reduced import spd_solve
from wbc.solvers.base import (
    Solution,
    Solver,
    Weighted,
    make_solution,
    register_solver,
    torque_quadratic,
)
from wbc.stack import Stack


@dataclass(slots=True, eq=False)
class QpProblem:
    """min 1/2 x^T H x + g^T x  s.t.  A x = b,  l <= C x <= u (what NoSolutionFound carries)."""

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray


_ACCEPTED = (proxqp.PROXQP_SOLVED, proxqp.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE)


def _violation(p: QpProblem, x: np.ndarray) -> float:
    """Largest violation of the constraints of `p` at x (equalities, then the rows)."""
    equality = float(np.max(np.abs(p.A.dot(x) - p.b), initial=0.0))
    return max(equality, violation((p.C, p.l, p.u), x))


class ProxqpBackend:
    """proxsuite dense ProxQP, one persistent QP object per problem structure.

    Args:
        eps_abs, eps_rel: ProxQP stopping tolerances.
        max_iter: iteration limit (hitting it triggers the retries of feasibility_tol).
        max_iter_in: inner iteration limit per outer iteration (bounds the worst case:
            ProxQP's 1500 let a degenerate hqp level run for seconds).
        default_rho: ProxQP's primal proximal parameter. It must stay well below the
            smallest curvature of the cost (the regularization, 1e-10 by default):
            directions the tasks leave free then converge in a few iterations, where
            ProxQP's own 1e-6 needs thousands.
        eps_infeasible: ProxQP's primal and dual infeasibility tolerances. Its default
            1e-4 declares feasible hqp levels (locked tasks plus active inequalities)
            infeasible after 2 iterations.
        feasibility_tol: a problem ProxQP reports infeasible (or unsolved within
            max_iter) is solved again cold in ProxQP's closest-primal-feasible mode, and
            that result is accepted when its primal residual is below this: a problem
            feasible only up to rounding, as the locked levels of hqp with active
            inequalities are. As a last resort that result is accepted whatever
            ProxQP's status when its constraint violation (computed here) and dual
            residual are below feasibility_tol * max(1, |x|_inf): the absolute
            eps_abs cannot be certified when x is large. Measured in walks under
            0.03 rad of angle noise: a wqp problem with |x| ~ 8e5 stalled at
            residuals ~5e-9 for up to 10^4 iterations (MAX_ITER); an hqp level with
            |x| ~ 341 was reported PRIMAL_INFEASIBLE with a violation of 2.8e-6; DAQP
            solved both, to the same x. Otherwise NoSolutionFound.
        warm_start: start each solve from the previous tick's primal-dual solution.
        **settings: other `proxqp.Settings` attributes (e.g. verbose=True).
    """

    name = "proxqp"

    def __init__(
        self,
        eps_abs: float = 1e-9,
        eps_rel: float = 0.0,
        max_iter: int = 200,
        max_iter_in: int = 100,
        default_rho: float = 1e-12,
        eps_infeasible: float = 1e-10,
        feasibility_tol: float = 1e-6,
        warm_start: bool = True,
        **settings: Any,
    ) -> None:
        probe = proxqp.dense.QP(1, 0, 0).settings
        for key, value in settings.items():
            if not hasattr(probe, key):
                valid = [a for a in dir(probe) if not a.startswith("_")]
                raise UnknownNameError("proxqp setting", key, valid)
            try:
                setattr(probe, key, value)
            except (TypeError, ValueError, OverflowError):
                kind = type(getattr(probe, key)).__name__
                raise InvalidParameterError(
                    f"proxqp setting {key} must be a {kind}, got {value!r}"
                ) from None
        self.settings = {
            "eps_abs": checks.positive("eps_abs", eps_abs),
            "eps_rel": checks.nonnegative("eps_rel", eps_rel),
            "max_iter": checks.integer("max_iter", max_iter, 1, 10**7),
            "max_iter_in": checks.integer("max_iter_in", max_iter_in, 1, 10**7),
            "default_rho": checks.positive("default_rho", default_rho),
            "eps_primal_inf": checks.positive("eps_infeasible", eps_infeasible),
            "eps_dual_inf": eps_infeasible,
            **settings,
        }
        self.feasibility_tol = checks.positive("feasibility_tol", feasibility_tol)
        self.warm_start = checks.flag("warm_start", warm_start)
        self._qps: dict[Any, Any] = {}

    def solve(self, key: Any, p: QpProblem) -> tuple[np.ndarray, int]:
        """Solve `p`, reusing the QP object of `key`; returns (x, iterations)."""
        dims = (p.H.shape[0], p.A.shape[0], p.C.shape[0])
        qp = self._qps.get((key, dims))
        if qp is not None:
            # Keeps the preconditioner of the first tick: recomputing it costs ~60 us.
            qp.update(p.H, p.g, p.A, p.b, *self._rows(p))
            qp.solve()
            results = qp.results  # each binding attribute access costs ~0.2-0.4 us
            info = results.info
            if self._accepted(info):
                return results.x.copy(), int(info.iter)
            # A warm start far from the new solution (the active set or the locks of
            # hqp changed) can make ProxQP stop early or report infeasibility: retry cold.
        iterations, first = 0, None
        for closest in (False, True):
            qp = self._new(p, dims, closest)
            qp.solve()
            info = qp.results.info
            iterations += int(info.iter)
            if self._accepted(info):
                # A problem feasible only up to rounding keeps its closest-feasible QP,
                # so the next ticks solve in that mode instead of failing first.
                self._qps[(key, dims)] = qp
                return qp.results.x.copy(), iterations
            if first is None:
                first = info
        x = qp.results.x
        tol = self.feasibility_tol * max(1.0, float(np.max(np.abs(x), initial=0.0)))
        violation = _violation(p, x)
        if max(violation, info.dua_res) <= tol:  # whatever the status says
            self._qps[(key, dims)] = qp
            return x.copy(), iterations
        self._qps.pop((key, dims), None)
        status = first.status.name
        raise NoSolutionFound(
            f"proxqp: {status} after {first.iter} iterations; the closest feasible point "
            f"violates the constraints by {violation:.3g} with dual residual "
            f"{info.dua_res:.3g} (tolerance {tol:.3g})",
            problem=p,
            status=status,
        )

    def _accepted(self, info: Any) -> bool:
        # SOLVED, or (closest-feasible mode) a point whose residual is rounding only
        return info.status in _ACCEPTED and info.pri_res <= self.feasibility_tol

    @staticmethod
    def _rows(p: QpProblem) -> tuple[np.ndarray | None, ...]:
        return (p.C, p.l, p.u) if p.C.shape[0] else (None, None, None)

    def _new(self, p: QpProblem, dims: tuple[int, int, int], closest: bool = False) -> Any:
        qp = proxqp.dense.QP(*dims)
        for name, value in self.settings.items():
            setattr(qp.settings, name, value)
        qp.settings.primal_infeasibility_solving = closest
        if self.warm_start:
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        qp.init(p.H, p.g, p.A, p.b, *self._rows(p))
        return qp


class QpsolversBackend:
    """Any `qpsolvers` backend, warm-started with the previous x of the same structure.

    Args:
        name: the qpsolvers solver name; **options: passed to `qpsolvers.solve_problem`.
    """

    def __init__(self, name: str, **options: Any) -> None:
        self.name, self.options = name, options
        self._x: dict[Any, np.ndarray] = {}

    def solve(self, key: Any, p: QpProblem) -> tuple[np.ndarray, int]:
        """Solve `p` (two-sided rows become G x <= h, infinite bounds dropped)."""
        fu, fl = np.isfinite(p.u), np.isfinite(p.l)
        G = np.vstack((p.C[fu], -p.C[fl]))
        h = np.concatenate((p.u[fu], -p.l[fl]))
        problem = qpsolvers.Problem(
            p.H, p.g, G if h.size else None, h if h.size else None, p.A, p.b
        )
        k = (key, p.H.shape[0])
        try:
            sol = qpsolvers.solve_problem(
                problem, self.name, initvals=self._x.get(k), **self.options
            )
        except (TypeError, ValueError) as exc:  # an option the backend does not take
            raise InvalidParameterError(
                f"QP backend {self.name!r} refused its options {self.options}: {exc}"
            ) from None
        if not sol.found or sol.x is None:
            self._x.pop(k, None)
            raise NoSolutionFound(f"{self.name}: no solution found", problem=p, status="not found")
        self._x[k] = sol.x
        # osqp and proxqp report their count in extras["info"].iter; daqp reports none
        iterations = getattr(sol.extras.get("info"), "iter", 0) or 0
        return np.array(sol.x, dtype=float), int(iterations)


def available_backends() -> list[str]:
    """Backend names: "proxqp" (persistent proxsuite), every installed qpsolvers backend,
    and "qpsolvers:NAME" for each (forces the qpsolvers route, also for proxqp)."""
    names = list(qpsolvers.available_solvers)
    return sorted({"proxqp", *names, *(f"qpsolvers:{n}" for n in names)})


def make_backend(name: str = "proxqp", **options: Any) -> ProxqpBackend | QpsolversBackend:
    """The backend `name` with its options; UnknownNameError lists the available ones."""
    if not isinstance(name, str):
        raise UnknownNameError("QP backend", repr(name), available_backends())
    if name == "proxqp":
        return ProxqpBackend(**options)
    solver = name.removeprefix("qpsolvers:")
    if solver not in qpsolvers.available_solvers:
        raise UnknownNameError("QP backend", name, available_backends())
    return QpsolversBackend(solver, **options)


def _regularization(value: float | Sequence[float]) -> np.ndarray:
    # One value regularizes qdd only: eps on tau or lambda would bias the distribution.
    try:
        r = np.array([value, 0.0, 0.0] if np.ndim(value) == 0 else value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        r = np.full(1, np.nan)
    if r.shape != (3,) or not np.all(np.isfinite(r)) or np.any(r < 0):
        raise InvalidParameterError(
            f"regularization must be >= 0, one value (qdd) or (qdd, tau, lambda), got {value!r}"
        )
    return r


class QpFormulation:
    """Builds the pieces of the QP of the module docstring at a State.

    What depends only on the layout of x (the regularization diagonal, the -S block of
    the dynamics) is built once per (nv, na, k); the constraint rows are cached per set
    of active contacts by `ConstraintRows`.

    Args:
        regularization: eps for (qdd, tau, lambda), or one value for qdd.
        distribution: rho of the contact-distribution term (0 to leave it out).
    """

    def __init__(
        self,
        regularization: float | Sequence[float] = (1e-10, 0.0, 0.0),
        distribution: float = 1e-4,
    ) -> None:
        self.eps = _regularization(regularization)
        self.distribution = checks.nonnegative("distribution", distribution)
        self.constraint_rows = ConstraintRows()
        self._templates: dict[tuple[int, ...], tuple[np.ndarray, ...]] = {}
        self._torque_block: tuple | None = None  # (W, Ht, W + Ht dense, -W tau_d)

    def _template(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        nv, na, k = state.nv, state.na, state.nk
        key = (nv, na, k, id(state.actuation))  # S is the model's read-only array
        t = self._templates.get(key)
        if t is None:
            A = np.zeros((nv + k, nv + na + k))
            A[:nv, nv : nv + na] = -state.actuation
            H = np.diag(np.repeat(self.eps, (nv, na, k)))
            t = (A, H, H[:nv, :nv].copy(), H[nv : nv + na, nv : nv + na].copy())
            self._templates[key] = t
        return t

    def dynamics(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """Equalities A x = b: the dynamics (2) and the contact constraint (7)."""
        nv, na = state.nv, state.na
        A = self._template(state)[0].copy()
        A[:nv, :nv] = state.M
        b = np.empty(A.shape[0])
        np.negative(state.h, out=b[:nv])
        if state.nk:
            np.negative(state.Jc.T, out=A[:nv, nv + na :])
            A[nv:, :nv] = state.Jc
            np.negative(state.contact_drift, out=b[nv:])
        return A, b

    def cost(
        self,
        state: State,
        J: np.ndarray,
        r: np.ndarray,
        w: np.ndarray | float,
        torque: Sequence[Weighted],
        distribution: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """H, g of the tasks plus the regularization and the distribution term.

        1/2 x^T H x + g^T x is half the module docstring's cost (same minimizer, and
        no factor 2 to multiply in).

        Args:
            state: the tick's State.
            J, r, w: the stacked acceleration tasks (m, nv), their bias - acc_ref (m,)
                and row weights ((m,), or one float); m may be 0.
            torque: the torque tasks as (equation, stack weight, row weights).
            distribution: (Hd, gd) of `distribution_cost` to add to the torque block, or
                None to derive the term from `torque`.
        """
        nv, na = state.nv, state.na
        _, H, Hq, Ht = self._template(state)
        H = H.copy()
        g = np.zeros(H.shape[0])
        if J.shape[0]:
            JT = J.T if type(w) is float and w == 1.0 else J.T * w  # no product for 1.0
            H[:nv, :nv] = JT.dot(J) + Hq
            g[:nv] = JT.dot(r)
        # The torque tasks as (tau - tau_d)^T W (tau - tau_d); W is a diagonal (na,)
        # for the usual single J = I regularization.
        W, Wt = torque_quadratic(torque, na)
        if distribution is None:
            distribution = self.distribution_cost(state, W, Wt)
        t = slice(nv, nv + na)
        if W is not None:
            c = self._torque_block
            if c is None or c[0] is not W or c[1] is not Ht:  # W is cached per equations
                c = self._torque_block = (W, Ht, (np.diag(W) if W.ndim == 1 else W) + Ht, -Wt)
            if distribution is None:
                H[t, t], g[t] = c[2], c[3]
            else:
                H[t, t], g[t] = c[2] + distribution[0], c[3] + distribution[1]
        elif distribution is not None:
            H[t, t] += distribution[0]
            g[t] = distribution[1]
        return H, g

    def distribution_cost(
        self, state: State, W: np.ndarray | None, Wt: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Hessian and gradient (at tau = 0) of rho ||Pi_W (tau - tau_d)||_W^2, for the
        torque tasks' (W, W tau_d) of `torque_quadratic`; None without contacts (or for
        S != I). Torque tasks that leave a torque unweighted (W singular) give W = I,
        tau_d = 0.
        """
        if not (state.nk and self.distribution and state.na == state.nv):
            return None
        Jc, X = state.Jc, None
        if W is not None:
            if W.ndim == 1:
                JW, scale = Jc * W, self.distribution * W.shape[0] / sum(W.tolist())
            else:
                JW, scale = Jc.dot(W), self.distribution * W.shape[0] / np.trace(W)
            try:
                X = spd_solve(JW.dot(Jc.T), JW, "Jc W Jc^T")  # (Jc W Jc^T)^-1 Jc W
            except SingularStackError:
                X = None
        if X is None:
            JW, scale, Wt = Jc, self.distribution, None
            X = spd_solve(Jc.dot(Jc.T), Jc, "Jc Jc^T")
        Hd = scale * JW.T.dot(X)
        if Wt is None:  # tau_d = 0
            return Hd, np.zeros(state.na)
        return Hd, -scale * X.T.dot(Jc.dot(Wt))

    def constraints(self, stack: Stack, state: State) -> Rows:
        """The stack's constraint rows (C, l, u) at `state`."""
        return self.constraint_rows(stack.constraints, state)


class QpSolver(Solver):
    """What the QP solvers share: a backend and the (qdd, tau, lambda) formulation.

    Args:
        backend: "proxqp" or a qpsolvers backend name.
        regularization: eps of (qdd, tau, lambda), or one value for qdd.
        distribution: rho of the contact-distribution term.
        **backend_options: passed to the backend (e.g. eps_abs for proxqp).
    """

    def __init__(
        self,
        backend: str = "proxqp",
        regularization: float | Sequence[float] = (1e-10, 0.0, 0.0),
        distribution: float = 1e-4,
        **backend_options: Any,
    ) -> None:
        self.backend = make_backend(backend, **backend_options)
        self.formulation = QpFormulation(regularization, distribution)


@register_solver("wqp")
class WeightedQP(QpSolver):
    """One weighted QP (module docstring; arguments of `QpSolver`)."""

    def _solve(self, stack: Stack, state: State) -> Solution:
        eqs = stack.compute(state)
        f = self.formulation
        H, g = f.cost(state, eqs.J, eqs.bias - eqs.acc_ref, eqs.row_weights, eqs.torque)
        A, b = f.dynamics(state)
        rows = f.constraints(stack, state)
        p = QpProblem(H, g, A, b, *rows)
        x, iterations = self.backend.solve(("wqp", state.contact_set.names), p)
        return make_solution(self.name, stack, state, eqs, x, "solved", iterations, rows)

    def __repr__(self) -> str:
        return f"WeightedQP(backend={self.backend.name!r})"
