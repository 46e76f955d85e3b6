"""The QP backends of `wqp` and `hqp`: DAQP (default), ProxQP, any qpsolvers solver.

A backend has ``name`` and ``solve(key, problem) -> (x, iterations)``; `key` names the
problem's structure (solver, active contacts, level), so a backend may keep per
structure what it can reuse. It raises NoSolutionFound (carrying the full-form
`QpProblem`) when it finds no solution.

* "daqp" (`DaqpBackend`, the default): DAQP, an exact dual active-set solver, on the
  reduced form of `wbc.kernels.qp` (a `Workspace` level prepared by `QpFormulation`),
  called from the kernel through DAQP's C entry point. What it cannot solve (DAQP
  reports infeasibility or fails; the reduced form is not strictly convex, or its
  equalities are inconsistent) goes to ProxQP on the full form, with ProxQP's
  acceptance rules (`ProxqpBackend`), before NoSolutionFound.
* "proxqp" (`ProxqpBackend`): proxsuite's dense ProxQP on the full form, one persistent
  QP object per structure, updated and warm-started each tick.
* any other name: a `qpsolvers` backend on the full form ("qpsolvers:NAME" forces that
  route, also for proxqp and daqp).

Measured on the bench's wqp problems (`wbc.apps.bench.biped_scenario`, single / double
support; two runs on 2 cores shared with other jobs, medians per call): ProxQP's
update + solve of the full form (10 / 12 variables) 18-32 / 39-48 us, with F-ordered
arrays no faster (19-33 / 40-49); DAQP's Python API on the full form 27-48 / 38-48 us
(its Hessian is singular, so DAQP iterates proximally: 5 / 1 outer iterations), through
qpsolvers 55-89 / 70-91 us; on the reduced form (5 variables, Hessian I) DAQP's Python
API 8-11 us and ProxQP 21-25 us for the solve alone; the default, the reduced form
built and solved by DAQP in one kernel call, 9-11 / 15-17 us including the build. On
the reduced form the kernel's own work is ~2.5 us (single support) of which DAQP's C
call ~0.6 us; a tick whose unconstrained optimum is feasible does not call DAQP.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.metadata
from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers
from proxsuite import proxqp

from wbc import checks
from wbc.constraints import violation
from wbc.exceptions import InvalidParameterError, NoSolutionFound, UnknownNameError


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

    def copy(self) -> QpProblem:
        """A copy that owns its arrays (a backend's buffers are reused every tick)."""
        return QpProblem(*(np.array(a) for a in (self.H, self.g, self.A, self.b, self.C,
                                                  self.l, self.u)))  # fmt: skip


_ACCEPTED = (proxqp.PROXQP_SOLVED, proxqp.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE)


def _violation(p: QpProblem, x: np.ndarray) -> float:
    """Largest violation of the constraints of `p` at x (equalities, then the rows)."""
    equality = float(np.max(np.abs(p.A.dot(x) - p.b), initial=0.0))
    return max(equality, violation((p.C, p.l, p.u), x))


def _proxqp_option_names() -> list[str]:
    probe = proxqp.dense.QP(1, 0, 0).settings
    return [a for a in dir(probe) if not a.startswith("_")]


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
    reduced = False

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
                raise UnknownNameError("proxqp setting", key, _proxqp_option_names())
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
            x=np.array(x),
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

    reduced = False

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


# ---------------------------------------------------------------- DAQP

_c_int, _c_double, _c_void_p = ctypes.c_int, ctypes.c_double, ctypes.c_void_p


class DaqpProblemStruct(ctypes.Structure):
    """DAQPProblem of DAQP's types.h (0.11)."""

    _fields_ = [
        ("n", _c_int), ("m", _c_int), ("ms", _c_int), ("H", _c_void_p), ("f", _c_void_p),
        ("A", _c_void_p), ("bupper", _c_void_p), ("blower", _c_void_p), ("sense", _c_void_p),
        ("break_points", _c_void_p), ("nh", _c_int), ("problem_type", _c_int),
    ]  # fmt: skip


#: DAQP's settings (DAQPSettings of its types.h, 0.11), in order, with their C types
DAQP_SETTINGS = (
    ("primal_tol", _c_double), ("dual_tol", _c_double), ("zero_tol", _c_double),
    ("pivot_tol", _c_double), ("progress_tol", _c_double), ("cycle_tol", _c_int),
    ("iter_limit", _c_int), ("fval_bound", _c_double), ("eps_prox", _c_double),
    ("eta_prox", _c_double), ("rho_soft", _c_double), ("rel_subopt", _c_double),
    ("abs_subopt", _c_double), ("sing_tol", _c_double), ("refactor_tol", _c_double),
    ("time_limit", _c_double), ("w_soft", _c_double), ("eq_reduction", _c_int),
    ("presolve", _c_int),
)  # fmt: skip


class DaqpSettingsStruct(ctypes.Structure):
    """DAQPSettings of DAQP's types.h (0.11)."""

    _fields_ = list(DAQP_SETTINGS)


class DaqpResultStruct(ctypes.Structure):
    """DAQPResult of DAQP's api.h (0.11)."""

    _fields_ = [
        ("x", _c_void_p), ("lam", _c_void_p), ("fval", _c_double), ("soft_slack", _c_double),
        ("exitflag", _c_int), ("iter", _c_int), ("nodes", _c_int), ("solve_time", _c_double),
        ("setup_time", _c_double),
    ]  # fmt: skip


#: DAQP versions whose structs are the ones above (checked against types.h / api.h)
DAQP_LAYOUT_VERSIONS = ("0.11",)

#: DAQP's exit flags (constants.h)
DAQP_EXIT = {
    5: "FEASIBLE", 4: "OPTIMAL_INEXACT", 3: "CONSTRAINED_POINT", 2: "SOFT_OPTIMAL",
    1: "OPTIMAL", -1: "INFEASIBLE", -2: "CYCLE", -3: "UNBOUNDED", -4: "ITERLIMIT",
    -5: "NONCONVEX", -6: "OVERDETERMINED_INITIAL", -7: "TIMELIMIT", -8: "UNSUPPORTED",
}  # fmt: skip


@functools.cache
def daqp_c_entry() -> tuple[int, int] | None:
    """(address of daqp_quadprog, of daqp_default_settings) when the installed DAQP has
    the struct layout above and passes a self-check (its default settings as
    documented, one QP solved as its Python API solves it); None otherwise (DAQP is
    then called through its Python API)."""
    import daqp

    try:
        version = importlib.metadata.version("daqp")
    except importlib.metadata.PackageNotFoundError:
        return None
    if not any(version == v or version.startswith(v + ".") for v in DAQP_LAYOUT_VERSIONS):
        return None
    from wbc.kernels import qp_table as kt

    # the kernel's fixed offsets (n, m, ms; exitflag, iter) against ctypes' layout
    if (DaqpProblemStruct.m.offset, DaqpResultStruct.exitflag.offset,
            DaqpResultStruct.iter.offset) != (4, 32, 36):  # fmt: skip
        return None
    try:
        lib = ctypes.CDLL(daqp.__file__)
        quadprog, defaults = lib.daqp_quadprog, lib.daqp_default_settings
    except (OSError, AttributeError):
        return None
    quadprog.argtypes, quadprog.restype = [_c_void_p] * 3, None
    defaults.argtypes, defaults.restype = [_c_void_p], None
    s = DaqpSettingsStruct()
    defaults(ctypes.addressof(s))
    documented = (1e-6, 1e-12, 1e-11, 10, 10000, 1e30, -1e-6, 3.7e-11, 0, 0.0)
    got = (s.primal_tol, s.dual_tol, s.zero_tol, s.cycle_tol, s.iter_limit, s.fval_bound,
           s.eps_prox, s.sing_tol, s.eq_reduction, s.time_limit)  # fmt: skip
    if got != documented:
        return None
    # one small QP, through the structs and through daqp.solve
    H = np.array([[2.0, 0.5], [0.5, 1.0]])
    f = np.array([1.0, -1.0])
    A = np.array([[1.0, 1.0], [1.0, -1.0]])
    bu, bl = np.array([0.2, 1.0]), np.array([-kt.DAQP_INF, -0.3])
    sense = np.zeros(2, dtype=np.intc)
    x, lam = np.zeros(2), np.zeros(2)
    prob = DaqpProblemStruct(2, 2, 0, *(a.ctypes.data for a in (H, f, A, bu, bl, sense)),
                             None, 0, 0)  # fmt: skip
    res = DaqpResultStruct(x.ctypes.data, lam.ctypes.data)
    quadprog(ctypes.addressof(res), ctypes.addressof(prob), ctypes.addressof(s))
    ref, _, flag, _ = daqp.solve(H, f, A, bu, bl, sense)
    if res.exitflag != flag or flag != 1 or not np.allclose(x, ref, rtol=0, atol=1e-12):
        return None
    as_int = ctypes.cast(quadprog, _c_void_p).value
    return int(as_int), int(ctypes.cast(defaults, _c_void_p).value)


class DaqpBackend:
    """DAQP on the reduced form (`wbc.kernels.qp`), ProxQP on the full form as fallback.

    Args:
        warm_start: start DAQP from the active set of the previous tick (per level).
        primal_tol: DAQP's primal feasibility tolerance (DAQP's default 1e-6 would let
            a row that the unconstrained optimum violates by less stay inactive; 1e-9
            gives the exact solution to rounding).
        rank_tol: equalities (contacts, locked hqp levels) are independent down to this
            times the largest row norm of their matrix; dependent ones are dropped (they
            must hold at the particular solution to `feasibility_tol`).
        convexity_tol: the reduced Hessian's Cholesky pivots must exceed this times its
            largest diagonal entry; else the problem counts as not strictly convex on
            its feasible set (it has no unique solution) and goes to the fallback.
        feasibility_tol: tolerance of the rows that the equalities fix (relative to
            1 + |row| |y0|) and of DAQP's inexact optima.
        **options: DAQP settings (`DAQP_SETTINGS`: dual_tol, iter_limit, ...) and the
            fallback's `ProxqpBackend` options (eps_abs, default_rho, ...).
    """

    name = "daqp"
    reduced = True

    def __init__(
        self,
        warm_start: bool = True,
        primal_tol: float = 1e-9,
        rank_tol: float = 1e-10,
        convexity_tol: float = 1e-14,
        feasibility_tol: float = 1e-8,
        **options: Any,
    ) -> None:
        self.warm_start = checks.flag("warm_start", warm_start)
        daqp_names = {n for n, _ in DAQP_SETTINGS}
        daqp_options = {k: v for k, v in options.items() if k in daqp_names}
        daqp_options["primal_tol"] = checks.positive("primal_tol", primal_tol)
        rest = {k: v for k, v in options.items() if k not in daqp_names}
        try:
            self.fallback = ProxqpBackend(warm_start=False, **rest)
        except UnknownNameError as exc:
            mine = ["warm_start", "rank_tol", "convexity_tol", "feasibility_tol"]
            valid = sorted({*daqp_names, *mine, *exc.available, "eps_abs", "eps_rel",
                            "max_iter", "max_iter_in", "default_rho", "eps_infeasible"})
            raise UnknownNameError("daqp backend option", exc.name, valid) from None
        self.params = {
            "rank_tol": checks.positive("rank_tol", rank_tol),
            "convexity_tol": checks.nonnegative("convexity_tol", convexity_tol),
            "feasibility_tol": checks.positive("feasibility_tol", feasibility_tol),
            "primal_tol": daqp_options["primal_tol"],
        }
        self.daqp_options = daqp_options
        entry = daqp_c_entry()
        self.settings = DaqpSettingsStruct()
        if entry is not None:
            fn, defaults = entry
            ctypes.CFUNCTYPE(None, _c_void_p)(defaults)(ctypes.addressof(self.settings))
            self.function = fn
        else:
            self.function = 0
        types = dict(DAQP_SETTINGS)
        for key, value in daqp_options.items():
            integer = types[key] is _c_int
            ok = isinstance(value, int | float | np.number) and not isinstance(value, bool)
            if ok and integer:
                ok = float(value).is_integer() and abs(value) < 2**31
            if not ok:
                kind = "an int" if integer else "a number"
                raise InvalidParameterError(f"daqp setting {key} must be {kind}, got {value!r}")
            setattr(self.settings, key, int(value) if integer else float(value))

    @property
    def settings_address(self) -> int:
        return ctypes.addressof(self.settings)

    def solve(self, key: Any, p: Any) -> tuple[np.ndarray, int]:
        """Solve a prepared `Workspace` level (or a full-form `QpProblem`); returns (x,
        iterations)."""
        if type(p) is QpProblem:
            return self._solve_full(key, p)
        flag, iterations = p.solve(self.warm_start, self.daqp_options)
        if flag == 1:
            return p.solution(), iterations
        reason = p.failure or f"{DAQP_EXIT.get(flag, 'exit flag')} ({flag})"
        full = p.full()
        x, it = self._fallback(key, full, reason)
        p.adopt(x)
        return x, iterations + it

    def _fallback(self, key: Any, full: QpProblem, reason: str) -> tuple[np.ndarray, int]:
        try:
            return self.fallback.solve(("fallback", key), full)
        except NoSolutionFound as exc:
            raise NoSolutionFound(
                f"daqp: {reason}; {exc}", problem=full.copy(), status=exc.status, x=exc.x
            ) from None

    def _solve_full(self, key: Any, p: QpProblem) -> tuple[np.ndarray, int]:
        """A full-form problem through DAQP's Python API (equalities as sense 5)."""
        import daqp

        fin = np.isfinite(p.l) | np.isfinite(p.u)
        A = np.vstack((p.A, p.C[fin]))
        bu = np.concatenate((p.b, np.minimum(p.u[fin], 1e30)))
        bl = np.concatenate((p.b, np.maximum(p.l[fin], -1e30)))
        sense = np.zeros(A.shape[0], dtype=np.intc)
        sense[: p.A.shape[0]] = 5
        H = np.ascontiguousarray(p.H, dtype=float)
        x, _, flag, info = daqp.solve(H, np.asarray(p.g, float), A, bu, bl, sense,
                                      **self.daqp_options)  # fmt: skip
        if flag == 1:
            return np.array(x), int(info["iterations"])
        return self._fallback(key, p, f"{DAQP_EXIT.get(flag, 'exit flag')} ({flag})")

    def __repr__(self) -> str:
        route = "C" if self.function else "Python API"
        return f"DaqpBackend(warm_start={self.warm_start}, route={route!r})"


def available_backends() -> list[str]:
    """Backend names: "daqp" (the reduced form, default), "proxqp" (persistent
    proxsuite), every installed qpsolvers backend, and "qpsolvers:NAME" for each (forces
    the qpsolvers route on the full form, also for proxqp and daqp)."""
    names = list(qpsolvers.available_solvers)
    return sorted({"daqp", "proxqp", *names, *(f"qpsolvers:{n}" for n in names)})


#: the QP backend of `wqp` and `hqp` (and of `make_backend`) unless one is named
DEFAULT_BACKEND = "daqp"


def make_backend(
    name: str = DEFAULT_BACKEND, **options: Any
) -> DaqpBackend | ProxqpBackend | QpsolversBackend:
    """The backend `name` with its options; UnknownNameError lists the available ones."""
    if not isinstance(name, str):
        raise UnknownNameError("QP backend", repr(name), available_backends())
    if name == "daqp":
        return DaqpBackend(**options)
    if name == "proxqp":
        return ProxqpBackend(**options)
    solver = name.removeprefix("qpsolvers:")
    if solver not in qpsolvers.available_solvers:
        raise UnknownNameError("QP backend", name, available_backends())
    return QpsolversBackend(solver, **options)
