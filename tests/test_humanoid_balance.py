"""Tests of examples/humanoid_balance.py, run as a user runs it (``--json``, a subprocess):
Talos shifts its CoM 5 cm sideways on its soles with wqp and hqp (a 1 s run: the shift in
0.75 s, faster than the default's 1.5 s) and the plant's contact wrenches stay
physically possible; fl and nullspace refuse the floating base with their typed error;
bad options exit 2."""

from __future__ import annotations

import functools
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "humanoid_balance.py"
KEYS = {
    "com_error", "max_foot_drift", "max_dynamics_residual", "max_friction_ratio",
    "max_cop_ratio", "force_split", "median_tick_us", "outcome",
}  # fmt: skip
SOLES = ("left_sole_link", "right_sole_link")
#: the controller's soles are this fraction of the plant's (the example's SOLE_MARGIN)
SOLE_MARGIN = 0.9


def _no_nan(name: str) -> float:
    raise AssertionError(f"the JSON holds {name}")


@functools.cache
def balance(*args: str) -> tuple[int, dict]:
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), "--json", *args],
        capture_output=True,
        text=True,
        timeout=180,
        check=False,
    )
    assert proc.returncode in (0, 1), proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, proc.stdout  # one JSON object
    return proc.returncode, json.loads(lines[0], parse_constant=_no_nan)


@pytest.mark.parametrize("solver", ["wqp", "hqp"])
def test_the_com_shifts_and_the_feet_hold(solver: str) -> None:
    """1 s: the CoM ends within 1 mm of its target 5 cm away, the soles stay welded
    (< 10 um), the plant's wrenches stay inside the cones and the soles (the controller
    keeps the CoP on its 0.9 x sole), both feet carry the robot at the start about
    equally and the left foot (the CoM's side) more at the end, the dynamics hold."""
    code, out = balance("--robot", "talos", "--solver", solver, "--duration", "1")
    assert KEYS <= set(out) and out["outcome"] == "ok" and code == 0, out
    assert out["steps"] == 1000 and out["median_tick_us"] > 0.0 and out["warnings"] == []
    assert out["com_shift"] == [0.0, 0.05, 0.0]
    assert out["com_error"] < 1e-3 < 0.05 / 10
    assert out["max_foot_drift"] < 1e-5 and out["max_foot_rotation"] < 1e-4
    assert 0.0 < out["max_friction_ratio"] < 1.0
    assert 0.5 < out["max_cop_ratio"] <= SOLE_MARGIN + 1e-3 < 1.0
    assert out["max_dynamics_residual"] < 1e-12  # of m g, at the plant
    assert out["max_controller_residual"] < 1e-12  # of m g, the solution's own
    assert out["max_force_mismatch"] < 0.1  # [N], planned vs realized
    assert 0.0 < out["max_torque_ratio"] <= 1.0 + 1e-9
    start, end, weight = out["force_split"], out["force_split_end"], out["weight"]
    assert set(start) == set(end) == set(SOLES)
    assert all(0.4 * weight < start[s] < 0.6 * weight for s in SOLES), start
    assert sum(start.values()) == pytest.approx(weight, rel=1e-3)  # at rest
    assert sum(end.values()) == pytest.approx(weight, rel=1e-2)  # nearly at rest
    assert end["left_sole_link"] > end["right_sole_link"] + 0.1 * weight, end
    assert min(end.values()) > 20.0 - 1e-6  # NormalForce(20): both feet loaded


@pytest.mark.parametrize("solver", ["fl", "nullspace"])
def test_solvers_that_need_full_actuation_report_their_error(solver: str) -> None:
    """fl and nullspace refuse the floating base (na = 32 < nv = 38): the outcome is
    their error, exit status 1, no step and no figure of the plant (null, not NaN)."""
    code, out = balance("--robot", "talos", "--solver", solver, "--duration", "0.1")
    assert code == 1 and out["outcome"] == (
        f"InvalidParameterError: {solver} needs full actuation (na = nv = 38), got na = 32"
    )
    assert out["steps"] == 0 and out["median_tick_us"] is None
    assert out["force_split"] is None and out["max_cop_ratio"] is None
    assert out["com_error"] == pytest.approx(0.05)  # it never moved


def test_the_text_output_shows_an_error_without_figures() -> None:
    """Without --json: one line per figure, "-" for those of the plant that never
    stepped, the error as the last line, exit status 1."""
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), "--solver", "fl", "--duration", "0.1"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    lines = [line.strip() for line in proc.stdout.strip().splitlines()]
    assert proc.returncode == 1 and lines[0].startswith("talos / fl: the CoM moved 0.05 m")
    assert "max CoP ratio          -" in lines
    assert lines[-1].split() == ["outcome", "InvalidParameterError:", "fl", "needs", "full",
                                 "actuation", "(na", "=", "nv", "=", "38),", "got", "na",
                                 "=", "32"]  # fmt: skip


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--robot", "ur5"), "invalid choice: 'ur5'"),
        (("--solver", "qp"), "invalid choice: 'qp'"),
        (("--duration", "0"), "--duration must be in"),
    ],
)
def test_bad_options_exit_2_with_one_line(args: tuple[str, ...], message: str) -> None:
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2 and message in proc.stderr.splitlines()[-1]
