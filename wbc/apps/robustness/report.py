"""The robustness study's report: markdown tables, figures and JSON."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from wbc.apps.robustness.plan import walked
from wbc.apps.robustness.runs import _STEP_KEYS, Study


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


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


#: per section: title, row-key columns, row key of an entry, cell text, x value for figures
_REPORT: dict[str, tuple[str, tuple[str, ...], Callable, Callable, Callable]] = {
    "push": (
        "Pushes of {push_duration:g} s on the trunk CoM: largest impulse [N s] after which"
        " the robot makes {after} more touchdowns",
        ("phase", "direction"),
        lambda e: (e["phase"], e["direction"]),
        _push_text,
        None,
    ),
    "mismatch": (
        "Model mismatch (controller's model vs the Table II plant)",
        ("parameter", "change"),
        lambda e: (e["parameter"], f"{e['change']:+.0%}"),
        _run_text,
        lambda e: 100 * e["change"],
    ),
    "noise": (
        "Sensor noise on q and v",
        ("std_q [rad]", "std_v [rad/s]"),
        lambda e: (f"{e['std_q']:g}", f"{e['std_v']:g}"),
        _run_text,
        lambda e: e["std_q"],
    ),
    "delay": (
        "Control delay (periods of 0.1 ms)",
        ("delay",),
        lambda e: (str(e["periods"]),),
        _run_text,
        lambda e: e["periods"],
    ),
    "terrain": (
        "Uneven ground: a step edge 1.5 step lengths ahead",
        ("ground after the edge [cm]",),
        lambda e: (f"{e['height'] * 100:+.0f}",),
        _run_text,
        lambda e: 100 * e["height"],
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
        _table(
            ["solver", "outcome", "touchdowns", "VLO fixed point z [m], theta [rad]"],
            [[s, *_nominal_cells(r["nominal"])] for s, r in res.items()],
        ),
    ]
    for section, (title, head, key, cell, _) in _REPORT.items():
        rows: dict[tuple, dict[str, str]] = {}
        for solver, r in res.items():
            for e in r.get(section, []):
                rows.setdefault(key(e), {})[solver] = cell(e)
        if rows:
            body = [[*k, *(v.get(s, "") for s in res)] for k, v in rows.items()]
            title = title.format(**asdict(p))
            lines += ["", f"## {title}", "", _table([*head, *res], body)]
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


def figures(study: Study, out: str | Path) -> list[Path]:
    """Write ``push.png`` (bars per phase) and ``disturbances.png`` (touchdowns and
    fixed-point shift against each disturbance's size) for the sections that ran."""
    from matplotlib.figure import Figure

    from wbc.apps.figures import COLORS
    from wbc.apps.output import save_figure

    out, paths, res = Path(out), [], study.results
    cases = list(
        dict.fromkeys(_REPORT["push"][2](e) for r in res.values() for e in r.get("push", []))
    )
    if cases:
        fig = Figure(figsize=(2 + 1.5 * len(cases), 4))
        ax, width = fig.add_subplot(), 0.8 / len(res)
        for i, (solver, r) in enumerate(res.items()):
            got = {_REPORT["push"][2](e): e.get("max_impulse", 0.0) for e in r.get("push", [])}
            ax.bar(np.arange(len(cases)) + i * width, [got.get(c, 0.0) for c in cases], width,
                   label=solver, color=COLORS[solver])  # fmt: skip
        ax.set_xticks(np.arange(len(cases)) + 0.4 - width / 2, ["\n".join(c) for c in cases])
        ax.set_ylabel("largest impulse walked through [N s]")
        ax.legend()
        fig.tight_layout()
        paths.append(save_figure(fig, out / "push.png"))
    panels = [
        (k, name, lambda e, name=name: e.get("parameter", name) == name)
        for k in ("mismatch", "noise", "delay", "terrain")
        for name in dict.fromkeys(e.get("parameter", k) for r in res.values() for e in r.get(k, []))
    ]
    if panels:
        fig = Figure(figsize=(3 * len(panels), 5.5))
        axes = fig.subplots(2, len(panels), squeeze=False)
        for j, (k, name, pick) in enumerate(panels):
            x_of = _REPORT[k][4]
            for solver, r in res.items():
                es = sorted((e for e in r.get(k, []) if pick(e)), key=x_of)
                x = [x_of(e) for e in es]
                dz = [1e3 * e["shift"]["z"] if e.get("shift") else np.nan for e in es]
                axes[0, j].plot(x, [e["steps_completed"] for e in es], "o-", label=solver,
                                color=COLORS[solver])  # fmt: skip
                axes[1, j].plot(x, dz, "o-", color=COLORS[solver])
            axes[0, j].set_title(name)
            axes[1, j].set_xlabel(_REPORT[k][1][0].replace("parameter", "model change [%]"))
        axes[0, 0].set_ylabel("touchdowns")
        axes[1, 0].set_ylabel("VLO z shift [mm]")
        axes[0, 0].legend()
        fig.tight_layout()
        paths.append(save_figure(fig, out / "disturbances.png"))
    return paths


def to_json(study: Study) -> dict[str, Any]:
    """One object per solver: its plan and sections (SI units; inf and NaN as null)."""
    from wbc.apps.output import json_safe

    plan = asdict(study.plan)
    return json_safe({s: {"plan": plan, **r} for s, r in study.results.items()})


def soak_markdown(result: dict[str, dict[str, Any]]) -> str:
    """The soak report: per solver, first- vs last-window means of each step metric."""
    rows = []
    for solver, r in result.items():
        head = f"{solver} ({r['outcome']}, {r['steps_completed']} touchdowns, window {r['window']})"
        for k in (k for k in _STEP_KEYS if k in r):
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
    return "# Soak test\n\n" + _table(header, rows) + "\n"


def write(study: Study, out: str | Path) -> Path:
    """Write ``robustness.md`` (with the figures linked), ``robustness.json`` and the
    figures to `out` (created); returns the report's path."""
    import json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "robustness.json").write_text(json.dumps(to_json(study), indent=1))
    links = "".join(f"\n![{p.stem}]({p.name})\n" for p in figures(study, out))
    report = out / "robustness.md"
    report.write_text(markdown(study) + links)
    return report
