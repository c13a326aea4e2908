"""``python -m pipeline run LOG -o OUT``: ingest -> condition -> observe -> replay -> metrics -> outputs.

:func:`run_log` is the library entry point the CLI wraps:

1. **ingest** (:func:`pipeline.ingest.read_log`; the input file is only read);
2. **condition** (:func:`pipeline.condition.condition`): uniform time grid,
   zero-lag and analog-emulated velocity and acceleration from the position;
3. **observe** (:func:`pipeline.observe.offline.run_observers`): every observer
   offline from ``initial_pressure``, audited (:mod:`pipeline.observe.audit`)
   against the measured and, when present, the true chamber pressures; the
   on-board estimate (``estimate/*``) is audited too, as ``onboard``;
4. **replay** (:func:`pipeline.replay.models.replay_log`): the plant model
   driven by the logged inputs;
5. **tracking** (:mod:`pipeline.replay.tracking`): tracking error, amplitude
   ratio and phase at the excitation frequency, the sensors/observer partner
   log's tracking and the pair verdict, the sweep's frequency response;
   reservoir regulation (Ch. IV);
6. **criteria** (:mod:`pipeline.criteria`) and the outputs, written into a
   temporary folder next to ``OUT`` and moved in file by file (each rename
   atomic, ``summary.json`` last, so a complete summary means complete outputs):

   - ``summary.json``: versioned schema, ``docs/SUMMARY_SCHEMA.md``;
   - ``derived.parquet``: the conditioned log (every channel on the uniform
     grid) plus ``observer/*`` and ``replay/*``, column ``time`` [s];
   - ``derived.mcap``: the derived channels only (``condition/``,
     ``observer/``, ``replay/``) as JSON-schema topics ``/derived/<channel>``,
     to open in Foxglove beside the original log (whose topics are
     ``/<channel>``).

Exit status (``RunResult.status``): 0 every evaluated criterion passed, 1 one
failed; bad input raises a :class:`pipeline.errors.PipelineError` (exit 2).

The derived MCAP is written by :func:`pipeline.logformat.derived.write_derived_mcap`
(native v2 layout under ``/derived``, message indexes, zstd).
"""

from __future__ import annotations

import math
import os
import secrets
import shutil
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline import __version__
from pipeline.criteria import evaluate, exit_status, load_criteria
from pipeline.errors import BadInputError
from pipeline.log import CHANNELS, Log
from pipeline.observe.audit import audit_chamber
from pipeline.observe.offline import (DEFAULT_INITIAL_PRESSURE, OBSERVERS, UKF_MAX_SAMPLES, ObserverRun,
                                      run_observers)
from pipeline.physics.params import ChemofluidicRig, PneumaticRig, load_rig
from pipeline.replay.models import replay_log
from pipeline.replay.tracking import (DEFAULT_SETTLE, compare_pair, find_partner, frequency_response,
                                      tracking_metrics)

#: Version of the summary.json layout (docs/SUMMARY_SCHEMA.md).  Bump the major on a breaking change.
SCHEMA_VERSION = "1.1"
SUMMARY_NAME = "summary.json"
PARQUET_NAME = "derived.parquet"
MCAP_NAME = "derived.mcap"
REPORT_NAME = "report.html"
#: Channel groups written to the derived MCAP.
DERIVED_GROUPS = ("condition", "observer", "replay")


@dataclass
class RunResult:
    """``status`` (0 pass, 1 a criterion failed), the ``summary`` dict as written, and the output ``paths``."""

    status: int
    summary: dict[str, Any]
    paths: dict[str, Path] = field(default_factory=dict)
    #: wall seconds of the HTML report (kernel start included); None without a report.  Not in summary.json,
    #: which the report itself displays and which must not change when the report is re-rendered.
    report_seconds: float | None = None


# ------------------------------------------------------------------------------------------- stages

def read_input(path: str | os.PathLike, config: Any = None) -> Log:
    """The canonical log of ``path`` (the ingest stage, :func:`pipeline.ingest.read_log`)."""
    from pipeline.ingest import read_log

    return read_log(path, config)


def condition_log(log: Log, derivative_method: str | None = "auto") -> Log:
    """The condition stage (uniform grid; derivatives only when the log has a position)."""
    from pipeline.condition import condition

    return condition(log, derivative_method=derivative_method if log.has("position") else None)


def _rig_for(log: Log, params: str | os.PathLike | None) -> tuple[PneumaticRig | ChemofluidicRig, dict[str, Any]]:
    if params is not None:
        rig = load_rig(params)
        from pipeline.logformat import file_sha256

        p = Path(params)
        info = {"name": rig.name, "from": "params", "parameters_file": str(p.resolve()),
                "parameters_sha256": file_sha256(p) if p.is_file() else None,
                "log_rig": log.metadata.get("rig")}
    else:
        name = log.metadata.get("rig")
        if not name:
            raise BadInputError("the log's metadata names no rig; pass params=<rig file> (run --params FILE)")
        rig = load_rig(str(name))
        info = {"name": rig.name, "from": "log metadata", "parameters_file": None}
    info["kind"] = "pneumatic" if isinstance(rig, PneumaticRig) else "chemofluidic"
    return rig, info


def _settings(metadata: dict[str, Any]) -> dict[str, Any]:
    """Experiment settings from the log metadata (JSON strings decoded)."""
    import json

    keys = ("reference", "frequency", "amplitude", "edge_time", "frequency_start", "frequency_end",
            "disturbance_windows", "tracking_start", "reservoir_set_point", "duration")
    out = {}
    for k in keys:
        if k in metadata:
            v = metadata[k]
            if isinstance(v, str) and v[:1] in "[{":
                try:
                    v = json.loads(v)
                except ValueError:
                    pass
            out[k] = v
    return out


def _audit(cond: Log, run: ObserverRun, velocity_name: str | None) -> tuple[dict[str, Any], dict[str, str]]:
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
    for name, (pa, pb) in estimates.items():
        out[name] = {}
        for ch, est in (("a", pa), ("b", pb)):
            entry: dict[str, Any] = {}
            if has_meas:
                entry["measured"] = audit_chamber(t, est, cond.channel(f"pressure_{ch}"), velocity)
            if has_truth:
                entry["truth"] = audit_chamber(t, est, cond.channel(f"truth/pressure_{ch}"), velocity)
            out[name][ch] = entry
    return out, skipped


def _tracking(log: Log, settings: dict[str, Any], settle: float) -> dict[str, Any] | None:
    if not (log.has("position") and log.has("position_desired")):
        return None
    start = float(log.time[0]) + settle + float(settings.get("tracking_start", 0.0) or 0.0)
    freq = settings.get("frequency") if settings.get("reference") in ("sine", "square") else None
    return tracking_metrics(log.time, log.channel("position_desired"), log.channel("position"),
                            frequency=freq, start=start)


def _reservoir(log: Log, settings: dict[str, Any]) -> dict[str, Any] | None:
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


#: Measured pressure channels whose maximum is the run's ``peak_pressure``.
PEAK_PRESSURE_CHANNELS = ("pressure_vessel", "pressure_a", "pressure_b")


def _peak_pressure(log: Log) -> float | None:
    """Largest measured chamber/vessel pressure [Pa abs] (Ch. II figures quote peaks); None without transducers."""
    peaks = [float(np.nanmax(log.channel(c))) for c in PEAK_PRESSURE_CHANNELS
             if log.has(c) and np.isfinite(log.channel(c)).any()]
    return max(peaks) if peaks else None


def _pair(path: Path, log: Log, tracking: dict[str, Any] | None, settings: dict[str, Any], settle: float,
          partner: str | os.PathLike | None, config: Any) -> dict[str, Any] | None:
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
    ptrack = _tracking(plog, _settings(plog.metadata) or settings, settle)
    if ptrack is None:
        return {"reason": f"partner {other.name} has no position / position_desired", "partner_file": str(other)}
    if {mode, pmode} != {"sensors", "observer"}:
        return {"reason": f"partner {other.name} has mode {pmode!r}; need one sensors and one observer run",
                "partner_file": str(other)}
    sens, obs = (tracking, ptrack) if mode == "sensors" else (ptrack, tracking)
    out = compare_pair(sens, obs)
    out.update(partner_file=str(other.resolve()), partner_sha256=plog.metadata.get("sha256"), partner_mode=pmode)
    return out


# ------------------------------------------------------------------------------------------- JSON helpers

def _clean(value: Any) -> Any:
    """JSON-ready: NaN/inf -> None, numpy -> Python, tuples -> lists, NamedTuples -> dicts."""
    if isinstance(value, np.ndarray):
        return [_clean(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (str, bool, int)) or value is None:
        return value
    if hasattr(value, "_asdict"):
        return {k: _clean(v) for k, v in value._asdict().items()}
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return str(value)


# ------------------------------------------------------------------------------------------- schema check

#: Top-level keys of summary.json and their JSON types (docs/SUMMARY_SCHEMA.md).
SUMMARY_KEYS: dict[str, tuple[type, ...]] = {
    "schema_version": (str,), "software_version": (str,), "status": (int,), "status_text": (str,),
    "source": (dict,), "rig": (dict,), "experiment": (dict,), "completeness": (str,), "warnings": (list,),
    "options": (dict,), "parameters": (dict,), "conditioning": (dict, type(None)), "metrics": (dict,),
    "criteria_config": (dict,), "criteria": (list,), "outputs": (dict,), "timings": (dict,),
}
_CRITERION_KEYS = ("name", "claim", "source", "value", "threshold", "unit", "passed", "status")


def validate_summary(summary: dict[str, Any]) -> None:
    """Check ``summary`` against the documented layout (docs/SUMMARY_SCHEMA.md); raise BadInputError naming the key."""
    import json

    def fail(key: str, why: str) -> None:
        raise BadInputError(f"summary.json: {key}: {why}")

    if not isinstance(summary, dict):
        fail("<root>", "not an object")
    for key, types in SUMMARY_KEYS.items():
        if key not in summary:
            fail(key, "missing")
        if not isinstance(summary[key], types) or (types == (int,) and isinstance(summary[key], bool)):
            fail(key, f"has type {type(summary[key]).__name__}, expected {'/'.join(t.__name__ for t in types)}")
    if summary["schema_version"].split(".")[0] != SCHEMA_VERSION.split(".")[0]:
        fail("schema_version", f"{summary['schema_version']!r} is not version {SCHEMA_VERSION.split('.')[0]}.x")
    if summary["status"] not in (0, 1):
        fail("status", f"{summary['status']!r} is not 0 or 1")
    if summary["completeness"] not in ("complete", "truncated", "corrupt"):
        fail("completeness", f"{summary['completeness']!r}")
    for key in ("file", "name", "sha256", "bytes"):
        if key not in summary["source"]:
            fail(f"source.{key}", "missing")
    if summary["rig"].get("kind") not in ("pneumatic", "chemofluidic") or not summary["rig"].get("name"):
        fail("rig", "needs name and kind (pneumatic / chemofluidic)")
    for key in ("name", "kind", "mode", "figures", "settings"):
        if key not in summary["experiment"]:
            fail(f"experiment.{key}", "missing")
    if not all(isinstance(w, str) for w in summary["warnings"]):
        fail("warnings", "entries must be strings")
    for i, entry in enumerate(summary["criteria"]):
        for key in _CRITERION_KEYS:
            if key not in entry:
                fail(f"criteria[{i}].{key}", "missing")
        expected = {True: "passed", False: "failed", None: "skipped"}[entry["passed"]]
        if entry["status"] != expected:
            fail(f"criteria[{i}].status", f"{entry['status']!r} does not match passed={entry['passed']!r}")
        if entry["passed"] is None and not entry.get("reason"):
            fail(f"criteria[{i}].reason", "a skipped criterion must say why")
    failed = any(e["passed"] is False for e in summary["criteria"])
    if summary["status"] != (1 if failed else 0):
        fail("status", f"{summary['status']} does not match the criteria (a failed one: {failed})")
    try:
        json.dumps(summary, allow_nan=False)
    except ValueError as exc:
        fail("<root>", f"not strict JSON ({exc})")


# ------------------------------------------------------------------------------------------- parquet

def write_derived_parquet(frame: pd.DataFrame, path: str | os.PathLike, metadata: dict[str, str]) -> Path:
    """``frame`` (index = time [s]) as Parquet with a ``time`` column; units and ``metadata`` in the schema metadata."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipeline.logformat import atomic_output

    table = pa.Table.from_pandas(frame.reset_index(names="time"), preserve_index=False)
    units = {"time": "s", **{c: CHANNELS[c].unit for c in frame.columns if c in CHANNELS}}
    meta = dict(table.schema.metadata or {})
    meta.update({b"pipeline.units": json.dumps(units, sort_keys=True).encode(),
                 **{f"pipeline.{k}".encode(): str(v).encode() for k, v in metadata.items()}})
    table = table.replace_schema_metadata(meta)
    with atomic_output(path) as stream:
        pq.write_table(table, stream, compression="zstd")
    return Path(path)


# ------------------------------------------------------------------------------------------- run_log

def _check_options(derivatives: str, valve_source: str, observers, ukf_max_samples, derivative_method: str,
                   settle: float) -> None:
    """Reject bad options before any work (every log kind, not only those that use them)."""
    from pipeline.observe.offline import DERIVATIVE_SOURCES, VALVE_SOURCES

    if derivatives not in DERIVATIVE_SOURCES:
        raise BadInputError(f"derivatives must be one of {DERIVATIVE_SOURCES}, got {derivatives!r}")
    if valve_source not in VALVE_SOURCES:
        raise BadInputError(f"valve_source must be one of {VALVE_SOURCES}, got {valve_source!r}")
    bad = sorted(set(observers) - set(OBSERVERS))
    if bad:
        raise BadInputError(f"unknown observers {bad}; choose from {OBSERVERS}")
    if ukf_max_samples is not None and (not isinstance(ukf_max_samples, int) or ukf_max_samples < 0):
        raise BadInputError(f"ukf_max_samples must be None or an int >= 0, got {ukf_max_samples!r}")
    if derivative_method not in ("auto", "savgol", "kalman"):
        raise BadInputError(f"derivative_method must be auto, savgol or kalman, got {derivative_method!r}")
    if not (isinstance(settle, (int, float)) and math.isfinite(settle) and settle >= 0.0):
        raise BadInputError(f"settle must be a finite number of seconds >= 0, got {settle!r}")


def run_log(path: str | os.PathLike, outdir: str | os.PathLike, *, params: str | os.PathLike | None = None,
            config: Any = None, criteria: Any = None, derivatives: str = "estimated",
            initial_pressure: Any = DEFAULT_INITIAL_PRESSURE, partner: str | os.PathLike | None = None,
            valve_source: str = "auto", observers: tuple[str, ...] = OBSERVERS,
            ukf_max_samples: int | None = UKF_MAX_SAMPLES, derivative_method: str = "auto",
            settle: float = DEFAULT_SETTLE, write_mcap: bool = True, report: bool = True) -> RunResult:
    """Audit one log end to end and write ``outdir/summary.json``, ``derived.parquet``, ``derived.mcap``, ``report.html``.

    Args:
        path: the log (any format the ingest stage reads).
        outdir: output folder (created; files in it are replaced, nothing else is touched).
        params: rig parameter file (``load_rig``; an override file with ``base = ...``, e.g. one
            written by the identification stage) used by the observers and the replay instead of
            the rig named in the log.
        config: ingest rig config for foreign log layouts (``read_log(path, config)``).
        criteria: thresholds: None (the dissertation's claims), a TOML file with ``[criteria]``,
            a mapping or a :class:`~pipeline.criteria.CriteriaConfig`.
        derivatives: ``"estimated"`` (condition stage's zero-lag) or ``"logged"`` (analog channels).
        initial_pressure: observers' start [Pa] (scalar, pair, or None = the rig's atmosphere).
        partner: the sensors/observer partner log (default: found by name next to ``path``).
        valve_source: ``"auto"``, ``"valve_area"`` or ``"spool_position"``.
        observers: which offline observers to run.
        ukf_max_samples: longest log the UKF runs on (None: always).
        derivative_method: the condition stage's zero-lag method (``auto``, ``savgol``, ``kalman``).
        settle: seconds at the start excluded from the tracking metrics.
        write_mcap: False skips ``derived.mcap``.
        report: False skips ``report.html`` (:func:`pipeline.report.render_report`, rendered from the files
            in the temporary folder before anything is moved into ``outdir``).

    Returns:
        :class:`RunResult`.

    Raises:
        PipelineError subclasses on bad input (missing file, unreadable log, bad parameter or
        criteria file, bad option).
    """
    timings: dict[str, float] = {}
    clock = _time.perf_counter()
    src = Path(path)
    out = Path(outdir)
    crit = load_criteria(criteria)
    _check_options(derivatives, valve_source, observers, ukf_max_samples, derivative_method, settle)

    def lap(name: str) -> None:
        nonlocal clock
        now = _time.perf_counter()
        timings[name] = now - clock
        clock = now

    raw = read_input(src, config)
    lap("ingest")
    rig, rig_info = _rig_for(raw, params)
    cond = condition_log(raw, derivative_method)
    lap("condition")
    md = cond.metadata
    kind = str(md.get("kind", ""))
    settings = _settings(md)
    warnings = list(cond.warnings)

    # observe + audit
    servo = kind.endswith("_servo") or (not kind and cond.has("position") and
                                        (cond.has("valve_area") or cond.has("spool_position")))
    metrics: dict[str, Any] = {}
    derived: dict[str, np.ndarray] = {}
    if servo:
        orun = run_observers(cond, rig, derivatives=derivatives, initial_pressure=initial_pressure,
                             valve_source=valve_source, observers=tuple(observers), ukf_max_samples=ukf_max_samples)
        warnings.extend(orun.warnings)
        derived.update(orun.channels())
        lap("observe")
        audit, audit_skipped = _audit(cond, orun, orun.inputs.get("sources", {}).get("velocity"))
        metrics["observers"] = audit
        metrics["observers_skipped"] = orun.skipped
        metrics["observer_inputs"] = orun.inputs
        metrics["audit_skipped"] = audit_skipped
        lap("audit")
    else:
        metrics["observers_skipped"] = {name: f"not a servo run (kind {kind or 'unknown'!r})" for name in observers}

    # replay
    rep = replay_log(cond, rig, kind=kind or None, derivatives=derivatives, initial_pressure=initial_pressure,
                     valve_source=valve_source)
    derived.update(rep.channels)
    warnings.extend(rep.warnings)
    metrics["replay"] = rep.metrics
    metrics["replay_skipped"] = rep.skipped
    lap("replay")

    # tracking, pair, sweep, reservoir
    tracking = _tracking(cond, settings, settle)
    if tracking is not None:
        metrics["tracking"] = tracking
        pair = _pair(src, cond, tracking, settings, settle, partner, config)
        if pair is not None:
            metrics["pair"] = pair
        if settings.get("reference") == "sweep":
            start = float(cond.time[0]) + settle
            sel = cond.time >= start
            metrics["frequency_response"] = frequency_response(
                cond.time[sel], cond.channel("position_desired")[sel], cond.channel("position")[sel],
                f_min=settings.get("frequency_start"), f_max=settings.get("frequency_end"))
    peak = _peak_pressure(cond)
    if peak is not None:
        metrics["peak_pressure"] = peak
    reservoir = _reservoir(cond, settings)
    if reservoir is not None:
        metrics["reservoir"] = reservoir
    lap("tracking")

    context = {"rig_kind": rig_info["kind"], "kind": kind, "settings": settings}
    entries = evaluate(_clean(metrics), context, crit)
    status = exit_status(entries)

    summary = {
        "schema_version": SCHEMA_VERSION,
        "software_version": __version__,
        "status": status,
        "status_text": "all evaluated criteria passed" if status == 0 else "at least one criterion failed",
        "source": {"file": str(src.resolve()), "name": src.name, "sha256": md.get("sha256"),
                   "bytes": src.stat().st_size, "format": md.get("source_format")},
        "rig": rig_info,
        "experiment": {"name": md.get("experiment"), "kind": kind or None, "mode": md.get("mode"),
                       "figures": [f for f in str(md.get("figures", "")).split(",") if f],
                       "description": md.get("description"), "settings": settings},
        "completeness": cond.completeness,
        "warnings": warnings,
        "options": {"derivatives": derivatives, "initial_pressure": initial_pressure, "valve_source": valve_source,
                    "observers": list(observers), "ukf_max_samples": ukf_max_samples,
                    "derivative_method": derivative_method, "settle": settle,
                    "partner": str(partner) if partner is not None else None,
                    "params": str(params) if params is not None else None},
        "parameters": rig._asdict(),
        "conditioning": md.get("condition"),
        "metrics": metrics,
        "criteria_config": crit.to_json(),
        "criteria": entries,
        "outputs": {"summary": SUMMARY_NAME, "derived_parquet": PARQUET_NAME,
                    "derived_mcap": MCAP_NAME if write_mcap else None, "report": REPORT_NAME if report else None},
        "timings": timings,
    }

    # outputs: temp folder next to outdir, then file by file into outdir, summary last
    frame = cond.data.assign(**derived) if derived else cond.data
    frame = frame[[c for c in CHANNELS if c in frame.columns]]
    tag = {"schema_version": SCHEMA_VERSION, "software_version": __version__,
           "source_sha256": str(md.get("sha256")), "experiment": str(md.get("experiment"))}
    out.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.run-{os.getpid()}-{secrets.token_hex(4)}"
    tmp.mkdir()
    paths: dict[str, Path] = {}
    try:
        from concurrent.futures import ThreadPoolExecutor

        def parquet_job() -> float:
            start = _time.perf_counter()
            write_derived_parquet(frame, tmp / PARQUET_NAME, tag)
            return _time.perf_counter() - start

        # the two files are written at the same time (pyarrow, zstd and the record kernel release the GIL)
        with ThreadPoolExecutor(max_workers=1) as pool:
            job = pool.submit(parquet_job)
            if write_mcap:
                start = _time.perf_counter()
                mcap_cols = {c: frame[c].to_numpy(dtype=float) for c in frame.columns
                             if c.split("/", 1)[0] in DERIVED_GROUPS}
                from pipeline.logformat.derived import write_derived_mcap

                write_derived_mcap(mcap_cols, cond.time, tmp / MCAP_NAME,
                                   {**tag, "rig": rig.name, "source_file": src.name})
                timings["write_mcap"] = _time.perf_counter() - start
            timings["write_parquet"] = job.result()
        lap("write_outputs")
        summary["timings"] = dict(timings)
        from pipeline.logformat import write_json_atomic

        summary = _clean(summary)
        validate_summary(summary)
        write_json_atomic(summary, tmp / SUMMARY_NAME)
        report_seconds = None
        if report:
            from pipeline.report import render_report

            start = _time.perf_counter()
            render_report(tmp, tmp / REPORT_NAME)
            report_seconds = _time.perf_counter() - start
        names = ([PARQUET_NAME] + ([MCAP_NAME] if write_mcap else []) + ([REPORT_NAME] if report else [])
                 + [SUMMARY_NAME])
        for name in names:
            os.replace(tmp / name, out / name)
            paths[name] = out / name
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return RunResult(status, summary, paths, report_seconds)


__all__ = ["RunResult", "SCHEMA_VERSION", "run_log", "read_input", "condition_log", "validate_summary",
           "write_derived_parquet"]
