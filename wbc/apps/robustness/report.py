"""The robustness study's report: Markdown tables, figures and JSON.

`SECTION_TABLES` says how each section is shown: one table per section with one
column per solver, and a panel in the disturbances figure.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from wbc.apps.figures import COLORS
from wbc.apps.output import json_safe, markdown_table, save_figure
from wbc.apps.robustness.plan import ENTRY_KEYS, walked
from wbc.apps.robustness.runs import STEP_KEYS, Study


def _run_text(e: dict[str, Any]) -> str:
    """``touchdowns/required``, then the outcome of a failed run or the fixed-point shift."""
    cell = f"{min(e['steps_completed'], e['required'])}/{e['required']}"
    rc = f", {e['recontacts']} re-contacts" if e.get("recontacts") else ""
    if not walked(e, e["required"]):
        end = e.get("end") or {}
        why = end.get("error") or end.get("guard")  # the controller's error, the guard
        return f"{cell} {e['outcome']}" + (f" ({why})" if why else "") + rc
    s = e.get("shift")
    return cell + (f", {s['z'] * 1e3:+.1f} mm, {s['theta'] * 1e3:+.1f} mrad" if s else "") + rc


def _push_text(e: dict[str, Any]) -> str:
    if "note" in e:
        return "n/a: " + e["note"]
    hi = e.get("fails_at")
    return f"{e['max_impulse']:.1f}" + (f" (falls at {hi:.1f})" if hi else " (no fall found)")


@dataclass(frozen=True)
class SectionTable:
    """How the report shows one section of the study.

    Attributes:
        title: the table's heading, formatted with the `StudyPlan` fields.
        columns: headers of the row-key columns.
        key: the row key of an entry (one cell per column; `ENTRY_KEYS`).
        cell: the text of an entry's cell in its solver's column.
        x: the entry's value on the disturbances figure's x axis (None: no panel).
    """

    title: str
    columns: tuple[str, ...]
    key: Callable[[dict[str, Any]], tuple[str, ...]]
    cell: Callable[[dict[str, Any]], str]
    x: Callable[[dict[str, Any]], float] | None = None


#: per section, in report order
SECTION_TABLES: dict[str, SectionTable] = {
    "push": SectionTable(
        title="Pushes of {push_duration:g} s on the trunk CoM: largest impulse [N s] after"
        " which the robot makes {after} more touchdowns",
        columns=("phase", "direction"),
        key=ENTRY_KEYS["push"],
        cell=_push_text,
    ),
    "mismatch": SectionTable(
        title="Model mismatch (controller's model vs the Table II plant)",
        columns=("parameter", "change"),
        key=ENTRY_KEYS["mismatch"],
        cell=_run_text,
        x=lambda e: 100 * e["change"],
    ),
    "noise": SectionTable(
        title="Sensor noise on q and v",
        columns=("std_q [rad]", "std_v [rad/s]"),
        key=ENTRY_KEYS["noise"],
        cell=_run_text,
        x=lambda e: e["std_q"],
    ),
    "delay": SectionTable(
        title="Control delay (periods of 0.1 ms)",
        columns=("delay",),
        key=ENTRY_KEYS["delay"],
        cell=_run_text,
        x=lambda e: e["periods"],
    ),
    "terrain": SectionTable(
        title="Uneven ground: a step edge 1.5 step lengths ahead",
        columns=("ground after the edge [cm]",),
        key=ENTRY_KEYS["terrain"],
        cell=_run_text,
        x=lambda e: 100 * e["height"],
    ),
}


def markdown(study: Study) -> str:
    """The report: one table per section, one column per solver.

    Run cells read ``touchdowns/required``, then the outcome if the run fell, else the
    VLO fixed-point shift (z [mm], theta [mrad]) from the solver's unperturbed run, and
    the number of re-contacts of a lifted foot (`SimConfig.recontact`) if any.
    """
    res, p = study.results, study.plan
    lines = [
        "# Robustness study",
        "",
        f"{p.steps}-step runs ({p.after} touchdowns after a push); {p.push_runs} runs per"
        f" bisection (tolerance {p.push_tol:g} N s); plant ground tolerance "
        f"{'1e-06 (default)' if p.ground_tolerance is None else f'{p.ground_tolerance:g}'} m."
        f" Wall time {study.wall_time:.0f} s.",
        "",
        "## Unperturbed runs",
        "",
        markdown_table(
            ["solver", "outcome", "touchdowns", "VLO fixed point z [m], theta [rad]"],
            [[s, *_nominal_cells(r["nominal"])] for s, r in res.items()],
        ),
    ]
    for section, table in SECTION_TABLES.items():
        rows: dict[tuple, dict[str, str]] = {}
        for solver, r in res.items():
            for e in r.get(section, []):
                rows.setdefault(table.key(e), {})[solver] = table.cell(e)
        if rows:
            body = [[*k, *(v.get(s, "") for s in res)] for k, v in rows.items()]
            title = table.title.format(**asdict(p))
            lines += ["", f"## {title}", "", markdown_table([*table.columns, *res], body)]
    if any(r.get("mismatch") for r in res.values()):
        lines += ["", "Mismatch: " + "; ".join(_mismatch_summary(s, r) for s, r in res.items())]
    return "\n".join(lines) + "\n"


def _nominal_cells(rec: dict | None) -> list[str]:
    fp = rec.get("fixed_point")
    where = f"{fp['z']:.4f}, {fp['theta']:.4f}" if fp else "-"
    return [rec["outcome"], str(rec["steps_completed"]), where]


def _mismatch_summary(solver: str, res: dict) -> str:
    m = res.get("mismatch", [])
    ok = [e for e in m if walked(e, e["required"])]
    dz = [abs(e["shift"]["z"]) * 1e3 for e in ok if e.get("shift")]
    mean = f", mean |z shift| {np.mean(dz):.1f} mm" if dz else ""
    return f"{solver} walks {len(ok)}/{len(m)} cases to the end{mean}"


# ------------------------------------------------------------------------ figures


def push_figure(study: Study) -> Figure | None:
    """Bars of the largest impulse walked through per push case (phase, direction), one
    bar per solver (0 where a solver has no value); None if no push ran."""
    res, key = study.results, SECTION_TABLES["push"].key
    cases = list(dict.fromkeys(key(e) for r in res.values() for e in r.get("push", [])))
    if not cases:
        return None
    fig = Figure(figsize=(2 + 1.5 * len(cases), 4))
    ax, width = fig.add_subplot(), 0.8 / len(res)
    for i, (solver, r) in enumerate(res.items()):
        got = {key(e): e.get("max_impulse", 0.0) for e in r.get("push", [])}
        ax.bar(np.arange(len(cases)) + i * width, [got.get(c, 0.0) for c in cases], width,
               label=solver, color=COLORS[solver])  # fmt: skip
    ax.set_xticks(np.arange(len(cases)) + 0.4 - width / 2, ["\n".join(c) for c in cases])
    ax.set_ylabel("largest impulse walked through [N s]")
    ax.legend()
    fig.tight_layout()
    return fig


def disturbances_figure(study: Study) -> Figure | None:
    """Touchdowns (top) and VLO z shift [mm] (bottom) against each disturbance's size,
    one column per mismatched parameter and per other section, one line per solver;
    None if none of these sections ran."""
    res = study.results
    panels = [
        (k, name, lambda e, name=name: e.get("parameter", name) == name)
        for k in ("mismatch", "noise", "delay", "terrain")
        for name in dict.fromkeys(e.get("parameter", k) for r in res.values() for e in r.get(k, []))
    ]
    if not panels:
        return None
    fig = Figure(figsize=(3 * len(panels), 5.5))
    axes = fig.subplots(2, len(panels), squeeze=False)
    for j, (k, name, pick) in enumerate(panels):
        table = SECTION_TABLES[k]
        for solver, r in res.items():
            es = sorted((e for e in r.get(k, []) if pick(e)), key=table.x)
            x = [table.x(e) for e in es]
            dz = [1e3 * e["shift"]["z"] if e.get("shift") else np.nan for e in es]
            axes[0, j].plot(x, [e["steps_completed"] for e in es], "o-", label=solver,
                            color=COLORS[solver])  # fmt: skip
            axes[1, j].plot(x, dz, "o-", color=COLORS[solver])
        axes[0, j].set_title(name)
        axes[1, j].set_xlabel(table.columns[0].replace("parameter", "model change [%]"))
    axes[0, 0].set_ylabel("touchdowns")
    axes[1, 0].set_ylabel("VLO z shift [mm]")
    axes[0, 0].legend()
    fig.tight_layout()
    return fig


def figures(study: Study, out: str | Path) -> list[Path]:
    """Write ``push.png`` (`push_figure`) and ``disturbances.png``
    (`disturbances_figure`) for the sections that ran; returns their paths."""
    out, paths = Path(out), []
    for name, fig in (("push", push_figure(study)), ("disturbances", disturbances_figure(study))):
        if fig is not None:
            paths.append(save_figure(fig, out / f"{name}.png"))
    return paths


# ------------------------------------------------------------------------ files


def to_json(study: Study) -> dict[str, Any]:
    """One object per solver: its plan and sections (SI units; inf and NaN as null)."""
    plan = asdict(study.plan)
    return json_safe({s: {"plan": plan, **r} for s, r in study.results.items()})


def soak_to_json(result: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The soak result (`wbc.apps.robustness.runs.soak`) as JSON (inf and NaN as null)."""
    return json_safe(result)


def soak_markdown(result: dict[str, dict[str, Any]]) -> str:
    """The soak report: per solver, first- vs last-window means of each step metric."""
    rows = []
    for solver, r in result.items():
        head = f"{solver} ({r['outcome']}, {r['steps_completed']} touchdowns, window {r['window']})"
        for k in (k for k in STEP_KEYS if k in r):
            d = r[k]
            cells = (
                f"{d['first']:.6g}",
                f"{d['last']:.6g}",
                f"{d['change']:+.3g}",
                f"{d['std_last']:.3g}",
            )
            rows.append([head, k, *cells])
            head = ""
        if head:
            rows.append([head, "too few steps", "", "", "", ""])
    header = ["solver", "quantity (SI)", "first window", "last window", "change", "std (last)"]
    return "# Soak test\n\n" + markdown_table(header, rows) + "\n"


def write(study: Study, out: str | Path) -> Path:
    """Write ``robustness.md`` (with the figures linked), ``robustness.json`` and the
    figures to `out` (created); returns the report's path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "robustness.json").write_text(json.dumps(to_json(study), indent=1))
    links = "".join(f"\n![{p.stem}]({p.name})\n" for p in figures(study, out))
    report = out / "robustness.md"
    report.write_text(markdown(study) + links)
    return report


def write_soak(result: dict[str, dict[str, Any]], out: str | Path) -> Path:
    """Write ``soak.json`` and ``soak.md`` to `out` (created); returns the report's path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "soak.json").write_text(json.dumps(soak_to_json(result), indent=1))
    report = out / "soak.md"
    report.write_text(soak_markdown(result))
    return report
