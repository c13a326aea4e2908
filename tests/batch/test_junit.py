"""JUnit XML of a batch (pipeline.batch.junit)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from pipeline.batch.junit import format_si, write_junit


def _log(key: str, state: str, criteria: list[dict], *, experiment: str | None = "exp", seconds=1.25,
         error: dict | None = None) -> dict:
    return {"input": f"/data/{key}.mcap", "name": f"{key}.mcap", "key": key, "sha256": None, "state": state,
            "reused": False, "status": None, "error": error, "rig": "festo_slt20", "experiment": experiment,
            "mode": "sensors", "kind": "pneumatic_servo", "completeness": "truncated" if key == "b" else "complete",
            "warnings": ["salvaged 2.0 s of 4.0 s"] if key == "b" else [], "criteria": criteria, "metrics": {},
            "report": None, "summary": None, "seconds": seconds, "peak_rss_bytes": None}


def _criterion(name, passed, value=0.05, threshold=0.1, unit="", reason=None):
    return {"name": name, "passed": passed, "value": value, "threshold": threshold, "unit": unit, "reason": reason}


@pytest.fixture()
def summary() -> dict:
    logs = [
        _log("a", "passed", [_criterion("tracking_indistinguishable", True),
                             _criterion("observer_phase_delay/energy/a", None, value=None, threshold=0.002,
                                        unit="s", reason="lag undetermined")]),
        _log("b", "failed", [_criterion("observer_error_band/energy/a", False, value=[-109428.6, 95083.7],
                                        threshold=[-91192.5, 40530.0], unit="Pa"),
                             _criterion("replay_agreement", True)], experiment=None, seconds=2.5),
        _log("c", "error", [], experiment=None, seconds=None,
             error={"type": "TruncatedLogError", "message": "c.mcap: no complete message"}),
    ]
    return {"schema_version": "1.0", "kind": "pipeline-batch", "software_version": "0.1.0",
            "started": "2026-12-12T01:00:00Z", "finished": "2026-12-12T02:00:00Z", "status": 2,
            "counts": {"passed": 1, "failed": 1, "error": 1, "skipped": 0, "total": 3}, "options": {},
            "logs": logs}


def test_counts_and_structure(tmp_path, summary):
    path = write_junit(summary, tmp_path / "junit.xml")
    root = ET.parse(path).getroot()
    assert root.tag == "testsuites"
    suites = root.findall("testsuite")
    assert [s.get("name") for s in suites] == ["a", "b", "c"]
    # one "run" case per log + one per criterion
    assert int(root.get("tests")) == 3 + 4
    assert (root.get("failures"), root.get("errors"), root.get("skipped")) == ("1", "1", "1")
    for suite in suites:
        cases = suite.findall("testcase")
        assert int(suite.get("tests")) == len(cases)
        assert int(suite.get("failures")) == sum(len(c.findall("failure")) for c in cases)
        assert int(suite.get("errors")) == sum(len(c.findall("error")) for c in cases)
        assert int(suite.get("skipped")) == sum(len(c.findall("skipped")) for c in cases)
        assert float(suite.get("time")) == pytest.approx(sum(float(c.get("time")) for c in cases))
    for name in ("tests", "failures", "errors", "skipped"):
        assert int(root.get(name)) == sum(int(s.get(name)) for s in suites)
    assert float(root.get("time")) == pytest.approx(3.75)
    assert not [p for p in tmp_path.iterdir() if p.name != "junit.xml"]  # atomic: no temporary left


def test_case_contents(tmp_path, summary):
    root = ET.parse(write_junit(summary, tmp_path / "junit.xml")).getroot()
    cases = {(c.get("classname"), c.get("name")): c for c in root.iter("testcase")}
    # classname = experiment, else the key
    assert set(cases) == {("exp", "run"), ("exp", "tracking_indistinguishable"),
                          ("exp", "observer_phase_delay/energy/a"), ("b", "run"),
                          ("b", "observer_error_band/energy/a"), ("b", "replay_agreement"), ("c", "run")}
    failure = cases[("b", "observer_error_band/energy/a")].find("failure")
    assert failure is not None
    assert "[-109429, 95083.7]" in failure.get("message") and "[-91192.5, 40530]" in failure.get("message")
    assert "Pa" in failure.get("message")
    skipped = cases[("exp", "observer_phase_delay/energy/a")].find("skipped")
    assert skipped is not None and skipped.get("message") == "lag undetermined"
    error = cases[("c", "run")].find("error")
    assert error is not None and error.get("type") == "TruncatedLogError"
    assert error.get("message") == "c.mcap: no complete message"
    assert cases[("exp", "tracking_indistinguishable")].find("*") is None  # a pass has no child
    out = cases[("b", "run")].find("system-out")
    assert out is not None and "truncated" in out.text and "salvaged" in out.text


def test_empty_batch_and_rewrite(tmp_path, summary):
    path = tmp_path / "junit.xml"
    write_junit(summary, path)
    write_junit({**summary, "logs": []}, path)  # replaces the earlier file
    root = ET.parse(path).getroot()
    assert root.get("tests") == "0" and root.findall("testsuite") == []


def test_format_si():
    assert format_si(None) == "null"
    assert format_si(0.1031234567) == "0.103123"
    assert format_si([-91192.5, 40530.0]) == "[-91192.5, 40530]"
    assert format_si(True) == "true"
