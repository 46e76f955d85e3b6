"""Tests of examples/arm_reach.py, run as a user runs it (``--json``, a subprocess):
short reaches with the QP solvers on the UR5 and the Panda, the limits held when they
bind (and exceeded by fl, which ignores them, with its warning), a solver's error
reported, and bad options."""

from __future__ import annotations

import functools
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
KEYS = {"position_error", "orientation_error", "max_torque_ratio", "median_tick_us", "outcome"}
#: the reach's size (the example's targets: 0.25-0.35 m, 0.4-0.8 rad)
DISTANCE, ANGLE = (0.25, 0.35), (0.4, 0.8)


@functools.cache
def arm_reach(*args: str) -> dict:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "arm_reach.py"), "--json", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode in (0, 1), proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, proc.stdout  # one JSON object
    return json.loads(lines[0])


@pytest.mark.parametrize(("robot", "solver"), [("ur5", "wqp"), ("panda", "hqp")])
def test_a_short_reach_gets_there_within_the_limits(robot: str, solver: str) -> None:
    """0.5 s instead of 2: the errors fall from the target's 0.3 m and 0.6 rad to below
    1 cm and 0.01 rad; the torques and joints stay within their limits."""
    out = arm_reach("--robot", robot, "--solver", solver, "--duration", "0.5")
    assert KEYS <= set(out) and out["outcome"] == "ok", out
    assert DISTANCE[0] <= out["target_distance"] <= DISTANCE[1]
    assert ANGLE[0] <= out["target_angle"] <= ANGLE[1]
    assert out["position_error"] < 0.01 < out["target_distance"] / 10
    assert out["orientation_error"] < 0.01 < out["target_angle"] / 10
    assert 0.0 < out["max_torque_ratio"] <= 1.0 + 1e-9
    assert out["joint_limit_margin"] >= -1e-9
    assert out["steps"] == 500 and out["median_tick_us"] > 0.0
    assert out["warnings"] == []


def test_binding_torque_limits_hold_in_wqp_and_not_in_fl() -> None:
    """With the UR5's limits scaled to 0.25 the reach needs more torque than allowed:
    wqp keeps |tau| <= limit exactly (and misses the target), fl ignores the limit,
    warns and exceeds it."""
    held = arm_reach("--robot", "ur5", "--solver", "wqp", "--duration", "0.5",
                     "--effort-scale", "0.25")  # fmt: skip
    ignored = arm_reach("--robot", "ur5", "--solver", "fl", "--duration", "0.5",
                        "--effort-scale", "0.25")  # fmt: skip
    assert held["outcome"] == ignored["outcome"] == "ok"
    assert 1.0 - 1e-6 <= held["max_torque_ratio"] <= 1.0 + 1e-9  # it binds, and holds
    assert ignored["max_torque_ratio"] > 1.1
    assert held["position_error"] > 10 * ignored["position_error"]
    assert any("fl cannot enforce constraints" in w and "torque_limit" in w
               for w in ignored["warnings"])  # fmt: skip


def test_a_solver_that_does_not_apply_reports_its_error() -> None:
    """fl on the 9-DoF Panda: the pose task alone is not square; the run says so (exit
    status 1) instead of a result."""
    out = arm_reach("--robot", "panda", "--solver", "fl", "--duration", "0.1")
    assert (
        out["outcome"]
        == "SingularStackError: fl needs a square stack: reach (6) = 6 rows for nv = 9"
    )
    assert out["steps"] == 0 and out["median_tick_us"] is None


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--duration", "-1"), "--duration must be in"),
        (("--solver", "qp"), "invalid choice: 'qp'"),
    ],
)
def test_bad_options_exit_2_with_one_line(args: tuple[str, ...], message: str) -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "arm_reach.py"), *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2 and message in proc.stderr.splitlines()[-1]
