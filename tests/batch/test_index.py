"""Batch index page (pipeline.batch.index): rows, order, links, pairs, history, trends."""

from __future__ import annotations

import base64
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

from pipeline.batch.index import SORT_SCRIPT, write_index


def _log(key: str, *, state: str = "passed", metrics: dict | None = None, criteria: list | None = None,
         experiment: str | None = None, mode: str | None = "sensors", name: str | None = None) -> dict:
    """A ``logs[]`` record of the batch schema (spec); ``experiment`` defaults to the key."""
    return {"input": f"/data/{key}.mcap", "name": name or f"{key}.mcap", "key": key, "sha256": None,
            "state": state, "reused": False, "status": {"passed": 0, "failed": 1}.get(state, 2),
            "error": {"type": "TruncatedLogError", "message": f"{name or key}: no complete message"}
            if state == "error" else None,
            "rig": None if state == "error" else "festo_slt20",
            "experiment": None if state == "error" else (experiment or key),
            "mode": None if state == "error" else mode, "kind": "pneumatic_servo",
            "completeness": None if state == "error" else "complete", "warnings": [],
            "criteria": criteria or [], "metrics": metrics or {},
            "report": None if state == "error" else f"runs/{key}/report.html",
            "summary": None if state == "error" else f"runs/{key}/summary.json",
            "seconds": 1.0, "peak_rss_bytes": None}


def _batch(finished: str, logs: list[dict]) -> dict:
    states = [log["state"] for log in logs]
    counts = {s: states.count(s) for s in ("passed", "failed", "error")}
    return {"schema_version": "1.0", "kind": "pipeline-batch", "software_version": "0.1.0",
            "started": finished.replace("T02", "T01"), "finished": finished,
            "status": 2 if counts["error"] else (1 if counts["failed"] else 0),
            "counts": {**counts, "skipped": 0, "total": len(logs)}, "options": {}, "logs": logs}


def _failed(name: str) -> dict:
    return {"name": name, "passed": False, "value": 0.2, "threshold": 0.1, "unit": "", "reason": None}


def _tonight_logs(tracking_sensors: float = 1.0e-3) -> list[dict]:
    return [
        _log("pneu_sine_2hz_sensors_mcap", name="pneu_sine_2hz_sensors.mcap", experiment="pneu_sine_2hz_sensors",
             metrics={"tracking_rms": tracking_sensors, "observer_max_error": 30397.5, "bandwidth": None}),
        _log("pneu_sine_2hz_observer_mcap", name="pneu_sine_2hz_observer.mcap", mode="observer",
             experiment="pneu_sine_2hz_observer", metrics={"tracking_rms": 1.1e-3, "observer_max_error": 40530.0},
             state="failed", criteria=[_failed("tracking_indistinguishable")]),
        _log("a_broken_mcap", name="a_broken.mcap", state="error"),
        _log("ch2_vessel_open_1s_mcap", name="ch2_vessel_open_1s.mcap", mode="open_loop",
             experiment="ch2_vessel_open_1s", metrics={"replay_nrmse": 0.05, "peak_pressure": 362005.0}),
        _log("zz_sweep_mcap", name="zz_sweep.mcap", metrics={"bandwidth": 5.0}, state="failed",
             criteria=[_failed("sweep_bandwidth"), {**_failed("replay_agreement"), "passed": True}]),
        _log("b_empty_csv", name="b_empty.csv", state="error"),
    ]


class _Page(HTMLParser):
    """Collects hrefs, img srcs, script count and the rows of each table by id."""

    def __init__(self) -> None:
        super().__init__()
        self.hrefs: list[str] = []
        self.images: list[str] = []
        self.scripts = 0
        self.tables: dict[str, list[list[str]]] = {}
        self._table: str | None = None
        self._in_body = False
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "a" and "href" in attrs:
            self.hrefs.append(attrs["href"])
        elif tag == "img":
            self.images.append(attrs["src"])
        elif tag == "script":
            self.scripts += 1
        elif tag == "table":
            self._table = attrs.get("id")
            self.tables[self._table] = []
        elif tag == "tbody":
            self._in_body = True
        elif tag == "tr" and self._in_body:
            self.tables[self._table].append([])
        elif tag == "td" and self._in_body:
            self._cell = []

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            self.tables[self._table][-1].append(" ".join("".join(self._cell).split()))
            self._cell = None
        elif tag == "tbody":
            self._in_body = False

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data + " ")


def _outdir(tmp_path: Path, logs: list[dict], *, missing_report: str | None = None) -> Path:
    out = tmp_path / "out"
    for log in logs:
        if log["state"] != "error":
            folder = out / "runs" / log["key"]
            folder.mkdir(parents=True)
            (folder / "summary.json").write_text("{}")
            if log["key"] != missing_report:
                (folder / "report.html").write_text("<html></html>")
    (out / "summary.json").parent.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text("{}")
    return out


def _parse(path: Path) -> tuple[str, _Page]:
    text = path.read_text(encoding="utf-8")
    page = _Page()
    page.feed(text)
    return text, page


def test_rows_order_links_and_offline(tmp_path):
    logs = _tonight_logs()
    summary = _batch("2026-12-12T02:00:00Z", logs)
    out = _outdir(tmp_path, logs, missing_report="ch2_vessel_open_1s_mcap")
    path = write_index(out, summary, None)
    assert path == out / "index.html"
    text, page = _parse(path)
    rows = page.tables["logs"]
    assert len(rows) == len(logs)
    # failures first: error, failed, passed; then by name
    assert [row[0].split()[0] for row in rows] == [
        "a_broken.mcap", "b_empty.csv", "pneu_sine_2hz_observer.mcap", "zz_sweep.mcap",
        "ch2_vessel_open_1s.mcap", "pneu_sine_2hz_sensors.mcap"]
    assert [row[5] for row in rows] == ["error", "error", "failed", "failed", "passed", "passed"]
    # failed criteria listed, errors with type and message (in the row and in the errors list)
    assert rows[3][6] == "sweep_bandwidth"
    assert rows[0][6] == "TruncatedLogError: a_broken.mcap: no complete message"
    assert "Errors (2)" in text and text.count("b_empty.csv: no complete message") == 2
    # every link is relative and points to an existing file (or an anchor on the page)
    files = [h for h in page.hrefs if not h.startswith("#")]
    assert files and all(not re.match(r"^[a-z]+:", h) and not h.startswith("/") for h in files)
    assert all((out / h).is_file() for h in files)
    anchors = set(re.findall(r'id="([^"]+)"', text))
    assert all(h[1:] in anchors for h in page.hrefs if h.startswith("#"))
    assert "runs/pneu_sine_2hz_sensors_mcap/report.html" in files
    assert "runs/ch2_vessel_open_1s_mcap/report.html" not in files  # not written: no link
    assert "runs/ch2_vessel_open_1s_mcap/summary.json" in files
    assert "http://" not in text and "https://" not in text
    assert page.scripts == 1 and text.count(SORT_SCRIPT) == 1
    # no history: no regressions, night or trend sections
    assert "Regressions" not in text and "Trends" not in text and "Tonight vs last night" not in text
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_metrics_in_display_units(tmp_path):
    logs = _tonight_logs()
    out = _outdir(tmp_path, logs)
    text, page = _parse(write_index(out, _batch("2026-12-12T02:00:00Z", logs), None))
    header = re.search(r'<table class="sortable" id="logs"><thead><tr>(.*?)</tr>', text).group(1)
    columns = [re.sub(r"<[^>]+>", "", h) for h in re.findall(r"<th[^>]*>.*?</th>", header)]
    # only metrics some log has, each with its display unit
    assert "tracking_rms [mm]" in columns and "observer_max_error [atm]" in columns
    assert "replay_nrmse [%]" in columns and "peak_pressure [kPa]" in columns and "bandwidth [Hz]" in columns
    assert not any(c.startswith("cd_fit") or c.startswith("reservoir") for c in columns)
    row = next(r for r in page.tables["logs"] if r[0].startswith("pneu_sine_2hz_sensors"))
    assert row[columns.index("tracking_rms [mm]")] == "1"
    assert row[columns.index("observer_max_error [atm]")] == "0.3"
    vessel = next(r for r in page.tables["logs"] if r[0].startswith("ch2_vessel"))
    assert vessel[columns.index("replay_nrmse [%]")] == "5"
    assert vessel[columns.index("peak_pressure [kPa]")] == "362"


def test_pairs_sensors_vs_observer(tmp_path):
    logs = _tonight_logs()
    out = _outdir(tmp_path, logs)
    _text, page = _parse(write_index(out, _batch("2026-12-12T02:00:00Z", logs), None))
    pairs = page.tables["pairs"]
    assert len(pairs) == 1
    experiment, sensors, observer, states, *cells = pairs[0]
    assert (experiment, sensors, observer) == ("pneu_sine_2hz", "pneu_sine_2hz_sensors_mcap",
                                               "pneu_sine_2hz_observer_mcap")
    assert states == "passed / failed"
    assert "1 \u2192 1.1 (\u0394 +0.1, +10.0%)" in cells  # tracking_rms in mm
    assert "0.3 \u2192 0.4 (\u0394 +0.1, +33.3%)" in cells  # observer_max_error in atm


def test_pairs_by_mode_metadata(tmp_path):
    logs = [_log("run1", experiment="step", mode="sensors", metrics={"tracking_rms": 2e-3}),
            _log("run2", experiment="step", mode="observer", metrics={"tracking_rms": 1e-3}),
            _log("run3", experiment="lonely", mode="sensors")]
    out = _outdir(tmp_path, logs)
    _text, page = _parse(write_index(out, _batch("2026-12-12T02:00:00Z", logs), None))
    assert [row[:3] for row in page.tables["pairs"]] == [["step", "run1", "run2"]]
    assert page.tables["pairs"][0][4] == "2 \u2192 1 (\u0394 -1, -50.0%)"


def test_history_regressions_nights_and_trends(tmp_path):
    nights = [_batch(f"2026-12-{day:02d}T02:00:00Z", _tonight_logs(tracking_sensors=1.0e-3 + 1e-5 * i))
              for i, day in enumerate((9, 10, 11))]  # 2026-12-09 ... 11
    tonight_logs = _tonight_logs(tracking_sensors=1.5e-3)  # +48%: a regression
    tonight_logs[3]["metrics"]["replay_nrmse"] = 0.04  # better: not a regression
    tonight = _batch("2026-12-12T02:00:00Z", tonight_logs)
    out = _outdir(tmp_path, tonight_logs)
    text, page = _parse(write_index(out, tonight, nights))
    # the regression table at the top lists the worse metric, in display units
    regressions = page.tables["regressions"]
    assert [(row[1], row[3]) for row in regressions] == [("pneu_sine_2hz_sensors_mcap", "tracking_rms")]
    assert regressions[0][4:] == ["1.02 mm", "1.5 mm", "+47.1%"]
    assert text.index("Regressions since the previous night") < text.index('id="logs"')
    # ... and is flagged in its row
    row = next(r for r in page.tables["logs"] if r[0].startswith("pneu_sine_2hz_sensors"))
    assert row[-3] == "\u25bc tracking_rms"
    assert sum(1 for r in page.tables["logs"] if "\u25bc" in r[-3]) == 1
    # tonight vs last night: one row per log present both nights
    assert len(page.tables["nights"]) == len(tonight_logs)
    sensors = next(r for r in page.tables["nights"] if r[0] == "pneu_sine_2hz_sensors_mcap")
    assert "1.02 \u2192 1.5 (\u0394 +0.48, +47.1%) \u25bc" in sensors
    # one trend PNG per experiment with metrics (4 experiments have metrics; errors have none)
    assert "<h2>Trends</h2>" in text
    pngs = [src for src in page.images if src.startswith("data:image/png;base64,")]
    assert len(pngs) == len(page.images) == 4
    assert all(base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n" for src in pngs)
    assert "http://" not in text and "https://" not in text and page.scripts == 1


def test_history_of_one_night_has_no_trends(tmp_path):
    logs = _tonight_logs()
    tonight = _batch("2026-12-12T02:00:00Z", logs)
    out = _outdir(tmp_path, logs)
    # the runner may have saved tonight already: it is not compared with itself
    text, page = _parse(write_index(out, tonight, [tonight]))
    assert "regressions" not in page.tables and "nights" not in page.tables and not page.images
    assert "start with the second night" in text


def test_deterministic(tmp_path):
    nights = [_batch("2026-12-11T02:00:00Z", _tonight_logs(1.0e-3))]
    tonight = _batch("2026-12-12T02:00:00Z", _tonight_logs(1.2e-3))
    out = _outdir(tmp_path, tonight["logs"])
    first = write_index(out, tonight, nights).read_bytes()
    second = write_index(out, json.loads(json.dumps(tonight)), json.loads(json.dumps(nights))).read_bytes()
    assert first == second
    assert b"2026-12-12T02:00:00Z" in first


@pytest.mark.parametrize("threshold, flagged", [(0.10, True), (0.30, False)])
def test_regression_threshold_option(tmp_path, threshold, flagged):
    nights = [_batch("2026-12-11T02:00:00Z", _tonight_logs(1.0e-3))]
    tonight = _batch("2026-12-12T02:00:00Z", _tonight_logs(1.2e-3))
    out = _outdir(tmp_path, tonight["logs"])
    _text, page = _parse(write_index(out, tonight, nights, regression_threshold=threshold))
    assert bool(page.tables.get("regressions")) is flagged


def test_real_small_batch_index_junit_history(tmp_path):
    """Two nights of a real batch (runner + run_log, no per-log reports): index, JUnit and history agree."""
    import shutil
    import xml.etree.ElementTree as ET

    from pipeline.batch import BatchOptions, run_batch

    datasets = Path(__file__).resolve().parents[2] / "datasets"
    inputs = tmp_path / "in"
    inputs.mkdir()
    shutil.copyfile(datasets / "ch2_vessel_open_1s.mcap", inputs / "ch2_vessel_open_1s.mcap")  # fails a criterion
    (inputs / "empty.mcap").write_bytes(b"")
    out, history = tmp_path / "out", tmp_path / "history"
    options = BatchOptions(workers=1, history=history, report=False, progress="none")
    run_batch([inputs], out, options)
    run_batch([inputs], out, options)  # the next night: every log reused, one more history file
    summary = json.loads((out / "summary.json").read_text())
    assert len(list(history.glob("*.json"))) == 2

    text, page = _parse(out / "index.html")
    assert len(page.tables["logs"]) == len(summary["logs"]) == 2
    assert [row[5] for row in page.tables["logs"]] == ["error", "failed"]
    files = [h for h in page.hrefs if not h.startswith("#")]
    assert "runs/ch2_vessel_open_1s_mcap/summary.json" in files and all((out / h).is_file() for h in files)
    assert "http://" not in text and "https://" not in text and page.scripts == 1
    assert "regressions" not in page.tables and "Regressions since the previous night" in text  # "None."
    assert len(page.tables["nights"]) == 2
    assert len(page.images) == 1  # one trend per experiment with metrics (the empty log has none)

    root = ET.parse(out / "junit.xml").getroot()
    criteria = [c for log in summary["logs"] for c in log["criteria"]]
    assert int(root.get("tests")) == len(summary["logs"]) + len(criteria)
    assert int(root.get("failures")) == sum(c["passed"] is False for c in criteria) >= 1
    assert int(root.get("errors")) == summary["counts"]["error"] == 1
    assert int(root.get("skipped")) == sum(c["passed"] is None for c in criteria)
