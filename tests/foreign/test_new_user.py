"""Issue 10, "Done means": a new user's path from a foreign log to a report.

The log (foreign_logs.write_new_user_log, written by pandas): headerless, tab,
CRLF, 100 Hz with jitter and ~100 gaps, time in ms, position in mm, pressure in
bar gauge, force in N, no valve command.  suggest-config -> rig-template ->
inspect -> run -> report, status ``unchecked``; then with the lab's own criteria
for this kind of log the same run passes, and the rerun without a report leaves
no stale report.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from foreign_logs import TRUTH, write_new_user_log
from pipeline.cli import main


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    """The whole path once; returns the folder and what each step printed and returned."""
    tmp = tmp_path_factory.mktemp("newuser")
    log = write_new_user_log(tmp / "rig_log.tsv")
    steps = {}
    import contextlib
    import io

    def call(name, argv):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(argv)
        steps[name] = (code, out.getvalue(), err.getvalue())
        return steps[name]

    code, draft, _ = call("suggest", ["suggest-config", str(log)])
    # the user follows the draft's comment: writes the rig file from the template and uncomments parameters
    call("template", ["rig-template", "pneumatic"])
    (tmp / "my_rig.toml").write_text(steps["template"][1])
    config = re.sub(r'^# parameters = "my_rig.toml".*$', 'parameters = "my_rig.toml"', draft, flags=re.M)
    (tmp / "rig.toml").write_text(config)
    call("inspect", ["inspect", str(log), "--config", str(tmp / "rig.toml"), "--json"])
    call("run", ["run", str(log), "--config", str(tmp / "rig.toml"), "-o", str(tmp / "out")])
    summary = json.loads((tmp / "out" / "summary.json").read_text())
    report = (tmp / "out" / "report.html").read_text()
    (tmp / "criteria.toml").write_text('[criteria]\nleak_time_constant_min = "20 s"\nfriction_coulomb_max = "15 N"\n')
    call("rerun", ["run", str(log), "--config", str(tmp / "rig.toml"), "-o", str(tmp / "out"), "--no-report",
                   "--criteria", str(tmp / "criteria.toml")])
    rerun = json.loads((tmp / "out" / "summary.json").read_text())
    return {"tmp": tmp, "steps": steps, "draft": draft, "summary": summary, "report": report, "rerun": rerun}


def test_suggest_config_drafts_every_channel_with_reasons(walk):
    code, draft, _ = walk["steps"]["suggest"]
    assert code == 0
    assert 'delimiter = "\\t"' in draft and "header = false" in draft
    assert re.search(r'^unit = "ms"\s+# time unit .ms. guessed', draft, flags=re.M)
    for channel, unit in (("force", "N"), ("position", "mm"), ("pressure_a", "bar")):
        block = draft.split(f"[channels.{channel}]")[1].split("[channels.")[0]
        assert f'unit = "{unit}"   # from the value range (guess)' in block, channel
    assert "gauge = true" in draft.split("[channels.pressure_a]")[1]


def test_inspect_with_the_draft_reads_the_log(walk):
    code, out, _ = walk["steps"]["inspect"]
    assert code == 0
    report = json.loads(out)
    channels = report["channels"] if isinstance(report["channels"], dict) else {c["channel"]: c for c in report["channels"]}
    assert {"position", "pressure_a", "force"} <= set(channels)


def test_run_is_unchecked_with_reasons_everywhere(walk):
    code, out, _ = walk["steps"]["run"]
    summary = walk["summary"]
    assert code == 4 and summary["status"] == 4 and summary["verdict"] == "unchecked"
    assert out.splitlines()[0].startswith("UNCHECKED: 0 passed, 0 failed")
    assert summary["unchecked_reasons"] == ["no criterion applies to this log (give criteria for its kind with --criteria)"]
    assert "UNCHECKED: no criterion could be evaluated" in walk["report"]
    assert "PASS: every evaluated criterion passed" not in walk["report"]
    # the 100 Hz log: the 50 Hz analog-differentiator emulation is skipped with its reason, derivatives estimated
    deriv = summary["conditioning"]["derivatives"]
    assert "analog-differentiator emulation skipped" in deriv["analog_skipped"]
    assert summary["conditioning"]["resample"]["rate_hz"] == pytest.approx(100.0, rel=1e-3)


def test_leak_down_fit_finds_the_time_constant(walk):
    leak = walk["summary"]["metrics"]["leak_down"]
    assert leak["channel"] == "pressure_a" and leak["start"] == pytest.approx(41.0, abs=0.05)
    # measured: tau = 30.03 s for the true 30 s (noise 200 Pa, 1e-4 bar quantisation)
    assert leak["time_constant"] == pytest.approx(TRUTH["leak_time_constant"], rel=0.01)
    assert leak["pressure_final"] == pytest.approx(101325.0, abs=500.0)


def test_force_based_friction_map_recovers_stribeck_friction(walk):
    friction = walk["summary"]["metrics"]["friction"]
    s = friction["stribeck"]
    # measured: F_c 12.01 N, F_s 17.85 N, v_s 9.98 mm/s, B 59.9 N s/m for the true 12, 18, 10, 60
    assert s["coulomb_friction"] == pytest.approx(TRUTH["coulomb_friction"], rel=0.03)
    assert s["static_friction"] == pytest.approx(TRUTH["static_friction"], rel=0.03)
    assert s["stribeck_velocity"] == pytest.approx(TRUTH["stribeck_velocity"], rel=0.05)
    assert s["viscous_friction"] == pytest.approx(TRUTH["viscous_friction"], rel=0.03)
    assert len(friction["map"]["velocity"]) >= 20
    assert any("pressure_b not logged" in w for w in walk["summary"]["warnings"])


def test_with_criteria_for_its_kind_the_run_is_checked_and_no_stale_report_stays(walk):
    code, out, _ = walk["steps"]["rerun"]
    rerun = walk["rerun"]
    names = {c["name"]: c for c in rerun["criteria"]}
    assert names["leak_time_constant"]["passed"] is True and names["friction_coulomb"]["passed"] is True
    assert code == 0 and rerun["verdict"] == "passed" and out.splitlines()[-1].startswith("PASSED: 2 passed")
    assert not (walk["tmp"] / "out" / "report.html").exists()  # the rerun wrote no report: the old one is gone
    assert rerun["outputs"]["report"] is None
