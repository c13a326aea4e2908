"""JUnit XML of a batch (``OUT/junit.xml``) for CI systems.

Layout: one ``<testsuite>`` per log (name = the batch key) inside one
``<testsuites>``.  Each suite has a ``run`` test case (the log was processed:
passes, an ``<error>`` with the error type and message when it could not be, a
``<skipped>`` with the reasons when it is ``unchecked``: no criterion could be evaluated)
and one test case per criterion (``classname`` = the experiment name, else the
batch key; ``name`` = the criterion name): ``<failure>`` for a failed criterion
with its value, threshold and unit, ``<skipped>`` with the reason for a skipped
one.  Counts (``tests``, ``failures``, ``errors``, ``skipped``) and ``time``
[s] add up from test cases to suites to the root.  Values are SI, as in the
batch summary.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pipeline.logformat import atomic_output

__all__ = ["format_si", "write_junit"]


def format_si(value: Any) -> str:
    """A criterion value or threshold as text: ``0.1031``, ``[-1.094e+05, 9.508e+04]``, ``null``."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (int, float)):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_si(item) for item in value) + "]"
    return str(value)


def _seconds(value: Any) -> float:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) and value >= 0 else 0.0


def _case(suite: ET.Element, classname: str, name: str, time: float) -> ET.Element:
    return ET.SubElement(suite, "testcase", {"classname": classname, "name": name, "time": f"{time:.3f}"})


def _log_suite(log: Mapping[str, Any], timestamp: str | None) -> tuple[ET.Element, dict[str, float]]:
    """The ``<testsuite>`` of one log record and its counts."""
    key = str(log.get("key"))
    classname = str(log.get("experiment") or key)
    counts = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0, "time": round(_seconds(log.get("seconds")), 3)}
    attributes = {"name": key}
    if timestamp:
        attributes["timestamp"] = timestamp
    suite = ET.Element("testsuite", attributes)
    properties = ET.SubElement(suite, "properties")
    for name in ("input", "rig", "experiment", "mode", "completeness", "state", "sha256", "report"):
        if log.get(name) is not None:
            ET.SubElement(properties, "property", {"name": name, "value": str(log[name])})

    # "run": was the log processed at all.  Its time is the log's wall time.
    run = _case(suite, classname, "run", counts["time"])
    counts["tests"] += 1
    error = log.get("error")
    if log.get("state") == "error" or error:
        error = error or {}
        kind = str(error.get("type") or "Error")
        message = str(error.get("message") or "the log could not be processed")
        element = ET.SubElement(run, "error", {"type": kind, "message": message})
        element.text = f"{log.get('input') or key}: {kind}: {message}"
        counts["errors"] += 1
    elif log.get("state") == "unchecked":  # processed, but nothing was checked: never a green run
        reasons = [str(r) for r in log.get("unchecked_reasons") or []] or ["no criterion could be evaluated"]
        element = ET.SubElement(run, "skipped", {"message": "unchecked: " + "; ".join(reasons)[:500]})
        element.text = "\n".join(reasons)
        counts["skipped"] += 1
    notes = [f"completeness: {log.get('completeness')}"] if log.get("completeness") else []
    notes += [str(warning) for warning in log.get("warnings") or []]
    if notes:
        ET.SubElement(run, "system-out").text = "\n".join(notes)

    for criterion in log.get("criteria") or []:
        case = _case(suite, classname, str(criterion.get("name")), 0.0)
        counts["tests"] += 1
        unit = str(criterion.get("unit") or "")
        value = format_si(criterion.get("value"))
        threshold = format_si(criterion.get("threshold"))
        if criterion.get("passed") is False:
            suffix = f" {unit}" if unit else ""
            message = f"failed: value {value}{suffix}, threshold {threshold}{suffix}"
            element = ET.SubElement(case, "failure", {"type": "criterion failed", "message": message})
            element.text = (f"criterion {criterion.get('name')}: value {value}, threshold {threshold}, "
                            f"unit {unit or '1'} (SI)")
            counts["failures"] += 1
        elif criterion.get("passed") is None:
            reason = str(criterion.get("reason") or "skipped")
            ET.SubElement(case, "skipped", {"message": reason})
            counts["skipped"] += 1
    _set_counts(suite, counts)
    return suite, counts


def _set_counts(element: ET.Element, counts: Mapping[str, float]) -> None:
    for name in ("tests", "failures", "errors", "skipped"):
        element.set(name, str(int(counts[name])))
    element.set("time", f"{counts['time']:.3f}")


def write_junit(batch_summary: Mapping[str, Any], path: Path) -> Path:
    """Write the JUnit XML of ``batch_summary`` (batch schema) to ``path``, atomically.

    Returns:
        ``path``.
    """
    root = ET.Element("testsuites", {"name": "pipeline batch"})
    totals = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0, "time": 0.0}
    for log in batch_summary.get("logs") or []:
        suite, counts = _log_suite(log, batch_summary.get("started"))
        root.append(suite)
        for name in totals:
            totals[name] += counts[name]
    _set_counts(root, totals)
    ET.indent(root)
    data = ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"
    with atomic_output(path) as stream:
        stream.write(data)
    return Path(path)
