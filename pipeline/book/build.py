"""``reproduce``: run the pipeline on the shipped datasets and write the dissertation figure book.

Steps (timed in :attr:`BookResult.timings`):

1. ``runs`` — :func:`pipeline.run.run_log` (with its per-log ``report.html``) on every dataset file the
   chosen families need (all of ``datasets/manifest.json`` by default) into ``OUT/runs/<stem>``; an
   experiment shipped as MCAP and CSV is run twice, into ``<stem>_mcap`` and ``<stem>_csv``.  A process
   pool of ``workers`` (spawned: no forked numba/pyarrow state); the same worker then draws the
   :mod:`pipeline.report.figures` the families show for that run (PNG, base64), so each run's
   ``derived.parquet`` is read once.
2. ``evaluate`` — :mod:`pipeline.book.evaluate` on the summaries.
3. ``pages`` — ``OUT/index.html`` and ``OUT/<family>.html`` (:mod:`pipeline.book.pages`), built in
   ``OUT/.tmp-*`` and renamed into place.

Pages are rendered in-process with matplotlib + jinja2, not through a notebook kernel per page: 23 pages
at ~3 s of kernel start each would take a third of the 3-minute budget on 2 cores.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import shutil
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.book.claims import Family, load_claims
from pipeline.book.evaluate import FamilyResult, evaluate_all
from pipeline.errors import BadInputError, PipelineError

__all__ = ["BookResult", "RunRecord", "reproduce", "MANIFEST_NAME"]

MANIFEST_NAME = "manifest.json"
#: Separates a run key from the family whose own run options made it (``<run>@<family>``).
VARIANT_MARK = "@"
#: run_log options of the book's runs.  The UKF is skipped: it is our baseline, the dissertation claims nothing
#: about it, and at ~5,000 samples/s it is ~1.7 s of each 10 s servo run (40 % of the book's run time without
#: reports); ``python -m pipeline run`` still runs it.  Pass ``run_options={}`` to keep it.
BOOK_RUN_OPTIONS: dict[str, Any] = {"ukf_max_samples": 0}
#: Progress callback: (stage, done, total, item) with stage "run" or "page".
Progress = Callable[[str, int, int, str], None]


@dataclass(frozen=True)
class FigureImage:
    """One embedded figure of a run: ``data_uri`` is a base64 PNG."""

    key: str
    title: str
    caption: str
    data_uri: str


@dataclass(frozen=True)
class RunRecord:
    """One ``run_log`` of the book.  ``status``: the run's exit status (0/1), None when it raised."""

    key: str
    experiment: str
    format: str
    source: Path
    outdir: Path
    status: int | None
    seconds: float
    error: str | None = None
    error_kind: str | None = None            # "bad input" / "internal"
    figures: tuple[FigureImage, ...] = ()
    figure_error: str | None = None

    @property
    def report(self) -> Path | None:
        """The per-log report.html, if the run wrote one."""
        path = self.outdir / "report.html"
        return path if path.is_file() else None

    @property
    def summary_path(self) -> Path | None:
        path = self.outdir / "summary.json"
        return path if path.is_file() else None


@dataclass
class BookResult:
    """What :func:`reproduce` wrote and found."""

    outdir: Path
    index: Path
    pages: dict[str, Path]
    families: tuple[FamilyResult, ...]
    runs: dict[str, RunRecord]
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def internal_errors(self) -> list[RunRecord]:
        """Runs that crashed with a bug (not bad input): the book is incomplete."""
        return [r for r in self.runs.values() if r.error_kind == "internal"]


# ------------------------------------------------------------------------------------------- inputs

@dataclass(frozen=True)
class _Job:
    key: str
    experiment: str
    format: str
    source: Path
    outdir: Path
    plots: tuple[str, ...]
    bytes: int
    options: tuple[tuple[str, Any], ...] = ()


def _manifest(datasets_dir: Path) -> dict[str, dict[str, Any]]:
    """experiment -> manifest entry; BadInputError for a missing folder, manifest or file."""
    if not datasets_dir.is_dir():
        raise BadInputError(f"datasets folder {datasets_dir}: no such folder")
    path = datasets_dir / MANIFEST_NAME
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise BadInputError(f"{path}: no such file (the datasets folder needs its manifest)") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadInputError(f"{path}: not a readable JSON manifest ({exc})") from exc
    entries = doc.get("datasets") if isinstance(doc, dict) else None
    if not isinstance(entries, list):
        raise BadInputError(f"{path}: no 'datasets' list")
    out: dict[str, dict[str, Any]] = {}
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict) or not isinstance(entry.get("experiment"), str) \
                or not isinstance(entry.get("files"), dict) or not entry["files"]:
            raise BadInputError(f"{path}: datasets[{i}] needs 'experiment' and 'files'")
        out[entry["experiment"]] = entry
    return out


def _jobs(manifest: dict[str, dict[str, Any]], datasets_dir: Path, runs_dir: Path, experiments: Iterable[str],
          plots: dict[str, tuple[str, ...]], options: Mapping[str, Any]) -> list[_Job]:
    jobs = []
    for experiment in experiments:
        files = manifest[experiment]["files"]
        for ext in sorted(files):
            name = files[ext].get("file") if isinstance(files[ext], dict) else None
            if not isinstance(name, str):
                raise BadInputError(f"{datasets_dir / MANIFEST_NAME}: {experiment}.files.{ext} has no 'file'")
            src = datasets_dir / name
            if not src.is_file():
                raise BadInputError(f"{src}: listed in {datasets_dir / MANIFEST_NAME} but missing")
            key = experiment if len(files) == 1 else f"{experiment}_{ext}"
            jobs.append(_Job(key, experiment, ext, src, runs_dir / key, plots.get(experiment, ()),
                             src.stat().st_size, tuple(sorted(options.items()))))
    return jobs


# ------------------------------------------------------------------------------------------- worker

def _figures(outdir: Path, summary: dict[str, Any], keys: Sequence[str]) -> tuple[FigureImage, ...]:
    """The :mod:`pipeline.report.figures` of one run whose keys the families show, as base64 PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pipeline.report.figures import load_derived, report_figures
    from pipeline.report.html import png_data_uri

    made = report_figures(summary, load_derived(outdir))
    out = []
    try:
        by_key = {f.key: f for f in made}
        for key in keys:
            if key in by_key:
                f = by_key[key]
                out.append(FigureImage(key, f.title, f.caption, png_data_uri(f.figure)))
    finally:
        for f in made:
            plt.close(f.figure)
    return tuple(out)


def _run_job(job: _Job) -> RunRecord:
    """run_log on one dataset file, then its figures; never raises (errors are recorded)."""
    from pipeline.run import run_log

    start = time.perf_counter()
    common = dict(key=job.key, experiment=job.experiment, format=job.format, source=job.source, outdir=job.outdir)
    try:
        result = run_log(job.source, job.outdir, **dict(job.options))
    except PipelineError as exc:
        return RunRecord(**common, status=None, seconds=time.perf_counter() - start, error=str(exc),
                         error_kind="bad input" if exc.exit_code == 2 else "internal")
    except Exception as exc:  # a bug in a stage: record it, keep building the rest of the book
        return RunRecord(**common, status=None, seconds=time.perf_counter() - start,
                         error=f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}", error_kind="internal")
    figures: tuple[FigureImage, ...] = ()
    figure_error = None
    if job.plots:
        try:
            figures = _figures(job.outdir, result.summary, job.plots)
        except Exception as exc:  # figures are for reading; the verdicts do not depend on them
            figure_error = f"{type(exc).__name__}: {exc}"
    return RunRecord(**common, status=result.status, seconds=time.perf_counter() - start, figures=figures,
                     figure_error=figure_error)


def _run_all(jobs: list[_Job], workers: int, progress: Progress | None) -> dict[str, RunRecord]:
    # largest files first: the pool finishes closer together
    ordered = sorted(jobs, key=lambda j: (-j.bytes, j.key))
    records: dict[str, RunRecord] = {}
    if workers <= 1 or len(ordered) <= 1:
        for i, job in enumerate(ordered, 1):
            records[job.key] = _run_job(job)
            if progress:
                progress("run", i, len(ordered), job.key)
        return records
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(ordered)), mp_context=ctx) as pool:
        futures = {pool.submit(_run_job, job): job for job in ordered}
        for i, fut in enumerate(as_completed(futures), 1):
            job = futures[fut]
            try:
                records[job.key] = fut.result()
            except Exception as exc:  # the worker process itself died
                records[job.key] = RunRecord(job.key, job.experiment, job.format, job.source, job.outdir, None, 0.0,
                                             error=f"worker failed: {type(exc).__name__}: {exc}",
                                             error_kind="internal")
            if progress:
                progress("run", i, len(ordered), job.key)
    return records


# ------------------------------------------------------------------------------------------- reproduce

def _select(families: Sequence[Family], chosen: Sequence[str] | None) -> list[Family]:
    if chosen is None:
        return list(families)
    ids = [f.id for f in families]
    unknown = [c for c in chosen if c not in ids]
    if unknown:
        raise BadInputError(f"unknown figure family {unknown}; choose from {ids}")
    wanted = set(chosen)
    return [f for f in families if f.id in wanted]


def _write_atomically(outdir: Path, files: dict[str, str]) -> dict[str, Path]:
    """Write every ``name -> text`` into ``outdir/.tmp-*`` first, then rename each into place."""
    outdir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=outdir))
    try:
        for name, text in files.items():
            (tmp / name).write_text(text, encoding="utf-8")
        written = {}
        # pages first, index last: a reader who sees the new index finds the new pages
        for name in sorted(files, key=lambda n: (n == "index.html", n)):
            os.replace(tmp / name, outdir / name)
            written[name] = outdir / name
        return written
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _variant_jobs(chosen: Sequence[Family], manifest: dict[str, dict[str, Any]], datasets_dir: Path, runs_dir: Path,
                  base: Mapping[str, Any]) -> list[_Job]:
    """The runs of the families with their own ``run_options`` (ours), keyed ``<run>@<family>``, no report."""
    jobs: list[_Job] = []
    for fam in chosen:
        if not fam.run_options:
            continue
        options = {**base, **dict(fam.run_options), "report": False}
        made = _jobs(manifest, datasets_dir, runs_dir, [e for e in fam.all_datasets if e in manifest], {}, options)
        jobs += [dataclasses.replace(j, key=f"{j.key}{VARIANT_MARK}{fam.id}",
                                     outdir=runs_dir / f"{j.key}{VARIANT_MARK}{fam.id}") for j in made]
    return jobs


def _ours_sections(chosen: Sequence[Family], summaries: dict[str, dict[str, Any]],
                   variants: dict[str, dict[str, dict[str, Any]]]) -> dict[str, str]:
    """Per-run tables of ours beside the dissertation's on the pages of the variant families."""
    from pipeline.book.ours import side_by_side_section

    return {f.id: side_by_side_section(f, summaries, variants.get(f.id, {})) for f in chosen if f.run_options}


def _steam_family(chosen: Sequence[Family], summaries: dict[str, dict[str, Any]],
                  records: dict[str, RunRecord]) -> dict[str, str]:
    """Family II-steam: both vessel models on its runs' inputs (:mod:`pipeline.book.steam`), into the summaries."""
    from pipeline.book.steam import FAMILY_ID, add_steam_metrics, steam_section

    family = next((f for f in chosen if f.id == FAMILY_ID), None)
    if family is None:
        return {}
    from pipeline.book.steam_reservoir import reservoir_log_near

    by_experiment = add_steam_metrics(summaries, records, family.all_datasets)
    reservoir = reservoir_log_near([Path(r.source) for r in records.values()])
    return {FAMILY_ID: steam_section(by_experiment, reservoir_source=reservoir)}


def reproduce(outdir: str | os.PathLike, datasets_dir: str | os.PathLike = Path("datasets"), *, workers: int = 2,
              families: Sequence[str] | None = None, progress: Progress | None = None,
              run_options: Mapping[str, Any] | None = None) -> BookResult:
    """Run the pipeline on the shipped datasets and write the figure book into ``outdir``.

    Args:
        outdir: book folder: ``index.html``, ``<family>.html``, ``runs/<stem>/`` (run outputs + report.html).
        datasets_dir: folder with the logs and ``manifest.json``.
        workers: process-pool size for the runs (1: in this process).
        families: family ids to build (e.g. ``["2-5", "3-11"]``); None builds every family and runs every
            dataset of the manifest.
        progress: called as ``progress(stage, done, total, item)`` after each run and page.
        run_options: extra :func:`pipeline.run.run_log` keywords (default :data:`BOOK_RUN_OPTIONS`: no UKF).

    Returns:
        :class:`BookResult` (verdicts, runs with their seconds and errors, stage timings [s]).

    Raises:
        BadInputError: missing datasets folder, manifest or listed file, or an unknown family id.
    """
    t0 = time.perf_counter()
    out = Path(outdir)
    src = Path(datasets_dir)
    if not isinstance(workers, int) or workers < 1:
        raise BadInputError(f"workers must be an int >= 1, got {workers!r}")
    claims = load_claims()
    chosen = _select(claims, families)
    manifest = _manifest(src)
    needed: dict[str, None] = {}
    for fam in chosen:
        needed.update(dict.fromkeys(fam.all_datasets))
    if families is None:
        needed.update(dict.fromkeys(manifest))
    absent = {e: f"{e} is not in {src / MANIFEST_NAME}" for e in needed if e not in manifest}
    experiments = [e for e in needed if e in manifest]
    plots: dict[str, tuple[str, ...]] = {}
    for fam in chosen:
        if fam.kind != "figure":
            continue
        for e in fam.datasets:
            plots[e] = tuple(dict.fromkeys(plots.get(e, ()) + fam.plots))
    base_options = BOOK_RUN_OPTIONS if run_options is None else run_options
    jobs = _jobs(manifest, src, out / "runs", experiments, plots, base_options)
    jobs += _variant_jobs(chosen, manifest, src, out / "runs", base_options)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}

    t = time.perf_counter()
    records = _run_all(jobs, workers, progress)
    timings["runs"] = time.perf_counter() - t

    t = time.perf_counter()
    summaries: dict[str, dict[str, Any]] = {}
    variants: dict[str, dict[str, dict[str, Any]]] = {}
    missing = dict(absent)
    for key in sorted(records):
        rec = records[key]
        if rec.summary_path is not None and rec.error is None:
            summary = json.loads(rec.summary_path.read_text(encoding="utf-8"))
            if VARIANT_MARK in key:
                variants.setdefault(key.split(VARIANT_MARK, 1)[1], {})[key] = summary
            else:
                summaries[key] = summary
        else:
            missing.setdefault(rec.experiment, f"the run of {rec.source.name} failed: "
                                               f"{(rec.error or 'no summary.json').splitlines()[0]}")
    extra_html = _steam_family(chosen, summaries, records)
    extra_html.update(_ours_sections(chosen, summaries, variants))
    results = evaluate_all(chosen, summaries, missing, variants)
    timings["evaluate"] = time.perf_counter() - t

    t = time.perf_counter()
    from pipeline.book.pages import page_name, render_book

    files = render_book(results, records, out, progress=progress, extra_html=extra_html)
    written = _write_atomically(out, files)
    timings["pages"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    pages = {r.family.id: written[page_name(r.family.id)] for r in results}
    return BookResult(outdir=out, index=written["index.html"], pages=pages, families=results, runs=records,
                      timings=timings)

