"""Long-log benchmark helpers: exponent fit, tiling on a continuous axis, progress bars (not timed)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.bench.labday import tiled_dataset
from pipeline.bench.longlog import SKIP_SECONDS, tile_bounds
from pipeline.bench.scaling import fit_exponent
from pipeline.progress import StageBar, bar, wanted


def test_fit_exponent_recovers_a_power_law():
    n = [1e5, 2e5, 4e5, 8e5]
    assert fit_exponent(n, [3e-6 * k**1.5 for k in n]) == pytest.approx(1.5, abs=1e-9)
    assert fit_exponent(n, [2e-6 * k for k in n]) == pytest.approx(1.0, abs=1e-9)
    assert fit_exponent([1e5], [1.0]) is None


def test_stage_table_fits_cpu_and_wall_exponents_of_synthetic_runs():
    """Synthetic timings (not timed): CPU a n^1.05, wall a n^1.6 (a loaded machine), a streaming-style stage with
    CPU only; each exponent recovered, the too-short stage not fitted, the target judged on CPU."""
    from pipeline.bench.scaling import _judged, stage_table

    n = [150_001, 300_001, 600_001, 1_200_001]
    runs = [{"samples": k, "seconds": 4e-5 * k, "cpu_seconds": 3e-5 * k,
             "timings": {"condition": 2e-9 * k**1.6, "tracking": 1e-9 * k,
                         "cpu": {"condition": 5e-6 * k**1.05, "tracking": 1e-9 * k, "windows": 1e-7 * k**1.3}}}
            for k in n]
    table = stage_table(runs)
    assert table["condition"]["cpu_exponent"] == pytest.approx(1.05, abs=1e-9)
    assert table["condition"]["exponent"] == pytest.approx(1.6, abs=1e-9)
    assert table["condition"]["cpu_us_per_sample"][0] == pytest.approx(1e6 * 5e-6 * n[0]**0.05)
    assert table["tracking"]["cpu_exponent"] is None and table["tracking"]["exponent"] is None  # under 10 ms
    assert table["windows"]["cpu_exponent"] == pytest.approx(1.3, abs=1e-9) and table["windows"]["exponent"] is None
    assert table["total"]["cpu_exponent"] == pytest.approx(1.0, abs=1e-9)
    assert "cpu" not in table
    judged = _judged(table, runs)
    assert judged["max_cpu_exponent"] == pytest.approx(1.3) and not judged["meets_target"]
    del runs[0]["timings"]["cpu"]["windows"], runs[1]["timings"]["cpu"]["windows"]
    table = stage_table(runs)
    assert table["windows"]["cpu_exponent"] is None  # missing on some runs: not fitted
    assert _judged(table, runs)["meets_target"]  # 1.05 <= 1.1; the wall exponent 1.6 does not count


def test_fastest_keeps_each_stages_smallest_seconds():
    from pipeline.bench.scaling import fastest

    a = {"samples": 10, "seconds": 5.0, "cpu_seconds": 2.0, "peak_rss_bytes": 100,
         "timings": {"audit": 1.0, "ingest": 3.0, "cpu": {"audit": 0.5, "ingest": 2.5}}}
    b = {"samples": 10, "seconds": 4.0, "cpu_seconds": 3.0, "peak_rss_bytes": 90,
         "timings": {"audit": 2.0, "ingest": 1.0, "cpu": {"audit": 0.7, "ingest": 1.5}}}
    f = fastest([a, b, {"error": "killed"}])
    assert f["timings"] == {"audit": 1.0, "ingest": 1.0, "cpu": {"audit": 0.5, "ingest": 1.5}}
    assert (f["seconds"], f["cpu_seconds"], f["peak_rss_bytes"]) == (4.0, 2.0, 100) and len(f["repeats"]) == 3


def test_tile_is_a_whole_number_of_periods_after_the_start_up():
    t = np.arange(70_001) * 1e-3
    a, b = tile_bounds(t, 0.5)
    assert t[a] == pytest.approx(SKIP_SECONDS)
    assert ((b - a) * 1e-3 / 0.5) == pytest.approx(round((b - a) * 1e-3 / 0.5))


def test_tiled_dataset_is_continuous_and_periodic(tmp_path):
    from pipeline.ingest import read_log

    path, built = tiled_dataset(tmp_path, "pneu_sine_2hz_sensors", 20.0)
    assert built > 0 and tiled_dataset(tmp_path, "pneu_sine_2hz_sensors", 20.0) == (path, 0.0)  # cached
    log = read_log(path)
    t = log.time
    assert t.size == 20_001 and np.allclose(np.diff(t), 1e-3, atol=1e-9)  # no gap, no repeated stamp
    ref = log.channel("position_desired")
    tile = 6000  # 8 s log minus its first 2 s: 12 periods of 0.5 s
    assert np.array_equal(ref[:tile], ref[tile:2 * tile])
    assert log.metadata["tracking_start"] in (0, 0.0, "0.0")


def test_progress_bars_only_when_asked(capsys):
    assert wanted(True) and not wanted(False)
    assert list(bar(range(3), "derivative 1", False)) == [0, 1, 2]
    assert capsys.readouterr().err == ""
    assert list(bar(range(3), "derivative 1", True)) == [0, 1, 2]
    stages = StageBar(2, True)
    stages.done("condition", 1.0)
    stages.close()
    err = capsys.readouterr().err
    assert "derivative 1" in err and "condition" in err


def test_block_writer_gives_the_whole_writer_bytes(tmp_path):
    """write_derived_mcap_blocks == write_derived_mcap on the same rows (NaN runs, blocks of whole messages)."""
    from pipeline.logformat.derived import write_derived_mcap, write_derived_mcap_blocks

    rng = np.random.default_rng(3)
    n = 7_531
    t = np.arange(n) * 1e-3 + 0.25
    names = ["position", "pressure_a", "pressure_b"]
    values = np.column_stack([rng.normal(0, 0.01, n), rng.normal(3e5, 1e3, n), rng.normal(2e5, 1e3, n)])
    values[1200:3400, 1] = np.nan  # a whole message and parts of two absent
    values[5000, 2] = np.inf  # an infinite estimate is an absent sample
    meta = {"experiment": "x", "duration": 7.53, "start_time_ns": 10**18}
    whole = write_derived_mcap(dict(zip(names, values.T)), t, tmp_path / "whole.mcap", meta)
    for rows in (1000, 3000, 7000):
        blocks = ((t[a:a + rows], values[a:a + rows]) for a in range(0, n, rows))
        part = write_derived_mcap_blocks(names, blocks, tmp_path / f"blocks{rows}.mcap", meta)
        assert part.read_bytes() == whole.read_bytes(), rows


def test_streaming_tiler_gives_the_in_memory_tiler_bytes(tmp_path, monkeypatch):
    """write_tiled (block by block) == write_tiled_in_memory (np.tile of every column) for the same duration."""
    from pathlib import Path

    from pipeline.bench import longlog
    from pipeline.run import read_input

    log = read_input(Path(__file__).resolve().parents[2] / "datasets" / "pneu_sine_2hz_sensors.mcap")
    cols = {c: log.channel(c) for c in log.data.columns}
    meta = {k: v for k, v in log.metadata.items() if isinstance(v, (str, int, float, bool))
            and k not in ("sha256", "source_file", "source_format")}
    monkeypatch.setattr(longlog, "SKIP_SECONDS", 2.0)
    monkeypatch.setattr(longlog, "_segment", lambda experiment, folder: (log.time, cols, meta, ["w"]))
    longlog.write_tiled_in_memory(tmp_path / "whole.mcap", "pneu_sine_2hz_sensors", 20.5, tmp_path)
    longlog.write_tiled(tmp_path / "blocks.mcap", "pneu_sine_2hz_sensors", 20.5, tmp_path, block_rows=4000)
    assert (tmp_path / "blocks.mcap").read_bytes() == (tmp_path / "whole.mcap").read_bytes()
    tiled = read_input(tmp_path / "blocks.mcap")
    assert np.array_equal(tiled.time, np.arange(20_501) / 1000.0)  # exactly on the 1 kHz grid
