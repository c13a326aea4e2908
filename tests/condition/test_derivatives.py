"""Velocity and acceleration estimators against the analytic truth of the issue's benchmark signals."""

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from scipy.signal import savgol_coeffs, savgol_filter

from pipeline.bench.differentiate import BASELINE_PYNUMDIFF, SIGNALS, benchmark_signal, peak_lag
from pipeline.condition import MethodError, SamplingError, analog_differentiator_emulation, estimate_derivatives
from pipeline.condition import kalman as kal
from pipeline.condition.savgol import savgol_apply, savgol_weights
from pipeline.condition.spectrum import PositionSpectrum, position_spectrum
from pipeline.emulate.sensors import PositionSensor, analog_differentiator

DT = 1e-3
ENDS = 0.2  # s excluded at each end, as the issue allows


def _rms(err, t, exclude=ENDS):
    m = (t >= t[0] + exclude) & (t <= t[-1] - exclude)
    return float(np.sqrt(np.mean(err[m] ** 2)))


@pytest.fixture(scope="module")
def signals():
    return {(name, seed): benchmark_signal(name, seed) for name in SIGNALS for seed in (0, 1, 2)}


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", list(SIGNALS))
def test_auto_beats_the_best_pynumdiff_figures(signals, name, seed):
    s = signals[(name, seed)]
    v, a, info = estimate_derivatives(s["time"], s["position"], "auto")
    target_v, target_a = BASELINE_PYNUMDIFF[name]
    assert _rms(v - s["true_velocity"], s["time"]) <= target_v
    assert _rms(a - s["true_acceleration"], s["time"]) <= target_a
    assert info["segments"][0]["velocity"]["method"] in ("kalman", "savgol")


@pytest.mark.parametrize("method", ["kalman", "savgol"])
@pytest.mark.parametrize("name", list(SIGNALS))
def test_each_estimator_alone_meets_the_figures(signals, name, method):
    s = signals[(name, 0)]
    v, a, _ = estimate_derivatives(s["time"], s["position"], method)
    target_v, target_a = BASELINE_PYNUMDIFF[name]
    assert _rms(v - s["true_velocity"], s["time"]) <= target_v
    assert _rms(a - s["true_acceleration"], s["time"]) <= target_a


def test_analog_differentiator_reproduces_the_issue_baseline(signals):
    """Issue: the 50 Hz analog differentiator gets 15-36 mm/s velocity and ~4500 mm/s^2 acceleration."""
    rms_v, rms_a = [], []
    for name in SIGNALS:
        s = signals[(name, 0)]
        v, a = analog_differentiator_emulation(s["position"], DT)
        rms_v.append(_rms(v - s["true_velocity"], s["time"]))
        rms_a.append(_rms(a - s["true_acceleration"], s["time"]))
    assert 0.013 <= min(rms_v) and max(rms_v) <= 0.040
    assert all(3500e-3 <= x <= 5500e-3 for x in rms_a)


@pytest.mark.parametrize("method", ["auto", "kalman", "savgol"])
def test_zero_lag(signals, method):
    """The cross-correlation peak sits at lag 0; the causal analog differentiator lags ~1/(2 pi 50 Hz)."""
    s = signals[("sine_5Hz", 0)]
    v, a, _ = estimate_derivatives(s["time"], s["position"], method)
    assert abs(peak_lag(v, s["true_velocity"])) < 0.05
    assert abs(peak_lag(a, s["true_acceleration"])) < 0.05
    va, _ = analog_differentiator_emulation(s["position"], DT)
    assert peak_lag(va, s["true_velocity"]) == pytest.approx(1 / (2 * np.pi * 50.0) / DT, rel=0.1)


@pytest.mark.parametrize("method", ["kalman", "savgol"])
def test_time_reversal_symmetry(signals, method):
    """Zero phase as a property: the estimate of the reversed record is the reversed estimate (v negated)."""
    s = signals[("square_0.5Hz", 1)]
    t, y = s["time"], s["position"]
    v, a, _ = estimate_derivatives(t, y, method)
    vr, ar, _ = estimate_derivatives(t, y[::-1].copy(), method)
    assert np.max(np.abs(v + vr[::-1])) <= 1e-6 * np.max(np.abs(v))
    assert np.max(np.abs(a - ar[::-1])) <= 1e-6 * np.max(np.abs(a))


def test_noise_floor_is_found_from_the_data(signals):
    expected = math.sqrt(0.05e-3**2 + (0.1 / 4096) ** 2 / 12)  # white noise + ADC quantisation
    for name in SIGNALS:
        spectrum = position_spectrum(signals[(name, 0)]["position"], DT)
        assert spectrum.noise_std == pytest.approx(expected, rel=0.05)
    assert position_spectrum(signals[("sine_2Hz", 0)]["position"], DT).bandwidth_hz < 4.0


def test_segments_across_gaps_are_estimated_independently(signals):
    s = signals[("sine_2Hz", 0)]
    t, y = s["time"], s["position"].copy()
    gap = (t > 4.0) & (t < 4.5)
    y[gap] = np.nan
    v, a, info = estimate_derivatives(t, y, "auto")
    assert np.isnan(v[gap]).all() and np.isnan(a[gap]).all()
    assert len(info["segments"]) == 2
    left, right = t <= 4.0, t >= 4.5
    vl, al, _ = estimate_derivatives(t[left], y[left], "auto")
    vr, ar, _ = estimate_derivatives(t[right], y[right], "auto")
    np.testing.assert_allclose(v[left], vl, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a[right], ar, rtol=0, atol=1e-9)
    # accuracy on both sides, 0.2 s excluded at every segment end
    for part in (left, right):
        tt = t[part]
        assert _rms(v[part] - s["true_velocity"][part], tt) <= BASELINE_PYNUMDIFF["sine_2Hz"][0]
        assert _rms(a[part] - s["true_acceleration"][part], tt) <= BASELINE_PYNUMDIFF["sine_2Hz"][1]
    # the same gap as missing rows (a jump in time) gives the same numbers
    v2, a2, _ = estimate_derivatives(t[~gap], s["position"][~gap], "auto")
    np.testing.assert_allclose(v2, v[~gap], rtol=0, atol=1e-12)


def test_short_segments_borrow_the_tuning_or_get_nan(signals):
    s = signals[("sine_0.5Hz", 0)]
    t = s["time"][:3000]
    y = s["position"][:3000].copy()
    y[2000:2100] = np.nan
    y[2202:2300] = np.nan  # segments: 2000 | 102 | 700 samples
    v, a, info = estimate_derivatives(t, y, "kalman")
    segs = info["segments"]
    assert [seg["samples"] for seg in segs] == [2000, 102, 700]
    assert segs[1]["tuning_from"] == "longest segment" and "tuning_from" not in segs[2]
    assert np.isfinite(v[2100:2202]).all() and np.isfinite(a[2100:2202]).all()
    y[2102:2202] = np.nan  # now 2000 | 2 | 700: too short for an acceleration
    v2, a2, info2 = estimate_derivatives(t, y, "kalman")
    assert [seg["samples"] for seg in info2["segments"]] == [2000, 2, 700]
    assert "note" in info2["segments"][1]
    assert np.isnan(v2[2100:2102]).all() and np.isnan(a2[2100:2102]).all()


def test_rts_smoother_equals_filterpy():
    rng = np.random.default_rng(1)
    t = np.arange(1500) * DT
    y = 0.01 * np.sin(2 * np.pi * 2 * t) + 5e-5 * rng.standard_normal(t.size)
    fc, sd, n = 6.0, 5e-5, 5
    ours = kal.rts_smooth(y, DT, fc, sd, n)
    F, Q = kal.integrator_chain_model(n, 2 * np.pi * fc * DT)
    kf = KalmanFilter(dim_x=n, dim_z=1)
    kf.F, kf.Q, kf.H, kf.R = F, Q, np.eye(1, n), np.eye(1)
    kf.x = np.zeros((n, 1))
    kf.P = np.eye(n) * kal.INITIAL_COVARIANCE
    ys = (y - y[0]) / sd
    kf.x[0] = ys[0]
    mu, cov, _, _ = kf.batch_filter(ys)
    xs, _, _, _ = kf.rts_smoother(mu, cov)
    tau = 1 / (2 * np.pi * fc)
    ref = xs[:, :, 0] * sd / tau ** np.arange(n)
    ref[:, 0] += y[0]
    for i in range(3):
        np.testing.assert_allclose(ours[:, i], ref[:, i], rtol=0, atol=1e-7 * np.max(np.abs(ref[:, i])))


def test_smoother_noise_gain_matches_its_closed_form():
    """White noise alone: the smoother's output RMS equals the risk's closed-form noise term."""
    rng = np.random.default_rng(5)
    sd, fc, n = 1e-4, 5.0, 5
    noise = sd * rng.standard_normal(20000)
    states = kal.rts_smooth(noise, DT, fc, sd, n)
    empty = PositionSpectrum(DT, noise.size, np.array([], int), np.array([]), np.array([]), sd**2, 10.0)
    for d in (1, 2):
        predicted = math.sqrt(kal.smoother_risk(empty, n, d, np.array([fc]))[0])
        assert np.sqrt(np.mean(states[2000:-2000, d] ** 2)) == pytest.approx(predicted, rel=0.06)


def test_likelihood_tuning_maximises_the_likelihood(signals):
    s = signals[("sine_5Hz", 0)]
    y = s["position"][:3000]
    sd = position_spectrum(y, DT).noise_std
    fc = kal.tune_cutoff_likelihood(y, DT, sd)
    best = kal.log_likelihood(y, DT, fc, sd)
    assert best >= kal.log_likelihood(y, DT, 0.8 * fc, sd)
    assert best >= kal.log_likelihood(y, DT, 1.25 * fc, sd)


@pytest.mark.parametrize("half_width,order,deriv", [(10, 4, 1), (7, 2, 2), (12, 3, 1), (20, 5, 2)])
def test_savgol_equals_scipy_where_scipy_is_well_conditioned(half_width, order, deriv):
    rng = np.random.default_rng(0)
    y = rng.standard_normal(1500).cumsum()
    ours = savgol_apply(y, DT, half_width, order, deriv)
    ref = savgol_filter(y, 2 * half_width + 1, order, deriv=deriv, delta=DT, mode="interp")
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))
    np.testing.assert_allclose(savgol_weights(half_width, order, deriv, DT),
                               savgol_coeffs(2 * half_width + 1, order, deriv=deriv, delta=DT, use="dot"),
                               rtol=0, atol=1e-9 * np.max(np.abs(ref)))


@pytest.mark.parametrize("half_width,order,deriv", [(40, 10, 1), (1000, 10, 2), (300, 8, 1)])
def test_savgol_is_exact_on_polynomials_of_its_order(half_width, order, deriv):
    """High order, long windows (where scipy's savgol_coeffs loses all digits): exact to round-off."""
    rng = np.random.default_rng(2)
    n = 3000
    u = (np.arange(n) * DT - 1.5) / 1.5
    c = rng.standard_normal(order + 1)
    y = np.polynomial.polynomial.polyval(u, c)
    truth = np.polynomial.polynomial.polyval(u, np.polynomial.polynomial.polyder(c, deriv)) / 1.5**deriv
    est = savgol_apply(y, DT, half_width, order, deriv)
    np.testing.assert_allclose(est, truth, rtol=0, atol=1e-8 * np.max(np.abs(truth)))


def test_analog_emulation_equals_the_emulator_sensor_model():
    """Same input, same numbers: condition's emulation vs emulate.sensors (noise off, ADC far below)."""
    t = np.arange(3000) * DT
    x = 0.05 + 0.01 * np.sin(2 * np.pi * 3 * t) + 0.002 * np.sin(2 * np.pi * 40 * t)
    sensor = PositionSensor(DT, noise=0.0, adc_bits=52)
    sensor.reset(float(x[0]))
    logged = np.array([sensor.step(float(xi)) for xi in x])
    v, a = analog_differentiator_emulation(x, DT)
    np.testing.assert_allclose(v, logged[:, 1], rtol=0, atol=4.0 / 2**52 + 1e-12)
    np.testing.assert_allclose(a, logged[:, 2], rtol=0, atol=400.0 / 2**52 + 1e-9)
    # and sample by sample through the emulator's filter object
    f = analog_differentiator(DT)
    f.reset(float(x[0]))
    step = np.array([f.step(float(xi)) for xi in x])
    np.testing.assert_allclose(v, step, rtol=0, atol=1e-12)


def test_analog_emulation_restarts_after_a_gap():
    t = np.arange(2000) * DT
    x = 0.05 + 0.01 * np.sin(2 * np.pi * 2 * t)
    x[900:1000] = np.nan
    v, a = analog_differentiator_emulation(x, DT)
    assert np.isnan(v[900:1000]).all()
    v2, _ = analog_differentiator_emulation(x[1000:], DT)
    np.testing.assert_allclose(v[1000:], v2, rtol=0, atol=1e-15)


def test_bad_inputs():
    t = np.arange(1000) * DT
    y = np.sin(t)
    with pytest.raises(MethodError):
        estimate_derivatives(t, y, "spline")
    jitter = t + np.where(np.arange(t.size) == 500, 3e-4, 0.0)
    with pytest.raises(SamplingError, match="resample"):
        estimate_derivatives(jitter, y)
    with pytest.raises(SamplingError, match="increase"):
        estimate_derivatives(t[::-1].copy(), y)
    with pytest.raises(SamplingError):
        estimate_derivatives(t, y[:10])
    with pytest.raises(MethodError):
        kal.integrator_chain_model(9, 0.01)
