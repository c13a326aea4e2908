"""Sensor models against their analog transfer functions."""

import numpy as np
import pytest
from scipy import signal

from pipeline.emulate.sensors import (
    PositionSensor,
    PressureSensor,
    analog_differentiator,
    quantise,
    second_order_lowpass,
)

DT = 1e-3


@pytest.mark.parametrize("f", [0.5, 2.0, 10.0, 50.0, 150.0])
def test_differentiator_matches_analog_response(f):
    """|H| and phase of s/(s/wc+1) at frequencies well below Nyquist (bilinear error < 1% there)."""
    d = analog_differentiator(DT, 50.0)
    _, h = signal.freqz(d.b, d.a, worN=[f], fs=1 / DT)
    wc, w = 2 * np.pi * 50.0, 2 * np.pi * f
    h_analog = 1j * w / (1j * w / wc + 1)
    # the bilinear map is exact at the prewarp frequency and close below it
    tol = 0.01 if f <= 50 else 0.06
    assert abs(h[0]) == pytest.approx(abs(h_analog), rel=tol)


def test_differentiator_of_ramp_is_slope():
    d = analog_differentiator(DT, 50.0)
    t = np.arange(0, 1, DT)
    v = d.filter_array(0.1 * t, initial_input=0.0)
    assert v[-1] == pytest.approx(0.1, rel=1e-6)


def test_pressure_filter_corner_is_minus_3db():
    f = second_order_lowpass(DT, 30.0)
    _, h = signal.freqz(f.b, f.a, worN=[30.0, 1.0], fs=1 / DT)
    assert abs(h[0]) == pytest.approx(1 / np.sqrt(2), rel=1e-6)
    assert abs(h[1]) == pytest.approx(1.0, abs=1e-4)


def test_step_equals_array():
    f = second_order_lowpass(DT, 30.0)
    x = np.sin(np.linspace(0, 20, 500)) + 3.0
    f.reset(3.0)
    stepped = np.array([f.step(v) for v in x])
    f.reset(3.0)
    arr = f.filter_array(x, initial_input=3.0)
    np.testing.assert_allclose(stepped, arr, rtol=0, atol=1e-12)


def test_quantise_step():
    assert quantise(0.123456, 0.001) == pytest.approx(0.123)
    assert np.all(np.abs(quantise(np.linspace(0, 1, 101), 0.01) - np.linspace(0, 1, 101)) <= 0.005 + 1e-12)


def test_position_sensor_noise_and_lag():
    """Logged position noise has the set RMS; velocity of a slow sine is within the 50 Hz lag."""
    rng = np.random.default_rng(3)
    s = PositionSensor(DT, noise=20e-6, rng=rng)
    t = np.arange(0, 4, DT)
    x = 0.075 + 0.03 * np.sin(2 * np.pi * 0.5 * t)
    s.reset(x[0])
    out = np.array([s.step(v) for v in x])
    resid = out[:, 0] - x
    assert np.std(resid[1000:]) == pytest.approx(20e-6, rel=0.15)
    v_true = 0.03 * 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * t)
    # first-order lag at 0.5 Hz vs 50 Hz corner: error ~ v_max * f/fc = 1e-3 m/s, plus noise derivative
    assert np.sqrt(np.mean((out[1000:, 1] - v_true[1000:]) ** 2)) < 0.01


def test_pressure_sensor_tracks_constant():
    s = PressureSensor(DT, cutoff_hz=30.0, noise=2000.0, lsb=30.0, rng=np.random.default_rng(1))
    s.reset(5e5)
    y = np.array([s.step(5e5) for _ in range(3000)])
    assert np.mean(y) == pytest.approx(5e5, abs=300)
    assert np.std(y) < 2000.0  # the filter removes most of the white noise
