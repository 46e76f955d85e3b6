"""The repository's scripts (examples, benchmarks, the fixtures' recorders) as modules.

They are files, not packages: a test loads one by its path under the repository root.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def load(relative: str, register: bool = False) -> ModuleType:
    """The script at ROOT / `relative` (e.g. "examples/live_viser.py"), executed as a
    module named after its file; `register`: also as ``sys.modules[name]`` (for a script
    that another one imports by name)."""
    path = ROOT / relative
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    if register:
        sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def arrays(path: Path) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` file at `path` (a fixture), read into memory."""
    with np.load(path) as f:
        return {k: f[k] for k in f.files}
