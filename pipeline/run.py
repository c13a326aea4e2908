"""``python -m pipeline run LOG -o OUT``: ingest -> :func:`pipeline.analyse.analyse` -> :func:`write_outputs`.

:func:`run_log` is the library entry point the CLI wraps: it reads the log
(:func:`pipeline.ingest.read_log`; the input file is only read), loads the rig,
runs the in-memory audit (:func:`pipeline.analyse.analyse`: condition, observe,
replay, tracking, criteria; docs/ARCHITECTURE.md) and writes its outputs
(:func:`write_outputs`) into a temporary folder next to ``OUT``, moved in file
by file (each rename atomic, ``summary.json`` last, so a complete summary means
complete outputs):

- ``summary.json``: versioned schema, ``docs/SUMMARY_SCHEMA.md``
  (:mod:`pipeline.summary_schema` checks it before it is written);
- ``derived.parquet``: the conditioned log (every channel on the uniform
  grid) plus ``observer/*`` and ``replay/*``, column ``time`` [s]; the
  computed channels at derived.mcap's decimals (:func:`write_derived_parquet`);
- ``derived.mcap``: the derived channels only (``condition/``,
  ``observer/``, ``replay/``) as JSON-schema topics ``/derived/<channel>``,
  to open in Foxglove beside the original log (whose topics are
  ``/<channel>``);
- ``report.html`` (:func:`pipeline.report.render_report`).

Options: :class:`pipeline.options.RunOptions` (``run_log(path, out, options)``
or ``run_log(path, out, name=value, ...)``).

Exit status (``RunResult.status``): 0 every evaluated criterion passed, 1 one
failed; bad input raises a :class:`pipeline.errors.PipelineError` (exit 2).

The derived MCAP is written by :func:`pipeline.logformat.derived.write_derived_mcap`
(native v2 layout under ``/derived``, message indexes, zstd).
"""

from __future__ import annotations

import os
import secrets
import shutil
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline import __version__
from pipeline.analyse import Analysis, analyse, condition_log, cpu_timings, load_rig_for, read_input, rig_info_for
from pipeline.errors import BadInputError
from pipeline.log import CHANNELS, Log
from pipeline.options import RunOptions
from pipeline.outputs import guarded_output, install_outputs
from pipeline.physics.params import ChemofluidicRig, PneumaticRig, load_rig
from pipeline.report.envelopes import ENVELOPES_NAME  # written by the streaming run (its figure envelopes)
from pipeline.summary_schema import SCHEMA_VERSION, SUMMARY_KEYS, validate_summary
from pipeline.summary_schema import clean_json as _clean

SUMMARY_NAME = "summary.json"
PARQUET_NAME = "derived.parquet"
MCAP_NAME = "derived.mcap"
REPORT_NAME = "report.html"
#: Every file a run may write into OUT (a rerun removes those it does not rewrite).
RUN_OUTPUTS = (SUMMARY_NAME, PARQUET_NAME, MCAP_NAME, REPORT_NAME, ENVELOPES_NAME)
#: Channel groups written to the derived MCAP.
DERIVED_GROUPS = ("condition", "observer", "replay")


@dataclass
class RunResult:
    """``status`` (0 pass, 1 a criterion failed), the ``summary`` dict as written, and the output ``paths``."""

    status: int
    summary: dict[str, Any]
    paths: dict[str, Path] = field(default_factory=dict)
    #: wall seconds of the HTML report (kernel start included); None without a report.  Not in summary.json,
    #: which the report itself displays and which must not change when the report is re-rendered.
    report_seconds: float | None = None


# ------------------------------------------------------------------------------------------- parquet

def write_derived_parquet(frame: pd.DataFrame, path: str | os.PathLike, metadata: dict[str, str],
                          groups: tuple[str, ...] = DERIVED_GROUPS) -> Path:
    """``frame`` (index = time [s]) as Parquet with a ``time`` column; units and ``metadata`` in the schema metadata.

    :func:`pipeline.logformat.derived.derived_parquet_table` (the ``groups`` columns at derived.mcap's
    decimals), :data:`~pipeline.logformat.derived.PARQUET_OPTIONS`, row groups of
    :data:`~pipeline.logformat.derived.PARQUET_ROW_GROUP_ROWS` (the streaming writer's, same bytes).
    """
    import pyarrow.parquet as pq

    from pipeline.logformat import atomic_output
    from pipeline.logformat.derived import PARQUET_OPTIONS, PARQUET_ROW_GROUP_ROWS, derived_parquet_table

    table = derived_parquet_table(frame, metadata, groups)
    with atomic_output(path) as stream:
        pq.write_table(table, stream, row_group_size=PARQUET_ROW_GROUP_ROWS, **PARQUET_OPTIONS)
    return Path(path)


# ------------------------------------------------------------------------------------------- outputs

def _write_data_files(analysis: Analysis, tmp: Path, tag: dict[str, str], timings: dict[str, float]) -> None:
    """derived.parquet and derived.mcap into ``tmp``, at the same time (pyarrow, zstd and the record kernel
    release the GIL)."""
    from concurrent.futures import ThreadPoolExecutor

    frame = analysis.frame()

    def parquet_job() -> float:
        start = _time.perf_counter()
        write_derived_parquet(frame, tmp / PARQUET_NAME, tag)
        return _time.perf_counter() - start

    with ThreadPoolExecutor(max_workers=1) as pool:
        job = pool.submit(parquet_job)
        if analysis.options.write_mcap:
            start = _time.perf_counter()
            mcap_cols = {c: frame[c].to_numpy(dtype=float) for c in frame.columns
                         if c.split("/", 1)[0] in DERIVED_GROUPS}
            from pipeline.logformat.derived import DERIVED_ZSTD_LEVEL, write_derived_mcap

            write_derived_mcap(mcap_cols, analysis.log.time, tmp / MCAP_NAME,
                               {**tag, "rig": analysis.rig.name, "source_file": analysis.source.name},
                               level=DERIVED_ZSTD_LEVEL)
            timings["write_mcap"] = _time.perf_counter() - start
        timings["write_parquet"] = job.result()


def write_outputs(analysis: Analysis, outdir: str | os.PathLike,
                  timings: dict[str, float] | None = None) -> RunResult:
    """Write ``analysis`` into ``outdir`` (module docstring): temporary folder, then file by file, summary last."""
    opts = analysis.options
    timings = dict(analysis.timings if timings is None else timings)
    timings["cpu"] = dict(cpu_timings(timings))  # a copy: the analysis keeps its own
    out = Path(outdir)
    md = analysis.log.metadata
    tag = {"schema_version": SCHEMA_VERSION, "software_version": __version__,
           "source_sha256": str(md.get("sha256")), "experiment": str(md.get("experiment"))}
    outputs = {"summary": SUMMARY_NAME, "derived_parquet": PARQUET_NAME,
               "derived_mcap": MCAP_NAME if opts.write_mcap else None, "report": REPORT_NAME if opts.report else None}
    out.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.run-{os.getpid()}-{secrets.token_hex(4)}"
    tmp.mkdir()
    paths: dict[str, Path] = {}
    try:
        start, start_cpu = _time.perf_counter(), _time.process_time()
        _write_data_files(analysis, tmp, tag, timings)
        timings["write_outputs"] = _time.perf_counter() - start
        # both writers' threads together: their CPU seconds are not split per file (they overlap)
        timings["cpu"]["write_outputs"] = _time.process_time() - start_cpu
        from pipeline.logformat import write_json_atomic

        summary = _clean(analysis.summary(outputs, dict(timings)))
        validate_summary(summary)
        write_json_atomic(summary, tmp / SUMMARY_NAME)
        report_seconds = None
        if opts.report:
            from pipeline.report import render_report

            start = _time.perf_counter()
            render_report(tmp, tmp / REPORT_NAME)
            report_seconds = _time.perf_counter() - start
        names = ([PARQUET_NAME] + ([MCAP_NAME] if opts.write_mcap else []) + ([REPORT_NAME] if opts.report else [])
                 + [SUMMARY_NAME])
        paths.update(install_outputs(tmp, out, names, RUN_OUTPUTS, SUMMARY_NAME))  # stale outputs removed
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return RunResult(analysis.status, summary, paths, report_seconds)


# ------------------------------------------------------------------------------------------- run_log

@guarded_output("outdir")  # OUT checked and locked before any work (pipeline/outputs.py)
def run_log(path: str | os.PathLike, outdir: str | os.PathLike, options: RunOptions | None = None,
            **overrides: Any) -> RunResult:
    """Audit one log end to end and write ``outdir/summary.json``, ``derived.parquet``, ``derived.mcap``, ``report.html``.

    Args:
        path: the log (any format the ingest stage reads).
        outdir: output folder (created; files in it are replaced, nothing else is touched).
        options: :class:`~pipeline.options.RunOptions` (its docstring lists every option).
        **overrides: options by name (``params=...``, ``report=False``, ...), replacing those of ``options``.

    Returns:
        :class:`RunResult`.

    Raises:
        PipelineError subclasses on bad input (missing file, unreadable log, bad parameter or
        criteria file, bad option).
    """
    opts = RunOptions.from_kwargs(options, **overrides)
    opts.check()
    from pipeline.criteria import load_criteria

    load_criteria(opts.criteria)  # a bad criteria file fails before the log is read
    timings: dict[str, Any] = {}
    start, start_cpu = _time.perf_counter(), _time.process_time()
    src = Path(path)
    if opts.chunk_seconds is not None:
        from pipeline.chunked import analyse_chunked
        from pipeline.streaming.reader import NotStreamable
        from pipeline.streaming.run import stream_run

        try:  # bounded memory, window by window (pipeline/streaming/); else whole-log with the reason
            names = {"summary": SUMMARY_NAME, "parquet": PARQUET_NAME, "mcap": MCAP_NAME, "report": REPORT_NAME,
                     "known": RUN_OUTPUTS, "groups": DERIVED_GROUPS}
            return RunResult(*stream_run(src, outdir, opts, names))
        except NotStreamable as exc:
            fallback = (f"streaming: not used ({exc}); the log was read whole and only the derivatives and "
                        "observers ran in chunks, so peak memory grows with the log")
        analysis = analyse_chunked(src, opts, timings)
        analysis.warnings.append(fallback)
    else:
        raw = read_input(src, opts.config)
        timings["ingest"] = _time.perf_counter() - start
        cpu_timings(timings)["ingest"] = _time.process_time() - start_cpu
        rig, rig_info = load_rig_for(raw, opts.params)
        analysis = analyse(raw, rig, opts, rig_info=rig_info, source=src, timings=timings)
        del raw
    return write_outputs(analysis, outdir)


__all__ = ["RunResult", "RunOptions", "Analysis", "SCHEMA_VERSION", "SUMMARY_KEYS", "run_log", "analyse",
           "write_outputs", "read_input", "condition_log", "load_rig_for", "validate_summary",
           "write_derived_parquet"]
