"""`run` writes report.html, and every number in its tables is the summary.json number (issue 5).

The tables are parsed back out of the rendered HTML (not out of the DataFrames), converted back to SI with pint,
and compared with summary.json to the precision shown.
"""

from __future__ import annotations

import html
import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import pytest

from pipeline.report.tables import KEY_METRIC_LABELS, KEY_METRIC_UNITS, key_metrics
from pipeline.run import run_log
from pipeline.units import ureg

DATASETS = Path(__file__).resolve().parents[2] / "datasets"


class _Tables(HTMLParser):
    """Every <table id=...> of a page as a list of rows of cell texts."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self._table: str | None = None
        self._row: list[str] | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table" and a.get("id"):
            self._table = a["id"]
            self.tables[self._table] = []
        elif tag == "tr" and self._table:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append(html.unescape("".join(self._cell)).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[self._table].append(self._row)
            self._row = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


@pytest.fixture(scope="module")
def run_out(tmp_path_factory):
    """A sensors-mode pneumatic run with its partner (so the pair criterion is evaluated), with the report."""
    d = tmp_path_factory.mktemp("run_report")
    for name in ("pneu_sine_2p5hz_sensors.mcap", "pneu_sine_2p5hz_observer.mcap"):
        shutil.copy(DATASETS / name, d / name)
    result = run_log(d / "pneu_sine_2p5hz_sensors.mcap", d / "out", write_mcap=False)
    page = (d / "out" / "report.html").read_text(encoding="utf-8")
    parser = _Tables()
    parser.feed(page)
    return result, page, parser.tables, d


def _close(shown: str, si_value: float, unit: str, shown_unit: str) -> bool:
    """``shown`` (a number in ``shown_unit``, printed to 4 significant digits) equals ``si_value`` [unit]."""
    number = float(shown)
    expected = ureg.Quantity(si_value, unit or "dimensionless").to(shown_unit or "dimensionless").magnitude
    return abs(number - expected) <= 6e-4 * max(abs(expected), 1e-12) + 1e-12


def test_report_written_and_listed(run_out):
    result, page, _, d = run_out
    assert result.paths["report.html"] == d / "out" / "report.html"
    assert result.summary["outputs"]["report"] == "report.html"
    saved = json.loads((d / "out" / "summary.json").read_text())
    assert saved["outputs"]["report"] == "report.html"
    assert result.report_seconds is not None and result.report_seconds > 0
    assert "<title>Validation report: pneu_sine_2p5hz_sensors</title>" in page


def test_criteria_table_is_the_summary(run_out):
    result, _, tables, _ = run_out
    rows = tables["criteria"]
    header, body = rows[0], rows[1:]
    col = {name: i for i, name in enumerate(header)}
    crit = result.summary["criteria"]
    assert len(body) == len(crit) > 5
    checked = 0
    for row, entry in zip(body, crit):
        assert row[col["criterion"]] == entry["name"]
        assert row[col["result"]] == {True: "PASS", False: "FAIL", None: "skipped"}[entry["passed"]]
        if entry["passed"] is None:
            continue
        shown_unit = row[col["unit"]]
        values = re.findall(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", row[col["value"]])
        si = entry["value"] if isinstance(entry["value"], list) else [entry["value"]]
        assert len(values) == len(si), (row, entry)
        for shown, v in zip(values, si):
            assert _close(shown, v, entry.get("unit") or "", "" if shown_unit == "1" else shown_unit), (row, entry)
            checked += 1
    assert checked >= 5


def test_key_metrics_table_is_the_summary(run_out):
    result, _, tables, _ = run_out
    rows = tables["metrics"]
    header, body = rows[0], rows[1:]
    col = {name: i for i, name in enumerate(header)}
    km = key_metrics(result.summary)
    shown = {row[col["key"]]: row for row in body}
    present = {k: v for k, v in km.items() if v is not None}
    assert set(shown) == set(present) and len(present) >= 5
    for key, value in present.items():
        row = shown[key]
        assert row[col["metric"]] == KEY_METRIC_LABELS[key]
        si_unit, display_unit = KEY_METRIC_UNITS[key]
        assert _close(row[col["value"]], value, si_unit, display_unit), (key, row, value)
    # spot-check one number against the raw summary path, not key_metrics
    assert km["tracking_rms"] == result.summary["metrics"]["tracking"]["rms_error"]


def test_header_names_source_and_sha(run_out):
    result, _, tables, _ = run_out
    header = {row[0]: row[1] for row in tables["header"][1:]}
    assert header["source sha256"] == result.summary["source"]["sha256"]
    assert header["completeness"] == "complete"
    assert result.summary["software_version"] in header["software version"]


def test_figures_embedded_and_small(run_out):
    _, page, _, _ = run_out
    images = re.findall(r'<img[^>]+src="data:image/png;base64,', page)
    assert len(images) >= 5  # pressures per observer, position, replay, derivatives ...
    assert len(page.encode()) < 5_000_000
    assert "Traceback" not in page and "<Figure size" not in page


def test_no_report_option(tmp_path):
    result = run_log(DATASETS / "ch2_vessel_open_2s.mcap", tmp_path / "o", write_mcap=False, report=False)
    assert not (tmp_path / "o" / "report.html").exists()
    assert result.summary["outputs"]["report"] is None and result.report_seconds is None
