"""Nightly batch history: one saved batch summary per night, and regressions.

``--history DIR`` keeps every night's ``OUT/summary.json`` (the batch schema of
docs/BATCH.md) as ``DIR/<finished>.json``; :func:`load_history` reads them back
oldest first and :func:`regressions` compares tonight (the last night) with the
previous one:

- a key metric (``pipeline.report.tables.key_metrics``, SI) that got worse by more
  than ``threshold`` relative to last night's value *and* by more than an absolute
  floor per metric (so 0 -> 1e-9 is noise, not a regression).  "Worse" depends on
  the metric: :data:`METRIC_DIRECTIONS`;
- a criterion that passed last night and fails tonight;
- a log that was processed last night and could not be processed tonight (error),
  or that passed and now fails without any single criterion having flipped (e.g.
  a new criterion that fails).

Logs are matched across nights by their batch key (input path relative to its
root), else by experiment + mode when that pair is unique in both nights, so a
log that turns into a bad-input error (experiment unknown tonight) is still
matched to last night's run.

Nothing here imports the runner; the runner calls these functions.
"""

from __future__ import annotations

import json
import logging
import os
import secrets
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

from pipeline.errors import BadInputError

__all__ = [
    "HIGHER_IS_BETTER",
    "LOWER_IS_BETTER",
    "METRIC_DIRECTIONS",
    "METRIC_FLOORS",
    "Regression",
    "experiment_label",
    "load_history",
    "match_previous",
    "night_label",
    "parse_timestamp",
    "regressions",
    "save_night",
    "with_tonight",
]

_log = logging.getLogger(__name__)

LOWER_IS_BETTER: Literal["lower"] = "lower"
HIGHER_IS_BETTER: Literal["higher"] = "higher"

#: Which way is better for each key metric; None = not judged (no "better" side:
#: C_d should be near the rig's value, which its criterion checks; peak pressure
#: describes the experiment, not the pipeline's quality).
METRIC_DIRECTIONS: dict[str, Literal["lower", "higher"] | None] = {
    "tracking_rms": LOWER_IS_BETTER,
    "tracking_max": LOWER_IS_BETTER,
    "observer_max_error": LOWER_IS_BETTER,
    "observer_rms_error": LOWER_IS_BETTER,
    "convergence_time_a": LOWER_IS_BETTER,
    "convergence_time_b": LOWER_IS_BETTER,
    "replay_nrmse": LOWER_IS_BETTER,
    "reservoir_max_deviation": LOWER_IS_BETTER,
    "bandwidth": HIGHER_IS_BETTER,
    "cd_fit": None,
    "peak_pressure": None,
}

#: Smallest change that can count as a regression, per metric (value, pint unit):
#: far below anything the dissertation resolves, far above float noise.
METRIC_FLOORS: dict[str, tuple[float, str]] = {
    "tracking_rms": (1.0, "um"),
    "tracking_max": (1.0, "um"),
    "observer_max_error": (100.0, "Pa"),
    "observer_rms_error": (100.0, "Pa"),
    "convergence_time_a": (1.0, "ms"),
    "convergence_time_b": (1.0, "ms"),
    "replay_nrmse": (1e-4, "dimensionless"),
    "reservoir_max_deviation": (100.0, "Pa"),
    "bandwidth": (0.01, "Hz"),
}

#: Batch summary kind and schema major version this module reads.
_KIND = "pipeline-batch"
_SCHEMA_MAJOR = "1"
_STATE_RANK = {"passed": 0, "failed": 1, "error": 2}


@lru_cache(maxsize=None)
def _floor_si(metric: str) -> float:
    """Absolute floor of ``metric`` in its SI unit (pint, once per metric)."""
    from pipeline.units import to_si  # pint is slow to import; only when judging

    value, unit = METRIC_FLOORS[metric]
    return float(to_si(value, unit))


@dataclass(frozen=True)
class Regression:
    """One thing that got worse from the previous night to tonight.

    Attributes:
        key: tonight's batch key of the log.
        label: experiment/mode (or the key when the experiment is unknown).
        experiment, mode: tonight's (else last night's) experiment name and mode.
        kind: ``"metric"`` (a key metric beyond the threshold), ``"criterion"``
            (passed -> failed) or ``"state"`` (the log's state got worse).
        name: the metric key, the criterion name, or ``"state"``.
        previous, current: last night's and tonight's value (SI float for
            metrics, True/False for criteria, the state word for states).
        relative_change: (current - previous) / |previous| for metrics (signed;
            None when previous is 0), else None.
        unit: SI unit of a metric (from ``KEY_METRIC_UNITS``), else "".
        previous_night, current_night: the two nights' ``finished`` timestamps.
    """

    key: str
    label: str
    experiment: str | None
    mode: str | None
    kind: Literal["metric", "criterion", "state"]
    name: str
    previous: Any
    current: Any
    relative_change: float | None
    unit: str
    previous_night: str
    current_night: str

    def describe(self) -> str:
        """One line in SI, e.g. ``tracking_rms 0.001 m -> 0.0012 m (+20.0%)``."""
        if self.kind == "metric":
            change = "" if self.relative_change is None else f" ({self.relative_change:+.1%})"
            unit = f" {self.unit}" if self.unit and self.unit not in ("1", "dimensionless") else ""
            return f"{self.name} {self.previous:.6g}{unit} -> {self.current:.6g}{unit}{change}"
        if self.kind == "criterion":
            return f"{self.name} passed -> failed"
        return f"state {self.previous} -> {self.current}"


# ---------------------------------------------------------------- saving / loading

def night_label(batch_summary: Mapping[str, Any]) -> str:
    """File stem for a night: its ``finished`` UTC timestamp, file-name safe.

    ``2026-12-12T02:03:04.5+00:00`` -> ``2026-12-12T02-03-04Z`` (colons are not
    portable in file names; sub-seconds dropped, a collision gets a suffix).
    """
    finished = batch_summary.get("finished")
    moment = parse_timestamp(finished)
    if moment is None:
        raise BadInputError(f"batch summary: 'finished' is not an ISO-8601 timestamp: {finished!r}")
    return moment.strftime("%Y-%m-%dT%H-%M-%SZ")


def parse_timestamp(text: Any) -> datetime | None:
    """An ISO-8601 timestamp as an aware UTC datetime (naive = UTC), or None if it is not one."""
    if not isinstance(text, str):
        return None
    try:
        moment = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except ValueError:
        return None
    if moment.tzinfo is None:  # the schema says UTC; a naive stamp is read as UTC
        moment = moment.replace(tzinfo=timezone.utc)
    return moment.astimezone(timezone.utc)


def save_night(history_dir: Path, batch_summary: Mapping[str, Any]) -> Path:
    """Keep tonight's batch summary as ``history_dir/<finished>.json`` (atomic).

    An existing file of the same name (a rerun finishing in the same second, or
    the same batch saved twice) is never replaced: the new one becomes
    ``<finished>_2.json``, ``_3`` ...  The name is claimed with a hard link of a
    fully written temporary file, so two savers cannot both take it and a reader
    never sees half a file.

    Returns:
        the path written.
    Raises:
        BadInputError: the summary is not a batch summary or has no valid ``finished``.
    """
    if batch_summary.get("kind") != _KIND:
        raise BadInputError(f"save_night: not a batch summary (kind={batch_summary.get('kind')!r})")
    stem = night_label(batch_summary)
    folder = Path(history_dir)
    folder.mkdir(parents=True, exist_ok=True)
    text = json.dumps(batch_summary, indent=2, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n"
    temporary = folder / f".{stem}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    with open(temporary, "wb") as stream:
        stream.write(text.encode("utf-8"))
        stream.flush()
        os.fsync(stream.fileno())
    try:
        suffix = 1
        while True:
            target = folder / (f"{stem}.json" if suffix == 1 else f"{stem}_{suffix}.json")
            try:
                os.link(temporary, target)  # fails if the name is taken: nothing replaced
                return target
            except FileExistsError:
                suffix += 1
            except OSError:  # file system without hard links: check, then rename
                if target.exists():
                    suffix += 1
                    continue
                os.replace(temporary, target)
                return target
    finally:
        temporary.unlink(missing_ok=True)


def _night_problem(data: Any) -> str | None:
    """Why ``data`` is not a usable batch summary, or None."""
    if not isinstance(data, dict):
        return "not a JSON object"
    if data.get("kind") != _KIND:
        return f"kind is {data.get('kind')!r}, not {_KIND!r}"
    version = data.get("schema_version")
    if not isinstance(version, str) or version.split(".")[0] != _SCHEMA_MAJOR:
        return f"schema_version {version!r} is not {_SCHEMA_MAJOR}.x"
    if parse_timestamp(data.get("finished")) is None:
        return f"'finished' is not an ISO-8601 timestamp: {data.get('finished')!r}"
    logs = data.get("logs")
    if not isinstance(logs, list) or not all(isinstance(log, dict) and "key" in log for log in logs):
        return "'logs' is not a list of log records with a 'key'"
    return None


def load_history(history_dir: Path, warnings: list[str] | None = None) -> list[dict[str, Any]]:
    """Every saved night in ``history_dir``, oldest first (by ``finished``, then file name).

    Files that cannot be used (not JSON, not a batch summary, another schema
    major version, no valid ``finished``) are skipped: each gets a message
    naming the file, logged as a warning and appended to ``warnings`` when
    given.  A copy of a night already loaded (same ``started`` and
    ``finished``, e.g. saved twice) is skipped the same way.  A missing folder
    is an empty history.  Hidden files (temporaries of :func:`save_night`) are
    ignored.
    """
    folder = Path(history_dir)
    if not folder.is_dir():
        return []
    found: list[tuple[datetime, str, dict[str, Any]]] = []
    problems: list[str] = []
    for path in sorted(folder.glob("*.json")):
        if path.name.startswith("."):
            continue
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            problems.append(f"history: skipped {path}: cannot read it as JSON ({exc})")
            continue
        problem = _night_problem(data)
        if problem:
            problems.append(f"history: skipped {path}: {problem}")
            continue
        moment = parse_timestamp(data["finished"])
        assert moment is not None  # checked by _night_problem
        found.append((moment, path.name, data))
    found.sort(key=lambda item: (item[0], item[1]))
    nights: list[dict[str, Any]] = []
    seen: dict[tuple[Any, Any], str] = {}
    for _moment, name, data in found:
        identity = (data.get("started"), data.get("finished"))
        if identity in seen:
            problems.append(f"history: skipped {folder / name}: a copy of {seen[identity]}")
            continue
        seen[identity] = name
        nights.append(data)
    for message in problems:
        _log.warning("%s", message)
    if warnings is not None:
        warnings.extend(problems)
    return nights


def with_tonight(
    history: Sequence[Mapping[str, Any]] | None, batch_summary: Mapping[str, Any]
) -> list[Mapping[str, Any]]:
    """The nights oldest first with ``batch_summary`` last, whether or not it was saved yet.

    A night of ``history`` with the same ``started`` and ``finished`` as
    ``batch_summary`` is that batch already saved (the runner may save before or
    after writing the index), so it is dropped before appending tonight.
    """
    identity = (batch_summary.get("started"), batch_summary.get("finished"))
    nights = [night for night in history or () if (night.get("started"), night.get("finished")) != identity]
    return [*nights, batch_summary]


# ---------------------------------------------------------------- matching

def experiment_label(record: Mapping[str, Any]) -> str:
    """``experiment/mode`` of a log record, or its key when the experiment is unknown."""
    experiment = record.get("experiment")
    if not experiment:
        return str(record.get("key"))
    mode = record.get("mode")
    return f"{experiment}/{mode}" if mode else str(experiment)


def _by_experiment(logs: Iterable[Mapping[str, Any]]) -> dict[tuple[str, str | None], Mapping[str, Any]]:
    """(experiment, mode) -> record, only for pairs that occur once."""
    groups: dict[tuple[str, str | None], list[Mapping[str, Any]]] = {}
    for log in logs:
        if log.get("experiment"):
            groups.setdefault((log["experiment"], log.get("mode")), []).append(log)
    return {pair: records[0] for pair, records in groups.items() if len(records) == 1}


def match_previous(
    tonight: Mapping[str, Any], previous: Mapping[str, Any]
) -> dict[str, Mapping[str, Any]]:
    """Tonight's log key -> the matching log record of an earlier night.

    By key first; else by (experiment, mode) when that pair is unique in both
    nights and the earlier record is not already matched by its key.
    """
    earlier = {log["key"]: log for log in previous.get("logs", [])}
    unique_earlier = _by_experiment(previous.get("logs", []))
    unique_tonight = _by_experiment(tonight.get("logs", []))
    matched: dict[str, Mapping[str, Any]] = {}
    taken: set[str] = set()
    for log in tonight.get("logs", []):
        if log["key"] in earlier:
            matched[log["key"]] = earlier[log["key"]]
            taken.add(log["key"])
    for log in tonight.get("logs", []):
        if log["key"] in matched or not log.get("experiment"):
            continue
        pair = (log["experiment"], log.get("mode"))
        candidate = unique_earlier.get(pair)
        if unique_tonight.get(pair) is log and candidate is not None and candidate["key"] not in taken:
            matched[log["key"]] = candidate
            taken.add(candidate["key"])
    return matched


def _previous_records(history: Sequence[Mapping[str, Any]]) -> dict[str, tuple[Mapping[str, Any], Mapping[str, Any]]]:
    """Tonight's key -> (record, night) of the latest earlier night that has the log."""
    tonight = history[-1]
    result: dict[str, tuple[Mapping[str, Any], Mapping[str, Any]]] = {}
    for night in reversed(history[:-1]):
        for key, record in match_previous(tonight, night).items():
            result.setdefault(key, (record, night))
        if len(result) == len(tonight.get("logs", [])):
            break
    return result


# ---------------------------------------------------------------- regressions

def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


def _metric_unit(metric: str) -> str:
    try:
        from pipeline.report.tables import KEY_METRIC_UNITS
    except ImportError:  # the report package is optional for judging numbers
        return ""
    return KEY_METRIC_UNITS.get(metric, ("", ""))[0]


def metric_regressed(metric: str, previous: Any, current: Any, threshold: float) -> bool:
    """True when ``current`` is worse than ``previous`` beyond ``threshold`` and the floor.

    Worse = larger for :data:`LOWER_IS_BETTER` metrics, smaller for
    :data:`HIGHER_IS_BETTER`; metrics without a direction never regress.  The
    worsening must exceed both ``threshold * |previous|`` and the metric's
    absolute floor (:data:`METRIC_FLOORS`, SI).
    """
    direction = METRIC_DIRECTIONS.get(metric)
    before, after = _number(previous), _number(current)
    if direction is None or before is None or after is None:
        return False
    worsening = after - before if direction == LOWER_IS_BETTER else before - after
    floor = _floor_si(metric) if metric in METRIC_FLOORS else 0.0
    return worsening > threshold * abs(before) and worsening > floor


def regressions(history: Sequence[Mapping[str, Any]], threshold: float = 0.10) -> list[Regression]:
    """What got worse from the previous night to tonight (``history[-1]``).

    Args:
        history: nights oldest first (:func:`load_history`, with tonight last).
        threshold: relative worsening of a key metric that counts (0.10 = 10%).
    Returns:
        regressions in tonight's log order: state first, then criteria, then
        metrics (in :data:`METRIC_DIRECTIONS` order).  Empty with fewer than two
        nights.  Logs new tonight have nothing to compare with and give none.
    """
    if threshold < 0:
        raise BadInputError(f"regression threshold must be >= 0, got {threshold}")
    if len(history) < 2:
        return []
    tonight = history[-1]
    earlier = _previous_records(history)
    found: list[Regression] = []
    for log in tonight.get("logs", []):
        if log["key"] not in earlier:
            continue
        before, night = earlier[log["key"]]

        def make(kind: Any, name: str, previous: Any, current: Any, change: float | None = None,
                 unit: str = "") -> Regression:
            return Regression(
                key=log["key"], label=experiment_label(log if log.get("experiment") else before),
                experiment=log.get("experiment") or before.get("experiment"),
                mode=log.get("mode") or before.get("mode"), kind=kind, name=name,
                previous=previous, current=current, relative_change=change, unit=unit,
                previous_night=str(night.get("finished")), current_night=str(tonight.get("finished")))

        flipped = []
        old_criteria = {c.get("name"): c for c in before.get("criteria") or []}
        for criterion in log.get("criteria") or []:
            old = old_criteria.get(criterion.get("name"))
            if old is not None and old.get("passed") is True and criterion.get("passed") is False:
                flipped.append(make("criterion", str(criterion["name"]), True, False))
        old_state, new_state = before.get("state"), log.get("state")
        worse_state = _STATE_RANK.get(new_state, 0) > _STATE_RANK.get(old_state, 0)
        if worse_state and (new_state == "error" or not flipped):
            found.append(make("state", "state", old_state, new_state))
        found.extend(flipped)
        old_metrics, new_metrics = before.get("metrics") or {}, log.get("metrics") or {}
        for metric in METRIC_DIRECTIONS:
            previous, current = old_metrics.get(metric), new_metrics.get(metric)
            if metric_regressed(metric, previous, current, threshold):
                prev_value, cur_value = float(previous), float(current)
                change = (cur_value - prev_value) / abs(prev_value) if prev_value != 0 else None
                found.append(make("metric", metric, prev_value, cur_value, change, _metric_unit(metric)))
    return found
