"""pipeline/outputs.py: OUT checks, the lock naming its holder, stale outputs removed, the guard decorator."""

from __future__ import annotations

import inspect
import os

import pytest

from pipeline.outputs import (OutputError, OutputLock, OutputLockedError, check_output_dir, guarded_output,
                              install_outputs)
from pipeline.run import run_log


def test_check_output_dir_refuses_a_file_and_a_file_parent(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="is an existing file, not a folder"):
        check_output_dir(tmp_path / "f")
    with pytest.raises(OutputError, match=r"f is a file, so the folder cannot be created"):
        check_output_dir(tmp_path / "f" / "sub" / "out")
    assert check_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # checking creates nothing
    assert [p.name for p in tmp_path.iterdir()] == ["f"]  # and leaves no probe behind


def test_check_output_dir_refuses_too_little_space(tmp_path):
    with pytest.raises(OutputError, match="MiB free"):
        check_output_dir(tmp_path, min_free=1 << 62)


def test_lock_names_its_holder_and_is_released(tmp_path):
    with OutputLock(tmp_path):
        text = (tmp_path / ".lock").read_text()
        assert text.startswith(f"pid {os.getpid()} on ")
        with pytest.raises(OutputLockedError, match=f"pid {os.getpid()}"):
            OutputLock(tmp_path).acquire()
    assert not (tmp_path / ".lock").exists()  # a run's lock file goes with it
    with OutputLock(tmp_path):  # free again
        pass


def test_install_outputs_removes_stale_outputs_and_puts_the_summary_last(tmp_path):
    out, tmp = tmp_path / "out", tmp_path / "tmp"
    out.mkdir()
    tmp.mkdir()
    for name in ("summary.json", "report.html", "derived.parquet", "keep.txt"):
        (out / name).write_text("old")
    for name in ("summary.json", "derived.parquet"):
        (tmp / name).write_text("new")
    paths = install_outputs(tmp, out, ["summary.json", "derived.parquet"],
                            ("summary.json", "derived.parquet", "derived.mcap", "report.html"))
    assert list(paths) == ["derived.parquet", "summary.json"]
    assert sorted(p.name for p in out.iterdir()) == ["derived.parquet", "keep.txt", "summary.json"]
    assert (out / "summary.json").read_text() == "new" and (out / "keep.txt").read_text() == "old"


def test_guarded_output_keeps_the_signature_and_locks_the_folder(tmp_path):
    # the decorator keeps run_log's own signature (it binds ``outdir`` by name)
    assert list(inspect.signature(run_log).parameters)[:3] == ["path", "outdir", "options"]

    @guarded_output("out")
    def job(x, out):
        assert (out / ".lock").read_text().startswith(f"pid {os.getpid()}")
        return x

    assert job(3, out=tmp_path / "o") == 3
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError):
        job(1, tmp_path / "file")
