"""The built wheel carries the report templates: installed in a fresh venv, it renders a report outside the checkout.

The wheel is built from a copy of this tree (``uv build --wheel``; without uv ``pip wheel --no-deps``),
installed with ``--no-deps`` into a new venv whose dependencies come from requirements.lock (offline from
uv's cache, which installing the lock filled; online only if the cache lacks something), and run from a
folder outside the checkout with no PYTHONPATH.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DATASETS = ROOT / "datasets"
UV = shutil.which("uv")


def _run(cmd: list[str], cwd: Path, timeout: float = 600, check: bool = True) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PIPELINE_NOTEBOOKS")}
    done = subprocess.run(cmd, cwd=cwd, env=clean, capture_output=True, text=True, timeout=timeout)
    if check:
        assert done.returncode == 0, f"{cmd}: exit {done.returncode}\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
    return done


def _install(python: Path, *args: str, cwd: Path) -> None:
    if UV is None:
        _run([str(python), "-m", "pip", "install", "-q", *args], cwd=cwd)
        return
    offline = _run([UV, "pip", "install", "-q", "--offline", "--python", str(python), *args], cwd=cwd, check=False)
    if offline.returncode != 0:  # uv's cache does not hold everything (pip installed the lock): fetch
        _run([UV, "pip", "install", "-q", "--python", str(python), *args], cwd=cwd)


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory):
    work = tmp_path_factory.mktemp("wheel")
    source = work / "src"  # a copy of the tree: building writes build/ and *.egg-info, never into the checkout
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(".git", ".venv", "datasets", "reports", "build",
                                                                 "*.egg-info", "__pycache__", ".pytest_cache"))
    dist = work / "dist"
    if UV is not None:
        _run([UV, "build", "--wheel", "--out-dir", str(dist), str(source)], cwd=work)
    else:
        _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(dist), str(source)], cwd=work)
    wheels = list(dist.glob("rigaudit-*.whl"))
    assert len(wheels) == 1, wheels
    venv = work / "venv"
    if UV is not None:
        _run([UV, "venv", "-q", "--python", sys.executable, str(venv)], cwd=work)
    else:
        _run([sys.executable, "-m", "venv", str(venv)], cwd=work)
    python = venv / "bin" / "python"
    _install(python, "-r", str(ROOT / "requirements.lock"), cwd=work)
    _install(python, "--no-deps", str(wheels[0]), cwd=work)
    return wheels[0], python, work


def test_the_wheel_holds_the_templates(wheel_venv):
    wheel, _, _ = wheel_venv
    names = set(zipfile.ZipFile(wheel).namelist())
    for member in ("pipeline/report/notebooks/run_report.ipynb",
                   "pipeline/report/notebooks/templates/offline/index.html.j2",
                   "pipeline/report/notebooks/templates/offline/conf.json",
                   "pipeline/physics/rigs/festo_slt20.toml"):
        assert member in names, member
    assert not any(n.startswith(("tests/", "notebooks/", "datasets/")) for n in names)


def test_the_installed_wheel_renders_a_report_outside_the_checkout(wheel_venv, tmp_path):
    from pipeline.run import run_log

    _, python, work = wheel_venv
    run_dir = tmp_path / "run"
    run_log(DATASETS / "ch2_vessel_open_1s.mcap", run_dir, report=False, write_mcap=False)  # this tree, cached
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    probe = ("import json, pipeline, sys; from pipeline.report.render import notebooks_dir, render_report; "
             "out = render_report(sys.argv[1]); "
             "print(json.dumps({'package': pipeline.__file__, 'notebooks': str(notebooks_dir()), 'out': str(out)}))")
    done = _run([str(python), "-c", probe, str(run_dir)], cwd=outside)
    where = json.loads(done.stdout.strip().splitlines()[-1])
    site = str(python.parent.parent)
    assert where["package"].startswith(site) and where["notebooks"].startswith(site), where  # not the checkout
    html = Path(where["out"]).read_text(encoding="utf-8")
    assert html.count("data:image/png;base64,") >= 2 and "ch2_vessel_open_1s" in html
    # the console script of the wheel works from there too
    assert "usage" in _run([str(python.parent / "pipeline"), "--help"], cwd=outside).stdout.lower()
