"""What the jobs write: JSON-safe numbers, figures saved headless, Markdown tables and
progress lines.

Shared by the `wbc` commands, the jobs in `wbc.apps`, the examples and the tests.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["json_safe", "markdown_table", "progress_to_stderr", "save_figure"]


def json_safe(x: Any) -> Any:
    """`x` with every non-finite float (JSON has no inf/nan) replaced by None, recursively
    through dicts and lists."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [json_safe(v) for v in x]
    return x


def save_figure(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """Write a matplotlib `Figure` to `path` with the Agg canvas (no pyplot state, so
    safe headless, in threads and in tests); returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    return path


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table: the header row, the separator, one line per row (no trailing
    newline). Cells are used as given."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def progress_to_stderr(line: str) -> None:
    """The default progress callback of the jobs: print `line` to stderr, flushed."""
    print(line, file=sys.stderr, flush=True)
