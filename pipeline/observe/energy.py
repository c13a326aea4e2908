"""Energy-based Lyapunov pressure observers, Ch. III sec. 3.1 and Ch. IV sec. 4.

Pneumatic (Ch. III eq. 4, isothermal):

    dPhat/dt = R T mdot_hat / V - (dV/dt / V) Phat

with ``mdot_hat`` the orifice law (Ch. III eq. 3, :mod:`pipeline.physics.orifice`)
evaluated at the *estimated* chamber pressure, the known signed valve area
(A_va = A_v, A_vb = -A_v, eq. 23) and the rig's discharge coefficient.  The
chamber law is isothermal (gamma = 1) as eq. (4) and the Lyapunov argument of
eqs. (7) to (9) require; the flow law keeps the gas's gamma (the flow through
the orifice is isentropic either way).

Chemofluidic (Ch. IV eq. 22; the text's dot on gamma is a typo):

    dPhat/dt = (R/c_v)/V [H_in_hat - H_out_hat - Q] - gamma (dV/dt / V) Phat

with R/c_v = gamma - 1 and, per Ch. IV eq. (17), both enthalpy flows equal
``mdot * h_p`` where ``h_p = x_O2 c_p,O2 T_ex + x_H2O (h_f + x h_fg)`` is the
specific enthalpy of the products (eq. 20 phi(T), Ch. II eq. 43), from
:func:`pipeline.physics.thermochem.product_enthalpy` (which references the O2
term to 0 degC like the steam tables).  ``mdot`` is
the 4-way valve flow between the *measured* reservoir pressure and the
estimated chamber pressure (charging) or between the chamber and atmosphere
(discharging), at the products' gas constant, gamma and valve temperature.
Choices made here (documented deviations/completions of the text):

- Q is Ch. II eq. (44) with T_high held constant (as the text says), the same
  for both chambers.  A constant Q would pull a closed, resting chamber below
  atmospheric without bound, so it is applied only while the estimate is above
  atmospheric, ramped in linearly over the first :data:`HEAT_LOSS_RAMP` Pa.
- The 4-way valve uses ``rig.valve.discharge_coefficient`` (the same C_e as the
  pneumatic case); the gas properties are ``rig.products.gas``.

Input convention (both observers, and the step kernels the emulator calls):
every input is sample-and-hold over [t_k, t_k+1): valve area, supply/reservoir
pressure and velocity v_k are held, dV/dt = A v_k, and the chamber volume is
held at its value at the middle of the interval, V(x_k + v_k dt/2) (position
clamped to the stroke).  Holding V makes each chamber ODE autonomous over a
sample, which the integrator exploits; taking it at the interval midpoint,
extrapolated with the measured velocity, keeps the volume second-order
accurate, so the product P V that the Lyapunov function of eq. (5) measures is
carried from sample to sample to O((v dt/V)^3).  The tests' reference solution
integrates the same held-input ODE with scipy.  Against a plant whose motion is
continuous, holding v over the sample amounts to integrating the position by a
left Riemann sum of the velocity, which leaves an O(dt) bias of about
P A |delta v| dt / (2 V) in the estimate: about 2 kPa on a 2 Hz, 30 mm Festo run
at 1 kHz, 0.5 kPa at 4 kHz (measured; a causal one-sample kernel cannot use
x_k+1 to avoid it).

Integration: exponential Rosenbrock-Euler with adaptive sub-steps per sample
(:mod:`pipeline.observe._ode`): exact on the linear dV/dt term, second order,
unconditionally stable on the stiff flow term near the end stops and near
pressure equilibrium with the port.
"""

from __future__ import annotations

import math

import numpy as np
from numba import float64, njit, vectorize

from ..errors import BadInputError
from ..physics import thermochem
from ..physics.chamber import HEAT_LOSS_RAMP, wall_heat_loss_rate
from ..physics.params import ChemofluidicRig, PneumaticRig
from . import _inputs
from ._ode import VOLUME_FLOOR, advance_chamber, orifice_constants



@njit(cache=True)
def held_volumes(x, v, dt, cylinder):
    """(V_a, V_b, dV_a/dt, dV_b/dt) held over one sample (module docstring).

    V at x + v dt/2 clamped to [0, stroke], Ch. II eqs. (49), (50) with dead
    volumes; dV/dt = (A_a v, -A_b v).
    """
    xm = x + 0.5 * v * dt
    if xm < 0.0:
        xm = 0.0
    elif xm > cylinder.stroke:
        xm = cylinder.stroke
    va = cylinder.dead_volume_a + cylinder.area_a * xm
    vb = cylinder.dead_volume_b + cylinder.area_b * (cylinder.stroke - xm)
    if va < VOLUME_FLOOR:
        va = VOLUME_FLOOR
    if vb < VOLUME_FLOOR:
        vb = VOLUME_FLOOR
    return va, vb, cylinder.area_a * v, -cylinder.area_b * v


@njit(cache=True)
def _energy_step_pneumatic(pa, pb, x, v, area, ps, dt, cylinder, cd, p_atm, oc, rt):
    va, vb, dva, dvb = held_volumes(x, v, dt, cylinder)
    # A_va = A_v, A_vb = -A_v (eq. 23): positive area = A to supply, B to exhaust.
    if area > 0.0:
        port_a, port_b, eff = ps, p_atm, cd * area
    else:
        port_a, port_b, eff = p_atm, ps, -cd * area
    pa = advance_chamber(pa, va, dva, eff, port_a, oc, rt, 1.0, 0.0, 0.0, 1.0, dt)
    pb = advance_chamber(pb, vb, dvb, eff, port_b, oc, rt, 1.0, 0.0, 0.0, 1.0, dt)
    return pa, pb


@njit(cache=True)
def energy_step_pneumatic(pa, pb, x, v, area, ps, dt, rig):
    """Advance the pneumatic energy observer (Ch. III eq. 4) by one sample.

    Parameters: estimated chamber pressures ``pa``, ``pb`` [Pa] at t_k; the
    samples at t_k of position ``x`` [m], velocity ``v`` [m/s], signed
    geometric valve area ``area`` [m^2] and supply pressure ``ps`` [Pa];
    ``dt`` = t_k+1 - t_k [s]; ``rig`` a :class:`PneumaticRig`.  Inputs are held
    over the sample (module docstring).  Returns (pa, pb) at t_k+1.
    """
    oc = orifice_constants(rig.gas.gas_constant, rig.gas.temperature, rig.gas.gamma)
    rt = rig.gas.gas_constant * rig.gas.temperature
    return _energy_step_pneumatic(pa, pb, x, v, area, ps, dt, rig.cylinder,
                                  rig.valve.discharge_coefficient, rig.atmospheric_pressure, oc, rt)


@njit(cache=True)
def _energy_step_chemofluidic(pa, pb, x, v, area, pr, dt, cylinder, cd, p_atm, oc, gamma,
                              flow_gain, heat_term):
    va, vb, dva, dvb = held_volumes(x, v, dt, cylinder)
    if area > 0.0:
        port_a, port_b, eff = pr, p_atm, cd * area
    else:
        port_a, port_b, eff = p_atm, pr, -cd * area
    pa = advance_chamber(pa, va, dva, eff, port_a, oc, flow_gain, gamma, heat_term, p_atm,
                         HEAT_LOSS_RAMP, dt)
    pb = advance_chamber(pb, vb, dvb, eff, port_b, oc, flow_gain, gamma, heat_term, p_atm,
                         HEAT_LOSS_RAMP, dt)
    return pa, pb


@njit(cache=True)
def energy_step_chemofluidic(pa, pb, x, v, area, pr, dt, rig, specific_enthalpy, heat_loss_rate):
    """Advance the chemofluidic energy observer (Ch. IV eq. 22) by one sample.

    As :func:`energy_step_pneumatic` with ``pr`` the measured reservoir
    pressure [Pa] and ``rig`` a :class:`ChemofluidicRig`.  ``specific_enthalpy``
    [J/kg] (Ch. IV eq. 17/20) and ``heat_loss_rate`` [W] (Ch. II eq. 44) are
    the rig constants from :func:`chemofluidic_observer_constants` (CoolProp is
    not callable from numba, so they are computed once outside).
    """
    gas = rig.products.gas
    oc = orifice_constants(gas.gas_constant, gas.temperature, gas.gamma)
    return _energy_step_chemofluidic(pa, pb, x, v, area, pr, dt, rig.cylinder,
                                     rig.valve.discharge_coefficient, rig.atmospheric_pressure, oc,
                                     gas.gamma, (gas.gamma - 1.0) * specific_enthalpy,
                                     (gas.gamma - 1.0) * heat_loss_rate)


def chemofluidic_observer_constants(rig: ChemofluidicRig) -> tuple[float, float]:
    """(specific enthalpy of the products [J/kg], chamber heat loss [W]) for Ch. IV eq. (22).

    h_p = x_O2 c_p,O2 (T_ex - 273.15 K) + x_H2O (h_f + x h_fg)  (Ch. IV eqs. 17, 20;
    Ch. II eq. 43) by :func:`pipeline.physics.thermochem.product_enthalpy`, with
    the product mass fractions of the rig's peroxide concentration and the
    saturated-water enthalpies at T_ex (the rig's stored values, or CoolProp
    through :func:`~pipeline.physics.thermochem.saturated_water_enthalpies` when a
    hand-built rig leaves them NaN).
    Q = (k_ch A / l) (T_high - T_atm)  (Ch. II eq. 44, T_high constant).
    """
    _inputs.check_rig(rig, ChemofluidicRig, "the chemofluidic energy observer")
    products = rig.products
    t_ex = products.exhaust_temperature
    x_h2o, x_o2 = thermochem.product_mass_fractions(rig.propellant.mass_fraction_h2o2)
    h_f, h_fg = products.saturated_liquid_enthalpy, products.vaporisation_enthalpy
    if not (math.isfinite(h_f) and math.isfinite(h_fg)):
        h_f, h_fg = thermochem.saturated_water_enthalpies(t_ex)
    h = float(thermochem.product_enthalpy(x_o2, products.oxygen_specific_heat, t_ex, x_h2o, h_f, h_fg,
                                          products.dryness_fraction))
    q = float(wall_heat_loss_rate(products.chamber_heat_loss, products.wall_temperature_difference))
    if not (math.isfinite(h) and h > 0.0 and math.isfinite(q) and q >= 0.0):
        raise BadInputError(f"rig {rig.name!r}: product enthalpy {h!r} J/kg and heat loss {q!r} W "
                            "must be finite, > 0 and >= 0")
    return h, q


@njit(cache=True)
def _run_pneumatic(time, x, v, area, ps, pa0, pb0, cylinder, cd, p_atm, oc, rt):
    n = time.size
    pa = np.empty(n)
    pb = np.empty(n)
    pa[0] = pa0
    pb[0] = pb0
    scalar_ps = ps.size == 1
    for k in range(n - 1):
        p_s = ps[0] if scalar_ps else ps[k]
        pa[k + 1], pb[k + 1] = _energy_step_pneumatic(pa[k], pb[k], x[k], v[k], area[k], p_s,
                                                      time[k + 1] - time[k], cylinder, cd, p_atm, oc, rt)
    return pa, pb


@njit(cache=True)
def _run_chemofluidic(time, x, v, area, pr, pa0, pb0, cylinder, cd, p_atm, oc, gamma, flow_gain,
                      heat_term):
    n = time.size
    pa = np.empty(n)
    pb = np.empty(n)
    pa[0] = pa0
    pb[0] = pb0
    scalar_pr = pr.size == 1
    for k in range(n - 1):
        p_r = pr[0] if scalar_pr else pr[k]
        pa[k + 1], pb[k + 1] = _energy_step_chemofluidic(pa[k], pb[k], x[k], v[k], area[k], p_r,
                                                         time[k + 1] - time[k], cylinder, cd, p_atm,
                                                         oc, gamma, flow_gain, heat_term)
    return pa, pb


def energy_observer_pneumatic(time, position, velocity, valve_area, supply_pressure, rig: PneumaticRig,
                              initial_pressure=None) -> tuple[np.ndarray, np.ndarray]:
    """Estimated chamber pressures (pa_hat, pb_hat) [Pa] over a log, Ch. III eq. (4).

    ``time`` [s] strictly increasing; ``position`` [m], ``velocity`` [m/s] and
    the signed geometric ``valve_area`` [m^2] (+: A to supply) per sample;
    ``supply_pressure`` [Pa abs] scalar or per sample.  ``initial_pressure``:
    None (atmospheric in both chambers), a scalar, or (P_a0, P_b0).  Sample 0
    of the result is the initial estimate; sample k+1 follows from the inputs
    held at sample k.  Raises :class:`~pipeline.errors.BadInputError` on bad
    shapes, non-finite values or a wrong rig type.
    """
    t, x, v, a, ps, pa0, pb0 = _inputs.servo_inputs(rig, "energy_observer_pneumatic", time, position, velocity, valve_area,
                                                    supply_pressure, initial_pressure)
    n = t.size
    gas = rig.gas
    oc = orifice_constants(gas.gas_constant, gas.temperature, gas.gamma)
    return _run_pneumatic(t, x, v, a, ps, pa0, pb0, rig.cylinder, rig.valve.discharge_coefficient,
                          rig.atmospheric_pressure, oc, gas.gas_constant * gas.temperature)


def energy_observer_chemofluidic(time, position, velocity, valve_area, reservoir_pressure,
                                 rig: ChemofluidicRig, initial_pressure=None) -> tuple[np.ndarray, np.ndarray]:
    """Estimated chamber pressures (pa_hat, pb_hat) [Pa] over a log, Ch. IV eq. (22).

    As :func:`energy_observer_pneumatic`, with the measured hot-gas
    ``reservoir_pressure`` [Pa abs] (scalar or per sample) as the supply.
    """
    _inputs.check_rig(rig, ChemofluidicRig, "energy_observer_chemofluidic")
    t = _inputs.time_axis(time)
    n = t.size
    x = _inputs.channel(position, "position", n)
    v = _inputs.channel(velocity, "velocity", n)
    a = _inputs.channel(valve_area, "valve_area", n)
    pr = _inputs.pressure_channel(reservoir_pressure, "reservoir_pressure", n)
    pa0, pb0 = _inputs.initial_pressures(initial_pressure, rig.atmospheric_pressure)
    h, q = chemofluidic_observer_constants(rig)
    gas = rig.products.gas
    oc = orifice_constants(gas.gas_constant, gas.temperature, gas.gamma)
    return _run_chemofluidic(t, x, v, a, pr, pa0, pb0, rig.cylinder, rig.valve.discharge_coefficient,
                             rig.atmospheric_pressure, oc, gas.gamma, (gas.gamma - 1.0) * h,
                             (gas.gamma - 1.0) * q)


@vectorize([float64(float64, float64, float64, float64, float64, float64)], cache=True)
def lyapunov_energy(pa, pb, pa_hat, pb_hat, va, vb):
    """Lyapunov function of the energy observer [J^2], Ch. III eq. (5) / Ch. IV eq. (23).

    V = 1/2 ((P_a - Phat_a) V_a)^2 + 1/2 ((P_b - Phat_b) V_b)^2.
    """
    ea = (pa - pa_hat) * va
    eb = (pb - pb_hat) * vb
    return 0.5 * (ea * ea + eb * eb)
