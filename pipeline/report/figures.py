"""Figures of one run for the per-log report (and the figure book).

Pure functions of a run's outputs: ``summary.json`` (a dict) and ``derived.parquet`` (a DataFrame, SI, column
``time`` [s]).  :func:`report_figures` picks the figures by ``summary["experiment"]["kind"]``.

Rules (issue 5):

- data stay SI; display units come from pint (:mod:`pipeline.units`) at the edge: pressures kPa (absolute),
  observer errors atm (the dissertation's unit), positions mm, velocities mm/s, flows g/s;
- every trace goes through :func:`envelope` (display-only min/max downsampling: spikes survive, NaN gaps stay
  gaps); no metric is ever computed from downsampled data;
- every number written on a figure (convergence times, RMS, NRMSE, bandwidth, C_d) is read from the summary,
  never recomputed here;
- figures are plain :class:`matplotlib.figure.Figure` objects on the Agg canvas (no pyplot state, nothing to
  leak between runs), 90 dpi, ``constrained_layout`` off (one fixed layout; no tight_layout loops).

The drawing kit (envelope, display units, styles, figure factory) is :mod:`pipeline.report.plotting`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from pipeline.kinds import SERVO_KINDS, SINGLE_VOLUME_KINDS
from pipeline.report.plotting import (
    _A,
    _DESIRED,
    _DP,
    _ESTIMATE,
    _MARK,
    _MEASURED,
    _P,
    _Q,
    _TRUTH,
    _V,
    _X,
    DERIVED_NAME,
    ReportFigure,
    _factor,
    _fmt,
    _legend,
    _new_figure,
    _time_label,
    _Trace,
    _unit_label,
    _valve_spans,
    envelope,
    load_derived,
    load_plot_data,
    make_trace,
)
from pipeline.report.envelopes import OBSERVER_CHANNELS
from pipeline.report.tables import lookup

__all__ = [
    "DERIVED_NAME",
    "OBSERVER_CHANNELS",
    "ReportFigure",
    "envelope",
    "load_derived",
    "load_plot_data",
    "report_figures",
]

_OBSERVER_TITLES = {"energy": "energy-based observer", "force_error": "force-error observer",
                    "ukf": "UKF (baseline)", "onboard": "on-board observer (rig's estimate/*)"}


# ---------------------------------------------------------------------------------------------- builders


def _observer_figure(summary: Mapping[str, Any], tr: _Trace, name: str) -> ReportFigure | None:
    """Observed vs measured (and truth) pressure of both chambers, error below, convergence marked."""
    audits = lookup(summary, "metrics", "observers", name) or {}
    prefix = OBSERVER_CHANNELS.get(name)
    if prefix is None or not any(tr.has(prefix + ch) for ch in "ab"):
        return None
    fig, axes = _new_figure(2, 2, size=(10.0, 5.4), heights=(2.0, 1.0))
    notes = []
    for col, ch in enumerate("ab"):
        ax, ax_e = axes[0, col], axes[1, col]
        est_name = prefix + ch
        if not tr.has(est_name):
            ax.set_title(y=1.0, pad=3, label=f"chamber {ch.upper()}: no {est_name}", fontsize=9)
            continue
        est = tr.values(est_name)
        meas_name, truth_name = f"pressure_{ch}", f"truth/pressure_{ch}"
        if tr.has(meas_name):
            tr.plot(ax, tr.values(meas_name), "Pa", _P, "measured", _MEASURED)
        tr.plot(ax, est, "Pa", _P, _OBSERVER_TITLES.get(name, name), _ESTIMATE)
        if tr.has(truth_name):
            tr.plot(ax, tr.values(truth_name), "Pa", _P, "truth (emulator)", _TRUTH)
        # the error against the reference the audit used for the criteria: measured, else truth
        ref = "measured" if tr.has(meas_name) else "truth" if tr.has(truth_name) else None
        if ref is not None:
            ref_values = tr.values(meas_name if ref == "measured" else truth_name)
            tr.plot(ax_e, est - ref_values, "Pa", _DP, f"estimate - {ref}", _ESTIMATE)
            ax_e.axhline(0.0, color="0.4", lw=0.5)
            audit = lookup(audits, ch, ref) or {}
            band = audit.get("absolute_band")
            if band is not None:
                for sign in (-1, 1):
                    ax_e.axhline(sign * band * _factor("Pa", _DP), color="0.5", lw=0.5, ls="--")
            conv = audit.get("convergence_time_absolute")
            if conv is not None:
                x = tr.t[0] + float(conv) if tr.t.size else float(conv)
                for a in (ax, ax_e):
                    line = a.axvline(x, **_MARK)
                    line.set_gid(f"convergence_{ch}")
                ax.text(x, 0.02, f" converged {conv:.3f} s", transform=ax.get_xaxis_transform(), fontsize=7,
                        color="tab:red", va="bottom")
                notes.append(f"{ch.upper()} {conv:.3f} s")
            else:
                notes.append(f"{ch.upper()} never" if audit else f"{ch.upper()} not audited")
            after = audit.get("after_convergence") or {}
            if after.get("max_abs") is not None:
                ax_e.set_title(y=1.0, pad=3, label=f"after convergence: max |e| {_fmt(after['max_abs'], 'Pa', _DP)}, "
                               f"RMS {_fmt(after.get('rms'), 'Pa', _DP)} (vs {ref})", fontsize=8)
            ax_e.set_ylabel(f"error [{_DP}]", fontsize=8)
        ax.set_title(y=1.0, pad=3, label=f"chamber {ch.upper()}", fontsize=9)
        ax.set_ylabel(f"pressure [{_P} abs]", fontsize=8)
        _legend(ax)
        _time_label(ax_e)
    title = f"Chamber pressures: {_OBSERVER_TITLES.get(name, name)}"
    fig.suptitle(title, fontsize=10)
    ref_words = "the measured (filtered transducer) pressure" if tr.has("pressure_a") else \
        "the emulator's true pressure (no transducers on this run)"
    caption = (f"{_OBSERVER_TITLES.get(name, name).capitalize()} vs {ref_words}, chambers A and B, with the error "
               f"below (dashed: the ±0.1 atm convergence band). Red dotted line: convergence time "
               f"(summary convergence_time_absolute): {', '.join(notes) or 'not audited'}.")
    return ReportFigure(f"pressure_{name}", title, fig, caption)


def _position_figure(summary: Mapping[str, Any], tr: _Trace) -> ReportFigure | None:
    if not tr.has("position"):
        return None
    tracking = lookup(summary, "metrics", "tracking") or {}
    has_desired = tr.has("position_desired")
    fig, axes = _new_figure(2 if has_desired else 1, heights=(2.0, 1.0) if has_desired else None)
    ax = axes[0, 0]
    x = tr.values("position")
    if has_desired:
        tr.plot(ax, tr.values("position_desired"), "m", _X, "desired", _DESIRED)
    tr.plot(ax, x, "m", _X, "actual", _MEASURED)
    if tr.has("truth/position") and not has_desired:
        tr.plot(ax, tr.values("truth/position"), "m", _X, "truth (emulator)", _TRUTH)
    ax.set_ylabel(f"position [{_X}]", fontsize=8)
    _legend(ax)
    caption = "Piston position"
    if has_desired:
        ax_e = axes[1, 0]
        tr.plot(ax_e, x - tr.values("position_desired"), "m", _X, "actual - desired", _ESTIMATE)
        ax_e.axhline(0.0, color="0.4", lw=0.5)
        ax_e.set_ylabel(f"error [{_X}]", fontsize=8)
        start, end = tracking.get("window_start"), tracking.get("window_end")
        if start is not None and end is not None:
            for a in (ax, ax_e):
                a.axvspan(start, end, color="0.85", alpha=0.35, lw=0)
        ax_e.set_title(y=1.0, pad=3, label=f"tracking error in the shaded window: RMS {_fmt(tracking.get('rms_error'), 'm', _X)}, "
                       f"max {_fmt(tracking.get('max_error'), 'm', _X)}", fontsize=8)
        _time_label(ax_e)
        caption = (f"Desired vs actual position with the tracking error below; the shaded window is the one the "
                   f"summary's tracking metrics cover (RMS {_fmt(tracking.get('rms_error'), 'm', _X)}, "
                   f"max {_fmt(tracking.get('max_error'), 'm', _X)}).")
        exc = tracking.get("excitation") or {}
        if exc.get("amplitude_ratio") is not None:
            caption += (f" Amplitude ratio {exc['amplitude_ratio']:.3f}, phase {exc.get('phase_deg', float('nan')):.1f}°"
                        f" at {exc.get('frequency', float('nan')):g} Hz.")
    else:
        _time_label(ax)
        caption += " (no desired position in this log)."
    title = "Position: desired vs actual" if has_desired else "Position"
    fig.suptitle(title, fontsize=10)
    return ReportFigure("position", title, fig, caption)


def _reservoir_figure(summary: Mapping[str, Any], tr: _Trace) -> ReportFigure | None:
    if not tr.has("pressure_reservoir"):
        return None
    res = lookup(summary, "metrics", "reservoir") or {}
    fig, axes = _new_figure(1, size=(9.0, 3.4))
    ax = axes[0, 0]
    if tr.has("pressure_reservoir_desired"):
        tr.plot(ax, tr.values("pressure_reservoir_desired"), "Pa", _P, "desired", _DESIRED)
    tr.plot(ax, tr.values("pressure_reservoir"), "Pa", _P, "actual", _MEASURED)
    if tr.has("truth/pressure_reservoir"):
        tr.plot(ax, tr.values("truth/pressure_reservoir"), "Pa", _P, "truth (emulator)", _TRUTH)
    rise = res.get("rise_time")
    if rise is not None:
        line = ax.axvline((tr.t[0] if tr.t.size else 0.0) + rise, **_MARK)
        line.set_gid("rise_time")
        ax.text(line.get_xdata()[0], 0.02, f" 95% rise {rise:.3f} s", transform=ax.get_xaxis_transform(),
                fontsize=7, color="tab:red")
    ax.set_ylabel(f"pressure [{_P} abs]", fontsize=8)
    _time_label(ax)
    _legend(ax, loc="lower right")
    title = "Reservoir pressure: desired vs actual"
    fig.suptitle(title, fontsize=10)
    caption = (f"Reservoir pressure against its set point. Rise time to 95% {_fmt(rise, 's', 's', 3)}; after it "
               f"max deviation {_fmt(res.get('max_deviation'), 'Pa', _P, 1)}, RMS "
               f"{_fmt(res.get('rms_deviation'), 'Pa', _P, 1)} (summary metrics.reservoir).")
    return ReportFigure("reservoir", title, fig, caption)


_REPLAY_UNITS = {"pressure": ("Pa", _P, "pressure [kPa abs]"), "mass_flow": ("kg/s", _Q, "mass flow [g/s]")}


def _replay_figure(summary: Mapping[str, Any], tr: _Trace, *, valves: bool) -> ReportFigure | None:
    """Each replay/* channel vs its measured (and truth) channel; valve openings shaded for Ch. II runs."""
    channels = [c for c in tr.columns if c.startswith("replay/")]
    if not channels:
        return None
    replay = lookup(summary, "metrics", "replay") or {}
    fig, axes = _new_figure(len(channels), size=(9.0, 1.2 + 2.3 * len(channels)))
    notes = []
    for ax, name in zip(axes[:, 0], channels):
        base = name.split("/", 1)[1]
        si, unit, ylabel = _REPLAY_UNITS["mass_flow" if base.startswith("mass_flow") else "pressure"]
        info = replay.get(name) or {}
        measured = info.get("measured_channel") or base
        truth = info.get("truth_channel") or f"truth/{base}"
        if tr.has(measured):
            tr.plot(ax, tr.values(measured), si, unit, f"measured ({measured})", _MEASURED)
        tr.plot(ax, tr.values(name), si, unit, "replay prediction", _ESTIMATE)
        if tr.has(truth):
            tr.plot(ax, tr.values(truth), si, unit, "truth (emulator)", _TRUTH)
        if valves:
            _valve_spans(ax, tr, "inlet_valve", "tab:orange", "inlet valve open")
            _valve_spans(ax, tr, "exhaust_valve", "tab:purple", "exhaust valve open")
        parts = [f"NRMSE vs {ref} {100 * info[ref]['nrmse']:.1f}%" for ref in ("measured", "truth")
                 if isinstance(info.get(ref), Mapping) and info[ref].get("nrmse") is not None]
        ax.set_title(y=1.0, pad=3, label=f"{base}: " + ("; ".join(parts) or "no reference"), fontsize=8)
        notes.append(f"{base} " + (", ".join(parts) or "no reference"))
        ax.set_ylabel(ylabel, fontsize=8)
        _legend(ax, loc="best")
    _time_label(axes[-1, 0])
    title = "Replay prediction vs measured"
    fig.suptitle(title + (f" — {replay['model']}" if replay.get("model") else ""), fontsize=10)
    caption = ("Model replay driven by the logged inputs, against the measured channel (truth thin, emulated logs "
               "only)" + ("; shaded: valve commands open" if valves else "") + ". NRMSE from the summary: "
               + "; ".join(notes) + ".")
    return ReportFigure("replay", title, fig, caption)


def _derivatives_figure(summary: Mapping[str, Any], tr: _Trace) -> ReportFigure | None:
    """Reconstructed (condition/*) vs logged (and truth) velocity and acceleration."""
    pairs = [(q, si, unit) for q, si, unit in (("velocity", "m/s", _V), ("acceleration", "m/s**2", _A))
             if tr.has(f"condition/{q}")]
    if not pairs:
        return None
    fig, axes = _new_figure(len(pairs), size=(9.0, 1.2 + 2.3 * len(pairs)))
    for ax, (q, si, unit) in zip(axes[:, 0], pairs):
        if tr.has(q):
            tr.plot(ax, tr.values(q), si, unit, f"logged ({q})", _MEASURED)
        tr.plot(ax, tr.values(f"condition/{q}"), si, unit, f"reconstructed (condition/{q})", _ESTIMATE)
        if tr.has(f"truth/{q}"):
            tr.plot(ax, tr.values(f"truth/{q}"), si, unit, "truth (emulator)", _TRUTH)
        ax.set_ylabel(f"{q} [{_unit_label(unit)}]", fontsize=8)
        _legend(ax)
    _time_label(axes[-1, 0])
    sources = lookup(summary, "metrics", "observer_inputs", "sources") or {}
    title = "Velocity and acceleration: reconstructed vs logged"
    fig.suptitle(title, fontsize=10)
    caption = ("Velocity and acceleration reconstructed from the position by the condition stage, against the "
               "logged channels where the log has them (truth thin, emulated logs only)."
               + (f" The observers were fed {sources['velocity']}." if sources.get("velocity") else ""))
    return ReportFigure("derivatives", title, fig, caption)


def _bode_figure(summary: Mapping[str, Any]) -> ReportFigure | None:
    fr = lookup(summary, "metrics", "frequency_response") or {}
    f = np.asarray(fr.get("frequency") or [], dtype=float)
    mag = np.asarray(fr.get("magnitude") or [], dtype=float)
    if f.size == 0 or mag.size != f.size:
        return None
    phase = np.asarray(fr.get("phase_deg") or [np.nan] * f.size, dtype=float)
    fig, axes = _new_figure(2, size=(8.0, 5.0))
    ax_m, ax_p = axes[0, 0], axes[1, 0]
    ax_m.semilogx(f, 20.0 * np.log10(mag), "o-", ms=3, lw=1.0, color="tab:blue", label="|H| position/desired")
    ax_m.axhline(-3.0103, color="0.4", lw=0.6, ls="--", label="-3 dB")
    ax_p.semilogx(f, phase, "o-", ms=3, lw=1.0, color="tab:blue")
    bw, above = fr.get("bandwidth"), fr.get("bandwidth_above")
    if bw is not None:
        for a in (ax_m, ax_p):
            a.axvline(bw, **_MARK).set_gid("bandwidth")
        text = f"bandwidth {bw:.2f} Hz"
    elif above is not None:
        text = f"|H| stays above -3 dB up to {above:.2f} Hz (bandwidth above that)"
    else:
        text = "bandwidth not determined"
    ax_m.set_title(y=1.0, pad=3, label=text + (f"; low-frequency gain {fr['low_frequency_gain']:.3f}"
                           if fr.get("low_frequency_gain") is not None else ""), fontsize=8)
    ticks = [v for v in (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0) if f[0] <= v <= f[-1]]
    for a in (ax_m, ax_p):
        a.set_xticks(ticks, [f"{v:g}" for v in ticks])
        a.minorticks_off()
    ax_m.set_ylabel("magnitude [dB]", fontsize=8)
    ax_p.set_ylabel("phase [deg]", fontsize=8)
    ax_p.set_xlabel("frequency [Hz]", fontsize=8)
    _legend(ax_m, loc="lower left")
    title = "Frequency response (Bode)"
    fig.suptitle(title, fontsize=10)
    caption = (f"Welch estimate of position / desired position over the sweep, bins with coherence >= "
               f"{fr.get('min_coherence', 0.8)} ({f.size} bins, {fr.get('f_min', f[0]):g}-{fr.get('f_max', f[-1]):g} Hz)."
               f" {text.capitalize()} (summary metrics.frequency_response).")
    return ReportFigure("bode", title, fig, caption)


def _water_figure(summary: Mapping[str, Any]) -> ReportFigure | None:
    wc = lookup(summary, "metrics", "replay", "water_calibration") or {}
    openings = wc.get("openings") or []
    if not openings:
        return None
    dp = np.array([o.get("pressure_drop", np.nan) for o in openings], dtype=float)
    meas = np.array([o.get("measured", np.nan) for o in openings], dtype=float)
    fig, axes = _new_figure(1, size=(7.0, 4.2))
    ax = axes[0, 0]
    kp, gs = _factor("Pa", _P), _factor("kg/s", _Q)
    ax.plot(dp * kp, meas * gs, "o", ms=5, color="0.15", label="measured (per opening)", zorder=3)
    # eq. 4 curves m = C_d A sqrt(2 rho dp) with the summary's C_d values, area and density
    area, rho = wc.get("inlet_area"), wc.get("density")
    if area is not None and rho is not None and np.isfinite(dp).any():
        grid = np.linspace(0.0, np.nanmax(dp) * 1.05, 100)
        for cd, style, label in ((wc.get("cd_fit"), _ESTIMATE, "fit"), (wc.get("cd_rig"), _DESIRED, "rig")):
            if cd is not None:
                ax.plot(grid * kp, cd * area * np.sqrt(2.0 * rho * grid) * gs, label=f"eq. 4, {label} C_d = {cd:.3f}",
                        **style)
    ax.set_xlabel(f"pressure drop [{_P}]", fontsize=8)
    ax.set_ylabel(f"water mass flow [{_Q}]", fontsize=8)
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    _legend(ax, loc="lower right")
    fitted = wc.get("fitted") or {}
    title = "Water calibration: flow vs pressure drop"
    fig.suptitle(title, fontsize=10)
    cd_fit = wc.get("cd_fit")
    caption = (f"Mass flow of each valve opening against its pressure drop, with eq. 4 for the fitted "
               f"C_d = {cd_fit:.4f} and the rig's {wc.get('cd_rig', float('nan')):.3f}" if cd_fit is not None else
               "Mass flow of each valve opening against its pressure drop")
    if fitted.get("nrmse") is not None:
        caption += f"; fit NRMSE {100 * fitted['nrmse']:.1f}% over {len(openings)} openings"
    caption += " (summary metrics.replay.water_calibration)."
    return ReportFigure("water_calibration", title, fig, caption)


def _signals_figure(summary: Mapping[str, Any], tr: _Trace) -> ReportFigure | None:
    """Measured pressures and flows of an open-loop run against time, valve openings shaded."""
    groups = [(c, "Pa", _P) for c in ("pressure_tank", "pressure_vessel", "pressure_a", "pressure_b") if tr.has(c)]
    flows = [(c, "kg/s", _Q) for c in ("mass_flow_inlet",) if tr.has(c)]
    if not groups and not flows:
        return None
    rows = [r for r in (groups, flows) if r]
    fig, axes = _new_figure(len(rows), size=(9.0, 1.2 + 2.3 * len(rows)))
    colors = ["0.15", "tab:blue", "tab:brown", "tab:cyan"]
    for ax, row in zip(axes[:, 0], rows):
        for (c, si, unit), color in zip(row, colors):
            tr.plot(ax, tr.values(c), si, unit, c, {"color": color, "lw": 1.0})
        _valve_spans(ax, tr, "inlet_valve", "tab:orange", "inlet valve open")
        _valve_spans(ax, tr, "exhaust_valve", "tab:purple", "exhaust valve open")
        ax.set_ylabel("pressure [kPa abs]" if row is groups else "mass flow [g/s]", fontsize=8)
        _legend(ax, loc="best")
    _time_label(axes[-1, 0])
    title = "Measured signals"
    fig.suptitle(title, fontsize=10)
    caption = "Measured pressures and flows against time; shaded: valve commands open."
    return ReportFigure("signals", title, fig, caption)


# ---------------------------------------------------------------------------------------------- entry


def _observer_names(summary: Mapping[str, Any], tr: _Trace) -> list[str]:
    """Observers that ran (summary order energy, force_error, ukf, onboard), else those with channels."""
    ran = lookup(summary, "metrics", "observers")
    names = list(ran) if isinstance(ran, Mapping) else []
    names += [n for n, p in OBSERVER_CHANNELS.items() if n not in names and (tr.has(p + "a") or tr.has(p + "b"))]
    order = list(OBSERVER_CHANNELS)
    return sorted(names, key=lambda n: order.index(n) if n in order else len(order))


def report_figures(summary: Mapping[str, Any], derived: Any, *,
                   max_points: int = 2000) -> list[ReportFigure]:
    """The figures of one run, in report order, chosen by ``summary["experiment"]["kind"]``.

    - servo kinds (``pneumatic_servo``, ``chemofluidic_servo``): one ``pressure_<observer>`` figure per observer
      that ran (chambers A and B, error, convergence marked), ``position``, ``reservoir`` (Ch. IV), ``replay``,
      ``derivatives``, ``bode`` (sweeps);
    - Ch. II kinds (``fixed_vessel``, ``held_cylinder``, ``variable_stroke``): ``replay`` with the valve commands
      shaded, ``position`` and ``derivatives`` where the log has a position;
    - ``water_calibration``: ``water_calibration`` (flow vs pressure drop) and ``signals``;
    - any other kind: every figure whose channels or summary entries exist.

    Args:
        summary: the run's summary.json.
        derived: :func:`load_plot_data` of the run folder: :func:`load_derived`'s DataFrame, or a long
            streamed run's envelopes (:mod:`pipeline.report.envelopes`, the same figures from bounded data).
        max_points: display budget per trace (:func:`envelope`).
    """
    kind = lookup(summary, "experiment", "kind")
    tr = make_trace(derived, max_points)
    builders: list[Callable[[], ReportFigure | None]]
    observers = [lambda n=n: _observer_figure(summary, tr, n) for n in _observer_names(summary, tr)]
    if kind in SERVO_KINDS:
        builders = [*observers, lambda: _position_figure(summary, tr), lambda: _reservoir_figure(summary, tr),
                    lambda: _replay_figure(summary, tr, valves=False), lambda: _derivatives_figure(summary, tr),
                    lambda: _bode_figure(summary)]
    elif kind in SINGLE_VOLUME_KINDS:
        builders = [lambda: _replay_figure(summary, tr, valves=True), lambda: _position_figure(summary, tr),
                    lambda: _derivatives_figure(summary, tr)]
    elif kind == "water_calibration":
        builders = [lambda: _water_figure(summary), lambda: _signals_figure(summary, tr)]
    else:
        valves = tr.has("inlet_valve") or tr.has("exhaust_valve")
        builders = [*observers, lambda: _position_figure(summary, tr), lambda: _reservoir_figure(summary, tr),
                    lambda: _replay_figure(summary, tr, valves=valves), lambda: _derivatives_figure(summary, tr),
                    lambda: _bode_figure(summary), lambda: _water_figure(summary),
                    lambda: _signals_figure(summary, tr)]
    from pipeline.report.nonservo_figures import extra_figures  # force, friction map, leak-down (issue 10)

    return [fig for fig in (b() for b in builders) if fig is not None] + extra_figures(summary, tr)
