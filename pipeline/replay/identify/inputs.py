"""Inputs of the identification: the log, the rig, motion, the valve input and the transducer filter."""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path

import numpy as np
from scipy import signal

from pipeline.log import Log
from pipeline.physics.sensors import pressure_filter_from_metadata
from pipeline.physics.params import ChemofluidicRig, PneumaticRig, load_rig

from .results import DEFAULT_SENSOR_CUTOFF_HZ, IdentificationError


# --------------------------------------------------------------------------------------------
# Inputs: log, rig, velocity, sensor filter
# --------------------------------------------------------------------------------------------

def _read(path: str | os.PathLike) -> Log:
    try:
        from pipeline.ingest import read_log
    except ImportError:  # pragma: no cover - ingest is part of the package
        read_log = None
    if read_log is not None:
        return read_log(path)
    from pipeline.logformat import read_mcap_native  # pragma: no cover

    return read_mcap_native(path)  # pragma: no cover


def _as_log(log: Log | str | os.PathLike) -> tuple[Log, str]:
    """The Log and a name for it (source file, experiment or "<log>")."""
    if isinstance(log, Log):
        md = log.metadata
        name = md.get("source_file") or md.get("experiment") or "<log>"
        return log, os.path.basename(str(name))
    if isinstance(log, (str, os.PathLike)):
        return _read(log), os.path.basename(os.fspath(log))
    raise IdentificationError(f"expected a Log or a log file path, got {type(log).__name__}")


def _as_rig(rig, log: Log):
    if rig is None:
        name = log.metadata.get("rig_parameters") or log.metadata.get("rig")
        if not name:
            from pipeline.physics.rig_template import NO_RIG_HELP

            raise IdentificationError(f"no rig given and the log's metadata names none; {NO_RIG_HELP}")
        rig = name
    if isinstance(rig, (str, os.PathLike)):
        return load_rig(rig), os.fspath(rig)
    if isinstance(rig, (PneumaticRig, ChemofluidicRig)):
        return rig, rig.name
    raise IdentificationError(f"rig must be a rig name, a TOML path or a rig tuple, got {type(rig).__name__}")


def _uniform_time(t: np.ndarray, what: str) -> float:
    if t.size < 10:
        raise IdentificationError(f"{what}: the log has only {t.size} samples")
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not (dt > 0.0) or np.max(np.abs(steps - dt)) > 0.01 * dt:
        raise IdentificationError(f"{what}: needs a uniform time axis (median step {dt!r} s, "
                                  f"largest deviation {float(np.max(np.abs(steps - dt)))!r} s); resample first")
    return dt


def _channel(log: Log, name: str, what: str) -> np.ndarray:
    if not log.has(name):
        raise IdentificationError(f"{what} needs the channel {name!r}, which the log does not have")
    values = log.channel(name)
    if not np.all(np.isfinite(values)):
        bad = int(np.count_nonzero(~np.isfinite(values)))
        raise IdentificationError(f"{what}: channel {name!r} has {bad} missing or non-finite samples")
    return values


def _motion(log: Log, method: str) -> tuple[np.ndarray, np.ndarray, str]:
    """(velocity, acceleration, where they came from).

    ``method``: "auto" (the condition stage's zero-lag channels if the log has
    them, else :func:`pipeline.condition.derivatives.estimate_derivatives` on the
    position), "estimated" or "estimate" (always estimate), "logged" (the rig's analog channels).
    """
    t = log.time
    method = {"estimated": "estimate"}.get(method, method)  # run's spelling (observe.offline.DERIVATIVE_SOURCES)
    if method not in ("auto", "estimate", "logged"):
        raise IdentificationError(f"velocity must be 'auto', 'estimated' (or 'estimate') or 'logged', got {method!r}")
    if method == "logged":
        return (_channel(log, "velocity", "logged velocity"), _channel(log, "acceleration", "logged acceleration"),
                "velocity, acceleration (logged analog differentiators)")
    if method == "auto" and log.has("condition/velocity") and log.has("condition/acceleration"):
        v, a = log.channel("condition/velocity"), log.channel("condition/acceleration")
        if np.all(np.isfinite(v)) and np.all(np.isfinite(a)):
            return v, a, "condition/velocity, condition/acceleration"
    from pipeline.condition.derivatives import estimate_derivatives

    x = _channel(log, "position", "velocity estimate")
    v, a, _info = estimate_derivatives(t, x, "auto")
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
        raise IdentificationError("the velocity estimate has gaps; condition the log first")
    return v, a, "estimate_derivatives(position, 'auto') (zero-lag)"


def _sensor_cutoff(log: Log, rig_name: str, override: float | None, warnings: list[str]) -> float:
    """Cut-off [Hz] of the pressure transducers' conditioning filter (0: none)."""
    if override is not None:
        return float(override)
    md = log.metadata
    stated = pressure_filter_from_metadata(md)
    if stated is not None:
        return stated
    stem = Path(rig_name).stem
    base = stem if stem in DEFAULT_SENSOR_CUTOFF_HZ else str(md.get("rig", ""))
    if base in DEFAULT_SENSOR_CUTOFF_HZ:
        cutoff = DEFAULT_SENSOR_CUTOFF_HZ[base]
        warnings.append(f"pressure transducer filter not in the log's metadata: assumed the {base} "
                        f"default, a 2nd-order Butterworth of {cutoff:g} Hz (sensor_cutoff_hz= to change)")
        return cutoff
    warnings.append("pressure transducer filter unknown: the prediction is not filtered (sensor_cutoff_hz= to set)")
    return 0.0


def sensor_filter(values: np.ndarray, sample_time: float, cutoff_hz: float) -> np.ndarray:
    """The pressure transducers' conditioning filter applied to a predicted pressure [Pa].

    2nd-order Butterworth low-pass w^2/(s^2 + sqrt(2) w s + w^2), bilinear
    transform prewarped at the corner (the discretisation of the rig's sensor
    model), started in steady state at the first sample.  ``cutoff_hz`` <= 0
    returns the input unchanged.  Ch. IV sec. 6: 30 Hz; Ch. III: 100 Hz (chosen).
    """
    x = np.asarray(values, dtype=float)
    if cutoff_hz <= 0.0 or x.size == 0:
        return x.copy()
    coefficients = _lowpass_coefficients(float(sample_time), float(cutoff_hz))
    if coefficients is None:
        return x.copy()  # corner at or above Nyquist: the filter cannot be represented, nor matters
    b, a, zi = coefficients
    return signal.lfilter(b, a, x, zi=zi * x[0])[0]


@functools.lru_cache(maxsize=64)
def _lowpass_coefficients(sample_time: float, cutoff_hz: float):
    """(b, a, steady-state zi per unit input) of :func:`sensor_filter`, or None above Nyquist."""
    w = 2.0 * math.pi * cutoff_hz
    if w * sample_time / 2.0 >= math.pi / 2.0 * 0.999:
        return None
    k = w / math.tan(w * sample_time / 2.0)
    b, a = signal.bilinear([w * w], [1.0, math.sqrt(2.0) * w, w * w], fs=k / 2.0)
    return b, a, signal.lfilter_zi(b, a)


def _first_order_lag(values: np.ndarray, sample_time: float, time_constant: float) -> np.ndarray:
    """Exact zero-order-hold discretisation of 1/(tau s + 1), started in steady state."""
    if time_constant <= 0.0:
        return values
    alpha = math.exp(-sample_time / time_constant)
    return signal.lfilter([1.0 - alpha], [1.0, -alpha], values, zi=[alpha * values[0]])[0]



def _valve_area(log: Log, rig, source: str, what: str) -> tuple[np.ndarray, str]:
    """Signed geometric valve area [m^2]: the commanded ``valve_area`` or the area of the measured spool."""
    if source == "auto":
        source = "valve_area" if log.has("valve_area") else "spool_position"
    if source == "valve_area":
        return _channel(log, "valve_area", what), "valve_area"
    if source == "spool_position":
        from pipeline.observe.offline import spool_positions_to_area

        return (spool_positions_to_area(_channel(log, "spool_position", what), rig.valve),
                "spool_to_area(spool_position)")
    raise IdentificationError(f"valve_source must be 'auto', 'valve_area' or 'spool_position', got {source!r}")



def _window_mask(t: np.ndarray, window) -> np.ndarray:
    if window is None:
        return np.ones(t.size, bool)
    start, end = window
    start = -np.inf if start is None else float(start)
    end = np.inf if end is None else float(end)
    mask = (t >= start) & (t <= end)
    if np.count_nonzero(mask) < 10:
        raise IdentificationError(f"the time window {window} holds fewer than 10 samples")
    return mask
