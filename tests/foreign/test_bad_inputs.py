"""Issue 10, "Why": every bad input named there, through the CLI, with its exit code and message."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.outputs import OutputLock

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
SOURCE = DATASETS / "chemo_sine_0p5hz_sensors.csv"


def _short_copy(dst: Path, seconds: float, edit=None) -> Path:
    """The first ``seconds`` of the shipped chemofluidic sensors CSV, rows optionally edited (csv text)."""
    lines = SOURCE.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    header = lines[len(head)]
    names = [f.split(" [")[0] for f in header.split(",")]
    rows = [ln.split(",") for ln in lines[len(head) + 1:] if float(ln.split(",", 1)[0]) < seconds]
    if edit is not None:
        edit(names, rows)
    dst.write_text("\n".join(head + [header] + [",".join(r) for r in rows]) + "\n")
    return dst


def _spike_and_negative(names, rows):
    a, b = names.index("pressure_a"), names.index("pressure_b")
    rows[3000][a] = "1e308"        # t = 3.000 s: an overflowed reading
    rows[4000][b] = "-254000.0"    # t = 4.000 s: a negative absolute pressure (-254 kPa)


@pytest.fixture(scope="module")
def spiked_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("spike")
    log = _short_copy(tmp / "spiked.csv", 6.0, _spike_and_negative)
    code = main(["run", str(log), "-o", str(tmp / "out"), "--no-report"])
    return code, json.loads((tmp / "out" / "summary.json").read_text())


def test_1e308_spike_is_flagged_and_its_criteria_skipped(spiked_run):
    code, summary = spiked_run
    flags = summary["metrics"]["plausibility"]
    assert "|value| > 1e+12" in flags["pressure_a"]["reason"] and flags["pressure_a"]["ranges"] == [[3.0, 3.0]]
    by_name = {c["name"]: c for c in summary["criteria"]}
    lag = by_name["observer_phase_delay/energy/a"]
    assert lag["passed"] is None and lag["implausible"] and "pressure_a" in lag["reason"]
    assert summary["metrics"]["peak_pressure"] < 3e6  # not 1e305 kPa: the spike is masked
    assert any("plausibility: channel 'pressure_a'" in w and "t = 3.000 s" in w for w in summary["warnings"])
    assert code == 4 and summary["verdict"] == "unchecked"


def test_negative_absolute_pressure_is_flagged(spiked_run):
    code, summary = spiked_run
    flag = summary["metrics"]["plausibility"]["pressure_b"]
    assert "absolute pressure <= 0 Pa" in flag["reason"] and flag["ranges"] == [[4.0, 4.0]]
    band_b = {c["name"]: c for c in summary["criteria"]}["observer_error_band/energy/b"]
    assert band_b["passed"] is None and "implausible input pressure_b" in band_b["reason"]


def test_empty_pressure_column_is_named_not_blamed_on_the_observer(tmp_path, capsys):
    def empty_a(names, rows):
        a = names.index("pressure_a")
        for r in rows:
            r[a] = ""

    log = _short_copy(tmp_path / "empty.csv", 4.0, empty_a)
    code = main(["run", str(log), "-o", str(tmp_path / "out"), "--no-report"])
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    band = {c["name"]: c for c in summary["criteria"]}["observer_error_band/energy/a"]
    assert band["passed"] is None and "never entered" not in band.get("reason", "")
    assert "pressure_a: no samples" in band["reason"]
    # chamber B is still audited (against truth/ of this emulated log; 4 s is short for convergence): whatever
    # it gives, the run is never a PASS with chamber A unchecked
    assert summary["verdict"] != "passed" and code == {"failed": 1, "unchecked": 4}[summary["verdict"]]
    assert "implausible input pressure_a: no samples" in capsys.readouterr().out


def test_output_path_that_is_a_file_fails_first(tmp_path, capsys):
    target = tmp_path / "out.txt"
    target.write_text("not a folder")
    # the log does not even exist: OUT is checked before anything is read
    assert main(["run", str(tmp_path / "missing.csv"), "-o", str(target)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: output folder {target}: is an existing file, not a folder; choose another -o"]
    assert main(["batch", str(DATASETS), "-o", str(target)]) == 2
    assert "is an existing file" in capsys.readouterr().err


def _read_only(folder: Path) -> None:
    """Make ``folder`` unwritable, for root too (root ignores mode bits: the immutable attribute stops it)."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return
    if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(folder)]).returncode != 0:
        pytest.skip("running as root on a file system without chattr +i: cannot make a read-only folder")


def test_read_only_output_folder(tmp_path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    _read_only(folder)
    try:
        assert main(["run", str(tmp_path / "missing.csv"), "-o", str(folder / "out")]) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert line in (f"error: output folder {folder / 'out'}: cannot write in {folder} ({why})"
                        for why in ("Permission denied", "Operation not permitted"))
        assert main(["batch", str(SOURCE), "-o", str(folder / "out")]) == 2
        assert f"cannot write in {folder}" in capsys.readouterr().err
    finally:
        if os.geteuid() == 0:
            subprocess.run(["chattr", "-i", str(folder)])
        folder.chmod(0o755)


def test_second_run_into_a_locked_folder_names_the_holder(tmp_path, capsys):
    out = tmp_path / "out"
    with OutputLock(out):
        assert main(["run", str(SOURCE), "-o", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"pid {os.getpid()}" in err and "another run or batch is writing into this folder" in err
        assert main(["batch", str(SOURCE), "-o", str(out)]) == 2
        assert f"pid {os.getpid()}" in capsys.readouterr().err
    assert not (out / "summary.json").exists()


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_exits_with_one_line_and_no_partial_files(tmp_path, sig, code):
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "run", str(SOURCE), "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / ".lock").exists() and time.monotonic() < deadline:  # the run has started (lock taken)
        time.sleep(0.05)
    time.sleep(1.0)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert err.strip().splitlines() == [f"interrupted by {sig.name}: stopped; nothing partial left in {out}"]
    assert sorted(p.name for p in out.iterdir()) == []  # no output, and the lock released with the process
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.run-")]


def test_batch_sigterm_exits_143_and_leaves_no_work_folders(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    for k in range(2):
        shutil.copy(SOURCE, logs / f"run{k}.csv")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "batch", str(logs), "-o", str(out), "--workers", "1",
                             "--progress", "none"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / ".tmp").exists() and time.monotonic() < deadline:  # a log is being processed
        time.sleep(0.05)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == f"interrupted by SIGTERM: stopped; nothing partial left in {out}"
    assert "Traceback" not in err
    assert not (out / ".tmp").exists() and not (out / "summary.json").exists() and not (out / "runs").exists()
