"""benchmarks/tsid_peer.py in the project's venv, without TSID: the state export and the
missing-TSID error. The end-to-end run needs the TSID venv (see the script's docstring);
it is skipped, with the reason shown, when that venv is absent."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scripts

from wbc.apps.bench import biped_scenario
from wbc.sim import biped as B

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "tsid_peer.py"


def _load():
    return scripts.load("benchmarks/tsid_peer.py", register=True)  # tsid_talos imports it


peer = _load()
tt = peer.talos_module()  # benchmarks/tsid_talos.py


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


# ------------------------------------------------------------------ --robot talos


@pytest.fixture(scope="module")
def talos():
    return tt.talos_robot()


@pytest.fixture(scope="module")
def talos_exported(talos, tmp_path_factory):
    path = tt.export_talos(tmp_path_factory.mktemp("tsid") / "talos.npz", talos, 6)
    return peer.load_states(path)


def test_talos_export_holds_the_states_and_settings(talos, talos_exported):
    st = talos_exported
    qs, vs = tt.talos_sway(talos, 6)
    np.testing.assert_array_equal(st["q_time"], qs)
    np.testing.assert_array_equal(st["v_time"], vs)
    assert st["q_check"].shape == (2, 39) and st["v_check"].shape == (2, 38)
    assert list(st["soles"]) == ["left_sole_link", "right_sole_link"]
    np.testing.assert_array_equal(st["points"], talos.contacts["left_sole_link"].points)
    np.testing.assert_array_equal(st["effort"], talos.model.effortLimit[6:])
    np.testing.assert_array_equal(st["armature"], talos.model.armature)
    assert Path(str(st["urdf"])).name == "talos_reduced.urdf"
    for sole in talos.contacts.values():  # the problem's contact settings
        assert (sole.mu, sole.f_min, sole.f_max) == tuple(
            tt.TALOS[k] for k in ("mu", "f_min", "f_max")
        )


def test_talos_check_states_have_level_soles_at_rest_and_a_light_foot(talos, talos_exported):
    """Both check states: soles world-aligned and still (so TSID's 6-D rigid contact and
    its pyramid in the sole frame are wbc's corner rows and world pyramid); in the
    second the left sole carries ~1/10 of the weight, some corners unloaded."""
    st = talos_exported
    for q, v in zip(st["q_check"], st["v_check"], strict=True):
        s = talos.update(q, v)
        assert np.abs(v[:6]).max() == 0.0 and np.abs(v).max() > 0.0
        for f in st["soles"]:
            np.testing.assert_allclose(s.frame(str(f)).rot, np.eye(3), rtol=0, atol=1e-14)
            assert np.abs(s.frame(str(f)).vel).max() < 1e-14
    wqp = tt.talos_wbc_solutions(talos, st, "matched", "wqp")
    left, right = (wqp[1]["forces"][f][2::3] for f in st["soles"])
    assert 0.05 < left.sum() / (left.sum() + right.sum()) < 0.15
    assert np.sum(left < 1e-6) >= 1
    assert all(r["violation"] < 1e-9 for r in wqp)


def test_talos_model_check_of_the_urdf_with_the_armature(talos_exported):
    """The TSID side's model (URDF + free flyer + armature) in wbc's pinocchio: the
    same M, h, CoM and soles as wbc's model."""
    import pinocchio as pin

    st = talos_exported
    model = pin.buildModelFromUrdf(str(st["urdf"]), pin.JointModelFreeFlyer())
    model.armature[:] = st["armature"]
    check = tt.talos_model_check(pin, model, st, [str(f) for f in st["soles"]])
    assert check["masses_equal"]
    assert max(check[k] for k in ("M", "h", "com", "frames")) < 1e-12


def test_talos_missing_tsid_exits_2(tmp_path, capsys):
    missing = str(tmp_path / "no-venv" / "bin" / "python")
    assert peer.main(["--robot", "talos", "--tsid-python", missing, "--samples", "1"]) == 2
    assert capsys.readouterr().err.strip().startswith("tsid_peer: error:")


def test_talos_server_without_tsid_is_typed(talos_exported, tmp_path):
    path = tmp_path / "t.npz"
    np.savez(path, **talos_exported)
    with pytest.raises(peer.TsidUnavailable):
        tt.TsidServer(sys.executable, path)


def test_talos_failed_equality_check_exits_1(monkeypatch, capsys):
    def failing(*_args, **_kwargs):
        return {"check_passed": False, "check_worst": 3e-4}

    monkeypatch.setattr(tt, "measure_talos", failing)
    assert peer.main(["--robot", "talos", "--json"]) == 1
    assert "equality check failed" in capsys.readouterr().err


def test_talos_end_to_end_with_the_tsid_venv():
    python = peer.tsid_python()
    try:
        peer.check_tsid(python)
    except peer.TsidUnavailable as exc:
        pytest.skip(f"no TSID venv: {exc}")
    cmd = [sys.executable, str(SCRIPT), "--robot", "talos", "--samples", "20", "--rounds", "2",
           "--json"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["check_passed"] and out["check_worst"] <= tt.TALOS_TOL
    mc = out["tsid"]["model_check"]
    assert mc["masses_equal"] and max(mc[k] for k in ("M", "h", "com", "frames")) < 1e-12
    assert set(out["timing"]) == {f"{c}/{n}" for c in tt.TALOS_CONFIGS
                                  for n in ("tsid", *tt.TALOS_SOLVERS)}  # fmt: skip
    assert all(t["failures"] == 0 for t in out["timing"].values())
    assert out["samples_per_series"] == 20
    light = out["equality"]["matched/wqp"][1]
    assert light["tsid_fz"]["left_sole_link"] < 0.15 * light["tsid_fz"]["right_sole_link"]
