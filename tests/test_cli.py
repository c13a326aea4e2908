"""The CLI: help for every command, the catalogue listing, exit codes."""

import subprocess
import sys

import pytest

from pipeline.cli import build_parser, main
from pipeline.errors import EXIT_BAD_INPUT


def _commands():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return list(sub.choices)


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for cmd in _commands():
        assert cmd in out


@pytest.mark.parametrize("cmd", _commands())
def test_every_command_has_help(cmd, capsys):
    with pytest.raises(SystemExit) as exc:
        main([cmd, "--help"])
    assert exc.value.code == 0
    assert "usage" in capsys.readouterr().out


def test_module_entry_point_runs():
    r = subprocess.run([sys.executable, "-m", "pipeline", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and "pipeline" in r.stdout


def test_unknown_experiment_is_bad_input(tmp_path, capsys):
    code = main(["simulate", "no_such_experiment", "-o", str(tmp_path)])
    assert code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "no_such_experiment" in err and err.count("\n") == 1


def test_no_command_prints_help(capsys):
    assert main([]) == EXIT_BAD_INPUT


def test_inspect_a_shipped_log(capsys):
    from pathlib import Path

    log = Path(__file__).resolve().parents[1] / "datasets" / "pneu_sine_2hz_sensors.mcap"
    assert main(["inspect", str(log)]) == 0
    out = capsys.readouterr().out
    assert "pressure_a" in out and "complete" in out


def test_inspect_bad_file_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "notes.mcap"
    bad.write_bytes(b"this is not an mcap file at all")
    assert main(["inspect", str(bad)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert str(bad) in err and err.count("\n") == 1


def test_inspect_empty_file(tmp_path, capsys):
    empty = tmp_path / "empty.csv"
    empty.write_bytes(b"")
    assert main(["inspect", str(empty)]) == EXIT_BAD_INPUT
    assert "empty" in capsys.readouterr().err


def test_bench_lists_areas(capsys):
    assert main(["bench", "--list"]) == 0
    assert "differentiate" in capsys.readouterr().out


def test_bench_unknown_area(capsys):
    assert main(["bench", "nope", "--workdir", "/tmp"]) == EXIT_BAD_INPUT


def test_run_and_identify_commands(tmp_path, capsys):
    """`identify` writes a parameter file that `run --params` reads; `run` exits 0/1 by its criteria."""
    import json
    from pathlib import Path

    from pipeline.physics.params import load_rig

    data = Path(__file__).resolve().parents[1] / "datasets"
    params = tmp_path / "identified.toml"
    assert main(["identify", str(data / "pneu_sine_2hz_sensors.mcap"), "-o", str(params)]) == 0
    rig = load_rig(params)
    # measured: Cd 0.6829 +/- 0.0021, B 43.06 N s/m, F_c 11.27 N (the emulated rig's Cd at 2 Hz is ~0.68)
    assert abs(rig.valve.discharge_coefficient - 0.683) < 0.01
    assert abs(rig.load.viscous_friction - 43.06) < 1.0 and abs(rig.load.coulomb_friction - 11.27) < 0.5
    out = tmp_path / "run"
    code = main(["run", str(data / "pneu_sine_2p5hz_observer.mcap"), "-o", str(out), "--params", str(params)])
    summary = json.loads((out / "summary.json").read_text())
    # measured: 4 passed, 1 failed (force-error observer, chamber b: -71.0 kPa against the +/-0.6 atm band)
    failed = [c["name"] for c in summary["criteria"] if c["status"] == "failed"]
    assert failed == ["observer_error_band/force_error/b"] and summary["status"] == 1 and code == 1
    assert (out / "derived.parquet").is_file() and (out / "derived.mcap").is_file()
    assert (out / "report.html").is_file() and summary["outputs"]["report"] == "report.html"
    text = capsys.readouterr().out
    assert "passed" in text and "failed" in text


def test_run_bad_input_exit_2(tmp_path, capsys):
    bad = tmp_path / "x.csv"
    bad.write_text("time [s],position [m]\n0,0.1\n0.001,abc\n")
    assert main(["run", str(bad), "-o", str(tmp_path / "out")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "line 3" in err and err.count("\n") == 1


def test_identify_wall_heat_writes_a_file_read_back(tmp_path, capsys):
    from pathlib import Path

    from pipeline.replay.identify_heat import read_wall_heat

    log = Path(__file__).parents[1] / "datasets" / "ch2_vessel_open_2s.mcap"
    out = tmp_path / "h.toml"
    assert main(["identify", str(log), "--wall-heat", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "NRMSE ours" in text and "eq. (44)" in text
    assert 0.1 < read_wall_heat(out).heat_transfer_coefficient < 10.0
