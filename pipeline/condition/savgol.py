"""Savitzky-Golay derivatives with the window and polynomial order chosen from the data.

Apply: ``scipy.signal.savgol_filter``'s definition with ``mode="interp"`` (a
least-squares polynomial of degree ``order`` over a centred window of
``2 M + 1`` samples, differentiated at the centre; the first and last ``M``
samples from the polynomial fitted to the first / last window).  The interior
is one FFT convolution (``scipy.signal.fftconvolve``) instead of
``savgol_filter``'s direct one, which costs ``O(N W)`` and takes tens of ms for
the 1-2 s windows a slow signal needs; the numbers are the same (tests).

Tune: for each candidate (order, M) the weights ``g`` of the centre estimate
are computed from the normal equations in the scaled abscissa ``u = m/M``
(``scipy.signal.savgol_coeffs`` builds a pseudo-inverse and takes ~20 ms per
call for long windows, too slow for a search), and the risk of
:mod:`pipeline.condition.spectrum` is evaluated exactly: the response
``G(f) = sum_m g_m exp(i 2 pi f T m)`` at the signal bins and the noise gain
``sum g_m^2``.  The search: even orders 2..10 (an odd order gives the same
centre weights as the even one next to it for the derivatives asked for), for
each a log grid of 16 half-widths from the shortest window to a quarter of the
segment (at most 4096), refined between the neighbours of the best.  The
risk is that of the interior; how the edge fits do is judged by "auto" on a
surrogate (:mod:`pipeline.condition.derivatives`).

Note: ``scipy.signal.savgol_coeffs`` / ``savgol_filter`` (scipy 1.17) lose
their digits for high orders and long windows (unscaled abscissa): order 10
over 81 samples already gives 68% error on an exact degree-10 polynomial, a
2001-sample window of order 10 returns zeros.  The normal equations in the
scaled abscissa here are exact to ~1e-10 on polynomials (tests).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import signal

from pipeline.condition.errors import MethodError
from pipeline.condition.spectrum import PositionSpectrum

#: Polynomial orders searched (even; see module docstring).
ORDERS = (2, 4, 6, 8, 10)
#: Half-widths per order on the coarse log grid.
GRID_POINTS = 16
#: Longest half-width searched (8 s windows at 1 kHz): keeps the search cheap on long records.
MAX_HALF_WIDTH = 4096


@njit(cache=True)
def _centre_weights(half_width, order, derivative, sample_time):
    """Correlation weights g_m, m = -M..M, of the d-th derivative at the window centre."""
    M = half_width
    W = 2 * M + 1
    u = np.empty(W)
    for i in range(W):
        u[i] = (i - M) / M
    p = order
    moments = np.zeros(2 * p + 1)
    for i in range(W):
        v = 1.0
        for k in range(2 * p + 1):
            moments[k] += v
            v *= u[i]
    gram = np.empty((p + 1, p + 1))
    for j in range(p + 1):
        for k in range(p + 1):
            gram[j, k] = moments[j + k]
    rhs = np.zeros(p + 1)
    rhs[derivative] = 1.0
    z = np.linalg.solve(gram, rhs)
    fact = 1.0
    for k in range(2, derivative + 1):
        fact *= k
    scale = fact / (M * sample_time) ** derivative
    g = np.empty(W)
    for i in range(W):
        s = 0.0
        v = 1.0
        for j in range(p + 1):
            s += z[j] * v
            v *= u[i]
        g[i] = s * scale
    return g


@njit(cache=True)
def _risk(half_width, order, derivative, sample_time, freq, spow, n_samples, noise_power):
    """Estimated mean-square error of the interior SG derivative (bias at the signal bins + noise)."""
    g = _centre_weights(half_width, order, derivative, sample_time)
    M = half_width
    noise_gain = 0.0
    for i in range(g.size):
        noise_gain += g[i] * g[i]
    bias = 0.0
    even = derivative % 2 == 0
    sign = -1.0 if derivative % 4 >= 2 else 1.0  # (i w)^d is real (+/-) or imaginary (+/- i)
    for k in range(freq.size):
        w = 2.0 * math.pi * freq[k] * sample_time
        # g is even (d even) or odd (d odd) in m, so the response is real or imaginary;
        # cos(w m), sin(w m) by rotation (no trig call per term).
        cw = math.cos(w)
        sw = math.sin(w)
        c = 1.0
        sn = 0.0
        s = g[M] if even else 0.0
        for m in range(1, M + 1):
            c, sn = c * cw - sn * sw, sn * cw + c * sw
            s += 2.0 * g[M + m] * (c if even else sn)
        err = s - sign * (2.0 * math.pi * freq[k]) ** derivative
        bias += err * err * spow[k]
    return 2.0 / n_samples * bias + noise_power * noise_gain


def savgol_weights(half_width: int, order: int, derivative: int, sample_time: float) -> np.ndarray:
    """Weights g (length 2M+1) with estimate[n] = sum_m g[m + M] y[n + m] (same as savgol_coeffs, use='dot')."""
    _check(half_width, order, derivative)
    return _centre_weights(int(half_width), int(order), int(derivative), float(sample_time))


def savgol_risk(spectrum: PositionSpectrum, half_width: int, order: int, derivative: int) -> float:
    """Estimated mean-square error of the interior SG estimate of the ``derivative``-th derivative."""
    _check(half_width, order, derivative)
    return float(_risk(int(half_width), int(order), int(derivative), spectrum.sample_time, spectrum.frequency,
                       spectrum.signal_power, spectrum.n_samples, spectrum.noise_power))


def _check(half_width: int, order: int, derivative: int) -> None:
    if order < derivative or order < 1:
        raise MethodError(f"Savitzky-Golay order {order} cannot give derivative {derivative}")
    if 2 * half_width + 1 <= order:
        raise MethodError(f"Savitzky-Golay window {2 * half_width + 1} must exceed the order {order}")


def _candidates(order: int, n_samples: int, points: int) -> np.ndarray:
    low = order // 2 + 1
    high = max(low, min((n_samples - 1) // 4, MAX_HALF_WIDTH))
    return np.unique(np.round(np.geomspace(low, high, points)).astype(np.int64))


def tune_savgol(spectrum: PositionSpectrum, derivative: int, orders: tuple[int, ...] = ORDERS) -> tuple[int, int, float]:
    """(half_width, order, predicted RMS) minimising the interior risk for the ``derivative``-th derivative."""
    best = (math.inf, 0, 0)
    for order in orders:
        if order < derivative:
            continue
        grid = _candidates(order, spectrum.n_samples, GRID_POINTS)
        if grid.size == 0 or 2 * grid[0] + 1 <= order:
            continue
        risks = [savgol_risk(spectrum, int(M), order, derivative) for M in grid]
        i = int(np.argmin(risks))
        lo = int(grid[max(i - 1, 0)])
        hi = int(grid[min(i + 1, grid.size - 1)])
        fine = np.unique(np.round(np.geomspace(lo, hi, 9)).astype(np.int64))
        for M in fine:
            risk = savgol_risk(spectrum, int(M), order, derivative)
            if risk < best[0]:
                best = (risk, int(M), order)
    if not math.isfinite(best[0]):
        raise MethodError(f"no Savitzky-Golay window fits a segment of {spectrum.n_samples} samples")
    return best[1], best[2], math.sqrt(max(best[0], 0.0))


def savgol_apply(position: np.ndarray, sample_time: float, half_width: int, order: int, derivative: int) -> np.ndarray:
    """SG estimate of the ``derivative``-th derivative, ``savgol_filter(mode="interp")`` semantics."""
    y = np.asarray(position, dtype=float)
    n = y.size
    M = int(half_width)
    W = 2 * M + 1
    if W > n:
        raise MethodError(f"Savitzky-Golay window {W} is longer than the segment ({n} samples)")
    g = savgol_weights(M, order, derivative, sample_time)
    out = np.empty(n)
    out[M:n - M] = signal.fftconvolve(y, g[::-1], mode="valid")
    # Edges: the polynomial of the first / last window, differentiated at each edge sample.
    out[:M] = _edge_fit(y[:W], M, int(order), int(derivative), float(sample_time), True)
    out[n - M:] = _edge_fit(y[n - W:], M, int(order), int(derivative), float(sample_time), False)
    return out


@njit(cache=True)
def _edge_fit(window, half_width, order, derivative, sample_time, first):
    """d-th derivative of the least-squares polynomial of one window at its first (or last) M samples.

    Normal equations in u = (i - M)/M (as the centre weights); a small solve
    instead of numpy's lstsq, whose threaded LAPACK call costs more than the
    whole estimate on a busy machine.
    """
    M = half_width
    W = window.size
    p = order
    moments = np.zeros(2 * p + 1)
    rhs = np.zeros(p + 1)
    for i in range(W):
        u = (i - M) / M
        v = 1.0
        for k in range(2 * p + 1):
            moments[k] += v
            if k <= p:
                rhs[k] += v * window[i]
            v *= u
    gram = np.empty((p + 1, p + 1))
    for j in range(p + 1):
        for k in range(p + 1):
            gram[j, k] = moments[j + k]
    coef = np.linalg.solve(gram, rhs)
    # derivative of sum c_j u^j in u, then d/dt = (1/(M T)) d/du
    scale = 1.0 / (M * sample_time) ** derivative
    out = np.empty(M)
    for i in range(M):
        idx = i if first else W - M + i
        u = (idx - M) / M
        s = 0.0
        for j in range(derivative, p + 1):
            f = 1.0
            for k in range(derivative):
                f *= j - k
            s += coef[j] * f * u ** (j - derivative)
        out[i] = s * scale
    return out
