"""What the data say about themselves: the noise floor and the signal's spectrum.

The derivative estimators are tuned from one periodogram of the position
(no knowledge of the true signal).  The model: position = band-limited signal +
white noise (potentiometer noise plus ADC quantisation, Ch. III sec. 5 and the
sensor model of :mod:`pipeline.emulate.sensors`).

- Periodogram: the segment minus its least-squares line, times a Hann window,
  ``P_k = |FFT(w y)_k|^2 / sum(w^2)``.  Then ``E[P_k]`` is the power per bin in
  the units where the variance of the samples is ``(1/N) sum_k P_k`` (so white
  noise of variance s^2 has ``E[P_k] = s^2``).  The Hann taper matters: a
  rectangular window leaks a 15 mm, 0.5 Hz sine above a 0.05 mm noise floor at
  every frequency; Hann leakage falls as 1/k^6 and is under the floor within
  about 20 bins.  The price: the taper hides the segment's ends, so motion
  that sits within the first or last ~10% of a segment counts little in the
  tuning.  Measured (benchmark signals, 6 noise draws): 10 s and 3 s records
  meet the issue's figures; 1 s records do not when the motion is at the ends
  (a 0.5 Hz square wave whose only edges are the record's first and last
  75 ms: velocity 5.9x the figure; half a period of a 0.5 Hz sine: 2.7x).  A
  Tukey(0.5) taper brings the square to 0.66x, but its leakage spoils the
  slow sine (0.5 Hz, 3 s: 0.76x -> 1.5x of the figure); Hann is kept.
- Noise floor ``N0``: median of ``P_k`` over the upper half of the band
  (f >= fs/4) divided by ln 2 (a periodogram bin of white noise is exponential,
  median = ln 2 times the mean).  Robust to signal in up to half of those bins.
  If the logged position was anti-alias filtered below fs/4 the floor is
  under-estimated (the tuning then smooths less than it should).
- Signal bins: ``P_k > c N0`` with ``c = ln(M) + 7`` (M bins): a bin of pure
  noise exceeds it with probability exp(-c), so the expected number of false
  signal bins is ``exp(-7) = 1e-3`` per spectrum.  The level is strict because
  one false bin at a few hundred Hz, weighted by f^4 in the acceleration's
  error, wrecks the tuning (with ``ln(M) + 2`` it did so for 4 of 48 noise
  draws of the benchmark signals; with ``+ 7`` for none, and the square wave,
  whose weak harmonics it drops, lost nothing).  Their power ``P_k - N0``
  estimates the signal's.  Signal below ``c N0`` per bin is ignored; the
  Wiener filter would pass little of it anyway (it passes a bin in
  proportion to S/(S + N0)).

Long records (more than ``MAX_SPECTRUM_SAMPLES``, about 33 s at 1 kHz): the
periodogram above is replaced by Welch's average of periodograms of segments
of ``MAX_SPECTRUM_SAMPLES`` (each minus its own least-squares line, Hann
window, 50% overlap), and the spectrum describes a record of that length
(``n_samples = MAX_SPECTRUM_SAMPLES``).  The tuning's cost then stays bounded
(the number of signal bins no longer grows with the log: every risk
evaluation of the search is O(bins x window)), and the averaged bins are
less variable, so the threshold above is conservative for them; the floor is
their median divided by the median of a mean of K exponential bins
(``Gamma(K)/K``, K segments) instead of ln 2.  The
windows searched are at most 8 s long, well inside one segment.  Shorter
records (every shipped dataset) keep the single periodogram.

The same spectrum gives an estimate of the mean-square error of any linear,
shift-invariant derivative estimator with frequency response ``G`` (risk):
``(2/N) sum_signal |G_k - (i w_k)^d|^2 S_k + N0 * noise_gain``, where
``noise_gain`` is the sum of the squared impulse response (the white-noise
power gain).  The tuners minimise it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from pipeline.condition.errors import SamplingError

#: Fewest samples a segment needs for its own periodogram; shorter segments
#: borrow the tuning of the longest segment of the same channel.
MIN_TUNING_SAMPLES = 256

#: The noise floor is taken from frequencies at or above this fraction of the sample rate.
NOISE_BAND_START = 0.25

#: Added to ln(M) in the signal-bin threshold (expected false signal bins per spectrum: exp(-7)).
THRESHOLD_MARGIN = 7.0

#: Longest record with a single periodogram; longer ones average Welch segments of this length (2**15, 33 s at
#: 1 kHz: longer than every shipped log with a position, whose tuning is therefore unchanged).
MAX_SPECTRUM_SAMPLES = 1 << 15


@dataclass(frozen=True)
class PositionSpectrum:
    """The periodogram of one segment, its white-noise floor and its signal bins.

    Attributes:
        sample_time: [s].
        n_samples: length of the segment.
        bins: index of each signal bin in ``numpy.fft.rfftfreq(n_samples, sample_time)``.
        frequency: frequency of each signal bin [Hz].
        signal_power: estimated signal power ``P_k - N0`` of each signal bin
            (units of the position squared, per bin as in the module docstring).
        noise_power: white-noise floor ``N0`` = noise variance per sample.
        threshold: ``c`` of the signal-bin test ``P_k > c N0``.
    """

    sample_time: float
    n_samples: int
    bins: np.ndarray
    frequency: np.ndarray
    signal_power: np.ndarray
    noise_power: float
    threshold: float

    @property
    def noise_std(self) -> float:
        """White-noise RMS of the position estimated from the data [position unit]."""
        return math.sqrt(self.noise_power)

    @property
    def bandwidth_hz(self) -> float:
        """Highest frequency with signal above the threshold [Hz] (0 if none)."""
        return float(self.frequency.max()) if self.frequency.size else 0.0

    def bias_power(self, error_response: np.ndarray) -> np.ndarray:
        """``(2/N) sum_k |E_k|^2 S_k`` for error responses ``E`` (last axis = signal bins)."""
        return (2.0 / self.n_samples) * np.sum(np.abs(error_response) ** 2 * self.signal_power, axis=-1)


def surrogate(spectrum: PositionSpectrum, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random signal with the estimated spectrum and its exact velocity and acceleration.

    Random phases at the signal bins, amplitude ``sqrt(4 S_k / N)`` (so its
    variance is ``(2/N) sum S_k``), synthesised by inverse FFT: periodic over the
    segment, so the segment's ends are not special for the signal itself, only
    for an estimator that sees the segment alone.  Used by the "auto" choice
    to compare estimators end effects included (add white noise of variance
    ``noise_power`` to it first).
    """
    n = spectrum.n_samples
    coef = np.zeros(n // 2 + 1, dtype=complex)
    phase = rng.uniform(0.0, 2.0 * np.pi, spectrum.bins.size)
    # irfft(c)[j] = (1/n) sum c_k e^{i 2 pi k j / n} (+ conj): a cosine of amplitude A needs c_k = n A / 2.
    coef[spectrum.bins] = 0.5 * n * np.sqrt(4.0 * spectrum.signal_power / n) * np.exp(1j * phase)
    w = 2j * np.pi * np.fft.rfftfreq(n, spectrum.sample_time)
    return (np.fft.irfft(coef, n), np.fft.irfft(coef * w, n), np.fft.irfft(coef * w * w, n))


@functools.lru_cache(maxsize=4)
def _taper(n: int) -> tuple[np.ndarray, float, np.ndarray, float]:
    """(centred sample index kc, kc . kc, Hann window, window . window) of an ``n``-sample segment.

    The same arrays and dot products every segment of a Welch average recomputed (the same bits: a
    function of ``n`` only); computed once, since each ``np.dot`` goes to the threaded BLAS, ~2 ms of CPU
    per 2**15-sample call on this loaded 2-core machine (measured), 2 of the 3 per segment.
    """
    kc = np.arange(n, dtype=float) - 0.5 * (n - 1)
    window = np.hanning(n)
    kc.flags.writeable = window.flags.writeable = False
    return kc, float(np.dot(kc, kc)), window, float(np.dot(window, window))


def _tapered_power(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hann-tapered periodogram of ``y`` minus its least-squares line (module docstring)."""
    kc, kk, window, ww = _taper(y.size)
    slope = float(np.dot(kc, y) / kk)
    detrended = y - y.mean() - slope * kc
    return np.abs(np.fft.rfft(detrended * window)) ** 2 / ww, detrended


def _welch_power(y: np.ndarray, length: int) -> tuple[np.ndarray, float, int]:
    """Mean tapered periodogram over segments of ``length`` with 50% overlap, the mean detrended power, the count."""
    step = length // 2
    starts = list(range(0, y.size - length + 1, step))
    if starts[-1] + length < y.size:
        starts.append(y.size - length)  # the last samples count too
    total = np.zeros(length // 2 + 1)
    var = 0.0
    for a in starts:
        p, d = _tapered_power(y[a:a + length])
        total += p
        var += float(np.mean(d**2))
    return total / len(starts), var / len(starts), len(starts)


def position_spectrum(position: np.ndarray, sample_time: float,
                      max_samples: int = MAX_SPECTRUM_SAMPLES) -> PositionSpectrum:
    """Periodogram (Welch average above ``max_samples``), noise floor and signal bins of a finite segment."""
    y = np.asarray(position, dtype=float)
    n = y.size
    if n < 8:
        raise SamplingError(f"a spectrum needs at least 8 samples, got {n}")
    if not np.all(np.isfinite(y)):
        raise SamplingError("position_spectrum: the segment has non-finite samples (split at gaps first)")
    if n > max_samples:
        n = int(max_samples)
        power, variance, count = _welch_power(y, n)
        # a mean of `count` exponential bins is Gamma(count)/count: its median, not ln 2, per unit mean
        # (the 50%-overlapped Hann segments are nearly independent: correlation of their powers ~0.03)
        median_per_mean = welch_median_per_mean(count)
    else:
        power, detrended = _tapered_power(y)
        variance = float(np.mean(detrended**2))
        median_per_mean = math.log(2.0)
    return spectrum_from_power(power, variance, median_per_mean, n, sample_time)


def welch_median_per_mean(count: int) -> float:
    """Median per unit mean of an average of ``count`` periodograms' bins (Gamma(count)/count)."""
    return float(stats.gamma(count).median()) / count


def spectrum_from_power(power: np.ndarray, variance: float, median_per_mean: float, n: int,
                        sample_time: float) -> PositionSpectrum:
    """Noise floor and signal bins of a (Welch-averaged) tapered periodogram of ``n``-sample segments.

    Split from :func:`position_spectrum` so that a Welch average accumulated window by window
    (:mod:`pipeline.streaming`) gives the same spectrum.
    """
    freq = np.fft.rfftfreq(n, sample_time)
    upper = freq >= NOISE_BAND_START / sample_time
    n0 = float(np.median(power[upper])) / median_per_mean
    # Exactly noise-free (or constant) data: keep a floor far below the signal so the tuning stays defined.
    n0 = max(n0, 1e-24 * variance + 1e-300)
    threshold = math.log(power.size) + THRESHOLD_MARGIN
    sig = np.flatnonzero(power > threshold * n0)
    sig = sig[sig > 0]  # the DC bin carries the trend, which every estimator here passes exactly
    return PositionSpectrum(
        sample_time=float(sample_time),
        n_samples=n,
        bins=sig,
        frequency=freq[sig],
        signal_power=power[sig] - n0,
        noise_power=n0,
        threshold=threshold,
    )
