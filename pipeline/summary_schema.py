"""The summary.json layout (docs/SUMMARY_SCHEMA.md): its version, its top-level keys and their check.

:func:`validate_summary` is run on every summary before it is written
(:func:`pipeline.run.write_outputs`) and by anyone reading one back (batch, book).
:func:`clean_json` turns a run's metrics into strict JSON (NaN/inf -> null).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import BadInputError

#: Version of the summary.json layout (docs/SUMMARY_SCHEMA.md).  Bump the major on a breaking change.
SCHEMA_VERSION = "1.2"


# ------------------------------------------------------------------------------------------- JSON helpers

def clean_json(value: Any) -> Any:
    """JSON-ready: NaN/inf -> None, numpy -> Python, tuples -> lists, NamedTuples -> dicts."""
    if isinstance(value, np.ndarray):
        return [clean_json(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (str, bool, int)) or value is None:
        return value
    if hasattr(value, "_asdict"):
        return {k: clean_json(v) for k, v in value._asdict().items()}
    if isinstance(value, dict):
        return {str(k): clean_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean_json(v) for v in value]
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
    from pipeline.criteria import VERDICTS, run_verdict

    if summary["status"] not in VERDICTS.values():
        fail("status", f"{summary['status']!r} is not 0, 1 or 4")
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
    expected = VERDICTS[run_verdict(summary["criteria"])]
    if summary["status"] != expected:
        fail("status", f"{summary['status']} does not match the criteria (their verdict: {expected})")
    try:
        json.dumps(summary, allow_nan=False)
    except ValueError as exc:
        fail("<root>", f"not strict JSON ({exc})")


__all__ = ["SCHEMA_VERSION", "SUMMARY_KEYS", "clean_json", "validate_summary"]
