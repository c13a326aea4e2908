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
leak_time_constant (leak-down logs)     tau >= leak_time_constant_min (no default)   the lab's own
friction_coulomb (force-logged runs)    F_c <= friction_coulomb_max (no default)     the lab's own
======================================  ===========================================  =====================

Each criterion is one small function in :data:`REGISTRY` (name -> function of a
:class:`Context`, returning its entries); :data:`INPUTS` lists the log channels
each one reads.  A criterion whose input channel was flagged implausible by the
plausibility screen (``context["implausible"]``, :mod:`pipeline.condition.plausibility`)
is skipped with that reason and ``implausible = true``, never computed into a number.

Run status (:func:`run_verdict`): ``failed`` (exit 1) when an evaluated criterion
failed; ``unchecked`` (exit 4) when no criterion could be evaluated, or one was
skipped for implausible inputs; else ``passed`` (exit 0).  A log of a kind with no
default criteria (a friction test, a leak-down) is therefore ``unchecked`` unless
its criteria are given (``leak_time_constant_min``, ``friction_coulomb_max``).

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
from pipeline.kinds import is_servo

ATMOSPHERE = 101325.0

#: Criterion names (for ``disabled``).
CRITERIA = ("observer_error_band", "convergence_time", "observer_phase_delay", "tracking_indistinguishable",
            "replay_agreement", "water_calibration_cd", "sweep_bandwidth", "leak_time_constant", "friction_coulomb")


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
    #: non-servo logs (issue 10): no default (None = not checked); e.g. "20 s" / "15 N"
    leak_time_constant_min: float | None = None
    friction_coulomb_max: float | None = None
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
    "leak_time_constant_min": "s", "friction_coulomb_max": "N",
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


@dataclass(frozen=True)
class Context:
    """What a criterion function sees: the metrics block, the log kind and settings, the thresholds."""

    metrics: Mapping[str, Any]
    rig_kind: str | None
    kind: str
    settings: Mapping[str, Any]
    config: CriteriaConfig
    servo: bool
    implausible: Mapping[str, str]
    sample_time: float | None = None


# ------------------------------------------------------------------ observer criteria (per observer and chamber)

@dataclass(frozen=True)
class _Chamber:
    """One observer's audit of one chamber, with the reference it was audited against."""

    obs: str
    ch: str
    chamber: Mapping[str, Any]
    ref: str | None
    why: str | None

    @property
    def audit(self) -> Mapping[str, Any] | None:
        return self.chamber.get(self.ref) if self.ref else None


def _observer_band(c: Context, o: _Chamber) -> list[dict[str, Any]]:
    cfg = c.config
    name = f"observer_error_band/{o.obs}/{o.ch}"
    if c.rig_kind == "pneumatic" and o.obs == "energy":
        lo, hi = -cfg.energy_pneumatic_band_negative, cfg.energy_pneumatic_band_positive
        claim = "energy-based observer error within +0.4 / -0.9 atm of the measured pressure after convergence"
        src = "Ch. III sec. 6"
    else:
        lo, hi = -cfg.observer_band, cfg.observer_band
        claim = "observed pressure within +/-0.6 atm of the measured pressure after convergence"
        src = "Ch. IV sec. 6" if c.rig_kind == "chemofluidic" else "Ch. III sec. 6"
    if o.audit is None:
        return [_entry(name, claim, src, threshold=[lo, hi], unit="Pa", reason=o.why)]
    st = o.audit["after_convergence"]
    vmin, vmax = st.get("max_negative"), st.get("max_positive")
    if _finite(vmin) and _finite(vmax):
        return [_entry(name, claim, src, value=[vmin, vmax], threshold=[lo, hi], unit="Pa",
                       passed=bool(lo <= vmin and vmax <= hi), reference=o.ref)]
    return [_entry(name, claim, src, value=None, threshold=[lo, hi], unit="Pa", passed=False, reference=o.ref,
                   reason="the estimate never entered the 0.1 atm band")]


def _is_convergence_run(c: Context) -> bool:
    frequency = c.settings.get("frequency")
    return (c.rig_kind == "pneumatic" and c.settings.get("reference") == "sine" and _finite(frequency)
            and abs(float(frequency) - c.config.convergence_frequency) < 1e-9
            and not c.settings.get("disturbance_windows"))


def _convergence_time(c: Context, o: _Chamber) -> list[dict[str, Any]]:
    cfg = c.config
    if not _is_convergence_run(c) or o.obs == "ukf":
        return []
    name = f"convergence_time/{o.obs}/{o.ch}"
    limit = cfg.convergence_time_a if o.ch == "a" else cfg.convergence_time_b
    claim = (f"observer started at 101 kPa converges within {limit:g} s (chamber {o.ch.upper()}) "
             f"on the {cfg.convergence_frequency:g} Hz sine")
    key = "convergence_time_relative" if cfg.convergence_band == "relative" else "convergence_time_absolute"
    if o.audit is None:
        return [_entry(name, claim, "Ch. III Fig. 3-4", threshold=limit, unit="s", reason=o.why)]
    value = o.audit.get(key)
    ok = _finite(value) and value <= limit
    return [_entry(name, claim, "Ch. III Fig. 3-4", value=value if _finite(value) else None, threshold=limit,
                   unit="s", passed=bool(ok), reference=o.ref, band=cfg.convergence_band,
                   **({} if _finite(value) else {"reason": "never converged"}))]


def _phase_delay(c: Context, o: _Chamber) -> list[dict[str, Any]]:
    if o.obs == "ukf":
        return []
    name = f"observer_phase_delay/{o.obs}/{o.ch}"
    pneumatic = c.rig_kind == "pneumatic"
    limit = c.config.phase_lag_pneumatic if pneumatic else c.config.phase_lag_chemofluidic
    claim = ("observer phase delay similar to or smaller than the pressure sensor's" if pneumatic
             else "observer leads the filtered pressure sensor")
    src = "Ch. III sec. 6" if pneumatic else "Ch. IV sec. 6"
    skipped = c.metrics.get("observers_skipped", {})
    meas = o.chamber.get("measured")
    if meas is None:
        return [_entry(name, claim, src, threshold=limit, unit="s",
                       reason=skipped.get(o.obs) or "no measured chamber pressure")]
    lag = meas.get("phase_lag")
    if c.sample_time is not None and c.sample_time > PHASE_LAG_RESOLUTION:
        return [_entry(name, claim, src, threshold=limit, unit="s", reference="measured",
                       reason=(f"sample time {c.sample_time * 1e3:.3g} ms is coarser than the "
                               f"{PHASE_LAG_RESOLUTION * 1e3:g} ms a phase-delay verdict needs (log rate too low)"))]
    if _finite(lag):
        return [_entry(name, claim, src, value=lag, threshold=limit, unit="s", passed=bool(lag <= limit),
                       reference="measured")]
    return [_entry(name, claim, src, threshold=limit, unit="s", reference="measured",
                   reason=("lag undetermined: the estimate never converged or its cross-correlation with the "
                           "measured pressure has no peak inside the search range"))]


#: Coarsest sample time at which the phase-delay criterion is judged [s] (ours: the 2 ms pneumatic limit).
PHASE_LAG_RESOLUTION = 0.002

#: Per observer and chamber, in this order for each (observer, chamber).
OBSERVER_CRITERIA = {"observer_error_band": _observer_band, "convergence_time": _convergence_time,
                     "observer_phase_delay": _phase_delay}


def _observer_entries(c: Context) -> list[dict[str, Any]]:
    if not (c.servo and c.rig_kind in ("pneumatic", "chemofluidic")):
        return []
    observers = c.metrics.get("observers", {})
    skipped = c.metrics.get("observers_skipped", {})
    out: list[dict[str, Any]] = []
    for obs in c.config.observers:
        if c.rig_kind == "chemofluidic" and obs != "energy":
            continue
        for ch in ("a", "b"):
            chamber = observers.get(obs, {}).get(ch, {})
            ref = "measured" if "measured" in chamber else ("truth" if "truth" in chamber else None)
            why = (skipped.get(obs) if obs in skipped else
                   None if ref else "no measured or true chamber pressure to compare with")
            o = _Chamber(obs, ch, chamber, ref, why)
            for name, func in OBSERVER_CRITERIA.items():
                if name not in c.config.disabled:
                    out.extend(_guard(c, name, func(c, o), chamber=ch))
    return out


# ------------------------------------------------------------------ run-level criteria

def _tracking_indistinguishable(c: Context) -> list[dict[str, Any]]:
    if not (c.servo and c.metrics.get("tracking")):
        return []
    claim = "tracking with pressure observers indistinguishable from tracking with pressure sensors"
    src = "Ch. III sec. 6 / Ch. IV sec. 6"
    tol = c.config.pair_tolerance
    pair = c.metrics.get("pair")
    key = "signed_relative_rms_difference"  # scored as the text means it: the observer run no worse
    if not pair or key not in pair:
        return [_entry("tracking_indistinguishable", claim, src, threshold=tol,
                       reason=(pair or {}).get("reason", "no sensors/observer partner log"))]
    rel = pair[key]
    return [_entry("tracking_indistinguishable", claim, src, value=rel if _finite(rel) else None, threshold=tol,
                   passed=bool(_finite(rel) and rel <= tol), partner=pair.get("partner_file"),
                   better=pair.get("better"))]


def _replay_agreement(c: Context) -> list[dict[str, Any]]:
    if c.kind not in ("fixed_vessel", "held_cylinder", "variable_stroke"):
        return []
    claim = "model replay in good agreement with the measured pressure"
    replay = c.metrics.get("replay", {})
    found = [(k, v) for k, v in replay.items() if k.startswith("replay/pressure") and isinstance(v, dict)]
    src, limit = "Ch. II Figs. 2-6 to 2-9", c.config.replay_nrmse
    if not found or "measured" not in found[0][1]:
        return [_entry("replay_agreement", claim, src, threshold=limit,
                       reason=next(iter(c.metrics.get("replay_skipped", {}).values()), "no measured pressure"))]
    k, v = found[0]
    nrmse = v["measured"]["nrmse"]
    return [_entry("replay_agreement", claim, src, value=nrmse if _finite(nrmse) else None, threshold=limit,
                   passed=bool(_finite(nrmse) and nrmse <= limit), channel=k,
                   note="threshold is ours: the text says 'good agreement'")]


def _water_calibration_cd(c: Context) -> list[dict[str, Any]]:
    if c.kind != "water_calibration":
        return []
    cfg = c.config
    claim = f"C_d = {cfg.water_cd:g} fits eq. (4) (inlet valve, water)"
    tol = cfg.water_cd_tolerance * cfg.water_cd
    band, src = [cfg.water_cd - tol, cfg.water_cd + tol], "Ch. II Fig. 2-5, Table 2-1"
    fit = c.metrics.get("replay", {}).get("water_calibration")
    if not fit:
        return [_entry("water_calibration_cd", claim, src, threshold=band,
                       reason=next(iter(c.metrics.get("replay_skipped", {}).values()), "no calibration data"))]
    cd = fit["cd_fit"]
    return [_entry("water_calibration_cd", claim, src, value=cd, threshold=band,
                   passed=bool(abs(cd - cfg.water_cd) <= tol), note="tolerance is ours (5%)")]


def _sweep_bandwidth(c: Context) -> list[dict[str, Any]]:
    if c.settings.get("reference") != "sweep":
        return []
    cfg = c.config
    claim = f"closed-loop bandwidth about {cfg.bandwidth:g} Hz with the observers"
    lo, hi = cfg.bandwidth - cfg.bandwidth_tolerance, cfg.bandwidth + cfg.bandwidth_tolerance
    src = "Ch. III Fig. 3-11"
    fr = c.metrics.get("frequency_response")
    if not fr:
        return [_entry("sweep_bandwidth", claim, src, threshold=[lo, hi], unit="Hz",
                       reason="no frequency response (position_desired or position missing)")]
    bw = fr.get("bandwidth")
    if _finite(bw):
        return [_entry("sweep_bandwidth", claim, src, value=bw, threshold=[lo, hi], unit="Hz",
                       passed=bool(lo <= bw <= hi), note="tolerance is ours (1 Hz)")]
    above = fr.get("bandwidth_above")
    return [_entry("sweep_bandwidth", claim, src, value=None, threshold=[lo, hi], unit="Hz", passed=False,
                   bandwidth_above=above,
                   reason=(f"|H| stays above -3 dB up to {above:.2f} Hz, the highest valid frequency"
                           if _finite(above) else fr.get("note", "no -3 dB crossing")))]


def _leak_time_constant(c: Context) -> list[dict[str, Any]]:
    limit = c.config.leak_time_constant_min
    leak = c.metrics.get("leak_down")
    if limit is None or leak is None:
        return []
    claim = f"closed-chamber pressure decays with a time constant of at least {limit:g} s (the lab's criterion)"
    tau = leak.get("time_constant")
    if not _finite(tau):
        return [_entry("leak_time_constant", claim, "rig criteria", threshold=limit, unit="s",
                       reason=leak.get("reason", "no leak-down fit"))]
    return [_entry("leak_time_constant", claim, "rig criteria", value=tau, threshold=limit, unit="s",
                   passed=bool(tau >= limit), channel=leak.get("channel"))]


def _friction_coulomb(c: Context) -> list[dict[str, Any]]:
    limit = c.config.friction_coulomb_max
    fit = c.metrics.get("friction")
    if limit is None or fit is None:
        return []
    claim = f"Coulomb friction at most {limit:g} N (force-based fit; the lab's criterion)"
    fc = (fit.get("parameters") or {}).get("coulomb_friction")
    if not _finite(fc):
        return [_entry("friction_coulomb", claim, "rig criteria", threshold=limit, unit="N",
                       reason=fit.get("reason", "no friction fit"))]
    return [_entry("friction_coulomb", claim, "rig criteria", value=fc, threshold=limit, unit="N",
                   passed=bool(fc <= limit))]


#: Run-level criteria: name -> function(Context) -> entries (empty when it does not apply).
REGISTRY = {"tracking_indistinguishable": _tracking_indistinguishable, "replay_agreement": _replay_agreement,
            "water_calibration_cd": _water_calibration_cd, "sweep_bandwidth": _sweep_bandwidth,
            "leak_time_constant": _leak_time_constant, "friction_coulomb": _friction_coulomb}

_VALVE_INPUTS = ("position", "valve_area", "spool_position", "pressure_supply", "pressure_reservoir")
#: Log channels each criterion reads ("{ch}": the chamber of an observer criterion).
INPUTS: dict[str, tuple[str, ...]] = {
    "observer_error_band": (*_VALVE_INPUTS, "pressure_{ch}"),
    "convergence_time": (*_VALVE_INPUTS, "pressure_{ch}"),
    "observer_phase_delay": (*_VALVE_INPUTS, "pressure_{ch}"),
    "tracking_indistinguishable": ("position", "position_desired"),
    "replay_agreement": ("position", "pressure_a", "pressure_b", "pressure_vessel", "pressure_tank",
                         "pressure_reservoir", "valve_area", "spool_position", "inlet_valve"),
    "water_calibration_cd": ("mass_flow_inlet", "pressure_tank", "pressure_vessel"),
    "sweep_bandwidth": ("position", "position_desired"),
    "leak_time_constant": ("pressure_a", "pressure_b", "pressure_vessel", "pressure_reservoir"),
    "friction_coulomb": ("position", "force", "pressure_a", "pressure_b"),
}


def _guard(c: Context, name: str, entries: list[dict[str, Any]], chamber: str | None = None) -> list[dict[str, Any]]:
    """Entries of criterion ``name``, each replaced by a skipped one if an input channel is implausible."""
    if not entries or not c.implausible:
        return entries
    channels = [ch.format(ch=chamber) if chamber else ch for ch in INPUTS.get(name, ())]
    bad = [f"{ch}: {c.implausible[ch]}" for ch in channels if ch in c.implausible]
    if not bad:
        return entries
    reason = "implausible input " + "; ".join(bad)
    return [_entry(e["name"], e["claim"], e["source"], threshold=e["threshold"], unit=e["unit"], reason=reason,
                   implausible=True) for e in entries]


def evaluate(metrics: Mapping[str, Any], context: Mapping[str, Any], config: CriteriaConfig) -> list[dict[str, Any]]:
    """The criteria entries for one run (observer criteria first, then :data:`REGISTRY` in order).

    ``metrics``: the summary's ``metrics`` block (see ``docs/SUMMARY_SCHEMA.md``).
    ``context``: ``rig_kind`` ("pneumatic" / "chemofluidic"), ``kind``
    (experiment kind), ``settings`` (the experiment settings from the log
    metadata: reference, frequency, disturbance_windows, ...), optionally
    ``implausible`` ({channel: reason} from the plausibility screen).
    """
    kind = context.get("kind") or ""
    c = Context(metrics=metrics, rig_kind=context.get("rig_kind"), kind=kind, settings=context.get("settings") or {},
                config=config, servo=bool(is_servo(kind) or metrics.get("observers")),
                implausible=context.get("implausible") or {}, sample_time=context.get("sample_time"))
    out = _observer_entries(c)
    for name, func in REGISTRY.items():
        if name not in config.disabled:
            out.extend(_guard(c, name, func(c)))
    return out


#: Run verdicts and their exit codes (pipeline.errors).
VERDICTS = {"passed": 0, "failed": 1, "unchecked": 4}


def run_verdict(entries: list[dict[str, Any]]) -> str:
    """``failed`` if an evaluated criterion failed; ``unchecked`` if none was evaluated or one was skipped for
    implausible inputs; else ``passed`` (module docstring)."""
    if any(e["passed"] is False for e in entries):
        return "failed"
    if not any(e["passed"] is True for e in entries) or any(e.get("implausible") for e in entries):
        return "unchecked"
    return "passed"


def unchecked_reasons(entries: list[dict[str, Any]]) -> list[str]:
    """Why a run is unchecked: the skipped criteria with their reasons, or that none applied."""
    if not entries:
        return ["no criterion applies to this log (give criteria for its kind with --criteria)"]
    return [f"{e['name']}: {e.get('reason') or 'skipped'}" for e in entries if e["passed"] is None]


def status_text(verdict: str) -> str:
    """The summary's ``status_text`` for a verdict."""
    return {"passed": "all evaluated criteria passed", "failed": "at least one criterion failed",
            "unchecked": "unchecked: no criterion could be evaluated on plausible data"}[verdict]


def exit_status(entries: list[dict[str, Any]]) -> int:
    """0 passed, 1 a criterion failed, 4 unchecked (:func:`run_verdict`)."""
    return VERDICTS[run_verdict(entries)]
