"""Ch. II single-volume replay with the area-scaled wall heat model (ours), beside eq. (44) (the dissertation's).

The dissertation's model (:func:`pipeline.replay.models.replay_single_volume`) has one state, the
pressure, and loses the constant eq. (44) heat.  Ours adds the gas mass m and, optionally, the wall
temperature T_w as states so that the loss can follow the gas temperature
(:mod:`pipeline.physics.wall_heat`):

    dP/dt   = [(gamma - 1)(H_in - H_out - Q) - gamma P dV/dt] / V      (Ch. II eq. 47)
    Q       = h A_w(V) (T - T_w),   T = P V / (m R_m)
    dm/dt   = mdot_D - H_out / (c_p T_up)
    C_w dT_w/dt = Q - G_o (T_w - T_amb)          (C_w = 0: T_w = T_amb)

with, optionally (``identify --wall-heat --bed-state``, :mod:`pipeline.replay.identify_bed`), a lumped
wall conductance G_0 added to h A_w and the catalyst bed's temperature as a state
(:mod:`pipeline.physics.catalyst_bed`): C_b dT_b/dt = k_cat Q_D - G_b (T_b - T_amb), T_b the T of
eq. (23); C_b = 0 (default) keeps eq. (23) at the rig's fixed ``catalyst_temperature``.

H_in, mdot_D: the catalyst pack of eqs. (19)-(23), (27), (33) at the rig's catalyst temperature;
H_out: the exhaust orifice of eq. (52) carrying the product enthalpy of eq. (43), as in the
dissertation's model.  The mass each enthalpy flow carries is H / (c_p T_up) at the upstream gas
temperature (the rule of the emulator's plant, :mod:`pipeline.emulate.chemofluidic_plant`): the
model's energy flows (1920 kJ/kg in, ~1005 kJ/kg out) do not come with one consistent mass, and this
rule keeps T the temperature consistent with the model's energy balance and the ideal-gas law.
T is therefore the model's bookkeeping temperature (1000-1600 K, docs/MODEL.md), not a physical
steam temperature; the identified h is an effective coefficient on that temperature difference.

Integration: per log sample ``substeps`` sub-steps; the pack advanced exactly
(:func:`pipeline.physics.catalyst.catalyst_pack_step`), then (P, m, T_w) by classical RK4 with the
pack's output held.  Tested against scipy ``solve_ivp`` (tight tolerances) and the closed-form
Newton cooling of a closed vessel.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from pipeline.errors import BadInputError
from pipeline.observe.energy import chemofluidic_observer_constants
from pipeline.physics.catalyst import catalyst_pack_step
from pipeline.physics.catalyst_bed import bed_temperature_step
from pipeline.physics.chamber import energy_pressure_rate
from pipeline.physics.liquid import inlet_mass_flow
from pipeline.physics.orifice import orifice_mass_flow
from pipeline.physics.params import ChemofluidicRig
from pipeline.physics.wall_heat import chamber_wall_area, closed_cylinder_wall_area, wall_temperature_rate

__all__ = ["WallHeatModel", "replay_single_volume_wall", "wall_areas", "VESSEL_ASPECT", "AMBIENT_TEMPERATURE"]

#: Length / diameter of the Ch. II vessel (chosen: the text gives no dimensions; 300 cm3 -> 248 cm2).
VESSEL_ASPECT = 1.0
#: Wall and initial gas temperature [K] (the tank's lab temperature, ch2 rigs' inlet_temperature).
AMBIENT_TEMPERATURE = 293.15
#: Sub-steps per log sample.
SUBSTEPS = 10


class WallHeatModel(NamedTuple):
    """Parameters of eq. (1)-(2): h [W/(m^2 K)], wall heat capacity C_w [J/K] (0: T_w held), G_o [W/K].

    The catalyst bed (:mod:`pipeline.physics.catalyst_bed`): heat capacity C_b [J/K] (0: eq. 23 at the
    rig's fixed ``catalyst_temperature``, the dissertation's reading), conductance to the ambient G_b
    [W/K] and the bed temperature at the start of the run [K] (0: the rig's ``catalyst_temperature``);
    ``catalyst_area_factor`` scales the rig's A_cat (1: the rig's); ``wall_conductance`` G_0 [W/K] is a
    lumped wall conductance added to h A_w (fittings, ports, the piston: 0 by default).
    """

    heat_transfer_coefficient: float
    wall_heat_capacity: float = 0.0
    outer_conductance: float = 0.0
    ambient_temperature: float = AMBIENT_TEMPERATURE
    wall_conductance: float = 0.0
    bed_heat_capacity: float = 0.0
    bed_conductance: float = 0.0
    bed_initial_temperature: float = 0.0
    catalyst_area_factor: float = 1.0

    @property
    def has_bed_state(self) -> bool:
        """True when the bed temperature is a state (C_b > 0)."""
        return self.bed_heat_capacity > 0.0


def wall_areas(volume: np.ndarray, rig: ChemofluidicRig, fixed_vessel: bool) -> np.ndarray:
    """Wall area [m^2] per sample: the closed vessel (aspect :data:`VESSEL_ASPECT`) or the cylinder chamber A."""
    v = np.asarray(volume, dtype=float)
    if fixed_vessel:
        return closed_cylinder_wall_area(v, VESSEL_ASPECT)
    return chamber_wall_area(v, rig.cylinder.area_a)


@njit(cache=True)
def _rates(p, m, tw, volume, volume_rate, g_wall, h_in, mdot_d, ex_area, h_products, p_atm, t_e, r, gamma, cp,
           cw, go, t_amb):
    t_gas = p * volume / (m * r)
    h_out = 0.0
    m_out = 0.0
    if ex_area > 0.0:
        mdot = orifice_mass_flow(ex_area, p, p_atm, t_e, r, gamma)
        h_out = mdot * h_products
        m_out = h_out / (cp * (t_gas if h_out > 0.0 else t_amb))
    q = g_wall * (t_gas - tw)  # eq. (1) with g_wall = h A_w (+ G_0)
    dp = energy_pressure_rate(p, volume, volume_rate, h_in, h_out, q, gamma)
    return dp, mdot_d - m_out, wall_temperature_rate(q, go, tw, t_amb, cw)


@njit(cache=True)
def _run(time, inlet, exhaust, volume, volume_rate, g_wall, tank, p0, n_sub, prop, h_products, p_atm, t_e, r,
         gamma, exhaust_full_area, delay_samples, cw, go, t_amb, t_gas0, cb, gb, tb0):
    n = time.size
    out = np.empty((n, 4))  # pressure, gas temperature, wall temperature, bed temperature
    cp = gamma * r / (gamma - 1.0)
    p = p0
    m = p0 * volume[0] / (r * t_gas0)
    tw = t_amb
    m_cat = 0.0
    t_cat = tb0 if cb > 0.0 else prop.catalyst_temperature
    k_cat = prop.catalyst_heat_loss
    for k in range(n):
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = p, p * volume[k] / (m * r), tw, t_cat
        if k == n - 1:
            break
        dt = time[k + 1] - time[k]
        hs = dt / n_sub
        j = k - delay_samples
        u_in = inlet[j] if j >= 0 else 0.0
        ex = exhaust[k] * exhaust_full_area
        v0, vr, aw = volume[k], volume_rate[k], g_wall[k]
        for i in range(n_sub):
            vi = v0 + vr * i * hs
            vm = vi + 0.5 * hs * vr
            mdot = u_in * max(inlet_mass_flow(prop, tank[k], p), 0.0)
            m_new, q_d, h_in = catalyst_pack_step(m_cat, mdot, prop, t_cat, hs)
            mdot_d = (max(m_cat, 0.0) + mdot * hs - m_new) / hs
            m_cat = m_new
            # the bed takes eq. (27)'s pack loss k_cat Q_D (physics.catalyst_bed); held when C_b = 0
            t_cat = bed_temperature_step(t_cat, k_cat * q_d, gb, t_amb, cb, hs)
            a1, b1, c1 = _rates(p, m, tw, vi, vr, aw, h_in, mdot_d, ex, h_products, p_atm, t_e, r, gamma, cp,
                                cw, go, t_amb)
            a2, b2, c2 = _rates(p + 0.5 * hs * a1, m + 0.5 * hs * b1, tw + 0.5 * hs * c1, vm, vr, aw, h_in, mdot_d,
                                ex, h_products, p_atm, t_e, r, gamma, cp, cw, go, t_amb)
            a3, b3, c3 = _rates(p + 0.5 * hs * a2, m + 0.5 * hs * b2, tw + 0.5 * hs * c2, vm, vr, aw, h_in, mdot_d,
                                ex, h_products, p_atm, t_e, r, gamma, cp, cw, go, t_amb)
            a4, b4, c4 = _rates(p + hs * a3, m + hs * b3, tw + hs * c3, vi + hs * vr, vr, aw, h_in, mdot_d,
                                ex, h_products, p_atm, t_e, r, gamma, cp, cw, go, t_amb)
            p = max(p + hs / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4), 1.0)
            m = max(m + hs / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4), 1e-12)
            tw = tw + hs / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    return out


def replay_single_volume_wall(time, inlet_valve, tank_pressure, rig: ChemofluidicRig, model: WallHeatModel, *,
                              volume=None, volume_rate=None, exhaust_valve=None, initial_pressure: float | None = None,
                              fixed_vessel: bool = True, substeps: int = SUBSTEPS,
                              initial_gas_temperature: float | None = None) -> dict[str, np.ndarray]:
    """Predicted pressure [Pa], gas and wall temperatures [K] of a Ch. II run with the wall model (module doc).

    Inputs as :func:`pipeline.replay.models.replay_single_volume`; ``fixed_vessel`` picks the wall area
    (closed vessel, or the cylinder chamber A of the rig); the gas starts at ``initial_gas_temperature``
    (None: the wall's ambient temperature, a rig at rest).
    """
    if not isinstance(rig, ChemofluidicRig):
        raise BadInputError(f"the Ch. II wall-heat replay needs a chemofluidic rig, got {type(rig).__name__}")
    t = np.ascontiguousarray(time, dtype=float)
    n = t.size
    if n < 2 or not np.all(np.diff(t) > 0.0):
        raise BadInputError("time must have at least 2 strictly increasing samples")
    if not model.heat_transfer_coefficient >= 0.0:
        raise BadInputError(f"heat transfer coefficient must be >= 0, got {model.heat_transfer_coefficient}")

    def arr(values, name, default):
        if values is None:
            return np.full(n, float(default))
        a = np.ascontiguousarray(values, dtype=float)
        if a.shape != (n,) or not np.all(np.isfinite(a)):
            raise BadInputError(f"{name} must be finite with the shape of time ({n},)")
        return a

    vol = arr(volume, "volume", rig.volume)
    if np.any(vol <= 0.0):
        raise BadInputError("volume must be > 0")
    area_w = np.ascontiguousarray(wall_areas(vol, rig, fixed_vessel), dtype=float)
    if not model.wall_conductance >= 0.0:
        raise BadInputError(f"lumped wall conductance must be >= 0, got {model.wall_conductance}")
    g_wall = float(model.heat_transfer_coefficient) * area_w  # eq. (1): h A_w [W/K] per sample
    if model.wall_conductance > 0.0:
        g_wall = g_wall + float(model.wall_conductance)
    h_products, _ = chemofluidic_observer_constants(rig)
    gas = rig.products.gas
    dt = float(np.median(np.diff(t)))
    delay = int(round(rig.propellant.transport_delay / dt))
    p0 = rig.atmospheric_pressure if initial_pressure is None else float(initial_pressure)
    prop = rig.propellant
    if model.catalyst_area_factor != 1.0:
        if not model.catalyst_area_factor > 0.0:
            raise BadInputError(f"catalyst area factor must be > 0, got {model.catalyst_area_factor}")
        prop = prop._replace(catalyst_area=prop.catalyst_area * model.catalyst_area_factor)
    cb = float(model.bed_heat_capacity)
    tb0 = float(model.bed_initial_temperature) or prop.catalyst_temperature
    if cb < 0.0 or model.bed_conductance < 0.0 or not tb0 > 0.0:
        raise BadInputError(f"bed heat capacity and conductance must be >= 0, start temperature > 0: {model}")
    out = _run(t, arr(inlet_valve, "inlet_valve", 0.0), arr(exhaust_valve, "exhaust_valve", 0.0), vol,
               arr(volume_rate, "volume_rate", 0.0), g_wall, arr(tank_pressure, "tank_pressure",
                                                                 rig.propellant.tank_pressure),
               p0, int(substeps), prop, h_products, rig.atmospheric_pressure, gas.temperature,
               gas.gas_constant, gas.gamma, rig.products.exhaust_discharge_coefficient * rig.exhaust_max_area, delay,
               float(model.wall_heat_capacity),
               float(model.outer_conductance), float(model.ambient_temperature),
               float(model.ambient_temperature if initial_gas_temperature is None else initial_gas_temperature),
               cb, float(model.bed_conductance), tb0)
    return {"pressure": out[:, 0].copy(), "gas_temperature": out[:, 1].copy(), "wall_temperature": out[:, 2].copy(),
            "bed_temperature": out[:, 3].copy(), "wall_area": area_w}
