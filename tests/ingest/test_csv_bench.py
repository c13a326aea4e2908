"""The CSV ingest benchmark runs at a tiny scale and reports each figure beside its baseline.

(No timing is asserted here: figures are measured by ``python -m pipeline bench``.)"""

from __future__ import annotations

import numpy as np

from pipeline.bench.ingest_csv import run_ingest_csv_benchmark, write_benchmark_csv
from pipeline.ingest import read_log


def test_benchmark_file_is_native_and_readable(tmp_path):
    path = write_benchmark_csv(tmp_path / "b.csv", rows=1000)
    log = read_log(path)
    assert log.data.shape == (1000, 8)
    assert np.allclose(np.diff(log.time), 1e-3, rtol=0, atol=1e-12)


def test_benchmark_reports_figures_with_baselines(tmp_path):
    result = run_ingest_csv_benchmark(tmp_path, scale=0.002, repeats=1)
    assert result["rows"] == 1200 and result["channels"] == 8
    names = [f["name"] for f in result["figures"]]
    assert names[:2] == ["read_csv time", "read_log time (whole ingest)"]
    for figure in result["figures"]:
        assert figure["value"] > 0 and figure["baseline"] > 0
    # both timings are against the same pyarrow run; the memory figures against the decoded frame
    assert result["figures"][0]["baseline"] == result["figures"][1]["baseline"]
    assert all(f["baseline"] == 1200 * 9 * 8 for f in result["figures"] if f["unit"] == "B")
    assert result["memory"]["read_log"]["decoded_bytes"] == 1200 * 9 * 8  # 8 float64 columns + the time index
