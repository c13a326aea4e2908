"""Command line: ``python -m pipeline <command>``.

Thin over the library: parse arguments, call it, print, map errors to exit
codes (see :mod:`pipeline.errors`): 0 ok, 1 a criterion failed, 2 bad input,
3 internal error.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from pipeline import __version__
from pipeline.errors import EXIT_BAD_INPUT, EXIT_CRITERION_FAILED, EXIT_INTERNAL, EXIT_OK, EXIT_UNCHECKED, PipelineError


def _fmt_metric(metrics: dict, key: str, unit: str, display: str, digits: int = 2) -> str:
    from pipeline.units import ureg

    value = metrics.get(key)
    if value is None or value != value:  # absent or NaN
        return "-"
    return f"{ureg.Quantity(value, unit).to(display).magnitude:.{digits}f}"


def _print_dataset_row(built) -> None:
    m = built.metrics
    obs = [m.get("observer_max_error_a"), m.get("observer_max_error_b")]
    obs_key = None
    if all(v is not None for v in obs):
        m = dict(m, observer_max_error=max(obs))
        obs_key = "observer_max_error"
    files = ", ".join(f["file"] for f in built.files.values())
    print(f"{built.experiment:34s} tracking RMS {_fmt_metric(m, 'tracking_rms', 'm', 'mm'):>6s} mm"
          f"  observer max err {_fmt_metric(m, obs_key or '-', 'Pa', 'atm'):>5s} atm"
          f"  peak {_fmt_metric(m, 'peak_pressure', 'Pa', 'kPa', 0):>5s} kPa  -> {files}", flush=True)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from pipeline.emulate import catalogue, datasets

    if args.list:
        for exp in catalogue.catalogue():
            figs = ",".join(exp.figures)
            print(f"{exp.name:34s} {exp.rig:16s} {exp.mode:9s} {exp.duration:5.1f} s  fig {figs:10s} {exp.description}")
        return EXIT_OK
    names = None if args.all else args.experiments
    if not names and not args.all:
        raise PipelineError("name one or more experiments, or --all (see `simulate --list`)")
    manifest = datasets.build(args.output, names, workers=args.jobs, progress=_print_dataset_row)
    print(f"wrote {len(manifest['datasets'])} experiment(s) and {datasets.MANIFEST_NAME} to {args.output}")
    if args.check:
        problems = datasets.compare_checksums(manifest, args.check)
        for p in problems:
            print(f"checksum: {p}", file=sys.stderr)
        if problems:
            import json
            from pathlib import Path

            reference = json.loads(Path(args.check).read_text())
            print("checksum: " + datasets.describe_environment_difference(reference), file=sys.stderr)
            return EXIT_CRITERION_FAILED
        print(f"all checksums match {args.check}")
    return EXIT_OK


def _cmd_inspect(args: argparse.Namespace) -> int:
    import json

    from pipeline.ingest.inspect import format_inspection, inspect_log

    report = inspect_log(args.log, config=args.config)
    print(json.dumps(report, indent=2, default=str) if args.json else format_inspection(report))
    return EXIT_OK


def _cmd_bench(args: argparse.Namespace) -> int:
    import json

    from pipeline.bench import suite
    from pipeline.logformat import write_json_atomic

    if args.list:
        print("\n".join(suite.available_areas()))
        return EXIT_OK
    unknown = [a for a in args.areas if a not in suite.AREAS]
    if unknown:
        raise PipelineError(f"unknown benchmark area(s) {unknown}; choose from {list(suite.AREAS)}")

    def show(area, result):
        print(f"== {area}")
        print(suite.format_area(area, result), flush=True)

    result = suite.run_suite(args.workdir, args.areas or None, scale=args.scale, progress=show,
                             chunk_seconds=args.chunk_seconds, repeats=args.repeats)
    write_json_atomic(json.loads(json.dumps(result, default=str)), args.output)
    print(f"wrote {args.output}")
    return EXIT_OK


def _display(value, unit: str, shown_unit: str) -> str:
    """A criterion's value or threshold (scalar or [low, high]) in display units."""
    from pipeline.units import ureg

    def one(v):
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            return str(v)
        if unit and shown_unit != unit:
            v = ureg.Quantity(v, unit).to(shown_unit).magnitude
        return f"{v:.4g}"

    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(one(v) for v in value) + "]"
    return one(value)


def _add_observer_input_options(parser: argparse.ArgumentParser) -> None:
    """The RunOptions flags of the observers' inputs, shared by ``run``, ``batch`` and ``identify``."""
    parser.add_argument("--derivatives", choices=("estimated", "logged"), default="estimated",
                        help="velocity/acceleration fed to the observers: zero-lag estimates or the logged analog "
                             "signals")
    parser.add_argument("--valve-source", choices=("auto", "valve_area", "spool_position", "identified"),
                        default="auto",
                        help="where the observers take the valve opening from; identified = ours: the realised "
                             "opening through the identified valve model (run --valve-model FILE, default the "
                             "rig's packaged model; docs/IDENTIFICATION.md)")


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    """The per-log RunOptions flags shared by ``run`` and ``batch`` (pipeline.batch.options.RUN_FIELDS)."""
    _add_observer_input_options(parser)
    parser.add_argument("--observer-chamber", choices=("dissertation", "ours"), default="dissertation",
                        help="the energy and force-error observers' chamber law: the dissertation's (Ch. III: isothermal "
                             "eq. 4 / adiabatic eq. 2; Ch. IV: eq. 22 with eq. 44's loss) or ours (gas temperature state, "
                             "wall heat, leaks; needs --valve-source identified; the model from --valve-model FILE of `identify "
                             "--valve-model --chamber-model`, default the rig's packaged one; docs/IDENTIFICATION.md)")
    parser.add_argument("--initial-pressure", type=float, default=None,
                        help="observers' initial pressure (default: atmospheric)")
    parser.add_argument("--initial-pressure-unit", default="Pa", help="unit of --initial-pressure (pint, e.g. kPa, psi)")
    parser.add_argument("--chunk-seconds", type=float, default=None,
                        help="process the log in time windows of this length with bounded memory (native MCAP "
                             "servo logs; others fall back to whole-log with the reason in the warnings; "
                             "docs/LONG_LOGS.md)")
    parser.add_argument("--differentiator-cutoff", type=float, default=50.0, metavar="HZ",
                        help="cut-off of the emulated analog differentiator (default: the rig's %(default)s Hz; "
                             "skipped with a recorded reason when the log's rate is too low for it)")


def _run_option_values(args: argparse.Namespace) -> dict:
    """The RunOptions values of :func:`_add_run_options`' flags (the initial pressure in Pa)."""
    initial = args.initial_pressure
    if initial is not None:
        from pipeline.units import to_si

        initial = float(to_si(initial, args.initial_pressure_unit, expect="Pa"))
    return {"derivatives": args.derivatives, "initial_pressure": initial if initial is not None else 101325.0,
            "valve_source": args.valve_source, "chunk_seconds": args.chunk_seconds,
            "differentiator_cutoff": args.differentiator_cutoff, "observer_chamber": args.observer_chamber}


def _cmd_run(args: argparse.Namespace) -> int:
    from pipeline.run import run_log

    result = run_log(args.log, args.output, params=args.params, config=args.config, criteria=args.criteria,
                     partner=args.partner, **({"valve_model": args.valve_model} if args.valve_model else {}), report=not args.no_report,
                     progress={"auto": None, "bar": True, "none": False}[args.progress], **_run_option_values(args))
    crit = result.summary.get("criteria", [])
    for c in crit:
        mark = {True: "PASS", False: "FAIL", None: "skip"}[c.get("passed")]
        if c.get("passed") is None:
            detail = c.get("reason", "")
        else:
            unit = c.get("unit") or ""
            shown_unit = "kPa" if unit == "Pa" else unit
            value, thr = _display(c.get("value"), unit, shown_unit), _display(c.get("threshold"), unit, shown_unit)
            detail = f"{value} {shown_unit} (limit {thr} {shown_unit}; {c.get('source', '')})"
        print(f"{mark:4s}  {c.get('name', '?'):40s} {detail}")
    passed = sum(c.get("passed") is True for c in crit)
    failed = sum(c.get("passed") is False for c in crit)
    skipped = len(crit) - passed - failed
    report = f"; report {result.paths['report.html']}" if "report.html" in result.paths else ""
    verdict = result.summary.get("verdict", "failed" if result.status else "passed").upper()
    print(f"{verdict}: {passed} passed, {failed} failed, {skipped} skipped; outputs in {args.output}{report}")
    if result.status == EXIT_UNCHECKED:
        for why in result.summary.get("unchecked_reasons", [])[:5]:
            print(f"  unchecked: {why}")
    return result.status


def _cmd_identify(args: argparse.Namespace) -> int:
    if getattr(args, "wall_heat", False):
        from pipeline.replay.identify_heat import identify_wall_heat_to_file

        return identify_wall_heat_to_file([args.log, *(args.also or [])], args.output, args.rig,
                                          bed_state=args.bed_state, bed_from=args.bed_from)
    if getattr(args, "valve_model", False) and getattr(args, "chamber_model", False):
        from pipeline.replay.identify_chamber import identify_chamber_model_to_file

        return identify_chamber_model_to_file([args.log, *(args.also or [])], args.output, args.rig)
    if getattr(args, "chamber_model", False):
        from pipeline.errors import BadInputError

        raise BadInputError("--chamber-model is fitted jointly with the valve model: pass --valve-model --chamber-model")
    if getattr(args, "valve_model", False):
        from pipeline.replay.identify_valve import identify_valve_model_to_file

        return identify_valve_model_to_file([args.log, *(args.also or [])], args.output, args.rig)
    from pipeline.options import RunOptions
    from pipeline.replay.identify import identify_to_file

    # the run's options dataclass: the fit sees the inputs `run` with the same flags gives the observers
    options = RunOptions.from_kwargs(None, config=args.config, derivatives=args.derivatives,
                                     valve_source=args.valve_source)
    options.check()
    what = tuple(args.what) if args.what else None
    log = args.log
    if args.config:  # a foreign layout: read it with the rig config (its [rig] parameters name the rig file)
        from pipeline.ingest import read_log

        log = read_log(args.log, args.config)
    result, path = identify_to_file(log, args.output, args.rig, what=what, options=options)
    for p in result.parameters.values():
        nominal = "" if p.nominal is None else f"  (rig: {p.nominal:.6g})"
        print(f"{p.name:32s} {p.value:.6g} +/- {p.std:.2g}{nominal}")
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {path}; use it with `python -m pipeline run LOG --params {path}`")
    return EXIT_OK


def _cmd_rig_template(args: argparse.Namespace) -> int:
    from pipeline.physics.rig_template import rig_template

    sys.stdout.write(rig_template(args.kind))
    return EXIT_OK


def _cmd_suggest_config(args: argparse.Namespace) -> int:
    from pipeline.ingest.suggest import suggest_config

    sys.stdout.write(suggest_config(args.log, rig_file=args.rig_file).text)
    return EXIT_OK


def _parse_bytes(text: str) -> int:
    """``--memory-limit``: a byte count or a pint quantity (``4GB``, ``3.5 GiB``) -> bytes."""
    from pipeline.units import ureg

    try:
        return int(float(text))
    except ValueError:
        pass
    try:
        return int(ureg.Quantity(text).to("byte").magnitude)
    except Exception as exc:  # pint raises several kinds
        raise argparse.ArgumentTypeError(f"not a memory size: {text!r} ({exc})") from exc


def _cmd_batch(args: argparse.Namespace) -> int:
    from pathlib import Path

    from pipeline.batch import BatchOptions, format_table, run_batch

    options = BatchOptions(
        workers=args.workers if args.workers is not None else BatchOptions().workers, scheduler=args.scheduler,
        force=args.force, timeout=args.timeout, memory_limit=args.memory_limit,
        history=Path(args.history) if args.history else None, regression_threshold=args.regression_threshold,
        params=args.params, config=args.config, criteria=args.criteria, valve_model=args.valve_model,
        report=not args.no_report, progress=args.progress, **_run_option_values(args))
    result = run_batch(args.inputs, args.output, options)
    print(format_table(result.summary))
    print("outputs: " + ", ".join(f"{k} {v}" for k, v in result.paths.items()))
    return result.status


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from pathlib import Path

    from pipeline.book import reproduce
    from pipeline.book.pages import family_measured

    def progress(stage: str, done: int, total: int, item: str) -> None:
        if args.progress:
            print(f"{stage} {done}/{total} {item}", file=sys.stderr, flush=True)

    result = reproduce(Path(args.output), Path(args.datasets), workers=args.workers, families=args.family or None,
                       progress=progress)
    for fam in result.families:
        print(f"{fam.family.id:22s} {fam.verdict:15s} claimed: {fam.family.claim} | measured: {family_measured(fam)}")
    print(f"wrote {result.index} ({len(result.pages)} pages, {len(result.runs)} runs) in {result.timings['total']:.1f} s")
    broken = result.internal_errors
    for rec in broken:
        print(f"error: run of {rec.source} failed: {rec.error.splitlines()[0]}", file=sys.stderr)
    # non-reproduced claims are findings (exit 0); a run that crashed is a bug: the book is incomplete
    return EXIT_INTERNAL if broken else EXIT_OK


def _cmd_sensitivity(args: argparse.Namespace) -> int:
    from pipeline.book.sensitivity import run_sensitivity
    from pipeline.book.sensitivity_page import write_outputs

    def progress(done: int, total: int, item: str, cached: bool) -> None:
        if args.progress:
            print(f"{done}/{total} {item}{' (cached)' if cached else ''}", file=sys.stderr, flush=True)

    kinds = ["all", "none", "only", "without"] + (["low", "high"] if args.ranges else [])
    result = run_sensitivity(args.cache, families=args.family or None, chapters=args.chapter or None, kinds=kinds,
                             effects=args.effect or None, workers=args.workers, progress=progress,
                             run_missing=not args.from_cache)
    written = write_outputs(result, args.output, docs_file=args.docs)
    for fam in result.families:
        verdicts = result.results[fam.id]
        print(f"{fam.id:10s} all: {verdicts['all'].verdict if 'all' in verdicts else '-':15s} "
              f"none: {verdicts['none'].verdict if 'none' in verdicts else '-'}")
    print(f"{result.runs} configurations x experiments ({result.cached} from the cache) in {result.seconds:.1f} s; "
          "wrote " + ", ".join(str(p) for p in written.values()))
    return EXIT_OK


def _cmd_convert(args: argparse.Namespace) -> int:
    from pipeline.ingest import read_log
    from pipeline.logformat.ros2 import write_ros2_bag

    log = read_log(args.log, config=args.config)
    out = write_ros2_bag(log, args.output, storage=args.storage, compression=args.compression)
    print(f"wrote ROS 2 bag {out} ({args.storage}, {log.data.shape[1]} topics, {log.data.shape[0]} time points)")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    # long: declarative, one argparse block per command (a table of options, not logic)
    parser = argparse.ArgumentParser(
        prog="python -m pipeline",
        description="Actuator-rig logs to validation reports (pneumatic and H2O2 chemofluidic servo actuators).",
        epilog="Exit codes: 0 ok, 1 a criterion or checksum failed, 2 bad input, 3 internal error, "
               "4 unchecked (no criterion could be evaluated), 130/143 interrupted (SIGINT/SIGTERM).",
    )
    parser.add_argument("--version", action="version", version=f"pipeline {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="<command>")
    sim = sub.add_parser("simulate", help="run the rig emulator: write logs for catalogue experiments",
                         description="Run the closed-loop rig emulator and write logs (MCAP, and CSV where the "
                                     "experiment asks) plus manifest.json with checksums and quick-look metrics.")
    sim.add_argument("experiments", nargs="*", help="experiment names (see --list)")
    sim.add_argument("--list", action="store_true", help="print the experiment catalogue and exit")
    sim.add_argument("--all", action="store_true", help="every catalogue experiment")
    sim.add_argument("-o", "--output", default="reports/simulated", help="output folder (default: %(default)s)")
    sim.add_argument("-j", "--jobs", type=int, default=None, help="parallel processes (default: CPU count)")
    sim.add_argument("--check", metavar="MANIFEST",
                     help="compare the checksums with a reference manifest (e.g. datasets/manifest.json); exit 1 on a difference")
    sim.set_defaults(func=_cmd_simulate)

    ins = sub.add_parser("inspect", help="print a log's channels, units, rates, duration, gaps, completeness, metadata",
                         description="Read a log (MCAP, CSV, ROS bag, .mat, .tdms, .mf4) as the pipeline does and "
                                     "describe it; the file's own topics/variables with types and fields are listed too.")
    ins.add_argument("log", help="the log file (.mcap, .csv, .db3, a ROS 2 bag folder, .bag, .mat, .tdms, .mf4)")
    ins.add_argument("--config", help="rig config (TOML) mapping foreign topics/columns to channels")
    ins.add_argument("--json", action="store_true", help="machine-readable output")
    ins.set_defaults(func=_cmd_inspect)

    con = sub.add_parser("convert", help="write a log (any readable format) as a ROS 2 bag (docs/FORMATS.md)",
                         description="Read a log as the pipeline does and write it as a ROS 2 bag folder: one topic "
                                     "per channel, sensor_msgs/FluidPressure for pressures, std_msgs/Float64 else, "
                                     "the metadata in metadata.yaml custom_data.")
    con.add_argument("log", help="the log (.mcap, .csv, a bag, .mat, .tdms, .mf4)")
    con.add_argument("-o", "--output", required=True, help="the bag folder to write (replaced)")
    con.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage (default: %(default)s)")
    con.add_argument("--compression", choices=("none", "zstd"), default="none", help="default: %(default)s")
    con.add_argument("--config", help="rig config (TOML) for a foreign log layout")
    con.set_defaults(func=_cmd_convert)

    run = sub.add_parser("run", help="audit one log: observers offline, model replay, tracking, pass/fail criteria",
                         description="Ingest, condition, run every observer offline, replay the plant model, "
                                     "compute the audit and tracking metrics and the pass/fail criteria; write "
                                     "OUT/summary.json, OUT/derived.parquet, OUT/derived.mcap and the HTML "
                                     "report OUT/report.html.",
                         epilog="Exit codes: 0 all criteria pass, 1 a criterion failed, 2 bad input (also: OUT is "
                                "a file, not writable or locked by another run), 4 unchecked (no criterion could "
                                "be evaluated on plausible data), 130/143 interrupted.")
    run.add_argument("log", help="the log file (.mcap, .csv)")
    run.add_argument("-o", "--output", required=True, help="output folder")
    run.add_argument("--params", help="rig parameter file (e.g. written by `identify`) used instead of the log's rig")
    run.add_argument("--valve-model", metavar="FILE",
                     help="with --valve-source identified: the valve-model file of `identify --valve-model`")
    run.add_argument("--config", help="rig config (TOML) mapping foreign topics/columns to channels")
    run.add_argument("--criteria", help="TOML file with a [criteria] table overriding the default thresholds")
    _add_run_options(run)
    run.add_argument("--partner", help="the sensors/observer partner log (default: found by name beside LOG)")
    run.add_argument("--no-report", action="store_true", help="skip OUT/report.html (the notebook-rendered report)")
    run.add_argument("--progress", choices=("auto", "bar", "none"), default="auto",
                     help="a progress bar per stage on stderr: auto = on a terminal (default: %(default)s)")
    run.set_defaults(func=_cmd_run)

    ide = sub.add_parser("identify", help="fit the observer's parameters from a run with pressure sensors",
                         description="Least-squares identification of the valve discharge coefficient, friction "
                                     "(pneumatic) or the catalyst-pack area (chemofluidic) from a log with "
                                     "pressure sensors; writes a rig parameter file for `run --params`.")
    ide.add_argument("log", help="a log with measured chamber pressures")
    ide.add_argument("-o", "--output", required=True, help="parameter file to write (TOML)")
    ide.add_argument("--rig", help="base rig name or file (default: the log's rig)")
    ide.add_argument("--what", nargs="*", help="parameters to fit (default: all the data support)")
    ide.add_argument("--config", help="rig config (TOML) mapping foreign topics/columns to channels (as `run --config`)")
    _add_observer_input_options(ide)
    ide.add_argument("--wall-heat", action="store_true",
                     help="Ch. II runs: fit h of the area-scaled wall heat model (docs/IDENTIFICATION.md)")
    ide.add_argument("--bed-state", action="store_true",
                     help="--wall-heat: fit h jointly with the catalyst-bed thermal state (C_b, G_b, start temperature)")
    ide.add_argument("--bed-from", metavar="FILE",
                     help="--wall-heat --bed-state: hold the bed's C_b and G_b from this wall-heat file")
    ide.add_argument("--valve-model", action="store_true",
                     help="Ch. III or Ch. IV runs: fit the valve model (spool loop, C_d(opening); Ch. IV also the tube loss) for `run --valve-source "
                          "identified --valve-model FILE` (docs/IDENTIFICATION.md)")
    ide.add_argument("--chamber-model", action="store_true",
                     help="with --valve-model: also fit our observer chamber model (wall heat h, valve-land and "
                          "piston-seal leaks; Ch. IV: h, the chambers' vent leak and the inflow temperature) jointly "
                          "with C_d(opening), for `run --valve-source identified "
                          "--observer-chamber ours --valve-model FILE` (docs/IDENTIFICATION.md)")
    ide.add_argument("--also", nargs="*", metavar="LOG",
                     help="--wall-heat / --valve-model: more runs of the same rig, fitted jointly")
    ide.set_defaults(func=_cmd_identify)

    tpl = sub.add_parser("rig-template", help="print a commented standalone rig file to fill in (pneumatic|chemofluidic)",
                         description="Print a complete rig parameter file with a comment per value; fill it in "
                                     "and use it with `run --params FILE`, `identify --rig FILE` or from a rig "
                                     "config ([rig] parameters = \"FILE\").  See docs/YOUR_OWN_RIG.md.")
    tpl.add_argument("kind", choices=("pneumatic", "chemofluidic"))
    tpl.set_defaults(func=_cmd_rig_template)

    sug = sub.add_parser("suggest-config", help="draft a rig config (TOML) for a foreign CSV/MCAP log",
                         description="Read a log's columns or topics, match them to canonical channels by name, "
                                     "unit and value range, and print a draft rig config with a comment per line "
                                     "(why, how sure).  Check it with `inspect LOG --config DRAFT`.")
    sug.add_argument("log", help="the log file (.csv, .tsv, .txt, .mcap)")
    sug.add_argument("--rig-file", help="rig parameter file the draft's [rig] parameters names (default: my_rig.toml)")
    sug.set_defaults(func=_cmd_suggest_config)

    bat = sub.add_parser("batch", help="every log under folders/files through `run`, in parallel, incremental",
                         description="Process every log (*.mcap, *.csv, recursively) under the inputs as `run` "
                                     "does, in a local process pool or on a Dask cluster; per-log outputs in "
                                     "OUT/runs/<key>/, OUT/summary.json, OUT/index.html, OUT/junit.xml. Logs whose "
                                     "output is complete and unchanged are reused (see docs/BATCH.md).",
                         epilog="Exit codes: 0 all logs passed, 1 some criterion failed, 2 some log could not be "
                                "processed (or bad options, OUT unusable or locked), 4 some log unchecked and "
                                "none failed, 130/143 interrupted.")
    bat.add_argument("inputs", nargs="+", help="log files and/or folders (searched recursively)")
    bat.add_argument("-o", "--output", required=True, help="output folder")
    bat.add_argument("-w", "--workers", type=int, default=None, help="local worker processes (default: 2 or CPU count)")
    bat.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786) instead of the local pool")
    bat.add_argument("--force", action="store_true", help="redo every log, even unchanged ones")
    bat.add_argument("--timeout", type=float, default=None, help="seconds per log; a slower log is killed and recorded")
    bat.add_argument("--memory-limit", type=_parse_bytes, default=None,
                     help="address-space limit per worker (bytes or e.g. 4GB); exceeding it records MemoryError")
    bat.add_argument("--history", help="folder keeping each night's batch summary (trends, regressions)")
    bat.add_argument("--regression-threshold", type=float, default=0.10,
                     help="relative worsening of a key metric flagged as a regression (default: %(default)s)")
    bat.add_argument("--params", help="rig parameter file used for every log (as `run --params`)")
    bat.add_argument("--config", help="ingest rig config (TOML) for every log")
    bat.add_argument("--criteria", help="criteria TOML for every log")
    bat.add_argument("--valve-model", metavar="FILE",
                     help="with --valve-source identified: the valve-model file for every log (as `run --valve-model`)")
    bat.add_argument("--no-report", action="store_true", help="skip the per-log report.html")
    _add_run_options(bat)  # the same per-log options as `run` (not --partner: found by name beside each log)
    bat.add_argument("--progress", choices=("auto", "bar", "lines", "none"), default="auto",
                     help="progress display: bar on a terminal, lines otherwise (default: %(default)s)")
    bat.set_defaults(func=_cmd_batch)

    ben = sub.add_parser("bench", help="speed and accuracy benchmarks, each beside a baseline from the same run",
                         description="Run the benchmark suite; every figure is printed beside its baseline "
                                     "measured in the same run, and the ratio. Results go to a JSON file.")
    ben.add_argument("areas", nargs="*", help="areas to run (default: all; see --list)")
    ben.add_argument("--list", action="store_true", help="list the available areas and exit")
    ben.add_argument("--scale", type=float, default=1.0, help="problem-size factor (1 = the issue's sizes)")
    ben.add_argument("--chunk-seconds", type=float, default=None,
                     help="scaling: also time the streaming run (run --chunk-seconds S) on each log")
    ben.add_argument("--repeats", type=int, default=None,
                     help="scaling: run each log N times (interleaved) and keep each stage's fastest")
    ben.add_argument("--workdir", default="reports/bench", help="scratch folder for generated inputs (default: %(default)s)")
    ben.add_argument("-o", "--output", default="reports/bench/results.json", help="results file (default: %(default)s)")
    ben.set_defaults(func=_cmd_bench)
    rep = sub.add_parser("reproduce", help="the dissertation figure book: every figure family, claim vs measured",
                         description="Run the pipeline (with per-log reports) on the shipped datasets and write "
                                     "OUT/index.html plus one page per dissertation figure family and numeric "
                                     "claim: the claim, our measured number, REPRODUCED / NOT REPRODUCED / PARTLY, "
                                     "the figures and links to each run's report (see docs/BOOK.md).",
                         epilog="Exit codes: 0 the book is written (claims not reproduced are findings), 2 bad "
                                "input (missing datasets folder, manifest or file, unknown family), 3 a run crashed.")
    rep.add_argument("-o", "--output", default="reports/dissertation", help="book folder (default: %(default)s)")
    rep.add_argument("--datasets", default="datasets", help="folder with the logs and manifest.json (default: %(default)s)")
    rep.add_argument("--workers", type=int, default=2, help="parallel run processes (default: %(default)s)")
    rep.add_argument("--family", action="append", metavar="ID",
                     help="build only this family (repeatable), e.g. --family 3-4 --family III-energy-band")
    rep.add_argument("--progress", action="store_true", help="one line per finished run/page on stderr")
    rep.set_defaults(func=_cmd_reproduce)
    sen = sub.add_parser("sensitivity", help="each emulator effect alone and removed, against every book claim",
                         description="Re-simulate each family's experiments with every effect on, none, each effect "
                                     "alone and each removed (effects of pipeline/emulate/effect_sources.toml), run "
                                     "them and score the book's claims; writes OUT/sensitivity.html/.md/.json "
                                     "(see docs/BOOK.md). Runs are cached per configuration.",
                         epilog="Exit codes: 0 the table is written, 2 bad input (unknown family or effect).")
    sen.add_argument("-o", "--output", default="reports/dissertation", help="folder of the page (default: %(default)s)")
    sen.add_argument("--cache", default="reports/sensitivity/cache", help="run cache (default: %(default)s)")
    sen.add_argument("--family", action="append", metavar="ID", help="only this family (repeatable)")
    sen.add_argument("--chapter", action="append", choices=["II", "III", "IV"], help="only this chapter's families")
    sen.add_argument("--effect", action="append", metavar="NAME", help="vary only this effect (repeatable)")
    sen.add_argument("--ranges", action="store_true", help="also each effect at both ends of its plausible range")
    sen.add_argument("--docs", metavar="FILE", help="also write the Markdown table to FILE (e.g. docs/SENSITIVITY.md)")
    sen.add_argument("--from-cache", action="store_true",
                     help="run nothing: the table from the cached configurations only (the others listed as not run)")
    sen.add_argument("--workers", type=int, default=2, help="parallel processes (default: %(default)s)")
    sen.add_argument("--progress", action="store_true", help="one line per finished configuration on stderr")
    sen.set_defaults(func=_cmd_sensitivity)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    from pipeline.outputs import Interrupted, interruptible

    try:
        with interruptible():  # SIGINT/SIGTERM -> exit 130/143, one line, temporary files removed
            return args.func(args)
    except Interrupted as exc:
        where = getattr(args, "output", None)
        print(f"interrupted by {exc}: stopped; nothing partial left"
              + (f" in {where}" if where else ""), file=sys.stderr)
        return exc.exit_code
    except PipelineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:  # output piped into `head`: not an error of ours
        return EXIT_OK
    except Exception as exc:  # a bug: say so in one line, keep the traceback for a report
        import traceback

        trace = traceback.format_exc()
        print(f"internal error ({type(exc).__name__}: {exc}); please report it with the traceback below",
              file=sys.stderr)
        print(trace, file=sys.stderr)
        return EXIT_INTERNAL
