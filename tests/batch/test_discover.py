"""Which files a batch takes and their output keys (no log is processed here)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pipeline.batch.discover import discover, log_keys
from pipeline.errors import BadInputError


def _touch(path: Path, text: str = "x") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_folders_recursive_logs_only_hidden_and_output_skipped(tmp_path):
    root = tmp_path / "in"
    a = _touch(root / "a.mcap")
    b = _touch(root / "deep" / "er" / "b.CSV")
    _touch(root / "notes.txt")
    _touch(root / "params.toml")
    _touch(root / ".tmp" / "half.mcap")
    _touch(root / "deep" / ".c.mcap")
    out = root / "out"
    _touch(out / "runs" / "k" / "derived.mcap")
    pairs = discover([root], out)
    assert pairs == [(root.absolute(), a.absolute()), (root.absolute(), b.absolute())]
    assert log_keys(pairs) == ["a_mcap", "deep_er_b_CSV"]


def test_direct_file_any_extension_root_is_its_folder(tmp_path):
    f = _touch(tmp_path / "x" / "log.data")
    assert discover([f]) == [(f.parent.absolute(), f.absolute())]
    assert log_keys(discover([f])) == ["log_data"]


def test_symlink_loop_ends_and_duplicates_listed_once(tmp_path):
    root = tmp_path / "in"
    a = _touch(root / "sub" / "a.mcap")
    os.symlink(root, root / "sub" / "loop")  # a link back up: must not recurse forever
    os.symlink(a, root / "alias.mcap")  # the same file reached twice
    pairs = discover([root, a])
    assert [p for _, p in pairs].count(a.absolute()) + [p for _, p in pairs].count((root / "alias.mcap").absolute()) == 1
    assert len(pairs) == 1


def test_keys_unique_when_names_collide(tmp_path):
    a = _touch(tmp_path / "one" / "a.mcap")
    b = _touch(tmp_path / "two" / "a.mcap")
    c = _touch(tmp_path / "two" / "a_mcap")
    pairs = discover([a, b, c])
    keys = log_keys(pairs)
    assert len(set(keys)) == 3
    assert sorted(keys) == ["a_mcap", "a_mcap_2", "a_mcap_3"]


def test_missing_input_is_bad_input(tmp_path):
    with pytest.raises(BadInputError, match="no such file or folder"):
        discover([tmp_path / "nope"])
