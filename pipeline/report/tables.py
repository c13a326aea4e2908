"""Tables of one run for the per-log report, the batch index and the figure book.

Every function here reads only ``summary.json`` (a dict, docs/SUMMARY_SCHEMA.md): the numbers shown
are the numbers the run stage computed, never recomputed.  Values stay SI in :func:`key_metrics`
(the batch summary stores them); the ``*_table`` functions convert to display units with pint
(:mod:`pipeline.units`) at the edge.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import pandas as pd

__all__ = [
    "KEY_METRIC_UNITS",
    "KEY_METRIC_LABELS",
    "display_value",
    "key_metrics",
]

#: key -> (SI unit, display unit), pint syntax ("" = dimensionless).
KEY_METRIC_UNITS: dict[str, tuple[str, str]] = {
    "tracking_rms": ("m", "mm"),
    "tracking_max": ("m", "mm"),
    "observer_max_error": ("Pa", "atm"),
    "observer_rms_error": ("Pa", "atm"),
    "convergence_time_a": ("s", "s"),
    "convergence_time_b": ("s", "s"),
    "replay_nrmse": ("", "%"),
    "reservoir_max_deviation": ("Pa", "kPa"),
    "bandwidth": ("Hz", "Hz"),
    "cd_fit": ("", ""),
    "peak_pressure": ("Pa", "kPa"),
}

#: key -> short human label (for table rows and column headers).
KEY_METRIC_LABELS: dict[str, str] = {
    "tracking_rms": "tracking error RMS",
    "tracking_max": "tracking error max",
    "observer_max_error": "energy observer max |error| after convergence",
    "observer_rms_error": "energy observer RMS error after convergence",
    "convergence_time_a": "energy observer convergence time, chamber A",
    "convergence_time_b": "energy observer convergence time, chamber B",
    "replay_nrmse": "replay NRMSE vs measured (worst channel)",
    "reservoir_max_deviation": "reservoir max deviation from set point",
    "bandwidth": "closed-loop bandwidth (-3 dB)",
    "cd_fit": "fitted discharge coefficient C_d",
    "peak_pressure": "peak measured pressure",
}

# The observer that key_metrics reports: the dissertation's claims are about the energy-based one.
_KEY_OBSERVER = "energy"


def _num(value: Any) -> float | None:
    """A finite float or None (summary numbers are strict JSON: null for unknown)."""
    if isinstance(value, bool) or value is None:
        return None
    try:
        f = float(value)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _get(tree: Any, *path: str) -> Any:
    """``tree[path[0]][path[1]]...`` or None where any level is missing."""
    for key in path:
        if not isinstance(tree, Mapping) or key not in tree:
            return None
        tree = tree[key]
    return tree


def _observer_reference(observer: Mapping[str, Any]) -> str | None:
    """``measured`` when both chambers have it, else ``truth`` when both have it, else None."""
    for ref in ("measured", "truth"):
        if all(isinstance(_get(observer, ch, ref), Mapping) for ch in ("a", "b")):
            return ref
    return None


def _max_or_none(values: list[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return max(known) if known else None


def key_metrics(summary: Mapping[str, Any]) -> dict[str, float | None]:
    """The headline numbers of one run, SI, None where not applicable (keys: :data:`KEY_METRIC_UNITS`).

    - ``tracking_rms``, ``tracking_max`` [m]: ``metrics.tracking.rms_error`` / ``max_error``.
    - ``observer_max_error``, ``observer_rms_error`` [Pa]: energy observer, after convergence
      (``after_convergence.max_abs`` / ``rms``), the larger of chambers a and b, vs ``measured``
      when the log has the transducers, else vs ``truth``.
    - ``convergence_time_a``, ``convergence_time_b`` [s]: the same observer and reference,
      ``convergence_time_absolute`` (None if it never converged).
    - ``replay_nrmse`` [1]: the worst ``replay/*`` channel's NRMSE vs measured (None without one).
    - ``reservoir_max_deviation`` [Pa]: ``metrics.reservoir.max_deviation`` (Ch. IV).
    - ``bandwidth`` [Hz]: ``metrics.frequency_response.bandwidth`` (None also when |H| never
      dropped below -3 dB inside the sweep; ``bandwidth_above`` says how far it was measured).
    - ``cd_fit`` [1]: ``metrics.replay.water_calibration.cd_fit`` (Fig. 2-5).
    - ``peak_pressure`` [Pa]: ``metrics.peak_pressure`` when the run stage wrote it (max measured
      chamber/vessel pressure); None otherwise — this module never reads the data itself.
    """
    metrics = summary.get("metrics") or {}
    out: dict[str, float | None] = {k: None for k in KEY_METRIC_UNITS}

    tracking = metrics.get("tracking") or {}
    out["tracking_rms"] = _num(tracking.get("rms_error"))
    out["tracking_max"] = _num(tracking.get("max_error"))

    observer = _get(metrics, "observers", _KEY_OBSERVER)
    if isinstance(observer, Mapping):
        ref = _observer_reference(observer)
        if ref is not None:
            audits = [observer[ch][ref] for ch in ("a", "b")]
            out["observer_max_error"] = _max_or_none([_num(_get(a, "after_convergence", "max_abs"))
                                                      for a in audits])
            out["observer_rms_error"] = _max_or_none([_num(_get(a, "after_convergence", "rms"))
                                                      for a in audits])
            out["convergence_time_a"] = _num(audits[0].get("convergence_time_absolute"))
            out["convergence_time_b"] = _num(audits[1].get("convergence_time_absolute"))

    replay = metrics.get("replay") or {}
    out["replay_nrmse"] = _max_or_none([_num(_get(v, "measured", "nrmse"))
                                        for k, v in replay.items() if k.startswith("replay/")])
    out["reservoir_max_deviation"] = _num(_get(metrics, "reservoir", "max_deviation"))
    out["bandwidth"] = _num(_get(metrics, "frequency_response", "bandwidth"))
    out["cd_fit"] = _num(_get(replay, "water_calibration", "cd_fit"))
    out["peak_pressure"] = _num(metrics.get("peak_pressure"))
    return out


def display_value(value: float | None, si_unit: str, display_unit: str) -> float | None:
    """``value`` [si_unit] in ``display_unit`` through pint (pressures stay absolute); None stays None."""
    if value is None:
        return None
    if si_unit == display_unit:
        return float(value)
    from pipeline.units import ureg

    return float(ureg.Quantity(value, si_unit or "dimensionless").to(display_unit or "dimensionless").magnitude)
