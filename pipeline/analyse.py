"""One log's audit in memory: ``analyse(log, rig, options) -> Analysis`` (no file is written).

The stages after ingest, in order (docs/ARCHITECTURE.md):

1. **condition** (:func:`pipeline.condition.condition`): uniform time grid,
   zero-lag and analog-emulated velocity and acceleration from the position;
2. **observe** (:func:`pipeline.observe.offline.run_observers`): every observer
   offline from ``initial_pressure``, audited (:mod:`pipeline.observe.audit`)
   against the measured and, when present, the true chamber pressures; the
   on-board estimate (``estimate/*``) is audited too, as ``onboard``;
3. **replay** (:func:`pipeline.replay.models.replay_log`): the plant model
   driven by the logged inputs;
4. **tracking** (:mod:`pipeline.replay.tracking`): tracking error, amplitude
   ratio and phase at the excitation frequency, the sensors/observer partner
   log's tracking and the pair verdict, the sweep's frequency response;
   reservoir regulation (Ch. IV); the peak measured pressure;
5. **criteria** (:mod:`pipeline.criteria`): pass/fail of every claim.

:class:`Analysis` holds everything :func:`pipeline.run.write_outputs` writes:
the conditioned log, the derived channels, the metrics, the criteria and the
summary record (:meth:`Analysis.summary`).
"""

from __future__ import annotations

import json
import os
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline import __version__
from pipeline.condition.plausibility import reasons as plausibility_reasons
from pipeline.condition.plausibility import screen
from pipeline.criteria import VERDICTS, CriteriaConfig, evaluate, load_criteria, run_verdict, status_text, unchecked_reasons
from pipeline.kinds import is_servo, log_kind
from pipeline.log import CHANNELS, Log
from pipeline.observe.audit import DEFAULT_MAX_LAG, audit_chamber
from pipeline.observe.offline import ObserverRun, run_observers
from pipeline.options import RunOptions
from pipeline.errors import BadInputError
from pipeline.physics.params import ChemofluidicRig, PneumaticRig, load_rig
from pipeline.replay.models import replay_log
from pipeline.replay.nonservo import analyse_non_servo
from pipeline.replay.tracking import compare_pair, find_partner, frequency_response, tracking_metrics
from pipeline.summary_schema import SCHEMA_VERSION, clean_json

Rig = PneumaticRig | ChemofluidicRig

#: Experiment settings read from the log metadata (JSON strings decoded).
SETTING_KEYS = ("reference", "frequency", "amplitude", "edge_time", "frequency_start", "frequency_end",
                "disturbance_windows", "tracking_start", "reservoir_set_point", "duration")
#: Measured pressure channels whose maximum is the run's ``peak_pressure``.
PEAK_PRESSURE_CHANNELS = ("pressure_vessel", "pressure_a", "pressure_b")


@dataclass
class Analysis:
    """One log audited in memory (module docstring); ``summary()`` is summary.json without outputs/timings."""

    source: Path
    log: Log  # the conditioned log
    rig: Rig
    rig_info: dict[str, Any]
    options: RunOptions
    criteria_config: CriteriaConfig
    kind: str
    settings: dict[str, Any]
    warnings: list[str]
    metrics: dict[str, Any]
    derived: dict[str, np.ndarray]
    criteria: list[dict[str, Any]]
    status: int
    verdict: str  # passed / failed / unchecked (pipeline.criteria.run_verdict)
    #: wall seconds per stage, and their CPU seconds under "cpu" (:func:`cpu_timings`)
    timings: dict[str, Any] = field(default_factory=dict)

    def frame(self) -> pd.DataFrame:
        """The conditioned log plus the derived channels, canonical column order (index = time [s])."""
        frame = self.log.data.assign(**self.derived) if self.derived else self.log.data
        return frame[[c for c in CHANNELS if c in frame.columns]]

    def summary(self, outputs: dict[str, Any], timings: dict[str, float]) -> dict[str, Any]:
        """The summary.json record (docs/SUMMARY_SCHEMA.md), not yet cleaned to strict JSON."""
        md = self.log.metadata
        src = self.source
        return {
            "schema_version": SCHEMA_VERSION,
            "software_version": __version__,
            "status": self.status,
            "status_text": status_text(self.verdict),
            "verdict": self.verdict,
            **({"unchecked_reasons": unchecked_reasons(self.criteria)} if self.verdict == "unchecked" else {}),
            "source": {"file": str(src.resolve()), "name": src.name, "sha256": md.get("sha256"),
                       "bytes": source_bytes(src), "format": md.get("source_format")},
            "rig": self.rig_info,
            "experiment": {"name": md.get("experiment"), "kind": self.kind or None, "mode": md.get("mode"),
                           "figures": [f for f in str(md.get("figures", "")).split(",") if f],
                           "description": md.get("description"), "settings": self.settings},
            "completeness": self.log.completeness,
            "warnings": self.warnings,
            "options": self.options.summary_record(),
            "parameters": self.rig._asdict(),
            "conditioning": md.get("condition"),
            "metrics": self.metrics,
            "criteria_config": self.criteria_config.to_json(),
            "criteria": self.criteria,
            "outputs": outputs,
            "timings": timings,
        }


def source_bytes(src: Path) -> int:
    """Size of the log read; a ROS 2 bag folder counts its files."""
    if src.is_dir():
        return sum(p.stat().st_size for p in src.iterdir() if p.is_file())
    return src.stat().st_size


# ------------------------------------------------------------------------------------------- stages

def read_input(path: str | os.PathLike, config: Any = None) -> Log:
    """The canonical log of ``path`` (the ingest stage, :func:`pipeline.ingest.read_log`)."""
    from pipeline.ingest import read_log

    return read_log(path, config)


def condition_log(log: Log, derivative_method: str | None = "auto", differentiator_cutoff: float = 50.0) -> Log:
    """The condition stage (uniform grid; derivatives only when the log has a position)."""
    from pipeline.condition import condition

    return condition(log, derivative_method=derivative_method if log.has("position") else None,
                     differentiator_cutoff_hz=differentiator_cutoff)


def rig_info_for(rig: Rig, params: str | os.PathLike | None, log_rig: Any = None) -> dict[str, Any]:
    """The summary's ``rig`` record: name, where the parameters came from, kind."""
    if params is not None:
        from pipeline.logformat import file_sha256

        p = Path(params)
        info = {"name": rig.name, "from": "params", "parameters_file": str(p.resolve()),
                "parameters_sha256": file_sha256(p) if p.is_file() else None, "log_rig": log_rig}
    else:
        info = {"name": rig.name, "from": "log metadata", "parameters_file": None}
    info["kind"] = "pneumatic" if isinstance(rig, PneumaticRig) else "chemofluidic"
    return info


def load_rig_for(log: Log, params: str | os.PathLike | None) -> tuple[Rig, dict[str, Any]]:
    """The rig of ``params``, of the rig config's ``[rig]``, or the one the log's metadata names, and its record."""
    from pipeline.errors import ParameterError
    from pipeline.logformat import file_sha256
    from pipeline.physics.rig_template import NO_RIG_HELP, rig_reference

    ref = rig_reference(log.metadata, params)
    if ref is None:
        raise BadInputError(f"the log's metadata names no rig; {NO_RIG_HELP}")
    source, origin = ref
    try:
        rig = load_rig(source)
    except ParameterError as exc:
        if origin == "log metadata" and "no rig" in str(exc):
            raise BadInputError(f"the log names rig {source!r}, which is no packaged rig and no file; "
                                f"{NO_RIG_HELP}") from None
        raise
    if origin == "log metadata":
        info = {"name": rig.name, "from": "log metadata", "parameters_file": None}
    else:
        p = Path(source)
        info = {"name": rig.name, "from": "params" if origin == "params" else "rig config",
                "parameters_file": str(p.resolve()), "parameters_sha256": file_sha256(p) if p.is_file() else None,
                "log_rig": log.metadata.get("rig")}
    info["kind"] = "pneumatic" if isinstance(rig, PneumaticRig) else "chemofluidic"
    return rig, info


def experiment_settings(metadata: dict[str, Any]) -> dict[str, Any]:
    """Experiment settings from the log metadata (JSON strings decoded)."""
    out = {}
    for k in SETTING_KEYS:
        if k in metadata:
            v = metadata[k]
            if isinstance(v, str) and v[:1] in "[{":
                try:
                    v = json.loads(v)
                except ValueError:
                    pass
            out[k] = v
    return out


def audit_observers(cond: Log, run: ObserverRun,
                    velocity_name: str | None) -> tuple[dict[str, Any], dict[str, str]]:
    """Every estimate (offline observers and the on-board one) against the measured and true pressures."""
    t = cond.time
    velocity = cond.channel(velocity_name) if velocity_name and cond.has(velocity_name) else None
    estimates = dict(run.estimates)
    if cond.has("estimate/pressure_a") and cond.has("estimate/pressure_b"):
        estimates["onboard"] = (cond.channel("estimate/pressure_a"), cond.channel("estimate/pressure_b"))
    out: dict[str, Any] = {}
    skipped: dict[str, str] = {}
    has_meas = cond.has("pressure_a") and cond.has("pressure_b")
    has_truth = cond.has("truth/pressure_a") and cond.has("truth/pressure_b")
    if not has_meas:
        skipped["measured"] = ("no measured chamber pressures (pressure_a / pressure_b): observer-mode run, "
                               "the transducers were unplugged")
    if not has_truth:
        skipped["truth"] = "no truth/pressure_* channels (a rig log)"
    # the lag search covers at least 5 samples each way at any rate (10 Hz: +/-0.5 s)
    lag = {"max_lag": max(DEFAULT_MAX_LAG, 5.0 * float(np.median(np.diff(t))))} if t.size > 1 else {}
    for name, (pa, pb) in estimates.items():
        out[name] = {}
        for ch, est in (("a", pa), ("b", pb)):
            entry: dict[str, Any] = {}
            if has_meas:
                entry["measured"] = audit_chamber(t, est, cond.channel(f"pressure_{ch}"), velocity, **lag)
            if has_truth:
                entry["truth"] = audit_chamber(t, est, cond.channel(f"truth/pressure_{ch}"), velocity, **lag)
            out[name][ch] = entry
    return out, skipped


def tracking_of(log: Log, settings: dict[str, Any], settle: float) -> dict[str, Any] | None:
    """Tracking metrics of ``position`` against ``position_desired`` after ``settle``; None without them."""
    if not (log.has("position") and log.has("position_desired")):
        return None
    start = float(log.time[0]) + settle + float(settings.get("tracking_start", 0.0) or 0.0)
    freq = settings.get("frequency") if settings.get("reference") in ("sine", "square") else None
    return tracking_metrics(log.time, log.channel("position_desired"), log.channel("position"),
                            frequency=freq, start=start)


def reservoir_regulation(log: Log, settings: dict[str, Any]) -> dict[str, Any] | None:
    """Reservoir regulation (Fig. 4-3e): time to 95% of the set point, then max / RMS deviation [s, Pa]."""
    if not (log.has("pressure_reservoir") and log.has("pressure_reservoir_desired")):
        return None
    t = log.time
    p, pd_ = log.channel("pressure_reservoir"), log.channel("pressure_reservoir_desired")
    ok = np.isfinite(p) & np.isfinite(pd_)
    reached = np.flatnonzero(ok & (p >= 0.95 * pd_))
    if reached.size == 0:
        return {"rise_time": None, "note": "never reached 95% of the set point"}
    k = int(reached[0])
    e = (p - pd_)[k:][ok[k:]]
    return {"rise_time": float(t[k] - t[0]), "max_deviation": float(np.max(np.abs(e))),
            "rms_deviation": float(np.sqrt(np.mean(e * e))), "mean_deviation": float(np.mean(e))}


def peak_pressure(log: Log) -> float | None:
    """Largest measured chamber/vessel pressure [Pa abs] (Ch. II figures quote peaks); None without transducers."""
    peaks = [float(np.nanmax(log.channel(c))) for c in PEAK_PRESSURE_CHANNELS
             if log.has(c) and np.isfinite(log.channel(c)).any()]
    return max(peaks) if peaks else None


def pair_verdict(path: Path, log: Log, tracking: dict[str, Any] | None, settings: dict[str, Any], settle: float,
                 partner: str | os.PathLike | None, config: Any) -> dict[str, Any] | None:
    """The sensors/observer pair comparison (Ch. III): this log's tracking against its partner's."""
    if tracking is None:
        return None
    mode = str(log.metadata.get("mode", ""))
    if mode not in ("sensors", "observer"):
        return {"reason": f"mode {mode or 'unknown'!r} is neither sensors nor observer"}
    other = Path(partner) if partner is not None else find_partner(path, log.metadata.get("experiment"))
    if other is None:
        return {"reason": "no sensors/observer partner log found next to the input (pass partner=...)"}
    if other.resolve() == path.resolve():
        return {"reason": "the partner is the input itself"}
    plog = read_input(other, config)
    pmode = str(plog.metadata.get("mode", ""))
    ptrack = tracking_of(plog, experiment_settings(plog.metadata) or settings, settle)
    if ptrack is None:
        return {"reason": f"partner {other.name} has no position / position_desired", "partner_file": str(other)}
    if {mode, pmode} != {"sensors", "observer"}:
        return {"reason": f"partner {other.name} has mode {pmode!r}; need one sensors and one observer run",
                "partner_file": str(other)}
    sens, obs = (tracking, ptrack) if mode == "sensors" else (ptrack, tracking)
    out = compare_pair(sens, obs)
    out.update(partner_file=str(other.resolve()), partner_sha256=plog.metadata.get("sha256"), partner_mode=pmode)
    return out


# ------------------------------------------------------------------------------------------- analyse

@dataclass(frozen=True)
class Stages:
    """The two heavy stages :func:`analyse` calls; :mod:`pipeline.chunked` swaps in its chunked ones."""

    condition: Callable[[Log, str | None, float], Log] = condition_log
    observers: Callable[..., ObserverRun] = run_observers


def cpu_timings(timings: dict[str, Any]) -> dict[str, float]:
    """The CPU seconds per stage kept in ``timings["cpu"]`` beside its wall seconds (created empty).

    CPU = ``time.process_time()`` (user + system of the whole process) over the stage, so threads count:
    pyarrow's pool, zstd, and the two derived-file writers running at the same time.
    """
    return timings.setdefault("cpu", {})


class _Clock:
    """Wall and CPU seconds per stage, in the order the stages ran, and the stage progress bar."""

    def __init__(self, timings: dict[str, Any], progress: bool | None) -> None:
        from pipeline.progress import StageBar

        self.timings = timings
        self.last = _time.perf_counter()
        self.last_cpu = _time.process_time()
        self.bar = StageBar(5, progress)  # condition, observe, audit, replay, tracking

    def lap(self, name: str) -> None:
        now, now_cpu = _time.perf_counter(), _time.process_time()
        self.timings[name] = now - self.last
        cpu_timings(self.timings)[name] = now_cpu - self.last_cpu
        self.last, self.last_cpu = now, now_cpu
        self.bar.done(name, self.timings[name])


def _observe(cond: Log, rig: Rig, kind: str, options: RunOptions, metrics: dict[str, Any],
             derived: dict[str, np.ndarray], warnings: list[str], clock: _Clock, stages: Stages) -> None:
    """Observers and their audit into ``metrics`` / ``derived`` (servo runs only)."""
    if not is_servo(kind):
        metrics["observers_skipped"] = {name: f"not a servo run (kind {kind or 'unknown'!r})"
                                        for name in options.observers}
        return
    orun = stages.observers(cond, rig, derivatives=options.derivatives, initial_pressure=options.initial_pressure,
                         valve_source=options.valve_source, observers=tuple(options.observers),
                         ukf_max_samples=options.ukf_max_samples,
                         **({"valve_model": options.valve_model} if options.valve_source == "identified" else {}),
                              **({"observer_chamber": options.observer_chamber} if options.observer_chamber != "dissertation" else {}))
    warnings.extend(orun.warnings)
    derived.update(orun.channels())
    clock.lap("observe")
    audit, audit_skipped = audit_observers(cond, orun, orun.inputs.get("sources", {}).get("velocity"))
    metrics["observers"] = audit
    metrics["observers_skipped"] = orun.skipped
    metrics["observer_inputs"] = orun.inputs
    metrics["audit_skipped"] = audit_skipped
    clock.lap("audit")


def _track(source: Path, cond: Log, settings: dict[str, Any], options: RunOptions, metrics: dict[str, Any]) -> None:
    """Tracking, pair, sweep response, peak pressure and reservoir regulation into ``metrics``."""
    settle = options.settle
    tracking = tracking_of(cond, settings, settle)
    if tracking is not None:
        metrics["tracking"] = tracking
        pair = pair_verdict(source, cond, tracking, settings, settle, options.partner, options.config)
        if pair is not None:
            metrics["pair"] = pair
        if settings.get("reference") == "sweep":
            sel = cond.time >= float(cond.time[0]) + settle
            metrics["frequency_response"] = frequency_response(
                cond.time[sel], cond.channel("position_desired")[sel], cond.channel("position")[sel],
                f_min=settings.get("frequency_start"), f_max=settings.get("frequency_end"))
    peak = peak_pressure(cond)
    if peak is not None:
        metrics["peak_pressure"] = peak
    reservoir = reservoir_regulation(cond, settings)
    if reservoir is not None:
        metrics["reservoir"] = reservoir


def analyse(log: Log, rig: Rig, options: RunOptions | None = None, *, rig_info: dict[str, Any] | None = None,
            source: str | os.PathLike | None = None, timings: dict[str, float] | None = None,
            stages: Stages | None = None) -> Analysis:
    """Condition, observe, replay, track and judge one canonical ``log`` with ``rig`` (module docstring).

    Args:
        log: the canonical log as ingested (:func:`read_input`); not modified.
        rig: the rig parameters the observers and the replay use.
        options: :class:`~pipeline.options.RunOptions` (checked here; defaults when None).
        rig_info: the summary's ``rig`` record (default: from ``rig`` and ``options.params``).
        source: the log's file (partner search, summary ``source``); default ``log.metadata["source_file"]``.
        timings: a dict the stage timings are added to (default: a new one).
        stages: the condition and observer functions (default: the whole-log ones).

    Returns:
        :class:`Analysis`.
    """
    options = options or RunOptions()
    options.check()
    stages = stages or Stages()
    crit = load_criteria(options.criteria)
    timings = {} if timings is None else timings
    clock = _Clock(timings, options.progress)
    src = Path(source if source is not None else log.metadata["source_file"])
    if rig_info is None:
        rig_info = rig_info_for(rig, options.params, log.metadata.get("rig"))
    log, implausible = screen(log, rig)  # impossible samples masked and named (condition/plausibility.py)
    cond = stages.condition(log, options.derivative_method, options.differentiator_cutoff)
    clock.lap("condition")
    md = cond.metadata
    settings = experiment_settings(md)
    warnings = list(cond.warnings)
    kind = log_kind(cond, rig, warnings)
    metrics: dict[str, Any] = {}
    derived: dict[str, np.ndarray] = {}
    _observe(cond, rig, kind, options, metrics, derived, warnings, clock, stages)
    rep = replay_log(cond, rig, kind=kind or None, derivatives=options.derivatives,
                     initial_pressure=options.initial_pressure, valve_source=options.valve_source)
    derived.update(rep.channels)
    warnings.extend(rep.warnings)
    metrics["replay"] = rep.metrics
    metrics["replay_skipped"] = rep.skipped
    clock.lap("replay")
    _track(src, cond, settings, options, metrics)
    # a log of no known kind without a valve command: pressure statistics, leak-down; any log with force: friction
    extra, notes = analyse_non_servo(cond, rig, servo=is_servo(kind) or bool(kind))
    metrics.update(extra)
    warnings.extend(notes)
    clock.lap("tracking")
    clock.bar.close()
    if implausible:
        metrics["plausibility"] = implausible
    rate = (md.get("condition") or {}).get("resample", {}).get("rate_hz")
    context = {"rig_kind": rig_info["kind"], "kind": kind, "settings": settings,
               "sample_time": 1.0 / float(rate) if rate else None,
               "implausible": plausibility_reasons(implausible)}
    entries = evaluate(clean_json(metrics), context, crit)
    verdict = run_verdict(entries)
    return Analysis(src, cond, rig, rig_info, options, crit, kind, settings, warnings, metrics, derived, entries,
                    VERDICTS[verdict], verdict, timings)


__all__ = ["Analysis", "Stages", "analyse", "cpu_timings", "read_input", "condition_log", "load_rig_for", "rig_info_for", "experiment_settings"]
