"""Time-chunked processing of long logs: the stages on windows, with the overlap each one needs.

``run_log(path, out, chunk_seconds=S)`` (:class:`pipeline.options.RunOptions`)
routes the two heaviest stages through this module; their results equal the
whole-log ones to a stated tolerance (tests/test_chunked.py):

- **derivatives** (:func:`estimate_derivatives_chunked`): tuned exactly as the
  whole-log estimate (:func:`pipeline.condition.derivatives.estimate_derivatives`:
  the same spectrum of the longest segment, a Welch average of bounded length
  above 33 s, :mod:`pipeline.condition.spectrum`), then applied chunk by chunk,
  each chunk extended on both sides by the filter's reach and the extension
  dropped: a Savitzky-Golay window of 2M+1 samples needs M samples (the
  interior is then the same FIR sum; only float round-off differs), the RTS
  smoother ``KALMAN_OVERLAP_TAUS`` time constants ``1 / (2 pi f_c)`` (its
  steady-state response and the diffuse start at a chunk's edge decay as
  exp(-t/tau); 40 tau leaves exp(-40) of the start-up error).  The log's real
  ends are the same samples in both, so the edge fits are the same;
- **observers** (:func:`run_observers_chunked`): the energy and force-error
  observers are causal with state (P_a, P_b); each chunk starts from the last
  estimate of the previous one on the shared sample (sample k+1 follows from
  the inputs at sample k), so the chunked estimate is the whole-log one up to
  float round-off.  The UKF keeps its whole-log rule (``ukf_max_samples``
  counts the whole log).

Whole-log here: ingest, resampling, the analog-differentiator emulation, the
replay, the metrics and the output writers.  ``run_log(chunk_seconds=S)``
uses :mod:`pipeline.streaming` (bounded memory, window by window) when the
log allows it and this module's :func:`analyse_chunked` as its fallback (and
for the Dask windows of :mod:`pipeline.batch.windows`).
"""

from __future__ import annotations

import math
import os
import time as _time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.condition import derivatives as _deriv
from pipeline.condition.spectrum import MIN_TUNING_SAMPLES, position_spectrum
from pipeline.log import Log
from pipeline.observe.offline import ObserverRun, run_observers
from pipeline.options import RunOptions
from pipeline.progress import bar

#: ``mapper(fn, jobs) -> results in order``: how independent chunks are run (builtin ``map``, a Dask client's).
Mapper = Callable[[Callable[[Any], Any], Iterable[Any]], Iterable[Any]]

#: Overlap of the RTS smoother's chunks, in time constants 1/(2 pi f_c).
KALMAN_OVERLAP_TAUS = 40.0
#: Shortest chunk [samples]: below it the overlaps would dominate the work.
MIN_CHUNK_SAMPLES = 4096


def chunk_slices(n: int, chunk: int) -> list[slice]:
    """Consecutive slices of at most ``chunk`` samples and near-equal length covering ``0..n``."""
    count = max(-(-int(n) // max(int(chunk), 1)), 1)
    bounds = np.linspace(0, n, count + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def _overlap(tuning: Any, sample_time: float) -> int:
    """Samples each side a chunk needs so its kept part equals the whole-segment estimate."""
    if tuning.method == "savgol":
        return int(tuning.half_width)
    tau = 1.0 / (2.0 * math.pi * tuning.cutoff_hz)
    return int(math.ceil(KALMAN_OVERLAP_TAUS * tau / sample_time))


def _apply_window(job: tuple[Any, np.ndarray, float, float]) -> tuple[np.ndarray, dict[str, Any]]:
    """One chunk's estimate (module level: picklable for process pools and Dask workers)."""
    tuning, y, sample_time, noise_std = job
    return _deriv._apply(tuning, y, sample_time, noise_std)


def _apply_chunked(tuning: Any, y: np.ndarray, sample_time: float, noise_std: float,
                   chunk: int, progress: bool | None = False,
                   mapper: Mapper | None = None) -> tuple[np.ndarray, dict[str, Any]]:
    """``derivatives._apply`` over one segment, chunk by chunk with the tuning's overlap.

    The chunks are independent once tuned: ``mapper(fn, jobs)`` (default the builtin ``map``;
    :func:`pipeline.batch.windows.client_mapper` spreads them over Dask workers) runs them.
    """
    reach = _overlap(tuning, sample_time)
    if y.size <= chunk + 2 * reach:
        return _deriv._apply(tuning, y, sample_time, noise_std)
    out = np.empty(y.size)
    info: dict[str, Any] = tuning.info
    windows = []
    for part in chunk_slices(y.size, chunk):
        # the reach each side, and never fewer than 2 reach + 1 samples (the window of the edge fits)
        a, b = max(part.start - reach, 0), min(part.stop + reach, y.size)
        a, b = max(min(a, b - (2 * reach + 1)), 0), min(max(b, a + 2 * reach + 1), y.size)
        windows.append((a, b, part))
    jobs = [(tuning, y[a:b], sample_time, noise_std) for a, b, part in windows]
    results = (mapper or map)(_apply_window, jobs)
    for (a, _, part), (est, info) in zip(windows, bar(results, f"derivative {tuning.derivative} ({tuning.method})",
                                                   progress, total=len(jobs))):
        out[part] = est[part.start - a:part.stop - a]
    return out, info


def estimate_derivatives_chunked(time: np.ndarray, position: np.ndarray, method: str = "auto",
                                 chunk_samples: int = 600_000, progress: bool | None = False,
                                 mapper: Mapper | None = None) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """:func:`pipeline.condition.derivatives.estimate_derivatives` applied in chunks (module docstring).

    Same arguments and result (``info`` as the whole-log one, plus ``chunk_samples``).
    """
    started = _time.perf_counter()
    t = np.asarray(time, dtype=float)
    x = np.asarray(position, dtype=float)
    chunk = max(int(chunk_samples), MIN_CHUNK_SAMPLES)
    segments, dt = _deriv._segments(t, x)
    velocity = np.full(x.shape, np.nan)
    acceleration = np.full(x.shape, np.nan)
    longest = max(segments, key=lambda s: s.stop - s.start, default=None)
    shared = None
    order = _deriv._kalman.DEFAULT_ORDER
    if longest is not None and longest.stop - longest.start >= MIN_TUNING_SAMPLES:
        spectrum = position_spectrum(x[longest], dt)
        tunings, done = _deriv._tune(x[longest], spectrum, method, order, "risk")
        shared = (spectrum, tunings, done)
    seg_info: list[dict[str, Any]] = []
    for seg in segments:
        n = seg.stop - seg.start
        record: dict[str, Any] = {"start_time": float(t[seg.start]), "end_time": float(t[seg.stop - 1]), "samples": n}
        seg_info.append(record)
        if n < _deriv.MIN_SEGMENT_SAMPLES:
            record["note"] = f"fewer than {_deriv.MIN_SEGMENT_SAMPLES} samples: no estimate"
            continue
        own_done: dict[int, np.ndarray] = {}
        if seg is longest and shared is not None:
            spectrum, tunings, own_done = shared
        elif n >= MIN_TUNING_SAMPLES or (shared is None and n >= 8):
            spectrum = position_spectrum(x[seg], dt)
            tunings, own_done = _deriv._tune(x[seg], spectrum, method, order, "risk")
        elif shared is not None:
            spectrum, tunings, _ = shared
            record["tuning_from"] = "longest segment"
        else:
            record["note"] = "fewer than 8 samples and no longer segment to tune from: no estimate"
            continue
        outputs = [(own_done[tu.derivative], tu.info) if tu.derivative in own_done
                   else _apply_chunked(tu, x[seg], dt, spectrum.noise_std, chunk, progress, mapper) for tu in tunings]
        (v, vi), (a, ai) = outputs
        velocity[seg] = v
        acceleration[seg] = a
        record.update(noise_std=spectrum.noise_std, signal_bandwidth_hz=spectrum.bandwidth_hz,
                      velocity=vi, acceleration=ai)
    info = {"method": method, "sample_time": dt, "segments": seg_info, "chunk_samples": chunk,
            "elapsed_s": _time.perf_counter() - started}
    return velocity, acceleration, info


def condition_chunked(log: Log, derivative_method: str | None, chunk_seconds: float,
                      progress: bool | None = False, differentiator_cutoff: float = 50.0,
                      mapper: Mapper | None = None) -> Log:
    """:func:`pipeline.condition.condition` with the zero-lag derivatives estimated in chunks of ``chunk_seconds``."""
    from pipeline.condition import condition

    if derivative_method is None or not log.has("position"):
        return condition(log, derivative_method=None, differentiator_cutoff_hz=differentiator_cutoff)

    def chunked(time, position, method):
        dt = float(np.median(np.diff(time[: min(time.size, 10_000)])))
        return estimate_derivatives_chunked(time, position, method, int(round(chunk_seconds / dt)), progress,
                                            mapper)

    return condition(log, derivative_method=derivative_method, derivative_estimator=chunked,
                     differentiator_cutoff_hz=differentiator_cutoff)


def _slice_log(log: Log, part: slice) -> Log:
    return Log(log.data.iloc[part], log.metadata, [], log.completeness)


def run_observers_chunked(log: Log, rig: Any, chunk_seconds: float, progress: bool | None = False,
                          **kwargs: Any) -> ObserverRun:
    """:func:`pipeline.observe.offline.run_observers` in chunks of ``chunk_seconds``, each from the last estimate."""
    n = log.data.shape[0]
    dt = float(np.median(np.diff(log.time[: min(n, 10_000)]))) if n > 1 else 1.0
    chunk = max(int(round(chunk_seconds / dt)), MIN_CHUNK_SAMPLES)
    observers = tuple(kwargs.pop("observers"))
    ukf_max = kwargs.pop("ukf_max_samples")
    causal = tuple(o for o in observers if o != "ukf")
    if n <= chunk + 1 or not causal:
        return run_observers(log, rig, observers=observers, ukf_max_samples=ukf_max, **kwargs)
    first = run_observers(log, rig, observers=("ukf",) if "ukf" in observers else (), ukf_max_samples=ukf_max,
                          **kwargs) if "ukf" in observers else None
    pieces: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    state: dict[str, tuple[float, float]] = {}
    result = None
    parts = chunk_slices(n, chunk)
    for i, part in enumerate(bar(parts, "observers", progress)):
        a = max(part.start - 1, 0)  # the shared sample: its estimate is the next chunk's start
        window = _slice_log(log, slice(a, part.stop))
        for name in causal:
            p0 = kwargs.get("initial_pressure") if i == 0 else state[name]
            r = run_observers(window, rig, observers=(name,), ukf_max_samples=0,
                              **{**kwargs, "initial_pressure": p0})
            if name not in r.estimates:
                continue
            pa, pb = r.estimates[name]
            pieces.setdefault(name, []).append((pa[part.start - a:], pb[part.start - a:]))
            state[name] = (float(pa[-1]), float(pb[-1]))
            if result is None:
                result = r
            elif i == 0:
                result.skipped.update(r.skipped)
    estimates = {name: (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]))
                 for name, parts in pieces.items()}
    whole = run_observers(_slice_log(log, slice(0, 2)), rig, observers=(), ukf_max_samples=ukf_max, **kwargs)
    inputs = dict(whole.inputs)
    inputs["samples"] = int(n)
    skipped = dict(first.skipped) if first is not None else {}
    if first is not None:
        estimates.update(first.estimates)
    for name in causal:
        if name not in estimates:
            skipped[name] = result.skipped.get(name, "skipped") if result else "skipped"
    ordered = {name: estimates[name] for name in observers if name in estimates}
    warnings = result.warnings if result else []
    return ObserverRun(ordered, skipped, inputs, {}, warnings)


def analyse_chunked(src: str | os.PathLike, options: RunOptions, timings: dict[str, Any],
                    mapper: Mapper | None = None):
    """Ingest, then :func:`pipeline.analyse.analyse` with the chunked derivatives and observers.

    ``mapper`` runs the derivative chunks (default: in this process, one after the other).
    """
    from pipeline.analyse import Stages, analyse, cpu_timings, load_rig_for, read_input

    start, start_cpu = _time.perf_counter(), _time.process_time()
    raw = read_input(src, options.config)
    timings["ingest"] = _time.perf_counter() - start
    cpu_timings(timings)["ingest"] = _time.process_time() - start_cpu
    rig, info = load_rig_for(raw, options.params)
    seconds = float(options.chunk_seconds)
    shown = options.progress
    stages = Stages(condition=lambda log, method, cutoff: condition_chunked(log, method, seconds, shown, cutoff,
                                                                             mapper),
                    observers=lambda log, rig_, **kw: run_observers_chunked(log, rig_, seconds, shown, **kw))
    return analyse(raw, rig, options, rig_info=info, source=Path(src), timings=timings, stages=stages)


__all__ = ["analyse_chunked", "estimate_derivatives_chunked", "run_observers_chunked", "condition_chunked",
           "chunk_slices", "KALMAN_OVERLAP_TAUS"]
