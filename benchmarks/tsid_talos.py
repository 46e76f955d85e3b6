"""TSID and wbc on a standing Talos: `python benchmarks/tsid_peer.py --robot talos`.

Run: ``python benchmarks/tsid_peer.py --robot talos [--samples 2000] [--rounds 10]
[--json]`` (this module holds the comparison; `tsid_peer.py` the command line, the TSID
venv's plumbing and the biped).

The same problem in both libraries: example-robot-data's Talos (talos_reduced.urdf with
a free flyer, nv = 38, the SRDF's rotor parameters as armature: TSID's model is built
from the URDF path and gets wbc's armature) standing on both soles, each a 0.20 x 0.13 m
rectangle held by its four corner forces (TSID's Contact6d, wbc's `SurfaceContact`,
the corners in the same order), mu 0.3, f_min 5 N <= the sole's total normal force <=
f_max 1000 N, the circumscribed friction pyramid at every corner (TSID's; wbc's
``FrictionCone(pyramid="circumscribed")``, its ``NormalForce`` gives the sum bounds;
wbc's own f_z >= 0 per corner is implied by the pyramid), the contacts rigid (TSID:
priority 0, Kp = Kd = 0, so J dv = -drift as wbc's corner rows: the same constraint on
a sole at rest; on a moving sole TSID's zero classical acceleration of the frame and
wbc's of the corners differ by terms in omega x (omega x p), and on a tilted sole TSID's
pyramid and normal are the sole frame's, wbc's the world's: the check states below
have the soles level and at rest); CoM task kp 50, kd 10, weight 1; posture to half
sitting over the 32 joints, kp 10, kd 5, weight 0.1; the URDF's effort limits as
actuation bounds (TaskActuationBounds, wbc's `TorqueLimit`).
wbc's stack has the CoM at level 0 and the posture at level 1 (`hqp` keeps that order
strictly; `wqp` flattens the levels into one weighted sum, which is TSID's problem:
TSID has one hard level, the contacts and bounds, and one weighted cost level).

Two configurations, each timed:

* "default": each library's own contact-force regularization at weight 1e-5 (TSID's
  w_forceRef of its Talos demos, wbc's FORCE_WEIGHT) and its own Hessian
  regularization. The two differ in form: TSID weighs each contact's 6-D wrench,
  w ||D G f||^2 with D = diag(1, 1, 1e-3, 2, 2, 2) (Contact6d's
  m_weightForceRegTask), so the split of a sole's load among its corners is left to
  the Hessian regularization; wbc weighs the internal part of all 24 corner forces,
  w ||P f||^2 with P the projector onto the forces that exert nothing on the base
  (FORCE_INTERNAL, the mode `QpFormulation.force_terms` chooses on a floating base;
  there is no option for FORCE_ALL or for a wrench-space weight there). TSID's
  SolverHQuadProgFast adds 1e-8 to the whole Hessian diagonal (qdd and forces), wbc
  1e-10 on qdd only. The solutions then differ (printed for information).
* "matched": the settings under which the problems are the same: no contact-force
  regularization (TSID w_forceRef 0, wbc ``force_regularization=0.0``) and eps 1e-8 on
  qdd and on the forces in both (TSID's fixed DEFAULT_HESSIAN_REGULARIZATION, wbc
  ``regularization=(1e-8, 0.0, 1e-8)``; tau is not a variable of TSID's formulation).
  The corner forces left free by the dynamics are then the least-norm ones in both.

Timing: TSID runs in a server process (``--inner-talos``: commands on its stdin,
replies on a pipe of its own); the driver runs `rounds` + 1 rounds, each a block of
samples / rounds steps of each series (TSID, wqp and hqp under each configuration) in
turn, the first round a warm-up, so that the machine's load is shared alike. A TSID
step = ``computeProblemData`` (TSID's model update: pinocchio's computeAllTerms) +
``solve`` + ``getActuatorForces``, ``getAccelerations`` and ``getContactForces``; a wbc
step = ``RobotModel.update(q, v)`` + ``solve`` (the Solution holds x = [qdd; tau;
lambda]); the CoM target is constant, set outside the steps. States: 200 of
tests/test_hqp_every_tick.py's swaying half sitting (every joint 0.01 rad off at 0.02
rad/s, cycled), the CoM target 2 cm below the half-sitting CoM. Printed: median, p99,
max and the CPU-time median [us], and each median over TSID's in the same
configuration (the issue's targets: wqp <= 1.0x, hqp <= 2x).

Equality check: at two states (`talos_check_states`: the soles level and at rest, the
upper body moving; half sitting with the CoM target 2 cm lower, and the pelvis leaned
over the right foot, the left foot carrying ~1/10 of the weight, some of its corners
unloaded), the max abs differences of qdd [rad/s^2], tau [N m] and the corner forces
[N] (TSID's rotated from the sole frame to world axes, wbc's) between TSID and wbc's
``wqp`` under "matched" must be <= 1e-5; else the script says so on stderr and exits
1. The other pairs (wqp under "default", hqp under both: hqp is strictly hierarchical,
the CoM met at the posture's expense, so it solves another problem) are information.
A model check compares TSID's pinocchio model with wbc's (M, h, CoM, sole placements).
"""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from tsid_peer import (
    EXIT_NO_TSID,
    HESSIAN_REGULARIZATION,
    TsidUnavailable,
    _homogeneous,
    _percentile_us,
    check_tsid,
    load_states,
    model_check,
)

#
# The driver side imports wbc; the TSID side (`inner_talos`, run with --inner-talos in the
# TSID venv) imports numpy, pinocchio and tsid only and reads the arrays it needs from
# the .npz `export_talos` writes (the settings are this module's constants).

#: the standing Talos problem of both libraries (module docstring); mu, f_min, f_max,
#: w_forceRef and the posture weight are those of TSID's Talos demos
#: (exercizes/talos_conf.py), the gains those of tests/test_hqp_every_tick.py
TALOS = {
    "com_kp": 50.0, "com_kd": 10.0, "com_weight": 1.0,
    "posture_kp": 10.0, "posture_kd": 5.0, "posture_weight": 0.1,
    "mu": 0.3, "f_min": 5.0, "f_max": 1000.0, "force_weight": 1e-5,
}  # fmt: skip
#: the CoM target of the timed states: the half-sitting CoM 2 cm lower
TALOS_COM_DROP = 0.02
#: "default": each library's own force regularization at weight TALOS["force_weight"]
#: and its own Hessian regularization; "matched": the settings under which the two
#: problems are the same (module docstring)
TALOS_CONFIGS = ("default", "matched")
#: wbc's solver options per configuration (`get_solver` keywords)
TALOS_WBC_OPTIONS: dict[str, dict[str, Any]] = {
    "default": {},
    "matched": {
        "regularization": (HESSIAN_REGULARIZATION, 0.0, HESSIAN_REGULARIZATION),
        "force_regularization": 0.0,
    },
}
#: TSID's w_forceRef per configuration (Contact6d's wrench weights left at theirs)
TALOS_TSID_FORCE_WEIGHT = {"default": TALOS["force_weight"], "matched": 0.0}
#: the equality check's tolerance on the max abs differences of qdd [rad/s^2, m/s^2],
#: tau [N m] and the corner forces [N]
TALOS_TOL = 1e-5
#: both legs' hip and ankle roll turned by +- this [rad] in the second check state
TALOS_LEAN = 0.15
TALOS_CHECK_STATES = ("half sitting", "leaning over the right foot")
TALOS_SOLVERS = ("wqp", "hqp")
#: the parts of a timed TSID step on Talos
TALOS_STAGES = ("problem_data", "solve", "read")
TALOS_URDF = ("talos_data", "robots", "talos_reduced.urdf")


def talos_urdf() -> Path:
    """example-robot-data's talos_reduced.urdf (the file `load_robot("talos")` reads)."""
    from example_robot_data.robots_loader import getModelPath

    rel = os.path.join(*TALOS_URDF)
    return Path(getModelPath(rel)) / rel


def talos_robot() -> Any:
    """wbc's Talos, its soles' surface contacts with mu, f_min and f_max of `TALOS`."""
    from wbc.contacts import SurfaceContact
    from wbc.robots import TALOS_SOLE, TALOS_SOLES, load_robot

    t = TALOS
    soles = [SurfaceContact(f, *TALOS_SOLE, mu=t["mu"], f_min=t["f_min"], f_max=t["f_max"])
             for f in TALOS_SOLES]  # fmt: skip
    return load_robot("talos", contacts=soles)


def talos_stack(robot: Any, com_target: Any) -> Any:
    """CoM (level 0) and posture (level 1: the joints to half sitting) with the gains and
    weights of `TALOS`, under the URDF's effort limits, the soles' circumscribed friction
    pyramids (TSID's) and their normal force bounds."""
    from wbc.constraints import FrictionCone, NormalForce, TorqueLimit
    from wbc.robots import reference_configuration
    from wbc.stack import Stack
    from wbc.tasks.generic import ComTask, PostureTask

    q0 = reference_configuration(robot)
    joints = list(range(6, robot.model.nv))
    t = TALOS
    com = ComTask(kp=t["com_kp"], kd=t["com_kd"], target=np.asarray(com_target, float))
    posture = PostureTask(target=q0[7:], joints=joints, q_indices=[j + 1 for j in joints],
                          kp=t["posture_kp"], kd=t["posture_kd"])  # fmt: skip
    stack = Stack().add(com, weight=t["com_weight"])
    stack.add(posture, level=1, weight=t["posture_weight"])
    stack.constrain(TorqueLimit(np.asarray(robot.model.effortLimit[6:])))
    return stack.constrain(FrictionCone(pyramid="circumscribed")).constrain(NormalForce())


def talos_sway(robot: Any, n: int, rate: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """The timed states, q (n, 39) and v (n, 38): half sitting, the joints swaying by
    0.01 rad at 0.02 rad/s (tests/test_hqp_every_tick.py::talos_states)."""
    from wbc.robots import reference_configuration

    q0 = reference_configuration(robot)
    qs, vs = np.tile(q0, (n, 1)), np.zeros((n, robot.model.nv))
    for i in range(n):
        qs[i, 7:] += 0.01 * np.sin(rate * i + np.arange(32))
        vs[i, 6:] = 0.02 * np.cos(rate * i + np.arange(32))
    return qs, vs


def level_soles(model: Any, q: np.ndarray) -> np.ndarray:
    """q with each leg's hip yaw, ankle pitch and ankle roll corrected (Newton) so that
    both sole frames are world-aligned to rounding (the base stays where it is)."""
    import pinocchio as pin

    q, data = q.copy(), model.createData()
    for side in ("left", "right"):
        fid = model.getFrameId(f"{side}_sole_link")
        joints = [model.joints[model.getJointId(f"leg_{side}_{i}_joint")] for i in (1, 5, 6)]
        for _ in range(10):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            err = pin.log3(data.oMf[fid].rotation)
            if np.abs(err).max() < 1e-14:
                break
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[3:]
            step = np.linalg.solve(J[:, [j.idx_v for j in joints]], -err)
            for j, dx in zip(joints, step, strict=True):
                q[j.idx_q] += dx
    return q


def talos_check_states(robot: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The equality check's two states, q (2, 39), v (2, 38) and CoM targets (2, 3).
    In both the soles are level (`level_soles`) and still (base and legs at rest) and
    the torso, arms and head move (0.05 rad/s, 0.02 rad off half sitting), so the
    velocity terms count: (0) half sitting, the CoM target 2 cm lower; (1) both legs'
    hip and ankle roll turned by TALOS_LEAN, the pelvis over the right foot, the CoM
    target the CoM itself (the left foot then carries ~1/10 of the weight)."""
    from wbc.robots import reference_configuration

    model = robot.model
    q0 = reference_configuration(robot)
    lean = q0.copy()
    for side in ("left", "right"):
        lean[model.joints[model.getJointId(f"leg_{side}_2_joint")].idx_q] += TALOS_LEAN
        lean[model.joints[model.getJointId(f"leg_{side}_6_joint")].idx_q] -= TALOS_LEAN
    qs = np.stack([level_soles(model, q0), level_soles(model, lean)])
    upper = [model.joints[j].idx_v for j in range(2, model.njoints)
             if not model.names[j].startswith("leg_")]  # fmt: skip
    vs = np.zeros((2, model.nv))
    vs[:, upper] = 0.05 * np.cos(np.arange(len(upper)))
    qs[:, [i + 1 for i in upper]] += 0.02 * np.sin(np.arange(len(upper)))
    targets = [robot.update(qs[k], vs[k]).com - [0.0, 0.0, d]
               for k, d in enumerate((TALOS_COM_DROP, 0.0))]  # fmt: skip
    return qs, vs, np.stack(targets)


def export_talos(path: str | Path, robot: Any, n_states: int) -> Path:
    """Write what the TSID side reads: urdf (path), soles (names), armature (nv,),
    effort (na,) limits, points (4, 3) (the sole corners in the sole frame,
    `SurfaceContact.points`), the timed states q_time (n, 39), v_time (n, 38) and their
    CoM target com_time (3,), the check states q_check, v_check and targets com_check,
    posture_ref (na,), and for the model check wbc's M, h, com and sole placements
    oMf_soles (2, 2, 4, 4) at the check states and the bodies' masses."""
    from wbc.robots import TALOS_SOLES, reference_configuration

    model = robot.model
    q0 = reference_configuration(robot)
    qs, vs = talos_sway(robot, n_states)
    qc, vc, comc = talos_check_states(robot)
    s0 = robot.update(q0, np.zeros(model.nv))
    checks: dict[str, list] = {"M": [], "h": [], "com": [], "oMf_soles": []}
    for q, v in zip(qc, vc, strict=True):
        s = robot.update(q, v)
        checks["M"].append(s.M)
        checks["h"].append(s.h)
        checks["com"].append(s.com)
        checks["oMf_soles"].append([_homogeneous(s.frame(f).rot, s.frame(f).pos)
                                    for f in TALOS_SOLES])  # fmt: skip
    path = Path(path)
    np.savez(
        path, urdf=np.array(str(talos_urdf())), soles=np.array(TALOS_SOLES),
        armature=np.asarray(model.armature), effort=np.asarray(model.effortLimit[6:]),
        points=robot.contacts[TALOS_SOLES[0]].points, q_time=qs, v_time=vs,
        com_time=s0.com - [0.0, 0.0, TALOS_COM_DROP], q_check=qc, v_check=vc,
        com_check=comc, posture_ref=q0[7:],
        masses=np.array([i.mass for i in model.inertias]),
        **{k: np.array(x) for k, x in checks.items()},
    )  # fmt: skip
    return path


class TsidServer:
    """The TSID side (`inner_talos`) as a process that times blocks of steps on request,
    so that the driver can interleave them with wbc's: commands on its stdin, one JSON
    reply per line on a pipe of its own (TSID's C++ prints go to stdout, apart)."""

    def __init__(self, python: str, states: str | Path) -> None:
        read, write = os.pipe()
        cmd = [python, str(Path(__file__).with_name("tsid_peer.py")), "--inner-talos", str(states),
               "--reply-fd", str(write)]  # fmt: skip
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True, pass_fds=(write,),
        )  # fmt: skip
        os.close(write)
        self.replies = os.fdopen(read, "r")
        self.info = self._reply()

    def _reply(self) -> dict[str, Any]:
        line = self.replies.readline()
        if not line:
            code = self.proc.wait()
            if code == EXIT_NO_TSID:
                raise TsidUnavailable("cannot import tsid.tsid_pywrap")
            tail = (self.proc.stderr.read() if self.proc.stderr else "").strip().splitlines()
            raise RuntimeError(f"the TSID run failed (exit {code}): {(tail or ['?'])[-1]}")
        return json.loads(line)

    def ask(self, **cmd: Any) -> dict[str, Any]:
        """Send one command, return its reply."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()
        return self._reply()

    def close(self) -> None:
        """Tell the server to quit (it sends no reply) and wait for it."""
        if self.proc.poll() is None and self.proc.stdin is not None:
            try:
                self.proc.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
                self.proc.stdin.close()
            except BrokenPipeError:
                pass
            self.proc.wait(timeout=30)
        self.replies.close()
        if self.proc.stderr:
            self.proc.stderr.close()


class _WbcSeries:
    """One wbc solver under one configuration, stepping over the timed states."""

    def __init__(self, robot: Any, solver: str, config: str, qs: Any, vs: Any, com: Any):
        from wbc.solvers import get_solver

        self.robot, self.qs, self.vs = robot, qs, vs
        self.solver = get_solver(solver, **TALOS_WBC_OPTIONS[config])
        self.stack = talos_stack(robot, com)
        self.i = 0

    def run(self, n: int) -> tuple[list[int], list[int], int]:
        """n control steps (model update + solve): wall and thread-CPU times [ns], and
        how many raised NoSolutionFound (timed too)."""
        from wbc.exceptions import NoSolutionFound

        clock, thread = time.perf_counter_ns, time.thread_time_ns
        robot, solver, stack, qs, vs = self.robot, self.solver, self.stack, self.qs, self.vs
        ns, cpu, m, failures = [], [], len(qs), 0
        for _ in range(n):
            k = self.i % m
            self.i += 1
            c0, t0 = thread(), clock()
            try:
                _ = solver.solve(stack, robot.update(qs[k], vs[k])).x
            except NoSolutionFound:
                failures += 1
            t1, c1 = clock(), thread()
            ns.append(t1 - t0)
            cpu.append(c1 - c0)
        return ns, cpu, failures


def _stats_us(ns: list[int], cpu: list[int]) -> dict[str, float]:
    return {
        "median_us": _percentile_us(ns, 50), "p90_us": _percentile_us(ns, 90),
        "p99_us": _percentile_us(ns, 99), "max_us": max(ns) / 1e3,
        "cpu_median_us": _percentile_us(cpu, 50),
    }  # fmt: skip


def talos_wbc_solutions(robot: Any, st: dict[str, np.ndarray], config: str, solver: str
                        ) -> list[dict[str, Any]]:  # fmt: skip
    """wbc's qdd, tau and the corner forces (world axes, per sole (12,)) at the check
    states, by `solver` under `config`."""
    from wbc.solvers import get_solver

    out = []
    for q, v, com in zip(st["q_check"], st["v_check"], st["com_check"], strict=True):
        state = robot.update(q, v)
        sol = get_solver(solver, **TALOS_WBC_OPTIONS[config]).solve(talos_stack(robot, com), state)
        lam = sol.x[state.nv + state.na :]
        forces = {str(f): lam[state.contact_set.surfaces[str(f)][1]].copy() for f in st["soles"]}
        out.append({"qdd": sol.qdd.copy(), "tau": sol.tau.copy(), "forces": forces,
                    "violation": float(sol.violation)})  # fmt: skip
    return out


def _compare(tsid_sol: dict[str, Any], wbc_sol: dict[str, Any]) -> dict[str, float]:
    """Max abs differences of qdd, tau and the corner forces of two solutions."""
    forces = [np.abs(np.asarray(tsid_sol["forces"][f]) - x).max()
              for f, x in wbc_sol["forces"].items()]  # fmt: skip
    return {
        "qdd": float(np.abs(np.asarray(tsid_sol["qdd"]) - wbc_sol["qdd"]).max()),
        "tau": float(np.abs(np.asarray(tsid_sol["tau"]) - wbc_sol["tau"]).max()),
        "forces": float(max(forces)),
    }


def measure_talos(python: str, samples: int, rounds: int, n_states: int = 200,
                  say: Any = None) -> dict[str, Any]:  # fmt: skip
    """The Talos comparison: TSID and wbc's wqp and hqp under both configurations, timed
    in `rounds` interleaved blocks (samples / rounds steps each, after a warm-up block),
    and the equality check at the two check states."""
    from wbc.apps.bench import collector_paused, machine

    say = say or (lambda _line: None)
    check_tsid(python)
    robot = talos_robot()
    block = max(1, samples // rounds)
    with tempfile.TemporaryDirectory(prefix="wbc-tsid-") as tmp:
        path = export_talos(Path(tmp) / "talos.npz", robot, n_states)
        st = load_states(path)
        say("TSID: loading Talos in the TSID venv")
        server = TsidServer(python, path)
        try:
            say(f"timing: {rounds} rounds of {block} steps per series, "
                f"{len(st['q_time'])} states cycled")  # fmt: skip
            series: dict[str, dict[str, Any]] = {}
            runners: dict[str, Any] = {}
            for config in TALOS_CONFIGS:
                for name in ("tsid", *TALOS_SOLVERS):
                    key = f"{config}/{name}"
                    series[key] = {"ns": [], "cpu": [], "failures": 0}
                    if name != "tsid":
                        runners[key] = _WbcSeries(robot, name, config, st["q_time"],
                                                  st["v_time"], st["com_time"])  # fmt: skip
            load0 = os.getloadavg()[0]
            with collector_paused():
                for rnd in range(rounds + 1):  # round 0: warm-up, not kept
                    for key, s in series.items():
                        config, name = key.split("/")
                        if name == "tsid":
                            r = server.ask(cmd="time", config=config, n=block)
                            ns, cpu, failures = r["ns"], r["cpu"], r["failures"]
                        else:
                            ns, cpu, failures = runners[key].run(block)
                        if rnd:
                            s["ns"] += ns
                            s["cpu"] += cpu
                            s["failures"] += failures
            check = server.ask(cmd="check")
            info = {**server.info, "stages": check.pop("stages")}
        finally:
            server.close()
    timing: dict[str, Any] = {}
    for key, s in series.items():
        timing[key] = {**_stats_us(s["ns"], s["cpu"]), "failures": s["failures"]}
    for key, t in timing.items():
        config = key.split("/")[0]
        t["ratio_to_tsid"] = t["median_us"] / timing[f"{config}/tsid"]["median_us"]
    equality: dict[str, Any] = {}
    for config in TALOS_CONFIGS:
        for name in TALOS_SOLVERS:
            ours = talos_wbc_solutions(robot, st, config, name)
            rows = []
            for k, (a, b) in enumerate(zip(check[config], ours, strict=True)):
                fz = {f: float(np.sum(np.asarray(a["forces"][f])[2::3])) for f in st["soles"]}
                corners = np.concatenate([np.asarray(a["forces"][f])[2::3] for f in st["soles"]])
                rows.append({"state": TALOS_CHECK_STATES[k], **_compare(a, b),
                             "tsid_fz": fz, "wbc_violation": b["violation"],
                             "tsid_unloaded_corners": int(np.sum(corners < 1e-6))})  # fmt: skip
            equality[f"{config}/{name}"] = rows
    worst = max(max(r[k] for k in ("qdd", "tau", "forces")) for r in equality["matched/wqp"])
    return {
        "samples_per_series": block * rounds, "rounds": rounds, "block": block,
        "n_states": len(st["q_time"]), "timing": timing, "equality": equality,
        "check_passed": bool(worst <= TALOS_TOL), "check_worst": worst, "tsid": info,
        "machine": {**machine(), "load_average_1min": load0,
                    "load_average_1min_end": os.getloadavg()[0]},
    }  # fmt: skip


def print_talos(r: dict[str, Any]) -> None:
    """The human-readable report of `measure_talos`."""
    m, p = r["machine"], r["tsid"]
    print(f"{m['cpu']}, {m['cores']} cores (load {m['load_average_1min']:.1f} -> "
          f"{m['load_average_1min_end']:.1f}); numpy {m['numpy']}")  # fmt: skip
    print(f"wbc: pinocchio {m['pinocchio']}; TSID {p['versions']['tsid']}: pinocchio "
          f"{p['versions']['pinocchio']}, numpy {p['versions']['numpy']}")  # fmt: skip
    print(f"Talos standing on both soles (nv 38, 2 x 4 corner forces; TSID nVar "
          f"{p['sizes']['nVar']}, nEq {p['sizes']['nEq']}, nIn {p['sizes']['nIn']}), "
          f"{r['n_states']} swaying states cycled; {r['rounds']} interleaved rounds of "
          f"{r['block']} steps per series (+1 warm-up round); control step [us]")  # fmt: skip
    for config in TALOS_CONFIGS:
        note = {
            "default": "each library's own force regularization, weight "
            f"{TALOS['force_weight']:g}, and Hessian regularization",
            "matched": "no force regularization, eps 1e-8 on qdd and forces in both",
        }
        print(f"[{config}: {note[config]}]")
        print(f"{'':<14}{'median':>9}{'p99':>9}{'max':>9}{'cpu med':>9}  {'median / TSID':>13}")
        for name in ("tsid", *TALOS_SOLVERS):
            t = r["timing"][f"{config}/{name}"]
            fail = f"  ({t['failures']} failed)" if t.get("failures") else ""
            label = "TSID" if name == "tsid" else f"wbc {name}"
            print(f"{label:<14}{t['median_us']:>9.1f}{t['p99_us']:>9.1f}{t['max_us']:>9.1f}"
                  f"{t['cpu_median_us']:>9.1f}  {t['ratio_to_tsid']:>13.2f}{fail}")  # fmt: skip
    st = p["stages"]
    print("TSID stages, medians [us] (default): " + ", ".join(f"{k} {v:.1f}"
          for k, v in st.items()))  # fmt: skip
    mc = p["model_check"]
    print(f"model check (URDF in TSID's pinocchio vs wbc's model, check states): max "
          f"|dM| {mc['M']:.1e}, |dh| {mc['h']:.1e}, |dcom| {mc['com']:.1e}, |dsoles| "
          f"{mc['frames']:.1e}, masses equal: {mc['masses_equal']}")  # fmt: skip
    print(f"equality check, max abs differences TSID - wbc (qdd [rad/s^2], tau [N m], "
          f"corner forces [N]; tolerance {TALOS_TOL:g} for matched/wqp):")  # fmt: skip
    for key, rows in r["equality"].items():
        for row in rows:
            fz = ", ".join(f"{f.split('_')[0]} {x:.1f}" for f, x in row["tsid_fz"].items())
            tag = "" if key == "matched/wqp" else "  (information)"
            print(f"  {key:<13} {row['state']:<28} qdd {row['qdd']:.1e}  tau {row['tau']:.1e}"
                  f"  forces {row['forces']:.1e}  (TSID f_z: {fz} N, "
                  f"{row['tsid_unloaded_corners']} corners unloaded){tag}")  # fmt: skip
    verdict = "PASSED" if r["check_passed"] else "FAILED"
    print(
        f"equality check {verdict}: matched/wqp worst {r['check_worst']:.1e} "
        f"(tolerance {TALOS_TOL:g})"
    )


def inner_talos(states_path: str | Path, reply_fd: int) -> None:
    """The TSID side of the Talos comparison (TSID venv, no wbc import): builds one
    formulation per configuration, replies "ready" with its model check, then serves
    the driver's commands ({"cmd": "time", "config", "n"}, {"cmd": "check"},
    {"cmd": "quit"}) one JSON line each."""
    from importlib.metadata import version

    import pinocchio as pin
    import tsid.tsid_pywrap as tsid

    st = load_states(states_path)
    model = pin.buildModelFromUrdf(str(st["urdf"]), pin.JointModelFreeFlyer())
    model.armature[:] = st["armature"]  # example-robot-data's rotor parameters (SRDF)
    soles = [str(f) for f in st["soles"]]
    t = TALOS
    forms = {}
    keep: list[Any] = []  # TSID's formulation holds its tasks and contacts by reference
    for config in TALOS_CONFIGS:
        robot = tsid.RobotWrapper(model, tsid.FLOATING_BASE_SYSTEM, False)
        form = tsid.InverseDynamicsFormulationAccForce(config, robot, False)
        form.computeProblemData(0.0, st["q_check"][0], st["v_check"][0])
        data = form.data()
        for f in soles:
            contact = tsid.Contact6d(f, robot, f, np.asarray(st["points"]).T.copy(),
                                     np.array([0.0, 0.0, 1.0]), t["mu"], t["f_min"],
                                     t["f_max"])  # fmt: skip
            contact.setKp(np.zeros(6))
            contact.setKd(np.zeros(6))
            contact.setReference(robot.framePosition(data, model.getFrameId(f)))
            form.addRigidContact(contact, TALOS_TSID_FORCE_WEIGHT[config], 1.0, 0)
            keep.append(contact)
        com = tsid.TaskComEquality("com", robot)
        com.setKp(t["com_kp"] * np.ones(3))
        com.setKd(t["com_kd"] * np.ones(3))
        posture = tsid.TaskJointPosture("posture", robot)
        posture.setKp(t["posture_kp"] * np.ones(robot.na))
        posture.setKd(t["posture_kd"] * np.ones(robot.na))
        posture.setReference(_sample(tsid, st["posture_ref"]))
        bounds = tsid.TaskActuationBounds("actuation", robot)
        bounds.setBounds(-st["effort"], st["effort"])
        form.addMotionTask(com, t["com_weight"], 1, 0.0)
        form.addMotionTask(posture, t["posture_weight"], 1, 0.0)
        form.addActuationTask(bounds, 1.0, 0, 0.0)
        solver = tsid.SolverHQuadProgFast("qp")
        solver.resize(form.nVar, form.nEq, form.nIn)
        forms[config] = (robot, form, com, solver)
        keep += [posture, bounds]
    out = os.fdopen(reply_fd, "w")

    def reply(obj: dict[str, Any]) -> None:
        out.write(json.dumps(obj) + "\n")
        out.flush()

    qs = [np.array(x) for x in st["q_time"]]
    vs = [np.array(x) for x in st["v_time"]]
    com_time = _sample(tsid, st["com_time"])
    for _robot, _form, com, _solver in forms.values():
        com.setReference(com_time)
    index = dict.fromkeys(TALOS_CONFIGS, 0)
    stages: list[tuple[int, int, int]] = []
    _robot, form0, _com, _solver = forms["default"]
    reply({
        "ready": True, "model_check": talos_model_check(pin, model, st, soles),
        "sizes": {"nVar": form0.nVar, "nEq": form0.nEq, "nIn": form0.nIn},
        "versions": {"tsid": version("tsid"), "pinocchio": pin.__version__,
                     "numpy": np.__version__, "python": sys.version.split()[0]},
        "stages": {},
    })  # fmt: skip
    clock, thread = time.perf_counter_ns, time.thread_time_ns
    for line in sys.stdin:
        cmd = json.loads(line)
        if cmd["cmd"] == "quit":
            break
        if cmd["cmd"] == "time":
            config = cmd["config"]
            _robot, form, _com, solver = forms[config]
            ns, cpu, failures, n = [], [], 0, len(qs)
            enabled = gc.isenabled()
            gc.disable()
            try:
                for _ in range(int(cmd["n"])):
                    k = index[config] % n
                    index[config] += 1
                    c0, t0 = thread(), clock()
                    hqp = form.computeProblemData(0.0, qs[k], vs[k])
                    t1 = clock()
                    sol = solver.solve(hqp)
                    t2 = clock()
                    form.getActuatorForces(sol)
                    form.getAccelerations(sol)
                    form.getContactForces(sol)
                    t3, c1 = clock(), thread()
                    failures += sol.status != 0
                    ns.append(t3 - t0)
                    cpu.append(c1 - c0)
                    if config == "default":
                        stages.append((t1 - t0, t2 - t1, t3 - t2))
            finally:
                if enabled:
                    gc.enable()
            reply({"ns": ns, "cpu": cpu, "failures": failures})
        elif cmd["cmd"] == "check":
            res: dict[str, Any] = {}
            for config, (robot, form, com, solver) in forms.items():
                rows = []
                for q, v, c in zip(st["q_check"], st["v_check"], st["com_check"], strict=True):
                    com.setReference(_sample(tsid, c))
                    sol = solver.solve(form.computeProblemData(0.0, q, v))
                    data = form.data()
                    forces = {}
                    for f in soles:  # the corner forces from the sole frame to world axes
                        R = robot.framePosition(data, model.getFrameId(f)).rotation
                        local = np.asarray(form.getContactForce(f, sol)).reshape(4, 3)
                        forces[f] = (local @ R.T).ravel().tolist()
                    rows.append({"qdd": np.asarray(form.getAccelerations(sol)).tolist(),
                                 "tau": np.asarray(form.getActuatorForces(sol)).tolist(),
                                 "forces": forces, "status": int(sol.status)})  # fmt: skip
                com.setReference(com_time)
                res[config] = rows
            res["stages"] = {}
            if stages:
                med = np.median(np.asarray(stages, dtype=float), axis=0) / 1e3
                res["stages"] = dict(zip(TALOS_STAGES, map(float, med), strict=True))
            reply(res)
    out.close()


def _sample(tsid: Any, value: Any) -> Any:
    """A TrajectorySample of `value` at rest."""
    x = np.asarray(value, dtype=float)
    s = tsid.TrajectorySample(len(x))
    s.value(x)
    s.derivative(np.zeros(len(x)))
    s.second_derivative(np.zeros(len(x)))
    return s


def talos_model_check(pin: Any, model: Any, st: dict[str, np.ndarray], soles: list[str]
                      ) -> dict[str, Any]:  # fmt: skip
    """`model_check` of TSID's model (URDF + armature) at the check states, the soles'
    placements included."""
    frames = {f: st["oMf_soles"][:, i] for i, f in enumerate(soles)}
    return model_check(pin, model, st["q_check"], st["v_check"], st, frames)
