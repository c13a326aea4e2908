"""The ``report`` and ``book`` bench areas at a tiny scale: structure and bookkeeping, never speed."""

import json
from pathlib import Path

from pipeline.bench import report, suite

DATASETS = Path(__file__).resolve().parents[2] / "datasets"


def test_areas_are_listed():
    assert suite.AREAS["report"] == ("pipeline.bench.report", "run_report_benchmark")
    assert suite.AREAS["book"] == ("pipeline.bench.report", "run_book_benchmark")


def test_report_area_tiny(tmp_path):
    out = report.run_report_benchmark(tmp_path / "report", scale=0.01, datasets=["ch2_cyl_1in_exhaust.mcap"],
                                      log_cache=tmp_path / "cache", baseline_repeats=1,
                                      warmup=False)
    json.dumps(out)
    assert [r["log"] for r in out["reports"]][0] == "ch2_cyl_1in_exhaust.mcap"
    assert len(out["reports"]) == 2 and out["reports"][1]["duration_s"] == 6.0
    for one in out["reports"]:
        html = tmp_path / "report" / "runs" / (Path(one["log"]).stem if one is out["reports"][0] else "long_log")
        assert (html / "report.html").stat().st_size == one["html_bytes"] > out["baseline_html_bytes"]
        assert one["render_seconds"] > 0
    names = [f["name"] for f in out["figures"]]
    assert len(names) == 3 and names[-1].endswith("report.html size")
    # per-dataset reports are judged against the 6 s limit; the shortened long log is not judged
    assert out["figures"][0]["absolute_limit"] == report.REPORT_SECONDS_LIMIT
    assert out["figures"][1]["ok"] is None and out["figures"][2]["ok"] is None
    size = out["figures"][2]
    long_html = tmp_path / "report" / "runs" / "long_log" / "report.html"
    assert size["value"] == long_html.stat().st_size and size["baseline"] == out["baseline_html_bytes"]
    # measured: the shortened long log's report is 4.97x the empty notebook's export (figures embedded as PNG)
    assert 4.0 < size["ratio"] < 6.0, size["ratio"]
    text = report.format_benchmark(out)
    assert "empty notebook" in text and "ch2_cyl_1in_exhaust" in text and "MB" in text


def test_book_area_tiny(tmp_path):
    out = report.run_book_benchmark(tmp_path, scale=0.01, datasets_dir=DATASETS, families=["2-9"])
    json.dumps(out)
    assert out["families"] == ["2-9"] and out["workers"] == 2
    assert (tmp_path / "book" / "index.html").is_file()
    assert out["figures"][0]["ok"] is None  # only the whole book is judged against 180 s
    assert out["seconds"] > 0 and out["runs"] == 1 and out["figures"][0]["baseline"] > 0
    assert (tmp_path / "book" / "runs" / "ch2_cyl_variable_stroke" / "report.html").is_file()
    assert "figure book" in report.format_benchmark(out)
