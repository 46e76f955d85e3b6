#!/usr/bin/env python3
"""Planted bugs in the compiled kernels: each must be caught by the oracle tests.

mutmut mutates Python functions it runs; a numba kernel's mutant is a recompile of
~5-40 s, so the kernels get this short list of realistic single bugs instead, each run
against the tests that should catch it (by hand, not in CI):

    python tests/mutation/kernel_bugs.py            # every bug, prints killed/SURVIVED
    python tests/mutation/kernel_bugs.py --list
    python tests/mutation/kernel_bugs.py 2 4          # only these bugs

A bug is applied to the source (one exact, unique string replacement), the tests run
in a subprocess (the kernel cache is keyed by a digest of the kernel sources, so the
mutated kernel is compiled afresh, never a stale cached one), and the file is restored
whatever happens. Exit status 1 if any bug survives.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: (file, original text, planted bug, test files that must fail, what the bug is)
BUGS = [
    ("wbc/kernels/state.py", "buf[oj + c] = wc[0] + wc[4] * pos[2] - wc[5] * pos[1]",
     "buf[oj + c] = wc[0] - wc[4] * pos[2] - wc[5] * pos[1]",
     ["tests/test_state_kernel.py"], "frame Jacobian: sign of one cross-product term"),
    ("wbc/kernels/state.py", "a0 = al[0] + aw[1] * t[2] - aw[2] * t[1] + w[1] * vt2 - w[2] * vt1",
     "a0 = al[0] + aw[1] * t[2] - aw[2] * t[1] + w[1] * vt2 + w[2] * vt1",
     ["tests/test_state_kernel.py"], "classical acceleration: sign of a centripetal term"),
    ("tasks/kernels.py", "row[nv + 1] = buf[drift + a]", "row[nv + 1] = -buf[drift + a]",
     ["tests/test_task_kernels.py"], "point task: sign of Jdot v"),
    ("tasks/kernels.py", "row[nv] = (d + math.pi) % (2.0 * math.pi) - math.pi",
     "row[nv] = d", ["tests/test_task_kernels.py"], "orientation error not wrapped"),
    ("wbc/kernels/fl.py", "acc = R[i, nv + 2] - kp[i] * R[i, nv] - kd[i] * (jv - R[i, nv + 4])",
     "acc = R[i, nv + 2] - kp[i] * R[i, nv] - kd[i] * (jv + R[i, nv + 4])",
     ["tests/test_law_kernels.py", "tests/test_solver_fixtures.py"], "fl: sign of the target rate"),
    ("wbc/kernels/contacts.py", "e[j] = r[j] - tau_d[j] if w_kind != 0 else r[j]",
     "e[j] = r[j] + tau_d[j] if w_kind != 0 else r[j]",
     ["tests/test_law_kernels.py"], "eq. (27): sign of tau_d"),
    ("wbc/kernels/nullspace.py", "S[a, c] = s + (damping if a == c else 0.0)",
     "S[a, c] = s", ["tests/test_law_kernels.py"], "nullspace: damping ignored"),
    ("wbc/kernels/nullspace.py", "            out[i, j] -= s\n", "            out[i, j] += s\n",
     ["tests/test_law_kernels.py"], "Mc^-1: sign of the contact correction"),
    ("wbc/kernels/linalg.py", "    if lo <= rcond * hi:", "    if lo <= rcond / hi:",
     ["tests/test_law_kernels.py"], "LU pivot test not relative"),
    ("tasks/walking_kernels.py", "        lam_z = fz\n", "",
     ["tests/test_walking_kernels.py"], "double support: the rear force from the unshifted lambda"),
    ("tasks/walking_kernels.py", "if math.hypot(dx, dz) < par[WALK_L0]:", "if True:",
     ["tests/test_walking_kernels.py"], "double support: a front spring longer than l0 pulls"),
    ("tasks/paper_kernels.py", "if push_only and length >= l0:",
     "if push_only and length > l0 + 1.0:", ["tests/test_paper_task_kernels.py"],
     "SLIP task: push-only ignored"),
    ("wbc/kernels/qp.py", "            lr0, lr1 = ltab[i - 1, 0], ltab[i - 1, 1]",
     "            lr0, lr1 = ltab[i - 1, 0], ltab[i - 1, 0]",
     ["tests/test_qp_kernels.py"], "hqp in one call: the previous level not locked"),
    ("wbc/kernels/limits.py", "        peak = (-v * v) / (2.0 * gap) if gap > 0.0 else stop",
     "        peak = (-v * v) / gap if gap > 0.0 else stop",
     ["tests/test_limit_kernel.py"], "joint limits: the stopping bound without its factor 2"),
    ("wbc/kernels/limits.py", "            if h == pos[i]:", "            if h != pos[i]:",
     ["tests/test_limit_kernel.py"], "joint limits: TSID's conflict resolution inverted"),
    ("wbc/kernels/qp.py", "        if locked:\n", "        if False:\n",
     ["tests/test_hqp_every_tick.py"], "hqp: a locked level's rows not widened to hold at x*"),
    ("wbc/kernels/qp_table.py", "REFINE = 2", "REFINE = 0", ["tests/test_hqp_every_tick.py"],
     "DAQP's answer kept when it leaves a row violated in the row's units"),
    ("wbc/kernels/qp.py", "        inv = 1.0 / nr\n", "        inv = 1.0\n",
     ["tests/test_hqp_every_tick.py"], "the rows handed to DAQP not normalized"),
    ("wbc/kernels/state.py", "        if tc[0] == t[0] and tc[1] == t[1] and tc[2] == t[2]:",
     "        if True:", ["tests/test_surface_contact.py"],
     "corner drift: the classical acceleration (12 rows inconsistent while a sole turns)"),
    ("wbc/kernels/qp.py", "            gy[nv + i] += gl[i]\n", "",
     ["tests/test_surface_contact.py"], "force term: the references' gradient left out"),
    ("wbc/kernels/dense.py",
     "        for c in range(j, p):\n            reflect(vj, Qt[c, j:p], b)",
     "        for c in range(j + 1, p):\n            reflect(vj, Qt[c, j:p], b)",
     ["tests/test_qp_kernels.py", "tests/test_floating_base.py"],
     "Householder Q: reflector j skips its own column (LAPACK's dorg2r starts at j)"),
    ("wbc/kernels/dense.py", "            if a == 1.0 and idx[i] < 0:",
     "            if a != 0.0 and idx[i] < 0:",
     ["tests/test_qp_kernels.py", "tests/test_floating_base.py"],
     "selection: a scaled unit row taken for a selection"),
    ("wbc/kernels/qp.py", "                xj[m] -= a * xp[m]",
     "                xj[m] += a * xp[m]",
     ["tests/test_hqp_every_tick.py", "tests/test_qp_kernels.py"],
     "rows over v: the batched substitution's sign"),
    ("wbc/kernels/dense.py", "                s += ai[p] * B[p]",
     "                s += ai[p] * B[k - 1 - p]",
     ["tests/test_qp_kernels.py", "tests/test_solver_fixtures.py"],
     "product: the small matrix-vector loop reads B reversed"),
]


def run(bug: tuple) -> bool:
    """Apply `bug`, run its tests; True when they fail (the bug is killed)."""
    path, old, new, tests, _ = bug
    file = ROOT / path
    source = file.read_text()
    if source.count(old) != 1:
        raise SystemExit(f"{path}: the text to replace occurs {source.count(old)} times: {old!r}")
    try:
        file.write_text(source.replace(old, new))
        cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests]
        result = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    finally:
        file.write_text(source)
    return result.returncode != 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--list", action="store_true", help="list the bugs and exit")
    parser.add_argument("only", nargs="*", type=int, help="run only these bugs (indices)")
    args = parser.parse_args()
    survived = 0
    chosen = [(i, b) for i, b in enumerate(BUGS) if not args.only or i in args.only]
    for i, bug in chosen:
        if args.list:
            print(f"{i:2d} {bug[0]}: {bug[4]}")
            continue
        killed = run(bug)
        survived += not killed
        print(f"{i:2d} {'killed  ' if killed else 'SURVIVED'} {bug[0]}: {bug[4]}", flush=True)
    if not args.list:
        print(f"{len(chosen) - survived}/{len(chosen)} killed")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
