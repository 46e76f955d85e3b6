"""Tests of `wbc slip` (wbc/commands/slip.py) and the example examples/slip_limit_cycle.py."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest
import scripts

from wbc.cli import main

FP_KEYS = {
    "z",
    "theta",
    "eigenvalues",
    "stable",
    "step_length",
    "step_time",
    "double_support_time",
    "speed_vlo",
    "mean_speed",
    "z_min",
    "z_max",
    "peak_grf_leg",
    "peak_grf_total",
}
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def table_1_json():
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["slip", "--json"]) == 0
    return out.getvalue()


def test_json_is_one_object_with_the_keys(table_1_json):
    obj = json.loads(table_1_json)
    assert set(obj) == {"params", "fixed_points"}
    assert obj["params"] == {
        "m": 80.0,
        "alpha": 1.2,
        "l0": 1.0,
        "k": 15696.0,
        "E": 824.0,
        "g": 9.81,
    }
    assert len(obj["fixed_points"]) == 2
    for fp in obj["fixed_points"]:
        assert set(fp) == FP_KEYS
        assert len(fp["eigenvalues"]) == 2 and all(len(e) == 2 for e in fp["eigenvalues"])
        assert isinstance(fp["stable"], bool)
    sym = next(fp for fp in obj["fixed_points"] if abs(fp["theta"]) < 1e-9)
    assert sym["stable"] and sym["z"] == pytest.approx(0.979000857, abs=1e-8)
    assert max(abs(complex(*e)) for e in sym["eigenvalues"]) < 1.0


def test_text_table_and_overrides(capsys):
    assert main(["slip", "--alpha", "1.25", "--energy", "830", "--grid", "8", "13"]) == 0
    out = capsys.readouterr().out
    assert "alpha=1.25 rad" in out and "E=830 J" in out
    assert "stable" in out and "peak GRF total [N]" in out and "eigenvalue 1" in out


@pytest.mark.parametrize(
    ("argv", "text"),
    [
        (["--k", "-1"], "-1"),
        (["--alpha", "2"], "'2'"),
        (["--energy", "700"], "700"),
        (["--k", "abc"], "abc"),
        (["--grid", "0", "5"], "NZ"),
        (["--map", "--map-alpha", "1.1", "1.2", "2.5"], "2.5"),
    ],
)
def test_bad_values_exit_2_with_one_line(capsys, argv, text):
    assert main(["slip", *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wbc slip: error:") and text in lines[0]


def test_plot_writes_pngs(tmp_path, capsys):
    assert main(["slip", "--grid", "8", "13", "--steps", "3", "--plot", str(tmp_path)]) == 0
    names = {"slip_com_path.png", "slip_grf.png", "slip_poincare.png"}
    assert {p.name for p in tmp_path.iterdir()} == names
    for name in names:
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000
    assert "wrote" in capsys.readouterr().err


def test_map_json_text_and_figure(tmp_path, capsys):
    argv = ["slip", "--grid", "8", "13", "--map", "--map-alpha", "1.2", "1.25", "2"]
    argv += ["--map-energy", "700", "824", "2", "--plot", str(tmp_path)]
    assert main([*argv, "--json"]) == 0
    captured = capsys.readouterr()
    gm = json.loads(captured.out)["gait_map"]
    assert gm["alphas"] == [1.2, 1.25] and gm["energies"] == [700.0, 824.0]
    assert gm["n_fixed"][0][0][0] == 0 and gm["speed"][0][0][0] is None
    assert gm["stable"][0][0][1] is True
    assert captured.err.count("gait map row") == 2
    assert (tmp_path / "slip_gait_map.png").read_bytes().startswith(PNG)


def test_console_script_smoke():
    script = Path(sys.executable).with_name("wbc")
    proc = subprocess.run(
        [str(script), "slip", "--json", "--grid", "6", "9"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert json.loads(proc.stdout)["fixed_points"]


def test_example_runs(tmp_path, capsys):
    module = scripts.load("examples/slip_limit_cycle.py")
    assert module.main(["--steps", "2", "--plot", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "stable" in out and "energy control" in out
    assert (tmp_path / "slip_grf.png").exists()
