"""The pre-rewrite QP builder of `wqp` / `hqp`, kept as an oracle, and two exact solves.

`OracleFormulation` is the Python `QpFormulation` of wbc/solvers/wqp.py as it was before
the QP kernels (`wbc.kernels.qp`), verbatim but for its name; `wqp_problem` and
`hqp_cascade` build the problems the old `WeightedQP._solve` and
`HierarchicalQP._solve` built (the full form over x = [qdd; tau; lambda], the locks of
hqp as equality rows). The tests compare the kernels' arrays with these, and the
solutions of the new solvers with exact solutions of these problems.

Exact solutions, by two independent routes:

* `solve_daqp`: DAQP (dual active set) on the full form through its Python API, the
  equalities as DAQP equality rows;
* `solve_kkt`: given an active set, the KKT system of the equality-constrained QP
  (dynamics, locks and the active rows held at their bounds) by least squares
  (dependent rows, as a locked hqp level with active inequalities has, get the
  minimum-norm multipliers; the primal solution is unique when the problem is
  strictly convex on its feasible set).

`exact` solves by DAQP, then again by KKT on the active set DAQP found, and returns
the KKT solution with the two routes' difference.
"""

from __future__ import annotations

import decimal
from collections.abc import Callable, Sequence

import daqp
import numpy as np

from wbc import checks
from wbc.constraints import ConstraintRows, Rows
from wbc.exceptions import InvalidParameterError, SingularStackError
from wbc.model import State
from wbc.reduced import spd_solve
from wbc.solvers.base import Weighted, torque_quadratic
from wbc.solvers.qp_backends import QpProblem
from wbc.stack import LevelEquations, Stack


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


class OracleFormulation:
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
        """H, g of the tasks plus the regularization and the distribution term."""
        nv, na = state.nv, state.na
        _, H, Hq, Ht = self._template(state)
        H = H.copy()
        g = np.zeros(H.shape[0])
        if J.shape[0]:
            JT = J.T if type(w) is float and w == 1.0 else J.T * w  # no product for 1.0
            H[:nv, :nv] = JT.dot(J) + Hq
            g[:nv] = JT.dot(r)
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
        """Hessian and gradient (at tau = 0) of rho ||Pi_W (tau - tau_d)||_W^2."""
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


def wqp_problem(stack: Stack, state: State, f: OracleFormulation | None = None) -> QpProblem:
    """The problem the pre-rewrite `WeightedQP._solve` built."""
    f = OracleFormulation() if f is None else f
    eqs = stack.compute(state)
    H, g = f.cost(state, eqs.J, eqs.bias - eqs.acc_ref, eqs.row_weights, eqs.torque)
    A, b = f.dynamics(state)
    return QpProblem(H, g, A, b, *f.constraints(stack, state))


def _lock_rows(state: State, lev: LevelEquations) -> np.ndarray:
    """A level's task Jacobians as rows over x = [qdd; tau; lambda]."""
    nv, na = state.nv, state.na
    m = lev.dim
    L = np.zeros((m + sum(eq.dim for eq, _, _ in lev.torque), state.nx))
    L[:m, :nv] = lev.J
    for eq, _, _ in lev.torque:
        L[m : m + eq.dim, nv : nv + na] = eq.J
        m += eq.dim
    return L


def hqp_cascade(
    stack: Stack,
    state: State,
    solve: Callable[[QpProblem], np.ndarray],
    f: OracleFormulation | None = None,
) -> list[tuple[QpProblem, np.ndarray]]:
    """The levels of the pre-rewrite `HierarchicalQP._solve`, each solved by `solve`:
    [(problem, x)] per level (the last x is the solution)."""
    f = OracleFormulation() if f is None else f
    eqs = stack.compute(state)
    levels = eqs.levels
    A_dyn, b_dyn = f.dynamics(state)
    rows = f.constraints(stack, state)
    A_parts, b_parts = [A_dyn], [b_dyn]
    dist = f.distribution_cost(state, *torque_quadratic(eqs.torque, state.na))
    out = []
    for i, lev in enumerate(levels or [None]):
        if lev is None:
            H, g = f.cost(state, eqs.J, eqs.bias, 1.0, [], dist)
        else:
            r = lev.bias - lev.acc_ref
            H, g = f.cost(state, lev.J, r, lev.row_weights, lev.torque, dist)
        p = QpProblem(H, g, np.concatenate(A_parts), np.concatenate(b_parts), *rows)
        x = solve(p)
        out.append((p, x))
        if i + 1 < len(levels):
            L = _lock_rows(state, lev)
            A_parts.append(L)
            b_parts.append(L.dot(x))
    return out


# ---------------------------------------------------------------- exact solves


def solve_daqp(p: QpProblem, primal_tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """DAQP on the full form (equalities as its equality rows): (x, multipliers of the
    rows C); raises AssertionError unless DAQP reports optimal."""
    fin = np.isfinite(p.l) | np.isfinite(p.u)
    A = np.vstack((p.A, p.C[fin]))
    bu = np.concatenate((p.b, np.minimum(p.u[fin], 1e30)))
    bl = np.concatenate((p.b, np.maximum(p.l[fin], -1e30)))
    sense = np.zeros(A.shape[0], dtype=np.intc)
    sense[: p.A.shape[0]] = 5
    x, _, flag, info = daqp.solve(np.array(p.H), np.array(p.g), A, bu, bl, sense,
                                  primal_tol=primal_tol)  # fmt: skip
    assert flag == 1, f"DAQP exit flag {flag}"
    lam = np.zeros(p.C.shape[0])
    lam[fin] = info["lam"][p.A.shape[0] :]
    return np.array(x), lam


def solve_kkt(p: QpProblem, upper: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """The QP's solution with the rows `upper` at u and `lower` at l (boolean masks), the
    other rows dropped: the KKT system of the equality-constrained QP by least squares."""
    Ce = np.vstack((p.A, p.C[upper], p.C[lower]))
    be = np.concatenate((p.b, p.u[upper], p.l[lower]))
    n, m = p.H.shape[0], Ce.shape[0]
    K = np.zeros((n + m, n + m))
    K[:n, :n], K[:n, n:], K[n:, :n] = p.H, Ce.T, Ce
    rhs = np.concatenate((-p.g, be))
    # scale the columns (qdd, tau, lambda and the multipliers differ by orders)
    s = 1.0 / np.maximum(np.abs(K).max(axis=0), 1e-300)
    sol = np.linalg.lstsq(K * s, rhs, rcond=1e-15)[0] * s
    return sol[:n]


def exact(p: QpProblem, tol: float = 1e-9) -> tuple[np.ndarray, float]:
    """The exact solution of `p`: DAQP, then KKT on DAQP's active set (rows with a
    nonzero multiplier); returns (KKT x, max |x_daqp - x_kkt| / max(1, |x|))."""
    x, lam = solve_daqp(p)
    x_kkt = solve_kkt(p, lam > 0, lam < 0)
    scale = max(1.0, float(np.abs(x_kkt).max()))
    return x_kkt, float(np.abs(x - x_kkt).max()) / scale


def exact_wqp(stack: Stack, state: State, f: OracleFormulation | None = None) -> np.ndarray:
    """The exact solution of the pre-rewrite wqp problem."""
    return exact(wqp_problem(stack, state, f))[0]


def exact_hqp(stack: Stack, state: State, f: OracleFormulation | None = None) -> np.ndarray:
    """The exact solution of the pre-rewrite hqp cascade (every level solved exactly)."""
    return hqp_cascade(stack, state, lambda p: exact(p)[0], f)[-1][1]


# ---------------------------------------------------------------- high precision
# The levels of hqp are ill-conditioned (level 0 of the bench's single support leaves
# three accelerations to the 1e-10 regularization: condition ~1e12), so float64 routes
# agree only to ~1e-7 there. `exact_hp` solves the same float64 data in decimal
# arithmetic (60 digits) by two independent routes on one active set.

_PREC = 60


def _dec(a: np.ndarray) -> list:
    """A float64 array as nested lists of exact Decimals."""
    if a.ndim == 1:
        return [decimal.Decimal(float(v)) for v in a]
    return [[decimal.Decimal(float(v)) for v in row] for row in a]


class _Inconsistent(ArithmeticError):
    """An equality-constrained QP whose equalities contradict each other."""


def _gauss(K: list, rhs: list, tiny: decimal.Decimal) -> list:
    """Solve K z = rhs (square, Decimal) by Gaussian elimination with full pivoting;
    pivots below `tiny` end the elimination (dependent equations): their unknowns are
    0 and their residuals must vanish (_Inconsistent otherwise)."""
    n = len(K)
    A = [[*row, r] for row, r in zip(K, rhs, strict=True)]
    cols = list(range(n))
    rank = n
    for k in range(n):
        best, bi, bj = decimal.Decimal(0), k, k
        for i in range(k, n):
            row = A[i]
            for j in range(k, n):
                v = abs(row[cols[j]])
                if v > best:
                    best, bi, bj = v, i, j
        if best <= tiny:
            rank = k
            break
        A[k], A[bi] = A[bi], A[k]
        cols[k], cols[bj] = cols[bj], cols[k]
        pk = A[k][cols[k]]
        for i in range(k + 1, n):
            f = A[i][cols[k]] / pk
            if f:
                Ai, Ak = A[i], A[k]
                for j in range(k, n):
                    Ai[cols[j]] -= f * Ak[cols[j]]
                Ai[n] -= f * Ak[n]
    for i in range(rank, n):
        if abs(A[i][n]) > tiny * 10**6:
            raise _Inconsistent(f"inconsistent equations (residual {A[i][n]:.3e})")
    z = [decimal.Decimal(0)] * n
    for k in range(rank - 1, -1, -1):
        s = A[k][n]
        for j in range(k + 1, rank):
            s -= A[k][cols[j]] * z[cols[j]]
        z[cols[k]] = s / A[k][cols[k]]
    return z


def _matvec(M: list, x: list) -> list:
    return [sum((a * b for a, b in zip(row, x, strict=True)), decimal.Decimal(0)) for row in M]


def _eqp_kkt(H, g, Ce, be):
    """min 1/2 x^T H x + g^T x s.t. Ce x = be by its KKT system: (x, multipliers)."""
    n, m = len(H), len(Ce)
    zero = decimal.Decimal(0)
    K = [H[i][:] + [Ce[r][i] for r in range(m)] for i in range(n)]
    K += [Ce[r][:] + [zero] * m for r in range(m)]
    z = _gauss(K, [-v for v in g] + be, decimal.Decimal(10) ** (-_PREC + 15))
    return z[:n], z[n:]


def _eqp_nullspace(H, g, Ce, be):
    """The same problem by a null-space method: Ce reduced to row echelon form (a
    particular solution, a basis N of its null space), then N^T H N z = -N^T (H xp + g)."""
    n, m = len(H), len(Ce)
    zero, one = decimal.Decimal(0), decimal.Decimal(1)
    tiny = decimal.Decimal(10) ** (-_PREC + 15)
    R = [[*row, b] for row, b in zip(Ce, be, strict=True)]
    pivots, r = [], 0
    for c in range(n):
        best, bi = zero, -1
        for i in range(r, m):
            if abs(R[i][c]) > best:
                best, bi = abs(R[i][c]), i
        if best <= tiny:
            continue
        R[r], R[bi] = R[bi], R[r]
        p = R[r][c]
        R[r] = [v / p for v in R[r]]
        for i in range(m):
            if i != r and R[i][c]:
                f = R[i][c]
                R[i] = [a - f * b for a, b in zip(R[i], R[r], strict=True)]
        pivots.append(c)
        r += 1
        if r == m:
            break
    for i in range(r, m):
        if abs(R[i][n]) > tiny * 10**6:
            raise _Inconsistent("inconsistent equalities")
    free = [c for c in range(n) if c not in pivots]
    xp = [zero] * n
    for i, c in enumerate(pivots):
        xp[c] = R[i][n]
    N = []  # columns: one per free variable
    for f in free:
        col = [zero] * n
        col[f] = one
        for i, c in enumerate(pivots):
            col[c] = -R[i][f]
        N.append(col)
    if not N:
        return xp
    HN = [_matvec(H, col) for col in N]  # H N as columns
    Hr = [[sum((a * b for a, b in zip(N[i], HN[j], strict=True)), zero) for j in range(len(N))]
          for i in range(len(N))]  # fmt: skip
    q = [a + b for a, b in zip(_matvec(H, xp), g, strict=True)]
    rhs = [-sum((a * b for a, b in zip(col, q, strict=True)), zero) for col in N]
    z = _gauss(Hr, rhs, tiny)
    return [xp[i] + sum((N[j][i] * z[j] for j in range(len(N))), zero) for i in range(n)]


def exact_hp(p: QpProblem, x_guess: np.ndarray, locks: list | None = None) -> tuple:
    """The exact solution of `p` in 60-digit arithmetic: a primal active-set iteration
    from the rows active at `x_guess`, each equality-constrained QP solved by its KKT
    system; at the final active set the null-space method solves it again.

    `locks`: optional extra equalities as (rows (m, nx) float64, values as Decimals),
    appended to A x = b with exact right-hand sides (the hqp locks of an exact cascade:
    their values are those of the previous levels' exact solutions). Returns (x as
    Decimals, x as float64, max |KKT x - null-space x| / max(1, |x|), the active set
    as (upper, lower) masks, smallest multiplier margin)."""
    with decimal.localcontext() as ctx:
        ctx.prec = _PREC
        H, g = _dec(p.H), _dec(p.g)
        A, b = _dec(p.A), _dec(p.b)
        if locks:
            for L, vals in locks:
                A += _dec(L)
                b += list(vals)
        C, lo, hi = p.C, p.l, p.u
        Cd = _dec(C) if C.shape[0] else []
        scale = 1.0 + np.abs(np.concatenate((lo[np.isfinite(lo)], hi[np.isfinite(hi)],
                                             [0.0]))).max()  # fmt: skip
        tol = 1e-7 * scale
        cx = C @ x_guess
        upper = np.isfinite(hi) & (np.abs(cx - hi) <= tol)
        lower = np.isfinite(lo) & (np.abs(cx - lo) <= tol) & ~upper
        zero = decimal.Decimal(0)
        skipped: set = set()  # rows whose activation contradicted the active ones
        last_added = None

        def system():
            iu, il = np.flatnonzero(upper), np.flatnonzero(lower)
            Ce = A + [Cd[i] for i in iu] + [Cd[i] for i in il]
            be = b + [decimal.Decimal(float(hi[i])) for i in iu] + [
                decimal.Decimal(float(lo[i])) for i in il]  # fmt: skip
            return iu, il, Ce, be

        for _ in range(60):
            iu, il, Ce, be = system()
            try:
                x, mult = _eqp_kkt(H, g, Ce, be)
            except _Inconsistent:
                if last_added is None:
                    raise
                (upper if last_added[0] == "u" else lower)[last_added[1]] = False
                skipped.add(last_added[1])
                last_added = None
                continue
            last_added = None
            mu = mult[len(A):]
            # multipliers: H x + g + Ce^T nu = 0, so an active upper row (c x <= u) has
            # nu >= 0 and an active lower row nu <= 0; a wrong sign leaves the set
            worst, drop = zero, None
            for j, i in enumerate(iu):
                if -mu[j] > worst:
                    worst, drop = -mu[j], ("u", i)
            for j, i in enumerate(il):
                if mu[len(iu) + j] > worst:
                    worst, drop = mu[len(iu) + j], ("l", i)
            if drop is not None and worst > decimal.Decimal(10) ** -30:
                (upper if drop[0] == "u" else lower)[drop[1]] = False
                continue
            cxd = _matvec(Cd, x) if Cd else []
            worst, add = zero, None
            for i, v in enumerate(cxd):
                if upper[i] or lower[i] or i in skipped:
                    continue
                if np.isfinite(hi[i]) and v - decimal.Decimal(float(hi[i])) > worst:
                    worst, add = v - decimal.Decimal(float(hi[i])), ("u", i)
                if np.isfinite(lo[i]) and decimal.Decimal(float(lo[i])) - v > worst:
                    worst, add = decimal.Decimal(float(lo[i])) - v, ("l", i)
            if add is not None and worst > decimal.Decimal(10) ** -30:
                (upper if add[0] == "u" else lower)[add[1]] = True
                last_added = add
                continue
            break
        else:
            raise AssertionError("the active-set iteration did not converge")
        # the optimality conditions, every row included
        cxd = _matvec(Cd, x) if Cd else []
        for i, v in enumerate(cxd):
            bad = (np.isfinite(hi[i]) and v - decimal.Decimal(float(hi[i])) > 10**-30) or (
                np.isfinite(lo[i]) and decimal.Decimal(float(lo[i])) - v > 10**-30)  # fmt: skip
            assert not bad, f"row {i} is violated at the active-set solution"
        x2 = _eqp_nullspace(H, g, Ce, be)
        xf = np.array([float(v) for v in x])
        big = max(1.0, float(np.abs(xf).max()))
        diff = max(float(abs(a - c)) for a, c in zip(x, x2, strict=True)) / big
        margin = min([float(m) for m in mu[: len(iu)]] + [float(-m) for m in mu[len(iu):]]
                     + [np.inf])  # fmt: skip
        return x, xf, diff, (upper, lower), margin


def exact_hp_wqp(stack: Stack, state: State, x_guess: np.ndarray) -> tuple:
    """`exact_hp` of the pre-rewrite wqp problem: (x float64, routes' difference)."""
    _, xf, diff, _, _ = exact_hp(wqp_problem(stack, state), x_guess)
    return xf, diff


def exact_hp_hqp(stack: Stack, state: State, guesses: Sequence[np.ndarray]) -> tuple:
    """The exact cascade of the pre-rewrite hqp problems in 60-digit arithmetic, each
    level's locks at the previous levels' exact values; `guesses`: a float64 solution
    per level (their active sets start the iterations). Returns (x float64 of the last
    level, largest routes' difference over the levels)."""
    f = OracleFormulation()
    eqs = stack.compute(state)
    levels = eqs.levels
    A_dyn, b_dyn = f.dynamics(state)
    rows = f.constraints(stack, state)
    dist = f.distribution_cost(state, *torque_quadratic(eqs.torque, state.na))
    locks: list = []
    worst, xf = 0.0, None
    for i, lev in enumerate(levels or [None]):
        if lev is None:
            H, g = f.cost(state, eqs.J, eqs.bias, 1.0, [], dist)
        else:
            H, g = f.cost(state, lev.J, lev.bias - lev.acc_ref, lev.row_weights, lev.torque,
                          dist)  # fmt: skip
        p = QpProblem(H, g, A_dyn, b_dyn, *rows)
        x, xf, diff, _, _ = exact_hp(p, guesses[min(i, len(guesses) - 1)], locks)
        worst = max(worst, diff)
        if i + 1 < len(levels):
            L = _lock_rows(state, lev)
            with decimal.localcontext() as ctx:
                ctx.prec = _PREC
                locks.append((L, _matvec(_dec(L), x)))
    return xf, worst
