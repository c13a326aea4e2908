"""Sensor plausibility: physically impossible or implausible samples are flagged, masked, and named.

:func:`screen` checks every sensor channel of a canonical log against what the
rig can physically produce and returns the log with the flagged samples set to
NaN (gaps: no later number is computed from them) plus, per channel, what was
found and where.  Rules (SI, absolute pressures):

=========================  ===================================================================
channels                   implausible when
=========================  ===================================================================
every channel              ``|value| > 1e12`` (:data:`MAGNITUDE_LIMIT`: an overflowed or
                           uninitialised reading, e.g. a 1e308 spike)
pressures (``Pa``)         absolute pressure ``<= 0`` (a gauge reading logged as absolute, or a
                           sensor offset), or above the rig's ceiling:
                           :data:`PRESSURE_CEILING_FACTOR` x its highest source pressure
                           (pneumatic: supply; chemofluidic: propellant tank), the most any
                           passive chamber can hold, with a margin for the transducers
position, position_desired outside ``[-margin, stroke + margin]``, margin =
                           :data:`POSITION_MARGIN` x stroke (a wrong unit, gain or offset)
any channel                no sample at all (an empty column)
=========================  ===================================================================

Each flag lists the time ranges of the flagged samples (runs of consecutive
samples, at most :data:`MAX_RANGES`).  The run's criteria that read a flagged
channel are skipped with that reason (:mod:`pipeline.criteria`, ``INPUTS``), and
a run with such a skip is ``unchecked``, never a PASS.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.log import CHANNELS, Log

#: Any |value| above this is no physical reading of this rig's sensors (SI units).
MAGNITUDE_LIMIT = 1e12
#: Pressure ceiling = this x the rig's highest source pressure (supply or tank) [absolute].
PRESSURE_CEILING_FACTOR = 1.5
#: Position margin beyond the stroke, as a fraction of the stroke.
POSITION_MARGIN = 0.25
#: Time ranges listed per flag.
MAX_RANGES = 10

_POSITIONS = ("position", "position_desired")


def pressure_ceiling(rig: Any) -> float | None:
    """The highest plausible absolute pressure of ``rig`` [Pa] (module docstring), None if it states none."""
    sources = [getattr(rig, "supply_pressure", None)]
    propellant = getattr(rig, "propellant", None)
    if propellant is not None:
        sources.append(getattr(propellant, "tank_pressure", None))
    sources = [float(p) for p in sources if p is not None and np.isfinite(p)]
    return PRESSURE_CEILING_FACTOR * max(sources) if sources else None


def _ranges(time: np.ndarray, bad: np.ndarray) -> list[list[float]]:
    edges = np.diff(np.concatenate(([0], bad.view(np.int8), [0])))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [[float(time[a]), float(time[b])] for a, b in zip(starts[:MAX_RANGES], stops[:MAX_RANGES])]


def _checks(name: str, rig: Any) -> list[tuple[str, Any]]:
    """(why, predicate on values) pairs for one channel."""
    checks: list[tuple[str, Any]] = [(f"|value| > {MAGNITUDE_LIMIT:g}", lambda v: np.abs(v) > MAGNITUDE_LIMIT)]
    unit = CHANNELS[name].unit if name in CHANNELS else ""
    if unit == "Pa":
        checks.append(("absolute pressure <= 0 Pa (a gauge reading taken as absolute? check the channel's unit "
                       "and gauge flag in the rig config)", lambda v: v <= 0.0))
        ceiling = pressure_ceiling(rig)
        if ceiling is not None:
            checks.append((f"above the rig's ceiling {ceiling / 1e3:.0f} kPa abs ({PRESSURE_CEILING_FACTOR:g} x its "
                           "supply/tank pressure)", lambda v, c=ceiling: (v > c) & (np.abs(v) <= MAGNITUDE_LIMIT)))
    cylinder = getattr(rig, "cylinder", None)
    if name in _POSITIONS and cylinder is not None:
        stroke = float(cylinder.stroke)
        margin = POSITION_MARGIN * stroke
        checks.append((f"outside the stroke [0, {stroke * 1e3:.0f} mm] by more than {margin * 1e3:.0f} mm",
                       lambda v: ((v < -margin) | (v > stroke + margin)) & (np.abs(v) <= MAGNITUDE_LIMIT)))
    return checks


def screen(log: Log, rig: Any) -> tuple[Log, dict[str, dict[str, Any]]]:
    """Flag implausible samples of the sensor channels of ``log`` (module docstring).

    Returns:
        ``(log, flags)``: a new Log with flagged samples set to NaN, empty
        channels dropped and one warning per flag; ``flags`` maps a channel to
        ``{"reason", "samples", "ranges"}`` (JSON-ready; empty when all is plausible).
    """
    data = log.data
    time = log.time
    flags: dict[str, dict[str, Any]] = {}
    changed: dict[str, np.ndarray] = {}
    empty: list[str] = []
    for name in data.columns:
        if name not in CHANNELS or CHANNELS[name].group != "sensor":
            continue
        values = data[name].to_numpy(dtype=float)
        present = np.isfinite(values)
        if not present.any():
            empty.append(name)
            flags[name] = {"reason": "no samples (an empty column)", "samples": 0, "ranges": []}
            continue
        bad_all = np.zeros(values.shape, dtype=bool)
        reasons: list[str] = []
        for why, predicate in _checks(name, rig):
            with np.errstate(invalid="ignore"):
                bad = present & predicate(values)
            if bad.any():
                bad_all |= bad
                reasons.append(f"{int(bad.sum())} sample(s) {why}")
        if bad_all.any():
            flags[name] = {"reason": "; ".join(reasons), "samples": int(bad_all.sum()),
                           "ranges": _ranges(time, bad_all)}
            changed[name] = np.where(bad_all, np.nan, values)
    if not flags:
        return log, flags
    frame = data.drop(columns=empty).assign(**changed) if changed else data.drop(columns=empty)
    warnings = list(log.warnings) + [f"plausibility: channel {name!r}: {describe(flag)}" for name, flag in flags.items()]
    metadata = dict(log.metadata, plausibility=flags)
    return Log(frame, metadata, warnings, log.completeness), flags


def describe(flag: dict[str, Any]) -> str:
    """One line: the reason and the time ranges (``t = 2.000-2.010 s, ...``)."""
    ranges = flag.get("ranges") or []
    where = ", ".join(f"{a:.3f}" if a == b else f"{a:.3f}-{b:.3f}" for a, b in ranges)
    more = " ..." if flag.get("samples", 0) and len(ranges) >= MAX_RANGES else ""
    return flag["reason"] + (f" at t = {where} s{more}" if where else "") + (
        "; masked (gaps), dependent criteria skipped" if flag.get("samples") else "; treated as absent")


def reasons(flags: dict[str, dict[str, Any]]) -> dict[str, str]:
    """``{channel: one-line reason}`` for the criteria (``context["implausible"]``)."""
    return {name: describe(flag) for name, flag in flags.items()}


__all__ = ["MAGNITUDE_LIMIT", "POSITION_MARGIN", "PRESSURE_CEILING_FACTOR", "describe", "pressure_ceiling", "reasons",
           "screen"]
