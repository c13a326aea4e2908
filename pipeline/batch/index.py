"""``OUT/index.html`` of a batch: one sortable row per log, pairs, night-to-night changes, trends.

The page is one self-contained file: inline CSS, one small inline sort script
(:data:`SORT_SCRIPT`), trend plots as base64 PNGs; no network reference.  It is
deterministic for the same inputs: the only times printed are the batch
summary's own ``started`` / ``finished`` and the history's, numbers are
formatted with fixed precision, and every list has a defined order.

Sections, top to bottom:

- header: batch times, software version, status and counts;
- regressions (when the history has a previous night): what got worse tonight
  (:func:`pipeline.batch.history.regressions`);
- errors: every log that could not be processed, with its error type and message;
- logs: one row per log (rig, experiment, mode, completeness, state, failed
  criteria or the error, key metrics in display units, links to the log's
  report and summary.json); initial order error, failed, passed, then name;
  click a header to sort;
- pairs: sensors vs observer runs of the same experiment and their key-metric
  differences; tonight vs last night per log (history);
- trends (history of >= 2 nights): one PNG per experiment of its key metrics
  across nights.

Values are SI in the summary and converted for display only, through pint
(``pipeline.report.tables.KEY_METRIC_UNITS`` / ``display_value``).
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path, PurePosixPath
from typing import Any
from urllib.parse import quote

from pipeline.batch.history import (
    Regression,
    experiment_label,
    match_previous,
    parse_timestamp,
    regressions,
    with_tonight,
)
from pipeline.logformat import atomic_output
from pipeline.report.tables import KEY_METRIC_LABELS, KEY_METRIC_UNITS, display_value

__all__ = ["INDEX_NAME", "SORT_SCRIPT", "STATE_ORDER", "write_index"]

INDEX_NAME = "index.html"
#: Initial row order: logs that need attention first.
STATE_ORDER = {"error": 0, "failed": 1, "unchecked": 2, "passed": 3}
#: Most recent nights drawn in a trend plot (older ones stay in the history folder).
TREND_NIGHTS = 30

#: The page's only script: click a header of a ``table.sortable`` to sort by that
#: column (numbers numerically by each cell's ``data-sort``, else text; empty
#: cells last; a second click reverses).
SORT_SCRIPT = """
document.querySelectorAll("table.sortable").forEach(function (table) {
  table.querySelectorAll("thead th").forEach(function (th, column) {
    th.addEventListener("click", function () {
      var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
      var ascending = th.getAttribute("data-order") !== "ascending";
      table.querySelectorAll("thead th").forEach(function (h) { h.removeAttribute("data-order"); });
      th.setAttribute("data-order", ascending ? "ascending" : "descending");
      function key(row) {
        var cell = row.cells[column];
        if (!cell) { return ""; }
        var value = cell.hasAttribute("data-sort") ? cell.getAttribute("data-sort") : cell.textContent;
        return value.trim();
      }
      rows.sort(function (a, b) {
        var x = key(a), y = key(b);
        if (x === "" || y === "") { return (x === "") - (y === ""); }
        var nx = Number(x), ny = Number(y), order;
        if (!isNaN(nx) && !isNaN(ny)) { order = nx - ny; } else { order = x.localeCompare(y); }
        return ascending ? order : -order;
      });
      rows.forEach(function (row) { body.appendChild(row); });
    });
  });
});
""".strip()

_CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.15em; margin-top: 1.6em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: left; vertical-align: top; }
th { background: #eee; } table.sortable th { cursor: pointer; }
th[data-order=ascending]::after { content: " \\25B2"; } th[data-order=descending]::after { content: " \\25BC"; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr.error td.state, .state-error { background: #f4c7c3; } tr.failed td.state, .state-failed { background: #fce8b2; }
tr.passed td.state, .state-passed { background: #d9ead3; }
tr.unchecked td.state, .state-unchecked { background: #d0d7f0; }
.regressed { background: #f4c7c3; font-weight: bold; } .flag { color: #b00; font-weight: bold; }
.muted { color: #777; } figure { display: inline-block; margin: 0.5em 1em 0.5em 0; }
figcaption { font-size: 0.85em; }
""".strip()

_DASH = "\u2014"


# ---------------------------------------------------------------- formatting

def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


@lru_cache(maxsize=None)
def _display_conversion(metric: str) -> tuple[float, float]:
    """(scale, offset) from the SI unit of ``metric`` to its display unit, asked of pint once.

    Every pint conversion is affine, so two points define it; a trend plot
    converts thousands of values and a pint call per value is slow.
    """
    si_unit, display_unit = KEY_METRIC_UNITS.get(metric, ("", ""))
    offset = display_value(0.0, si_unit, display_unit)
    scale = display_value(1.0, si_unit, display_unit)
    assert offset is not None and scale is not None
    return scale - offset, offset


def _metric_display(metric: str, value: Any) -> float | None:
    """SI ``value`` of ``metric`` in its display unit (pint), or None."""
    number = _number(value)
    if number is None:
        return None
    scale, offset = _display_conversion(metric)
    return number * scale + offset


def _fmt(value: float | None) -> str:
    return _DASH if value is None else f"{value:.4g}"


def _unit_label(metric: str) -> str:
    display_unit = KEY_METRIC_UNITS.get(metric, ("", ""))[1]
    return f" [{display_unit}]" if display_unit else ""


def _metric_header(metric: str) -> str:
    title = KEY_METRIC_LABELS.get(metric, metric)
    return f'<th title="{_e(title)}">{_e(metric)}{_e(_unit_label(metric))}</th>'


def _sort_attr(value: Any) -> str:
    if value is None:
        return ' data-sort=""'
    if isinstance(value, float):
        return f' data-sort="{value!r}"'
    return f' data-sort="{_e(value)}"'


def _link(outdir: Path, relative: Any, text: str) -> str:
    """``<a>`` to a file under ``outdir`` given relative to it, or a dash when it is missing."""
    if not isinstance(relative, str) or not relative:
        return _DASH
    path = PurePosixPath(relative)
    if path.is_absolute() or ".." in path.parts or not (outdir / path).is_file():
        return _DASH
    return f'<a href="{_e(quote(str(path)))}">{_e(text)}</a>'


def _change_cell(metric: str, before: Any, after: Any, regressed: bool = False) -> str:
    """``a -> b (difference, relative)`` in display units; sort key = relative change."""
    first, second = _metric_display(metric, before), _metric_display(metric, after)
    css = "num regressed" if regressed else "num"
    if first is None and second is None:
        return f'<td class="{css}" data-sort="">{_DASH}</td>'
    if first is None or second is None:
        return f'<td class="{css}" data-sort="">{_fmt(first)} \u2192 {_fmt(second)}</td>'
    difference = second - first
    relative = difference / abs(first) if first != 0 else None
    change = f"\u0394 {difference:+.3g}" + ("" if relative is None else f", {relative:+.1%}")
    flag = ' <span class="flag">\u25bc</span>' if regressed else ""
    sort = "" if relative is None else repr(relative)
    return f'<td class="{css}" data-sort="{sort}">{_fmt(first)} \u2192 {_fmt(second)} ({change}){flag}</td>'


def _log_title(log: Mapping[str, Any]) -> str:
    return str(log.get("name") or log.get("key"))


def _anchor(key: Any) -> str:
    return "log-" + quote(str(key), safe="")


# ---------------------------------------------------------------- sections

def _metric_columns(logs: Sequence[Mapping[str, Any]]) -> list[str]:
    """Key metrics with a value in at least one log, in ``KEY_METRIC_UNITS`` order."""
    return [m for m in KEY_METRIC_UNITS if any(_number((log.get("metrics") or {}).get(m)) is not None
                                                for log in logs)]


def _ordered_logs(logs: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return sorted(logs, key=lambda log: (STATE_ORDER.get(str(log.get("state")), len(STATE_ORDER)),
                                         _log_title(log), str(log.get("key"))))


def _header(summary: Mapping[str, Any]) -> str:
    counts = summary.get("counts") or {}
    status = summary.get("status")
    words = {0: "every log passed", 1: "some criterion failed", 2: "some log could not be processed",
             4: "some log unchecked (no criterion evaluated), none failed"}
    # "skipped" = logs whose outputs were reused (also counted under their state).
    labels = {"skipped": "skipped (outputs reused)"}
    count_text = ", ".join(f"{counts[name]} {labels.get(name, name)}"
                           for name in ("passed", "failed", "unchecked", "error", "skipped", "total") if name in counts)
    return (
        f"<h1>Batch of {_e(summary.get('finished') or _DASH)}</h1>\n"
        f"<p>Started {_e(summary.get('started') or _DASH)}, finished {_e(summary.get('finished') or _DASH)}; "
        f"software {_e(summary.get('software_version') or _DASH)}; "
        f"status {_e(status)} ({_e(words.get(status, 'unknown'))}); {_e(count_text)}.</p>\n"
        '<p>Machine-readable: <a href="summary.json">summary.json</a> (batch summary) and junit.xml '
        "(for CI), next to this page. Values are SI in those files and converted for display here.</p>\n"
    )


def _regression_cells(item: Regression) -> tuple[str, str, str]:
    if item.kind == "metric":
        before = _fmt(_metric_display(item.name, item.previous))
        after = _fmt(_metric_display(item.name, item.current))
        change = _DASH if item.relative_change is None else f"{item.relative_change:+.1%}"
        unit = KEY_METRIC_UNITS.get(item.name, ("", ""))[1]
        unit = f" {unit}" if unit else ""
        return f"{before}{unit}", f"{after}{unit}", change
    if item.kind == "criterion":
        return "passed", "failed", _DASH
    return str(item.previous), str(item.current), _DASH


def _regressions_section(found: list[Regression], nights: int, threshold: float) -> str:
    if nights < 2:
        return ""
    lines = ["<h2>Regressions since the previous night</h2>",
             f"<p>Key metrics worse by more than {threshold:.1%} (and an absolute floor per metric), "
             "criteria that passed and now fail, logs that now fail or could not be processed.</p>"]
    if not found:
        lines.append("<p>None.</p>")
        return "\n".join(lines) + "\n"
    lines.append('<table class="sortable" id="regressions"><thead><tr><th>log</th><th>key</th><th>kind</th>'
                 "<th>what</th><th>previous night</th><th>tonight</th><th>change</th></tr></thead><tbody>")
    for item in found:
        before, after, change = _regression_cells(item)
        lines.append(
            f'<tr class="regressed"><td><a href="#{_e(_anchor(item.key))}">{_e(item.label)}</a></td>'
            f"<td>{_e(item.key)}</td><td>{_e(item.kind)}</td><td>{_e(item.name)}</td>"
            f'<td class="num">{_e(before)}</td><td class="num">{_e(after)}</td><td class="num">{_e(change)}</td></tr>')
    lines.append("</tbody></table>")
    return "\n".join(lines) + "\n"


def _errors_section(logs: Sequence[Mapping[str, Any]]) -> str:
    failed = [log for log in logs if log.get("state") == "error"]
    if not failed:
        return ""
    items = []
    for log in failed:
        error = log.get("error") or {}
        items.append(f'<li><a href="#{_e(_anchor(log.get("key")))}">{_e(_log_title(log))}</a> '
                     f'<span class="muted">({_e(log.get("input") or log.get("key"))})</span>: '
                     f"{_e(error.get('type') or 'Error')}: {_e(error.get('message') or 'not processed')}</li>")
    return f"<h2>Errors ({len(failed)})</h2>\n<ul>\n" + "\n".join(items) + "\n</ul>\n"


def _logs_section(outdir: Path, logs: Sequence[Mapping[str, Any]],
                  found_by_key: Mapping[str, list[Regression]], with_history: bool) -> str:
    metrics = _metric_columns(logs)
    head = ["log", "rig", "experiment", "mode", "completeness", "state", "failed criteria / error"]
    lines = ["<h2>Logs</h2>",
             "<p>Failures first; click a column header to sort. Metrics in display units "
             "(hover a header for its meaning).</p>",
             '<table class="sortable" id="logs"><thead><tr>'
             + "".join(f"<th>{_e(name)}</th>" for name in head)
             + "".join(_metric_header(m) for m in metrics)
             + ("<th>regressions</th>" if with_history else "")
             + "<th>report</th><th>summary</th></tr></thead><tbody>"]
    for log in _ordered_logs(logs):
        state = str(log.get("state"))
        key = str(log.get("key"))
        marked = found_by_key.get(key, [])
        if state == "error":
            error = log.get("error") or {}
            problem = f"{error.get('type') or 'Error'}: {error.get('message') or 'not processed'}"
        else:
            problem = ", ".join(str(c.get("name")) for c in log.get("criteria") or [] if c.get("passed") is False)
            if state == "unchecked":
                problem = "unchecked: " + "; ".join(str(r) for r in log.get("unchecked_reasons") or
                                                    ["no criterion evaluated"])
        warnings = "\n".join(str(w) for w in log.get("warnings") or [])
        completeness = log.get("completeness") or _DASH
        reused = ' <span class="muted">(reused)</span>' if log.get("reused") else ""
        cells = [
            f'<td data-sort="{_e(_log_title(log))}"><span id="{_e(_anchor(key))}">{_e(_log_title(log))}</span>'
            f'<br><span class="muted">{_e(key)}</span>{reused}</td>',
            f"<td>{_e(log.get('rig') or _DASH)}</td>",
            f"<td>{_e(log.get('experiment') or _DASH)}</td>",
            f"<td>{_e(log.get('mode') or _DASH)}</td>",
            f'<td title="{_e(warnings)}">{_e(completeness)}'
            + (f' <span class="muted">({len(log.get("warnings") or [])} warnings)</span>' if warnings else "")
            + "</td>",
            f'<td class="state"{_sort_attr(STATE_ORDER.get(state, len(STATE_ORDER)))}>{_e(state)}</td>',
            f"<td>{_e(problem)}</td>",
        ]
        regressed_metrics = {item.name for item in marked if item.kind == "metric"}
        for metric in metrics:
            value = _metric_display(metric, (log.get("metrics") or {}).get(metric))
            css = "num regressed" if metric in regressed_metrics else "num"
            cells.append(f'<td class="{css}"{_sort_attr(value)}>{_fmt(value)}</td>')
        if with_history:
            text = "; ".join(f"{item.name}" for item in marked)
            cells.append(f'<td class="{"regressed" if marked else ""}"{_sort_attr(len(marked) or None)}>'
                         + (f'<span class="flag">\u25bc</span> {_e(text)}' if marked else "") + "</td>")
        cells.append(f"<td>{_link(outdir, log.get('report'), 'report')}</td>")
        cells.append(f"<td>{_link(outdir, log.get('summary'), 'summary.json')}</td>")
        row_class = state + (" regressed-row" if marked else "")
        lines.append(f'<tr class="{_e(row_class)}">' + "".join(cells) + "</tr>")
    lines.append("</tbody></table>")
    return "\n".join(lines) + "\n"


def _pair_role(log: Mapping[str, Any]) -> tuple[str, str] | None:
    """(experiment without the mode, "sensors" | "observer") or None when the log is not half of a pair."""
    name = str(log.get("experiment") or PurePosixPath(str(log.get("name") or log.get("key"))).stem)
    for role in ("sensors", "observer"):
        if name.endswith("_" + role):
            return name[: -len(role) - 1], role
    if log.get("experiment") and log.get("mode") in ("sensors", "observer"):
        return str(log["experiment"]), str(log["mode"])
    return None


def _pairs_section(logs: Sequence[Mapping[str, Any]]) -> str:
    groups: dict[str, dict[str, list[Mapping[str, Any]]]] = {}
    for log in logs:
        role = _pair_role(log)
        if role:
            groups.setdefault(role[0], {"sensors": [], "observer": []})[role[1]].append(log)
    pairs = [(base, s, o) for base in sorted(groups)
             for s in sorted(groups[base]["sensors"], key=lambda log: str(log.get("key")))
             for o in sorted(groups[base]["observer"], key=lambda log: str(log.get("key")))]
    lines = ["<h2>Pairs: sensors vs observer</h2>"]
    if not pairs:
        lines.append("<p>No experiment has both a sensors and an observer run in this batch.</p>")
        return "\n".join(lines) + "\n"
    metrics = _metric_columns([log for _base, s, o in pairs for log in (s, o)])
    lines.append("<p>Runs of the same experiment fed by the pressure sensors and by the observer; "
                 "each cell: sensors \u2192 observer (\u0394 = observer \u2212 sensors, relative to sensors).</p>")
    lines.append('<table class="sortable" id="pairs"><thead><tr><th>experiment</th><th>sensors run</th>'
                 "<th>observer run</th><th>states</th>" + "".join(_metric_header(m) for m in metrics)
                 + "</tr></thead><tbody>")
    for base, sensors, observer in pairs:
        cells = [f"<td>{_e(base)}</td>",
                 f'<td><a href="#{_e(_anchor(sensors.get("key")))}">{_e(sensors.get("key"))}</a></td>',
                 f'<td><a href="#{_e(_anchor(observer.get("key")))}">{_e(observer.get("key"))}</a></td>',
                 f"<td>{_e(sensors.get('state'))} / {_e(observer.get('state'))}</td>"]
        for metric in metrics:
            cells.append(_change_cell(metric, (sensors.get("metrics") or {}).get(metric),
                                      (observer.get("metrics") or {}).get(metric)))
        lines.append("<tr>" + "".join(cells) + "</tr>")
    lines.append("</tbody></table>")
    return "\n".join(lines) + "\n"


def _nights_section(nights: Sequence[Mapping[str, Any]], found_by_key: Mapping[str, list[Regression]]) -> str:
    if len(nights) < 2:
        return ""
    tonight, previous = nights[-1], nights[-2]
    matched = match_previous(tonight, previous)
    lines = ["<h2>Tonight vs last night</h2>",
             f"<p>Last night: batch finished {_e(previous.get('finished'))}; each cell: last night \u2192 "
             "tonight (\u0394 = tonight \u2212 last night, relative to last night); "
             '<span class="flag">\u25bc</span> = regression.</p>']
    logs = [log for log in _ordered_logs(tonight.get("logs", [])) if log["key"] in matched]
    if not logs:
        lines.append("<p>No log of tonight was in last night's batch.</p>")
        return "\n".join(lines) + "\n"
    metrics = _metric_columns([*logs, *matched.values()])
    lines.append('<table class="sortable" id="nights"><thead><tr><th>log</th><th>experiment</th>'
                 "<th>state</th>" + "".join(_metric_header(m) for m in metrics) + "</tr></thead><tbody>")
    for log in logs:
        before = matched[log["key"]]
        regressed = {item.name for item in found_by_key.get(log["key"], []) if item.kind == "metric"}
        state_changed = before.get("state") != log.get("state")
        state = f"{before.get('state')} \u2192 {log.get('state')}" if state_changed else str(log.get("state"))
        cells = [f'<td><a href="#{_e(_anchor(log["key"]))}">{_e(log["key"])}</a></td>',
                 f"<td>{_e(experiment_label(log if log.get('experiment') else before))}</td>",
                 f"<td>{_e(state)}</td>"]
        for metric in metrics:
            cells.append(_change_cell(metric, (before.get("metrics") or {}).get(metric),
                                      (log.get("metrics") or {}).get(metric), metric in regressed))
        lines.append("<tr>" + "".join(cells) + "</tr>")
    lines.append("</tbody></table>")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- trends

def _trend_series(nights: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, list[Mapping[str, Any] | None]]]:
    """experiment -> key -> the log record in each night (None where absent), nights in order.

    A log is followed by its batch key; the experiment it is filed under is its
    latest known experiment name (the key when it never had one).
    """
    keys: list[str] = []
    experiment_of: dict[str, str] = {}
    for night in nights:
        for log in night.get("logs", []):
            key = str(log["key"])
            if key not in experiment_of:
                keys.append(key)
                experiment_of[key] = key
            if log.get("experiment"):
                experiment_of[key] = str(log["experiment"])
    by_night = [{str(log["key"]): log for log in night.get("logs", [])} for night in nights]
    series: dict[str, dict[str, list[Mapping[str, Any] | None]]] = {}
    for key in sorted(keys):
        series.setdefault(experiment_of[key], {})[key] = [records.get(key) for records in by_night]
    return dict(sorted(series.items()))


def _night_tick(night: Mapping[str, Any]) -> str:
    moment = parse_timestamp(night.get("finished"))
    return "?" if moment is None else moment.strftime("%m-%d\n%H:%M")


def _trend_png(experiment: str, series: Mapping[str, list[Mapping[str, Any] | None]],
               nights: Sequence[Mapping[str, Any]], regressed: set[tuple[str, str]]) -> str | None:
    """base64 PNG of the key metrics of one experiment across nights, or None without data."""
    metrics = [m for m in KEY_METRIC_UNITS
               if sum(1 for records in series.values() for r in records
                      if r is not None and _number((r.get("metrics") or {}).get(m)) is not None) >= 1]
    nights_with_data = {i for records in series.values() for i, r in enumerate(records)
                        if r is not None and any(_number((r.get("metrics") or {}).get(m)) is not None
                                                 for m in metrics)}
    if not metrics or len(nights_with_data) < 2:
        return None
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator
    from PIL import Image

    columns = min(len(metrics), 4)
    rows = math.ceil(len(metrics) / columns)
    figure = Figure(figsize=(2.3 * columns, 0.35 + 1.35 * rows), dpi=72)
    canvas = FigureCanvasAgg(figure)
    axes = figure.subplots(rows, columns, squeeze=False, sharex=True)
    x = list(range(len(nights)))
    step = max(1, math.ceil(len(nights) / 4))
    ticks = sorted(x[::-step])  # always the last night (tonight), evenly back from it
    for index, metric in enumerate(metrics):
        ax = axes[index // columns][index % columns]
        for key, records in series.items():
            values = [_metric_display(metric, (r.get("metrics") or {}).get(metric)) if r is not None else None
                      for r in records]
            ys = [math.nan if v is None else v for v in values]
            ax.plot(x, ys, marker="o", markersize=2.5, linewidth=1, label=key if len(series) > 1 else None)
            if (key, metric) in regressed and ys[-1] == ys[-1]:
                ax.plot([x[-1]], [ys[-1]], marker="v", color="red", markersize=6, linestyle="none")
        # Text in axes coordinates, not set_title: titles re-layout on every draw (slow).
        ax.text(0.02, 1.02, f"{metric}{_unit_label(metric)}", transform=ax.transAxes, fontsize=7,
                va="bottom", ha="left")
        ax.yaxis.set_major_locator(MaxNLocator(nbins=3))
        ax.tick_params(labelsize=6, length=2, pad=1)
    bottom = axes[-1][0]
    bottom.set_xticks(ticks, [_night_tick(nights[i]) for i in ticks])
    bottom.set_xlim(-0.3, len(nights) - 0.7)
    for index in range(len(metrics), rows * columns):
        axes[index // columns][index % columns].set_visible(False)
        # the axes above an empty cell shows the dates instead
        axes[index // columns - 1][index % columns].tick_params(labelbottom=True)
    if len(series) > 1:
        axes[0][0].legend(fontsize=5, loc="best")
    figure.subplots_adjust(left=0.09, right=0.98, bottom=0.6 / (0.35 + 1.35 * rows), top=0.88,
                           wspace=0.4, hspace=0.55)
    canvas.draw()
    # A 64-colour palette PNG: a third of the RGBA size; Pillow writes no date or
    # software tag, so the same numbers give the same bytes.
    image = Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
    buffer = io.BytesIO()
    image.convert("RGB").quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
        buffer, format="PNG")
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _trends_section(nights: Sequence[Mapping[str, Any]], found: list[Regression], with_history: bool) -> str:
    if len(nights) < 2:
        if not with_history:
            return ""
        return ("<h2>Trends</h2>\n<p>The history has no earlier night yet: trends, regressions and the "
                "night-to-night comparison start with the second night.</p>\n")
    shown = list(nights[-TREND_NIGHTS:])
    regressed = {(item.key, item.name) for item in found if item.kind == "metric"}
    lines = ["<h2>Trends</h2>",
             f"<p>Key metrics per experiment over the last {len(shown)} nights (x: batch finished, UTC; "
             "red \u25bc: regression tonight).</p>"]
    figures = 0
    for experiment, series in _trend_series(shown).items():
        png = _trend_png(experiment, series, shown, regressed)
        if png is None:
            continue
        figures += 1
        lines.append(f'<figure class="trend"><img alt="{_e("trend of " + experiment)}" '
                     f'src="data:image/png;base64,{png}"><figcaption>{_e(experiment)}</figcaption></figure>')
    if not figures:
        lines.append("<p>No experiment has key metrics on two nights yet.</p>")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- page

def write_index(outdir: Path, batch_summary: Mapping[str, Any], history: Sequence[Mapping[str, Any]] | None = None,
                *, regression_threshold: float = 0.10) -> Path:
    """Write ``outdir/index.html`` for a batch (atomic) and return its path.

    Args:
        outdir: the batch's output folder; links point to ``runs/<key>/...``
            files inside it, only to those that exist.
        batch_summary: the batch summary (``OUT/summary.json``, batch schema).
        history: earlier nights, oldest first (``history.load_history``), with or
            without tonight; None when no history is kept.
        regression_threshold: relative worsening of a key metric flagged as a
            regression (0.10 = 10%).
    """
    outdir = Path(outdir)
    logs = list(batch_summary.get("logs") or [])
    nights = with_tonight(history, batch_summary) if history is not None else [batch_summary]
    found = regressions(nights, regression_threshold)
    found_by_key: dict[str, list[Regression]] = {}
    for item in found:
        found_by_key.setdefault(item.key, []).append(item)
    title = f"Batch index {batch_summary.get('finished') or ''}".strip()
    body = "".join([
        _header(batch_summary),
        _regressions_section(found, len(nights), regression_threshold),
        _errors_section(_ordered_logs(logs)),
        _logs_section(outdir, logs, found_by_key, len(nights) >= 2),
        _pairs_section(logs),
        _nights_section(nights, found_by_key),
        _trends_section(nights, found, history is not None),
    ])
    page = (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f"<title>{_e(title)}</title>\n<style>\n{_CSS}\n</style>\n</head>\n<body>\n{body}"
        f"<script>\n{SORT_SCRIPT}\n</script>\n</body>\n</html>\n"
    )
    target = outdir / INDEX_NAME
    with atomic_output(target) as stream:
        stream.write(page.encode("utf-8"))
    return target
