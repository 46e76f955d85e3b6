"""Initial robot state from a SLIP state by closed-loop inverse kinematics (paper, Sec. V).

The paper starts the robot and the SLIP "with the same initial conditions and in the
same configuration (VLO)" using CLIK [17]. Five task coordinates fix the five joints
of the single-support robot:

    x_t(q) = (x_G, z_G, theta_T, x_F - x_G, z_F - z_G),

the CoM relative to the stance foot, the trunk angle theta_T = q1 + q2 + q5 and the
swing foot relative to the CoM. Their Jacobian is J_t = [J_G; J_theta; J_F - J_G]
(5 x 5). Positions: discrete CLIK with unit gain, i.e. damped Newton steps
q <- q + (J_t^T J_t + d^2 I)^-1 J_t^T (x_t* - x_t(q)), halved whenever a step would
move a knee through its straight-leg singularity (0 < q2 < pi and -pi < q4 < 0 are
kept).
Velocities: the 5 x 5 linear system J_t qd = xd_t*.
"""

from __future__ import annotations

import math

import numpy as np

from wbc import checks
from wbc.exceptions import IKError, InvalidParameterError
from wbc.sim.biped import Biped
from wbc.sim.biped_model import NQ, from_segment_angles, trunk_angle

__all__ = ["DEFAULT_GUESS", "initial_state", "solve_configuration", "solve_velocity"]

#: crouched start of the iteration: absolute segment angles (stance shank, stance thigh,
#: swing thigh, swing shank, trunk) [rad], knees bent forward
DEFAULT_GUESS = from_segment_angles(
    np.pi * np.array([0.5, 0.5, 1.5, 1.5, 0.5]) + np.array([-0.2, 0.2, -0.2, -0.4, 0.0])
)
_J_THETA = np.array([1.0, 1.0, 0.0, 0.0, 1.0])  # d theta_T / dq


def _tasks(b: Biped, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x_t(q), J_t(q)) of the module docstring."""
    g, f = b.com(q), b.swing_foot(q)
    jg, jf = b.com_jacobian(q), b.swing_foot_jacobian(q)
    x = np.array([g[0], g[1], trunk_angle(q), f[0] - g[0], f[1] - g[1]])
    return x, np.vstack([jg, _J_THETA, jf - jg])


def _biped(biped: Biped | None) -> Biped:
    if biped is None:
        return Biped()
    if not isinstance(biped, Biped):
        raise InvalidParameterError(
            f"biped must be a wbc.sim.biped.Biped (e.g. Biped(params)), got {type(biped).__name__}"
        )
    return biped


def _on_branch(q: np.ndarray) -> bool:
    # a knee leaving (0, pi) in magnitude passes a straight or a fully folded leg
    return bool(0.0 < q[1] < math.pi and -math.pi < q[3] < 0.0)


def solve_configuration(
    com: np.ndarray,
    swing_offset: np.ndarray,
    trunk: float = math.pi / 2,
    *,
    q_guess: np.ndarray | None = None,
    biped: Biped | None = None,
    tol: float = 1e-12,
    max_iter: int = 200,
) -> np.ndarray:
    """Joint angles q with the given CoM, trunk angle and swing-foot offset.

    Args:
        com: CoM (x, z) relative to the stance foot [m]; x = 0 at VLO.
        swing_offset: swing foot minus CoM, (x, z) [m].
        trunk: trunk angle theta_T [rad] (pi/2 upright).
        q_guess: start of the iteration (knees on their branches); `DEFAULT_GUESS`.
        biped: the robot; Table II by default.
        tol: required max-norm of the task residual [m, rad].
        max_iter: iteration limit.

    Returns:
        q (5,) [rad] with q2 > 0, q4 < 0.

    Raises:
        IKError: the residual stays above `tol` (target out of reach, or only reachable
            through a straight knee); the message gives the target and the residual,
            also attached as ``error.target``, ``error.residual`` and ``error.q``.
    """
    b = _biped(biped)
    com = checks.array("com", com, (2,))
    offset = checks.array("swing_offset", swing_offset, (2,))
    target = np.array([com[0], com[1], checks.finite("trunk", trunk), offset[0], offset[1]])
    checks.positive("tol", tol)
    if not isinstance(max_iter, int) or max_iter < 1:
        raise InvalidParameterError(f"max_iter must be an int >= 1, got {max_iter!r}")
    q = (DEFAULT_GUESS if q_guess is None else checks.array("q_guess", q_guess, (NQ,))).copy()
    if not _on_branch(q):
        raise InvalidParameterError(
            f"q_guess must have 0 < q2 < pi and -pi < q4 < 0, got {q.tolist()}"
        )
    x, jt = _tasks(b, q)
    err = target - x
    damping = 1e-6
    for _ in range(max_iter):
        if np.abs(err).max() <= tol:
            return q
        step = np.linalg.solve(jt.T @ jt + damping**2 * np.eye(NQ), jt.T @ err)
        for _ in range(30):  # halve until the step stays on the branch and reduces the error
            trial = q + step
            if _on_branch(trial):
                x_t, j_t = _tasks(b, trial)
                if np.linalg.norm(target - x_t) < np.linalg.norm(err):
                    break
            step *= 0.5
        else:
            break  # no descent: a boundary (straight knee) or a local minimum
        q, jt, err = trial, j_t, target - x_t
        damping = max(1e-9, damping * 0.5)
    res = float(np.abs(err).max())
    if res <= tol:
        return q
    error = IKError(
        f"CLIK did not reach the target (x_G, z_G, theta_T, dx_F, dz_F) = {target.tolist()}: "
        f"residual {res:.3g} > tol {tol:g} at q = {q.tolist()}"
    )
    error.target, error.residual, error.q = target, res, q  # for callers that inspect it
    raise error


def solve_velocity(
    q: np.ndarray,
    com_velocity: np.ndarray,
    trunk_rate: float = 0.0,
    swing_velocity: np.ndarray = (0.0, 0.0),
    *,
    biped: Biped | None = None,
) -> np.ndarray:
    """Joint rates with the given CoM velocity, trunk rate and swing-foot relative velocity.

    Args:
        q: joint angles [rad].
        com_velocity: CoM velocity (x, z) [m/s].
        trunk_rate: d theta_T / dt [rad/s].
        swing_velocity: swing-foot velocity minus CoM velocity [m/s].
        biped: the robot; Table II by default.

    Returns:
        v (5,) [rad/s], the solution of J_t v = xd_t*.

    Raises:
        IKError: J_t is singular at q.
    """
    b = _biped(biped)
    q = checks.array("q", q, (NQ,))
    vg = checks.array("com_velocity", com_velocity, (2,))
    vf = checks.array("swing_velocity", swing_velocity, (2,))
    rhs = np.array([vg[0], vg[1], checks.finite("trunk_rate", trunk_rate), vf[0], vf[1]])
    jt = _tasks(b, q)[1]
    cond = np.linalg.cond(jt)
    if not cond < 1e10:
        raise IKError(f"task Jacobian is singular at q = {q.tolist()} (condition {cond:.3g})")
    return np.linalg.solve(jt, rhs)


def initial_state(
    com: np.ndarray,
    com_velocity: np.ndarray,
    swing_offset: np.ndarray,
    *,
    trunk: float = math.pi / 2,
    trunk_rate: float = 0.0,
    swing_velocity: np.ndarray = (0.0, 0.0),
    q_guess: np.ndarray | None = None,
    biped: Biped | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Single-support (q, v) matching a SLIP state: `solve_configuration` + `solve_velocity`.

    Args:
        com: CoM (x, z) relative to the stance foot [m] (VLO: x = 0).
        com_velocity: CoM velocity (x, z) [m/s].
        swing_offset: swing foot minus CoM (x, z) [m].
        trunk: trunk angle [rad]; trunk_rate: its rate [rad/s].
        swing_velocity: swing-foot velocity relative to the CoM [m/s].
        q_guess, biped: as in `solve_configuration`.

    Returns:
        (q [rad], v [rad/s]).
    """
    b = _biped(biped)  # one model for both solves
    q = solve_configuration(com, swing_offset, trunk, q_guess=q_guess, biped=b)
    return q, solve_velocity(q, com_velocity, trunk_rate, swing_velocity, biped=b)
