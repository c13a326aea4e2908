"""Tracking metrics, pair comparison and frequency response (pipeline.replay.tracking)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from pipeline.replay.tracking import (compare_pair, find_partner, frequency_response, partner_experiment, sine_fit,
                                      tracking_metrics)

DT = 1e-3


def test_sine_fit_recovers_amplitude_phase_offset():
    t = np.arange(0.0, 3.0, DT)
    y = 0.07 + 0.02 * np.cos(2 * np.pi * 1.5 * t + 0.6)
    a, ph, off = sine_fit(t, y, 1.5)
    assert (a, ph, off) == pytest.approx((0.02, 0.6, 0.07), abs=1e-12)


def test_attenuated_lagging_sine():
    f, amp = 2.5, 0.03
    t = np.arange(0.0, 8.0 + DT / 2, DT)
    desired = 0.075 + amp * np.sin(2 * np.pi * f * t)
    actual = 0.075 + 0.8 * amp * np.sin(2 * np.pi * f * t - math.radians(30.0))
    m = tracking_metrics(t, desired, actual, frequency=f)
    ex = m["excitation"]
    assert ex["amplitude_ratio"] == pytest.approx(0.8, rel=1e-9)
    assert ex["phase_deg"] == pytest.approx(-30.0, abs=1e-7)
    assert ex["time_lag"] == pytest.approx(30.0 / 360.0 / f, rel=1e-7)
    # e = actual - desired is a sine of amplitude |0.8 e^{-i30deg} - 1| amp
    e_amp = abs(0.8 * np.exp(-1j * math.radians(30.0)) - 1.0) * amp
    assert m["max_error"] == pytest.approx(e_amp, rel=1e-4)
    assert m["rms_error"] == pytest.approx(e_amp / math.sqrt(2.0), rel=1e-3)
    assert m["window_start"] == pytest.approx(1.0)


def test_constant_offset_tracking():
    t = np.arange(0.0, 5.0, DT)
    xd = 0.075 + 0.01 * np.sin(2 * np.pi * t)
    m = tracking_metrics(t, xd, xd - 0.002, start=2.0)
    assert m["rms_error"] == pytest.approx(0.002) and m["max_error"] == pytest.approx(0.002)
    assert m["mean_error"] == pytest.approx(-0.002)
    assert m["window_start"] == 2.0


def test_pair_verdict_at_the_10_percent_line():
    sensors = {"rms_error": 1.0e-3, "max_error": 2e-3}
    assert compare_pair(sensors, {"rms_error": 1.09e-3})["indistinguishable"]
    assert compare_pair(sensors, {"rms_error": 0.91e-3})["indistinguishable"]
    out = compare_pair(sensors, {"rms_error": 1.11e-3})
    assert not out["indistinguishable"]
    assert out["relative_rms_difference"] == pytest.approx(0.11)
    assert not compare_pair({"rms_error": float("nan")}, {"rms_error": 1e-3})["indistinguishable"]


def test_pair_direction_and_the_texts_reading():
    """An observer-fed run that tracks 22 % better is no compromise (indistinguishable) but not 'alike'."""
    sensors = {"rms_error": 1.0e-3}
    better = compare_pair(sensors, {"rms_error": 0.78e-3})
    assert better["better"] == "observer"
    assert better["signed_relative_rms_difference"] == pytest.approx(-0.22)
    assert better["indistinguishable"] and not better["alike"]
    worse = compare_pair(sensors, {"rms_error": 1.22e-3})
    assert worse["better"] == "sensors" and not worse["indistinguishable"] and not worse["alike"]
    assert compare_pair(sensors, {"rms_error": 0.95e-3})["alike"]


def test_partner_naming(tmp_path):
    assert partner_experiment("pneu_sine_2p5hz_sensors") == "pneu_sine_2p5hz_observer"
    assert partner_experiment("chemo_square_0p5hz_observer") == "chemo_square_0p5hz_sensors"
    assert partner_experiment("pneu_sweep") is None
    a = tmp_path / "x_sensors.mcap"
    a.write_bytes(b"")
    assert find_partner(a, "x_sensors") is None
    b = tmp_path / "x_observer.csv"
    b.write_bytes(b"")
    assert find_partner(a, "x_sensors") == b
    c = tmp_path / "x_observer.mcap"
    c.write_bytes(b"")
    assert find_partner(a, None) == c  # same extension first


def _chirp(t, f0, f1, duration):
    return np.sin(2 * np.pi * (f0 * t + 0.5 * (f1 - f0) / duration * t * t))


def test_frequency_response_of_a_first_order_lag():
    fc = 5.0
    duration = 30.0
    t = np.arange(0.0, duration, DT)
    x = 0.01 * _chirp(t, 0.5, 12.0, duration)
    system = signal.dlti(*signal.bilinear([1.0], [1.0 / (2 * np.pi * fc), 1.0], fs=1.0 / DT))
    _, y = signal.dlsim(system, x)
    fr = frequency_response(t, x, y[:, 0], f_min=0.5, f_max=12.0)
    f = np.array(fr["frequency"])
    mag = np.array(fr["magnitude"])
    phase = np.array(fr["phase_deg"])
    # away from the sweep's ends, H(f) = 1 / (1 + j f / fc)
    inner = (f > 1.0) & (f < 11.0)
    assert np.max(np.abs(mag[inner] - 1.0 / np.sqrt(1.0 + (f[inner] / fc) ** 2))) < 0.03
    assert np.max(np.abs(phase[inner] + np.degrees(np.arctan(f[inner] / fc)))) < 3.0
    assert fr["bandwidth"] == pytest.approx(fc, rel=0.04)


def test_frequency_response_without_a_crossing_reports_a_lower_bound():
    duration = 20.0
    t = np.arange(0.0, duration, DT)
    x = _chirp(t, 0.5, 8.0, duration)
    fr = frequency_response(t, x, 0.98 * x, f_min=0.5, f_max=8.0)
    assert fr["bandwidth"] is None
    assert 7.0 < fr["bandwidth_above"] <= 8.0
    assert fr["low_frequency_gain"] == pytest.approx(0.98, rel=1e-6)
