"""VLO Poincare map of the bipedal SLIP: fixed points, Floquet analysis, gait map.

The paper's Sec. II-A: at fixed energy E the section "vertical leg orientation" (VLO,
CoM vertically above the stance foot in single support) is two-dimensional, with
coordinates u = (z, theta): the CoM height [m] and the angle of the CoM velocity from
+x, theta = atan2(zd, xd) [rad]; the speed follows from E (`wbc.sim.slip.vlo_state`).
P maps u at one VLO to u' at the next, one step later.

Period-1 gaits are solutions of P(u) = u in *both* coordinates: theta' = 0 alone does
not make a fixed point (from (z, 0) it may reach (z', 0) with z' != z, a period-2
orbit), so `find_fixed_points` solves the full 2-D equation, symmetric (theta = 0) or
not. Stability is read from the eigenvalues of the monodromy matrix dP/du.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import root

from wbc import checks
from wbc.exceptions import InvalidParameterError, SimulationError
from wbc.sim.slip import Outcome, SlipResult, simulate
from wbc.sim.slip_model import (
    SlipParams,
    vlo_potential,
    vlo_state,
    vlo_violation,
)

__all__ = [
    "FD_STEP",
    "FixedPoint",
    "GaitMap",
    "GaitMetrics",
    "MapResult",
    "find_fixed_points",
    "gait_map",
    "gait_metrics",
    "monodromy",
    "poincare_iterates",
    "vlo_map",
]

#: Central finite-difference step of `monodromy` (in z [m] and theta [rad]). The map is
#: integrated with rtol 1e-10 and its error is smooth in u; only its non-smooth part
#: (adaptive step-size changes, ~1e-12) is amplified, to ~1e-12 / h = 1e-6 at h = 1e-6,
#: while the truncation error is ~h^2 |P'''| ~ 1e-11. Measured for Table I: the entries
#: change by 7e-7 from h = 1e-5 to 1e-6 and by 4e-8 from 1e-6 to 1e-7.
FD_STEP = 1e-6

#: Largest |theta| searched for fixed points by default [rad].
THETA_MAX = math.pi / 3


@dataclass(frozen=True)
class MapResult:
    """One evaluation of the VLO Poincare map.

    Attributes:
        outcome: `Outcome.COMPLETED` if the next VLO was reached; otherwise the failure
            (`Outcome.INADMISSIBLE` for a start off the VLO domain, no simulation run).
        u: (z', theta') at the next VLO, or None on failure.
        run: the simulation (None for an inadmissible start).
        message: the reason of a failure.
    """

    outcome: Outcome
    u: np.ndarray | None
    run: SlipResult | None = None
    message: str = ""

    @property
    def ok(self) -> bool:
        """True when the next VLO was reached."""
        return self.outcome.ok


def _section(run: SlipResult) -> np.ndarray:
    """VLO coordinates (z, theta) of the last step's end state."""
    vlo = run.steps[-1].vlo
    return np.array([vlo.x[1], math.atan2(vlo.v[1], vlo.v[0])])


def vlo_map(
    params: SlipParams,
    z: float,
    theta: float,
    *,
    sample_dt: float | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> MapResult:
    """The VLO Poincare map P(z, theta) -> (z', theta') at energy params.E.

    Args:
        params: SLIP parameters.
        z: VLO height [m].
        theta: VLO velocity angle [rad].
        sample_dt: sampling of the returned run (None: integrator steps only).
        rtol, atol: integration tolerances (see `wbc.sim.slip.simulate`).

    Returns:
        The image, or a typed failure (never raises for a state off the domain).
    """
    problem = vlo_violation(params, float(z), float(theta))
    if problem is not None:
        return MapResult(Outcome.INADMISSIBLE, None, None, problem)
    run = simulate(
        params, vlo_state(params, z, theta), steps=1, sample_dt=sample_dt, rtol=rtol, atol=atol
    )
    if not run.outcome.ok:
        return MapResult(run.outcome, None, run, run.message)
    return MapResult(Outcome.COMPLETED, _section(run), run)


def poincare_iterates(
    params: SlipParams, u0: Sequence[float], n: int, *, rtol: float = 1e-10, atol: float = 1e-12
) -> tuple[np.ndarray, Outcome]:
    """Iterate the VLO map n times from u0 in one continuous run.

    Returns:
        The iterates (m + 1, 2) including u0, m <= n (fewer if the gait fails), and the
        run's outcome.
    """
    u0 = checks.array("u0", u0, (2,))
    problem = vlo_violation(params, float(u0[0]), float(u0[1]))
    if problem is not None:
        return u0[None, :], Outcome.INADMISSIBLE
    run = simulate(params, vlo_state(params, *u0), steps=n, sample_dt=None, rtol=rtol, atol=atol)
    pts = [u0] + [np.array([s.vlo.x[1], math.atan2(s.vlo.v[1], s.vlo.v[0])]) for s in run.steps]
    return np.array(pts), run.outcome


def monodromy(
    params: SlipParams,
    u: Sequence[float],
    *,
    h: float = FD_STEP,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> np.ndarray:
    """Monodromy matrix dP/du (2, 2) at u by central finite differences of step h.

    Raises:
        SimulationError: the map fails at one of the perturbed points.
    """
    u = checks.array("u", u, (2,))
    h = checks.positive("h", h)
    cols = []
    for e in np.eye(2) * h:
        plus, minus = (vlo_map(params, *(u + s * e), rtol=rtol, atol=atol) for s in (1, -1))
        if not (plus.ok and minus.ok):
            bad = plus if not plus.ok else minus
            raise SimulationError(f"VLO map fails {h:g} away from u = {u}: {bad.message}")
        cols.append((plus.u - minus.u) / (2.0 * h))
    return np.column_stack(cols)


@dataclass(frozen=True)
class GaitMetrics:
    """Gait of one step of a period-1 orbit, VLO to VLO (SI units).

    Attributes:
        step_length: distance between consecutive feet [m].
        step_time: VLO-to-VLO time [s].
        double_support_time: touchdown to take-off [s].
        speed_vlo: CoM speed at VLO [m/s].
        mean_speed: step_length / step_time, the mean forward speed [m/s].
        z_min, z_max: CoM height extrema over the step [m].
        peak_grf_leg: largest vertical ground reaction force of one leg [N].
        peak_grf_total: largest summed vertical ground reaction force [N].
    """

    step_length: float
    step_time: float
    double_support_time: float
    speed_vlo: float
    mean_speed: float
    z_min: float
    z_max: float
    peak_grf_leg: float
    peak_grf_total: float


def gait_metrics(
    params: SlipParams,
    u: Sequence[float],
    *,
    sample_dt: float = 1e-4,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> GaitMetrics:
    """Metrics of the step that starts at the VLO u = (z, theta).

    Extrema are taken over samples every `sample_dt` [s] (plus the events); at 1e-4 s
    their error is far below 1e-3 N and 1e-6 m.

    Raises:
        SimulationError: the step from u fails.
    """
    res = vlo_map(params, *u, sample_dt=sample_dt, rtol=rtol, atol=atol)
    if not res.ok:
        raise SimulationError(f"no step from u = {tuple(u)}: {res.outcome.value}: {res.message}")
    run, step = res.run, res.run.steps[-1]
    return GaitMetrics(
        step_length=step.step_length,
        step_time=step.duration,
        double_support_time=step.double_support_time,
        speed_vlo=math.sqrt(2.0 * (params.E - vlo_potential(params, u[0])) / params.m),
        mean_speed=step.step_length / step.duration,
        z_min=float(run.x[:, 1].min()),
        z_max=float(run.x[:, 1].max()),
        peak_grf_leg=float(run.grf_z.max()),
        peak_grf_total=float(run.grf_total.max()),
    )


@dataclass(frozen=True)
class FixedPoint:
    """A period-1 fixed point of the VLO map and its Floquet analysis.

    Attributes:
        z, theta: the fixed point [m], [rad].
        residual: max(|z' - z|, |theta' - theta|) at the fixed point.
        monodromy: dP/du (2, 2).
        eigenvalues: of the monodromy (2,), complex.
        stable: all |eigenvalue| < 1.
        metrics: the gait (None if not computed).
    """

    z: float
    theta: float
    residual: float
    monodromy: np.ndarray
    eigenvalues: np.ndarray
    stable: bool
    metrics: GaitMetrics | None

    @property
    def u(self) -> np.ndarray:
        """(z, theta)."""
        return np.array([self.z, self.theta])


def _start_grid(
    params: SlipParams, z_points: int, theta_points: int, theta_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """Cell-centred heights in (l0 sin(alpha), l0) and angles in [-theta_max, theta_max]."""
    z_td = params.z_touchdown
    zs = z_td + (params.l0 - z_td) * (np.arange(z_points) + 0.5) / z_points
    thetas = np.linspace(-theta_max, theta_max, theta_points)
    thetas[np.abs(thetas) < 1e-12 * theta_max] = 0.0  # exactly on the symmetric line
    return zs, thetas


def find_fixed_points(
    params: SlipParams,
    *,
    z_points: int = 15,
    theta_points: int = 21,
    theta_max: float = THETA_MAX,
    starts: Sequence[Sequence[float]] = (),
    tol: float = 1e-9,
    h: float = FD_STEP,
    metrics: bool = True,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> list[FixedPoint]:
    """All period-1 fixed points of the VLO map found over the admissible domain.

    The map's residual r(u) = |P(u) - u| is evaluated on a grid of z_points heights
    across (l0 sin(alpha), l0) and theta_points angles across [-theta_max, theta_max].
    A root solve (`scipy.optimize.root`, hybr) of P(u) - u = 0 starts from every grid
    point where r is a local minimum of its 3x3 neighbourhood (failed points count as
    infinite), best first. Before those it tries any given `starts`, then the heights on
    theta = 0 (odd theta_points) where theta' changes sign, interpolated (seeds for
    symmetric gaits). Solutions are kept when both coordinates satisfy
    |P(u) - u| < tol, and deduplicated (1e-6 apart).

    Args:
        params: SLIP parameters (the energy is params.E).
        z_points, theta_points: grid size of the starts.
        theta_max: half-width of the angle range [rad], < pi/2.
        starts: extra initial guesses (z, theta), tried first (e.g. the fixed points of
            nearby parameters, for continuation).
        tol: residual accepted in each coordinate.
        h: finite-difference step of the monodromy matrix.
        metrics: compute `GaitMetrics` for each fixed point.
        rtol, atol: integration tolerances.

    Returns:
        The fixed points sorted by z.
    """
    z_points = int(checks.positive("z_points", z_points))
    theta_points = int(checks.positive("theta_points", theta_points))
    theta_max = checks.in_range("theta_max", theta_max, 0.0, math.pi / 2, unit="rad")
    tol = checks.positive("tol", tol)
    zs, thetas = _start_grid(params, z_points, theta_points, theta_max)

    def step(u: np.ndarray) -> MapResult:
        return vlo_map(params, u[0], u[1], rtol=rtol, atol=atol)

    image = np.full((z_points, theta_points, 2), np.nan)
    for i, z in enumerate(zs):
        for j, th in enumerate(thetas):
            res = step(np.array([z, th]))
            if res.ok:
                image[i, j] = res.u
    r = np.linalg.norm(image - np.stack(np.meshgrid(zs, thetas, indexing="ij"), -1), axis=-1)
    r[np.isnan(r)] = np.inf
    padded = np.pad(r, 1, constant_values=np.inf)
    window = np.lib.stride_tricks.sliding_window_view(padded, (3, 3)).min(axis=(2, 3))
    minima = sorted((r[i, j], i, j) for i, j in np.argwhere(np.isfinite(r) & (r <= window)))
    guesses = [checks.array("starts[]", u, (2,)) for u in starts]
    # symmetric gaits: where theta' changes sign along theta = 0, interpolated in z
    for j in np.flatnonzero(thetas == 0.0):
        th1 = image[:, j, 1]
        for i in np.flatnonzero(th1[:-1] * th1[1:] < 0.0):
            z_sym = zs[i] - th1[i] * (zs[i + 1] - zs[i]) / (th1[i + 1] - th1[i])
            guesses.append(np.array([z_sym, 0.0]))
    guesses += [np.array([zs[i], thetas[j]]) for _, i, j in minima]

    def residual(u: np.ndarray) -> np.ndarray:
        res = step(u)
        # a failed map must push the solver back: a large constant rejects the step
        return res.u - u if res.ok else np.full(2, 10.0)

    found: list[FixedPoint] = []
    for guess in guesses:
        sol = root(residual, guess, method="hybr", options={"xtol": 1e-13, "maxfev": 60})
        u = sol.x
        if any(np.max(np.abs(u - fp.u)) < 1e-6 for fp in found):
            continue
        res = step(u)
        if not res.ok or np.max(np.abs(res.u - u)) >= tol:
            continue
        try:
            jac = monodromy(params, u, h=h, rtol=rtol, atol=atol)
        except SimulationError:
            continue  # on the edge of the domain: not a usable gait
        eig = np.linalg.eigvals(jac)
        found.append(
            FixedPoint(
                z=float(u[0]),
                theta=float(u[1]),
                residual=float(np.max(np.abs(res.u - u))),
                monodromy=jac,
                eigenvalues=eig,
                stable=bool(np.all(np.abs(eig) < 1.0)),
                metrics=gait_metrics(params, u, rtol=rtol, atol=atol) if metrics else None,
            )
        )
    return sorted(found, key=lambda fp: fp.z)


@dataclass(frozen=True)
class GaitMap:
    """Period-1 walking over a grid of (k, alpha, E); arrays have shape (n_k, n_alpha, n_E).

    Attributes:
        alphas: angles of attack [rad].
        energies: energies [J].
        ks: stiffnesses [N/m].
        n_fixed: number of period-1 fixed points found (0: no walking, or E too low).
        stable: at least one of them is stable.
        speed: mean speed [m/s] of a stable fixed point if any, else of the first one;
            NaN where there is none.
    """

    alphas: np.ndarray
    energies: np.ndarray
    ks: np.ndarray
    n_fixed: np.ndarray
    stable: np.ndarray
    speed: np.ndarray


def gait_map(
    params: SlipParams,
    alphas: Sequence[float],
    energies: Sequence[float],
    ks: Sequence[float] | None = None,
    *,
    z_points: int = 8,
    theta_points: int = 11,
    progress: Callable[[int, int, str], None] | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> GaitMap:
    """Where period-1 walking exists, where it is stable and how fast, over a grid.

    Each cell replaces alpha, E (and k) in `params` and runs `find_fixed_points` with a
    coarser start grid (z_points x theta_points), seeded with the fixed points of the
    previous cells in E and in alpha (continuation). Cells whose energy is below
    `wbc.sim.slip.min_vlo_energy` have no VLO state and count as no walking.

    Args:
        params: base parameters (m, l0, g, and k when `ks` is None).
        alphas: angles of attack [rad].
        energies: energies [J].
        ks: stiffnesses [N/m]; default (params.k,).
        z_points, theta_points: start grid of each cell's fixed-point search.
        progress: called after each (k, alpha) row as progress(row, n_rows, text).
        rtol, atol: integration tolerances.
    """
    alphas = checks.array("alphas", alphas, (None,))
    energies = checks.array("energies", energies, (None,))
    ks = checks.array("ks", [params.k] if ks is None else ks, (None,))
    for name, values, lo, hi in (("alphas", alphas, 0.0, math.pi / 2), ("ks", ks, 0.0, math.inf)):
        for value in values:
            checks.in_range(name, value, lo, hi)
    shape = (len(ks), len(alphas), len(energies))
    n_fixed = np.zeros(shape, dtype=int)
    stable = np.zeros(shape, dtype=bool)
    speed = np.full(shape, np.nan)
    n_rows = len(ks) * len(alphas)
    found: dict[tuple[int, int, int], list[FixedPoint]] = {}
    for row, (a, b) in enumerate(np.ndindex(len(ks), len(alphas))):
        for c, energy in enumerate(energies):
            try:
                p = replace(params, k=ks[a], alpha=alphas[b], E=energy)
            except InvalidParameterError:
                continue  # energy too low for any VLO state
            # continuation: the neighbours' fixed points are the first guesses
            near = found.get((a, b, c - 1), []) + found.get((a, b - 1, c), [])
            fps = found[a, b, c] = find_fixed_points(
                p,
                z_points=z_points,
                theta_points=theta_points,
                starts=[fp.u for fp in near],
                rtol=rtol,
                atol=atol,
            )
            if fps:
                best = next((fp for fp in fps if fp.stable), fps[0])
                n_fixed[a, b, c], stable[a, b, c] = len(fps), best.stable
                speed[a, b, c] = best.metrics.mean_speed
        if progress is not None:
            cells = " ".join(
                "S" if stable[a, b, c] else ("U" if n_fixed[a, b, c] else ".")
                for c in range(len(energies))
            )
            progress(row + 1, n_rows, f"k={ks[a]:g} alpha={alphas[b]:.4f}: {cells}")
    return GaitMap(alphas, energies, ks, n_fixed, stable, speed)
