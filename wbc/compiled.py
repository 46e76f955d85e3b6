"""Compiled per-tick kernels: numba with wbc's options, cached on disk, one notice.

Every kernel of wbc is a numba function with an explicit signature, decorated by
`jit`, so it compiles (or loads from the on-disk cache) when its module is imported,
never in the middle of a control loop. `load()` imports every kernel module at once
and, when the cache is cold, says so in one line on stderr with the time it took
(set ``WBC_QUIET_COMPILE=1`` to silence it). ``import wbc`` imports no kernel.

The cache folder is ``$WBC_KERNEL_CACHE``, else ``$NUMBA_CACHE_DIR/wbc``, else
``~/.cache/wbc``, with one subfolder per digest of every kernel source and the numba
version: numba's own cache checks only the file that defines a kernel, so a changed
helper in another kernel module would otherwise run stale machine code.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import os
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

#: modules holding kernels, loaded together by `load` (core first)
KERNEL_MODULES = (
    "wbc.kernels.memory",
    "wbc.kernels.lie",
    "wbc.kernels.state",
    "wbc.kernels.linalg",
    "wbc.kernels.contacts",
    "wbc.kernels.rows",
    "wbc.kernels.fl",
    "wbc.kernels.nullspace",
    "wbc.kernels.qp_cost",
    "wbc.kernels.qp_tick",
    "wbc.kernels.qp",
    "wbc.kernels.limits",
    "wbc.tasks.kernels",
    "wbc.tasks.paper_kernels",
    "wbc.tasks.walking_kernels",
    "wbc.sim.chain_kernels",
    "wbc.sim.plant_kernels",
)
_loaded = False


def _sources() -> list[Path]:
    here = Path(__file__).resolve().parent
    files = sorted((here / "kernels").glob("*.py"))
    pkg = here.parent
    # the installed layout (wbc/tasks, wbc/sim) and the source layout (tasks/, sim/)
    for sub in ("tasks", "sim"):
        for base in (here / sub, pkg / sub):
            # the kernels and the constants they freeze into machine code (kinds.py)
            files += sorted([*base.glob("*kernels.py"), *base.glob("kinds.py")])
    return files


def _digest() -> str:
    import numba

    h = hashlib.sha256(numba.__version__.encode())
    for path in _sources():
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """The kernel cache folder of this wbc source (module docstring)."""
    base = os.environ.get("WBC_KERNEL_CACHE")
    if base is None:
        numba_dir = os.environ.get("NUMBA_CACHE_DIR")
        base = Path(numba_dir) / "wbc" if numba_dir else Path.home() / ".cache" / "wbc"
    return Path(base) / f"kernels-{_DIGEST}"


_DIGEST = ""


@contextlib.contextmanager
def _numba_cache() -> Iterator[None]:
    """numba's cache folder set to `cache_dir()` while a kernel is compiled or loaded."""
    import numba

    global _DIGEST
    if not _DIGEST:
        _DIGEST = _digest()
    old = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(cache_dir())
    try:
        yield
    finally:
        numba.config.CACHE_DIR = old


def jit(signature: str | list) -> Callable[[Callable], Callable]:
    """numba ``njit`` with wbc's options: explicit signature(s) (compiled at import),
    on-disk cache, no GIL, numpy's error model (a division by zero gives inf or NaN,
    which the callers check, instead of raising inside the kernel)."""
    import numba

    def decorate(func: Callable) -> Callable:
        with _numba_cache():
            return numba.njit(signature, cache=True, nogil=True, error_model="numpy")(func)

    return decorate


def load() -> None:
    """Import every kernel module (compiling them on a cold cache, with one notice)."""
    global _loaded
    if _loaded:
        return
    with _numba_cache():
        cold = not any(cache_dir().rglob("*.nbi"))
    quiet = os.environ.get("WBC_QUIET_COMPILE", "") not in ("", "0")
    t0 = time.perf_counter()
    if cold and not quiet:
        print("wbc: compiling the control kernels (once, cached for the next runs)...",
              end="", file=sys.stderr, flush=True)  # fmt: skip
    for name in KERNEL_MODULES:
        importlib.import_module(name)
    if cold and not quiet:
        print(f" {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    _loaded = True


def kernel(name: str) -> Callable:
    """The kernel "module:function", after `load` (so that compiling is announced)."""
    load()
    module, _, func = name.partition(":")
    return getattr(importlib.import_module(module), func)
