"""Closed-loop tracking metrics, sensors/observer pair comparison and the sweep's frequency response.

All inputs SI (s, m); ``desired`` is ``position_desired`` (the controller's
reference), ``actual`` the measured ``position``.

Definitions (``docs/SUMMARY_SCHEMA.md`` repeats them):

- Window: from ``start`` (default: the log's first sample + ``settle`` = 1 s,
  plus the experiment's ``tracking_start`` when its metadata has one: the
  Ch. IV runs hold the piston until the reservoir is pressurised) to the end.
- Tracking error e = actual - desired: RMS and max |e| over the window.
- Amplitude ratio and phase at the excitation frequency f (the experiment's
  ``frequency`` setting): least-squares fit of a + b cos(2 pi f t) + c sin(2 pi f t)
  to each signal over the last whole number of periods in the window; ratio =
  |actual| / |desired|, phase = arg(actual) - arg(desired) wrapped to
  (-180, 180] degrees (negative: the position lags the reference), also as a
  time lag -phase / (360 f).  For a square wave this is the fundamental.
- Pair comparison (:func:`compare_pair`): a sensors run and an observer run of
  the same experiment.  The signed difference d = (RMS_obs - RMS_sens) / RMS_sens
  says which run tracks better (d < 0: the observer-fed run; ``better``).
  "Indistinguishable" is scored as the text means it: the observers replace
  the sensors "without any compromise on the quality of servo tracking"
  (Ch. IV sec. 7; Ch. III sec. 7 "no performance tradeoffs"), i.e. the
  observer-fed run is not worse by more than ``tolerance`` (10%): d <= 0.10
  (``indistinguishable``).  An observer-fed run that tracks better is no
  compromise.  The symmetric |d| <= 0.10 is kept as ``alike`` (Figs. 3-9,
  3-10, 4-6 "alike for both").
- Frequency response (:func:`frequency_response`): H(f) = P_xy / P_xx
  (Welch cross/auto spectra of desired x and actual y, Hann windows of
  ``segment`` s (default 4 s, 0.25 Hz resolution), 50% overlap), kept where
  the coherence is >= 0.8 and f is inside the swept range.  Magnitude |H|,
  phase arg H [deg] unwrapped.  The -3 dB bandwidth is the first frequency at
  which |H| falls below 1/sqrt(2) of unity gain (the ideal closed-loop gain
  of a position servo), interpolated linearly in log f between the two bins
  around the crossing; if |H| stays above it over the swept range the
  bandwidth is reported as None with ``bandwidth_above`` = the highest
  valid frequency (a lower bound).  The low-frequency gain is reported
  beside it.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import BadInputError

#: Time after the start of the log (or of tracking) excluded from the tracking metrics [s].
DEFAULT_SETTLE = 1.0
#: Relative RMS difference under which a sensors/observer pair is "indistinguishable".
PAIR_TOLERANCE = 0.10
#: Welch segment length of :func:`frequency_response` [s].
DEFAULT_SEGMENT = 4.0
#: Smallest coherence of a frequency-response bin that is kept.
MIN_COHERENCE = 0.8
#: -3 dB of unity gain.
HALF_POWER = 1.0 / math.sqrt(2.0)


def sine_fit(time, signal, frequency: float) -> tuple[float, float, float]:
    """(amplitude, phase [rad], offset) of the least-squares fit offset + amplitude cos(2 pi f t + phase)."""
    t = np.asarray(time, dtype=float)
    y = np.asarray(signal, dtype=float)
    ok = np.isfinite(y)
    if np.count_nonzero(ok) < 4 or not frequency > 0.0:
        return math.nan, math.nan, math.nan
    w = 2.0 * math.pi * frequency
    basis = np.column_stack([np.ones(np.count_nonzero(ok)), np.cos(w * t[ok]), np.sin(w * t[ok])])
    (a, b, c), *_ = np.linalg.lstsq(basis, y[ok], rcond=None)
    # b cos + c sin = A cos(wt + phi) with A cos(phi) = b, -A sin(phi) = c
    return float(math.hypot(b, c)), float(math.atan2(-c, b)), float(a)


def _wrap_degrees(angle: float) -> float:
    wrapped = (angle + 180.0) % 360.0 - 180.0
    return 180.0 if wrapped == -180.0 else wrapped


def tracking_metrics(time, desired, actual, *, frequency: float | None = None, start: float | None = None,
                     settle: float = DEFAULT_SETTLE) -> dict[str, Any]:
    """RMS / max tracking error [m] and, with ``frequency`` [Hz], amplitude ratio and phase (module docstring)."""
    t = np.asarray(time, dtype=float)
    xd = np.asarray(desired, dtype=float)
    x = np.asarray(actual, dtype=float)
    if not (t.shape == xd.shape == x.shape) or t.ndim != 1:
        raise BadInputError("time, desired and actual must be 1-D arrays of one length")
    t0 = float(t[0]) + settle if start is None else float(start)
    sel = (t >= t0) & np.isfinite(xd) & np.isfinite(x)
    out: dict[str, Any] = {"window_start": t0, "window_end": float(t[-1])}
    if np.count_nonzero(sel) < 2:
        out.update(rms_error=math.nan, max_error=math.nan, samples=int(np.count_nonzero(sel)))
        return out
    e = x[sel] - xd[sel]
    out.update(rms_error=float(np.sqrt(np.mean(e * e))), max_error=float(np.max(np.abs(e))),
               mean_error=float(np.mean(e)), samples=int(np.count_nonzero(sel)))
    if frequency:
        f = float(frequency)
        period = 1.0 / f
        span = float(t[-1] - t0)
        periods = math.floor(span / period + 1e-9)
        if periods < 1:
            out["excitation"] = {"frequency": f, "note": "window shorter than one period"}
            return out
        fit_sel = sel & (t >= t[-1] - periods * period - 1e-9)
        ad, pd_, _ = sine_fit(t[fit_sel], xd[fit_sel], f)
        aa, pa, _ = sine_fit(t[fit_sel], x[fit_sel], f)
        phase = _wrap_degrees(math.degrees(pa - pd_))
        out["excitation"] = {"frequency": f, "periods": int(periods), "desired_amplitude": ad,
                             "actual_amplitude": aa, "amplitude_ratio": aa / ad if ad > 0 else math.nan,
                             "phase_deg": phase, "time_lag": -phase / (360.0 * f)}
    return out


def compare_pair(sensors: dict[str, Any], observer: dict[str, Any], tolerance: float = PAIR_TOLERANCE) -> dict[str, Any]:
    """Difference of two :func:`tracking_metrics` results (sensors run, observer run) and the 10% verdicts."""
    rs, ro = sensors.get("rms_error", math.nan), observer.get("rms_error", math.nan)
    signed = (ro - rs) / rs if rs and math.isfinite(rs) and math.isfinite(ro) else math.nan
    rel = abs(signed)
    better = ("observer" if signed < 0.0 else "sensors" if signed > 0.0 else "equal") if math.isfinite(signed) \
        else None
    out: dict[str, Any] = {
        "rms_error_sensors": rs, "rms_error_observer": ro,
        "rms_difference": ro - rs, "relative_rms_difference": rel,
        "signed_relative_rms_difference": signed, "better": better,
        "max_error_sensors": sensors.get("max_error", math.nan),
        "max_error_observer": observer.get("max_error", math.nan),
        "tolerance": float(tolerance),
        "indistinguishable": bool(math.isfinite(signed) and signed <= tolerance),
        "alike": bool(math.isfinite(rel) and rel <= tolerance),
    }
    es, eo = sensors.get("excitation"), observer.get("excitation")
    if es and eo and "amplitude_ratio" in es and "amplitude_ratio" in eo:
        out["amplitude_ratio_difference"] = eo["amplitude_ratio"] - es["amplitude_ratio"]
        out["phase_difference_deg"] = _wrap_degrees(eo["phase_deg"] - es["phase_deg"])
    return out


def partner_experiment(name: str) -> str | None:
    """``x_sensors`` <-> ``x_observer`` (the naming of the catalogue), else None."""
    for a, b in (("_sensors", "_observer"), ("_observer", "_sensors")):
        if name.endswith(a):
            return name[: -len(a)] + b
    return None


def find_partner(path: str | os.PathLike, experiment: str | None) -> Path | None:
    """The partner log of a sensors/observer run in the same folder (same extension first), or None."""
    p = Path(path)
    stem = experiment or p.stem
    other = partner_experiment(stem) or partner_experiment(p.stem)
    if other is None:
        return None
    for suffix in dict.fromkeys([p.suffix, ".mcap", ".csv"]):
        candidate = p.with_name(other + suffix)
        if candidate.is_file():
            return candidate
    return None


def frequency_response(time, desired, actual, *, f_min: float | None = None, f_max: float | None = None,
                       segment: float = DEFAULT_SEGMENT, min_coherence: float = MIN_COHERENCE) -> dict[str, Any]:
    """Closed-loop frequency response desired -> actual and its -3 dB bandwidth (module docstring)."""
    from scipy import signal

    t = np.asarray(time, dtype=float)
    x = np.asarray(desired, dtype=float)
    y = np.asarray(actual, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if np.count_nonzero(ok) < 16:
        raise BadInputError("frequency_response needs at least 16 finite samples")
    t, x, y = t[ok], x[ok], y[ok]
    dt = float(np.median(np.diff(t)))
    fs = 1.0 / dt
    nper = int(min(2 ** math.ceil(math.log2(max(segment * fs, 16))), t.size))
    x = x - x.mean()
    y = y - y.mean()
    f, pxy = signal.csd(x, y, fs=fs, nperseg=nper)
    _, pxx = signal.welch(x, fs=fs, nperseg=nper)
    _, coh = signal.coherence(x, y, fs=fs, nperseg=nper)
    lo = f_min if f_min is not None else f[1]
    hi = f_max if f_max is not None else fs / 2.0
    keep = (f >= lo) & (f <= hi) & (pxx > 0.0) & (coh >= min_coherence)
    f, h, coh = f[keep], pxy[keep] / pxx[keep], coh[keep]
    mag = np.abs(h)
    phase = np.degrees(np.unwrap(np.angle(h)))
    out: dict[str, Any] = {"frequency": f.tolist(), "magnitude": mag.tolist(), "phase_deg": phase.tolist(),
                           "coherence": coh.tolist(), "segment": nper * dt, "min_coherence": float(min_coherence),
                           "f_min": float(lo), "f_max": float(hi)}
    if f.size == 0:
        out.update(bandwidth=None, bandwidth_above=None, low_frequency_gain=None,
                   note="no frequency bin with enough coherence")
        return out
    out["low_frequency_gain"] = float(mag[0])
    below = np.flatnonzero(mag < HALF_POWER)
    if below.size == 0:
        out.update(bandwidth=None, bandwidth_above=float(f[-1]))
        return out
    k = int(below[0])
    if k == 0:
        out.update(bandwidth=float(f[0]), bandwidth_above=None,
                   note="below -3 dB already at the lowest valid frequency")
        return out
    # interpolate the crossing of |H| = 1/sqrt(2) in log f between bins k-1 and k
    m0, m1 = mag[k - 1], mag[k]
    frac = (m0 - HALF_POWER) / (m0 - m1)
    bw = math.exp(math.log(f[k - 1]) + frac * (math.log(f[k]) - math.log(f[k - 1])))
    out.update(bandwidth=float(bw), bandwidth_above=None)
    return out
