"""Low-pass filters from scipy.signal, NaN-aware: gaps split the signal into segments.

A NaN sample marks "no sample" (a gap of the resampled log, see
:mod:`pipeline.condition.resample`).  A filter never runs across a gap: each
contiguous run of finite samples is filtered on its own (zero-phase filters
pad it at both ends, causal ones start in steady state at its first sample),
and the NaNs stay NaN.  Filtering across a gap would smear the samples on one
side into the other and invent values inside it.

- :func:`lowpass_zero_phase`: Butterworth, second-order sections, forward and
  backward (``scipy.signal.sosfiltfilt``): zero phase, magnitude |H_butter|^2,
  i.e. -6.02 dB (amplitude 1/2) at ``cutoff_hz``.  Offline use.
- :func:`lowpass_causal`: the same Butterworth once forward (``sosfilt``):
  -3.01 dB at ``cutoff_hz`` and the Butterworth phase lag, as an online filter on
  the rig would have.

The digital design (``scipy.signal.butter(..., fs=)``) prewarps, so the corner
sits exactly at ``cutoff_hz``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import signal

from pipeline.condition.errors import MethodError, SamplingError


def contiguous_segments(values: np.ndarray) -> list[slice]:
    """Slices of the runs of finite samples of ``values`` (a 1-D array), in order."""
    finite = np.isfinite(np.asarray(values, dtype=float))
    if finite.ndim != 1:
        raise SamplingError("contiguous_segments: expected a 1-D array")
    edges = np.diff(np.concatenate(([0], finite.view(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    return [slice(int(a), int(b)) for a, b in zip(starts, stops)]


def apply_per_segment(values: np.ndarray, func: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """``func`` applied to each run of finite samples; NaN elsewhere (the gaps stay gaps)."""
    x = np.asarray(values, dtype=float)
    out = np.full(x.shape, np.nan)
    for seg in contiguous_segments(x):
        out[seg] = func(x[seg])
    return out


def butter_lowpass(sample_time: float, cutoff_hz: float, order: int = 4) -> np.ndarray:
    """Digital Butterworth low-pass as second-order sections (corner exactly at ``cutoff_hz``)."""
    if not (sample_time > 0.0 and np.isfinite(sample_time)):
        raise SamplingError(f"sample time must be positive and finite, got {sample_time!r}")
    nyquist = 0.5 / sample_time
    if not (0.0 < cutoff_hz < nyquist):
        raise MethodError(f"cut-off {cutoff_hz!r} Hz must lie in (0, {nyquist:g}) Hz (the Nyquist frequency)")
    if int(order) != order or order < 1:
        raise MethodError(f"filter order must be a positive integer, got {order!r}")
    return signal.butter(int(order), cutoff_hz, btype="low", output="sos", fs=1.0 / sample_time)


def _zero_phase(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    if x.size == 1:
        return x.copy()  # a single sample: the low-pass of a constant is the constant
    # sosfiltfilt's default pad (odd extension) or as much as the segment allows.
    default = 3 * (2 * len(sos) + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum())))
    return signal.sosfiltfilt(sos, x, padtype="odd", padlen=min(default, x.size - 1))


def _causal(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    zi = signal.sosfilt_zi(sos) * x[0]  # steady state at the first sample: no start-up transient
    y, _ = signal.sosfilt(sos, x, zi=zi)
    return y


def lowpass_zero_phase(values: np.ndarray, sample_time: float, cutoff_hz: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass (``sosfiltfilt``) per contiguous segment; NaN gaps kept.

    The magnitude is that of the Butterworth squared: 1/(1 + (f/fc)^(2 order))
    per pass, so the amplitude is 1/2 at ``cutoff_hz``; the phase is zero at
    every frequency (no delay).  Each segment is padded by odd extension (the
    scipy default) with at most ``len(segment) - 1`` samples.
    """
    sos = butter_lowpass(sample_time, cutoff_hz, order)
    return apply_per_segment(values, lambda x: _zero_phase(sos, x))


def lowpass_causal(values: np.ndarray, sample_time: float, cutoff_hz: float, order: int = 2) -> np.ndarray:
    """Causal Butterworth low-pass (``sosfilt``) per contiguous segment, each started in steady state.

    Amplitude 1/sqrt(2) at ``cutoff_hz`` and the Butterworth phase lag; what an
    online filter does.  Restarting at each segment keeps the gap from being
    bridged by the filter's memory.
    """
    sos = butter_lowpass(sample_time, cutoff_hz, order)
    return apply_per_segment(values, lambda x: _causal(sos, x))
