"""The layering of docs/ARCHITECTURE.md, enforced by import-linter (contract in pyproject.toml)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _lint_imports(cwd: Path, *args: str, pythonpath: Path | None = None) -> subprocess.CompletedProcess:
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or shutil.which("lint-imports")
    assert exe, "import-linter is in the test extra (requirements.lock)"
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    return subprocess.run([exe, "--no-cache", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_the_package_keeps_its_layers():
    run = _lint_imports(ROOT, pythonpath=ROOT)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert "1 kept, 0 broken" in run.stdout


def test_a_function_level_import_against_the_layers_is_caught(tmp_path):
    """The contract is not toothless: an import inside a function that goes up a layer breaks it."""
    pkg = tmp_path / "demo"
    (pkg / "low").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "high.py").write_text("from demo.low import thing\n")
    (pkg / "low" / "__init__.py").write_text(textwrap.dedent("""
        def thing():
            from demo.high import thing as up  # hidden inside a function
            return up
    """))
    (tmp_path / ".importlinter").write_text(textwrap.dedent("""
        [importlinter]
        root_package = demo

        [importlinter:contract:layers]
        name = demo layers
        type = layers
        layers =
            demo.high
            demo.low
    """))
    run = _lint_imports(tmp_path, "--config", str(tmp_path / ".importlinter"), pythonpath=tmp_path)
    assert run.returncode == 1 and "BROKEN" in run.stdout and "demo.low -> demo.high" in run.stdout, run.stdout
