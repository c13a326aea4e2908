"""Truth plant of the chemofluidic rigs: Ch. II validation rigs and the Ch. IV centralized servo.

The plant is the dissertation's energy-balance model, built on the same
functions the observers and controllers use (``pipeline.physics``):

- liquid inlet: valve and catalyst bed in series, C* of Ch. II eq. (7)
  (:func:`pipeline.physics.liquid.series_flow_coefficient`);
- catalyst pack: undecomposed-peroxide mass state, first-order Arrhenius
  decomposition (eqs. 19-23), wall loss k_cat (eq. 27) and the enthalpy it
  delivers (eq. 33), advanced exactly over each substep with
  :func:`pipeline.physics.catalyst.catalyst_pack_step` (stable for a hot bed
  whose tau is microseconds);
- gas volumes (vessel, held chamber, reservoir, chambers a/b): the first law
  of Ch. II eq. (47) / Ch. IV eq. (6)
  (:func:`pipeline.physics.chamber.energy_pressure_rate`) with the valve
  flows of the orifice law (Ch. II eq. 52 / Ch. IV eq. 7) at the model's
  valve gas temperature T_e and their enthalpy per Ch. IV eq. (17) /
  Ch. II eq. (43): H = mdot phi, phi = x_O2 c_p,O2 (T_ex - 273.15 K) +
  x_H2O (h_f + x h_fg) (:func:`pipeline.physics.thermochem.product_enthalpy`);
- inertial load (Ch. IV eq. 8) and the 4-way spool valve
  (:mod:`pipeline.physics.valve`, spool actuator stepped with
  :func:`pipeline.physics.valve.spool_step`).

plus the effects the models and observers do not carry, each switchable (the
sizes live in the effect dataclasses of :mod:`pipeline.emulate.validation`
and :mod:`pipeline.emulate.chemofluidic`, turned into :class:`PlantConstants`
here):

- **catalyst bed temperature as a state**: eq. (23) is evaluated at the bed
  temperature T_b instead of the rig's fixed ``catalyst_temperature``.  The bed
  (granules and tube of the reaction zone, heat capacity C_b) is warmed by the
  share of the decomposition heat the model counts as lost through the pack
  walls, k_cat Q_D (so the energy delivered to the gas is unchanged, eq. 33),
  and cools to the ambient through G_b:  C_b dT_b/dt = k_cat Q_D - G_b (T_b - T_amb).
  A bed below the model's 350 K decomposes with a longer lag (tau = 46 ms at
  335 K against 9 ms), and warms while the propellant flows.
- **slow loss of catalyst-pack effective area** (Ch. II sec. 5: "the effective
  area of the catalyst pack changes slowly over a period of time"): A_cat is
  a factor below its nominal value at the start of a run and drifts down
  linearly during the run.
- **dynamic wall heat exchange** instead of eq. (44)'s constant T_high:
  Q = (k_ch A / l)(T_phys - T_wall), the rig's eq. (44) conductance acting on
  the gas's physical temperature, the wall a heat capacity with its own loss
  to the ambient.  T_phys = T_amb + sigma (T - T_amb) maps the model's
  bookkeeping temperature T (below) to a physical one, sigma = 0.271 putting
  the pack's outflow (1198 K in the bookkeeping) at the adiabatic
  decomposition temperature (538 K) (:func:`physical_temperature_scale`);
  T_phys serves the wall loss only, the logged temperature is T.
  The loss fades as the gas cools: hence the slowly decaying pressure after
  the inlet closes (Fig. 2-6), and a chamber at rest is not pulled below the
  wall temperature.
- **leakage** through fittings: a small orifice from each volume to the atmosphere.
- **inlet valve opening / closing time** and exhaust valve dynamics (first-order lags).
- **pressure-dependent inlet discharge coefficient** (Reynolds-number effect):
  C_d(dP_valve) = C_d,nom (dP_valve / dP_ref)^n.
- **blow-down tank**: the tank pressure falls as liquid leaves (isothermal
  nitrogen ullage).
- Ch. IV: **spool dynamics** (voice coil, seal friction, 25 Hz PID loop and the
  0.65 mm / 100 Hz dither, driven by the emulator through a coil force),
  **discharge coefficient that falls at small spool openings**, **tube losses**
  (a series orifice on each valve path, the rule of eq. 7),
  **Stribeck friction** on the piston.
- **parameter scatter** (seeded; applied to the truth rig by :func:`scatter_rig`).

Gas temperature (truth channel).  Each gas volume also tracks a gas mass m
so that T = P V / (m R_m) can be logged.  The model's energy flows do not
come with a consistent mass: the catalyst delivers h_in = 1920 kJ/kg
(eq. 33 with liquid-water Delta H_r) while the valve flows carry phi ~ 1005
kJ/kg (eq. 17 at T_ex = 440 K), so charging with the one and discharging with
the other would drain the mass of the reservoir while its pressure holds (T
would diverge).  The plant therefore keeps the model's energy flows (they set
the pressure) and moves with each enthalpy flow H the mass it carries at the
upstream gas's own temperature, H / (c_p T_up); the catalyst inflow brings the
decomposed mass.  T is then the temperature consistent with the model's energy
balance and the ideal-gas law (1000 to 1200 K in a reservoir in use, see
:mod:`pipeline.physics.catalyst` on why the model's gas is that hot), it is
well behaved (adiabatic on discharge) and it drives the dynamic wall loss.

Nominal plant (every effect off): eq. (23) at the rig's catalyst
temperature, eq. (44) with constant T_high, applied only above atmospheric
pressure with a linear ramp over the first 1 kPa (as the energy observer does,
so that a closed, resting volume is not pulled below the atmosphere), ideal
valves, constant coefficients, Karnopp Coulomb + viscous friction
(:func:`pipeline.physics.load.piston_acceleration`).

Deviation kept in the nominal plant too: the liquid inflow is clipped at zero
(a volume above the tank pressure stops the feed).  The model's signed law
would push liquid back through a bed full of gas and, through eq. (33), release
negative heat.

Integration: per substep (10 to 20 per 1 ms sample) the valve openings and
the catalyst pack are advanced exactly (exponential updates with their inputs
held; the liquid flow taken at the downstream pressure extrapolated to the
substep's middle, so the coupling is second order), then the gas volumes,
wall and bed temperatures and the load by classical RK4 with the catalyst's
mean outputs over the substep held (piston stick capture at velocity
reversals, inelastic end stops); the spool by
:func:`pipeline.physics.valve.spool_step` on a finer grid with the coil force
held over the sample.  Tests compare against scipy ``solve_ivp`` (agreement
to ~1e-6 of the pressure).

Numba cache caveat: the njit kernels here are compiled with ``cache=True``;
numba re-validates a cached kernel against its own source file only, so after
editing a physics function they call, delete ``__pycache__/*.nb*``.
"""

from __future__ import annotations

import math
import zlib
from typing import NamedTuple

import numpy as np
from numba import njit

from pipeline.physics.catalyst import catalyst_pack_step
from pipeline.physics.chamber import chamber_volume_rates, chamber_volumes, energy_pressure_rate, heat_loss_ramp
from pipeline.physics.liquid import series_flow_coefficient
from pipeline.physics.load import piston_acceleration, pneumatic_force
from pipeline.physics.orifice import orifice_mass_flow, valve_chamber_mass_flow
from pipeline.physics.params import (
    ChemofluidicRig,
    CylinderGeometry,
    GasProperties,
    LoadParameters,
    ProductGasParameters,
    PropellantParameters,
    ValveParameters,
)
from pipeline.physics.thermochem import (
    ENTHALPY_REFERENCE_TEMPERATURE,
    heat_of_decomposition,
    product_enthalpy,
    product_mass_fractions,
)
from pipeline.physics.valve import SpoolParameters, spool_step, spool_to_area

#: Karnopp rest band of the piston [m/s] (as pipeline.physics.load).
REST_VELOCITY = 1e-5


class PlantConstants(NamedTuple):
    """Numeric settings of the truth plant (SI).  A size of 0 switches its effect off.

    Built by :func:`plant_constants` from a rig and the effect sizes; plain
    floats so numba kernels take it.
    """

    atmospheric_pressure: float  # [Pa]
    ambient_temperature: float  # [K] walls, bed and surroundings at rest
    gamma: float  # products
    gas_constant: float  # R_m [J/(kg K)]
    specific_heat: float  # c_p = gamma R/(gamma - 1) [J/(kg K)]
    valve_gas_temperature: float  # T_e of the orifice law [K] (model)
    specific_enthalpy: float  # phi of eq. 17 / 43 [J/kg]
    model_heat_loss: float  # eq. (44) [W] per volume (nominal)
    inlet_time_constant: float  # inlet valve first-order lag [s]; 0 = ideal
    exhaust_time_constant: float  # Ch. II exhaust valve lag [s]; 0 = ideal
    bed_heat_capacity: float  # C_b [J/K]; 0 = eq. (23) at the rig's catalyst temperature
    bed_conductance: float  # G_b [W/K]
    wall_heat_capacity: float  # vessel / chamber wall [J/K]; 0 = eq. (44)
    wall_gas_conductance: float  # k_ch A / l of eq. (44) acting on the physical temperature difference [W/K]
    temperature_scale: float  # sigma of physical_temperature_scale
    wall_outer_conductance: float  # wall -> ambient [W/K]
    reservoir_wall_heat_capacity: float  # Ch. IV reservoir wall [J/K]; 0 = eq. (44)
    reservoir_wall_outer_conductance: float  # [W/K]
    leak_area: float  # effective (Cd A) leak to atmosphere per chamber / vessel [m^2]
    reservoir_leak_area: float  # [m^2]
    inlet_cd_exponent: float  # n of C_d ~ dP^n; 0 = constant
    inlet_cd_reference_pressure: float  # dP_ref [Pa]
    tank_ullage_volume: float  # nitrogen volume of the blow-down tank [m^3]; 0 = constant tank pressure
    catalyst_area_factor: float  # A_cat / A_cat,nominal at t = 0
    catalyst_area_drift: float  # d(factor)/dt [1/s]
    exhaust_discharge_coefficient: float  # Ch. II exhaust valve C_e (truth)
    exhaust_max_area: float  # [m^2]
    valve_discharge_coefficient: float  # Ch. IV 4-way valve average C_e (truth)
    spool_cd_drop: float  # Cd(0)/Cd(1) = 1 - drop (before normalising); 0 = constant
    spool_cd_scale: float  # opening fraction of the Cd rise
    tube_area: float  # effective series area of the reservoir -> valve tubes [m^2]; 0 = lossless
    static_friction_excess: float  # (F_s - F_c)/F_c; 0 = Coulomb only
    stribeck_velocity: float  # [m/s]


# ------------------------------------------------------------------------------------- set-up (Python)


def product_specific_enthalpy(rig: ChemofluidicRig) -> float:
    """phi [J/kg] of the valve flows, Ch. II eq. (43), Ch. IV eqs. (17), (20), at the rig's T_ex."""
    p = rig.products
    x_h2o, x_o2 = product_mass_fractions(rig.propellant.mass_fraction_h2o2)
    return float(product_enthalpy(x_o2, p.oxygen_specific_heat, p.exhaust_temperature, x_h2o,
                                  p.saturated_liquid_enthalpy, p.vaporisation_enthalpy, p.dryness_fraction))


def inflow_specific_enthalpy(rig: ChemofluidicRig) -> float:
    """h_in [J/kg] the catalyst pack delivers per kg of steady flow, eq. (33): C_p (T_in - T_ref) + (1 - k_cat) dH_r."""
    prop = rig.propellant
    return float(prop.specific_heat * (prop.inlet_temperature - ENTHALPY_REFERENCE_TEMPERATURE)
                 + (1.0 - prop.catalyst_heat_loss) * heat_of_decomposition(prop.mass_fraction_h2o2))


def model_heat_loss(rig: ChemofluidicRig) -> float:
    """Eq. (44) with T_high held constant [W]: (k_ch A / l)(T_high - T_atm)."""
    return float(rig.products.chamber_heat_loss * rig.products.wall_temperature_difference)


def physical_temperature_scale(rig: ChemofluidicRig) -> float:
    """sigma: (T_phys - T_amb) = sigma (T - T_amb) between the model's bookkeeping and a physical gas temperature.

    The model's energy balance puts the pack's outflow at h_in / c_p = 1198 K
    (P V/(gamma-1) = m c_v T counts from 0 K and the model adds its 0 degC-
    referenced enthalpy flows to it); physically the products leave a hot pack
    at the adiabatic decomposition temperature of the propellant
    (:func:`pipeline.physics.thermochem.adiabatic_decomposition_temperature`,
    538 K for 70%).  The dynamic wall loss acts on the physical temperature
    difference, so sigma = (T_ad - T_amb) / (h_in / c_p - T_amb) = 0.271.
    """
    from pipeline.physics.thermochem import adiabatic_decomposition_temperature

    gas = rig.products.gas
    cp = gas.gamma * gas.gas_constant / (gas.gamma - 1.0)
    t_amb = rig.propellant.inlet_temperature
    t_book = inflow_specific_enthalpy(rig) / cp
    t_ad = adiabatic_decomposition_temperature(rig.propellant.mass_fraction_h2o2)  # liquid at 25 degC
    return (t_ad - t_amb) / (t_book - t_amb)


def rng_for(*keys: int | str) -> np.random.Generator:
    """A generator seeded by integers and strings (strings through crc32, stable across runs)."""
    ints = [k if isinstance(k, int) else zlib.crc32(k.encode()) for k in keys]
    return np.random.default_rng(ints)


def scatter_rig(rig: ChemofluidicRig, sizes: dict[str, float]) -> ChemofluidicRig:
    """The truth rig: nominal values times (1 + sigma N(0,1)) per parameter, seeded by the rig name.

    ``sizes`` maps a dotted field (``"propellant.inlet_area"``, ``"load.coulomb_friction"``,
    ``"valve.discharge_coefficient"``, ...) to the relative standard deviation.
    A rig-level (not run-level) scatter: the real rig differs from the nominal
    parameter set by a fixed unknown amount, the same in every run on it.
    Factors are clipped to +/- 3 sigma.
    """
    rng = rng_for("scatter", rig.name)
    out = rig
    for dotted in sorted(sizes):
        sigma = float(sizes[dotted])
        factor = 1.0 + float(np.clip(rng.standard_normal(), -3.0, 3.0)) * sigma
        if sigma <= 0.0:
            continue
        section, field = dotted.split(".")
        node = getattr(out, section)
        value = getattr(node, field) * factor
        if field.endswith("discharge_coefficient"):
            value = min(value, 1.0)
        out = out._replace(**{section: node._replace(**{field: value})})
    return out


def plant_constants(rig: ChemofluidicRig, *, inlet_time_constant: float = 0.0, exhaust_time_constant: float = 0.0,
                    bed_heat_capacity: float = 0.0, bed_conductance: float = 0.0,
                    wall_heat_capacity: float = 0.0, wall_outer_conductance: float = 0.0,
                    reservoir_wall_heat_capacity: float = 0.0, reservoir_wall_outer_conductance: float = 0.0,
                    leak_area: float = 0.0, reservoir_leak_area: float = 0.0,
                    inlet_cd_exponent: float = 0.0, inlet_cd_reference_pressure: float = 3.0e5,
                    tank_ullage_volume: float = 0.0, catalyst_area_factor: float = 1.0,
                    catalyst_area_drift: float = 0.0, spool_cd_drop: float = 0.0, spool_cd_scale: float = 0.15,
                    tube_area: float = 0.0, static_friction_excess: float = 0.0,
                    stribeck_velocity: float = 5e-3) -> PlantConstants:
    """:class:`PlantConstants` for a (truth) rig and the effect sizes (defaults: every effect off).

    The gas-wall conductance is the rig's k_ch A / l (eq. 44) on the physical
    temperature scale of :func:`physical_temperature_scale`; the
    truth discharge coefficients are the rig's (already scattered by
    :func:`scatter_rig` if wanted).
    """
    gas = rig.products.gas
    return PlantConstants(
        atmospheric_pressure=rig.atmospheric_pressure,
        ambient_temperature=rig.propellant.inlet_temperature,
        gamma=gas.gamma, gas_constant=gas.gas_constant,
        specific_heat=gas.gamma * gas.gas_constant / (gas.gamma - 1.0),
        valve_gas_temperature=gas.temperature,
        specific_enthalpy=product_specific_enthalpy(rig),
        model_heat_loss=model_heat_loss(rig),
        inlet_time_constant=inlet_time_constant, exhaust_time_constant=exhaust_time_constant,
        bed_heat_capacity=bed_heat_capacity, bed_conductance=bed_conductance,
        wall_heat_capacity=wall_heat_capacity, wall_gas_conductance=rig.products.chamber_heat_loss,
        temperature_scale=physical_temperature_scale(rig),
        wall_outer_conductance=wall_outer_conductance,
        reservoir_wall_heat_capacity=reservoir_wall_heat_capacity,
        reservoir_wall_outer_conductance=reservoir_wall_outer_conductance,
        leak_area=leak_area, reservoir_leak_area=reservoir_leak_area,
        inlet_cd_exponent=inlet_cd_exponent, inlet_cd_reference_pressure=inlet_cd_reference_pressure,
        tank_ullage_volume=tank_ullage_volume,
        catalyst_area_factor=catalyst_area_factor, catalyst_area_drift=catalyst_area_drift,
        exhaust_discharge_coefficient=rig.products.exhaust_discharge_coefficient,
        exhaust_max_area=rig.exhaust_max_area,
        valve_discharge_coefficient=rig.valve.discharge_coefficient,
        spool_cd_drop=spool_cd_drop, spool_cd_scale=spool_cd_scale, tube_area=tube_area,
        static_friction_excess=static_friction_excess, stribeck_velocity=stribeck_velocity,
    )


# ------------------------------------------------------------------------------------- njit pieces


@njit(cache=True)
def lag_step(u, command, time_constant, h):
    """Exact step of a first-order lag over ``h`` with the command held: (u(t+h), mean of u over the step)."""
    if time_constant <= 0.0:
        return command, command
    decay = math.exp(-h / time_constant)
    mean = command + (u - command) * time_constant / h * (1.0 - decay)
    return command + (u - command) * decay, mean


@njit(cache=True)
def truth_inlet_mass_flow(prop, area_factor, cd_exponent, cd_reference, p_tank, p_down):
    """Liquid mass flow of the open inlet valve and catalyst bed [kg/s], Ch. II eq. (7), clipped at 0.

    C_2 A_cat is scaled by ``area_factor`` (drift).  With ``cd_exponent`` n > 0
    the valve's C_d is C_d,nom (dP_valve/dP_ref)^n, dP_valve being the drop
    across the valve alone: dP (C*/C_1 A_0)^2 by eqs. (5)-(7), evaluated once
    with the nominal C_d (a fixed-point iteration would change C* by < 0.01%
    for n = 0.02).
    """
    dp = p_tank - p_down
    if dp <= 0.0:
        return 0.0
    root = math.sqrt(2.0 * prop.density)
    c1a0 = prop.inlet_discharge_coefficient * root * prop.inlet_area
    c2acat = prop.catalyst_discharge_coefficient * root * prop.catalyst_area * area_factor
    if cd_exponent != 0.0:
        c0 = series_flow_coefficient(c1a0, c2acat)
        dp_valve = dp * (c0 / c1a0) ** 2
        c1a0 = c1a0 * (dp_valve / cd_reference) ** cd_exponent
    return series_flow_coefficient(c1a0, c2acat) * math.sqrt(dp)


def valve_side_flow(bed_flow: np.ndarray, command: np.ndarray, delay_samples: int, open_flow_end: float) -> np.ndarray:
    """Liquid flow through the inlet valve from the flow reaching the bed ``delay_samples`` later.

    The transport delay only shifts the liquid column: what passes the valve at
    t_k reaches the bed at t_k + T_u.  The last ``delay_samples`` samples (not
    yet arrived when the run ends) are the command times the open-valve flow at
    the end of the run (the valve lag is ignored there).
    """
    if delay_samples <= 0:
        return bed_flow.copy()
    out = np.empty_like(bed_flow)
    out[:-delay_samples] = bed_flow[delay_samples:]
    out[-delay_samples:] = command[-delay_samples:] * open_flow_end
    return out


@njit(cache=True)
def water_valve_mass_flow(cd, area, density, cd_exponent, cd_reference, p_up, p_down):
    """Liquid flow of the inlet valve alone [kg/s], Ch. II eq. (4), with the pressure-dependent C_d."""
    dp = p_up - p_down
    if dp <= 0.0:
        return 0.0
    if cd_exponent != 0.0:
        cd = cd * (dp / cd_reference) ** cd_exponent
    return cd * area * math.sqrt(2.0 * density * dp)


@njit(cache=True)
def tank_pressure(p_set, ullage, liquid_volume_out):
    """Blow-down tank pressure [Pa]: isothermal nitrogen ullage expanding as liquid leaves."""
    if ullage <= 0.0:
        return p_set
    return p_set * ullage / (ullage + liquid_volume_out)


@njit(cache=True)
def catalyst_substep(m_cat, mdot_in, prop, temperature, h):
    """(m_cat(t+h), mean decomposition rate [kg/s], mean Q_D [W], mean H_out [W]) over a substep."""
    m_new, q_d, h_out = catalyst_pack_step(m_cat, mdot_in, prop, temperature, h)
    mdot_d = (max(m_cat, 0.0) + mdot_in * h - m_new) / h
    return m_new, mdot_d, q_d, h_out




@njit(cache=True)
def wall_terms(p, t_gas, t_wall, c, wall_capacity, outer_conductance):
    """(heat loss of the gas Q [W], dT_wall/dt [K/s]): dynamic wall, or eq. (44) when ``wall_capacity`` is 0."""
    if wall_capacity > 0.0:
        t_phys = c.ambient_temperature + c.temperature_scale * (t_gas - c.ambient_temperature)
        q = c.wall_gas_conductance * (t_phys - t_wall)
        return q, (q - outer_conductance * (t_wall - c.ambient_temperature)) / wall_capacity
    return c.model_heat_loss * heat_loss_ramp(p, c.atmospheric_pressure), 0.0


@njit(cache=True)
def bed_rate(t_bed, q_d, k_cat, c):
    """dT_b/dt [K/s] of the catalyst bed: C_b T_b' = k_cat Q_D - G_b (T_b - T_amb); 0 if the effect is off."""
    if c.bed_heat_capacity <= 0.0:
        return 0.0
    return (k_cat * q_d - c.bed_conductance * (t_bed - c.ambient_temperature)) / c.bed_heat_capacity


@njit(cache=True)
def kinetic_temperature(t_bed, prop, c):
    """T of eq. (23): the bed state, or the rig's fixed catalyst temperature when the effect is off."""
    return t_bed if c.bed_heat_capacity > 0.0 else prop.catalyst_temperature


# ------------------------------------------------------------------------------------- Ch. II: one volume


@njit(cache=True)
def _transfer(h_flow, t_up, c):
    """Mass carried by an enthalpy flow [kg/s] at the upstream gas temperature (module docstring)."""
    return h_flow / (c.specific_heat * t_up)



@njit(cache=True)
def single_volume_rhs(p, m, t_wall, t_bed, volume, volume_rate, h_cat, mdot_d, q_d, exhaust_area, k_cat, c):
    """Rates (P', m', T_wall', T_b') of the Ch. II vessel / held chamber.

    Inflow: the catalyst products (enthalpy ``h_cat``, mass ``mdot_d``);
    exchange with the atmosphere through the exhaust valve (effective area
    ``exhaust_area``) and the leak, signed (air comes back in below the
    atmosphere), enthalpy phi per kg either way (eq. 43, as the model).
    """
    t_gas = p * volume / (m * c.gas_constant)
    h_out = 0.0
    m_out = 0.0
    eff = exhaust_area + c.leak_area
    if eff > 0.0:
        h_out = orifice_mass_flow(eff, p, c.atmospheric_pressure, c.valve_gas_temperature,
                                  c.gas_constant, c.gamma) * c.specific_enthalpy
        m_out = _transfer(h_out, t_gas if h_out > 0.0 else c.ambient_temperature, c)
    q, dt_wall = wall_terms(p, t_gas, t_wall, c, c.wall_heat_capacity, c.wall_outer_conductance)
    dp = energy_pressure_rate(p, volume, volume_rate, h_cat, h_out, q, c.gamma)
    dm = mdot_d - m_out
    return dp, dm, dt_wall, bed_rate(t_bed, q_d, k_cat, c)


@njit(cache=True)
def run_single_volume(inlet_command, exhaust_command, volume, volume_rate, tank_set, dt, n_sub,
                      p0, t_gas0, t_bed0, prop, c):
    """Simulate a Ch. II run (one gas volume fed by the catalyst pack) over every sample.

    Inputs per sample k (held over [t_k, t_k+1)): ``inlet_command`` (0/1, already
    delayed by the transport delay), ``exhaust_command`` (0..1), ``volume`` V(t_k)
    [m^3] and ``volume_rate`` (V(t_k+1) - V(t_k))/dt (so V is exact at the
    samples), ``tank_set`` the tank's set pressure [Pa] (the ullage restarts
    when it changes: a re-pressurised tank).

    Returns an array (n, 11): P, T_gas, T_wall, T_bed, m_cat, inlet mass flow
    (at the end of the sample's last substep), tank pressure, gas mass,
    cumulative liquid mass in, cumulative mass decomposed, exhaust opening,
    at the sample instants t_k.
    """
    n = inlet_command.size
    out = np.empty((n, 11))
    h = dt / n_sub
    p, m = p0, p0 * volume[0] / (c.gas_constant * t_gas0)
    t_wall, t_bed = c.ambient_temperature, t_bed0
    m_cat, u_in, u_ex = 0.0, 0.0, 0.0
    vol_out, m_in_total, m_dec_total = 0.0, 0.0, 0.0
    mdot_in = 0.0
    p_rate = 0.0
    k_cat = prop.catalyst_heat_loss
    p_tank = tank_set[0]
    for k in range(n):
        if k > 0 and tank_set[k] != tank_set[k - 1]:
            vol_out = 0.0
        p_tank = tank_pressure(tank_set[k], c.tank_ullage_volume, vol_out)
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = p, p * volume[k] / (m * c.gas_constant), t_wall, t_bed
        out[k, 4], out[k, 5], out[k, 6], out[k, 7] = m_cat, mdot_in, p_tank, m
        out[k, 8], out[k, 9], out[k, 10] = m_in_total, m_dec_total, u_ex
        if k == n - 1:
            break
        for j in range(n_sub):
            t = k * dt + j * h
            u_in, u_in_mean = lag_step(u_in, inlet_command[k], c.inlet_time_constant, h)
            u_ex, u_ex_mean = lag_step(u_ex, exhaust_command[k], c.exhaust_time_constant, h)
            p_tank = tank_pressure(tank_set[k], c.tank_ullage_volume, vol_out)
            factor = c.catalyst_area_factor + c.catalyst_area_drift * t
            # downstream pressure at the substep's middle (extrapolated with the last rate): 2nd order
            mdot_in = u_in_mean * truth_inlet_mass_flow(prop, factor, c.inlet_cd_exponent,
                                                        c.inlet_cd_reference_pressure, p_tank,
                                                        p + 0.5 * h * p_rate)
            m_cat, mdot_d, q_d, h_cat = catalyst_substep(m_cat, mdot_in, prop,
                                                         kinetic_temperature(t_bed, prop, c), h)
            ex_area = u_ex_mean * c.exhaust_discharge_coefficient * c.exhaust_max_area
            v0 = volume[k] + volume_rate[k] * j * h
            vr = volume_rate[k]
            # classical RK4 on (P, m, T_wall, T_bed) with the substep's catalyst output held
            a1, b1, c1, d1 = single_volume_rhs(p, m, t_wall, t_bed, v0, vr, h_cat, mdot_d, q_d, ex_area, k_cat, c)
            a2, b2, c2, d2 = single_volume_rhs(p + 0.5 * h * a1, m + 0.5 * h * b1, t_wall + 0.5 * h * c1,
                                               t_bed + 0.5 * h * d1, v0 + 0.5 * h * vr, vr, h_cat, mdot_d, q_d,
                                               ex_area, k_cat, c)
            a3, b3, c3, d3 = single_volume_rhs(p + 0.5 * h * a2, m + 0.5 * h * b2, t_wall + 0.5 * h * c2,
                                               t_bed + 0.5 * h * d2, v0 + 0.5 * h * vr, vr, h_cat, mdot_d, q_d,
                                               ex_area, k_cat, c)
            a4, b4, c4, d4 = single_volume_rhs(p + h * a3, m + h * b3, t_wall + h * c3, t_bed + h * d3,
                                               v0 + h * vr, vr, h_cat, mdot_d, q_d, ex_area, k_cat, c)
            p += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            p_rate = a4
            m += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            t_wall += h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
            t_bed += h / 6.0 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
            m_in_total += mdot_in * h
            m_dec_total += mdot_d * h
            vol_out += mdot_in * h / prop.density
    return out


@njit(cache=True)
def run_water_calibration(command, tank_set, dt, n_sub, cd, area, density, p_out, c):
    """Water through the inlet valve alone into a beaker at ``p_out`` (Ch. II sec. 4, Fig. 2-5).

    Returns (n, 3): true mass flow [kg/s] (mean over the sample), tank pressure,
    cumulative mass [kg] at the sample instants (the flow is the sample's mean).
    """
    n = command.size
    out = np.empty((n, 3))
    h = dt / n_sub
    u, vol_out, total = 0.0, 0.0, 0.0
    for k in range(n):
        if k > 0 and tank_set[k] != tank_set[k - 1]:
            vol_out = 0.0
        out[k, 1] = tank_pressure(tank_set[k], c.tank_ullage_volume, vol_out)
        out[k, 2] = total
        mass = 0.0
        for j in range(n_sub):
            u, u_mean = lag_step(u, command[k], c.inlet_time_constant, h)
            p_tank = tank_pressure(tank_set[k], c.tank_ullage_volume, vol_out)
            mdot = u_mean * water_valve_mass_flow(cd, area, density, c.inlet_cd_exponent,
                                                  c.inlet_cd_reference_pressure, p_tank, p_out)
            mass += mdot * h
            vol_out += mdot * h / density
        total += mass
        out[k, 0] = mass / dt
    return out


# ------------------------------------------------------------------------------------- Ch. IV: servo

#: State layout of the Ch. IV plant (RK4 part).
SERVO_STATES = ("pressure_reservoir", "mass_reservoir", "wall_reservoir", "pressure_a", "mass_a", "wall_a",
                "pressure_b", "mass_b", "wall_b", "position", "velocity", "bed_temperature")
(JPR, JMR, JWR, JPA, JMA, JWA, JPB, JMB, JWB, JX, JV, JTB) = range(12)
#: Auxiliary (exactly-stepped) state layout.
SERVO_AUX = ("catalyst_mass", "inlet_opening", "spool", "spool_rate", "tank_volume_out", "mass_in_total",
             "mass_decomposed_total", "time", "inlet_flow", "reservoir_pressure_rate")
(KMC, KUI, KS, KSV, KVO, KMI, KMD, KT, KFL, KPR) = range(10)


@njit(cache=True)
def spool_discharge_coefficient(opening_fraction, c):
    """Truth C_e of the 4-way valve at an opening fraction |A|/A_max.

    C_e(f) = C_avg (1 - d e^{-f/s}) / (1 - d s (1 - e^{-1/s})): the mean over
    0 <= f <= 1 equals the average C_avg the model uses (d = ``spool_cd_drop``,
    s = ``spool_cd_scale``).
    """
    if c.spool_cd_drop <= 0.0:
        return c.valve_discharge_coefficient
    d, s = c.spool_cd_drop, c.spool_cd_scale
    norm = 1.0 - d * s * (1.0 - math.exp(-1.0 / s))
    return c.valve_discharge_coefficient * (1.0 - d * math.exp(-opening_fraction / s)) / norm


@njit(cache=True)
def truth_valve_area(spool, valve, c):
    """True effective signed area (Cd included) of one path of the 4-way valve [m^2], tube loss in series."""
    geometric = spool_to_area(spool, valve)
    if geometric == 0.0:
        return 0.0
    frac = abs(geometric) / valve.max_area
    eff = spool_discharge_coefficient(frac, c) * abs(geometric)
    if c.tube_area > 0.0:
        eff = eff * c.tube_area / math.sqrt(eff * eff + c.tube_area * c.tube_area)
    return eff if geometric > 0.0 else -eff


@njit(cache=True)
def truth_piston_acceleration(x, v, force, cylinder, load, c):
    """Load acceleration [m/s^2] with Stribeck friction (Ch. IV eq. 8 plus the effect); nominal when off.

    Friction B v + [F_c + (F_s - F_c) exp(-(v/v_s)^2)] sgn(v), F_s = F_c (1 + excess);
    Karnopp stiction: at rest (|v| < REST_VELOCITY) the piston sticks while |F| <= F_s.
    End stops as :func:`pipeline.physics.load.piston_acceleration`.
    """
    if c.static_friction_excess <= 0.0:
        return piston_acceleration(x, v, force, cylinder, load)
    fc = load.coulomb_friction
    fs = fc * (1.0 + c.static_friction_excess)
    if abs(v) < REST_VELOCITY:
        if abs(force) <= fs:
            net = 0.0
        else:
            net = force - fs * (1.0 if force > 0.0 else -1.0)
    else:
        level = fc + (fs - fc) * math.exp(-(v / c.stribeck_velocity) ** 2)
        net = force - load.viscous_friction * v - level * (1.0 if v > 0.0 else -1.0)
    accel = net / load.mass
    if x <= 0.0 and accel < 0.0 and v <= 0.0:
        return 0.0
    if x >= cylinder.stroke and accel > 0.0 and v >= 0.0:
        return 0.0
    return accel


@njit(cache=True)
def servo_rhs(y, out, area, h_cat, mdot_d, q_d, k_cat, reservoir_volume, cylinder, load, c):
    """Rates of the Ch. IV plant's RK4 state ``y`` (layout :data:`SERVO_STATES`) into ``out``.

    ``area`` is the true effective signed area of the 4-way valve (+: reservoir
    to A, B to atmosphere).  Flows: orifice law at T_e with enthalpy phi
    (eq. 17) per kg; leakage of every volume to the atmosphere.
    """
    p_atm = c.atmospheric_pressure
    pr, mr, pa, ma, pb, mb = y[JPR], y[JMR], y[JPA], y[JMA], y[JPB], y[JMB]
    x, v = y[JX], y[JV]
    va, vb = chamber_volumes(x, cylinder)
    dva, dvb = chamber_volume_rates(v, cylinder)
    tr = pr * reservoir_volume / (mr * c.gas_constant)
    ta = pa * va / (ma * c.gas_constant)
    tb = pb * vb / (mb * c.gas_constant)
    te, rg, g, phi = c.valve_gas_temperature, c.gas_constant, c.gamma, c.specific_enthalpy
    # 4-way valve: mass flow INTO each chamber (the effective area already holds Cd)
    mdot_a = valve_chamber_mass_flow(area, 1.0, pa, pr, p_atm, te, rg, g)
    mdot_b = valve_chamber_mass_flow(-area, 1.0, pb, pr, p_atm, te, rg, g)
    ha, hb = mdot_a * phi, mdot_b * phi
    # mass moved with each enthalpy flow, at the upstream temperature
    if area > 0.0:  # reservoir <-> A, B <-> atmosphere
        xa = _transfer(ha, tr if mdot_a > 0.0 else ta, c)
        xb = _transfer(hb, c.ambient_temperature if mdot_b > 0.0 else tb, c)
        h_res_out, m_res_out = ha, xa
    elif area < 0.0:  # reservoir <-> B, A <-> atmosphere
        xa = _transfer(ha, c.ambient_temperature if mdot_a > 0.0 else ta, c)
        xb = _transfer(hb, tr if mdot_b > 0.0 else tb, c)
        h_res_out, m_res_out = hb, xb
    else:
        xa = xb = h_res_out = m_res_out = 0.0
    # leaks to the atmosphere (signed: air comes back in below the atmosphere)
    hl_r = hl_a = hl_b = 0.0
    if c.reservoir_leak_area > 0.0:
        hl_r = orifice_mass_flow(c.reservoir_leak_area, pr, p_atm, te, rg, g) * phi
    if c.leak_area > 0.0:
        hl_a = orifice_mass_flow(c.leak_area, pa, p_atm, te, rg, g) * phi
        hl_b = orifice_mass_flow(c.leak_area, pb, p_atm, te, rg, g) * phi
    t_amb = c.ambient_temperature
    qr, out[JWR] = wall_terms(pr, tr, y[JWR], c, c.reservoir_wall_heat_capacity,
                              c.reservoir_wall_outer_conductance)
    qa, out[JWA] = wall_terms(pa, ta, y[JWA], c, c.wall_heat_capacity, c.wall_outer_conductance)
    qb, out[JWB] = wall_terms(pb, tb, y[JWB], c, c.wall_heat_capacity, c.wall_outer_conductance)
    out[JPR] = energy_pressure_rate(pr, reservoir_volume, 0.0, h_cat, h_res_out + hl_r, qr, g)
    out[JMR] = mdot_d - m_res_out - _transfer(hl_r, tr if hl_r > 0.0 else t_amb, c)
    out[JPA] = energy_pressure_rate(pa, va, dva, ha, hl_a, qa, g)
    out[JMA] = xa - _transfer(hl_a, ta if hl_a > 0.0 else t_amb, c)
    out[JPB] = energy_pressure_rate(pb, vb, dvb, hb, hl_b, qb, g)
    out[JMB] = xb - _transfer(hl_b, tb if hl_b > 0.0 else t_amb, c)
    force = pneumatic_force(pa, pb, p_atm, cylinder)
    out[JX] = v
    out[JV] = truth_piston_acceleration(x, v, force, cylinder, load, c)
    out[JTB] = bed_rate(y[JTB], q_d, k_cat, c)


@njit(cache=True)
def servo_advance(y, aux, inlet_command, spool_input, ideal_spool, tank_set, dt, n_sub, n_spool,
                  reservoir_volume, prop, cylinder, load, valve, spool, c):
    """Advance the Ch. IV plant by one sample ``dt`` in place.

    ``inlet_command`` is the inlet valve command already delayed by the
    transport delay; ``spool_input`` the coil force [N] (spool dynamics on,
    ``ideal_spool`` False; stepped with :func:`pipeline.physics.valve.spool_step`
    on ``n_sub * n_spool`` steps) or the spool position itself (ideal spool).
    Returns the true effective signed valve area at the end of the sample.
    """
    h = dt / n_sub
    hs = h / n_spool
    k_cat = prop.catalyst_heat_loss
    n_state = y.size
    k1 = np.empty(n_state)
    k2 = np.empty(n_state)
    k3 = np.empty(n_state)
    k4 = np.empty(n_state)
    tmp = np.empty(n_state)
    if ideal_spool:
        aux[KS] = spool_input
        aux[KSV] = 0.0
    for j in range(n_sub):
        t = aux[KT] + j * h
        u, u_mean = lag_step(aux[KUI], inlet_command, c.inlet_time_constant, h)
        aux[KUI] = u
        p_tank = tank_pressure(tank_set, c.tank_ullage_volume, aux[KVO])
        factor = c.catalyst_area_factor + c.catalyst_area_drift * t
        # reservoir pressure at the substep's middle (extrapolated with the last rate): 2nd order
        mdot_in = u_mean * truth_inlet_mass_flow(prop, factor, c.inlet_cd_exponent,
                                                 c.inlet_cd_reference_pressure, p_tank,
                                                 y[JPR] + 0.5 * h * aux[KPR])
        m_new, mdot_d, q_d, h_cat = catalyst_substep(aux[KMC], mdot_in, prop,
                                                     kinetic_temperature(y[JTB], prop, c), h)
        aux[KMC] = m_new
        aux[KMI] += mdot_in * h
        aux[KMD] += mdot_d * h
        aux[KVO] += mdot_in * h / prop.density
        aux[KFL] = mdot_in
        # valve area over the substep: spool at the substep's middle
        if not ideal_spool:
            s, sv = aux[KS], aux[KSV]
            half = n_spool // 2
            s_mid = s
            for i in range(n_spool):
                s, sv = spool_step(s, sv, spool_input, hs, spool)
                if i == half - 1:
                    s_mid = s
            if n_spool < 2:
                s_mid = s
            aux[KS], aux[KSV] = s, sv
            area = truth_valve_area(s_mid, valve, c)
        else:
            area = truth_valve_area(aux[KS], valve, c)
        servo_rhs(y, k1, area, h_cat, mdot_d, q_d, k_cat, reservoir_volume, cylinder, load, c)
        for i in range(n_state):
            tmp[i] = y[i] + 0.5 * h * k1[i]
        servo_rhs(tmp, k2, area, h_cat, mdot_d, q_d, k_cat, reservoir_volume, cylinder, load, c)
        for i in range(n_state):
            tmp[i] = y[i] + 0.5 * h * k2[i]
        servo_rhs(tmp, k3, area, h_cat, mdot_d, q_d, k_cat, reservoir_volume, cylinder, load, c)
        for i in range(n_state):
            tmp[i] = y[i] + h * k3[i]
        servo_rhs(tmp, k4, area, h_cat, mdot_d, q_d, k_cat, reservoir_volume, cylinder, load, c)
        v_old = y[JV]
        for i in range(n_state):
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        aux[KPR] = k4[JPR]
        # stick capture at a velocity reversal (Karnopp with a fixed step) and inelastic end stops
        if v_old != 0.0 and v_old * y[JV] <= 0.0:
            force = pneumatic_force(y[JPA], y[JPB], c.atmospheric_pressure, cylinder)
            level = load.coulomb_friction * (1.0 + max(c.static_friction_excess, 0.0))
            if abs(force) <= level:
                y[JV] = 0.0
        if y[JX] < 0.0:
            y[JX] = 0.0
            if y[JV] < 0.0:
                y[JV] = 0.0
        elif y[JX] > cylinder.stroke:
            y[JX] = cylinder.stroke
            if y[JV] > 0.0:
                y[JV] = 0.0
    aux[KT] += dt
    return truth_valve_area(aux[KS], valve, c)


@njit(cache=True)
def servo_acceleration(y, cylinder, load, c):
    """True load acceleration [m/s^2] at the state ``y``."""
    force = pneumatic_force(y[JPA], y[JPB], c.atmospheric_pressure, cylinder)
    return truth_piston_acceleration(y[JX], y[JV], force, cylinder, load, c)


@njit(cache=True)
def servo_temperatures(y, reservoir_volume, cylinder, c):
    """(T_reservoir, T_a, T_b) [K] = P V / (m R_m) of the tracked gas masses."""
    va, vb = chamber_volumes(y[JX], cylinder)
    r = c.gas_constant
    return (y[JPR] * reservoir_volume / (y[JMR] * r), y[JPA] * va / (y[JMA] * r), y[JPB] * vb / (y[JMB] * r))


# ------------------------------------------------------------------------------------- packed parameters
# numba's dispatcher types every NamedTuple argument field by field on each call (~100 us for a rig);
# the closed loop calls the plant once per sample, so the parameters travel as one float array and
# the NamedTuples are rebuilt inside njit code (cheap).

# the unpackers below spell the field counts out; fail at import if a NamedTuple grows
assert (len(PropellantParameters._fields), len(GasProperties._fields), len(ProductGasParameters._fields),
        len(CylinderGeometry._fields), len(LoadParameters._fields), len(ValveParameters._fields),
        len(SpoolParameters._fields), len(PlantConstants._fields)) == (14, 3, 9, 6, 3, 5, 6, 33)


def pack_rig(rig: ChemofluidicRig) -> np.ndarray:
    """A chemofluidic rig as a flat float array (order: see :func:`unpack_rig`)."""
    p = rig.products
    values = [rig.atmospheric_pressure, rig.volume, rig.exhaust_max_area, *rig.propellant, *p.gas, *p[1:],
              *rig.cylinder, *rig.load, *rig.valve]
    return np.array(values, dtype=np.float64)


@njit(cache=True)
def unpack_rig(a):
    """The :class:`ChemofluidicRig` of :func:`pack_rig` (name ``"packed"``), inside njit code."""
    i = 3
    prop = PropellantParameters(a[i], a[i + 1], a[i + 2], a[i + 3], a[i + 4], a[i + 5], a[i + 6], a[i + 7],
                                a[i + 8], a[i + 9], a[i + 10], a[i + 11], a[i + 12], a[i + 13])
    i += 14
    gas = GasProperties(a[i], a[i + 1], a[i + 2])
    i += 3
    products = ProductGasParameters(gas, a[i], a[i + 1], a[i + 2], a[i + 3], a[i + 4], a[i + 5], a[i + 6],
                                    a[i + 7])
    i += 8
    cyl = CylinderGeometry(a[i], a[i + 1], a[i + 2], a[i + 3], a[i + 4], a[i + 5])
    i += 6
    load = LoadParameters(a[i], a[i + 1], a[i + 2])
    i += 3
    valve = ValveParameters(a[i], a[i + 1], a[i + 2], a[i + 3], a[i + 4])
    return ChemofluidicRig("packed", a[0], a[1], prop, products, cyl, load, valve, a[2])


def pack_spool_and_constants(spool: SpoolParameters, c: PlantConstants) -> np.ndarray:
    """Spool actuator and plant constants as one float array."""
    return np.array([*spool, *c], dtype=np.float64)


@njit(cache=True)
def unpack_spool_and_constants(a):
    spool = SpoolParameters(a[0], a[1], a[2], a[3], a[4], a[5])
    i = 6
    c = PlantConstants(a[i], a[i + 1], a[i + 2], a[i + 3], a[i + 4], a[i + 5], a[i + 6], a[i + 7], a[i + 8],
                       a[i + 9], a[i + 10], a[i + 11], a[i + 12], a[i + 13], a[i + 14], a[i + 15], a[i + 16],
                       a[i + 17], a[i + 18], a[i + 19], a[i + 20], a[i + 21], a[i + 22], a[i + 23], a[i + 24],
                       a[i + 25], a[i + 26], a[i + 27], a[i + 28], a[i + 29], a[i + 30], a[i + 31], a[i + 32])
    return spool, c


@njit(cache=True)
def servo_advance_packed(y, aux, inlet_command, spool_input, ideal_spool, tank_set, dt, n_sub, n_spool,
                         truth_packed, extra_packed):
    """:func:`servo_advance` with the truth rig from :func:`pack_rig` and spool / constants packed."""
    rig = unpack_rig(truth_packed)
    spool, c = unpack_spool_and_constants(extra_packed)
    return servo_advance(y, aux, inlet_command, spool_input, ideal_spool, tank_set, dt, n_sub, n_spool,
                         rig.volume, rig.propellant, rig.cylinder, rig.load, rig.valve, spool, c)


@njit(cache=True)
def servo_outputs_packed(y, truth_packed, extra_packed):
    """(true load acceleration [m/s^2], T_reservoir, T_a, T_b [K]) at the state ``y``."""
    rig = unpack_rig(truth_packed)
    _, c = unpack_spool_and_constants(extra_packed)
    tr, ta, tb = servo_temperatures(y, rig.volume, rig.cylinder, c)
    return servo_acceleration(y, rig.cylinder, rig.load, c), tr, ta, tb
