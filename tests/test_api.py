"""The notebook API (pipeline.open): its doctests on the shipped example, a cheap `import pipeline`, the tutorial."""

from __future__ import annotations

import doctest
import subprocess
import sys
from pathlib import Path

import pytest

import pipeline
import pipeline.api
import pipeline.kinds

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("module", [pipeline.api, pipeline.kinds], ids=lambda m: m.__name__)
def test_doctests(module):
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 1 and result.failed == 0, result


def test_import_pipeline_stays_cheap():
    """`import pipeline` loads no stage: numba, scipy, pandas and matplotlib come with the first pipeline.open."""
    code = ("import sys, pipeline; heavy = [m for m in ('numba', 'scipy', 'pandas', 'matplotlib', 'pipeline.api') "
            "if m in sys.modules]; print(heavy); assert callable(pipeline.open) and 'pipeline.api' in sys.modules")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_estimates_are_frames_on_the_log_time():
    log = pipeline.open(pipeline.example_path())
    est = log.observe()
    assert list(est.columns) == [f"{o}/pressure_{c}" for o in ("energy", "force_error", "ukf") for c in "ab"]
    assert est.index.equals(log.condition().data.index)
    with pytest.raises(AttributeError):
        pipeline.no_such_thing  # noqa: B018


def test_tutorial_notebook_runs(tmp_path):
    """notebooks/tutorial.ipynb executed top to bottom in a fresh kernel (nbclient), as a reader would."""
    from pipeline.report.render import render_notebook

    out = render_notebook(ROOT / "notebooks" / "tutorial.ipynb", {"path": None}, tmp_path / "tutorial.html",
                          timeout=600)
    html = Path(out).read_text(encoding="utf-8")
    assert "pneumatic_servo" in html and "pressure_energy" in html and "data:image/png;base64," in html
