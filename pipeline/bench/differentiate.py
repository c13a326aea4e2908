"""Benchmark: velocity and acceleration from a noisy, quantised position, against the analytic truth.

Signals (issue 3): 10 s at 1 kHz of 15 mm sines at 0.5, 2 and 5 Hz and a
0.5 Hz square wave of +/-15 mm, each about 50 mm (mid-range), plus white
noise of 0.05 mm RMS, then quantised by a 12-bit ADC over 100 mm
(LSB 0.0244 mm).  The square wave's edges are 7th-order smoothsteps of
0.15 s (:func:`pipeline.control.smc.square_reference`, the edge time of the
Ch. IV emulator's square wave, ``pipeline.emulate.chemofluidic.SQUARE_EDGE_TIME``):
peak 0.44 m/s and 10 m/s^2; its derivatives are analytic.  ``scale`` shrinks
the duration (tests).

Figures per signal and method: velocity and acceleration RMS error excluding
0.2 s at each end (the issue's criterion) and over the whole record, the lag
of the cross-correlation peak of the velocity estimate against the truth
(parabolic interpolation, in samples), and the time per 10 000 samples
including the tuning: wall time, best of ``repeats`` runs after a warm-up
run that compiles the numba kernels (the criterion), with the median and the
process CPU time beside it and the load average of the machine (the figure
is only as good as the machine is idle).  Methods: ``auto``, ``kalman`` (risk tuning),
``kalman_likelihood`` (innovation-likelihood tuning), ``savgol``, and the
emulated 50 Hz analog differentiator (``analog``).

Baselines, each figure beside it:

- pynumdiff, "the best method tuned with the true signal bandwidth", the
  issue's numbers: velocity 0.07 / 0.76 / 2.6 / 1.05 mm/s, acceleration
  1.6 / 59 / 421 / 133 mm/s^2; pynumdiff's optimiser took 20 to 160 s.
  pynumdiff is not a dependency; ``pynumdiff_live=True`` also runs its
  optimiser (``pynumdiff.optimize.optimize`` with ``bandlimit``) on the
  velocity for the methods listed in ``pynumdiff_methods`` when it is
  installed (slow: minutes).
- the emulated 50 Hz analog differentiator, from the same run (issue:
  velocity 15 to 36 mm/s, acceleration about 4500 mm/s^2).
- the speed criterion: 50 ms per 10 000 samples.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.condition.derivatives import analog_differentiator_emulation, estimate_derivatives

__all__ = ["BASELINE_PYNUMDIFF", "SIGNALS", "benchmark_signal", "run_differentiation_benchmark"]

SAMPLE_TIME = 1e-3
DURATION = 10.0
AMPLITUDE = 0.015
OFFSET = 0.05
NOISE = 0.05e-3
ADC_BITS = 12
ADC_SPAN = 0.1
SQUARE_EDGE_TIME = 0.15
END_EXCLUSION = 0.2
SPEED_LIMIT_PER_10K = 0.050

#: Signal name -> (kind, frequency [Hz]).
SIGNALS = {
    "sine_0.5Hz": ("sine", 0.5),
    "sine_2Hz": ("sine", 2.0),
    "sine_5Hz": ("sine", 5.0),
    "square_0.5Hz": ("square", 0.5),
}

#: The issue's pynumdiff figures: (velocity RMS [m/s], acceleration RMS [m/s^2]).
BASELINE_PYNUMDIFF = {
    "sine_0.5Hz": (0.07e-3, 1.6e-3),
    "sine_2Hz": (0.76e-3, 59e-3),
    "sine_5Hz": (2.6e-3, 421e-3),
    "square_0.5Hz": (1.05e-3, 133e-3),
}

METHODS = ("auto", "kalman", "kalman_likelihood", "savgol", "analog")


def benchmark_signal(name: str, seed: int = 0, duration: float = DURATION) -> dict[str, np.ndarray]:
    """time, measured position (noise + 12-bit ADC) and the true position, velocity, acceleration [SI]."""
    from pipeline.control.smc import square_reference

    kind, freq = SIGNALS[name]
    t = np.arange(int(round(duration / SAMPLE_TIME))) * SAMPLE_TIME
    if kind == "sine":
        w = 2.0 * math.pi * freq
        x, v, a = OFFSET + AMPLITUDE * np.sin(w * t), AMPLITUDE * w * np.cos(w * t), -AMPLITUDE * w * w * np.sin(w * t)
    else:
        x, v, a, _ = square_reference(t, AMPLITUDE, freq, OFFSET, SQUARE_EDGE_TIME)
    rng = np.random.default_rng(seed)
    lsb = ADC_SPAN / 2**ADC_BITS
    measured = np.round((x + NOISE * rng.standard_normal(t.size)) / lsb) * lsb
    return {"time": t, "position": measured, "true_position": np.asarray(x), "true_velocity": np.asarray(v),
            "true_acceleration": np.asarray(a)}


def _rms(err: np.ndarray, t: np.ndarray, exclude: float) -> float:
    m = (t >= t[0] + exclude) & (t <= t[-1] - exclude) & np.isfinite(err)
    return float(np.sqrt(np.mean(err[m] ** 2)))


def peak_lag(estimate: np.ndarray, truth: np.ndarray, max_lag: int = 20) -> float:
    """Lag [samples] of the cross-correlation peak of estimate vs truth (positive: estimate late)."""
    e = estimate - np.mean(estimate)
    s = truth - np.mean(truth)
    n = e.size
    lags = np.arange(-max_lag, max_lag + 1)
    c = np.array([np.dot(e[max(k, 0):n + min(k, 0)], s[max(-k, 0):n - max(k, 0)]) for k in lags])
    i = int(np.argmax(c))
    if 0 < i < c.size - 1:
        denom = c[i - 1] - 2.0 * c[i] + c[i + 1]
        shift = 0.5 * (c[i - 1] - c[i + 1]) / denom if denom != 0.0 else 0.0
    else:
        shift = 0.0
    return float(lags[i] + shift)


def _estimate(method: str, t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    if method == "analog":
        v, a = analog_differentiator_emulation(y, SAMPLE_TIME)
        return v, a, {}
    if method == "kalman_likelihood":
        return estimate_derivatives(t, y, "kalman", kalman_tuning="likelihood")
    return estimate_derivatives(t, y, method)


def _pynumdiff_velocity(methods: tuple[str, ...], sig: dict[str, np.ndarray], bandlimit: float) -> dict[str, Any]:
    try:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import pynumdiff
            from pynumdiff.optimize import optimize
    except ImportError:
        return {"available": False}
    out: dict[str, Any] = {"available": True, "version": getattr(pynumdiff, "__version__", None)}
    t, y = sig["time"], sig["position"]
    for name in methods:
        func = getattr(pynumdiff, name)
        started = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            params, _ = optimize(func, y, SAMPLE_TIME, bandlimit=bandlimit, parallel=False)
            _, dxdt = func(y, SAMPLE_TIME, **params)
        out[name] = {"velocity_rms": _rms(dxdt - sig["true_velocity"], t, END_EXCLUSION),
                     "optimise_s": time.perf_counter() - started,
                     "params": {k: (float(v) if isinstance(v, (int, float, np.number)) else str(v))
                                for k, v in params.items()}}
    return out


def run_differentiation_benchmark(workdir: str | Path | None = None, scale: float = 1.0, *, seed: int = 0,
                                  repeats: int = 5, pynumdiff_live: bool = False,
                                  pynumdiff_methods: tuple[str, ...] = ("savgoldiff", "rtsdiff")) -> dict[str, Any]:
    """Run the benchmark; returns the figures with their baselines and ratios (JSON-ready).

    ``scale`` multiplies the 10 s duration (at least 1 s).  With ``workdir``
    the result is also written to ``workdir/differentiation_benchmark.json``.
    Ratios are figure / baseline: below 1 beats the baseline.  Note that the
    pynumdiff baseline was measured on the issue author's signals (square
    edge shape unknown to us; ours: 0.15 s smoothstep).
    """
    duration = max(1.0, DURATION * float(scale))
    result: dict[str, Any] = {
        "description": "velocity/acceleration from a 12-bit, 0.05 mm-noise position; RMS errors [SI] "
                       f"excluding {END_EXCLUSION} s at each end unless '_full'",
        "duration_s": duration, "sample_time_s": SAMPLE_TIME, "seed": seed,
        "speed_limit_per_10k_s": SPEED_LIMIT_PER_10K, "signals": {},
    }
    # Warm-up: numba compilation (cached on disk after the first process) is not part of the figure.
    warm = benchmark_signal("sine_2Hz", seed, 1.0)
    for method in METHODS:
        _estimate(method, warm["time"], warm["position"])
    all_pass = True
    for name in SIGNALS:
        sig = benchmark_signal(name, seed, duration)
        t, y = sig["time"], sig["position"]
        base_v, base_a = BASELINE_PYNUMDIFF[name]
        per: dict[str, Any] = {"baseline_pynumdiff": {"velocity_rms": base_v, "acceleration_rms": base_a},
                               "methods": {}}
        for method in METHODS:
            times, cpu = [], []
            for _ in range(max(1, repeats)):
                started, started_cpu = time.perf_counter(), time.process_time()
                v, a, info = _estimate(method, t, y)
                times.append(time.perf_counter() - started)
                cpu.append(time.process_time() - started_cpu)
            ev = v - sig["true_velocity"]
            ea = a - sig["true_acceleration"]
            fig = {
                "velocity_rms": _rms(ev, t, END_EXCLUSION),
                "acceleration_rms": _rms(ea, t, END_EXCLUSION),
                "velocity_rms_full": _rms(ev, t, 0.0),
                "acceleration_rms_full": _rms(ea, t, 0.0),
                "velocity_lag_samples": peak_lag(v, sig["true_velocity"]),
                "acceleration_lag_samples": peak_lag(a, sig["true_acceleration"]),
                "time_per_10k_s": float(np.min(times)) * 1e4 / t.size,
                "time_per_10k_median_s": float(np.median(times)) * 1e4 / t.size,
                "cpu_time_per_10k_s": float(np.min(cpu)) * 1e4 / t.size,
            }
            fig["velocity_ratio_to_pynumdiff"] = fig["velocity_rms"] / base_v
            fig["acceleration_ratio_to_pynumdiff"] = fig["acceleration_rms"] / base_a
            if info.get("segments"):
                seg = info["segments"][0]
                fig["chosen"] = {d: {k: seg[d][k] for k in ("method", "cutoff_hz", "window", "order") if k in seg[d]}
                                 for d in ("velocity", "acceleration")}
                fig["noise_std_found"] = seg.get("noise_std")
            per["methods"][method] = fig
        analog = per["methods"]["analog"]
        for method in METHODS:
            fig = per["methods"][method]
            fig["velocity_ratio_to_analog"] = fig["velocity_rms"] / analog["velocity_rms"]
            fig["acceleration_ratio_to_analog"] = fig["acceleration_rms"] / analog["acceleration_rms"]
        auto = per["methods"]["auto"]
        per["auto_meets_pynumdiff"] = bool(auto["velocity_rms"] <= base_v and auto["acceleration_rms"] <= base_a)
        per["auto_meets_speed"] = bool(auto["time_per_10k_s"] <= SPEED_LIMIT_PER_10K)
        all_pass = all_pass and per["auto_meets_pynumdiff"] and per["auto_meets_speed"]
        if pynumdiff_live:
            per["pynumdiff_live"] = _pynumdiff_velocity(pynumdiff_methods, sig, SIGNALS[name][1])
        result["signals"][name] = per
    result["auto_meets_all"] = bool(all_pass)
    result["load_average_1min"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    result["cpu_count"] = os.cpu_count()
    if workdir is not None:
        path = Path(workdir) / "differentiation_benchmark.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=2, sort_keys=True))
        result["written_to"] = str(path)
    return result


def format_benchmark(result: dict[str, Any]) -> str:
    """A plain-text table of the figures beside their baselines (mm/s, mm/s^2, ms per 10k samples)."""
    lines = [f"differentiation benchmark: {result['duration_s']:g} s at {1 / result['sample_time_s']:g} Hz, "
             f"RMS excluding {END_EXCLUSION} s at the ends (full record in brackets)",
             f"{'signal':14s} {'method':18s} {'vel mm/s':>18s} {'pynumdiff':>9s} {'acc mm/s2':>20s} {'pynumdiff':>9s}"
             f" {'lag v':>6s} {'ms/10k':>7s} {'median':>7s}"]
    for name, per in result["signals"].items():
        base = per["baseline_pynumdiff"]
        for method, fig in per["methods"].items():
            lines.append(
                f"{name:14s} {method:18s} {fig['velocity_rms'] * 1e3:8.3g} ({fig['velocity_rms_full'] * 1e3:7.3g})"
                f" {base['velocity_rms'] * 1e3:9.3g} {fig['acceleration_rms'] * 1e3:9.4g} "
                f"({fig['acceleration_rms_full'] * 1e3:8.4g}) {base['acceleration_rms'] * 1e3:9.4g}"
                f" {fig['velocity_lag_samples']:6.2f} {fig['time_per_10k_s'] * 1e3:7.1f}"
                f" {fig['time_per_10k_median_s'] * 1e3:7.1f}")
        live = per.get("pynumdiff_live")
        if live and live.get("available"):
            for m, f in live.items():
                if isinstance(f, dict):
                    lines.append(f"{name:14s} pynumdiff {m:8s} {f['velocity_rms'] * 1e3:8.3g} (optimiser {f['optimise_s']:.1f} s)")
    lines.append(f"auto meets the pynumdiff figures and 50 ms/10k on every signal: {result['auto_meets_all']}"
                 f" (load average {result.get('load_average_1min')}, {result.get('cpu_count')} CPUs)")
    return "\n".join(lines)


if __name__ == "__main__":  # python -m pipeline.bench.differentiate
    print(format_benchmark(run_differentiation_benchmark()))
