"""Pass 2 of the streaming run: each window conditioned, observed, replayed, measured and written.

:class:`WindowRun` holds what crosses a window edge: the derivative tunings,
the analog differentiators' IIR states, each causal observer's and the
replay's last chamber pressures, and the metric accumulators.  See
:mod:`pipeline.streaming.run` for the design and what falls back to whole-log.
"""

from __future__ import annotations

import math
import time as _time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.log import CHANNELS, Log
from pipeline.options import RunOptions
from pipeline.streaming.reader import NativeWindows, NotStreamable

#: Samples per derived.mcap message; the windows are whole multiples of it (same messages as whole-log).
MESSAGE_SAMPLES = 1000


class WindowRun:
    """One streaming run's state (module docstring)."""

    def __init__(self, reader: NativeWindows, source: Path, grid: Any, options: RunOptions,
                 timings: dict[str, float]) -> None:
        from pipeline.analyse import experiment_settings, load_rig_for
        from pipeline.chunked import _overlap
        from pipeline.condition import derivatives as deriv
        from pipeline.condition.resample import _metadata_gaps
        from pipeline.logformat import file_sha256

        self.reader, self.source, self.grid, self.options, self.timings = reader, source, grid, options, timings
        md = dict(reader.metadata)
        md.update(source_file=str(source), sha256=file_sha256(source), source_format="mcap",
                  kept_ranges=[[grid.t0, grid.t_end]])
        if _metadata_gaps(md, grid.t_end):
            raise NotStreamable("the metadata lists lost ranges (gaps)")
        self.metadata = md
        settings = experiment_settings(md)
        if settings.get("reference") == "sweep":
            raise NotStreamable("a sweep: the frequency response is a whole-log Welch estimate")
        if "force" in reader.columns:
            raise NotStreamable("a force channel: the friction map is fitted on the whole log")
        self.settings = settings
        probe = Log(pd.DataFrame(index=pd.Index([grid.t0], name="time")), md, [], reader.completeness)
        self.rig, self.rig_info = load_rig_for(probe, options.params)
        self.warnings: list[str] = list(reader.warnings)
        method = options.derivative_method
        self.tunings, _ = deriv._tune(np.empty(0), grid.spectrum, method, deriv._kalman.DEFAULT_ORDER, "risk")
        self.reach = {tu.derivative: _overlap(tu, grid.dt) for tu in self.tunings}
        per = max(int(round(float(options.chunk_seconds) * grid.rate / MESSAGE_SAMPLES)), 1) * MESSAGE_SAMPLES
        self.window_samples = max(per, 4 * MESSAGE_SAMPLES)
        self.n = grid.n

    # ------------------------------------------------------------------ reading

    def _read(self, lo: int, hi: int) -> Log:
        """Rows ``lo..hi-1`` of the log on its grid (times exactly the resample grid), checked complete."""
        g = self.grid
        started = _time.perf_counter()
        w = self.reader.window(g.t0 + (lo - 0.5) / g.rate, g.t0 + (hi - 0.5) / g.rate)
        self.timings["ingest"] += _time.perf_counter() - started
        rows = hi - lo
        if w.data.shape[0] != rows or list(w.data.columns) != self.reader.columns:
            raise NotStreamable(f"rows {lo}..{hi}: a channel is missing or off the grid")
        if not np.all(np.isfinite(w.data.to_numpy())):
            bad = [c for c in w.data.columns if not np.all(np.isfinite(w.data[c].to_numpy()))]
            raise NotStreamable(f"channels {bad} have gaps near t = {w.time[0]:.6g} s (the condition stage resamples)")
        index = pd.Index(g.t0 + np.arange(lo, hi) / g.rate, name="time")
        return Log(pd.DataFrame(w.data.to_numpy(), index=index, columns=w.data.columns), self.metadata, [],
                   self.reader.completeness)

    # ------------------------------------------------------------------ condition

    def _derivatives(self, x: np.ndarray, lo: int, a: int, b: int) -> dict[str, np.ndarray]:
        """Zero-lag velocity / acceleration of kept rows a..b-1 from position rows lo.. (chunked.py's windows)."""
        from pipeline.condition import derivatives as deriv

        out = {}
        for tu in self.tunings:
            reach = self.reach[tu.derivative]
            wa, wb = max(a - reach, 0), min(b + reach, self.n)
            wa, wb = max(min(wa, wb - (2 * reach + 1)), 0), min(max(wb, wa + 2 * reach + 1), self.n)
            est, info = deriv._apply(tu, x[wa - lo:wb - lo], self.grid.dt, self.grid.spectrum.noise_std)
            out["condition/velocity" if tu.derivative == 1 else "condition/acceleration"] = est[a - wa:b - wa]
            self.deriv_info[tu.derivative] = info
        return out

    def _analog(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The emulated analog differentiators on kept rows, IIR states carried (derivatives.py's rule)."""
        from scipy import signal

        from pipeline.physics.sensors import analog_differentiator

        if self.analog_skipped is not None:
            return {}
        if self.iir is None:
            fv = analog_differentiator(self.grid.dt, self.options.differentiator_cutoff)
            fa = analog_differentiator(self.grid.dt, self.options.differentiator_cutoff)
            self.iir = [fv, fv.initial_state(float(x[0])), fa, fa.initial_state(0.0)]
        fv, zv, fa, za = self.iir
        v, zv = signal.lfilter(fv.b, fv.a, x, zi=zv)
        acc, za = signal.lfilter(fa.b, fa.a, v, zi=za)
        self.iir[1], self.iir[3] = zv, za
        return {"condition/velocity_analog": v, "condition/acceleration_analog": acc}

    def _condition(self, lo: int, hi: int, a: int, b: int) -> Log:
        """The conditioned rows ``max(a-1, 0)..b-1`` (the shared sample first) of the window read as lo..hi-1."""
        from pipeline.condition.plausibility import screen

        raw = self._read(lo, hi)
        raw, flags = screen(raw, self.rig)
        if flags:
            raise NotStreamable(f"implausible samples flagged in {sorted(flags)} (masked samples are gaps)")
        x = raw.channel("position")
        channels = self._derivatives(x, lo, a, b)
        channels.update(self._analog(x[a - lo:b - lo]))
        s = max(a - 1, 0)
        data = raw.data.iloc[s - lo:b - lo]
        if s < a:  # the shared sample's conditioned values are the previous window's
            prev = self.last_condition
            channels = {k: np.concatenate(([prev[k]], v)) for k, v in channels.items()}
        self.last_condition = {k: float(v[-1]) for k, v in channels.items()}
        return Log(data.assign(**channels), self.metadata, [], self.reader.completeness)

    # ------------------------------------------------------------------ observe, audit, replay

    def _observe(self, win: Log, keep: int) -> dict[str, np.ndarray]:
        """Causal observers on the window (shared sample first), each from its last estimate; kept rows."""
        from pipeline.observe.offline import run_observers

        o = self.options
        out: dict[str, np.ndarray] = {}
        for name in self.causal:
            p0 = self.observer_state.get(name, o.initial_pressure)
            r = run_observers(win, self.rig, observers=(name,), ukf_max_samples=0, derivatives=o.derivatives,
                              valve_source=o.valve_source, initial_pressure=p0,
                              **({"valve_model": o.valve_model} if o.valve_source == "identified" else {}),
                              **({"observer_chamber": o.observer_chamber} if o.observer_chamber != "dissertation" else {}))
            if self.observer_run is None:
                self.observer_run = r
            elif name not in self.observer_run.skipped and name in r.skipped and name not in self.observer_run.estimates:
                self.observer_run.skipped[name] = r.skipped[name]
            if name not in r.estimates:
                self.observer_skipped.setdefault(name, r.skipped.get(name, "skipped"))
                continue
            pa, pb = r.estimates[name]
            self.observer_state[name] = (float(pa[-1]), float(pb[-1]))
            self.observer_seconds[name] = self.observer_seconds.get(name, 0.0) + r.timings.get(name, 0.0)
            out[f"observer/{name}/pressure_a"] = pa[keep:]
            out[f"observer/{name}/pressure_b"] = pb[keep:]
        return out

    def _replay(self, win: Log, keep: int) -> dict[str, np.ndarray]:
        """The servo replay: the first window by replay_log, the next ones from the last chamber pressures."""
        from pipeline.observe.offline import observer_inputs
        from pipeline.physics.params import PneumaticRig
        from pipeline.replay.models import replay_chemofluidic_chambers, replay_log, replay_pneumatic_chambers

        o = self.options
        if self.replay is None:
            self.replay = replay_log(win, self.rig, kind=self.kind or None, derivatives=o.derivatives,
                                     initial_pressure=o.initial_pressure, valve_source=o.valve_source)
            ch = self.replay.channels
            if "replay/pressure_a" in ch:
                self.replay_state = (float(ch["replay/pressure_a"][-1]), float(ch["replay/pressure_b"][-1]))
            return dict(ch)
        if self.replay_state is None:
            return {}
        inputs = observer_inputs(win, self.rig, o.derivatives, o.valve_source)
        if isinstance(inputs, str):
            raise NotStreamable(f"replay inputs lost after the first window: {inputs}")
        fn = replay_pneumatic_chambers if isinstance(self.rig, PneumaticRig) else replay_chemofluidic_chambers
        pa, pb = fn(win.time, inputs.position, inputs.velocity, inputs.valve_area, inputs.supply_pressure, self.rig,
                    initial_pressure=self.replay_state)
        self.replay_state = (float(pa[-1]), float(pb[-1]))
        return {"replay/pressure_a": pa[keep:], "replay/pressure_b": pb[keep:]}

    def _measure(self, cond: Log, derived: dict[str, np.ndarray]) -> None:
        """Feed every accumulator with the kept rows."""
        from pipeline.analyse import PEAK_PRESSURE_CHANNELS
        from pipeline.streaming.accumulators import PredictionStats
        from pipeline.streaming.metrics import ChamberAudit

        t = cond.time
        g = self.grid
        vname = self.velocity_name
        v = cond.channel(vname) if vname and cond.has(vname) else None
        estimates = {k.split("/")[1]: None for k in derived if k.startswith("observer/")}
        if cond.has("estimate/pressure_a") and cond.has("estimate/pressure_b"):
            estimates["onboard"] = None
        start = _time.perf_counter()
        lag = max(0.1, 5.0 * g.dt)
        for name in estimates:
            for ch in "ab":
                est = derived[f"observer/{name}/pressure_{ch}"] if name != "onboard" else \
                    cond.channel(f"estimate/pressure_{ch}")
                for ref, channel in (("measured", f"pressure_{ch}"), ("truth", f"truth/pressure_{ch}")):
                    if not cond.has(channel) or (ref == "truth" and not cond.has("truth/pressure_a")):
                        continue
                    key = (name, ch, ref)
                    if key not in self.audits:
                        self.audits[key] = ChamberAudit(g.t0, g.dt, v is not None, max_lag=lag)
                    self.audits[key].feed(t, est, cond.channel(channel), v)
        self.timings["audit"] += _time.perf_counter() - start
        start = _time.perf_counter()
        for name in ("replay/pressure_a", "replay/pressure_b"):
            if name not in derived:
                continue
            ch = name[-1]
            for ref, channel in (("measured", f"pressure_{ch}"), ("truth", f"truth/pressure_{ch}")):
                if cond.has(channel):
                    self.predictions.setdefault((name, ref), PredictionStats()).feed(derived[name],
                                                                                    cond.channel(channel))
        self.timings["replay"] += _time.perf_counter() - start
        start = _time.perf_counter()
        if self.tracking is not None:
            self.tracking.feed(t, cond.channel("position_desired"), cond.channel("position"))
        if self.reservoir is not None:
            self.reservoir.feed(t, cond.channel("pressure_reservoir"), cond.channel("pressure_reservoir_desired"))
        for c in PEAK_PRESSURE_CHANNELS:
            if cond.has(c) and np.isfinite(cond.channel(c)).any():
                self.peak = max(self.peak if self.peak is not None else -math.inf,
                                float(np.nanmax(cond.channel(c))))
        self.timings["tracking"] += _time.perf_counter() - start

    # ------------------------------------------------------------------ windows

    def _setup(self, cond: Log) -> None:
        """What the first conditioned window decides: kind, observers, tracking, reservoir."""
        from pipeline.kinds import is_servo, log_kind
        from pipeline.replay.tracking import find_partner
        from pipeline.streaming.metrics import ReservoirStream, TrackingStream

        o, md, g = self.options, self.metadata, self.grid
        self.kind = log_kind(cond, self.rig, self.warnings)
        if not is_servo(self.kind):
            raise NotStreamable(f"kind {self.kind or 'unknown'!r} is not a servo run (its metrics are whole-log)")
        mode = str(md.get("mode", ""))
        if mode in ("sensors", "observer"):
            other = Path(o.partner) if o.partner is not None else find_partner(self.source, md.get("experiment"))
            if other is not None and other.is_file() and other.resolve() != self.source.resolve():
                NativeWindows(other).close()  # a partner that is no native MCAP: whole-log (NotStreamable)
                self.partner = other
        self.causal = tuple(n for n in o.observers if n != "ukf")
        if cond.has("position") and cond.has("position_desired"):
            s = self.settings
            start = g.t0 + o.settle + float(s.get("tracking_start", 0.0) or 0.0)
            freq = s.get("frequency") if s.get("reference") in ("sine", "square") else None
            self.tracking = TrackingStream(start, g.t_end, freq)
        if cond.has("pressure_reservoir") and cond.has("pressure_reservoir_desired"):
            self.reservoir = ReservoirStream(g.t0)

    def _init_state(self) -> None:
        from pipeline.condition.condition import analog_emulation_skip_reason

        self.deriv_info: dict[int, dict[str, Any]] = {}
        self.analog_skipped = analog_emulation_skip_reason(self.options.differentiator_cutoff, self.grid.dt)
        self.iir = None
        self.last_condition: dict[str, float] = {}
        self.observer_state: dict[str, tuple[float, float]] = {}
        self.observer_seconds: dict[str, float] = {}
        self.observer_skipped: dict[str, str] = {}
        self.observer_run = None
        self.replay = None
        self.replay_state = None
        self.audits: dict[tuple[str, str, str], Any] = {}
        self.predictions: dict[tuple[str, str], Any] = {}
        self.tracking = self.reservoir = None
        self.partner: Path | None = None
        self.peak: float | None = None
        self.velocity_name: str | None = None
        for k in ("ingest", "condition", "observe", "audit", "replay", "tracking"):
            self.timings.setdefault(k, 0.0)

    def frames(self):
        """The windows' output frames (kept rows, canonical column order), every accumulator fed on the way."""
        from pipeline.progress import bar

        self._init_state()
        n, size = self.n, self.window_samples
        bounds = list(range(0, n, size))
        reach = max(self.reach.values())
        for a in bar(bounds, "windows", self.options.progress):
            b = min(a + size, n)
            lo, hi = max(a - 2 * reach - 2, 0), min(b + 2 * reach + 1, n)
            start, read = _time.perf_counter(), self.timings["ingest"]
            cond = self._condition(lo, hi, a, b)
            self.timings["condition"] += _time.perf_counter() - start - (self.timings["ingest"] - read)
            if a == 0:
                self._setup(cond)
            keep = 1 if a > 0 else 0
            start = _time.perf_counter()
            derived = self._observe(cond, keep)
            if self.velocity_name is None and self.observer_run is not None:
                self.velocity_name = self.observer_run.inputs.get("sources", {}).get("velocity")
            self.timings["observe"] += _time.perf_counter() - start
            start = _time.perf_counter()
            derived.update(self._replay(cond, keep))
            self.timings["replay"] += _time.perf_counter() - start
            kept = Log(cond.data.iloc[keep:], self.metadata, [], self.reader.completeness)
            self._measure(kept, derived)
            frame = kept.data.assign(**derived) if derived else kept.data
            yield frame[[c for c in CHANNELS if c in frame.columns]]

    # ------------------------------------------------------------------ outputs and summary

    def run(self, tmp: Path, out: Path, names: dict[str, Any]) -> tuple[int, dict[str, Any], dict[str, Path], float | None]:
        """Every window through the writers into ``tmp``, then the summary; the outputs installed into ``out``."""
        from pipeline import __version__
        from pipeline.logformat import write_json_atomic
        from pipeline.outputs import install_outputs
        from pipeline.report.envelopes import ENVELOPES_NAME
        from pipeline.streaming.envelopes import EnvelopeAccumulator
        from pipeline.logformat.derived import rounded_frame
        from pipeline.streaming.writers import ParquetRows, write_derived_mcap_windows
        from pipeline.summary_schema import SCHEMA_VERSION, clean_json, validate_summary

        SUMMARY_NAME, PARQUET_NAME, MCAP_NAME, REPORT_NAME = (names[k] for k in ("summary", "parquet", "mcap",
                                                                                 "report"))
        o, md = self.options, self.metadata
        tag = {"schema_version": SCHEMA_VERSION, "software_version": __version__,
               "source_sha256": str(md.get("sha256")), "experiment": str(md.get("experiment"))}
        parquet = ParquetRows(tmp / PARQUET_NAME, tag, names["groups"])
        envelopes = EnvelopeAccumulator(self.n)  # the report's figures from bounded data (report/envelopes.py)
        writing = {"parquet": 0.0, "envelopes": 0.0}

        def written():
            for frame in self.frames():
                start = _time.perf_counter()
                rounded = rounded_frame(frame, names["groups"])  # the values derived.parquet holds, rounded once
                parquet.write(frame, rounded)
                writing["parquet"] += _time.perf_counter() - start
                start = _time.perf_counter()
                envelopes.feed(rounded[0])  # the report's envelopes of the same values
                writing["envelopes"] += _time.perf_counter() - start
                yield frame

        started, started_cpu = _time.perf_counter(), _time.process_time()
        frames = written()
        if o.write_mcap:
            first = next(frames)
            channels = [c for c in first.columns if c.split("/", 1)[0] in names["groups"]]

            def chained():
                yield first
                yield from frames

            write_derived_mcap_windows(tmp / MCAP_NAME, channels, chained(),
                                       {**tag, "rig": self.rig.name, "source_file": self.source.name})
        else:
            for _ in frames:
                pass
        parquet.close()
        start = _time.perf_counter()
        envelopes.write(tmp / ENVELOPES_NAME, {c: CHANNELS[c].unit for c in CHANNELS}, tag)
        writing["envelopes"] += _time.perf_counter() - start
        total = _time.perf_counter() - started
        stages = sum(self.timings[k] for k in ("ingest", "condition", "observe", "audit", "replay", "tracking"))
        self.timings["write_parquet"] = writing["parquet"]
        self.timings["write_envelopes"] = writing["envelopes"]
        if o.write_mcap:
            self.timings["write_mcap"] = max(total - stages - writing["parquet"] - writing["envelopes"], 0.0)
        self.timings["write_outputs"] = max(total - stages, 0.0)
        # CPU seconds of the whole window pass (every stage and writer; not split per stage)
        self.timings.setdefault("cpu", {})["windows"] = _time.process_time() - started_cpu
        analysis = self.analysis()
        outputs = {"summary": SUMMARY_NAME, "derived_parquet": PARQUET_NAME,
                   "derived_mcap": MCAP_NAME if o.write_mcap else None, "report": REPORT_NAME if o.report else None,
                   "envelopes": ENVELOPES_NAME}
        summary = clean_json(analysis.summary(outputs, dict(self.timings)))
        validate_summary(summary)
        write_json_atomic(summary, tmp / SUMMARY_NAME)
        report_seconds = None
        if o.report:
            from pipeline.report import render_report

            start = _time.perf_counter()
            render_report(tmp, tmp / REPORT_NAME)
            report_seconds = _time.perf_counter() - start
        files = [PARQUET_NAME, ENVELOPES_NAME] + ([MCAP_NAME] if o.write_mcap else []) + ([REPORT_NAME] if o.report else []) \
            + [SUMMARY_NAME]
        paths = install_outputs(tmp, out, files, names["known"], SUMMARY_NAME)
        return analysis.status, summary, paths, report_seconds

    def _condition_record(self) -> dict[str, Any]:
        from pipeline.condition.condition import CONDITION_CHANNELS
        from pipeline.condition.resample import GAP_FACTOR, GAP_SPREAD, HOLD_CHANNELS

        g, o = self.grid, self.options
        resample = {"rate_hz": g.rate, "start_time": g.t0, "samples": g.n,
                    "methods": {c: "zoh" if c in HOLD_CHANNELS else "linear" for c in self.reader.columns},
                    "gaps": {}, "metadata_gaps": [],
                    "gap_rule": f"interval > max({GAP_FACTOR:g} median, median + {GAP_SPREAD:g} robust sd)"}
        spec = g.spectrum
        segment = {"start_time": g.t0, "end_time": g.t_end, "samples": g.n, "noise_std": spec.noise_std,
                   "signal_bandwidth_hz": spec.bandwidth_hz, "velocity": self.deriv_info.get(1),
                   "acceleration": self.deriv_info.get(2)}
        names = ["condition/velocity", "condition/acceleration"] + \
            ([] if self.analog_skipped else ["condition/velocity_analog", "condition/acceleration_analog"])
        record = {"method": o.derivative_method, "source": "position", "analog_cutoff_hz": float(o.differentiator_cutoff),
                  "segments": [segment],
                  "channels": {k: {"unit": u, "description": d} for k, (u, d) in CONDITION_CHANNELS.items() if k in names}}
        if self.analog_skipped is not None:
            record["analog_skipped"] = self.analog_skipped
        return {"resample": resample, "derivatives": record}

    def metrics(self) -> tuple[dict[str, Any], list[str]]:
        """The summary's metrics (the whole-log keys) and the run's warnings."""
        from pipeline.analyse import pair_verdict

        o, g = self.options, self.grid
        warnings = list(self.warnings)
        if self.analog_skipped is not None:
            warnings.append(f"condition: {self.analog_skipped}")
        metrics: dict[str, Any] = {}
        run = self.observer_run
        if run is not None:
            warnings.extend(run.warnings)
        audit: dict[str, Any] = {}
        for (name, ch, ref), acc in self.audits.items():
            audit.setdefault(name, {}).setdefault(ch, {})[ref] = acc.result()
        metrics["observers"] = audit
        skipped = dict(self.observer_skipped)
        if "ukf" in o.observers:
            u = o.ukf_max_samples
            if u is not None and g.n > u:  # observe/offline.py's reason
                skipped["ukf"] = (f"log has {g.n} samples, more than ukf_max_samples = {u} "
                                  "(the filterpy UKF runs ~5 000 samples/s); pass ukf_max_samples=None to run it")
            else:
                skipped["ukf"] = ("not run by the streaming run (--chunk-seconds): the UKF's covariance state is "
                                  "not carried between windows; run the log without --chunk-seconds")
                warnings.append(f"streaming: {skipped['ukf']}")
        metrics["observers_skipped"] = skipped
        inputs = dict(run.inputs) if run is not None else {}
        inputs.update(samples=g.n, ukf_max_samples=o.ukf_max_samples,
                      samples_per_second={k: (g.n / s if s > 0 else None) for k, s in self.observer_seconds.items()})
        metrics["observer_inputs"] = inputs
        audit_skipped = {}
        if "pressure_a" not in self.reader.columns or "pressure_b" not in self.reader.columns:
            audit_skipped["measured"] = ("no measured chamber pressures (pressure_a / pressure_b): observer-mode run, "
                                         "the transducers were unplugged")
        if "truth/pressure_a" not in self.reader.columns or "truth/pressure_b" not in self.reader.columns:
            audit_skipped["truth"] = "no truth/pressure_* channels (a rig log)"
        metrics["audit_skipped"] = audit_skipped
        rep = self.replay
        if rep is not None:
            warnings.extend(rep.warnings)
            replay = dict(rep.metrics)
            for name in ("replay/pressure_a", "replay/pressure_b"):
                for ref in ("measured", "truth"):
                    if (name, ref) in self.predictions and name in replay:
                        replay[name] = dict(replay[name], **{ref: self.predictions[(name, ref)].result()})
            metrics["replay"] = replay
            metrics["replay_skipped"] = rep.skipped
        if self.tracking is not None:
            tracking = self.tracking.result()
            metrics["tracking"] = tracking
            light = Log(pd.DataFrame(index=pd.Index([], name="time")), self.metadata, [], self.reader.completeness)
            if self.partner is not None:
                from pipeline.streaming.metrics import partner_pair

                pair = partner_pair(self.partner, str(self.metadata.get("mode", "")), tracking, self.settings,
                                    o.settle, float(o.chunk_seconds))
            else:
                pair = pair_verdict(self.source, light, tracking, self.settings, o.settle, o.partner, o.config)
            if pair is not None:
                metrics["pair"] = pair
        if self.peak is not None:
            metrics["peak_pressure"] = self.peak
        if self.reservoir is not None:
            metrics["reservoir"] = self.reservoir.result()
        return metrics, warnings

    def analysis(self):
        """The :class:`pipeline.analyse.Analysis` of the run (its log: no rows, the metadata only)."""
        from pipeline.analyse import Analysis
        from pipeline.condition.plausibility import reasons as plausibility_reasons
        from pipeline.criteria import VERDICTS, evaluate, load_criteria, run_verdict
        from pipeline.summary_schema import clean_json

        o = self.options
        md = dict(self.metadata, condition=self._condition_record())
        metrics, warnings = self.metrics()
        crit = load_criteria(o.criteria)
        context = {"rig_kind": self.rig_info["kind"], "kind": self.kind, "settings": self.settings,
                   "sample_time": 1.0 / self.grid.rate, "implausible": plausibility_reasons({})}
        entries = evaluate(clean_json(metrics), context, crit)
        verdict = run_verdict(entries)
        light = Log(pd.DataFrame(index=pd.Index([], name="time")), md, [], self.reader.completeness)
        return Analysis(self.source, light, self.rig, self.rig_info, o, crit, self.kind, self.settings, warnings,
                        metrics, {}, entries, VERDICTS[verdict], verdict, self.timings)


__all__ = ["WindowRun", "MESSAGE_SAMPLES"]
