"""The sensitivity table: every book claim with each emulator effect alone and each effect removed.

For every family asked for, each of its experiments is re-simulated under a set of *configurations* of
the truth plant's effects (the named effects of ``pipeline/emulate/effect_sources.toml``):

- ``all``: every effect on (the shipped datasets, byte for byte: the same writer),
- ``none``: every effect off (the nominal plant),
- ``only:<effect>``: that effect alone on the nominal plant,
- ``without:<effect>``: every effect but that one,
- ``low:<effect>`` / ``high:<effect>`` (``--ranges``): all on, that effect's switch sizes at the ends of
  their plausible range (only effects whose switches have a range).

Each (experiment, configuration) is written as the shipped MCAP, run through :func:`pipeline.run.run_log`
(the book's options: no UKF, no report) and its ``summary.json`` cached under ``cache/<experiment>/``
by a hash of the experiment, the effects and the software version; the family's claims are then
evaluated per configuration by :mod:`pipeline.book.evaluate`, the same code as the book.  Only the
MCAP twin is run (the book also runs the CSV twins of three experiments; they give the same summaries).
A family with its own ``run_options`` (ours, e.g. III-ours) is scored on runs made with the book's options
plus its own, as the book scores it: one simulation per (experiment, configuration), then one ``run_log``
per set of options asked for (the default families' and the option families'), each cached under a key
that also holds the options and a hash of the packaged identified-model files those runs read.
The sensors/observer pair verdicts (Figs. 3-8 .. 3-10, 4-3 .. 4-6) are computed from the two runs of the
same configuration (:func:`add_pair_metrics`).

Attribution ("which effect causes each remaining difference"): for a claim that fails with every
effect on, the effects whose removal alone makes it hold, the effects that alone make the nominal plant
fail it, and the effect whose removal moves its value furthest toward the limit
(:func:`attribute`).  Family II-steam is not in the table (its numbers are not from ``run``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.book.build import BOOK_RUN_OPTIONS
from pipeline.book.claims import Family, load_claims
from pipeline.book.evaluate import FamilyResult, _excess, evaluate_all
from pipeline.errors import BadInputError

__all__ = ["Configuration", "configurations", "SensitivityResult", "Attribution", "run_sensitivity",
           "attribute", "add_pair_metrics", "KINDS", "EXCLUDED_FAMILIES"]

#: Configuration kinds, in table order.
KINDS = ("all", "none", "only", "without", "low", "high")
#: Families whose numbers do not come from ``run`` (not in the table).
EXCLUDED_FAMILIES = ("II-steam",)
Progress = Callable[[int, int, str, bool], None]
#: Run order of the configuration kinds.
_PRIORITY = {"all": 0, "none": 1, "without": 2, "only": 3, "low": 4, "high": 4}


@dataclass(frozen=True)
class Configuration:
    """One setting of a plant's effects.  ``effect`` is the effect's name (None for all / none)."""

    kind: str
    effect: str | None
    label: str
    values: tuple[tuple[str, float], ...]   # dataclass fields changed from the all-on default

    @property
    def name(self) -> str:
        return self.kind if self.effect is None else f"{self.kind}:{self.effect}"

    def effects(self, cls: type) -> Any:
        """The effects dataclass instance of this configuration."""
        return dataclasses.replace(cls(), **dict(self.values))


def configurations(cls: type, kinds: Sequence[str] = ("all", "none", "only", "without"),
                   effects: Sequence[str] | None = None) -> tuple[Configuration, ...]:
    """The configurations of the effects dataclass ``cls`` (see the module docstring).

    Args:
        kinds: which of :data:`KINDS`; ``low``/``high`` only for effects whose switches have a range.
        effects: effect names to vary (default: every effect of ``cls`` in the effects file).
    """
    from pipeline.emulate.effect_sources import effects_for

    unknown = set(kinds) - set(KINDS)
    if unknown:
        raise BadInputError(f"unknown configuration kinds {sorted(unknown)}; choose from {KINDS}")
    all_effects = effects_for(cls)
    names = [e.name for e in all_effects]
    if effects is not None:
        bad = [e for e in effects if e not in names]
        if bad:
            raise BadInputError(f"unknown effects {bad} for {cls.__name__}; choose from {names}")
    chosen = [e for e in all_effects if effects is None or e.name in effects]
    off = {s: 0.0 for s in cls.SWITCHES}  # type: ignore[attr-defined]
    out: list[Configuration] = []
    if "all" in kinds:
        out.append(Configuration("all", None, "all effects on", ()))
    if "none" in kinds:
        out.append(Configuration("none", None, "no effect (nominal plant)", tuple(sorted(off.items()))))
    for kind in ("only", "without", "low", "high"):
        if kind not in kinds:
            continue
        for e in chosen:
            if kind == "only":
                values = {k: v for k, v in off.items() if k not in e.switches}
                label = f"{e.label} alone"
            elif kind == "without":
                values = {s: 0.0 for s in e.switches}
                label = f"all but {e.label}"
            else:
                ranged = [e.size(s) for s in e.switches if e.size(s).range is not None]
                if not ranged:
                    continue
                end = 0 if kind == "low" else 1
                values = {s.name: s.range[end] for s in ranged}  # type: ignore[index]
                label = f"{e.label} at the {kind} end of its range (" + ", ".join(
                    f"{k} {v:g}" for k, v in values.items()) + ")"
            out.append(Configuration(kind, e.name, label, tuple(sorted(values.items()))))
    return tuple(out)


# ------------------------------------------------------------------------------------------- runs

#: A family's extra run_log options, as sorted (name, value) pairs; () = the book's options alone.
RunOptionItems = tuple[tuple[str, Any], ...]
#: Record key: (experiment, configuration name, extra run options).
RecordKey = tuple[str, str, RunOptionItems]


@dataclass(frozen=True)
class _Run:
    """One ``run_log`` of a simulated configuration: the book's options plus ``options``, cached in ``cache_file``."""

    options: RunOptionItems
    cache_file: Path


@dataclass(frozen=True)
class _Job:
    """One simulation of an experiment under a configuration and the runs of it that are asked for."""

    experiment: str
    configuration: Configuration
    effects_json: str
    runs: tuple[_Run, ...]

    def key(self, run: _Run) -> RecordKey:
        return (self.experiment, self.configuration.name, run.options)


def _identified_models_digest() -> str:
    """sha256 of the packaged identified-model files (valve, valve + chamber, wall heat) that ``run`` reads."""
    import pipeline.observe
    import pipeline.replay

    digest = hashlib.sha256()
    for folder in (Path(pipeline.observe.__file__).parent, Path(pipeline.replay.__file__).parent):
        for path in sorted(folder.glob("*.toml")):
            digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _cache_key(experiment: str, effects_json: str, options: RunOptionItems = ()) -> str:
    """The cache key of one run.  Without ``options`` it is the key the table has always used (existing caches
    stay valid); with a family's options it also holds them and the identified models' digest, since those
    runs feed the observers the packaged identified models."""
    from pipeline import __version__

    payload: dict[str, Any] = {"experiment": experiment, "effects": effects_json, "version": __version__,
                               "run_options": sorted(BOOK_RUN_OPTIONS.items())}
    if options:
        payload["family_run_options"] = [list(kv) for kv in options]
        payload["identified_models"] = _identified_models_digest()
    text = json.dumps(payload, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _run_job(job: _Job) -> list[dict[str, Any]]:
    """Simulate one configuration of one experiment once, then run it with each of ``job.runs``' options; the
    cache records (also written), in the order of ``job.runs``."""
    from pipeline.emulate.catalogue import effects_class, find
    from pipeline.emulate.datasets import write_experiment
    from pipeline.logformat import write_json_atomic
    from pipeline.run import run_log

    start = time.perf_counter()
    exp = find(job.experiment)
    effects = job.configuration.effects(effects_class(exp))
    tmp = Path(tempfile.mkdtemp(prefix=f".run-{exp.name}-", dir=job.runs[0].cache_file.parent))
    records = []
    try:
        _, files = write_experiment(exp, tmp, effects, formats=("mcap",))
        simulated = time.perf_counter() - start
        for i, run in enumerate(job.runs):
            t = time.perf_counter()
            out = tmp / f"out{i}"
            result = run_log(tmp / files["mcap"]["file"], out, report=False, **{**BOOK_RUN_OPTIONS, **dict(run.options)})
            summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
            ran = time.perf_counter() - t
            # total = this run's share: the simulation once per job, counted on its first run
            record = {"experiment": exp.name, "configuration": job.configuration.name,
                      "effects": json.loads(job.effects_json), "sha256": files["mcap"]["sha256"],
                      "status": result.status,
                      "seconds": {"simulate": round(simulated, 2) if i == 0 else 0.0, "run": round(ran, 2),
                                  "total": round(ran + (simulated if i == 0 else 0.0), 2)},
                      "summary": summary}
            if run.options:   # default records keep their fields
                record["run_options"] = dict(run.options)
            write_json_atomic(record, run.cache_file)
            records.append(record)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return records


def _run_jobs(jobs: list[_Job], workers: int, progress: Progress | None,
              run_missing: bool = True) -> dict[RecordKey, dict[str, Any]]:
    """Every run of ``jobs`` from the cache, the missing ones simulated (once per job) and run."""
    records: dict[RecordKey, dict[str, Any]] = {}
    todo: list[_Job] = []
    total = sum(len(job.runs) for job in jobs)
    for job in jobs:
        for run in job.runs:
            if run.cache_file.is_file():
                records[job.key(run)] = json.loads(run.cache_file.read_text(encoding="utf-8"))
        missing = tuple(r for r in job.runs if job.key(r) not in records)
        if missing:   # only the runs not cached; the simulation is shared by them
            todo.append(dataclasses.replace(job, runs=missing))
    if not run_missing:
        todo = []
    done = len(records)
    if progress:
        for job in jobs:
            for run in job.runs:
                if job.key(run) in records:
                    progress(done, total, _item(job, run), True)
    # all / none / removals first, family by family and configuration by configuration (the order the jobs
    # came in): a table cut short by the time budget still has whole configurations, every family's removals
    # first, which attribute the differences
    order = {id(job): i for i, job in enumerate(todo)}
    todo.sort(key=lambda j: (_PRIORITY.get(j.configuration.kind, 9), order[id(j)]))

    def finished(job: _Job, made: list[dict[str, Any]]) -> None:
        nonlocal done
        for run, record in zip(job.runs, made):
            records[job.key(run)] = record
            done += 1
            if progress:
                progress(done, total, _item(job, run), False)

    if workers <= 1 or len(todo) <= 1:
        for job in todo:
            finished(job, _run_job(job))
        return records
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx) as pool:
        futures = {pool.submit(_run_job, job): job for job in todo}
        for fut in as_completed(futures):
            finished(futures[fut], fut.result())
    return records


def _item(job: _Job, run: _Run) -> str:
    """Progress text of one run: experiment, configuration and the extra options, if any."""
    extra = " [" + ", ".join(f"{k}={v}" for k, v in run.options) + "]" if run.options else ""
    return f"{job.experiment} {job.configuration.name}{extra}"


# ------------------------------------------------------------------------------------------- results

@dataclass(frozen=True)
class Attribution:
    """Which effects a claim that fails with every effect on depends on."""

    claim: str                        # claim key <family>/<id>
    status_all: str
    status_none: str | None
    removal_fixes: tuple[str, ...] | None   # effects whose removal alone makes the claim hold (None: none run)
    alone_breaks: tuple[str, ...] | None    # effects that alone make the nominal plant fail it (None: none run)
    largest_shift: str | None         # the effect whose removal moves the value furthest toward holding
    shift: float | None               # that move (SI, in the claim's unit; positive = toward holding)


@dataclass
class SensitivityResult:
    """The table: per family, configurations x claims, and the attributions."""

    families: tuple[Family, ...]
    configurations: dict[str, tuple[Configuration, ...]]          # family id -> configurations
    results: dict[str, dict[str, FamilyResult]]                   # family id -> configuration name -> result
    attributions: dict[str, tuple[Attribution, ...]]              # family id -> failing-claim attributions
    labels: dict[str, dict[str, str]]                             # family id -> effect name -> label
    runs: int = 0
    cached: int = 0
    seconds: float = 0.0
    run_seconds: dict[str, float] = field(default_factory=dict)   # "<experiment> <configuration>" -> seconds
    missing: dict[str, tuple[str, ...]] = field(default_factory=dict)  # family id -> configurations not run


def add_pair_metrics(summaries: dict[str, dict[str, Any]]) -> None:
    """``metrics.pair`` of every sensors/observer pair in ``summaries`` (experiment -> summary), in place.

    Each configuration's runs are simulated and run one at a time, so ``run`` finds no partner log next to
    them; the pair verdict is the same function of the two runs' tracking metrics
    (:func:`pipeline.replay.tracking.compare_pair`, what ``run`` calls on the partner's tracking).
    """
    from pipeline.replay.tracking import compare_pair, partner_experiment

    for name, summary in summaries.items():
        other = partner_experiment(name)
        if other not in summaries:
            continue
        mine = (summary.get("metrics") or {}).get("tracking")
        theirs = (summaries[other].get("metrics") or {}).get("tracking")
        if not mine or not theirs:
            continue
        sens, obs = (mine, theirs) if name.endswith("_sensors") else (theirs, mine)
        pair = compare_pair(sens, obs)
        pair.update(partner_experiment=other, computed_by="pipeline.book.sensitivity.add_pair_metrics")
        summary.setdefault("metrics", {})["pair"] = pair


def _claim_excess(result: FamilyResult, claim_id: str) -> float | None:
    """The worst run's excess (positive: fails by that much), None when nothing was measured."""
    for c in result.claims:
        if c.claim.id == claim_id:
            values = [_excess(c.claim, m) for m in c.measurements if m.status != "not measured"]
            finite = [v for v in values if math.isfinite(v)]
            if not values:
                return None
            return max(finite) if len(finite) == len(values) else math.inf
    return None


def _status(result: FamilyResult, claim_id: str) -> str:
    return next(c.status for c in result.claims if c.claim.id == claim_id)


def attribute(family: Family, by_config: dict[str, FamilyResult]) -> tuple[Attribution, ...]:
    """For each claim not reproduced with every effect on: the effects it depends on (see :class:`Attribution`)."""
    base = by_config.get("all")
    if base is None:
        return ()
    out = []
    for claim in family.claims:
        status_all = _status(base, claim.id)
        if status_all in ("reproduced", "not measured"):
            continue
        none = by_config.get("none")
        fixes, breaks = [], []
        best: tuple[float, str] | None = None
        ex_all = _claim_excess(base, claim.id)
        for name, res in by_config.items():
            kind, _, effect = name.partition(":")
            if kind == "without":
                if _status(res, claim.id) == "reproduced":
                    fixes.append(effect)
                ex = _claim_excess(res, claim.id)
                if ex is not None and ex_all is not None and math.isfinite(ex) and math.isfinite(ex_all):
                    move = ex_all - ex
                    if best is None or move > best[0]:
                        best = (move, effect)
            elif kind == "only" and _status(res, claim.id) in ("not reproduced", "partly"):
                breaks.append(effect)
        ran = {name.partition(":")[0] for name in by_config}
        out.append(Attribution(claim.key, status_all, _status(none, claim.id) if none else None,
                               tuple(fixes) if "without" in ran else None, tuple(breaks) if "only" in ran else None,
                               best[1] if best and best[0] > 0 else None,
                               best[0] if best and best[0] > 0 else None))
    return tuple(out)


def _families(chosen: Sequence[str] | None, chapters: Sequence[str] | None) -> list[Family]:
    families = [f for f in load_claims() if f.id not in EXCLUDED_FAMILIES]
    ids = [f.id for f in families]
    if chosen:
        bad = [c for c in chosen if c not in ids]
        if bad:
            raise BadInputError(f"unknown or excluded figure family {bad}; choose from {ids}")
        families = [f for f in families if f.id in chosen]
    if chapters:
        families = [f for f in families if f.chapter in chapters]
    if not families:
        raise BadInputError("no family selected")
    return families


def run_sensitivity(cache_dir: str | os.PathLike, *, families: Sequence[str] | None = None,
                    chapters: Sequence[str] | None = None, kinds: Sequence[str] = ("all", "none", "only", "without"),
                    effects: Sequence[str] | None = None, workers: int = 2,
                    progress: Progress | None = None, run_missing: bool = True) -> SensitivityResult:
    """Run (or read from ``cache_dir``) every configuration of every chosen family's experiments and evaluate.

    Args:
        cache_dir: one JSON per (experiment, configuration); reused when the effects and version match.
        families / chapters: which families (default: all but :data:`EXCLUDED_FAMILIES`); ``chapters``
            filters by chapter ("II", "III", "IV").
        kinds: configuration kinds (:data:`KINDS`).
        effects: effect names to vary (default: all of the plant's).
        workers: parallel processes (each simulates and runs one configuration at a time).
        run_missing: False builds the table from the cache alone; a configuration some experiment of the
            family has no record for is left out of that family's table (listed in ``SensitivityResult.missing``).
    """
    from pipeline.emulate.catalogue import effects_class, find
    from pipeline.emulate.effect_sources import effects_for

    if not isinstance(workers, int) or workers < 1:
        raise BadInputError(f"workers must be an int >= 1, got {workers!r}")
    t0 = time.perf_counter()
    chosen = _families(families, chapters)
    cache = Path(cache_dir)
    # (experiment, configuration) -> the job simulating it; each family adds the run with its options
    jobs: dict[tuple[str, str], _Job] = {}
    configs: dict[str, tuple[Configuration, ...]] = {}
    labels: dict[str, dict[str, str]] = {}
    for fam in chosen:
        classes = {effects_class(find(e)) for e in fam.all_datasets}
        if len(classes) != 1:
            raise BadInputError(f"family {fam.id}: its experiments use different plants {sorted(c.__name__ for c in classes)}")
        cls = classes.pop()
        configs[fam.id] = configurations(cls, kinds, effects)
        labels[fam.id] = {e.name: e.label for e in effects_for(cls)}
        options = _options_of(fam)
        # configuration by configuration: a run cut short has whole configurations (every experiment of one)
        for conf in configs[fam.id]:
            for exp in fam.all_datasets:
                effects_json = conf.effects(cls).to_json()
                folder = cache / exp
                folder.mkdir(parents=True, exist_ok=True)
                run = _Run(options, folder / f"{conf.name.replace(':', '-')}-{_cache_key(exp, effects_json, options)}.json")
                job = jobs.setdefault((exp, conf.name), _Job(exp, conf, effects_json, ()))
                if run not in job.runs:
                    jobs[(exp, conf.name)] = dataclasses.replace(job, runs=job.runs + (run,))
    all_runs = [(job, run) for job in jobs.values() for run in job.runs]
    cached = sum(run.cache_file.is_file() for _, run in all_runs)
    records = _run_jobs(list(jobs.values()), workers, progress, run_missing)
    results: dict[str, dict[str, FamilyResult]] = {}
    attributions: dict[str, tuple[Attribution, ...]] = {}
    missing: dict[str, tuple[str, ...]] = {}
    for fam in chosen:
        results[fam.id] = {}
        options = _options_of(fam)
        for conf in configs[fam.id]:
            if any((e, conf.name, options) not in records for e in fam.all_datasets):
                continue
            summaries = {e: records[(e, conf.name, options)]["summary"] for e in fam.all_datasets}
            add_pair_metrics(summaries)
            # a family with run_options is scored on its own runs, as the book scores it
            results[fam.id][conf.name] = evaluate_all([fam], summaries, variants={fam.id: summaries})[0]
        missing[fam.id] = tuple(c.name for c in configs[fam.id] if c.name not in results[fam.id])
        configs[fam.id] = tuple(c for c in configs[fam.id] if c.name in results[fam.id])
        attributions[fam.id] = attribute(fam, results[fam.id])
    return SensitivityResult(tuple(chosen), configs, results, attributions, labels, runs=len(all_runs), cached=cached,
                             seconds=time.perf_counter() - t0, missing=missing,
                             run_seconds={_item(job, run): records[job.key(run)]["seconds"]["total"]
                                          for job, run in all_runs if job.key(run) in records})


def _options_of(family: Family) -> RunOptionItems:
    """The family's own run options (sorted; () for a family scored on the book's default runs)."""
    return tuple(sorted(family.run_options))
