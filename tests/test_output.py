"""Tests of wbc.apps.output: what the jobs share to write their results."""

from __future__ import annotations

import json
import math

from matplotlib.figure import Figure

from wbc.apps.output import json_safe, markdown_table, progress_to_stderr, save_figure


def test_json_safe_replaces_non_finite_floats_recursively():
    x = {"a": math.inf, "b": [1.0, math.nan, {"c": -math.inf}], "d": "text", "e": 2}
    assert json_safe(x) == {"a": None, "b": [1.0, None, {"c": None}], "d": "text", "e": 2}
    json.dumps(json_safe(x), allow_nan=False)


def test_save_figure_writes_a_png(tmp_path):
    fig = Figure()
    fig.add_subplot().plot([0, 1], [1, 0])
    path = save_figure(fig, tmp_path / "f.png")
    assert path == tmp_path / "f.png" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_markdown_table():
    assert markdown_table(["a", "b"], [["1", "2"], ["3", ""]]) == (
        "| a | b |\n|---|---|\n| 1 | 2 |\n| 3 |  |"
    )
    assert markdown_table(["only"], []) == "| only |\n|---|"


def test_progress_goes_to_stderr(capsys):
    progress_to_stderr("[job] 1/2 done")
    out = capsys.readouterr()
    assert (out.out, out.err) == ("", "[job] 1/2 done\n")
