"""The task kinds of wbc.tasks' row kernels (`wbc.tasks.kernels`), one number per kind."""

TRACK_POINT, POSTURE, ORIENTATION, POSE, ROTATION = 1, 2, 3, 4, 5
SLIP_COM, SWING_FOOT, TRUNK, SINGULARITY = 10, 11, 12, 13

# Layouts of the paper's tasks' `kernel_params` (read by `wbc.tasks.paper_kernels`).
#: SlipComTask: SLIP (k, l0, m, g); energy law (on, k_E, E_d, v_min); the number n of
#: feet, then the feet: n > 0 points (x, z) [m], n < 0 State-buffer offsets of -n frames;
#: push only (1: a leg at least l0 long is inactive)
SLIP_K, SLIP_L0, SLIP_M, SLIP_G, SLIP_ENERGY, SLIP_KE, SLIP_ED, SLIP_VMIN = range(8)
SLIP_NFEET, SLIP_FEET = 8, 9
SLIP_MAX_FEET = 16
SLIP_PUSH = SLIP_FEET + 2 * SLIP_MAX_FEET
SLIP_SIZE = SLIP_PUSH + 1
#: SwingFootTask: beta_0, beta_td, lead-in width w, the two pieces' knots, Pi(0) (2),
#: Pi(1) (2), dPi/ds(0) (2), then the coefficients of piece i, power k (t^3, t^2, t, 1),
#: axis a at SWING_COEF + 8 i + 2 k + a
SWING_BETA0, SWING_BETA_TD, SWING_LEAD, SWING_KNOT0, SWING_KNOT1 = range(5)
SWING_END0, SWING_END1, SWING_RATE, SWING_COEF = 5, 7, 9, 11
SWING_SIZE = SWING_COEF + 16
#: TrunkOrientationTask: theta_d, theta_d_dot, theta_d_ddot
TRUNK_THETA, TRUNK_RATE, TRUNK_ACC = range(3)
#: SingularityAvoidanceTask: knee_side (0.0 for None: |a x b|), m0
SA_SIDE, SA_M0 = range(2)
#: the walking controller's double support (`wbc.tasks.walking_kernels`): SLIP m, g, k,
#: l0, the front foot (x, z), the "slip" distribution flag
WALK_M, WALK_G, WALK_K, WALK_L0, WALK_FRONT_X, WALK_FRONT_Z, WALK_SLIP = range(7)
WALK_SIZE = 7
