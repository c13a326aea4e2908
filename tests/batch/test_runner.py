"""The batch runner on small shipped logs: records, isolation, exit codes, incremental reuse, limits.

Reports are off (``report=False``) except in test_kill.py: each costs seconds and the report is
not under test here.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from batch_helpers import (CSV, DATASETS, FAILING, OTHER, PASSING, checksums, copy, make_mixed,
                           strip_volatile)
from pipeline.batch import BatchOptions, run_batch
from pipeline.batch.incremental import FINGERPRINT_NAME
from pipeline.batch.runner import batch_status, format_table
from pipeline.cli import main

GOOD = {"ch2_cyl_1in_exhaust.mcap": "complete", "ch2_vessel_open_1s.csv": "complete",
        "truncated.mcap": "truncated", "corrupt.mcap": "corrupt"}
BAD = {"empty.mcap", "notalog.csv"}


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    """One batch over the mixed folder: (input folder, output folder, result, input checksums before)."""
    root = make_mixed(tmp_path_factory.mktemp("mixed") / "in")
    before = checksums(root)
    out = root.parent / "out"
    result = run_batch([root], out, BatchOptions(workers=2, report=False, progress="lines"))
    return root, out, result, before


def _by_name(summary):
    return {r["name"]: r for r in summary["logs"]}


def test_mixed_folder_every_log_reported(mixed):
    root, out, result, before = mixed
    logs = _by_name(result.summary)
    assert set(logs) == set(GOOD) | BAD  # notes.txt ignored, .hidden/ skipped
    for name, completeness in GOOD.items():  # good and salvaged logs processed, flagged
        r = logs[name]
        assert r["state"] in ("passed", "failed"), (name, r["error"])
        assert r["completeness"] == completeness
        assert r["error"] is None and r["status"] in (0, 1) and r["criteria"]
        run = out / "runs" / r["key"]
        assert (run / "summary.json").is_file() and (run / FINGERPRINT_NAME).is_file()
        assert r["summary"] == f"runs/{r['key']}/summary.json" and r["report"] is None
        assert json.loads((run / "summary.json").read_text())["source"]["sha256"] == r["sha256"]
    assert logs["truncated.mcap"]["warnings"] and logs["corrupt.mcap"]["warnings"]
    assert logs["empty.mcap"]["error"]["type"] == "FileEmptyError"
    assert "empty" in logs["empty.mcap"]["error"]["message"]
    assert "notalog.csv" in logs["notalog.csv"]["error"]["message"]
    for name in BAD:
        r = logs[name]
        assert r["state"] == "error" and r["summary"] is None and r["status"] == 2
        assert not (out / "runs" / r["key"]).exists()
    assert logs["ch2_cyl_1in_exhaust.mcap"]["state"] == "passed"
    assert logs["ch2_cyl_1in_exhaust.mcap"]["key"] == "ch2_cyl_1in_exhaust_mcap"
    assert logs["ch2_vessel_open_1s.csv"]["key"] == "sub_ch2_vessel_open_1s_csv"


def test_mixed_folder_outputs_complete_and_status(mixed):
    root, out, result, before = mixed
    s = result.summary
    assert result.status == s["status"] == 2
    assert s["kind"] == "pipeline-batch" and s["schema_version"] == "1.0"
    assert s["counts"]["total"] == 6 and s["counts"]["error"] == 2
    assert s["counts"]["passed"] + s["counts"]["failed"] == 4 and s["counts"]["skipped"] == 0
    assert json.loads((out / "summary.json").read_text()) == s
    assert [r["key"] for r in s["logs"]] == sorted(r["key"] for r in s["logs"])  # discovery order, not completion
    assert not (out / ".tmp").exists()
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(
        r["key"] for r in s["logs"] if r["state"] != "error")
    table = format_table(s)
    assert all(r["name"] in table for r in s["logs"]) and "exit status 2" in table
    assert checksums(root) == before  # inputs byte-identical


def test_incremental_reuse_changed_input_and_force(mixed):
    root, out, first, before = mixed
    # 1. nothing changed: every processed log reused, records equal but for the volatile keys
    history = root.parent / "history"
    again = run_batch([root], out, BatchOptions(workers=2, report=False, progress="none", history=history))
    logs = _by_name(again.summary)
    # the batch-index outputs (pipeline.batch.index / junit / history) are written after the summary
    assert again.paths["history"].parent == history and again.paths["history"].is_file()
    assert (out / "index.html").is_file() and (out / "junit.xml").is_file()
    assert all(logs[n]["reused"] for n in GOOD) and not any(logs[n]["reused"] for n in BAD)
    assert again.summary["counts"]["skipped"] == 4
    assert strip_volatile(again.summary["logs"]) == strip_volatile(first.summary["logs"])
    assert checksums(root) == before
    # 2. one input changed: only that log redone
    shutil.copyfile(DATASETS / OTHER, root / PASSING)
    changed = _by_name(run_batch([root], out, BatchOptions(workers=2, report=False, progress="none")).summary)
    assert not changed[PASSING]["reused"] and changed[PASSING]["experiment"] == "ch2_cyl_4in_exhaust"
    assert all(changed[n]["reused"] for n in GOOD if n != PASSING)
    # 3. --force: everything redone
    forced = _by_name(run_batch([root], out, BatchOptions(workers=2, report=False, force=True,
                                                          progress="none")).summary)
    assert not any(r["reused"] for r in forced.values())
    assert not (out / ".tmp").exists()


def test_exit_codes_and_option_change_redoes_all(tmp_path, capsys):
    root = tmp_path / "in"
    copy(PASSING, root)
    copy(FAILING, root)
    out = tmp_path / "out"
    assert main(["batch", str(root), "-o", str(out), "--no-report", "--workers", "2", "--progress", "none"]) == 1
    text = capsys.readouterr().out
    assert "replay_agreement" in text and "exit status 1" in text
    s = json.loads((out / "summary.json").read_text())
    assert {r["name"]: r["state"] for r in s["logs"]} == {PASSING: "passed", FAILING: "failed"}
    # a looser criteria file: an option in the fingerprint, so both logs are redone, and all pass
    crit = tmp_path / "criteria.toml"
    crit.write_text("[criteria]\nreplay_nrmse = 0.5\n")
    assert main(["batch", str(root), "-o", str(out), "--no-report", "--criteria", str(crit),
                 "--progress", "none"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert all(r["state"] == "passed" and not r["reused"] for r in s["logs"])
    assert s["options"]["criteria"] == str(crit.resolve())


def test_batch_status_rules():
    rec = lambda state: {"state": state}  # noqa: E731
    assert batch_status([rec("passed"), rec("passed")]) == 0
    assert batch_status([rec("passed"), rec("failed")]) == 1
    assert batch_status([rec("failed"), rec("error"), rec("passed")]) == 2


def test_timeout_kills_and_batch_goes_on(tmp_path):
    root = tmp_path / "in"
    copy(PASSING, root)
    copy(OTHER, root)
    result = run_batch([root], tmp_path / "out", BatchOptions(workers=1, report=False, timeout=0.01,
                                                              progress="none"))
    assert result.status == 2 and len(result.summary["logs"]) == 2  # the second log was still attempted
    for r in result.summary["logs"]:
        assert r["state"] == "error" and r["error"]["type"] == "LogTimeoutError"
        assert r["error"]["message"].startswith("timeout after 0.01 s")
        assert r["sha256"] is not None
    assert not (tmp_path / "out" / "runs").exists() or not any((tmp_path / "out" / "runs").iterdir())
    assert not (tmp_path / "out" / ".tmp").exists()


def test_memory_limit_recorded_as_memory_error(tmp_path):
    root = tmp_path / "in"
    copy(PASSING, root)
    copy(CSV, root)
    # 500 MiB of address space: below what run_log maps (~1 GB virtual since the lazy imports of issue 15)
    result = run_batch([root], tmp_path / "out", BatchOptions(workers=1, report=False, memory_limit=500 * 2**20,
                                                              progress="none"))
    assert len(result.summary["logs"]) == 2 and result.status == 2
    for r in result.summary["logs"]:
        # a Python-level allocation failure is a MemoryError; a C++ one (std::bad_alloc) aborts the
        # worker, which the parent records as WorkerDiedError naming the memory limit
        assert r["state"] == "error" and r["error"]["type"] in ("MemoryError", "WorkerDiedError"), r["error"]
        assert "memory limit of 500 MiB" in r["error"]["message"] or "memory limit 500 MiB" in r["error"]["message"]


def test_progress_lines_format(capsys):
    from pipeline.batch.runner import _Progress

    p = _Progress("lines", 2)  # what a non-terminal (cron, CI) gets with progress="auto"
    p.done({"name": "a.mcap", "state": "passed", "reused": False, "seconds": 3.14, "error": None})
    p.done({"name": "b.csv", "state": "error", "reused": False, "seconds": 0.1,
            "error": {"type": "CsvFormatError", "message": "no time column"}})
    p.close()
    assert capsys.readouterr().err.splitlines() == ["[1/2] a.mcap: passed 3.1 s",
                                                    "[2/2] b.csv: error 0.1 s (no time column)"]
