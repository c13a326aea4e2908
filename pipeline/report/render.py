"""Notebook templates executed with nbclient and exported to one self-contained HTML file.

A report is a parameterised notebook in the package's ``report/notebooks/`` folder (``run_report.ipynb`` for one
run; the figure book may use others).  :func:`render_notebook` injects the parameters as a code cell after the
cell tagged ``parameters`` (the papermill convention, so a template also runs by hand in Jupyter), executes the
notebook in a fresh kernel with :class:`nbclient.NotebookClient`, and exports it with nbconvert's
:class:`~nbconvert.HTMLExporter` with the input cells hidden, through our ``offline`` template
(``report/notebooks/templates/offline``: the stock lab template minus require.js, MathJax, mermaid and the widget
manager, which it would fetch from CDNs).  Figures are PNG outputs, which the exporter embeds as ``data:`` URIs,
so the page opens with no network.  The HTML is written atomically.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pipeline.report.errors import ReportError, TemplateNotFoundError

#: The per-run report template and the file it becomes.
RUN_TEMPLATE = "run_report.ipynb"
REPORT_NAME = "report.html"
#: nbconvert template folder (under notebooks_dir()/templates) that loads nothing from the network.
OFFLINE_TEMPLATE = "offline"
#: Environment variable naming another notebooks folder (same layout: run_report.ipynb, templates/offline).
NOTEBOOKS_ENV = "PIPELINE_NOTEBOOKS"
#: Id of the injected parameters cell (fixed, so that the same inputs give the same HTML).
INJECTED_CELL_ID = "injected-parameters"


def _package_root() -> Path:
    """The folder that holds the ``pipeline`` package."""
    return Path(__file__).resolve().parents[2]


def notebooks_dir() -> Path:
    """The folder holding the notebook templates: ``$PIPELINE_NOTEBOOKS`` or the package's own
    ``pipeline/report/notebooks/`` (package data: a built wheel carries it)."""
    env = os.environ.get(NOTEBOOKS_ENV)
    if env:
        return Path(env)
    return Path(__file__).resolve().parent / "notebooks"


def notebook_path(name: str) -> Path:
    """The template ``name`` in :func:`notebooks_dir`, or :class:`TemplateNotFoundError` saying where we looked."""
    path = notebooks_dir() / name
    if not path.is_file():
        raise TemplateNotFoundError(
            f"report template {path} not found: the package reads its notebook templates from "
            f"pipeline/report/notebooks/ (package data) or from ${NOTEBOOKS_ENV}")
    return path


def _parameters_source(parameters: Mapping[str, Any]) -> str:
    # each value goes through JSON, so any JSON-able value arrives exactly (no repr round-trip questions)
    lines = ["# Parameters injected by pipeline.report.render", "import json as _json"]
    for key, value in parameters.items():
        if not key.isidentifier():
            raise ReportError(f"report parameter name {key!r} is not a Python identifier")
        try:
            text = json.dumps(value, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ReportError(f"report parameter {key!r} is not JSON-able: {exc}") from exc
        lines.append(f"{key} = _json.loads({text!r})")
    return "\n".join(lines) + "\n"


def inject_parameters(nb: Any, parameters: Mapping[str, Any]) -> Any:
    """Insert the parameters cell after the cell tagged ``parameters`` (or first); returns ``nb`` (modified)."""
    import nbformat

    cell = nbformat.v4.new_code_cell(_parameters_source(parameters))
    cell["id"] = INJECTED_CELL_ID
    cell["metadata"]["tags"] = [INJECTED_CELL_ID]
    at = 0
    for i, c in enumerate(nb.cells):
        if "parameters" in c.get("metadata", {}).get("tags", []):
            at = i + 1
            break
    nb.cells.insert(at, cell)
    return nb


def _cell_error(exc: Exception) -> str:
    text = str(exc)
    # nbclient's CellExecutionError carries the whole traceback with ANSI colours: keep the last lines
    text = re.sub(r"\x1b\[[0-9;]*m", "", text)
    tail = [ln for ln in text.strip().splitlines() if ln.strip()][-3:]
    return " | ".join(tail)


def export_html(nb: Any, *, title: str | None = None) -> str:
    """The executed notebook as one HTML page (input hidden, nothing loaded from the network)."""
    from nbconvert import HTMLExporter

    if title:
        nb.metadata["title"] = title
    exporter = HTMLExporter(template_name=OFFLINE_TEMPLATE,
                            extra_template_basedirs=[str(notebooks_dir() / "templates")])
    exporter.exclude_input = True
    exporter.exclude_input_prompt = True
    exporter.exclude_output_prompt = True
    body, _ = exporter.from_notebook_node(nb)
    return body


#: Name of the kernel spec that :func:`_own_kernel_specs` writes.
KERNEL_NAME = "pipeline-python"


def _own_kernel_specs(folder: Path) -> Any:
    """A kernel-spec manager that knows one kernel: this very interpreter.

    Not the ``python3`` spec found on the Jupyter path: a lab machine often has a user-level
    ``python3`` (or conda) kernel spec pointing at another interpreter without our packages.
    """
    import sys

    from jupyter_client.kernelspec import KernelSpecManager

    spec_dir = folder / "kernels" / KERNEL_NAME
    spec_dir.mkdir(parents=True)
    (spec_dir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "pipeline report kernel", "language": "python"}), encoding="utf-8")
    return KernelSpecManager(kernel_dirs=[str(folder / "kernels")], ensure_native_kernel=False)


def render_notebook(template: Path, parameters: Mapping[str, Any], output_html: Path, *, timeout: float = 120,
                    title: str | None = None, cwd: Path | None = None) -> Path:
    """Execute ``template`` with ``parameters`` in a fresh kernel and write it as HTML to ``output_html``.

    Args:
        template: the notebook (``.ipynb``); it is only read.
        parameters: names -> JSON-able values, injected as a code cell after the ``parameters`` cell.
        output_html: the page to write (atomically: a temporary file beside it, then renamed).
        timeout: seconds any one cell may run.
        title: the page title (default: the template's name).
        cwd: the kernel's working directory (default: the output's folder).

    Returns:
        ``output_html``.

    Raises:
        ReportError: a cell raised (the message ends with the cell's error), the kernel died or timed out.
    """
    import nbformat
    from jupyter_client import KernelManager
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

    template = Path(template)
    output_html = Path(output_html)
    try:
        nb = nbformat.read(template, as_version=4)
    except (OSError, ValueError) as exc:
        raise ReportError(f"report template {template}: cannot be read ({exc})") from exc
    inject_parameters(nb, parameters)
    workdir = Path(cwd) if cwd is not None else output_html.parent
    # the kernel must not try to reach the network or a display; Agg-backed inline figures only
    env_patch = {"MPLBACKEND": "module://matplotlib_inline.backend_inline", "PYDEVD_DISABLE_FILE_VALIDATION": "1",
                 # the kernel imports the very pipeline package that renders (also when run from a source tree)
                 "PYTHONPATH": os.pathsep.join([str(_package_root())] + [p for p in
                                               os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    saved = {k: os.environ.get(k) for k in env_patch}
    os.environ.update(env_patch)
    # IPC sockets in a private folder: no TCP port (and no "running over TCP without encryption" warning),
    # nothing another user can connect to
    sockets = tempfile.mkdtemp(prefix="pipeline-kernel-")
    km = KernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=_own_kernel_specs(Path(sockets)),
                       transport="ipc", ip=os.path.join(sockets, "kernel"))
    client = NotebookClient(nb, km=km, timeout=timeout, record_timing=False,
                            resources={"metadata": {"path": str(workdir)}}, startup_timeout=60)
    try:
        client.execute()
    except CellExecutionError as exc:
        raise ReportError(f"report {output_html}: template {template.name} failed: {_cell_error(exc)}") from exc
    except (CellTimeoutError, DeadKernelError, TimeoutError, RuntimeError) as exc:
        raise ReportError(f"report {output_html}: kernel failed running {template.name}: {exc}") from exc
    finally:
        if km.has_kernel:
            km.shutdown_kernel(now=True)
        shutil.rmtree(sockets, ignore_errors=True)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    html = export_html(nb, title=title or template.stem)
    output_html.parent.mkdir(parents=True, exist_ok=True)
    tmp = output_html.with_name(f".{output_html.name}.{os.getpid()}-{time.monotonic_ns()}.tmp")
    try:
        tmp.write_text(html, encoding="utf-8")
        os.replace(tmp, output_html)
    finally:
        tmp.unlink(missing_ok=True)
    return output_html


def render_report(run_dir: Path, output_html: Path | None = None, *, timeout: float = 120) -> Path:
    """The per-run report: ``report/notebooks/run_report.ipynb`` over ``run_dir`` (summary.json + derived.parquet,
    or envelopes.parquet when a streamed run wrote it: :mod:`pipeline.report.envelopes`).

    Args:
        run_dir: a folder written by ``run`` (its ``summary.json`` and ``derived.parquet`` are read).
        output_html: where to write (default ``run_dir/report.html``).
        timeout: seconds any one cell may run.

    Returns:
        The path written.
    """
    run_dir = Path(run_dir)
    summary_path = run_dir / "summary.json"
    if not summary_path.is_file():
        raise ReportError(f"cannot render a report for {run_dir}: no summary.json there (is it a `run` output?)")
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise ReportError(f"{summary_path}: not valid JSON ({exc})") from exc
    exp = (summary.get("experiment") or {}).get("name") or summary.get("source", {}).get("name") or run_dir.name
    out = Path(output_html) if output_html is not None else run_dir / REPORT_NAME
    return render_notebook(notebook_path(RUN_TEMPLATE), {"run_dir": str(run_dir.resolve())}, out,
                           timeout=timeout, title=f"Validation report: {exp}", cwd=run_dir)


__all__ = ["REPORT_NAME", "RUN_TEMPLATE", "export_html", "inject_parameters", "notebook_path", "notebooks_dir",
           "render_notebook", "render_report"]
