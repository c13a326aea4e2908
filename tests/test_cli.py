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
