"""Butterworth filters: zero phase offline, Butterworth phase causal, corners, gaps split the signal."""

import numpy as np
import pytest
from scipy import signal

from pipeline.bench.differentiate import peak_lag
from pipeline.condition import MethodError, contiguous_segments, lowpass_causal, lowpass_zero_phase

DT = 1e-3


def _steady_amplitude(y, t, f, t0=1.0, t1=9.0):
    """Amplitude of the f-component on [t0, t1] by least squares (sin and cos)."""
    m = (t >= t0) & (t <= t1)
    A = np.column_stack([np.sin(2 * np.pi * f * t[m]), np.cos(2 * np.pi * f * t[m])])
    c, *_ = np.linalg.lstsq(A, y[m], rcond=None)
    return float(np.hypot(*c)), float(np.arctan2(c[1], c[0]))


def test_zero_phase_has_no_delay_and_half_amplitude_at_the_corner():
    t = np.arange(10000) * DT
    fc = 20.0
    x = np.sin(2 * np.pi * fc * t)
    y = lowpass_zero_phase(x, DT, fc, order=4)
    amp, phase = _steady_amplitude(y, t, fc)
    assert amp == pytest.approx(0.5, abs=2e-3)  # |H|^2 at the corner of a Butterworth
    assert abs(phase) < 1e-3
    slow = np.sin(2 * np.pi * 5.0 * t)
    assert abs(peak_lag(lowpass_zero_phase(slow, DT, fc), slow)) < 0.01


def test_causal_has_the_butterworth_corner_and_lag():
    t = np.arange(10000) * DT
    fc = 20.0
    x = np.sin(2 * np.pi * fc * t)
    y = lowpass_causal(x, DT, fc, order=2)
    amp, phase = _steady_amplitude(y, t, fc)
    assert amp == pytest.approx(1 / np.sqrt(2), abs=2e-3)
    # digital 2nd-order Butterworth (prewarped): phase -90 deg at the corner
    assert phase == pytest.approx(-np.pi / 2, abs=2e-3)
    slow = np.sin(2 * np.pi * 2.0 * t)
    lag = peak_lag(lowpass_causal(slow, DT, fc), slow)
    sos = signal.butter(2, fc, output="sos", fs=1 / DT)
    _, gd = signal.group_delay(signal.sos2tf(sos), w=[2.0], fs=1 / DT)
    assert lag == pytest.approx(gd[0], rel=0.05)  # samples
    assert lag > 5


def test_high_frequency_is_attenuated_per_the_butterworth_slope():
    t = np.arange(10000) * DT
    x = np.sin(2 * np.pi * 80.0 * t)
    amp, _ = _steady_amplitude(lowpass_zero_phase(x, DT, 20.0, order=4), t, 80.0)
    sos = signal.butter(4, 20.0, output="sos", fs=1 / DT)
    _, h = signal.sosfreqz(sos, worN=[80.0], fs=1 / DT)
    assert amp == pytest.approx(abs(h[0]) ** 2, rel=0.02)


@pytest.mark.parametrize("filt", [lowpass_zero_phase, lowpass_causal])
def test_gaps_split_the_signal(filt):
    t = np.arange(4000) * DT
    x = np.where(t < 2.0, 0.0, 1.0) + 0.01 * np.sin(2 * np.pi * 3 * t)
    x[1990:2010] = np.nan
    y = filt(x, DT, 10.0)
    assert np.isnan(y[1990:2010]).all()
    # each side filtered on its own: the step across the gap does not leak into either side
    np.testing.assert_allclose(y[:1990], filt(x[:1990], DT, 10.0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[2010:], filt(x[2010:], DT, 10.0), rtol=0, atol=1e-12)
    assert np.max(np.abs(y[1900:1990])) < 0.02
    assert np.min(y[2010:2100]) > 0.98


def test_short_segments_and_segment_listing():
    x = np.array([1.0, np.nan, 2.0, 3.0, np.nan, np.nan, 4.0])
    assert contiguous_segments(x) == [slice(0, 1), slice(2, 4), slice(6, 7)]
    y = lowpass_zero_phase(x, DT, 10.0)
    assert y[0] == 1.0 and y[6] == 4.0  # single samples: the low-pass of a constant
    assert np.isnan(y[[1, 4, 5]]).all() and np.isfinite(y[2:4]).all()
    assert contiguous_segments(np.array([np.nan, np.nan])) == []


def test_bad_corner_raises():
    with pytest.raises(MethodError):
        lowpass_zero_phase(np.zeros(10), DT, 600.0)
    with pytest.raises(MethodError):
        lowpass_causal(np.zeros(10), DT, 10.0, order=0)
