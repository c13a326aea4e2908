"""pipeline.report.render: notebook execution, parameter injection, offline HTML export, errors."""

from __future__ import annotations

import html
import re
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

from pipeline.errors import EXIT_INTERNAL
from pipeline.report import ReportError, TemplateNotFoundError, notebook_path, render_notebook, render_report
from pipeline.report.render import OFFLINE_TEMPLATE, inject_parameters, notebooks_dir


def _notebook(path: Path, *cells) -> Path:
    nb = new_notebook(cells=list(cells))
    for i, c in enumerate(nb.cells):
        c["id"] = f"cell-{i}"
    nbformat.write(nb, path)
    return path


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """One small notebook with parameters and a figure, rendered twice."""
    d = tmp_path_factory.mktemp("render")
    tpl = _notebook(d / "t.ipynb",
                    new_markdown_cell("intro"),
                    new_code_cell("gain = 1.0\nlabel = 'x'", metadata={"tags": ["parameters"]}),
                    new_code_cell("import matplotlib.pyplot as plt\nfig, ax = plt.subplots()\n"
                                  "ax.plot([0, 1, 2], [0, gain, 0])\nplt.show()\n"
                                  "print(f'gain={gain!r} label={label!r} flags={flags!r} SECRET_SOURCE_LINE')"))
    params = {"gain": 2.5e-7, "label": "chamber \"A\" 'x'", "flags": [True, None, {"k": 1}]}
    a = render_notebook(tpl, params, d / "a.html", title="Test page")
    b = render_notebook(tpl, params, d / "b.html", title="Test page")
    return tpl, a.read_text(encoding="utf-8"), b.read_text(encoding="utf-8"), d


def test_parameters_arrive_exactly(rendered):
    _, page, _, _ = rendered
    text = html.unescape(page)  # the printed repr is HTML-escaped in the page
    assert "gain=2.5e-07 label='chamber \"A\" \\'x\\'' flags=[True, None, {'k': 1}] SECRET_SOURCE_LINE" in text


def test_input_hidden_figure_embedded_title(rendered):
    _, html, _, _ = rendered
    assert "SECRET_SOURCE_LINE" in html  # the output is there ...
    assert "plt.subplots()" not in html  # ... the input cell is not
    assert re.search(r'<img[^>]+src="data:image/png;base64,', html)
    assert "<title>Test page</title>" in html


def test_nothing_loaded_from_the_network(rendered):
    _, html, _, _ = rendered
    assert "<script src" not in html  # no require.js / MathJax / mermaid from a CDN
    assert not re.findall(r'(?:src|href)\s*=\s*"(?:https?:)?//', html)
    assert "cdnjs" not in html and "unpkg" not in html


def test_same_inputs_same_bytes(rendered):
    _, a, b, _ = rendered
    assert a == b


def test_template_not_modified(rendered):
    tpl, _, _, _ = rendered
    nb = nbformat.read(tpl, as_version=4)
    assert len(nb.cells) == 3 and "injected" not in tpl.read_text()


def test_failing_cell_names_template_and_error(tmp_path):
    tpl = _notebook(tmp_path / "bad.ipynb", new_code_cell("raise ValueError('chamber B channel missing')"))
    out = tmp_path / "bad.html"
    with pytest.raises(ReportError, match="bad.ipynb.*chamber B channel missing") as info:
        render_notebook(tpl, {}, out)
    assert info.value.exit_code == EXIT_INTERNAL
    assert not out.exists() and not list(tmp_path.glob(".*tmp"))  # nothing half-written


def test_bad_parameters(tmp_path):
    tpl = _notebook(tmp_path / "t.ipynb", new_code_cell("pass"))
    with pytest.raises(ReportError, match="identifier"):
        render_notebook(tpl, {"not a name": 1}, tmp_path / "x.html")
    with pytest.raises(ReportError, match="JSON"):
        render_notebook(tpl, {"x": float("nan")}, tmp_path / "x.html")


def test_missing_template_and_run_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("PIPELINE_NOTEBOOKS", str(tmp_path))
    with pytest.raises(TemplateNotFoundError, match="run_report.ipynb not found"):
        notebook_path("run_report.ipynb")
    with pytest.raises(ReportError, match="no summary.json"):
        render_report(tmp_path)


def test_injection_after_parameters_cell():
    nb = new_notebook(cells=[new_code_cell("a"), new_code_cell("x = 1", metadata={"tags": ["parameters"]}),
                             new_code_cell("b")])
    inject_parameters(nb, {"x": 2})
    assert [c.source.splitlines()[-1] for c in nb.cells] == ["a", "x = 1", 'x = _json.loads(\'2\')', "b"]


def test_shipped_templates_exist():
    assert (notebooks_dir() / "run_report.ipynb").is_file()
    assert (notebooks_dir() / "templates" / OFFLINE_TEMPLATE / "index.html.j2").is_file()


def test_kernel_is_this_interpreter_not_a_foreign_python3_spec(tmp_path, monkeypatch):
    """A user-level `python3` kernel spec pointing elsewhere (conda, system python) must not be used."""
    import json
    import sys

    foreign = tmp_path / "jupyter" / "kernels" / "python3"
    foreign.mkdir(parents=True)
    (foreign / "kernel.json").write_text(json.dumps({"argv": ["/bin/false", "{connection_file}"],
                                                     "display_name": "foreign", "language": "python"}))
    monkeypatch.setenv("JUPYTER_DATA_DIR", str(tmp_path / "jupyter"))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    tpl = _notebook(tmp_path / "t.ipynb", new_code_cell("import sys\nprint('EXE=' + sys.executable)"))
    page = render_notebook(tpl, {}, tmp_path / "t.html").read_text(encoding="utf-8")
    assert f"EXE={sys.executable}" in page
