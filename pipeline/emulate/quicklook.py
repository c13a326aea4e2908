"""Figures of merit computed from an emulated log's truth channels.

These are the emulator's own quick-look numbers (what the manifest and
``simulate`` print): tracking error against the reference and the on-board
observer's error against the true pressures.  The audit stage (``run``)
computes the full, sensor-based metrics; these use truth because only an
emulated log has it.
"""

from __future__ import annotations

import numpy as np

from pipeline.log import Log

#: One standard atmosphere [Pa]; the dissertation states observer errors in atm.
ATMOSPHERE = 101325.0


def convergence_time(time: np.ndarray, error: np.ndarray, band: float) -> float:
    """First time after which |error| stays within ``band`` [same unit] to the end; NaN if never."""
    outside = np.flatnonzero(np.abs(error) > band)
    if outside.size == 0:
        return float(time[0])
    if outside[-1] == len(error) - 1:
        return float("nan")
    return float(time[outside[-1] + 1])


def observer_error_after_convergence(time, estimate, truth, band: float = 0.1 * ATMOSPHERE,
                                     settle: float = 0.5) -> dict[str, float]:
    """Max and RMS |estimate - truth| [Pa] once converged, and the convergence time [s].

    Convergence is the first entry into ``band`` (0.1 atm by default); the
    error statistics are taken from that time, or from ``settle`` seconds if it
    is later (a start transient inside the band is not "after convergence").
    """
    err = np.asarray(estimate) - np.asarray(truth)
    inside = np.flatnonzero(np.abs(err) <= band)
    t_conv = float(time[inside[0]]) if inside.size else float("nan")
    start = max(t_conv, float(time[0]) + settle) if inside.size else np.inf
    sel = time >= start
    if not np.any(sel):
        return {"convergence_time": t_conv, "max_error": float("nan"), "rms_error": float("nan"),
                "max_positive_error": float("nan"), "max_negative_error": float("nan")}
    e = err[sel]
    return {"convergence_time": t_conv, "max_error": float(np.max(np.abs(e))),
            "rms_error": float(np.sqrt(np.mean(e * e))),
            "max_positive_error": float(np.max(e)), "max_negative_error": float(np.min(e))}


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
