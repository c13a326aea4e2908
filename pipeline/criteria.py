"""Pass/fail criteria of ``python -m pipeline run``: thresholds (defaults = the dissertation's claims) and their evaluation.

Each criterion compares one metric of the run's summary with a threshold and
carries the claim it checks.  Defaults (:class:`CriteriaConfig`), with where
they come from (FIGURES.md; "ours" marks a tolerance the text does not give):

======================================  ===========================================  =====================
criterion                               default                                      source
======================================  ===========================================  =====================
observer_error_band (energy, pneu.)     -0.9 atm <= error <= +0.4 atm after conv.    Ch. III sec. 6
observer_error_band (force-error)       |error| <= 0.6 atm after convergence         Ch. III sec. 6
observer_error_band (energy, chemo.)    |error| <= 0.6 atm after convergence         Ch. IV sec. 6
convergence_time (2 Hz pneumatic sine)  <= 0.3 s (A), <= 0.2 s (B), 10% band         Ch. III Fig. 3-4
observer_phase_delay                    lag vs measured <= +2 ms (pneu.), <= 0       Ch. III / IV; 2 ms ours
                                        (chemo.: "leads the filtered sensor")
tracking_indistinguishable              (RMS_obs - RMS_sens) / RMS_sens <= 10%     Ch. III, Ch. IV
                                        (signed: the observer-fed run no worse; 'without any compromise')
replay_agreement (Ch. II)               NRMSE <= 0.10                                "good agreement"; ours
water_calibration_cd (Fig. 2-5)         |C_d,fit - 0.78| <= 5% of 0.78               Table 2-1; 5% ours
sweep_bandwidth (Fig. 3-11)             |f_-3dB - 5 Hz| <= 1 Hz                      "about 5 Hz"; 1 Hz ours
======================================  ===========================================  =====================

The band and convergence criteria hold the offline observers named in
``observers`` (default energy and force-error: the UKF is our baseline, the
dissertation claims nothing about it) against the measured chamber pressures;
a log without them (observer mode) is checked against ``truth/`` when it has
it (emulated logs), else the criteria are skipped.  A criterion whose data
the log does not have is recorded as skipped with the reason; only
evaluated criteria decide the exit status.

Overrides: a TOML file with a ``[criteria]`` table (``load_criteria``), keys
the field names below, values quantity strings with units (``"0.5 atm"``,
``"250 ms"``, ``"4 Hz"``) or plain numbers in SI / as fractions::

    [criteria]
    observer_band = "0.5 atm"
    convergence_time_a = "0.35 s"
    replay_nrmse = 0.15
    observers = ["energy"]
    disabled = ["sweep_bandwidth"]
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.errors import BadInputError

ATMOSPHERE = 101325.0

#: Criterion names (for ``disabled``).
CRITERIA = ("observer_error_band", "convergence_time", "observer_phase_delay", "tracking_indistinguishable",
            "replay_agreement", "water_calibration_cd", "sweep_bandwidth")


@dataclass(frozen=True)
class CriteriaConfig:
    """Thresholds in SI (Pa, s, Hz) or as fractions; see the module docstring."""

    observer_band: float = 0.6 * ATMOSPHERE
    energy_pneumatic_band_positive: float = 0.4 * ATMOSPHERE
    energy_pneumatic_band_negative: float = 0.9 * ATMOSPHERE
    convergence_time_a: float = 0.3
    convergence_time_b: float = 0.2
    convergence_frequency: float = 2.0
    convergence_band: str = "relative"  # "relative" (10% of measured) or "absolute" (0.1 atm)
    phase_lag_pneumatic: float = 0.002
    phase_lag_chemofluidic: float = 0.0
    pair_tolerance: float = 0.10
    replay_nrmse: float = 0.10
    water_cd: float = 0.78
    water_cd_tolerance: float = 0.05
    bandwidth: float = 5.0
    bandwidth_tolerance: float = 1.0
    observers: tuple[str, ...] = ("energy", "force_error")
    disabled: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}


#: SI unit each numeric field is converted to ("" = dimensionless fraction).
_UNITS = {
    "observer_band": "Pa", "energy_pneumatic_band_positive": "Pa", "energy_pneumatic_band_negative": "Pa",
    "convergence_time_a": "s", "convergence_time_b": "s", "convergence_frequency": "Hz",
    "phase_lag_pneumatic": "s", "phase_lag_chemofluidic": "s", "pair_tolerance": "", "replay_nrmse": "",
    "water_cd": "", "water_cd_tolerance": "", "bandwidth": "Hz", "bandwidth_tolerance": "Hz",
}


def _quantity(key: str, value: Any, where: str) -> float:
    from pipeline.units import quantity_value

    number = quantity_value(value, _UNITS[key], f"{where}: criteria.{key}")
    if number < 0.0:
        raise BadInputError(f"{where}: criteria.{key} must be >= 0, got {number!r}")
    return number


def criteria_from_mapping(table: Mapping[str, Any], where: str = "<criteria>",
                          base: CriteriaConfig | None = None) -> CriteriaConfig:
    """A :class:`CriteriaConfig` from a ``[criteria]`` table (unknown keys are an error)."""
    base = base or CriteriaConfig()
    fields = {f.name for f in dataclasses.fields(CriteriaConfig)}
    unknown = sorted(set(table) - fields)
    if unknown:
        raise BadInputError(f"{where}: unknown criteria key(s) {unknown}; allowed: {sorted(fields)}")
    changes: dict[str, Any] = {}
    for key, value in table.items():
        if key in _UNITS:
            changes[key] = _quantity(key, value, where)
        elif key == "convergence_band":
            if value not in ("relative", "absolute"):
                raise BadInputError(f"{where}: criteria.convergence_band must be 'relative' or 'absolute'")
            changes[key] = value
        elif key in ("observers", "disabled"):
            if isinstance(value, str) or not all(isinstance(v, str) for v in value):
                raise BadInputError(f"{where}: criteria.{key} must be a list of names")
            allowed = ("energy", "force_error", "ukf") if key == "observers" else CRITERIA
            bad = sorted(set(value) - set(allowed))
            if bad:
                raise BadInputError(f"{where}: criteria.{key} has unknown names {bad}; allowed: {list(allowed)}")
            changes[key] = tuple(value)
    return dataclasses.replace(base, **changes)


def load_criteria(source: str | os.PathLike | Mapping[str, Any] | CriteriaConfig | None) -> CriteriaConfig:
    """Criteria from None (defaults), a config, a mapping (the ``[criteria]`` table), or a TOML file."""
    if source is None:
        return CriteriaConfig()
    if isinstance(source, CriteriaConfig):
        return source
    if isinstance(source, Mapping):
        return criteria_from_mapping(source.get("criteria", source) if "criteria" in source else source)
    path = Path(source)
    try:
        with open(path, "rb") as stream:
            doc = tomllib.load(stream)
    except FileNotFoundError as exc:
        raise BadInputError(f"criteria file {path}: no such file") from exc
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise BadInputError(f"criteria file {path}: {exc}") from exc
    table = doc.get("criteria")
    if not isinstance(table, Mapping):
        raise BadInputError(f"criteria file {path}: no [criteria] table")
    return criteria_from_mapping(table, str(path))


# ------------------------------------------------------------------------------------------- evaluation

def _entry(name: str, claim: str, source: str, *, value: Any = None, threshold: Any = None, unit: str = "",
           passed: bool | None = None, reason: str | None = None, **extra: Any) -> dict[str, Any]:
    status = "skipped" if passed is None else ("passed" if passed else "failed")
    out = {"name": name, "claim": claim, "source": source, "value": value, "threshold": threshold,
           "unit": unit, "passed": passed, "status": status}
    if reason:
        out["reason"] = reason
    out.update(extra)
    return out


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def evaluate(metrics: Mapping[str, Any], context: Mapping[str, Any], config: CriteriaConfig) -> list[dict[str, Any]]:
    """The criteria entries for one run.

    ``metrics``: the summary's ``metrics`` block (see ``docs/SUMMARY_SCHEMA.md``).
    ``context``: ``rig_kind`` ("pneumatic" / "chemofluidic"), ``kind``
    (experiment kind), ``settings`` (the experiment settings from the log
    metadata: reference, frequency, disturbance_windows, ...).
    """
    out: list[dict[str, Any]] = []
    rig_kind = context.get("rig_kind")
    kind = context.get("kind") or ""
    settings = context.get("settings") or {}
    servo = kind.endswith("_servo") or ("observers" in metrics and metrics["observers"])
    disabled = set(config.disabled)

    # observer error bands, convergence and phase delay -------------------------------------------
    if servo and rig_kind in ("pneumatic", "chemofluidic"):
        observers = metrics.get("observers", {})
        skipped = metrics.get("observers_skipped", {})
        frequency = settings.get("frequency")
        is_conv_run = (rig_kind == "pneumatic" and settings.get("reference") == "sine" and _finite(frequency)
                       and abs(float(frequency) - config.convergence_frequency) < 1e-9
                       and not settings.get("disturbance_windows"))
        for obs in config.observers:
            if rig_kind == "chemofluidic" and obs != "energy":
                continue
            for ch in ("a", "b"):
                chamber = observers.get(obs, {}).get(ch, {})
                ref = "measured" if "measured" in chamber else ("truth" if "truth" in chamber else None)
                why = (skipped.get(obs) if obs in skipped else
                       None if ref else "no measured or true chamber pressure to compare with")
                audit = chamber.get(ref) if ref else None
                # band
                if "observer_error_band" not in disabled:
                    name = f"observer_error_band/{obs}/{ch}"
                    if rig_kind == "pneumatic" and obs == "energy":
                        lo, hi = -config.energy_pneumatic_band_negative, config.energy_pneumatic_band_positive
                        claim = ("energy-based observer error within +0.4 / -0.9 atm of the measured pressure "
                                 "after convergence")
                        src = "Ch. III sec. 6"
                    else:
                        lo, hi = -config.observer_band, config.observer_band
                        claim = "observed pressure within +/-0.6 atm of the measured pressure after convergence"
                        src = "Ch. IV sec. 6" if rig_kind == "chemofluidic" else "Ch. III sec. 6"
                    if audit is None:
                        out.append(_entry(name, claim, src, threshold=[lo, hi], unit="Pa", reason=why))
                    else:
                        st = audit["after_convergence"]
                        vmin, vmax = st.get("max_negative"), st.get("max_positive")
                        if _finite(vmin) and _finite(vmax):
                            out.append(_entry(name, claim, src, value=[vmin, vmax], threshold=[lo, hi], unit="Pa",
                                              passed=bool(lo <= vmin and vmax <= hi), reference=ref))
                        else:
                            out.append(_entry(name, claim, src, value=None, threshold=[lo, hi], unit="Pa",
                                              passed=False, reference=ref,
                                              reason="the estimate never entered the 0.1 atm band"))
                # convergence on the 2 Hz run
                if "convergence_time" not in disabled and is_conv_run and obs != "ukf":
                    name = f"convergence_time/{obs}/{ch}"
                    limit = config.convergence_time_a if ch == "a" else config.convergence_time_b
                    claim = (f"observer started at 101 kPa converges within {limit:g} s (chamber {ch.upper()}) "
                             f"on the {config.convergence_frequency:g} Hz sine")
                    key = ("convergence_time_relative" if config.convergence_band == "relative"
                           else "convergence_time_absolute")
                    if audit is None:
                        out.append(_entry(name, claim, "Ch. III Fig. 3-4", threshold=limit, unit="s", reason=why))
                    else:
                        value = audit.get(key)
                        ok = _finite(value) and value <= limit
                        out.append(_entry(name, claim, "Ch. III Fig. 3-4", value=value if _finite(value) else None,
                                          threshold=limit, unit="s", passed=bool(ok), reference=ref,
                                          band=config.convergence_band,
                                          **({} if _finite(value) else {"reason": "never converged"})))
                # phase delay against the (filtered) measured signal
                if "observer_phase_delay" not in disabled and obs != "ukf":
                    name = f"observer_phase_delay/{obs}/{ch}"
                    limit = config.phase_lag_pneumatic if rig_kind == "pneumatic" else config.phase_lag_chemofluidic
                    claim = ("observer phase delay similar to or smaller than the pressure sensor's"
                             if rig_kind == "pneumatic" else "observer leads the filtered pressure sensor")
                    src = "Ch. III sec. 6" if rig_kind == "pneumatic" else "Ch. IV sec. 6"
                    meas = chamber.get("measured")
                    if meas is None:
                        out.append(_entry(name, claim, src, threshold=limit, unit="s",
                                          reason=skipped.get(obs) or "no measured chamber pressure"))
                    else:
                        lag = meas.get("phase_lag")
                        if _finite(lag):
                            out.append(_entry(name, claim, src, value=lag, threshold=limit, unit="s",
                                              passed=bool(lag <= limit), reference="measured"))
                        else:
                            out.append(_entry(name, claim, src, threshold=limit, unit="s", reference="measured",
                                              reason=("lag undetermined: the estimate never converged or its "
                                                      "cross-correlation with the measured pressure has no peak "
                                                      "inside the search range")))

    # sensors/observer pair ---------------------------------------------------------------------
    if servo and "tracking_indistinguishable" not in disabled and metrics.get("tracking"):
        claim = "tracking with pressure observers indistinguishable from tracking with pressure sensors"
        src = "Ch. III sec. 6 / Ch. IV sec. 6"
        pair = metrics.get("pair")
        key = "signed_relative_rms_difference"  # scored as the text means it: the observer run no worse
        if not pair or key not in pair:
            out.append(_entry("tracking_indistinguishable", claim, src, threshold=config.pair_tolerance,
                              reason=(pair or {}).get("reason", "no sensors/observer partner log")))
        else:
            rel = pair[key]
            out.append(_entry("tracking_indistinguishable", claim, src, value=rel if _finite(rel) else None,
                              threshold=config.pair_tolerance, passed=bool(_finite(rel) and rel <= config.pair_tolerance),
                              partner=pair.get("partner_file"), better=pair.get("better")))

    # Ch. II replay -----------------------------------------------------------------------------
    replay = metrics.get("replay", {})
    if kind in ("fixed_vessel", "held_cylinder", "variable_stroke") and "replay_agreement" not in disabled:
        claim = "model replay in good agreement with the measured pressure"
        name = "replay_agreement"
        found = [(k, v) for k, v in replay.items() if k.startswith("replay/pressure") and isinstance(v, dict)]
        if not found or "measured" not in found[0][1]:
            out.append(_entry(name, claim, "Ch. II Figs. 2-6 to 2-9", threshold=config.replay_nrmse,
                              reason=next(iter(metrics.get("replay_skipped", {}).values()), "no measured pressure")))
        else:
            k, v = found[0]
            nrmse = v["measured"]["nrmse"]
            out.append(_entry(name, claim, "Ch. II Figs. 2-6 to 2-9", value=nrmse if _finite(nrmse) else None,
                              threshold=config.replay_nrmse, passed=bool(_finite(nrmse) and nrmse <= config.replay_nrmse),
                              channel=k, note="threshold is ours: the text says 'good agreement'"))
    if kind == "water_calibration" and "water_calibration_cd" not in disabled:
        claim = f"C_d = {config.water_cd:g} fits eq. (4) (inlet valve, water)"
        fit = replay.get("water_calibration")
        tol = config.water_cd_tolerance * config.water_cd
        if not fit:
            out.append(_entry("water_calibration_cd", claim, "Ch. II Fig. 2-5, Table 2-1",
                              threshold=[config.water_cd - tol, config.water_cd + tol],
                              reason=next(iter(metrics.get("replay_skipped", {}).values()), "no calibration data")))
        else:
            cd = fit["cd_fit"]
            out.append(_entry("water_calibration_cd", claim, "Ch. II Fig. 2-5, Table 2-1", value=cd,
                              threshold=[config.water_cd - tol, config.water_cd + tol],
                              passed=bool(abs(cd - config.water_cd) <= tol),
                              note="tolerance is ours (5%)"))

    # sweep bandwidth ---------------------------------------------------------------------------
    if settings.get("reference") == "sweep" and "sweep_bandwidth" not in disabled:
        claim = f"closed-loop bandwidth about {config.bandwidth:g} Hz with the observers"
        lo, hi = config.bandwidth - config.bandwidth_tolerance, config.bandwidth + config.bandwidth_tolerance
        fr = metrics.get("frequency_response")
        if not fr:
            out.append(_entry("sweep_bandwidth", claim, "Ch. III Fig. 3-11", threshold=[lo, hi], unit="Hz",
                              reason="no frequency response (position_desired or position missing)"))
        else:
            bw = fr.get("bandwidth")
            if _finite(bw):
                out.append(_entry("sweep_bandwidth", claim, "Ch. III Fig. 3-11", value=bw, threshold=[lo, hi],
                                  unit="Hz", passed=bool(lo <= bw <= hi), note="tolerance is ours (1 Hz)"))
            else:
                above = fr.get("bandwidth_above")
                out.append(_entry("sweep_bandwidth", claim, "Ch. III Fig. 3-11", value=None, threshold=[lo, hi],
                                  unit="Hz", passed=False, bandwidth_above=above,
                                  reason=(f"|H| stays above -3 dB up to {above:.2f} Hz, the highest valid frequency"
                                          if _finite(above) else fr.get("note", "no -3 dB crossing"))))
    return out


def exit_status(entries: list[dict[str, Any]]) -> int:
    """0 if every evaluated criterion passed (skipped ones do not count), else 1."""
    return 1 if any(e["passed"] is False for e in entries) else 0
