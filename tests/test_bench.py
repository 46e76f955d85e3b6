"""Tests of `wbc bench` (JSON shape only, tiny sample counts), its library `wbc.apps.bench`
and the compare example."""

from __future__ import annotations

import argparse
import json
import runpy
import warnings
from pathlib import Path

import numpy as np
import pytest

from wbc.apps import bench as timing
from wbc.cli import COMMANDS
from wbc.commands import bench
from wbc.solvers import get_solver

ROOT = Path(__file__).resolve().parents[1]


def run_bench(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    parser = argparse.ArgumentParser()
    bench.configure(parser)
    assert bench.run(parser.parse_args(list(argv))) == 0
    return capsys.readouterr().out


def test_registered_in_the_cli() -> None:
    assert COMMANDS["bench"] == "wbc.commands.bench"


def test_json_shape(capsys: pytest.CaptureFixture[str]) -> None:
    out = json.loads(run_bench(capsys, "--samples", "3", "--no-sim", "--json"))
    assert set(out["solvers"]) == {"fl", "nullspace", "wqp", "hqp"}
    for r in out["solvers"].values():
        assert 0 < r["median_us"] <= r["p90_us"] <= r["p99_us"] <= r["max_us"]
        assert set(r["phases"]) == {"single", "double"}
        assert all(p["failures"] == 0 for p in r["phases"].values())
    for key in ("cpu", "cores", "python", "numpy", "pinocchio", "proxsuite"):
        assert key in out["machine"]
    assert out["model_update"]["median_us"] > 0
    assert 0 < out["set_targets"]["median_us"] <= out["set_targets"]["max_us"]
    floor = out["floor"]["fl_single_fused"]
    assert 0 < floor["median_us"] <= floor["p90_us"]
    assert "skipped" in out["simulator"] and "skipped" in out["walk"]


def test_stages_split_the_step(capsys: pytest.CaptureFixture[str]) -> None:
    out = json.loads(run_bench(capsys, "--samples", "3", "--no-sim", "--stages", "--json"))
    stages = out["stages"]
    assert set(stages) == {"fl", "nullspace", "wqp", "hqp"}
    for name, phases in stages.items():
        assert set(phases) == {"single", "double"}
        for st in phases.values():
            assert set(st) == set(timing.STAGES)
            assert st["update"] > 0 and st["tasks"] > 0
            # only the QP solvers call a backend
            assert (st["backend"] > 0) == (name in ("wqp", "hqp"))
    table = run_bench(capsys, "--samples", "2", "--no-sim", "--stages", "--solvers", "wqp")
    assert "backend" in table and "stages of a step" in table


def test_the_laws_time_the_constrained_stacks_without_a_warning() -> None:
    """The bench gives fl and nullspace the QPs' stacks, constraints included: by design,
    so their ConstraintIgnoredWarning stays out of the bench's output."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for run in (timing.time_solvers, timing.time_stages):
            scenario = timing.biped_scenario(n_states=4)  # stacks not warned about yet
            assert scenario.stacks["single"].constraints
            run(scenario, ["fl", "nullspace"], samples=2)


@pytest.mark.filterwarnings("ignore::wbc.exceptions.ConstraintIgnoredWarning")
def test_fused_floor_step_equals_fl() -> None:
    """The hand-written floor step computes what `fl` computes, at every state."""
    scenario = timing.biped_scenario(n_states=8)
    step, fl = timing.fused_fl_single(scenario), get_solver("fl")
    stack = scenario.stacks["single"]
    for i, (q, v, contacts) in enumerate(scenario.states["single"]):
        scenario.set_targets("single", i)
        tau = fl.solve(stack, scenario.robot.update(q, v, contacts)).tau
        np.testing.assert_allclose(step(q, v), tau, rtol=1e-12, atol=1e-9)
    # it reads the targets at call time
    scenario.set_targets("single", 0)
    before = step(*scenario.states["single"][1][:2])
    scenario.set_targets("single", 1)
    assert np.abs(step(*scenario.states["single"][1][:2]) - before).max() > 1.0


def test_walk_real_time_factor(capsys: pytest.CaptureFixture[str]) -> None:
    lines: list[str] = []
    out = timing.walk_rtf(["fl"], 0.02, lines.append)
    assert out["fl"]["rtf"] > 0 and out["fl"]["outcome"] == "ok"
    assert out["fl"]["sim_time"] == pytest.approx(0.02, abs=2e-4)
    assert lines == [f"fl: real-time factor {out['fl']['rtf']:.3f}"]


def test_progress_goes_to_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    bench.configure(parser)
    assert bench.run(parser.parse_args(["--samples", "2", "--no-sim", "--json"])) == 0
    captured = capsys.readouterr()
    json.loads(captured.out)  # stdout is the JSON alone
    assert "[bench] timing fl, nullspace, wqp, hqp" in captured.err
    assert "[bench] done" in captured.err


def test_table_and_solver_selection(capsys: pytest.CaptureFixture[str]) -> None:
    out = run_bench(capsys, "--samples", "2", "--no-sim", "--solvers", "fl")
    assert "fl" in out and "wqp" not in out
    from wbc.exceptions import UnknownNameError

    with pytest.raises(UnknownNameError, match="nullspace"):
        run_bench(capsys, "--samples", "2", "--no-sim", "--solvers", "lqr")


def test_compare_solvers_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    module = runpy.run_path(str(ROOT / "examples" / "compare_solvers.py"))
    assert module["main"](["--states", "1", "--limit", "30"]) == 0
    out = capsys.readouterr().out
    assert "single support" in out and "double support" in out and "hqp/proxqp" in out
    assert "failed" not in out


def test_simulator_benchmark_splits_the_plant_from_its_controller() -> None:
    """The plant's own real-time factor is the simulated time over the wall time the
    controller did not take; the stepping scenario strikes the ground and takes off."""
    from wbc.sim.bench import simulator_benchmark

    out = simulator_benchmark(0.6)
    assert out["control_period"] == 1e-4
    for key in ("hold", "stepping"):
        r = out[key]
        assert r["outcome"] == "OK" and r["control_periods"] == 6000
        plant_wall = r["wall_seconds"] * r["plant_us_per_period"] / r["us_per_period"]
        assert r["plant_real_time_factor"] == pytest.approx(r["sim_seconds"] / plant_wall)
        assert r["plant_real_time_factor"] > r["real_time_factor"] > 0
        np.testing.assert_allclose(
            r["us_per_period"], r["controller_us_per_period"] + r["plant_us_per_period"]
        )
    assert out["stepping"]["impacts"] >= 1 and out["stepping"]["takeoffs"] >= 1
    assert out["hold"]["impacts"] == 0
