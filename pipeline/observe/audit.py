"""Audit metrics of an observer's pressure estimate against a reference pressure.

The reference is the measured chamber pressure (``pressure_a`` / ``pressure_b``,
the transducer after its conditioning filter) or, on an emulated log, the true
pressure (``truth/pressure_*``).  Every function takes SI arrays (s, Pa, m/s)
on one time axis; :func:`audit_chamber` bundles them for one chamber.

Definitions (applied the same way everywhere; ``docs/SUMMARY_SCHEMA.md`` repeats them):

Error
    e(t) = estimate(t) - reference(t) [Pa]: positive when the observer reads high.

Convergence time (:func:`convergence_time`)
    The dissertation reads convergence off a plot (Ch. III sec. 6, Fig. 3-4:
    "the observed value converges in nearly 0.3 seconds"): the moment the
    observed curve reaches the measured one.  It cannot mean "stays within a
    tight band from then on", because the same text reports errors of up to
    -0.9 atm after convergence.  So: the **first entry** of |e| into the band,
    taken at the crossing interpolated linearly between the last sample
    outside and the first inside, provided |e| then stays inside for at
    least ``hold`` seconds (default :data:`DEFAULT_HOLD` = 20 ms, which rejects
    a noise spike or a fast crossing of the measured curve, far below the
    0.2-0.3 s being read).  Measured from the first sample of the log; 0 when
    the estimate starts inside the band; NaN when it never enters for ``hold``.
    With ``hold=0`` and without interpolation this is the first-entry rule of
    :func:`pipeline.emulate.quicklook.observer_error_after_convergence`
    (the quick-look's other helper, ``quicklook.convergence_time``, is the
    stricter "inside until the end" rule, ``hold`` infinite): all three are
    :func:`first_entry`.
    Two bands: 0.1 atm absolute (:data:`ABSOLUTE_BAND`) and 10% of the
    reference's magnitude (|e| <= 0.1 |reference|, :data:`RELATIVE_BAND`).

After convergence
    From the 0.1 atm convergence time to the end of the log: max |e|, RMS of
    e, most positive and most negative e; and the same split into samples at
    rest (|v| < ``rest_velocity``, default 10 mm/s) and moving.  The
    dissertation's "+0.4 / -0.9 atm ... when the velocity of the piston is
    zero" is read from the signed extremes.  If the estimate never enters
    the 0.1 atm band the statistics are NaN.

Phase lag (:func:`phase_lag`)
    Signed delay tau [s] maximising the cross-correlation coefficient
    c(tau) = sum_t x(t) y(t - tau) / sqrt(sum x^2 sum y^2) of the mean-removed
    estimate x and reference y over the after-convergence window (sums over
    the samples both signals have at that lag), searched over
    |tau| <= ``max_lag`` on the sample grid, refined by a parabola through the
    peak and its two neighbours (sub-sample).  tau > 0: the
    estimate lags the reference; tau < 0: it leads.  The measured channels are
    low-pass filtered (Ch. III 100 Hz, Ch. IV 30 Hz second order), so an
    observer can lead them, as Ch. IV sec. 6 notes; the sign matters.  A pure
    delay d of a band-limited signal gives tau = d.  When the best match lies
    on the edge of the search range (no correlation peak inside it: the
    estimate's waveform differs too much from the reference's, e.g. large
    errors at a slow sine) the lag is undetermined and NaN is returned.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pipeline.errors import BadInputError

#: One standard atmosphere [Pa]; the dissertation states observer errors in atm.
ATMOSPHERE = 101325.0
#: Absolute convergence band [Pa]: 0.1 atm.
ABSOLUTE_BAND = 0.1 * ATMOSPHERE
#: Relative convergence band: |e| <= 10% of |reference|.
RELATIVE_BAND = 0.10
#: Time the error must stay inside the band after its first entry [s].
DEFAULT_HOLD = 0.02
#: |v| below this counts as "at zero velocity" [m/s].
DEFAULT_REST_VELOCITY = 0.01
#: Largest |lag| searched by :func:`phase_lag` [s].
DEFAULT_MAX_LAG = 0.1


def _as_arrays(time, *arrays) -> tuple[np.ndarray, ...]:
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise BadInputError(f"time must be a 1-D array of at least 2 samples, got shape {t.shape}")
    out = [t]
    for a in arrays:
        v = np.asarray(a, dtype=float)
        if v.shape != t.shape:
            raise BadInputError(f"array of shape {v.shape} does not match time {t.shape}")
        out.append(v)
    return tuple(out)


def first_entry(time: np.ndarray, excess: np.ndarray, hold: float = DEFAULT_HOLD, interpolate: bool = True) -> float:
    """Time where ``excess`` (|e| - band, <= 0 inside) first goes <= 0 and stays so for ``hold`` [s].

    The one convergence rule of the package (module docstring): :func:`convergence_time`
    uses it with the hold and the interpolated crossing; the emulator's quick-look
    (:mod:`pipeline.emulate.quicklook`) with ``hold=0`` (first sample inside) and
    ``hold=inf`` (inside until the end), without interpolation.  A run of samples
    inside that reaches the end of the log holds whatever ``hold`` is.  NaN samples
    count as outside.  Returns the absolute time, NaN if no such entry exists.
    """
    inside = excess <= 0.0  # NaN -> False
    if not inside.any():
        return math.nan
    n = inside.size
    # run starts and ends of "inside"
    edges = np.diff(np.concatenate(([0], inside.view(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)  # exclusive
    for s, e in zip(starts, ends):
        last = e - 1
        # the run holds if it lasts hold seconds, or runs to the end of the log
        if e == n or time[last] - time[s] >= hold:
            if s == 0 or not interpolate:
                return float(time[s])
            # linear crossing between sample s-1 (outside) and s (inside)
            a, b = excess[s - 1], excess[s]
            if np.isfinite(a) and a > b:
                frac = a / (a - b)
                return float(time[s - 1] + frac * (time[s] - time[s - 1]))
            return float(time[s])
    return math.nan


def convergence_time(time, estimate, reference, band: float = ABSOLUTE_BAND,
                     relative: bool = False, hold: float = DEFAULT_HOLD) -> float:
    """Time [s] from the log's start to the first entry of |estimate - reference| into the band.

    ``band`` [Pa] absolute, or with ``relative=True`` a fraction of
    |reference| (e.g. 0.1).  See the module docstring for the exact rule.
    """
    t, est, ref = _as_arrays(time, estimate, reference)
    if not (band > 0.0 and math.isfinite(band)) or hold < 0.0:
        raise BadInputError(f"band must be > 0 and hold >= 0, got {band!r}, {hold!r}")
    err = np.abs(est - ref)
    limit = band * np.abs(ref) if relative else band
    t_c = first_entry(t, err - limit, hold)
    return t_c - float(t[0]) if math.isfinite(t_c) else math.nan


def observer_error_after_convergence(time, estimate, truth, band: float = ABSOLUTE_BAND,
                                     settle: float = 0.5) -> dict[str, float]:
    """Max and RMS |estimate - truth| [Pa] once converged, and the convergence time [s].

    The emulator's quick-look and the identification's before/after rule (not
    :func:`audit_chamber`'s).  Convergence is the first entry into ``band`` (0.1 atm by default); the
    error statistics are taken from that time, or from ``settle`` seconds if it
    is later (a start transient inside the band is not "after convergence").
    """
    err = np.asarray(estimate) - np.asarray(truth)
    # first sample inside the band: first_entry without hold or interpolation
    t_conv = first_entry(np.asarray(time, dtype=float), np.abs(err) - band, hold=0.0, interpolate=False)
    start = max(t_conv, float(time[0]) + settle) if math.isfinite(t_conv) else np.inf
    sel = time >= start
    if not np.any(sel):
        return {"convergence_time": t_conv, "max_error": float("nan"), "rms_error": float("nan"),
                "max_positive_error": float("nan"), "max_negative_error": float("nan")}
    e = err[sel]
    return {"convergence_time": t_conv, "max_error": float(np.max(np.abs(e))),
            "rms_error": float(np.sqrt(np.mean(e * e))),
            "max_positive_error": float(np.max(e)), "max_negative_error": float(np.min(e))}


def error_statistics(error: np.ndarray) -> dict[str, float]:
    """max |e|, RMS, most positive and most negative e [Pa] of the finite samples (NaN if none)."""
    e = np.asarray(error, dtype=float)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return {"max_abs": math.nan, "rms": math.nan, "max_positive": math.nan, "max_negative": math.nan,
                "samples": 0}
    return {"max_abs": float(np.max(np.abs(e))), "rms": float(np.sqrt(np.mean(e * e))),
            "max_positive": float(np.max(e)), "max_negative": float(np.min(e)), "samples": int(e.size)}


def phase_lag(time, estimate, reference, max_lag: float = DEFAULT_MAX_LAG) -> float:
    """Signed lag [s] of ``estimate`` behind ``reference`` by cross-correlation (module docstring).

    The time axis must be uniform (the condition stage resamples).  Non-finite
    samples are excluded pairwise.  Returns NaN when fewer than
    4 max_lag / dt samples are usable or a signal is constant.
    """
    t, est, ref = _as_arrays(time, estimate, reference)
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not dt > 0.0 or np.max(np.abs(steps - dt)) > 1e-6 * dt + 1e-12:
        raise BadInputError("phase_lag needs a uniform time axis")
    m = int(max(1, round(max_lag / dt)))
    ok = np.isfinite(est) & np.isfinite(ref)
    n = est.size
    if np.count_nonzero(ok) < 4 * m or n < 4 * m:
        return math.nan
    x = np.where(ok, est - np.mean(est[ok]), 0.0)
    y = np.where(ok, ref - np.mean(ref[ok]), 0.0)
    w = ok.astype(float)
    if not (np.any(x != 0.0) and np.any(y != 0.0)):  # a constant signal has no lag
        return math.nan
    from scipy import fft as _fft

    # linear (not circular) correlation for |lag| <= m needs n + m points
    size = _fft.next_fast_len(n + m + 1, real=True)
    fx, fy = _fft.rfft(x, size), _fft.rfft(y, size)
    # c[k] = sum_n x[n] y[n - k], normalised by the energies of both over the overlap of lag k
    # (the Pearson coefficient per lag: exactly 1 at a pure integer delay, whatever the window)
    corr = _fft.irfft(fx * np.conj(fy), size)
    lags = np.arange(-m, m + 1)
    idx = lags % size
    if ok.all():
        # overlap of lag k: x[k:] with y[:n-k] (k >= 0), x[:n+k] with y[-k:] (k < 0)
        cx = np.concatenate(([0.0], np.cumsum(x * x)))
        cy = np.concatenate(([0.0], np.cumsum(y * y)))
        pos = np.clip(lags, 0, None)
        neg = np.clip(-lags, 0, None)
        ex = cx[n - neg] - cx[pos]
        ey = cy[n - pos] - cy[neg]
    else:
        fw = _fft.rfft(w, size)
        ex = _fft.irfft(_fft.rfft(x * x, size) * np.conj(fw), size)[idx]  # sum_n x[n]^2 w[n - k]
        ey = _fft.irfft(fw * np.conj(_fft.rfft(y * y, size)), size)[idx]  # sum_n w[n] y[n - k]^2
    denom = np.sqrt(np.clip(ex, 0.0, None) * np.clip(ey, 0.0, None))
    c = np.where(denom > 0.0, corr[idx] / np.where(denom > 0.0, denom, 1.0), -np.inf)
    k = int(np.argmax(c))
    if k == 0 or k == lags.size - 1:
        # the best match is at the edge of the search: no peak inside +/- max_lag, the lag is
        # undetermined (a pure delay inside the range always peaks inside it)
        return math.nan
    c0, c1, c2 = c[k - 1], c[k], c[k + 1]
    denom = c0 - 2.0 * c1 + c2
    shift = 0.5 * (c0 - c2) / denom if denom < 0.0 else 0.0
    return float((lags[k] + shift) * dt)


def audit_chamber(time, estimate, reference, velocity=None, *, hold: float = DEFAULT_HOLD,
                  absolute_band: float = ABSOLUTE_BAND, relative_band: float = RELATIVE_BAND,
                  rest_velocity: float = DEFAULT_REST_VELOCITY, max_lag: float = DEFAULT_MAX_LAG) -> dict[str, Any]:
    """Every audit metric of one estimate against one reference (SI; module docstring).

    Returns a JSON-ready dict: ``convergence_time_absolute`` (0.1 atm band) and
    ``convergence_time_relative`` (10%) [s]; ``after_convergence``,
    ``at_rest`` and ``moving``: :func:`error_statistics` [Pa]; ``phase_lag`` [s]
    (+: estimate lags); the band and velocity settings used.
    """
    t, est, ref = _as_arrays(time, estimate, reference)
    t_abs = convergence_time(t, est, ref, absolute_band, hold=hold)
    t_rel = convergence_time(t, est, ref, relative_band, relative=True, hold=hold)
    err = est - ref
    out: dict[str, Any] = {
        "convergence_time_absolute": t_abs,
        "convergence_time_relative": t_rel,
        "absolute_band": float(absolute_band),
        "relative_band": float(relative_band),
        "hold": float(hold),
    }
    if math.isfinite(t_abs):
        after = t >= t[0] + t_abs
        # the first sample at or after the interpolated crossing
    else:
        after = np.zeros(t.size, dtype=bool)
    out["after_convergence"] = error_statistics(err[after])
    if velocity is not None:
        v = np.asarray(velocity, dtype=float)
        if v.shape != t.shape:
            raise BadInputError(f"velocity of shape {v.shape} does not match time {t.shape}")
        rest = np.abs(v) < rest_velocity
        out["at_rest"] = error_statistics(err[after & rest])
        out["moving"] = error_statistics(err[after & ~rest & np.isfinite(v)])
        out["rest_velocity"] = float(rest_velocity)
    if np.count_nonzero(after) >= 2:   # converged on the last sample: no lag to measure (NaN, as phase_lag's short-log rule)
        first = int(np.argmax(after))
        out["phase_lag"] = phase_lag(t[first:], est[first:], ref[first:], max_lag)
    else:
        out["phase_lag"] = math.nan
    out["max_lag_searched"] = float(max_lag)
    return out
