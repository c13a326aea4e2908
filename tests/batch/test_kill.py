"""kill -9 in the middle of a batch, then a rerun: outputs identical to an uninterrupted batch.

The batch runs as ``python -m pipeline batch`` in its own process group (its workers with it);
once the first ``runs/<key>`` folder appears the whole group gets SIGKILL.  Reports are on here:
a killed batch must leave no half-written report.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from batch_helpers import FAILING, PASSING, checksums, copy, differences
from pipeline.batch import BatchOptions, run_batch
from pipeline.batch.incremental import FINGERPRINT_NAME

ROOT = Path(__file__).resolve().parents[2]


def _complete(run: Path) -> bool:
    return all((run / n).is_file() for n in ("summary.json", "report.html", "derived.parquet", FINGERPRINT_NAME))


def test_kill_then_rerun_matches_uninterrupted(tmp_path):
    root = tmp_path / "in"
    for name in (PASSING, FAILING):  # workers=1: the kill lands while the second log (and its report) runs
        copy(name, root)
    before = checksums(root)
    reference = tmp_path / "reference"
    ref = run_batch([root], reference, BatchOptions(workers=2, progress="none"))
    assert all(r["report"] for r in ref.summary["logs"])

    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "batch", str(root), "-o", str(out), "--workers", "1",
                             "--progress", "lines"], cwd=ROOT, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            runs = out / "runs"
            if runs.is_dir() and any(runs.iterdir()):
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the batch ended before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(30)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "summary.json").exists()  # killed before the end
    for run in (out / "runs").iterdir():  # whatever is in runs/ is complete, never half-written
        assert _complete(run), sorted(p.name for p in run.iterdir())

    rerun = run_batch([root], out, BatchOptions(workers=2, progress="none"))
    assert rerun.status == ref.status == 1
    assert any(r["reused"] for r in rerun.summary["logs"])  # the folders finished before the kill were kept
    assert not (out / ".tmp").exists()
    assert differences(reference, out) == []  # every file, byte for byte but the volatile keys
    assert checksums(root) == before
