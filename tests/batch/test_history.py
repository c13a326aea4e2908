"""Nightly history of batch summaries and regressions (pipeline.batch.history)."""

from __future__ import annotations

import json

import pytest

from pipeline.batch.history import (
    load_history,
    match_previous,
    metric_regressed,
    regressions,
    save_night,
    with_tonight,
)
from pipeline.errors import BadInputError


def _log(key: str, *, state: str = "passed", metrics: dict | None = None, criteria: list | None = None,
         experiment: str | None = "exp", mode: str | None = "sensors") -> dict:
    """A ``logs[]`` record of the batch schema (docs/BATCH.md / spec)."""
    return {"input": f"/data/{key}.mcap", "name": f"{key}.mcap", "key": key, "sha256": None, "state": state,
            "reused": False, "status": {"passed": 0, "failed": 1}.get(state, 2),
            "error": {"type": "BadInputError", "message": "empty file"} if state == "error" else None,
            "rig": "festo_slt20", "experiment": experiment, "mode": mode, "kind": "pneumatic_servo",
            "completeness": "complete", "warnings": [], "criteria": criteria or [], "metrics": metrics or {},
            "report": None, "summary": None, "seconds": 1.0, "peak_rss_bytes": None}


def _batch(finished: str, logs: list[dict], started: str | None = None) -> dict:
    states = [log["state"] for log in logs]
    counts = {s: states.count(s) for s in ("passed", "failed", "error")}
    return {"schema_version": "1.0", "kind": "pipeline-batch", "software_version": "0.1.0",
            "started": started or finished.replace("T02", "T01"), "finished": finished,
            "status": 2 if counts["error"] else (1 if counts["failed"] else 0),
            "counts": {**counts, "skipped": 0, "total": len(logs)}, "options": {}, "logs": logs}


def _criterion(name: str, passed: bool | None) -> dict:
    return {"name": name, "passed": passed, "value": 0.05, "threshold": 0.1, "unit": "", "reason": None}


# ---------------------------------------------------------------- save / load

def test_save_and_load_oldest_first(tmp_path):
    nights = [_batch(f"2026-12-{day:02d}T02:00:00Z", [_log("a", metrics={"tracking_rms": 1e-3 * day})])
              for day in (11, 9, 10)]
    paths = [save_night(tmp_path, night) for night in nights]
    assert [p.name for p in paths] == ["2026-12-11T02-00-00Z.json", "2026-12-09T02-00-00Z.json",
                                      "2026-12-10T02-00-00Z.json"]
    loaded = load_history(tmp_path)
    assert [n["finished"] for n in loaded] == ["2026-12-09T02:00:00Z", "2026-12-10T02:00:00Z",
                                              "2026-12-11T02:00:00Z"]
    assert loaded[0] == nights[1]
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


def test_same_night_again_gets_a_suffix_and_replaces_nothing(tmp_path):
    first = _batch("2026-12-12T02:00:00.7+00:00", [_log("a")], started="2026-12-12T01:00:00Z")
    rerun = _batch("2026-12-12T02:00:00.2+00:00", [_log("a", state="failed")], started="2026-12-12T01:30:00Z")
    one = save_night(tmp_path, first)
    before = one.read_bytes()
    two = save_night(tmp_path, rerun)
    assert one.name == "2026-12-12T02-00-00Z.json" and two.name == "2026-12-12T02-00-00Z_2.json"
    assert one.read_bytes() == before
    assert json.loads(two.read_text())["logs"][0]["state"] == "failed"
    # Oldest first by the full timestamp, not by file name.
    assert [n["started"] for n in load_history(tmp_path)] == ["2026-12-12T01:30:00Z", "2026-12-12T01:00:00Z"]
    # The very same batch saved twice is kept on disk but loaded once, with a warning.
    three = save_night(tmp_path, first)
    assert three.name == "2026-12-12T02-00-00Z_3.json"
    warnings: list[str] = []
    assert len(load_history(tmp_path, warnings)) == 2
    assert len(warnings) == 1 and "copy of" in warnings[0] and three.name in warnings[0]


def test_corrupt_and_foreign_files_are_skipped_with_a_warning(tmp_path, caplog):
    save_night(tmp_path, _batch("2026-12-10T02:00:00Z", [_log("a")]))
    (tmp_path / "2026-12-11T02-00-00Z.json").write_text('{"kind": "pipeline-batch", "logs": [')  # cut short
    (tmp_path / "run.json").write_text(json.dumps({"schema_version": "1.0", "kind": "pipeline-run"}))
    (tmp_path / "future.json").write_text(json.dumps({**_batch("2026-12-12T02:00:00Z", []), "schema_version": "2.0"}))
    (tmp_path / "notes.txt").write_text("not a night")
    warnings: list[str] = []
    with caplog.at_level("WARNING", logger="pipeline.batch.history"):
        nights = load_history(tmp_path, warnings)
    assert [n["finished"] for n in nights] == ["2026-12-10T02:00:00Z"]
    assert len(warnings) == 3
    assert any("2026-12-11T02-00-00Z.json" in w and "JSON" in w for w in warnings)
    assert any("run.json" in w and "pipeline-run" in w for w in warnings)
    assert any("future.json" in w and "2.0" in w for w in warnings)
    assert len(caplog.records) == 3
    assert load_history(tmp_path / "missing") == []


def test_save_night_rejects_what_is_not_a_batch(tmp_path):
    with pytest.raises(BadInputError, match="not a batch summary"):
        save_night(tmp_path, {"kind": "pipeline-run", "finished": "2026-12-12T02:00:00Z"})
    with pytest.raises(BadInputError, match="finished"):
        save_night(tmp_path, {**_batch("2026-12-12T02:00:00Z", []), "finished": "last night"})
    assert not list(tmp_path.iterdir())


def test_with_tonight_does_not_duplicate_a_saved_night():
    last = _batch("2026-12-11T02:00:00Z", [_log("a")])
    tonight = _batch("2026-12-12T02:00:00Z", [_log("a")])
    assert with_tonight([last], tonight) == [last, tonight]
    assert with_tonight([last, tonight], tonight) == [last, tonight]
    assert with_tonight(None, tonight) == [tonight]


# ---------------------------------------------------------------- regressions

def _two_nights(before: dict, after: dict, **log_options) -> list[dict]:
    return [_batch("2026-12-11T02:00:00Z", [_log("a", metrics=before, **log_options)]),
            _batch("2026-12-12T02:00:00Z", [_log("a", metrics=after, **log_options)])]


def test_worse_metrics_are_regressions_in_each_direction():
    found = regressions(_two_nights(
        {"tracking_rms": 1.0e-3, "bandwidth": 5.0, "observer_max_error": 4.0e4, "replay_nrmse": 0.05},
        {"tracking_rms": 1.2e-3, "bandwidth": 4.0, "observer_max_error": 3.0e4, "replay_nrmse": 0.051}))
    by_name = {item.name: item for item in found}
    assert set(by_name) == {"tracking_rms", "bandwidth"}  # larger error, smaller bandwidth
    assert by_name["tracking_rms"].kind == "metric"
    assert by_name["tracking_rms"].relative_change == pytest.approx(0.2)
    assert by_name["tracking_rms"].previous == 1.0e-3 and by_name["tracking_rms"].current == 1.2e-3
    assert by_name["bandwidth"].relative_change == pytest.approx(-0.2)
    assert by_name["tracking_rms"].unit == "m"
    assert by_name["tracking_rms"].label == "exp/sensors"
    assert "+20.0%" in by_name["tracking_rms"].describe()


def test_better_metrics_and_undirected_ones_are_not_regressions():
    found = regressions(_two_nights(
        {"tracking_rms": 1.2e-3, "bandwidth": 4.0, "cd_fit": 0.78, "peak_pressure": 5e5},
        {"tracking_rms": 1.0e-3, "bandwidth": 5.0, "cd_fit": 0.60, "peak_pressure": 9e5}))
    assert found == []


def test_absolute_floor_zero_to_tiny_is_not_a_regression():
    assert regressions(_two_nights({"observer_max_error": 0.0, "convergence_time_a": 0.0},
                                   {"observer_max_error": 1e-9, "convergence_time_a": 1e-9})) == []
    # ... but zero to a real number is.
    found = regressions(_two_nights({"convergence_time_a": 0.0}, {"convergence_time_a": 0.25}))
    assert [(item.name, item.relative_change) for item in found] == [("convergence_time_a", None)]


def test_threshold_is_respected():
    nights = _two_nights({"tracking_rms": 1.0e-3}, {"tracking_rms": 1.05e-3})
    assert regressions(nights, threshold=0.10) == []
    assert [item.name for item in regressions(nights, threshold=0.04)] == ["tracking_rms"]
    assert regressions(nights, threshold=0.06) == []
    assert metric_regressed("tracking_rms", 1.0e-3, 1.2e-3, 0.25) is False
    assert metric_regressed("tracking_rms", 1.0e-3, 1.3e-3, 0.25) is True
    with pytest.raises(BadInputError):
        regressions(nights, threshold=-0.1)


def test_pass_to_fail_transitions():
    ok = [_criterion("tracking_indistinguishable", True), _criterion("replay_agreement", True),
          _criterion("observer_phase_delay/energy/a", None)]
    bad = [_criterion("tracking_indistinguishable", False), _criterion("replay_agreement", True),
           _criterion("observer_phase_delay/energy/a", False)]  # skipped -> failed is not a pass -> fail
    nights = [_batch("2026-12-11T02:00:00Z", [_log("a", criteria=ok), _log("b", criteria=ok, experiment="other")]),
              _batch("2026-12-12T02:00:00Z", [_log("a", state="failed", criteria=bad),
                                              _log("b", state="error", experiment=None, mode=None)])]
    found = regressions(nights)
    assert [(item.key, item.kind, item.name) for item in found] == [
        ("a", "criterion", "tracking_indistinguishable"),
        ("b", "state", "state"),
    ]
    assert (found[1].previous, found[1].current) == ("passed", "error")
    assert found[1].label == "other/sensors"  # named after last night's experiment


def test_passed_to_failed_by_a_new_criterion_is_a_state_regression():
    nights = [_batch("2026-12-11T02:00:00Z", [_log("a", criteria=[_criterion("x", True)])]),
              _batch("2026-12-12T02:00:00Z", [_log("a", state="failed",
                                                   criteria=[_criterion("x", True), _criterion("new", False)])])]
    assert [(item.kind, item.previous, item.current) for item in regressions(nights)] == [
        ("state", "passed", "failed")]


def test_matching_by_key_then_experiment_and_older_nights():
    night1 = _batch("2026-12-10T02:00:00Z", [_log("x", metrics={"tracking_rms": 1e-3})])
    night2 = _batch("2026-12-11T02:00:00Z", [_log("other", experiment="e2")])
    night3 = _batch("2026-12-12T02:00:00Z", [_log("renamed", metrics={"tracking_rms": 2e-3})])
    assert set(match_previous(night3, night1)) == {"renamed"}  # same experiment + mode, new key
    assert match_previous(night3, night2) == {}
    found = regressions([night1, night2, night3])
    assert [(item.key, item.name, item.previous_night) for item in found] == [
        ("renamed", "tracking_rms", "2026-12-10T02:00:00Z")]
    # Ambiguous experiment + mode (two logs of it) is not matched by experiment.
    twice = _batch("2026-12-12T02:00:00Z", [_log("r1"), _log("r2")])
    assert match_previous(twice, night1) == {}


def test_fewer_than_two_nights_or_new_logs_give_nothing():
    assert regressions([]) == []
    assert regressions([_batch("2026-12-12T02:00:00Z", [_log("a", metrics={"tracking_rms": 1.0})])]) == []
    nights = [_batch("2026-12-11T02:00:00Z", [_log("a", experiment="e1")]),
              _batch("2026-12-12T02:00:00Z", [_log("b", experiment="e2", state="error")])]
    assert regressions(nights) == []
