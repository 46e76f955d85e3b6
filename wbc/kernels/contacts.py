"""Contact rows from the State buffer and the eq. (27) torque distribution, in kernels.

`contact_rows` stacks the active contacts' Jacobian rows Jc (k, nv) and Jc_dot v (k,)
from their frames' blocks (`wbc.kernels.state`); a contact is a row of the int64 table
`cints` (`wbc.model.ContactSet.kernel_table`): (frame offset, dim, axes...).

`distribute` is eq. (27) without a basis (`wbc.reduced.distribute_torques`): the torque
closest to tau_d in the W norm with the same reduced torque as r,

    tau = r - Jc^T mu,   (Jc W Jc^T) mu = Jc W (r - tau_d),

W diagonal (w_kind 1), full (2) or the identity (0; tau_d = 0).
"""

from __future__ import annotations

import numpy as np

from wbc.compiled import jit
from wbc.kernels.linalg import cholesky, cholesky_solve


@jit("void(float64[::1], int64[:, ::1], float64[:, ::1], float64[::1])")
def contact_rows(buf, cints, Jc, drift):
    """Fill Jc (k, nv) and drift (k,) from the contacts' frames (module docstring)."""
    nv = Jc.shape[1]
    r = 0
    for c in range(cints.shape[0]):
        o, dim = cints[c, 0], cints[c, 1]
        for i in range(dim):
            a = cints[c, 2 + i]
            for j in range(nv):
                Jc[r, j] = buf[o + 12 + a * nv + j]
            drift[r] = buf[o + 12 + 6 * nv + a]
            r += 1


@jit(
    "boolean(float64[:, ::1], float64[::1], int64, float64[::1], float64[::1], "
    "float64[::1], float64[::1])"
)
def distribute(Jc, r, w_kind, W, tau_d, tau, mu):
    """Eq. (27) (module docstring): tau (nv,) and mu (k,) in place; False when
    Jc W Jc^T is not positive definite. W is (nv,) or (nv * nv,) C order."""
    k, nv = Jc.shape
    JW = np.empty((k, nv))
    e = np.empty(nv)
    for j in range(nv):
        e[j] = r[j] - tau_d[j] if w_kind != 0 else r[j]
    for i in range(k):
        for j in range(nv):
            if w_kind == 0:
                JW[i, j] = Jc[i, j]
            elif w_kind == 1:
                JW[i, j] = Jc[i, j] * W[j]
            else:
                s = 0.0
                for l in range(nv):
                    s += Jc[i, l] * W[l * nv + j]
                JW[i, j] = s
    S = np.empty((k, k))
    rhs = np.empty((k, 1))
    for i in range(k):
        for j in range(k):
            s = 0.0
            for l in range(nv):
                s += JW[i, l] * Jc[j, l]
            S[i, j] = s
        s = 0.0
        for l in range(nv):
            s += JW[i, l] * e[l]
        rhs[i, 0] = s
    if not cholesky(S):
        return False
    cholesky_solve(S, rhs)
    for i in range(k):
        mu[i] = rhs[i, 0]
    for j in range(nv):
        s = r[j]
        for i in range(k):
            s -= Jc[i, j] * mu[i]
        tau[j] = s
    return True
