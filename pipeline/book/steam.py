"""Book family II-steam: the real-steam model (ours) beside the dissertation's energy balance on the Ch. II vessel runs.

For every shipped vessel run of the family, the run's own inputs (the logged inlet-valve windows and
duration) drive :func:`pipeline.replay.steam_vessel.simulate_vessel_fill` with both models, on an
adiabatic wall and on the area-scaled wall law with the identified h (``replay/wall_heat_ch2_vessel.toml``);
tank pressure the rig's nominal 690 kPa gauge for both.  The numbers go into the run's summary (in memory,
``metrics.real_steam``) so that ``claims.toml`` scores them like every other claim, and into an HTML
section (table, figure, the Ch. IV reservoir section of :mod:`pipeline.book.steam_reservoir`) shown on the
family page.  Nothing is typed: every number on
the page is computed here.
"""

from __future__ import annotations

import html
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FAMILY_ID", "add_steam_metrics", "steam_metrics", "steam_section"]

FAMILY_ID = "II-steam"
#: Tolerance of the book's fills (the tests use the module default 1e-8).
BOOK_RTOL = 1e-6


def _wall_h() -> float:
    from pipeline.replay.identify_heat import read_wall_heat

    path = Path(__file__).resolve().parent.parent / "replay" / "wall_heat_ch2_vessel.toml"
    return float(read_wall_heat(path).heat_transfer_coefficient)


def _condensation(f) -> tuple[float | None, float]:
    lf = np.nan_to_num(f.liquid_fraction)
    wet = np.flatnonzero(lf > 0.0)
    return (float(f.time[wet[0]]) if wet.size else None), float(lf[-1])


def steam_metrics(source: Path) -> dict[str, Any]:
    """Both models on one vessel log's inputs: pressure per kg, peak temperature, condensation (SI)."""
    from pipeline.ingest import read_log
    from pipeline.physics.params import load_rig
    from pipeline.physics.wall_heat import closed_cylinder_wall_area
    from pipeline.replay.steam_vessel import VesselFillInputs, simulate_vessel_fill, valve_windows
    from pipeline.replay.wall_heat import VESSEL_ASPECT

    log = read_log(source)
    rig = load_rig("ch2_vessel")
    t = log.data.index.to_numpy(dtype=float)
    windows = valve_windows(t - t[0], log.data["inlet_valve"].to_numpy(dtype=float))
    if not windows:
        return {"skipped": f"{source.name}: the inlet valve never opens"}
    close = windows[-1][1]
    area = float(closed_cylinder_wall_area(rig.volume, VESSEL_ASPECT))
    out: dict[str, Any] = {"valve_windows": [list(w) for w in windows], "wall_heat_transfer_coefficient": _wall_h()}
    for wall, h in (("adiabatic", 0.0), ("wall", out["wall_heat_transfer_coefficient"])):
        inputs = VesselFillInputs(windows, float(t[-1] - t[0]), rig.propellant.tank_pressure, h, area)
        fills = {m: simulate_vessel_fill(rig, inputs, m, rtol=BOOK_RTOL) for m in ("dissertation", "real_steam")}
        per_kg = {}
        for m, f in fills.items():
            k = int(np.searchsorted(f.time, close))
            per_kg[m] = float((f.pressure[k] - f.pressure[0]) / f.mass_in[k])
            onset, liquid_end = _condensation(f)
            out[f"{m}_{wall}"] = {"pressure_per_kg": per_kg[m], "peak_temperature": float(np.max(f.temperature)),
                                  "peak_pressure": float(np.max(f.pressure)), "mass_in": float(f.mass_in[-1]),
                                  "pressure_end": float(f.pressure[-1]), "condensation_onset": onset,
                                  "liquid_fraction_end": liquid_end}
            out.setdefault("series", {})[f"{m}_{wall}"] = (f.time, f.pressure, f.temperature)
        out[f"pressure_per_kg_ratio_{wall}"] = per_kg["dissertation"] / per_kg["real_steam"]
    return out


def add_steam_metrics(summaries: dict[str, dict[str, Any]], records: Mapping[str, Any],
                      experiments: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """``metrics.real_steam`` into the summaries (copies) of the runs of ``experiments``; experiment -> metrics."""
    by_experiment: dict[str, dict[str, Any]] = {}
    for key in sorted(summaries):
        rec = records.get(key)
        if rec is None or rec.experiment not in experiments:
            continue
        if rec.experiment not in by_experiment:
            by_experiment[rec.experiment] = steam_metrics(Path(rec.source))
        summary = dict(summaries[key])
        metrics = dict(summary.get("metrics") or {})
        metrics["real_steam"] = {k: v for k, v in by_experiment[rec.experiment].items() if k != "series"}
        summary["metrics"] = metrics
        summaries[key] = summary
    return by_experiment


def _figure_uri(series: Mapping[str, Any], experiment: str) -> str:
    from matplotlib.figure import Figure

    from pipeline.report.html import png_data_uri

    fig = Figure(figsize=(9.0, 3.2), dpi=90, layout="constrained")
    ax_p, ax_t = fig.subplots(1, 2)
    styles = {"dissertation_adiabatic": ("#c02020", "--"), "real_steam_adiabatic": ("#1a5fb4", "--"),
              "dissertation_wall": ("#c02020", "-"), "real_steam_wall": ("#1a5fb4", "-")}
    for key, (t, p, temp) in series.items():
        color, ls = styles[key]
        ax_p.plot(t, p / 1e3, color=color, linestyle=ls, label=key.replace("_", " "))
        ax_t.plot(t, temp, color=color, linestyle=ls)
    ax_p.set_xlabel("time [s]"), ax_p.set_ylabel("pressure [kPa abs]"), ax_p.legend(fontsize=7)
    ax_t.set_xlabel("time [s]"), ax_t.set_ylabel("gas temperature [K]")
    ax_p.set_title(experiment, fontsize=8, loc="left")
    return png_data_uri(fig, dpi=90)


def steam_section(by_experiment: Mapping[str, Mapping[str, Any]], reservoir_source: Path | None = None) -> str:
    """The HTML shown on the II-steam page below the generic claim table; ``reservoir_source``: the Ch. IV log
    whose operating point the reservoir section uses (:mod:`pipeline.book.steam_reservoir`; None: not computed)."""
    from pipeline.book.steam_reservoir import reservoir_metrics, reservoir_section

    rows = []
    for exp in sorted(by_experiment):
        m = by_experiment[exp]
        if "skipped" in m:
            rows.append(f"<tr><td>{html.escape(exp)}</td><td colspan='9'>{html.escape(m['skipped'])}</td></tr>")
            continue
        for wall in ("adiabatic", "wall"):
            d, s = m[f"dissertation_{wall}"], m[f"real_steam_{wall}"]
            onset = "none" if s["condensation_onset"] is None else f"from {s['condensation_onset']:.2f} s"
            label = wall if wall == "adiabatic" else f"h {m['wall_heat_transfer_coefficient']:.2f} W/(m2 K)"
            rows.append(
                f"<tr><td>{html.escape(exp)}</td><td>{label}</td><td>{d['pressure_per_kg'] / 1e9:.3f}</td>"
                f"<td>{s['pressure_per_kg'] / 1e9:.3f}</td>"
                f"<td>{m[f'pressure_per_kg_ratio_{wall}']:.2f}</td><td>{d['peak_temperature']:.0f}</td>"
                f"<td>{s['peak_temperature']:.0f}</td>"
                f"<td>{d['peak_pressure'] / 1e3:.0f} / {s['peak_pressure'] / 1e3:.0f}"
                f"</td><td>{d['mass_in'] * 1e3:.3f} / {s['mass_in'] * 1e3:.3f}</td>"
                f"<td>{onset}; liquid {100 * s['liquid_fraction_end']:.0f} % at the end</td></tr>")
    parts = []
    for wall, label in (("adiabatic", "adiabatic wall"), ("wall", "identified wall h")):
        per_run = {exp: m[f"pressure_per_kg_ratio_{wall}"] for exp, m in sorted(by_experiment.items())
                   if "skipped" not in m}
        if not per_run:
            continue
        off = [exp for exp, r in per_run.items() if not 2.5 <= r < 3.5]
        parts.append(f"{label}: {min(per_run.values()):.2f} to {max(per_run.values()):.2f}, "
                     + ("rounds to 3 on every run (reproduced)" if not off else
                        f"rounds to 3 on {len(per_run) - len(off)} of {len(per_run)} runs (not reproduced on "
                        f"{', '.join(off)})"))
    verdict = ("not computed" if not parts else
               "the ratio of the dissertation's pressure per kg of propellant to the real-steam model's is "
               + "; ".join(parts)
               + ". \"About 3\" is read as rounding to 3 (2.5 to 3.5). The ratio is below 3 because the vessel "
                 "starts with air and a filled vessel's gas is hotter than the adiabatic decomposition "
                 "temperature (filling work, u = h_in) in both models: the issue's 3x compares the model's "
                 "vessel temperature (its 1590 K) with the physical constant-pressure one (its 506-538 K). With a wall "
                 "the dissertation's hotter gas loses more heat through the same h A_w (T - T_w), which narrows "
                 "the ratio the longer the fill")
    figures = "".join(f"<figure><img src=\"{_figure_uri(m['series'], exp)}\" alt=\"{html.escape(exp)}\">"
                      f"<figcaption>{html.escape(exp)}: dashed adiabatic wall, solid identified wall h; red the "
                      "dissertation's balance, blue the real-steam model.</figcaption></figure>"
                      for exp, m in sorted(by_experiment.items()) if "series" in m)
    return (
        "<h2>Real steam beside the dissertation's balance</h2>"
        "<p><b>Statement of issue 13, \"pressure per kg of propellant about 3x the physical value\":</b> "
        f"{verdict}.</p>"
        "<p class='small'>Same inputs for both models: the run's logged inlet-valve windows, the rig's 690 kPa gauge "
        "tank, the pack of eqs. (19)-(23), (27) at 350 K, the vessel starting with air at 101.325 kPa and 293.15 K, "
        "the wall law Q = h A_w (T - T_w) with T_w = 293.15 K. Pressure per kg: (p(valve close) - p0) / propellant "
        "mass through the valve by then. The dissertation's 5 s fills stop at the tank pressure (its vessel pressure "
        "rises faster), which is why its propellant mass is lower. The identified h was fitted to the emulated runs "
        "with the dissertation's balance (the emulator is built on it), so the wall case is not a physical h for "
        "real steam.</p>"
        "<table><thead><tr><th>run</th><th>wall</th><th>dissertation p/kg [GPa/kg]</th><th>real steam p/kg [GPa/kg]"
        "</th><th>ratio</th><th>dissertation peak T [K]</th><th>real steam peak T [K]</th><th>peak p [kPa] "
        "(diss. / steam)</th><th>propellant [g] (diss. / steam)</th><th>real steam condensation</th></tr></thead>"
        f"<tbody>{''.join(rows)}</tbody></table>"
        f"{figures}"
        + reservoir_section(reservoir_metrics(reservoir_source) if reservoir_source is not None else None))
