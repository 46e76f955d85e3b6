"""The closed chain's and the impact's algebra of the planar biped, compiled.

* the front leg's closed-form IK (`leg_ik`, `leg_reach`: its knee branch, the law of
  cosines) that closes the chain of double support;
* its rates, eq. (9) (`chain`: J_34 qd_34 = -J_12 qd_12 from the foot's Jacobian);
* the constrained accelerations and the front foot's force, either the KKT system
  [[M, J^T], [J, 0]] [qdd; -lambda] = [tau - h; -Jdot qd] (`kkt_solve`) or the reduced
  eq. (10)-(11) in qa = (q1, q2, q5) (`gamma_solve`);
* the inelastic impact eq. (5)-(6) (`impact`).

The inline helpers (`_ik`, `_chain`, `_kkt`, `_gamma`, ...) are also the plant's
per-period kernels' (`wbc.sim.plant_kernels`, on its workspace); the array kernels serve
`wbc.sim.biped.BipedKernels` and the plant's impact. tests/test_plant_kernels.py checks
each against the numpy/pinocchio computation it replaced.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from wbc.compiled import jit

__all__ = ["N_SCRATCH", "chain", "gamma_solve", "impact", "kkt_solve", "leg_ik", "leg_reach"]

NQ = 5
#: scratch space (float64 entries) of the KKT and eq. (11) solves
N_SCRATCH = 64
_TWO_PI = 2.0 * math.pi
_NAN = math.nan


# ---------------------------------------------------------------- helpers (inlined)
@numba.njit(inline="always")
def _reach(q, fx, fz, ls, lt):  # pragma: no cover - compiled
    """(cos q4 by the law of cosines, hip-to-foot dx, dz, q1 + q2) for the front foot at
    (fx, fz) [m]."""
    q1 = q[0]
    a12 = q1 + q[1]
    dx = fx - ls * math.cos(q1) - lt * math.cos(a12)
    dz = fz - ls * math.sin(q1) - lt * math.sin(a12)
    return (dx * dx + dz * dz - lt * lt - ls * ls) / (2.0 * lt * ls), dx, dz, a12


@numba.njit(inline="always")
def _ik(q, fx, fz, ls, lt):  # pragma: no cover - compiled
    """Set q3, q4 (knee branch q4 < 0, q3 nearest its given value); the unclipped cos q4."""
    c, dx, dz, a12 = _reach(q, fx, fz, ls, lt)
    q3 = q[2]
    cc = c if c > -1.0 else -1.0  # min(1, max(-1, c)) as Python evaluates it (NaN: -1)
    cc = cc if cc < 1.0 else 1.0
    q4 = -math.acos(cc)
    phi3 = math.atan2(dz, dx) - math.atan2(ls * math.sin(q4), lt + ls * cc)
    q[2] = q3 + (phi3 - a12 - q3 + math.pi) % _TWO_PI - math.pi
    q[3] = q4
    return c


@numba.njit(inline="always")
def _chain(J, v, jc, e, write):  # pragma: no cover - compiled
    """Foot Jacobian rows x, z of the frame Jacobian J (6 x 5) into jc (2 x 5 flat), its
    entries (a1, a2, a, b, c1, c2, c, d, det) into e, and, if `write`, v3, v4 by eq. (9):
    J_34 qd_34 = -J_12 qd_12."""
    for c in range(NQ):
        jc[c] = J[0, c]
        jc[NQ + c] = J[2, c]
    a1, a2, a, b = J[0, 0], J[0, 1], J[0, 2], J[0, 3]
    c1, c2, c, d = J[2, 0], J[2, 1], J[2, 2], J[2, 3]
    det = a * d - b * c
    if det == 0.0:  # front knee exactly straight (clipped IK): let NaN flag it
        det = _NAN
    e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8] = a1, a2, a, b, c1, c2, c, d, det
    if write:
        v1, v2 = v[0], v[1]
        w1, w2 = a1 * v1 + a2 * v2, c1 * v1 + c2 * v2  # J_12 qd_12
        v[2] = (b * w2 - d * w1) / det
        v[3] = (c * w1 - a * w2) / det


@numba.njit(inline="always")
def _cholesky5(M, L):  # pragma: no cover - compiled
    """M = L L^T for the symmetric 5 x 5 M (flat, row-major); False if not positive definite."""
    for j in range(NQ):
        s = M[NQ * j + j]
        for k in range(j):
            s -= L[NQ * j + k] * L[NQ * j + k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[NQ * j + j] = d
        for i in range(j + 1, NQ):
            s = M[NQ * i + j]
            for k in range(j):
                s -= L[NQ * i + k] * L[NQ * j + k]
            L[NQ * i + j] = s / d
    return True


@numba.njit(inline="always")
def _kkt(M, r, jc, gam, qdd, lam, s):  # pragma: no cover - compiled
    """M qdd = r + J^T lam with J qdd = -gam (J = jc, 2 x 5 flat): lam = -(J M^-1 J^T)^-1
    (gam + J M^-1 r), qdd = M^-1 (r + J^T lam), by L L^T = M: z = L^-1 r, Y = L^-1 J^T,
    S = Y^T Y, qdd = L^-T (z + Y lam). NaN if M is not positive definite. s: scratch
    (`N_SCRATCH`)."""
    L, z, Y, w = s[0:25], s[25:30], s[30:40], s[40:45]  # Y column-wise: Y[:, 0], Y[:, 1]
    if not _cholesky5(M, L):
        for i in range(NQ):
            qdd[i] = _NAN
        lam[0] = lam[1] = _NAN
        return
    for i in range(NQ):
        a, y0, y1 = r[i], jc[i], jc[NQ + i]
        for k in range(i):
            lik = L[NQ * i + k]
            a -= lik * z[k]
            y0 -= lik * Y[k]
            y1 -= lik * Y[NQ + k]
        d = L[NQ * i + i]
        z[i], Y[i], Y[NQ + i] = a / d, y0 / d, y1 / d
    s00 = s01 = s11 = b0 = b1 = 0.0
    for i in range(NQ):
        s00 += Y[i] * Y[i]
        s01 += Y[i] * Y[NQ + i]
        s11 += Y[NQ + i] * Y[NQ + i]
        b0 += Y[i] * z[i]  # (J M^-1 r)_0
        b1 += Y[NQ + i] * z[i]
    b0, b1 = -gam[0] - b0, -gam[1] - b1
    det = s00 * s11 - s01 * s01
    l0, l1 = (s11 * b0 - s01 * b1) / det, (s00 * b1 - s01 * b0) / det
    lam[0], lam[1] = l0, l1
    for i in range(NQ):
        w[i] = z[i] + Y[i] * l0 + Y[NQ + i] * l1
    for i in range(NQ - 1, -1, -1):
        a = w[i]
        for k in range(i + 1, NQ):
            a -= L[NQ * k + i] * qdd[k]
        qdd[i] = a / L[NQ * i + i]


@numba.njit(inline="always")
def _gamma(M, h, tau, e, gam, qdd, lam, s):  # pragma: no cover - compiled
    """Reduced dynamics eq. (11): Gamma^T (M (Gamma qdda + Gammadot qda) + h - tau) = 0,
    Gamma of eq. (10) from the chain entries e (`_chain`), Gammadot qda = (0, 0, g3, g4,
    0) = -J_34^-1 Jdot qd (gam: Jdot qd); lambda from rows 3, 4 of M qdd + h = tau +
    J^T lambda. NaN if Gamma^T M Gamma is not positive definite. s: scratch
    (`N_SCRATCH`)."""
    a1, a2, a, b, c1, c2, c, d, det = e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8]
    # flat, row-major: Gamma (5 x 3), M Gamma (5 x 3), A = Gamma^T M Gamma (3 x 3), U
    gm, mg, A, U = s[0:15], s[15:30], s[30:39], s[39:48]
    res, rhs, x = s[48:53], s[53:56], s[56:59]
    for i in range(15):
        gm[i] = 0.0
    gm[0] = gm[4] = gm[14] = 1.0  # rows q1, q2, q5: the identity on qa
    gm[6], gm[7] = (b * c1 - d * a1) / det, (b * c2 - d * a2) / det
    gm[9], gm[10] = (c * a1 - a * c1) / det, (c * a2 - a * c2) / det
    dx, dz = gam[0], gam[1]
    g3, g4 = (b * dz - d * dx) / det, (c * dx - a * dz) / det
    for i in range(NQ):
        res[i] = tau[i] - h[i] - M[NQ * i + 2] * g3 - M[NQ * i + 3] * g4
    for i in range(NQ):
        for j in range(3):
            acc = 0.0
            for k in range(NQ):
                acc += M[NQ * i + k] * gm[3 * k + j]
            mg[3 * i + j] = acc
    for j in range(3):
        acc = 0.0
        for k in range(NQ):
            acc += gm[3 * k + j] * res[k]
        rhs[j] = acc
        for i in range(3):
            acc = 0.0
            for k in range(NQ):
                acc += gm[3 * k + i] * mg[3 * k + j]
            A[3 * i + j] = acc
    # A x = rhs by A = U^T U from A's upper triangle (LAPACK dposv, uplo "U")
    ok = True
    for j in range(3):
        acc = A[3 * j + j]
        for k in range(j):
            acc -= U[3 * k + j] * U[3 * k + j]
        if not acc > 0.0:
            ok = False
            break
        U[3 * j + j] = math.sqrt(acc)
        for i in range(j + 1, 3):
            acc = A[3 * j + i]
            for k in range(j):
                acc -= U[3 * k + j] * U[3 * k + i]
            U[3 * j + i] = acc / U[3 * j + j]
    if ok:
        for i in range(3):
            acc = rhs[i]
            for k in range(i):
                acc -= U[3 * k + i] * x[k]
            x[i] = acc / U[3 * i + i]
        for i in range(2, -1, -1):
            acc = x[i]
            for k in range(i + 1, 3):
                acc -= U[3 * i + k] * x[k]
            x[i] = acc / U[3 * i + i]
    else:
        x[0] = x[1] = x[2] = _NAN
    for i in range(NQ):
        qdd[i] = gm[3 * i] * x[0] + gm[3 * i + 1] * x[1] + gm[3 * i + 2] * x[2]
    qdd[2] += g3
    qdd[3] += g4
    e3 = e4 = 0.0
    for k in range(NQ):
        e3 += M[NQ * 2 + k] * qdd[k]
        e4 += M[NQ * 3 + k] * qdd[k]
    e3, e4 = e3 + h[2] - tau[2], e4 + h[3] - tau[3]
    lam[0], lam[1] = (d * e3 - c * e4) / det, (a * e4 - b * e3) / det


# ---------------------------------------------------------------- array kernels
@jit("float64(float64[:], float64, float64, float64, float64)")
def leg_ik(q, fx, fz, ls, lt):
    """Close the chain in place: q3, q4 putting the swing foot at (fx, fz) [m] (model
    frame) from the hip of (q1, q2), knee branch q4 < 0, q3 on the branch nearest its
    value; shank and thigh lengths ls, lt [m]. Returns the unclipped cos(q4) (outside
    [-1, 1]: out of reach, the leg is then stretched or folded)."""
    return _ik(q, fx, fz, ls, lt)


@jit("float64(float64[:], float64, float64, float64, float64)")
def leg_reach(q, fx, fz, ls, lt):
    """cos(q4) of `leg_ik` by the law of cosines, without setting q (1 - it: the knee guard)."""
    return _reach(q, fx, fz, ls, lt)[0]


@jit("void(float64[:, ::1], float64[::1], float64[::1], float64[::1], boolean)")
def chain(J, v, jc, e, write):
    """Eq. (9) from the swing foot's frame Jacobian J (6 x 5, LOCAL_WORLD_ALIGNED): its x,
    z rows into jc (10), the entries (a1, a2, a, b, c1, c2, c, d, det) of J_c = [[a1, a2,
    a, b, 0], [c1, c2, c, d, 0]] into e (9; det of J_34, NaN if 0), and if `write`
    v[2:4] = -J_34^-1 J_12 v[:2] in place."""
    _chain(J, v, jc, e, write)


@jit("void(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1])")
def kkt_solve(M, r, jc, gam, qdd, lam):
    """The KKT system of double support, [[M, J^T], [J, 0]] [qdd; -lam] = [r; -gam]
    (M 5 x 5 and J = jc 2 x 5, flat row-major; r = tau - h [N m], gam = Jdot qd [m/s^2]):
    qdd [rad/s^2] and the front-foot force lam [N] into the outputs."""
    _kkt(M, r, jc, gam, qdd, lam, np.empty(N_SCRATCH))


@jit(
    "void(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1],"
    " float64[::1])"
)
def gamma_solve(M, h, tau, e, gam, qdd, lam):
    """The reduced double-support dynamics eq. (10)-(11) (M flat 5 x 5, h, tau (5), e the
    chain entries of `chain`, gam = Jdot qd (2)): qdd and lambda into the outputs."""
    _gamma(M, h, tau, e, gam, qdd, lam, np.empty(N_SCRATCH))


@jit("float64(float64[:, ::1], float64[:, ::1], float64[::1], float64[::1], float64[::1])")
def impact(minv, jc, v, v_plus, lam):
    """Inelastic impact eq. (5): lam = -(J M^-1 J^T)^-1 J qd^-, qd^+ = qd^- + M^-1 J^T lam
    (minv 5 x 5, jc the foot's 2 x 5 Jacobian); v_plus [rad/s] and the impulse lam [N s]
    into the outputs. Returns Delta E = (J qd^-) . lam / 2 of eq. (6) [J]."""
    a = np.empty((2, NQ))  # J M^-1
    for r in range(2):
        for c in range(NQ):
            s = 0.0
            for k in range(NQ):
                s += jc[r, k] * minv[k, c]
            a[r, c] = s
    u = np.zeros(2)  # foot velocity before the impact
    A = np.zeros((2, 2))
    for r in range(2):
        for k in range(NQ):
            u[r] += jc[r, k] * v[k]
        for c in range(2):
            for k in range(NQ):
                A[r, c] += a[r, k] * jc[c, k]
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    lam[0] = -(A[1, 1] * u[0] - A[0, 1] * u[1]) / det
    lam[1] = -(A[0, 0] * u[1] - A[1, 0] * u[0]) / det
    for c in range(NQ):
        v_plus[c] = v[c] + (a[0, c] * lam[0] + a[1, c] * lam[1])
    return 0.5 * (u[0] * lam[0] + u[1] * lam[1])
