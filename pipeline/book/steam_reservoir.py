"""Page section of II-steam: the real-steam product model applied to the Ch. IV hot-gas reservoir (ours).

The operating point is read from a shipped Ch. IV log (:data:`RESERVOIR_DATASET`): the reservoir pressure
is the median of the measured ``pressure_reservoir`` after ``tracking_start``, the chamber pressures the
median and the maximum of the measured ``pressure_a`` / ``pressure_b`` there, the propellant pulses the
rising edges of ``inlet_valve``; the dissertation's gas temperatures are the rig's valve gas temperature
(T_e, eq. 7) and, if the log's metadata has it, the emulator's reservoir gas temperature at the end.  Both
models are then evaluated at that point (:mod:`pipeline.physics.steam_charging`):

- pressure per kg of propellant of the rigid reservoir: the predictor's gain b of Ch. IV eq. (10)
  (:func:`pipeline.control.reservoir.reservoir_gain`), the energy balance's (gamma - 1) h_in / V with the
  pack's h_in of eq. (33) (sensible term included), and the real mixture's dP/dm at the reservoir state
  (products at the real-steam pack exit temperature, the steady temperature of a constant-pressure
  flow-through reservoir) charged with the feed enthalpy minus eq. (27)'s pack loss, the rule of
  :mod:`pipeline.replay.steam_vessel` (II-steam's code);
- condensation: T_sat of the steam's partial pressure against each model's gas temperature, and the
  constant-volume dew temperature of the real reservoir gas;
- propellant: per 10 ms pulse of the open valve (Ch. IV eq. 3 at the operating pressure), per 100 kPa of
  recharge, and the start-up charge from air at ambient (:func:`pipeline.replay.steam_vessel.simulate_vessel_fill`
  on the 75 cm3 reservoir, adiabatic, both models);
- the chamber: the real products throttled (isenthalpic) from the reservoir into a chamber at the log's
  chamber pressure, their superheat there, and the pressure per kg of a mid-stroke chamber in both models.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RESERVOIR_DATASET", "reservoir_metrics", "reservoir_section", "reservoir_log_near"]

#: The shipped Ch. IV log whose operating point is used (a sensors run: reservoir and chamber pressures logged).
RESERVOIR_DATASET = "chemo_sine_1hz_sensors"
#: Slot of the predictive controller's pulses [s] (PredictiveReservoirController.from_rig default).
PULSE_SLOT = 0.010


def reservoir_log_near(sources: list[Path]) -> Path | None:
    """The Ch. IV log of :data:`RESERVOIR_DATASET` in the folder of any of ``sources`` (the shipped datasets)."""
    for source in sources:
        candidate = Path(source).parent / f"{RESERVOIR_DATASET}.mcap"
        if candidate.is_file():
            return candidate
    return None


def _operating_point(log) -> dict[str, Any]:
    t = log.time
    start = float(log.metadata.get("tracking_start", t[0]))
    window = t >= start
    p_res = log.channel("pressure_reservoir")[window]
    chambers = np.concatenate([log.channel(c)[window] for c in ("pressure_a", "pressure_b")])
    inlet = log.channel("inlet_valve")
    edges = int(np.count_nonzero((inlet[1:] > 0.5) & (inlet[:-1] <= 0.5) & window[1:]))
    out = {"tracking_start": start, "reservoir_pressure": float(np.nanmedian(p_res)),
           "chamber_pressure_median": float(np.nanmedian(chambers)), "chamber_pressure_max": float(np.nanmax(chambers)),
           "pulses_per_second": edges / float(t[-1] - start)}
    if "reservoir_temperature_end" in log.metadata:
        out["logged_reservoir_temperature_end"] = float(log.metadata["reservoir_temperature_end"])
    return out


def _startup_charge(rig, p_op: float) -> dict[str, float]:
    from pipeline.replay.steam_vessel import VesselFillInputs, simulate_vessel_fill

    duration = 3.0  # both models pass the operating pressure well before (0.7 s and 1.9 s at 1.29 MPa)
    grid = np.linspace(0.0, duration, 3001)
    out = {}
    for model in ("dissertation", "real_steam"):
        f = simulate_vessel_fill(rig, VesselFillInputs(((0.0, duration),), duration, rig.propellant.tank_pressure),
                                 model, time=grid, rtol=1e-6)
        k = int(np.searchsorted(f.pressure, p_op))
        out[model] = float(np.interp(p_op, f.pressure[k - 1:k + 1], f.mass_in[k - 1:k + 1])) if k < grid.size \
            else float("nan")
    return out


def reservoir_metrics(source: Path) -> dict[str, Any]:
    """Both models at the operating point of the Ch. IV log ``source`` (module doc); SI."""
    from pipeline.control.reservoir import inlet_open_flow, reservoir_gain
    from pipeline.ingest import read_log
    from pipeline.observe.energy import chemofluidic_observer_constants
    from pipeline.physics.params import load_rig
    from pipeline.physics.real_steam import adiabatic_decomposition_temperature_real, feed_enthalpy
    from pipeline.physics.steam_charging import (charging_gain, constant_volume_dew_temperature,
                                                 ideal_gas_charging_gain, products_at, saturation_temperature,
                                                 steam_mole_fraction, throttled_temperature)
    from pipeline.physics.thermochem import heat_of_decomposition

    log = read_log(source)
    rig = load_rig(str(log.metadata.get("rig", "ch4_centralized")))
    prop, gas = rig.propellant, rig.products.gas
    w = prop.mass_fraction_h2o2
    m = {"source": Path(source).name, **_operating_point(log)}
    p_op = m["reservoir_pressure"]
    y_w = steam_mole_fraction(w)
    t_sat = saturation_temperature(y_w * p_op)
    t_real = adiabatic_decomposition_temperature_real(w, p_op, prop.inlet_temperature,
                                                      heat_loss_fraction=prop.catalyst_heat_loss,
                                                      liquid_specific_heat=prop.specific_heat)
    state = products_at(w, p_op, t_real, rig.volume)
    h_real = (feed_enthalpy(w, prop.inlet_temperature, prop.specific_heat)
              - prop.catalyst_heat_loss * heat_of_decomposition(w))
    h_model = (prop.specific_heat * (prop.inlet_temperature - 273.15)
               + (1.0 - prop.catalyst_heat_loss) * heat_of_decomposition(w))
    b_eq10 = reservoir_gain(rig)
    b_eq6 = ideal_gas_charging_gain(gas.gamma, h_model, rig.volume)
    b_real = charging_gain(w, state, h_real)
    pulse_mass = inlet_open_flow(rig)(p_op) * PULSE_SLOT
    m.update(steam_mole_fraction=y_w, steam_partial_pressure=y_w * p_op, saturation_temperature=t_sat,
             valve_gas_temperature=gas.temperature, real_gas_temperature=t_real,
             real_dew_temperature=constant_volume_dew_temperature(state),
             gain_eq10=b_eq10, gain_energy_balance=b_eq6, gain_real=b_real, gain_ratio=b_eq6 / b_real,
             gain_ratio_eq10=b_eq10 / b_real, pulse_mass=pulse_mass, pulse_rise_eq10=b_eq10 * pulse_mass,
             pulse_rise_real=b_real * pulse_mass, mass_per_100kpa_eq6=1e5 / b_eq6, mass_per_100kpa_real=1e5 / b_real)
    m["startup_charge"] = _startup_charge(rig, p_op)
    # the chamber: real products throttled from the reservoir; the dissertation's gas at T_e with phi of eq. (17)
    cyl = rig.cylinder
    v_c = cyl.dead_volume_a + cyl.area_a * cyl.stroke / 2.0
    phi, _ = chemofluidic_observer_constants(rig)
    chamber = {}
    for key in ("chamber_pressure_median", "chamber_pressure_max"):
        p_c = m[key]
        t_c = throttled_temperature(w, t_real, p_op, p_c)
        c_state = products_at(w, p_c, t_c, v_c)
        chamber[key] = {"pressure": p_c, "real_temperature": t_c, "saturation_temperature": saturation_temperature(y_w * p_c),
                        "gain_eq6": ideal_gas_charging_gain(gas.gamma, phi, v_c),
                        "gain_real": charging_gain(w, c_state, h_real)}
    m.update(chamber_volume=v_c, chamber=chamber)
    return m


def _row(label: str, diss: str, real: str) -> str:
    return f"<tr><td>{html.escape(label)}</td><td>{diss}</td><td>{real}</td></tr>"


def reservoir_section(m: dict[str, Any] | None, why_missing: str = "") -> str:
    """HTML of "What changes for the Ch. IV reservoir": the table and what it means for IV-9..12 and eq. 6."""
    if m is None:
        return ("<h2>What changes for the Ch. IV reservoir</h2><p>not computed: "
                f"{html.escape(why_missing or RESERVOIR_DATASET + '.mcap not found next to the vessel logs')}</p>")
    sc = m["startup_charge"]
    cmax = m["chamber"]["chamber_pressure_max"]
    cmed = m["chamber"]["chamber_pressure_median"]
    logged = (f"; the emulator's reservoir gas at the end of the log: {m['logged_reservoir_temperature_end']:.0f} K "
              "(the model's bookkeeping temperature)" if "logged_reservoir_temperature_end" in m else "")
    rows = [
        _row("reservoir pressure (median of the log after tracking start)", f"{m['reservoir_pressure'] / 1e6:.3f} MPa",
             "same"),
        _row("steam partial pressure (mole fraction y_w) / its T_sat",
             f"{m['steam_partial_pressure'] / 1e6:.3f} MPa ({m['steam_mole_fraction']:.3f}) / "
             f"{m['saturation_temperature']:.1f} K", "same"),
        _row("reservoir gas temperature", f"{m['valve_gas_temperature']:.0f} K at the valves (T_e of eq. 7){logged}",
             f"{m['real_gas_temperature']:.1f} K (pack exit at this pressure, k_cat included)"),
        _row("superheat above T_sat of the steam", f"{m['valve_gas_temperature'] - m['saturation_temperature']:+.1f} K "
             "at T_e: wet steam", f"{m['real_gas_temperature'] - m['saturation_temperature']:+.1f} K; dew point at "
             f"constant volume {m['real_dew_temperature']:.1f} K"),
        _row("pressure per kg of propellant in the 75 cm3 reservoir",
             f"{m['gain_eq10'] / 1e9:.2f} GPa/kg (eq. 10's b); {m['gain_energy_balance'] / 1e9:.2f} GPa/kg (eq. 6 "
             "with eq. 33's h_in)", f"{m['gain_real'] / 1e9:.2f} GPa/kg (ratio {m['gain_ratio_eq10']:.2f} / "
             f"{m['gain_ratio']:.2f})"),
        _row(f"pressure rise per {PULSE_SLOT * 1e3:.0f} ms pulse ({m['pulse_mass'] * 1e6:.2f} mg, eq. 3 at this pressure)",
             f"{m['pulse_rise_eq10'] / 1e3:.1f} kPa (the predictor's)", f"{m['pulse_rise_real'] / 1e3:.1f} kPa"),
        _row("propellant per 100 kPa of recharge", f"{m['mass_per_100kpa_eq6'] * 1e6:.1f} mg",
             f"{m['mass_per_100kpa_real'] * 1e6:.1f} mg"),
        _row("start-up charge from air at ambient to this pressure (adiabatic)", f"{sc['dissertation'] * 1e3:.3f} g",
             f"{sc['real_steam'] * 1e3:.3f} g"),
        _row(f"chamber at the log's maximum {cmax['pressure'] / 1e3:.0f} kPa: gas temperature / T_sat of its steam",
             f"{m['valve_gas_temperature']:.0f} K / {cmax['saturation_temperature']:.1f} K",
             f"{cmax['real_temperature']:.1f} K throttled / {cmax['saturation_temperature']:.1f} K"),
        _row(f"pressure per kg into a mid-stroke chamber ({m['chamber_volume'] * 1e6:.1f} cm3) at the median "
             f"{cmed['pressure'] / 1e3:.0f} kPa", f"{cmed['gain_eq6'] / 1e9:.2f} GPa/kg (eq. 6, phi of eq. 17 at T_e)",
             f"{cmed['gain_real'] / 1e9:.2f} GPa/kg"),
    ]
    offset = (m["pulse_rise_eq10"] - m["pulse_rise_real"]) / 2.0
    text = (
        f"The operating point is read from {html.escape(m['source'])} ({m['pulses_per_second']:.0f} propellant pulses "
        "per second after tracking start). "
        f"At it the steam's partial pressure is {m['steam_partial_pressure'] / 1e6:.2f} MPa, saturated at "
        f"{m['saturation_temperature']:.1f} K: the rig files' {m['valve_gas_temperature']:.0f} K valve gas would be wet "
        f"steam, and real products leave the pack only {m['real_gas_temperature'] - m['saturation_temperature']:.1f} K "
        "above saturation, so any heat the reservoir loses to its wall condenses steam at once (its pressure then falls "
        "faster than an ideal gas's). <b>Predictive control (IV-9..12):</b> the predictor's b is "
        f"{m['gain_ratio_eq10']:.2f} times the real pressure per kg: it expects {m['pulse_rise_eq10'] / 1e3:.1f} kPa "
        f"from a {PULSE_SLOT * 1e3:.0f} ms pulse that brings {m['pulse_rise_real'] / 1e3:.1f} kPa. Its binary choice "
        "fires when the predicted error with the pulse is smaller than without, i.e. when the reservoir is more than half "
        "a predicted pulse below the target; with the real gain it would then sit up to "
        f"{offset / 1e3:.1f} kPa further below the set point (first order: the outflow and the lag tau not counted) and "
        f"need about {m['gain_ratio_eq10']:.1f} times the pulses, i.e. the propellant, for the same pressure rise; b must be "
        "identified on the rig (in eq. 10 it is a product with A_cat, which the identification of the reservoir absorbs). "
        "<b>Chamber energy balance (eq. 6):</b> the products throttled into a chamber at "
        f"{cmax['pressure'] / 1e3:.0f} kPa are at {cmax['real_temperature']:.0f} K, "
        f"{cmax['real_temperature'] - cmax['saturation_temperature']:.0f} K above their steam's saturation: superheated "
        "in the gas, but condensing on chamber walls at ambient temperature, which eq. 6's lumped eq. 44 loss does "
        "not describe; and each kg brings "
        f"{cmed['gain_eq6'] / cmed['gain_real']:.2f} times less pressure than eq. 6 with phi at T_e assumes, so the "
        "chamber flows for a given force are larger than the model's. Not built: the Ch. IV reservoir, chambers and "
        "observers on the real-steam state (the emulator, the observers and the SMC all integrate eq. 6).")
    return ("<h2>What changes for the Ch. IV reservoir</h2>"
            "<table><thead><tr><th>quantity</th><th>dissertation (ideal gas, liquid-water Delta H_r)</th>"
            f"<th>real steam (ours)</th></tr></thead><tbody>{''.join(rows)}</tbody></table><p>{text}</p>")
