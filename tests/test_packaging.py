"""The built wheel installs and imports the same way as the editable install.

The wheel is installed without dependencies into a fresh venv that sees this
environment's third-party packages through a .pth file, so the test checks the
wheel's own layout (``tasks/`` -> ``wbc.tasks``, ``sim/`` -> ``wbc.sim``, the URDF
package data, the console script) without downloading anything. The dependency
bounds themselves are exercised by `.ci/run`, which installs the project into a
fresh venv from the package index (the test extra includes the robots extra, so
example-robot-data's loaders are installed and imported there: tests/test_robots.py).
"""

from __future__ import annotations

import os
import site
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--no-isolation", "-o", str(tmp), str(ROOT)],
        check=True,
        capture_output=True,
    )
    wheels = list(tmp.glob("wbc-*.whl"))
    assert len(wheels) == 1, wheels
    env_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    subprocess.run(
        [str(py), "-m", "pip", "install", "-q", "--no-deps", str(wheels[0])],
        check=True,
        capture_output=True,
    )
    # third-party packages of this environment, but not the editable wbc
    purelib = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    # addsitedir (not a bare path) so that nested .pth files run too: pinocchio's
    # cmeel wheels put their modules on sys.path that way
    here = sorted({sysconfig.get_paths()["purelib"], *site.getsitepackages()})
    Path(purelib, "zz_deps.pth").write_text(
        "".join(f"import site; site.addsitedir({d!r})\n" for d in here)
    )
    return env_dir


def _run(env_dir: Path, code: str) -> str:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [str(env_dir / "bin" / "python"), "-c", code],
        check=True,
        capture_output=True,
        text=True,
        cwd=str(env_dir),
        env=env,
    )
    return out.stdout


def test_wheel_imports_the_installed_copy(wheel_env: Path) -> None:
    out = _run(
        wheel_env,
        "import wbc, wbc.sim, wbc.tasks, wbc.sim.slip, wbc.sim.biped, wbc.robots, pinocchio; "
        "print(wbc.__file__); print(wbc.sim.__file__); print(wbc.tasks.__file__); "
        "print(wbc.robots.__file__)",
    )
    for line in out.split():
        assert str(wheel_env) in line, f"{line} is not inside the wheel's venv"
        assert str(ROOT) not in line


def test_wheel_ships_the_urdf(wheel_env: Path) -> None:
    out = _run(
        wheel_env,
        "import importlib.resources as r; "
        "print(r.files('wbc.sim').joinpath('data/biped5.urdf').is_file())",
    )
    assert out.strip() == "True"


def test_wheel_declares_the_robots_extra(wheel_env: Path) -> None:
    """The robots extra names the loaders (example-robot-data >= 6 alone has no Python
    module), bounded; the test extra pulls it in."""
    (meta,) = wheel_env.glob("lib/python*/site-packages/wbc-*.dist-info/METADATA")
    lines = meta.read_text().splitlines()
    assert "Provides-Extra: robots" in lines
    requires = [x.removeprefix("Requires-Dist: ") for x in lines if x.startswith("Requires-Dist")]
    robots = [r for r in requires if r.endswith('extra == "robots"')]
    assert len(robots) == 1 and robots[0].startswith("example-robot-data-loaders")
    assert "<6" in robots[0] and ">=5" in robots[0]
    assert any(r.startswith("wbc[robots]") and r.endswith('extra == "test"') for r in requires)


def test_wheel_console_script(wheel_env: Path) -> None:
    script = wheel_env / "bin" / "wbc"
    assert script.exists()
    out = subprocess.run([str(script), "--help"], check=True, capture_output=True, text=True)
    assert "slip" in out.stdout


def test_readme_python_examples_run(capsys: pytest.CaptureFixture[str]) -> None:
    """Every ```python block of the README runs, in order, in one namespace."""
    import re

    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert len(blocks) >= 2
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), namespace)
    printed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert printed == ["wqp", "hqp", "nullspace"]
    assert namespace["stack"].task("swing_foot").clearance == 0.05
