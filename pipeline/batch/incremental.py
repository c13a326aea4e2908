"""Incremental batches: a log's fingerprint and the rule for reusing an earlier run folder.

The fingerprint of one log is a JSON object (stored as ``runs/<key>/fingerprint.json``):

- ``input_sha256``: the log's bytes;
- ``partners``: sha256 of every file the run reads besides the input (the sensors/observer
  partner log found by name next to it, ``pipeline.replay.tracking.find_partner``);
- ``files``: sha256 of the parameter, ingest-config and criteria files (``--params``,
  ``--config``, ``--criteria``) and, when given, the valve-model file (``--valve-model``),
  so editing a threshold file redoes every log;
- ``options``: the options that change the outputs (report on/off, and the run options of
  :data:`pipeline.batch.options.RUN_FIELDS`: derivatives, initial pressure, valve source, chunking,
  differentiator cut-off, and the observer chamber when it is not the dissertation's);
- ``software_version`` and ``schema_version`` (``pipeline.__version__``,
  ``pipeline.run.SCHEMA_VERSION``).

Not in it: workers, scheduler, timeout, memory limit, progress, history (they do not change
a log's outputs).  The file is written into the temporary run folder after ``run_log``
returns and before the folder is renamed into ``runs/<key>``, so a run folder with a
fingerprint is complete; a run folder is reused when its fingerprint equals the current one
and its ``summary.json`` reads back.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from pipeline import __version__
from pipeline.batch.options import FILE_FIELDS, FINGERPRINT_DEFAULTS, RUN_FIELDS
from pipeline.logformat import file_sha256

FINGERPRINT_NAME = "fingerprint.json"
FINGERPRINT_VERSION = 1


def _file_entry(path: Any) -> dict[str, Any] | None:
    """``{"path", "sha256"}`` of an option that names a file; the value itself for anything else."""
    if path is None:
        return None
    if isinstance(path, (str, os.PathLike)) and Path(path).is_file():
        return {"path": str(Path(path).resolve()), "sha256": file_sha256(path)}
    return {"value": str(path)}


def partner_files(path: Path) -> list[Path]:
    """Existing files a run of ``path`` may read as its sensors/observer partner (by name, beside it)."""
    from pipeline.replay.tracking import partner_experiment

    other = partner_experiment(path.stem)
    if other is None:
        return []
    return [c for c in (path.with_name(other + s) for s in dict.fromkeys([path.suffix, ".mcap", ".csv"]))
            if c.is_file()]


def fingerprint(path: Path, input_sha256: str, run_options: dict[str, Any]) -> dict[str, Any]:
    """The fingerprint of one log (module docstring).

    Args:
        path: the log.
        input_sha256: its sha256 (computed once by the caller).
        run_options: ``params``, ``config``, ``criteria``, ``valve_model`` (file paths or None), ``report`` (bool) and the
            :data:`~pipeline.batch.options.RUN_FIELDS`.
    """
    from pipeline.run import SCHEMA_VERSION

    return {
        "fingerprint_version": FINGERPRINT_VERSION,
        "input_sha256": input_sha256,
        "partners": {p.name: file_sha256(p) for p in partner_files(path)},
        "files": {k: _file_entry(run_options.get(k)) for k in FILE_FIELDS
                  if k != "valve_model" or run_options.get(k)},  # no key when absent: older fingerprints hold
        "options": {"report": bool(run_options.get("report", True)),
                    **{k: run_options[k] for k in RUN_FIELDS
                       if k in run_options and FINGERPRINT_DEFAULTS.get(k, ...) != run_options[k]}},
        "software_version": __version__,
        "schema_version": SCHEMA_VERSION,
    }


def stored_fingerprint(run_dir: Path) -> dict[str, Any] | None:
    """The fingerprint kept in a run folder, or None (absent, unreadable: the folder is not reusable)."""
    try:
        return json.loads((run_dir / FINGERPRINT_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def with_used_partner(fp: dict[str, Any], summary: dict[str, Any]) -> dict[str, Any]:
    """``fp`` plus the partner log the run actually read (``metrics.pair.partner_file``, found by the
    experiment name in the metadata, which may differ from the file name) and its sha256."""
    pair = (summary.get("metrics") or {}).get("pair") or {}
    used = pair.get("partner_file")
    out = dict(fp)
    if used and Path(used).is_file():
        out["used_partner"] = {"path": str(used), "sha256": file_sha256(used)}
    return out


def reusable_summary(run_dir: Path, current: dict[str, Any]) -> dict[str, Any] | None:
    """The run's ``summary.json`` when ``run_dir`` is complete with fingerprint ``current`` (and the
    partner log it read is unchanged), else None."""
    stored = stored_fingerprint(run_dir)
    if not isinstance(stored, dict):
        return None
    used = stored.pop("used_partner", None)
    if stored != current:
        return None
    if used is not None:
        try:
            if file_sha256(used["path"]) != used["sha256"]:
                return None
        except (OSError, KeyError, TypeError):
            return None
    try:
        summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    report = (summary.get("outputs") or {}).get("report")
    if report and not (run_dir / report).is_file():
        return None
    return summary if isinstance(summary, dict) else None


__all__ = ["FINGERPRINT_NAME", "fingerprint", "partner_files", "reusable_summary", "stored_fingerprint",
           "with_used_partner"]
