"""Figures of merit computed from an emulated log's truth channels.

These are the emulator's own quick-look numbers (what the manifest and
``simulate`` print): tracking error against the reference and the on-board
observer's error against the true pressures.  The audit stage (``run``)
computes the full, sensor-based metrics; these use truth because only an
emulated log has it.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.log import Log
# re-exported: the emulator's callers and tests import them from here
from pipeline.observe.audit import ATMOSPHERE, first_entry, observer_error_after_convergence  # noqa: F401



def convergence_time(time: np.ndarray, error: np.ndarray, band: float) -> float:
    """First time after which |error| stays within ``band`` [same unit] to the end; NaN if never.

    :func:`pipeline.observe.audit.first_entry` with an infinite hold, no interpolation.
    """
    return first_entry(np.asarray(time, dtype=float), np.abs(np.asarray(error, dtype=float)) - band,
                       hold=math.inf, interpolate=False)


def quicklook(log: Log, settle: float = 1.0) -> dict[str, float | None]:
    """Quick-look metrics of one emulated log (SI units; empty for channels it lacks)."""
    out: dict[str, float | None] = {}
    t = log.time
    if log.has("position_desired") and log.has("truth/position"):
        sel = t >= t[0] + settle
        e = log.channel("truth/position")[sel] - log.channel("position_desired")[sel]
        out["tracking_rms"] = float(np.sqrt(np.mean(e * e)))
        out["tracking_max"] = float(np.max(np.abs(e)))
    for ch in ("a", "b"):
        est, tru = f"estimate/pressure_{ch}", f"truth/pressure_{ch}"
        if log.has(est) and log.has(tru):
            m = observer_error_after_convergence(t, log.channel(est), log.channel(tru))
            # never converged: None (JSON null in the manifest), not NaN
            out.update({f"observer_{k}_{ch}": (v if np.isfinite(v) else None) for k, v in m.items()})
    if log.has("pressure_reservoir_desired") and log.has("truth/pressure_reservoir"):
        pr, pd = log.channel("truth/pressure_reservoir"), log.channel("pressure_reservoir_desired")
        reached = np.flatnonzero(pr >= 0.95 * pd)
        if reached.size:
            e = (pr - pd)[reached[0]:]
            out["reservoir_rise_time"] = float(t[reached[0]] - t[0])
            out["reservoir_band"] = float(np.max(np.abs(e)))
    for name in ("truth/pressure_vessel", "truth/pressure_a"):
        if log.has(name) and "mode" in log.metadata and log.metadata["mode"] == "open_loop":
            out["peak_pressure"] = float(np.nanmax(log.channel(name)))
            break
    return out
