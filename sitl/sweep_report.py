"""The report of a Monte Carlo sweep: many closed-loop flights, each with its parameters drawn from distributions.

The rows come from ``sitl/sweep.py``, one dict per run: its controller, its grid cell apart from controller and seed
(``condition``), the parameters it flew with, what it gave (``completed``, ``reason``, RMSE and the other errors [m],
flown and wall time [s]) and the command that reruns it alone. A run has *failed* when it did not complete; RMSE
statistics are over the completed runs only.

The report (:func:`write_report`: ``report.md``, ``report.html`` with the figures embedded, and the figures as PNG
files) holds a paragraph on the sweep (runs, failures, wall time, simulated seconds per wall second), the summary
table per (controller, condition): failure rate and RMSE percentiles in mm (:func:`summary_rows`, also as CSV by
:func:`write_summary_csv`), the figures (:func:`figures`: RMSE box plots, a map of the failures over two
parameters, the failure rate per controller), the failed runs and the ten worst completed runs with the swept
parameters' values and their commands, and the sweep's specification.

The module is pure computation and file writing.
"""

from __future__ import annotations

import base64
import csv
import io
import math
import textwrap
from collections.abc import Iterable, Mapping, Sequence
from html import escape
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from flightstack.atomic_file import write_atomically
from sitl.plots import png_bytes
from sitl.sweep_spec import PARAMETERS

Row = Mapping[str, Any]
"""one run of the sweep (the keys are in the module's docstring and ``sitl/sweep.py``)"""

UNITS = MappingProxyType({p.name: p.unit for p in PARAMETERS})
"""the unit of each swept parameter, for axis labels and table headers"""

SUMMARY_FIELDS = ("controller", "condition", "runs", "failed", "failure_rate", "rmse_p50_m", "rmse_p90_m",
                  "rmse_p99_m", "rmse_max_m", "max_error_p99_m")
"""the keys of a :func:`summary_rows` row, in the CSV's column order"""
LOG_SPAN = 20.0
"""a log axis (or colour scale) when the largest value is more than this many times the smallest"""
MAX_GROUPS = 6
"""at most this many conditions get a panel (or bar group) of their own; beyond, the figures pool them"""
MAP_BINS = 6
"""the failure map's binned failure rate: this many bins per axis"""
MAP_MIN_RUNS = 20
"""the failure map shades the binned failure rate behind a controller's runs when it has at least this many"""
MAX_FAILED_LISTED = 50
WORST_LISTED = 10


# --- the numbers ----------------------------------------------------------------------------------------------------
def _groups(rows: Iterable[Row]) -> dict[tuple[str, str], list[Row]]:
    """(condition, controller) -> its rows, sorted by condition then controller."""
    groups: dict[tuple[str, str], list[Row]] = {}
    for row in rows:
        groups.setdefault((row["condition"], row["controller"]), []).append(row)
    return dict(sorted(groups.items()))


def _completed_values(rows: Iterable[Row], key: str) -> np.ndarray:
    """The finite values of ``key`` over the completed rows."""
    values = np.array([float(row[key]) for row in rows if row["completed"]], dtype=float)
    return values[np.isfinite(values)]


def _percentile(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if values.size else math.nan


def summary_rows(rows: Sequence[Row]) -> list[dict]:
    """One dict per (controller, condition), sorted by condition then controller: ``runs``, ``failed`` (runs that
    did not complete), ``failure_rate`` (0..1), the 50th, 90th and 99th percentiles and the largest of the completed
    runs' RMSE [m] (``rmse_p50_m`` .. ``rmse_max_m``) and the 99th percentile of their largest error [m]
    (``max_error_p99_m``); numpy's default (linear) percentiles, NaN when no run completed."""
    out = []
    for (condition, controller), group in _groups(rows).items():
        failed = sum(not row["completed"] for row in group)
        rmse = _completed_values(group, "rmse_m")
        out.append({
            "controller": controller, "condition": condition, "runs": len(group), "failed": failed,
            "failure_rate": failed / len(group), "rmse_p50_m": _percentile(rmse, 50), "rmse_p90_m": _percentile(rmse, 90),
            "rmse_p99_m": _percentile(rmse, 99), "rmse_max_m": float(rmse.max()) if rmse.size else math.nan,
            "max_error_p99_m": _percentile(_completed_values(group, "max_error_m"), 99),
        })
    return out


def write_summary_csv(path: str | Path, rows: Sequence[Row]) -> None:
    """:func:`summary_rows` of ``rows`` as a CSV file at ``path`` (a header row, then one row per (controller,
    condition); errors in metres, failure rate 0..1, floats at full precision, ``nan`` for none), written atomically."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=SUMMARY_FIELDS)
    writer.writeheader()
    writer.writerows(summary_rows(rows))
    write_atomically(path, buf.getvalue().encode("utf-8"))


# --- the figures ----------------------------------------------------------------------------------------------------
def _axis_label(name: str) -> str:
    unit = UNITS.get(name)
    return f"{name} [{unit}]" if unit else name


def _wants_log(values: np.ndarray) -> bool:
    """Whether ``values`` (all positive) span more than ``LOG_SPAN`` times."""
    return values.size > 0 and values.min() > 0 and values.max() > LOG_SPAN * values.min()


def _conditions(rows: Sequence[Row]) -> list[str]:
    return sorted({row["condition"] for row in rows})


def _controllers(rows: Sequence[Row]) -> list[str]:
    return sorted({row["controller"] for row in rows})


def _panels(rows: Sequence[Row]) -> list[tuple[str, list[Row]]]:
    """(title, rows) of each panel of a per-condition figure: one per condition when there are 2..``MAX_GROUPS``,
    else one of every row (titled by the condition when there is only one)."""
    conditions = _conditions(rows)
    if 1 < len(conditions) <= MAX_GROUPS:
        return [(c, [row for row in rows if row["condition"] == c]) for c in conditions]
    if len(conditions) > 1:
        return [(f"{len(conditions)} conditions pooled", list(rows))]
    return [(conditions[0] if conditions else "no runs", list(rows))]


def _boxplot(rows: Sequence[Row]) -> bytes:
    """RMSE [mm] of the completed runs, a box per controller, a panel per condition (:func:`_panels`)."""
    import matplotlib.pyplot as plt

    panels = _panels(rows)
    controllers = _controllers(rows)
    fig, axes = plt.subplots(1, len(panels), figsize=(max(6.0, 1.3 * len(controllers) * len(panels) + 1.5), 4.5),
                             squeeze=False, sharey=True)
    for ax, (title, panel) in zip(axes[0], panels, strict=True):
        _box_panel(ax, panel, controllers)
        ax.set_title(textwrap.fill(title, 40), fontsize=9)
    if _wants_log(_completed_values(rows, "rmse_m")):
        axes[0, 0].set_yscale("log")
    axes[0, 0].set_ylabel("RMSE [mm] (completed runs)")
    fig.tight_layout()
    return png_bytes(fig)


def _box_panel(ax, rows: Sequence[Row], controllers: list[str]) -> None:
    """A box of the completed runs' RMSE [mm] for each of ``controllers`` that has one; each tick names the
    controller and its completed/total runs."""
    labels, data, positions = [], [], []
    for i, controller in enumerate(controllers):
        mine = [row for row in rows if row["controller"] == controller]
        done = sum(bool(row["completed"]) for row in mine)
        labels.append(f"{controller}\n({done}/{len(mine)} completed)" if mine else f"{controller}\n(no runs)")
        rmse = _completed_values(mine, "rmse_m") * 1000
        if rmse.size:
            data.append(rmse)
            positions.append(i)
    if data:
        ax.boxplot(data, positions=positions, widths=0.6)
    else:
        ax.text(0.5, 0.5, "no completed run", ha="center", va="center", transform=ax.transAxes)
    ax.set_xticks(range(len(controllers)), labels, fontsize=8)
    ax.set_xlim(-0.6, max(len(controllers), 1) - 0.4)
    ax.grid(axis="y", alpha=0.3)


def _edges(values: np.ndarray) -> np.ndarray:
    """``MAP_BINS`` equal bins over the range of ``values``; one bin about the value when they are all equal."""
    lo, hi = float(values.min()), float(values.max())
    if hi > lo:
        return np.linspace(lo, hi, MAP_BINS + 1)
    half = 0.05 * abs(lo) if lo != 0 else 0.5
    return np.array([lo - half, lo + half])


def _failure_map(rows: Sequence[Row], x_name: str, y_name: str) -> bytes:
    """A panel per controller: every run at (x, y), completed ones coloured by RMSE [mm], failed ones as red
    crosses, the binned failure rate shaded behind when the controller has at least ``MAP_MIN_RUNS`` runs."""
    import matplotlib.pyplot as plt
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LogNorm, Normalize

    controllers = _controllers(rows) or ["(no runs)"]
    ncols = min(len(controllers), 3)
    nrows = math.ceil(len(controllers) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.4 * ncols + 2.4, 3.6 * nrows + 0.4), squeeze=False,
                             layout="constrained")
    rmse_all = _completed_values(rows, "rmse_m") * 1000
    norm = None
    if rmse_all.size:
        lo, hi = float(rmse_all.min()), float(rmse_all.max())
        norm = LogNorm(lo, hi) if _wants_log(rmse_all) else Normalize(lo, hi if hi > lo else lo + 1.0)
    shaded = False
    for ax, controller in zip(axes.flat, controllers, strict=False):
        mine = [row for row in rows if row["controller"] == controller]
        shaded |= _map_panel(ax, mine, x_name, y_name, norm)
        ax.set_title(f"{controller}: {sum(not r['completed'] for r in mine)}/{len(mine)} failed", fontsize=9)
        ax.set(xlabel=_axis_label(x_name), ylabel=_axis_label(y_name))
    for ax in list(axes.flat)[len(controllers):]:
        ax.set_visible(False)
    if norm is not None:
        fig.colorbar(ScalarMappable(norm=norm, cmap="viridis"), ax=axes, label="RMSE [mm] (dots: completed runs)",
                     shrink=0.9)
    if shaded:
        fig.colorbar(ScalarMappable(norm=Normalize(0.0, 1.0), cmap="Reds"), ax=axes, alpha=0.4, shrink=0.9,
                     label=f"failure rate per bin ({MAP_BINS}x{MAP_BINS} bins)")
    fig.suptitle("Every run over two parameters: dots completed, red crosses failed", fontsize=10)
    return png_bytes(fig)


def _map_panel(ax, rows: Sequence[Row], x_name: str, y_name: str, norm) -> bool:
    """One controller's panel of the failure map; True when it shaded the binned failure rate."""
    if not rows:
        ax.text(0.5, 0.5, "no runs", ha="center", va="center", transform=ax.transAxes)
        return False
    x = np.array([float(row[x_name]) for row in rows])
    y = np.array([float(row[y_name]) for row in rows])
    done = np.array([bool(row["completed"]) for row in rows])
    rmse = np.array([float(row["rmse_m"]) for row in rows]) * 1000
    x_edges, y_edges = _edges(x), _edges(y)
    shade = len(rows) >= MAP_MIN_RUNS
    if shade:
        total, _, _ = np.histogram2d(x, y, bins=[x_edges, y_edges])
        failed, _, _ = np.histogram2d(x[~done], y[~done], bins=[x_edges, y_edges])
        rate = np.ma.masked_where(total == 0, failed / np.maximum(total, 1))
        ax.pcolormesh(x_edges, y_edges, rate.T, cmap="Reds", vmin=0.0, vmax=1.0, alpha=0.4, zorder=0)
    coloured = done & np.isfinite(rmse)
    if coloured.any():
        ax.scatter(x[coloured], y[coloured], c=rmse[coloured], s=9, cmap="viridis", norm=norm, zorder=2)
    if (done & ~coloured).any():
        ax.scatter(x[done & ~coloured], y[done & ~coloured], s=9, color="grey", zorder=2)
    if (~done).any():
        ax.scatter(x[~done], y[~done], s=28, marker="x", color="red", linewidths=1.2, zorder=3)
    ax.set_xlim(*_padded(x_edges))
    ax.set_ylim(*_padded(y_edges))
    return shade


def _padded(edges: np.ndarray) -> tuple[float, float]:
    """The axis limits that show the bins ``edges`` and the points on their outer edges whole."""
    pad = 0.03 * (edges[-1] - edges[0])
    return float(edges[0] - pad), float(edges[-1] + pad)


def _failure_bars(rows: Sequence[Row]) -> bytes:
    """The failure rate per controller (grouped by condition when there are 2..``MAX_GROUPS``), failed/runs on
    each bar."""
    import matplotlib.pyplot as plt

    panels = _panels(rows)
    controllers = _controllers(rows)
    width = 0.8 / max(len(controllers), 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.7 * len(controllers) * len(panels) + 2.0), 4.2))
    for j, controller in enumerate(controllers):
        xs, rates, counts = [], [], []
        for i, (_, panel) in enumerate(panels):
            mine = [row for row in panel if row["controller"] == controller]
            if mine:
                failed = sum(not row["completed"] for row in mine)
                xs.append(i + (j - (len(controllers) - 1) / 2) * width)
                rates.append(failed / len(mine))
                counts.append(f"{failed}/{len(mine)}")
        bars = ax.bar(xs, rates, width=width * 0.9, label=controller)
        ax.bar_label(bars, counts, fontsize=7, padding=2)
    ax.set_xticks(range(len(panels)), [textwrap.fill(title, 24) for title, _ in panels], fontsize=8)
    ax.set(ylim=(0.0, 1.12), ylabel="failure rate (failed/runs on the bars)", title="Runs that did not complete")
    if controllers:
        ax.legend(fontsize=8, ncol=min(len(controllers), 4), loc="upper right")
    else:
        ax.text(0.5, 0.5, "no runs", ha="center", va="center", transform=ax.transAxes)
    fig.tight_layout()
    return png_bytes(fig)


def figures(rows: Sequence[Row], map_axes: tuple[str, str] | None) -> dict[str, bytes]:
    """The report's figures as PNG bytes by file name: ``rmse_boxplot.png`` (RMSE [mm] of the completed runs per
    controller and condition), ``failure_map.png`` when ``map_axes`` names two parameters (every run over them, a
    panel per controller) and ``failure_rate.png`` (the failure rate per controller and condition)."""
    import matplotlib

    matplotlib.use("Agg")
    figs = {"rmse_boxplot.png": _boxplot(rows)}
    if map_axes is not None:
        figs["failure_map.png"] = _failure_map(rows, *map_axes)
    figs["failure_rate.png"] = _failure_bars(rows)
    return figs


# --- the report -----------------------------------------------------------------------------------------------------
def _mm(value: float) -> str:
    return f"{value * 1000:.1f}" if math.isfinite(value) else "-"


def _share(value: float) -> str:
    return f"{value:.1%}" if math.isfinite(value) else "-"


def _fixed(value: float) -> str:
    return f"{value:.1f}" if math.isfinite(value) else "-"


def _value(value: Any) -> str:
    """A parameter's value for a table cell."""
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _summary_table(summary: list[dict]) -> list[list[str]]:
    rows = [["controller", "condition", "runs", "failed", "failure rate", "RMSE p50 [mm]", "p90 [mm]", "p99 [mm]",
             "max [mm]", "max error p99 [mm]"]]
    rows += [[s["controller"], s["condition"], str(s["runs"]), str(s["failed"]), f"{s['failure_rate']:.1%}",
              *(_mm(s[k]) for k in ("rmse_p50_m", "rmse_p90_m", "rmse_p99_m", "rmse_max_m", "max_error_p99_m"))]
             for s in summary]
    return rows


def _failed_table(rows: Sequence[Row], swept: list[str]) -> tuple[list[list[str]], int]:
    """The failed runs by index (at most ``MAX_FAILED_LISTED``) and how many more failed."""
    failed = sorted((row for row in rows if not row["completed"]), key=lambda row: row["index"])
    table = [["index", "controller", "condition", *(_axis_label(name) for name in swept), "reason", "command"]]
    table += [[str(row["index"]), row["controller"], row["condition"], *(_value(row[name]) for name in swept),
               row["reason"] or "-", row["command"]] for row in failed[:MAX_FAILED_LISTED]]
    return table, max(len(failed) - MAX_FAILED_LISTED, 0)


def _worst_table(rows: Sequence[Row], swept: list[str]) -> list[list[str]]:
    """The ``WORST_LISTED`` completed runs of largest RMSE, largest first."""
    done = [row for row in rows if row["completed"] and math.isfinite(float(row["rmse_m"]))]
    worst = sorted(done, key=lambda row: -float(row["rmse_m"]))[:WORST_LISTED]
    table = [["index", "controller", "condition", *(_axis_label(name) for name in swept), "RMSE [mm]",
              "max error [mm]", "final error [mm]", "saturated", "peak tilt [deg]", "command"]]
    table += [[str(row["index"]), row["controller"], row["condition"], *(_value(row[name]) for name in swept),
               _mm(float(row["rmse_m"])), _mm(float(row["max_error_m"])), _mm(float(row["final_error_m"])),
               _share(float(row["saturation_fraction"])), _fixed(float(row["peak_tilt_deg"])), row["command"]]
              for row in worst]
    return table


def _intro(rows: Sequence[Row], swept: list[str], wall_s: float) -> str:
    failed = sum(not row["completed"] for row in rows)
    flown_s = float(np.nansum([float(row["flown_s"]) for row in rows])) if rows else 0.0
    rate = f"{flown_s / wall_s:.1f}" if wall_s > 0 else "-"
    share = f" ({failed / len(rows):.1%})" if rows else ""
    return (f"{len(rows)} closed-loop runs of {len(_controllers(rows))} controller(s) in "
            f"{len(_conditions(rows))} condition(s), {failed} failed{share}: a run fails when it does not complete, "
            "and the RMSE statistics are over the completed runs only. Swept: "
            f"{', '.join(swept) if swept else 'nothing'}, each run's values drawn as the specification at the end "
            f"says. {wall_s:.0f} s of wall time for {flown_s:.0f} simulated seconds: {rate} simulated seconds per "
            "wall second in aggregate. Each listed run comes with the command that reruns it alone.")


def _md_text(text: str) -> str:
    """``text`` for a markdown table cell: on one line, ``|`` escaped, HTML's special characters as entities."""
    return escape(" ".join(str(text).split()), quote=False).replace("|", "\\|")


def _md_code(text: str) -> str:
    """``text`` as a markdown code span in a table cell (fenced by more backticks than it holds)."""
    text = " ".join(str(text).split()).replace("|", "\\|")
    fence = "`" * (_longest_backticks(text) + 1)
    return f"{fence} {text} {fence}" if text.startswith("`") or text.endswith("`") else f"{fence}{text}{fence}"


def _longest_backticks(text: str) -> int:
    longest = run = 0
    for char in text:
        run = run + 1 if char == "`" else 0
        longest = max(longest, run)
    return longest


def _md_table(rows: list[list[str]], code_column: str | None = None) -> str:
    head, *body = rows
    code = head.index(code_column) if code_column in head else -1
    lines = ["| " + " | ".join(_md_text(h) for h in head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    lines += ["| " + " | ".join(_md_code(c) if i == code else _md_text(c) for i, c in enumerate(row)) + " |"
              for row in body]
    return "\n".join(lines)


def _html_table(rows: list[list[str]], code_column: str | None = None) -> str:
    head, *body = rows
    code = head.index(code_column) if code_column in head else -1
    cells = ["<tr>" + "".join(f"<th>{escape(h)}</th>" for h in head) + "</tr>"]
    cells += ["<tr>" + "".join(f"<td><code>{escape(c)}</code></td>" if i == code else f"<td>{escape(c)}</td>"
                               for i, c in enumerate(row)) + "</tr>" for row in body]
    return "<table>" + "".join(cells) + "</table>"


Tables = list[tuple[str, list[list[str]], str]]
"""(heading, table with its header row, a note under it) of each table of runs"""


def _markdown(title: str, intro: str, summary: list[list[str]], figs: dict[str, bytes], tables: Tables,
              spec_text: str) -> str:
    md = [f"# {_md_text(title)}", "", _md_text(intro), "", "## Summary per controller and condition", "",
          _md_table(summary), "", "## Figures", ""]
    md += [f"![{name}]({name})" for name in figs] + [""]
    for heading, table, note in tables:
        md += [f"## {heading}", "", _md_table(table, "command") if len(table) > 1 else "None.", ""]
        md += [note, ""] if note else []
    fence = "`" * max(3, _longest_backticks(spec_text) + 1)
    md += ["## Specification", "", fence, spec_text.rstrip("\n"), fence, ""]
    return "\n".join(md)


def _html(title: str, intro: str, summary: list[list[str]], figs: dict[str, bytes], tables: Tables,
          spec_text: str) -> str:
    body = [f"<h1>{escape(title)}</h1>", f"<p>{escape(intro)}</p>", "<h2>Summary per controller and condition</h2>",
            _html_table(summary), "<h2>Figures</h2>"]
    body += [f"<h3 id='{name}'>{name}</h3><img alt='{name}' src='data:image/png;base64,"
             f"{base64.b64encode(data).decode('ascii')}'>" for name, data in figs.items()]
    for heading, table, note in tables:
        body += [f"<h2>{escape(heading)}</h2>", _html_table(table, "command") if len(table) > 1 else "<p>None.</p>"]
        body += [f"<p>{escape(note)}</p>"] if note else []
    body += ["<h2>Specification</h2>", f"<pre>{escape(spec_text)}</pre>"]
    return ("<!doctype html><html><head><meta charset='utf-8'>"
            f"<title>{escape(title)}</title><style>body{{font-family:sans-serif;max-width:1400px;margin:1em auto}}"
            "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:4px;font-size:13px;"
            "vertical-align:top}img{max-width:100%}pre{background:#f4f4f4;padding:8px;overflow-x:auto}</style>"
            "</head><body>" + "".join(body) + "</body></html>")


def write_report(out_dir: Path, rows: Sequence[Row], *, title: str, map_axes: tuple[str, str] | None,
                 swept: list[str], wall_s: float, spec_text: str) -> tuple[Path, Path]:
    """``out_dir/report.md`` and ``out_dir/report.html`` (self-contained: figures embedded as base64 PNG) and the
    :func:`figures` as PNG files beside them, each written atomically: an introduction (runs, failed, wall time
    ``wall_s`` [s] and the simulated seconds per wall second), the :func:`summary_rows` table (RMSE in mm), the
    figures, the failed runs (at most ``MAX_FAILED_LISTED``) and the ``WORST_LISTED`` completed runs of largest
    RMSE, each with the values of the ``swept`` parameters and its command, and ``spec_text`` (the sweep's
    specification) verbatim. Returns (md path, html path)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figs = figures(rows, map_axes)
    intro = _intro(rows, swept, wall_s)
    failed, more = _failed_table(rows, swept)
    tables = [("Failed runs", failed, f"... and {more} more failed run(s), not listed." if more else ""),
              (f"The {WORST_LISTED} worst completed runs by RMSE", _worst_table(rows, swept), "")]
    summary = _summary_table(summary_rows(rows))
    md, html = out_dir / "report.md", out_dir / "report.html"
    for name, data in figs.items():
        write_atomically(out_dir / name, data)
    write_atomically(md, _markdown(title, intro, summary, figs, tables, spec_text).encode("utf-8"))
    write_atomically(html, _html(title, intro, summary, figs, tables, spec_text).encode("utf-8"))
    return md, html
