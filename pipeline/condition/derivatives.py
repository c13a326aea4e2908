"""Velocity and acceleration from the logged position.

(a) :func:`analog_differentiator_emulation`: the rig's differentiators,
    H(s) = s/(s/w_c + 1) with a first-order roll-off at 50 Hz, velocity from the
    position and acceleration from that velocity, causal (Ch. III sec. 5,
    Ch. IV sec. 5).  The same discrete filter as the emulator's sensor model
    (:func:`pipeline.physics.sensors.analog_differentiator`, bilinear without
    prewarp), so emulated and logged signals agree sample for sample when fed
    the same input.  The rig differentiates the analog signal; this emulation
    differentiates the logged (quantised) one, which adds the ADC's
    quantisation noise, differentiated.

(b) Offline zero-lag estimators tuned from the data alone
    (:mod:`pipeline.condition.spectrum`: noise floor and signal bins of the
    position's periodogram; a SURE-like estimate of each estimator's
    mean-square derivative error from it):

    - ``"kalman"``: RTS smoother of an integrator-chain model
      (:mod:`pipeline.condition.kalman`), cut-off (process noise) minimising the
      estimated error, velocity and acceleration tuned and smoothed separately;
    - ``"savgol"``: Savitzky-Golay, window and order minimising the estimated
      error (:mod:`pipeline.condition.savgol`);
    - ``"auto"``: per segment and per derivative, both are tuned, then run
      with those settings on a surrogate of the segment (random phases at the
      signal bins of the spectrum, plus white noise at the floor; the true
      derivatives of the surrogate are known), and the one with the lower RMS
      error over the whole surrogate, ends included, is used.  The tuning risk
      sees only the interior; the ends decide between the two: the Savitzky-
      Golay edge fits (a degree-10 polynomial over up to 2 s) extrapolate
      slow, smooth motion better than the smoother, whose integrator-chain
      prior is poor for one-sided data; for fast edges it is the other way.

    Both are zero-phase (symmetric in time), so no lag.  Gaps (NaN positions
    or time steps longer than 1.5 sample times) split the data into segments
    estimated independently; the gaps stay NaN.

The tuning assumes the position noise is white (potentiometer noise plus
ADC quantisation).  Estimate at the logged rate: a position resampled to
another rate has coloured noise (interpolation is a low-pass), the floor read
above fs/4 is then too low and the estimate is smoothed too little.

Units: SI (position m, time s, velocity m/s, acceleration m/s^2); the
functions work in any consistent units.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.condition import kalman as _kalman
from pipeline.condition import savgol as _savgol
from pipeline.condition.errors import MethodError, SamplingError
from pipeline.condition.filters import contiguous_segments
from pipeline.condition.spectrum import MIN_TUNING_SAMPLES, PositionSpectrum, position_spectrum, surrogate
from pipeline.physics.sensors import analog_differentiator

#: Methods of :func:`estimate_derivatives`.
DERIVATIVE_METHODS = ("auto", "savgol", "kalman")
#: Seed of the surrogate on which "auto" compares the estimators (results are reproducible).
AUTO_SEED = 20240611
#: A time step longer than this many median steps is a gap.
GAP_FACTOR = 1.5
#: Relative tolerance on the uniformity of the time steps inside a segment.
UNIFORM_TOLERANCE = 1e-6
#: Segments shorter than this get NaN derivatives (an acceleration needs three samples).
MIN_SEGMENT_SAMPLES = 3


def analog_differentiator_emulation(position: np.ndarray, sample_time: float,
                                    cutoff_hz: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """The rig's analog differentiators applied to ``position``: (velocity, acceleration).

    Causal; each contiguous segment (NaN = gap) starts in steady state at its
    first sample (velocity 0, acceleration 0), as
    :meth:`pipeline.emulate.sensors.PositionSensor.reset` does.
    """
    x = np.asarray(position, dtype=float)
    if not (sample_time > 0.0 and math.isfinite(sample_time)):
        raise SamplingError(f"sample time must be positive and finite, got {sample_time!r}")
    if not (0.0 < cutoff_hz < 0.5 / sample_time):
        raise MethodError(f"differentiator cut-off {cutoff_hz!r} Hz must lie in (0, {0.5 / sample_time:g}) Hz")
    velocity = np.full(x.shape, np.nan)
    acceleration = np.full(x.shape, np.nan)
    for seg in contiguous_segments(x):
        vel_filter = analog_differentiator(sample_time, cutoff_hz)
        acc_filter = analog_differentiator(sample_time, cutoff_hz)
        v = vel_filter.filter_array(x[seg], initial_input=float(x[seg][0]))
        velocity[seg] = v
        acceleration[seg] = acc_filter.filter_array(v, initial_input=0.0)
    return velocity, acceleration


# --------------------------------------------------------------- tuning


@dataclass
class _Tuning:
    """How one derivative is estimated on the segments sharing one spectrum."""

    derivative: int
    method: str  # "kalman" or "savgol"
    info: dict[str, Any]
    cutoff_hz: float = 0.0
    kalman_order: int = 0
    half_width: int = 0
    savgol_order: int = 0


def _apply(tuning: _Tuning, y: np.ndarray, sample_time: float, noise_std: float) -> tuple[np.ndarray, dict[str, Any]]:
    d = tuning.derivative
    if tuning.method == "kalman":
        return _kalman.rts_smooth(y, sample_time, tuning.cutoff_hz, noise_std, tuning.kalman_order)[:, d], tuning.info
    # A tuning borrowed from a longer segment may not fit: shrink the window, keep the order below it.
    half_width = int(min(tuning.half_width, (y.size - 1) // 2))
    order = int(min(tuning.savgol_order, 2 * half_width))
    if half_width < 1 or order < d:
        return np.full(y.size, np.nan), {"method": "savgol", "note": "segment too short for a window"}
    info = dict(tuning.info)
    if half_width != tuning.half_width or order != tuning.savgol_order:
        info.update(window=2 * half_width + 1, order=order, note="window shrunk to the segment")
    return _savgol.savgol_apply(y, sample_time, half_width, order, d), info


def _kalman_tuning(y: np.ndarray, spectrum: PositionSpectrum, d: int, order: int, tuning: str) -> _Tuning:
    if tuning == "risk":
        fc, predicted = _kalman.tune_cutoff_risk(spectrum, d, order)
    elif tuning == "likelihood":
        fc = _kalman.tune_cutoff_likelihood(y, spectrum.sample_time, spectrum.noise_std, order)
        risk = float(_kalman.smoother_risk(spectrum, order, d, np.array([fc]))[0])
        predicted = math.sqrt(max(risk, 0.0))
    else:
        raise MethodError(f"Kalman tuning must be 'risk' or 'likelihood', got {tuning!r}")
    info = {"method": "kalman", "order": int(order), "tuning": tuning, "cutoff_hz": float(fc),
            "predicted_rms": float(predicted)}
    return _Tuning(d, "kalman", info, cutoff_hz=float(fc), kalman_order=int(order))


def _savgol_tuning(spectrum: PositionSpectrum, d: int) -> _Tuning:
    half_width, order, predicted = _savgol.tune_savgol(spectrum, d)
    info = {"method": "savgol", "window": 2 * half_width + 1, "order": int(order), "predicted_rms": float(predicted)}
    return _Tuning(d, "savgol", info, half_width=int(half_width), savgol_order=int(order))


def _tune(y: np.ndarray, spectrum: PositionSpectrum, method: str, kalman_order: int,
          kalman_tuning: str) -> tuple[list[_Tuning], dict[int, np.ndarray]]:
    """Tunings of velocity and acceleration for the segment ``y`` the spectrum comes from.

    Returns the tunings and, for "auto", the estimates of ``y`` already computed
    on the way (so they are not computed twice).
    """
    if method == "kalman":
        return [_kalman_tuning(y, spectrum, d, kalman_order, kalman_tuning) for d in (1, 2)], {}
    if method == "savgol":
        return [_savgol_tuning(spectrum, d) for d in (1, 2)], {}
    # auto: both tuned on the spectrum, then compared on a surrogate with that spectrum plus the
    # noise floor (end effects included), each with the parameters tuned on the data.
    rng = np.random.default_rng(AUTO_SEED)
    sx, sv, sa = surrogate(spectrum, rng)
    noisy = sx + spectrum.noise_std * rng.standard_normal(sx.size)
    tunings: list[_Tuning] = []
    done: dict[int, np.ndarray] = {}
    for d, truth in ((1, sv), (2, sa)):
        kt = _kalman_tuning(y, spectrum, d, kalman_order, kalman_tuning)
        st = _savgol_tuning(spectrum, d)
        if y.size == noisy.size:  # one smoother run for the data and the surrogate
            states = _kalman.rts_smooth(np.column_stack((y, noisy)), spectrum.sample_time, kt.cutoff_hz,
                                        spectrum.noise_std, kalman_order)
            on_data, on_surrogate = states[:, 0, d], states[:, 1, d]
        else:  # a long record: the surrogate has the (bounded) length of the Welch spectrum
            on_surrogate = _kalman.rts_smooth(noisy, spectrum.sample_time, kt.cutoff_hz, spectrum.noise_std,
                                              kalman_order)[:, d]
            on_data = None
        k_rms = float(np.sqrt(np.mean((on_surrogate - truth) ** 2)))
        s_est = _savgol.savgol_apply(noisy, spectrum.sample_time, st.half_width, st.savgol_order, d)
        s_rms = float(np.sqrt(np.mean((s_est - truth) ** 2)))
        chosen = st if s_rms < k_rms else kt
        chosen.info = dict(chosen.info, surrogate_rms={"kalman": k_rms, "savgol": s_rms})
        tunings.append(chosen)
        if chosen is kt and on_data is not None:
            done[d] = on_data
    return tunings, done


# --------------------------------------------------------------- public API


def _segments(time: np.ndarray, position: np.ndarray) -> tuple[list[slice], float]:
    if time.ndim != 1 or time.shape != position.shape:
        raise SamplingError(f"time and position must be 1-D arrays of one length, got {time.shape} and {position.shape}")
    if time.size < 2:
        raise SamplingError(f"need at least 2 samples, got {time.size}")
    if not np.all(np.isfinite(time)):
        raise SamplingError("the time axis has non-finite values")
    step = np.diff(time)
    if not np.all(step > 0.0):
        i = int(np.flatnonzero(step <= 0.0)[0])
        raise SamplingError(f"time must increase: t = {time[i + 1]!r} s after {time[i]!r} s")
    dt = float(np.median(step))
    pieces: list[slice] = []
    cuts = np.flatnonzero(step > GAP_FACTOR * dt) + 1
    bounds = np.concatenate(([0], cuts, [time.size]))
    for a, b in zip(bounds[:-1], bounds[1:]):
        for seg in contiguous_segments(position[a:b]):
            s = slice(int(a) + seg.start, int(a) + seg.stop)
            inner = step[s.start:s.stop - 1]
            if inner.size and np.max(np.abs(inner - dt)) > UNIFORM_TOLERANCE * dt:
                i = s.start + int(np.argmax(np.abs(inner - dt)))
                raise SamplingError(
                    f"irregular sampling at t = {time[i]!r} s (step {step[i]!r} s, median {dt!r} s); "
                    "resample to a uniform grid first (pipeline.condition.resample)")
            pieces.append(s)
    return pieces, dt


def estimate_derivatives(time: np.ndarray, position: np.ndarray, method: str = "auto", *,
                         kalman_order: int = _kalman.DEFAULT_ORDER,
                         kalman_tuning: str = "risk") -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Zero-lag velocity and acceleration of ``position`` sampled at ``time``, tuned from the data.

    Args:
        time: sample times [s], increasing, uniform inside each segment (resample
            irregular logs first); a step over 1.5 median steps is a gap.
        position: [m]; NaN marks a missing sample (a gap).
        method: "auto", "savgol" or "kalman" (module docstring).
        kalman_order: states of the integrator-chain model (5: white 5th derivative).
        kalman_tuning: "risk" (estimated-error minimum) or "likelihood"
            (innovation likelihood maximum).

    Returns:
        (velocity [m/s], acceleration [m/s^2], info): NaN in gaps and in
        segments under 3 samples; ``info`` (JSON-ready) holds the sample time,
        the time spent and, per segment, its time range, the noise RMS found and
        the method and parameters used for each derivative with the predicted
        RMS error.  A segment under 256 samples is tuned with the spectrum of
        the longest segment (same sensor, same motion), unless that one shows
        no signal band (the piston at rest): then with its own samples.
    """
    if method not in DERIVATIVE_METHODS:
        raise MethodError(f"derivative method must be one of {', '.join(DERIVATIVE_METHODS)}, got {method!r}")
    started = _time.perf_counter()
    t = np.asarray(time, dtype=float)
    x = np.asarray(position, dtype=float)
    segments, dt = _segments(t, x)
    velocity = np.full(x.shape, np.nan)
    acceleration = np.full(x.shape, np.nan)
    longest = max(segments, key=lambda s: s.stop - s.start, default=None)
    shared: tuple[PositionSpectrum, list[_Tuning]] | None = None
    seg_info: list[dict[str, Any]] = []
    if longest is not None and longest.stop - longest.start >= MIN_TUNING_SAMPLES:
        spectrum = position_spectrum(x[longest], dt)
        tunings, done = _tune(x[longest], spectrum, method, kalman_order, kalman_tuning)
        shared = (spectrum, tunings)
    for seg in segments:
        n = seg.stop - seg.start
        record: dict[str, Any] = {"start_time": float(t[seg.start]), "end_time": float(t[seg.stop - 1]), "samples": n}
        seg_info.append(record)
        if n < MIN_SEGMENT_SAMPLES:
            record["note"] = f"fewer than {MIN_SEGMENT_SAMPLES} samples: no estimate"
            continue
        own_done: dict[int, np.ndarray] = {}
        if seg is longest and shared is not None:
            spectrum, tunings = shared
            own_done = done
        elif n >= MIN_TUNING_SAMPLES or (n >= 8 and (shared is None or not shared[0].bandwidth_hz > 0.0)):
            # a lender with no signal band (the piston held still) says nothing about a moving segment
            spectrum = position_spectrum(x[seg], dt)
            tunings, own_done = _tune(x[seg], spectrum, method, kalman_order, kalman_tuning)
            if n < MIN_TUNING_SAMPLES and shared is not None:
                record["tuning_from"] = "own samples (the longest segment shows no motion)"
        elif shared is not None:
            spectrum, tunings = shared
            record["tuning_from"] = "longest segment"
        else:
            record["note"] = "fewer than 8 samples and no longer segment to tune from: no estimate"
            continue
        outputs = []
        for tuning in tunings:
            if tuning.derivative in own_done:
                outputs.append((own_done[tuning.derivative], tuning.info))
            else:
                outputs.append(_apply(tuning, x[seg], dt, spectrum.noise_std))
        (v, vi), (a, ai) = outputs
        velocity[seg] = v
        acceleration[seg] = a
        record.update(noise_std=spectrum.noise_std, signal_bandwidth_hz=spectrum.bandwidth_hz,
                      velocity=vi, acceleration=ai)
    info: dict[str, Any] = {"method": method, "sample_time": dt, "segments": seg_info,
                            "elapsed_s": _time.perf_counter() - started}
    return velocity, acceleration, info


def savgol_derivatives(time: np.ndarray, position: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """:func:`estimate_derivatives` with ``method="savgol"``."""
    return estimate_derivatives(time, position, "savgol")


def kalman_derivatives(time: np.ndarray, position: np.ndarray, order: int = _kalman.DEFAULT_ORDER,
                       tuning: str = "risk") -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """:func:`estimate_derivatives` with ``method="kalman"``."""
    return estimate_derivatives(time, position, "kalman", kalman_order=order, kalman_tuning=tuning)
