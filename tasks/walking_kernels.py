"""The walking controller's double-support step after the solve, in one kernel.

`double_support(buf, x, tab, par, tau)` takes a double-support solution
x = [qdd; tau; lambda] (lambda: the front foot's (x, z) force) and returns the rear
(base) foot's normal force [N], writing the torques to send to `tau`:

* with the "slip" distribution (par[WALK_SLIP] = 1, for `fl` and `nullspace`)
  tau is shifted within the family of eq. (27), tau = tau0 + Jc^T (lambda - f_spring),
  so that the front foot's force becomes the front virtual spring's, f_spring (zero
  when that leg is at least l0 long: springs only push), and lambda := f_spring;
* else tau is x's.

The rear force is the vertical row of the base's force map (`wbc.model.State.force_map`):
F_z = m (J_com,z qdd + Jcom_dot v_z + g) - lambda_z, the CoM's vertical momentum
balance with the front foot's share taken out.

Table `tab` (int64): nv, k, number of contacts, address of the contacts' table
(`ContactSet.kernel_table`), offsets of com, J_com and com_drift in the State buffer.
`par` (float64, `wbc.tasks.kinds` WALK_*): m, g, k, l0 of the SLIP, the front foot
(x, z) in the model frame, the distribution flag.
"""

from __future__ import annotations

import math

import numpy as np

from wbc.compiled import jit
from wbc.kernels.contacts import contact_rows
from wbc.kernels.memory import i64_2d
from wbc.tasks.kinds import WALK_FRONT_X, WALK_FRONT_Z, WALK_G, WALK_K, WALK_L0, WALK_M, WALK_SLIP
from wbc.tasks.paper_kernels import spring_force


@jit("float64(float64[::1], float64[::1], int64[::1], float64[::1], float64[::1])")
def double_support(buf, x, tab, par, tau):
    """The rear foot's normal force [N]; tau written (module docstring)."""
    nv, k, nc = tab[0], tab[1], tab[2]
    com, jcom, drift = tab[4], tab[5], tab[6]
    lam_x, lam_z = x[2 * nv], x[2 * nv + k - 1]
    for j in range(nv):
        tau[j] = x[nv + j]
    if par[WALK_SLIP] != 0.0:
        fx = fz = 0.0
        dx, dz = buf[com] - par[WALK_FRONT_X], buf[com + 2] - par[WALK_FRONT_Z]
        if math.hypot(dx, dz) < par[WALK_L0]:
            fx, fz = spring_force(par[WALK_K], par[WALK_L0], dx, dz)
        Jc = np.empty((k, nv))
        d = np.empty(k)
        contact_rows(buf, i64_2d(tab[3], nc, 5), Jc, d)
        for j in range(nv):
            tau[j] += Jc[0, j] * (lam_x - fx) + Jc[1, j] * (lam_z - fz)
        lam_z = fz
    m = par[WALK_M]
    s = 0.0
    for j in range(nv):
        s += m * buf[jcom + 2 * nv + j] * x[j]
    return s - lam_z + (m * buf[drift + 2] + m * par[WALK_G])
