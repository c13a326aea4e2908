"""Shared helpers of the batch runner tests: small input folders and output comparison."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

from pipeline.batch.runner import VOLATILE_KEYS
from pipeline.logformat import file_sha256

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
#: Small, fast shipped logs (Ch. II, 7-16 s at 1 kHz): ~0.1-0.2 s of run_log each once warm.
PASSING = "ch2_cyl_1in_exhaust.mcap"  # passes its criteria
FAILING = "ch2_vessel_open_1s.mcap"  # fails replay_agreement (NRMSE 0.18 > 0.10)
OTHER = "ch2_cyl_4in_exhaust.mcap"
CSV = "ch2_vessel_open_1s.csv"


def copy(name: str, folder: Path, as_name: str | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    return Path(shutil.copyfile(DATASETS / name, folder / (as_name or name)))


def make_mixed(folder: Path) -> Path:
    """Good, truncated, corrupt, empty, non-log and hidden files (docs/BATCH.md, test of issue 6)."""
    copy(PASSING, folder)
    copy(CSV, folder / "sub")
    data = (DATASETS / OTHER).read_bytes()
    (folder / "truncated.mcap").write_bytes(data[: len(data) // 2])  # cut in half
    corrupt = bytearray((DATASETS / FAILING).read_bytes())
    mid = len(corrupt) // 2  # inside a data chunk: flip 64 bytes
    corrupt[mid:mid + 64] = bytes(b ^ 0xFF for b in corrupt[mid:mid + 64])
    (folder / "corrupt.mcap").write_bytes(bytes(corrupt))
    (folder / "empty.mcap").write_bytes(b"")
    (folder / "notalog.csv").write_text("hello,world\nthis is,not a log\n")
    (folder / "notes.txt").write_text("rig notes: not a log, ignored\n")
    copy(OTHER, folder / ".hidden")  # hidden folder: skipped
    return folder


def checksums(folder: Path) -> dict[str, str]:
    """sha256 of every file under ``folder`` (relative path -> hex)."""
    return {p.relative_to(folder).as_posix(): file_sha256(p) for p in sorted(folder.rglob("*")) if p.is_file()}


def strip_volatile(value: Any) -> Any:
    """``value`` without the documented volatile keys (runner.VOLATILE_KEYS), recursively."""
    if isinstance(value, dict):
        return {k: strip_volatile(v) for k, v in value.items() if k not in VOLATILE_KEYS}
    if isinstance(value, list):
        return [strip_volatile(v) for v in value]
    return value


_ISO = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(?:\.\d+)?Z?")


def normalized(path: Path) -> bytes:
    """A file's bytes for comparing two batches: JSON without volatile keys; junit.xml without its
    time/timestamp attributes; index.html without timestamps, reuse marks and the reused count."""
    if path.suffix == ".json":
        return json.dumps(strip_volatile(json.loads(path.read_text())), sort_keys=True).encode()
    if path.name == "junit.xml":
        return re.sub(rb' (time|timestamp)="[^"]*"', b"", path.read_bytes())
    if path.name == "index.html":
        text = _ISO.sub("T", path.read_text())
        text = text.replace(' <span class="muted">(reused)</span>', "")
        return re.sub(r"\d+ skipped", "N skipped", text).encode()
    return path.read_bytes()


def output_files(out: Path) -> list[str]:
    """Relative paths of the batch outputs (the lock file left out)."""
    return sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.name != ".lock")


def differences(a: Path, b: Path) -> list[str]:
    """Files that differ between two batch output folders (after :func:`normalized`), or exist in one only."""
    fa, fb = output_files(a), output_files(b)
    diff = [f"only in {a}: {f}" for f in sorted(set(fa) - set(fb))] + [f"only in {b}: {f}" for f in sorted(set(fb) - set(fa))]
    diff += [f for f in sorted(set(fa) & set(fb)) if normalized(a / f) != normalized(b / f)]
    return diff
