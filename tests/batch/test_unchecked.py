"""An unchecked log in the batch: own state, sorted with the failures, own colour, a skipped JUnit run case, exit 4."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from pipeline.batch.index import STATE_ORDER
from pipeline.batch.junit import write_junit
from pipeline.batch.runner import batch_status, record_from_summary


def _summary(status, criteria, reasons=()):
    out = {"status": status, "experiment": {"name": "x"}, "rig": {"name": "r"}, "criteria": criteria,
           "outputs": {}, "warnings": []}
    if reasons:
        out["unchecked_reasons"] = list(reasons)
    return out


def test_record_state_and_batch_status(tmp_path):
    rec = record_from_summary({}, _summary(4, [], ["no criterion applies to this log"]), tmp_path, "k")
    assert rec["state"] == "unchecked" and rec["unchecked_reasons"] == ["no criterion applies to this log"]
    passed = {"state": "passed"}
    assert batch_status([passed, rec]) == 4
    assert batch_status([{"state": "failed"}, rec]) == 1 and batch_status([{"state": "error"}, rec]) == 2
    assert STATE_ORDER["failed"] < STATE_ORDER["unchecked"] < STATE_ORDER["passed"]


def test_junit_marks_an_unchecked_run_skipped_with_its_reasons(tmp_path):
    log = {"key": "k", "state": "unchecked", "unchecked_reasons": ["no criterion applies to this log"],
           "criteria": [], "seconds": 1.0}
    root = ET.parse(write_junit({"logs": [log]}, tmp_path / "j.xml")).getroot()
    (run,) = root.iter("testcase")
    skipped = run.find("skipped")
    assert skipped is not None and "no criterion applies" in skipped.get("message")
    assert root.get("skipped") == "1" and root.get("failures") == "0"
