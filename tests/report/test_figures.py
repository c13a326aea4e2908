"""pipeline.report.figures: the display envelope, and the report figures of real run outputs."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.lines import Line2D

from pipeline.report.figures import ReportFigure, envelope, load_derived, report_figures
from pipeline.units import from_si

# --- envelope ---------------------------------------------------------------------------------------


def _reference_envelope(t: np.ndarray, y: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """The documented rule, one bin at a time (slow, obvious): min, max, first NaN of each bin in time order."""
    n = y.size
    if n <= max_points:
        return t, y
    nbins = max_points // 2
    size = -(-n // nbins)
    keep: list[int] = []
    for start in range(0, n, size):
        seg = y[start:start + size]
        picks = set()
        finite = np.flatnonzero(~np.isnan(seg))
        if finite.size:
            picks.add(start + int(finite[np.argmin(seg[finite])]))
            picks.add(start + int(finite[np.argmax(seg[finite])]))
        nan = np.flatnonzero(np.isnan(seg))
        if nan.size:
            picks.add(start + int(nan[0]))
        keep.extend(sorted(picks))
    idx = np.array(keep, dtype=int)
    return t[idx], y[idx]


def test_envelope_point_count_bounded():
    t = np.linspace(0.0, 600.0, 600_001)  # a 10-minute log at 1 kHz
    y = np.random.default_rng(1).normal(size=t.size)
    te, ye = envelope(t, y, 2000)
    assert 1000 < te.size <= 2000
    assert te.size == ye.size


def test_envelope_keeps_a_one_sample_spike_either_way():
    t = np.arange(100_000) * 1e-3
    y = np.sin(t)
    y[31_337] = 25.0
    y[77_001] = -25.0
    te, ye = envelope(t, y, 500)
    assert ye.max() == 25.0 and te[np.argmax(ye)] == t[31_337]
    assert ye.min() == -25.0 and te[np.argmin(ye)] == t[77_001]


def test_envelope_time_monotone_and_samples_are_real():
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, size=54_321))  # uneven spacing, length not a multiple of the bins
    y = rng.normal(size=t.size)
    te, ye = envelope(t, y, 1000)
    assert np.all(np.diff(te) > 0)  # strictly: a sample is never kept twice
    idx = np.searchsorted(t, te)
    np.testing.assert_array_equal(t[idx], te)
    np.testing.assert_array_equal(y[idx], ye)


def test_envelope_keeps_nan_gaps():
    t = np.arange(100_000) * 1e-3
    y = np.cos(t)
    y[40_000:45_000] = np.nan  # a 5 s gap: ~50 bins of 100 samples, so several whole bins
    y[70_010] = np.nan  # one missing sample inside a bin
    te, ye = envelope(t, y, 2000)
    inside = (te >= t[40_000]) & (te < t[45_000])
    assert inside.any() and np.all(np.isnan(ye[inside]))  # nothing finite drawn inside the gap
    # the line is broken at the gap's start and at the lone missing sample
    assert np.isnan(ye[np.searchsorted(te, t[40_000])])
    assert t[70_010] in te[np.isnan(ye)]
    # finite values before and after the gap are still there
    assert np.isfinite(ye[te < t[40_000]]).all() and np.isfinite(ye[te >= t[45_000]][1:]).sum() > 500


def test_envelope_all_nan_is_nan():
    t = np.arange(10_000, dtype=float)
    te, ye = envelope(t, np.full(t.size, np.nan), 100)
    assert 0 < te.size <= 100 and np.isnan(ye).all()


def test_envelope_short_input_unchanged():
    t = np.linspace(0.0, 1.0, 1500)
    y = np.sin(t)
    te, ye = envelope(t, y, 2000)
    assert te is t and ye is y
    te, ye = envelope(t[:2000], y[:2000], 2000)
    np.testing.assert_array_equal(ye, y[:2000])


@pytest.mark.parametrize("n, max_points", [(2001, 2000), (10_007, 300), (99_999, 2000), (5_000, 7)])
def test_envelope_matches_the_bin_by_bin_rule(n, max_points):
    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    y = rng.normal(size=n)
    y[rng.integers(0, n, size=n // 50)] = np.nan
    y[n // 3: n // 3 + n // 10] = np.nan
    te, ye = envelope(t, y, max_points)
    tr, yr = _reference_envelope(t, y, max_points)
    np.testing.assert_array_equal(te, tr)
    np.testing.assert_array_equal(ye, yr)


def test_envelope_rejects_mismatched_input():
    with pytest.raises(ValueError):
        envelope(np.arange(10.0), np.arange(9.0))


# --- report figures of real runs ------------------------------------------------------------------

SERVO_SENSORS = "pneu_sine_2hz_sensors"
SERVO_OBSERVER = "pneu_sine_0p5hz_observer"
CHEMO = "chemo_sine_1hz_sensors"
SWEEP = "pneu_sweep_observer"
VESSEL = "ch2_vessel_open_1s"
WATER = "ch2_water_calibration"

SERVO_KEYS = {"pressure_energy", "pressure_force_error", "pressure_onboard", "position", "replay", "derivatives"}
EXPECTED = {
    SERVO_SENSORS: SERVO_KEYS,
    SERVO_OBSERVER: SERVO_KEYS,
    CHEMO: SERVO_KEYS | {"reservoir"},
    SWEEP: SERVO_KEYS | {"bode"},
    VESSEL: {"replay"},
    WATER: {"water_calibration"},
}
ABSENT = {
    SERVO_SENSORS: {"bode", "reservoir", "water_calibration"},
    SERVO_OBSERVER: {"bode", "reservoir"},
    CHEMO: {"bode"},
    SWEEP: {"reservoir"},
    VESSEL: {"pressure_energy", "bode", "water_calibration"},
    WATER: {"replay", "bode", "pressure_energy"},
}


@pytest.fixture(scope="module")
def figures_of(run_output, load_summary):
    """stem -> (summary, derived, {key: ReportFigure}) for the logs above, built once per module."""
    done = {}

    def get(stem):
        if stem not in done:
            summary = load_summary(stem)
            derived = load_derived(run_output(stem))
            figs = report_figures(summary, derived, max_points=600)
            done[stem] = (summary, derived, {f.key: f for f in figs}, figs)
        return done[stem]

    return get


def _lines(fig: ReportFigure) -> list[Line2D]:
    return [line for ax in fig.figure.axes for line in ax.lines]


@pytest.mark.parametrize("stem", list(EXPECTED))
def test_expected_figures_with_data(figures_of, stem):
    summary, derived, by_key, figs = figures_of(stem)
    assert EXPECTED[stem] <= set(by_key), f"missing {EXPECTED[stem] - set(by_key)}"
    assert not (ABSENT[stem] & set(by_key))
    assert len(by_key) == len(figs)  # keys unique
    for fig in figs:
        assert fig.title and fig.caption
        for ax in fig.figure.axes:
            sizes = [np.isfinite(np.asarray(line.get_ydata(), dtype=float)).sum() for line in ax.lines]
            assert max(sizes, default=0) > 0, f"{stem}/{fig.key}: an axes without data"


@pytest.mark.parametrize("stem", [SERVO_SENSORS, CHEMO, VESSEL])
def test_traces_are_downsampled_for_display_only(figures_of, stem):
    summary, derived, by_key, figs = figures_of(stem)
    assert len(derived) > 600
    longest = max(len(line.get_xdata()) for fig in figs for line in _lines(fig))
    assert 300 < longest <= 900  # 600 points plus at most one NaN marker per bin


@pytest.mark.parametrize("stem, reference", [(SERVO_SENSORS, "measured"), (SERVO_OBSERVER, "truth"),
                                             (CHEMO, "measured")])
def test_convergence_line_at_the_summary_value(figures_of, stem, reference):
    summary, derived, by_key, _ = figures_of(stem)
    t0 = float(derived["time"].iloc[0])
    for observer in ("energy", "force_error"):
        fig = by_key[f"pressure_{observer}"]
        for ch in "ab":
            expected = summary["metrics"]["observers"][observer][ch][reference]["convergence_time_absolute"]
            marks = [line for line in _lines(fig) if line.get_gid() == f"convergence_{ch}"]
            if expected is None:
                assert not marks
                continue
            assert len(marks) == 2  # on the pressure and on the error axes
            for line in marks:
                assert np.asarray(line.get_xdata(), dtype=float) == pytest.approx(t0 + expected, abs=1e-12)
            texts = " ".join(t.get_text() for ax in fig.figure.axes for t in ax.texts)
            assert f"{expected:.3f} s" in texts and f"{expected:.3f} s" in fig.caption


def test_observer_mode_has_no_measured_trace_and_errors_vs_truth(figures_of):
    summary, derived, by_key, _ = figures_of(SERVO_OBSERVER)
    labels = {line.get_label() for line in _lines(by_key["pressure_energy"])}
    assert "measured" not in labels and "truth (emulator)" in labels and "estimate - truth" in labels
    summary_s, _, by_key_s, _ = figures_of(SERVO_SENSORS)
    assert "estimate - measured" in {line.get_label() for line in _lines(by_key_s["pressure_energy"])}


def test_pressure_figure_in_display_units(figures_of):
    summary, derived, by_key, _ = figures_of(SERVO_SENSORS)
    measured = next(line for line in by_key["pressure_energy"].figure.axes[0].lines if line.get_label() == "measured")
    y = np.asarray(measured.get_ydata(), dtype=float)
    full_kpa = from_si(derived["pressure_a"].to_numpy(), "kPa")
    # the envelope keeps the extremes, so the plotted range is the data's range, in kPa
    assert y.max() == pytest.approx(full_kpa.max()) and y.min() == pytest.approx(full_kpa.min())


def test_reservoir_rise_time_marked(figures_of):
    summary, derived, by_key, _ = figures_of(CHEMO)
    rise = summary["metrics"]["reservoir"]["rise_time"]
    marks = [line for line in _lines(by_key["reservoir"]) if line.get_gid() == "rise_time"]
    assert len(marks) == 1 and marks[0].get_xdata()[0] == pytest.approx(derived["time"].iloc[0] + rise)


def test_bode_plots_the_summary_response(figures_of):
    summary, _, by_key, _ = figures_of(SWEEP)
    fr = summary["metrics"]["frequency_response"]
    magnitude_ax, phase_ax = by_key["bode"].figure.axes
    line = magnitude_ax.lines[0]
    np.testing.assert_allclose(line.get_xdata(), fr["frequency"])
    np.testing.assert_allclose(line.get_ydata(), 20 * np.log10(fr["magnitude"]))
    np.testing.assert_allclose(phase_ax.lines[0].get_ydata(), fr["phase_deg"])
    if fr["bandwidth"] is None:
        assert f"{fr['bandwidth_above']:.2f} Hz" in magnitude_ax.get_title()
    else:
        assert any(x.get_gid() == "bandwidth" for x in magnitude_ax.lines)


def test_vessel_replay_with_valve_shading(figures_of):
    summary, derived, by_key, _ = figures_of(VESSEL)
    fig = by_key["replay"]
    ax = fig.figure.axes[0]
    labels = {line.get_label() for line in ax.lines}
    assert {"measured (pressure_vessel)", "replay prediction"} <= labels
    bars = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert bars, "valve command not shaded"
    nrmse = summary["metrics"]["replay"]["replay/pressure_vessel"]["measured"]["nrmse"]
    assert f"{100 * nrmse:.1f}%" in ax.get_title() and f"{100 * nrmse:.1f}%" in fig.caption


def test_water_calibration_points_are_the_summary_openings(figures_of):
    summary, _, by_key, _ = figures_of(WATER)
    wc = summary["metrics"]["replay"]["water_calibration"]
    points = by_key["water_calibration"].figure.axes[0].lines[0]
    np.testing.assert_allclose(points.get_xdata(), from_si([o["pressure_drop"] for o in wc["openings"]], "kPa"))
    np.testing.assert_allclose(points.get_ydata(), from_si([o["measured"] for o in wc["openings"]], "g/s"))
    assert f"{wc['cd_fit']:.4f}" in by_key["water_calibration"].caption


def test_unknown_kind_draws_whatever_exists(figures_of):
    summary, derived, by_key, _ = figures_of(CHEMO)
    odd = dict(summary, experiment=dict(summary["experiment"], kind="something_new"))
    keys = {f.key for f in report_figures(odd, derived, max_points=300)}
    assert EXPECTED[CHEMO] <= keys
    bare = report_figures({}, derived[["time", "position", "pressure_a"]], max_points=300)
    assert "position" in {f.key for f in bare}


def test_same_inputs_same_png(figures_of):
    import io

    summary, derived, _, _ = figures_of(VESSEL)

    def png():
        buf = io.BytesIO()
        report_figures(summary, derived)[0].figure.savefig(buf, format="png", metadata={"Software": None})
        return buf.getvalue()

    assert png() == png()


def test_load_derived_missing_file(tmp_path):
    from pipeline.errors import BadInputError

    with pytest.raises(BadInputError, match="derived.parquet"):
        load_derived(tmp_path)


def test_ten_minute_log_stays_small(figures_of):
    """The figures of a 10-minute log (the 8 s servo log tiled to 600 s) stay well inside the 5 MB page budget."""
    import io

    import pandas as pd

    summary, derived, _, _ = figures_of(SERVO_SENSORS)
    dt = float(derived["time"].iloc[1] - derived["time"].iloc[0])
    reps = int(np.ceil(600.0 / (len(derived) * dt)))
    long = pd.concat([derived] * reps, ignore_index=True)
    long["time"] = np.arange(len(long)) * dt
    figs = report_figures(summary, long)
    total = 0
    for fig in figs:
        buf = io.BytesIO()
        fig.figure.savefig(buf, format="png", metadata={"Software": None})
        total += buf.tell()
        assert max(len(line.get_xdata()) for line in _lines(fig)) <= 2000
    # base64 in the HTML adds a third: 3.5 MB of PNG is ~4.7 MB on the page, tables included
    assert total < 3.5e6, f"{total / 1e6:.2f} MB of PNG for a 10-minute log"
