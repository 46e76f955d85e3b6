"""benchmarks/tsid_peer.py in the project's venv, without TSID: the state export and the
missing-TSID error. The end-to-end run needs the TSID venv (see the script's docstring);
it is skipped, with the reason shown, when that venv is absent."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wbc.apps.bench import biped_scenario
from wbc.sim import biped as B

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "tsid_peer.py"


def _load():
    spec = importlib.util.spec_from_file_location("tsid_peer", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


peer = _load()


@pytest.fixture(scope="module")
def scenario():
    return biped_scenario(n_states=8)


@pytest.fixture(scope="module")
def exported(scenario, tmp_path_factory):
    path = peer.export_states(tmp_path_factory.mktemp("tsid") / "states.npz", scenario)
    return peer.load_states(path)


def test_state_export_round_trips(scenario, exported):
    seq, targets = scenario.states["single"], scenario.targets["single"]
    assert exported["q"].shape == exported["v"].shape == (len(seq), 5)
    for k, ((q, v, contacts), tg) in enumerate(zip(seq, targets, strict=True)):
        assert contacts == ()
        np.testing.assert_array_equal(exported["q"][k], q)
        np.testing.assert_array_equal(exported["v"][k], v)
        for key, name in (("com", "com"), ("foot", "swing_foot"), ("trunk", "trunk")):
            target, target_vel = tg[name]
            np.testing.assert_array_equal(exported[f"{key}_target"][k], target)
            np.testing.assert_array_equal(exported[f"{key}_target_vel"][k], target_vel)
    np.testing.assert_array_equal(exported["posture_ref"], exported["q"].mean(axis=0))
    assert Path(str(exported["urdf"])).read_text() == B.to_urdf()


def test_tsid_references_encode_the_wbc_targets(scenario, exported):
    """CoM and foot references carry the (x, z) targets; the trunk's rotation has wbc's
    trunk angle and its angular velocity the angle's rate; the foot keeps its own
    orientation (so TSID's SE3 error on x, z is the plain position error)."""
    for k, (q, v, _) in enumerate(scenario.states["single"]):
        s = scenario.robot.update(q, v, ())
        np.testing.assert_array_equal(exported["com_ref"][k][[0, 2]], exported["com_target"][k])
        np.testing.assert_array_equal(exported["com_ref_vel"][k][[0, 2]],
                                      exported["com_target_vel"][k])  # fmt: skip
        foot = exported["foot_ref"][k]
        np.testing.assert_array_equal(foot[[0, 2], 3], exported["foot_target"][k])
        np.testing.assert_array_equal(foot[:3, :3], s.frame("swing_foot").rot)
        np.testing.assert_array_equal(exported["foot_ref_vel"][k][[0, 2]],
                                      exported["foot_target_vel"][k])  # fmt: skip
        R = exported["trunk_ref"][k][:3, :3]
        np.testing.assert_allclose(np.arctan2(R[2, 0], R[0, 0]), exported["trunk_target"][k],
                                   atol=1e-15)  # fmt: skip
        assert exported["trunk_ref_vel"][k][4] == -exported["trunk_target_vel"][k]
        np.testing.assert_array_equal(exported["M"][k], s.M)


def test_missing_tsid_python_is_typed_and_exits_2(tmp_path, capsys):
    missing = str(tmp_path / "no-venv" / "bin" / "python")
    with pytest.raises(peer.TsidUnavailable, match="pip install"):
        peer.check_tsid(missing)
    assert peer.main(["--tsid-python", missing, "--samples", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("tsid_peer: error:") and peer.INSTALL in err[0]


def test_python_without_tsid_is_typed(capsys, monkeypatch):
    """The project's python exists but has no tsid: the same error, from the env var."""
    monkeypatch.setenv(peer.ENV_TSID_PYTHON, sys.executable)
    assert peer.tsid_python() == sys.executable
    with pytest.raises(peer.TsidUnavailable, match="cannot import tsid"):
        peer.check_tsid(sys.executable)
    assert peer.main(["--samples", "1"]) == 2
    assert "cannot import tsid" in capsys.readouterr().err


def test_inner_without_tsid_exits_with_its_code(exported, tmp_path):
    """The --inner side run under a python without tsid maps to TsidUnavailable."""
    path = tmp_path / "s.npz"
    np.savez(path, **exported)
    with pytest.raises(peer.TsidUnavailable):
        peer.run_tsid(sys.executable, path, 1, 0)


def test_end_to_end_with_the_tsid_venv():
    python = peer.tsid_python()
    try:
        peer.check_tsid(python)
    except peer.TsidUnavailable as exc:
        pytest.skip(f"no TSID venv: {exc}")
    r = subprocess.run(
        [sys.executable, str(SCRIPT), "--samples", "5", "--solvers", "fl", "wqp", "--json"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    out = json.loads(r.stdout)
    assert out["tsid"]["failures"] == 0
    assert out["tsid"]["model_check"]["masses_equal"]
    assert max(out["tsid"]["model_check"][k] for k in ("M", "h", "com", "frames")) < 1e-12
    assert out["spec_check"]["rel_diff_tsid_numpy_ls"] < 1e-9
    assert set(out["wbc"]["solvers"]) == {"fl", "wqp"}
