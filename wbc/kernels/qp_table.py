"""The QP kernels' table layout (`wbc.kernels.qp`): the argument types, the int64
table's entries (T_* sizes and per-tick state, A_* addresses of the arrays that
`wbc.solvers.qp_formulation.Workspace` owns), the float parameters (P_*), DAQP's
constants and the kernels' status codes."""

from __future__ import annotations

from numba import types

# inputs are read through read-only typed views (they accept writable arrays too, and
# any strides: the State's and the stack's arrays are often views, some read-only)
_R1 = types.Array(types.float64, 1, "A", readonly=True)
_R2 = types.Array(types.float64, 2, "A", readonly=True)
_W1 = types.Array(types.float64, 1, "A")
_W2 = types.Array(types.float64, 2, "A")
_TAB = types.Array(types.int64, 1, "C")
_RW = types.Array(types.float64, 2, "C")  # the stack's rows, which `first` fills
_BUFW = types.Array(types.float64, 1, "C")  # `first`'s buf: the row kernels take it so
_G = types.Array(types.int64, 2, "C")
_BUF = types.Array(types.float64, 1, "C", readonly=True)
_I, _F, _B = types.int64, types.float64, types.boolean

# ---------------------------------------------------------------- table layout
# sizes and per-tick state (ints)
T_NV, T_NA, T_K, T_NY, T_NX = 0, 1, 2, 3, 4
T_MR, T_MF, T_MB, T_BD, T_MG = 5, 6, 7, 8, 9  # rows: all, fixed, base, base dim, generic
T_NEQ, T_FULL, T_DIST, T_NZ, T_MK = 10, 11, 12, 13, 14  # T_MK: rows handed to DAQP
T_LEVELS, T_CROUTE = 15, 16  # warm-start slots; 1 if DAQP is called from the kernel
T_OM, T_OH, T_OJCOM, T_OCD = 17, 18, 19, 65  # offsets of M, h, J_com, Jcom_dot v in buf
# addresses
A_PAR, A_C0, A_LO0, A_HI0, A_K = 20, 21, 22, 23, 24
A_BSEL, A_BMG, A_A0L, A_SP, A_U = 25, 26, 27, 28, 29
A_T, A_T0, A_HD, A_GD, A_CX = 30, 31, 32, 33, 34
A_LX, A_UX, A_CY, A_LY, A_UY = 35, 36, 37, 38, 39
A_Z, A_Y0, A_YS, A_L, A_GV = 40, 41, 42, 43, 44
A_CV, A_BU, A_BL, A_SENSE, A_HID = 45, 46, 47, 48, 49
A_XV, A_LAM, A_X, A_PROB, A_RES = 50, 51, 52, 53, 54
A_SET, A_FN, A_ROWS, A_WARM, A_S1 = 55, 56, 57, 58, 59
A_S2, A_S3, A_CG, A_LG, A_UG = 60, 61, 62, 63, 64
A_JROW, A_DROW, A_JCS, A_DRS = 66, 67, 68, 69  # per contact row: offsets in buf; Jc, drift
T_ZID = 70  # 1 while Z = I and y0 = 0 (no equality to eliminate yet)
T_OV, A_VV = 71, 72  # offset of v in buf; v's copy
T_CE, T_CBIAS, T_CAFF, T_CVD = 73, 74, 75, 76  # columns of e, bias, a_ff, v_d in R (- nv)
# the contact-force term (`_force_cost`): its mode (FORCE_*), Hl (k, k), gl (k,), the
# weights w (k,) and references lambda_ref (k,) per force component
T_FREG, A_HL, A_GL, A_WL, A_LREF = 77, 78, 79, 80, 81
A_RS = 82  # the norms of the rows handed to DAQP before their normalization (`_reduce`)
T_CVRAW = 83  # 1 while Cv, bl, bu hold the kept rows over w, not yet over v (`_rows_in_v`)
TABLE_SIZE = 84
# float parameters (the array at A_PAR)
P_EPSQ, P_EPST, P_EPSL, P_RHO, P_MASS = 0, 1, 2, 3, 4
P_RANK, P_CONV, P_FEAS, P_PTOL = 5, 6, 7, 8
PARAM_SIZE = 9

DAQP_INF = 1e30
#: DAQP's sense bits
ACTIVE, LOWER = 1, 2
#: `solve`'s exit flag when DAQP is to be called from Python
EXTERNAL = 99
#: DAQP solves again from its working set plus the rows it left violated in their own
#: units, at most this many times (`_hold_violated`)
REFINE = 2

OK, SINGULAR_CONTACTS, INCONSISTENT, NOT_CONVEX, FIXED_ROW_VIOLATED = 0, 2, 3, 4, 5
#: the contact-force term's modes (T_FREG): none; on every force component (P = I); on
#: the internal forces only (P = projector onto null(U^T Jc^T), under-actuation)
FORCE_NONE, FORCE_ALL, FORCE_INTERNAL = 0, 1, 2
