"""The report's figures of a long (streamed) log from min/max envelopes: exact, bounded, and used.

- the accumulated envelopes equal :func:`pipeline.report.plotting.envelope` of the whole series
  (random series with NaN runs and ties, split at random window edges; bins longer than a window);
- coarser point budgets give the exact envelope of merged bins;
- a streamed 40 s log (tiled from a shipped dataset by the lab-day tiler): every derived.parquet
  channel's and every plotted difference's envelope equals the whole-log envelope of
  derived.parquet; the report renders with derived.parquet deleted; a whole-log rerun into the
  same folder removes the envelopes;
- the memory of the accumulator and of the report's figures does not grow with the log (tracemalloc).
"""

from __future__ import annotations

import json
import shutil
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from pipeline.report.envelopes import (
    BINS,
    ENVELOPES_NAME,
    bin_samples,
    difference_name,
    load_envelopes,
    plotted_differences,
)
from pipeline.report.plotting import envelope
from pipeline.streaming.envelopes import EnvelopeAccumulator


def _frame(n: int, rng: np.random.Generator, t0: float = 0.25) -> pd.DataFrame:
    y = rng.normal(size=n)
    y[100:130] = np.nan          # a NaN run inside a bin
    y[n // 3:n // 3 + 4 * bin_samples(n)] = np.nan  # whole bins of NaN
    y[777] = np.nan
    y[-3:] = 7.0                 # a tie at the maximum
    ties = np.round(rng.normal(size=n), 1)  # many equal minima / maxima in a bin
    index = pd.Index(t0 + np.arange(n) / 1000.0, name="time")
    return pd.DataFrame({"position": y, "position_desired": ties, "pressure_a": rng.normal(3e5, 1e3, n)}, index=index)


def _fed(frame: pd.DataFrame, cuts: list[int]) -> EnvelopeAccumulator:
    acc = EnvelopeAccumulator(len(frame))
    for a, b in zip(cuts[:-1], cuts[1:]):
        acc.feed(frame.iloc[a:b])
    return acc


@pytest.mark.parametrize("n, windows", [(33_001, 7), (40_001, 40), (2_500_003, 5)])
def test_accumulated_envelopes_equal_the_whole_series_envelope(n, windows):
    rng = np.random.default_rng(n)
    frame = _frame(n, rng)
    cuts = [0, *np.sort(rng.choice(np.arange(1, n), windows - 1, replace=False)).tolist(), n]
    env = _fed(frame, cuts).result({"position": "m"}, {"experiment": "x"})
    assert env.columns == ["position", "position_desired", "pressure_a", difference_name("position", "position_desired")]
    assert env.units[difference_name("position", "position_desired")] == "m"
    t = frame.index.to_numpy()
    for name in env.columns:
        y = (frame["position"] - frame["position_desired"]).to_numpy() if " - " in name else frame[name].to_numpy()
        te, ye = env.points(name, 2 * BINS)
        tr, yr = envelope(t, y, 2 * BINS)
        np.testing.assert_array_equal(te, tr, err_msg=name)
        np.testing.assert_array_equal(ye, yr, err_msg=name)  # NaN where NaN (a gap stays a gap)


def test_a_coarser_budget_is_the_exact_envelope_of_merged_bins():
    n = 100_003
    frame = _frame(n, np.random.default_rng(5))
    env = _fed(frame, [0, 12_345, 70_000, n]).result({}, {})
    y, t = frame["position"].to_numpy(), frame.index.to_numpy()
    budget = 600
    g = -(-(-(-n // env.bin_samples)) // (budget // 2))
    width = g * env.bin_samples
    want_t, want_y = [], []
    for a in range(0, n, width):  # the reference: numpy over bins of `width` samples, envelope()'s picks
        block = y[a:a + width]
        finite = ~np.isnan(block)
        picks = set()
        if finite.any():
            picks |= {a + int(np.nanargmin(block)), a + int(np.nanargmax(block))}
        if (~finite).any():
            picks.add(a + int(np.argmax(~finite)))
        for i in sorted(picks):
            want_t.append(t[i])
            want_y.append(y[i])
    te, ye = env.points("position", budget)
    assert te.size <= budget + np.isnan(ye).sum()
    np.testing.assert_array_equal(te, want_t)
    np.testing.assert_array_equal(ye, want_y)


def test_the_accumulator_checks_the_row_count():
    frame = _frame(40_000, np.random.default_rng(1))
    acc = _fed(frame, [0, 20_000])
    with pytest.raises(ValueError, match="20000 rows fed"):
        acc.result({}, {})
    with pytest.raises(ValueError, match="more rows"):
        acc.feed(frame)


# ---------------------------------------------------------------------------------------------- a streamed run


@pytest.fixture(scope="module")
def streamed(tmp_path_factory):
    from pipeline.bench.labday import tiled_dataset
    from pipeline.run import run_log

    folder = tmp_path_factory.mktemp("envelopes")
    log, _ = tiled_dataset(folder, "pneu_sine_2hz_sensors", 40.0)  # over one 2**15-sample spectrum: it streams
    result = run_log(log, folder / "out", report=False, chunk_seconds=10.0)
    assert not any("streaming: not used" in w for w in result.summary["warnings"])
    return log, folder / "out", result


def test_streamed_envelopes_equal_the_envelopes_of_derived_parquet(streamed):
    _, out, result = streamed
    assert result.summary["outputs"]["envelopes"] == ENVELOPES_NAME
    assert not any("report" in w for w in result.summary["warnings"])  # no "use --no-report" warning any more
    derived = pq.read_table(out / "derived.parquet").to_pandas()
    env = load_envelopes(out)
    columns = [c for c in derived.columns if c != "time"]
    pairs = plotted_differences(columns)
    assert ("observer/energy/pressure_a", "pressure_a") in pairs and ("position", "position_desired") in pairs
    assert env.columns == columns + [difference_name(a, b) for a, b in pairs]
    assert env.samples == len(derived) and env.t_first == derived["time"].iloc[0]
    assert env.tags["source_sha256"] == result.summary["source"]["sha256"]
    t = derived["time"].to_numpy()
    for name in columns + [difference_name(a, b) for a, b in pairs]:
        a, _, b = name.partition(" - ")
        y = derived[a].to_numpy() - derived[b].to_numpy() if b else derived[name].to_numpy()
        te, ye = env.points(name, 2 * BINS)
        tr, yr = envelope(t, y, 2 * BINS)
        np.testing.assert_array_equal(te, tr, err_msg=name)  # exact: the same samples
        np.testing.assert_array_equal(ye, yr, err_msg=name)


def test_the_streamed_report_renders_without_derived_parquet(streamed, tmp_path):
    from pipeline.report import figures, render_report

    _, out, result = streamed
    run_dir = tmp_path / "run"
    shutil.copytree(out, run_dir)
    keys_whole = [f.key for f in figures.report_figures(result.summary, figures.load_derived(run_dir))]
    (run_dir / "derived.parquet").unlink()  # proof: the report cannot read it
    made = figures.report_figures(result.summary, figures.load_plot_data(run_dir))
    assert [f.key for f in made] == keys_whole  # the same figures, from the envelopes
    assert {"pressure_energy", "position", "replay", "derivatives"} <= set(keys_whole)
    html = render_report(run_dir).read_text(encoding="utf-8")
    assert html.count("data:image/png;base64") >= len(keys_whole)


def test_a_whole_log_rerun_removes_the_envelopes(streamed, tmp_path):
    from pipeline.run import run_log

    log, out, _ = streamed
    again = tmp_path / "again"
    shutil.copytree(out, again)
    run_log(log, again, report=False, write_mcap=False)  # whole-log: no envelopes, a stale one removed
    assert not (again / ENVELOPES_NAME).exists()


# ---------------------------------------------------------------------------------------------- bounded memory


def _peak(fn) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_envelope_memory_does_not_grow_with_the_log(streamed, tmp_path):
    """The accumulator's state and the report's figures from its file: the same peak for 1x and 8x the log."""
    from pipeline.report import figures

    _, out, result = streamed
    window = pq.read_table(out / "derived.parquet").to_pandas().set_index("time").iloc[:10_000]
    peaks, sizes = [], []
    for reps in (4, 32):  # logs of 40 000 and 320 000 rows, fed in 10 000-row windows
        n = reps * len(window)
        acc = EnvelopeAccumulator(n)

        def feed(acc=acc, reps=reps):
            for k in range(reps):
                acc.feed(window.set_axis(window.index + k * len(window) / 1000.0, axis=0))

        feed_peak = _peak(feed)
        run_dir = tmp_path / f"x{reps}"
        run_dir.mkdir()
        acc.write(run_dir / ENVELOPES_NAME, {}, {})
        (run_dir / "summary.json").write_text(json.dumps(result.summary))
        report_peak = _peak(lambda: figures.report_figures(result.summary, figures.load_plot_data(run_dir)))
        peaks.append((feed_peak, report_peak))
        sizes.append((run_dir / ENVELOPES_NAME).stat().st_size)
    (feed_1, report_1), (feed_8, report_8) = peaks
    assert feed_8 < 1.2 * feed_1 and report_8 < 1.2 * report_1, peaks
    assert sizes[1] < 1.5 * sizes[0], sizes  # bins of 40 and of 320 samples: one row per bin either way
