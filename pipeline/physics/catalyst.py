"""Catalyst pack: first-order decomposition, wall loss and the enthalpy it delivers.

Ch. II sec. 3.2.2, eqs. (19) to (23), (27), (33); Ch. IV eqs. (4), (5).  The
state of the pack is the undecomposed peroxide solution it holds, m_cat [kg]:

    dm_cat/dt = mdot_in - mdot_D,     mdot_D = m_cat / tau           (eqs. 21, 22)
    tau       = 1 / (K_o exp(-E_a / (R T_cat)))                       (eq. 23)
    Q_D       = Delta H_r mdot_D                                      (eq. 19)
    Q_E       = k_cat Q_D                                             (eq. 27)
    H_out     = mdot_in C_p (T_in - T_ref) + Q_D - Q_E                (eq. 33)

which is eq. (34), H_out / mdot_in = C_p T_in + (1 - k_cat) Delta H_r / (tau s + 1).
``mdot_in`` is the flow that reaches the bed: a caller with a transport delay
(Ch. IV: 15 ms) passes the inlet flow of ``transport_delay`` seconds ago.
The mass that leaves the pack as gas is mdot_D = mdot_in - dm_cat/dt.

Choices (documented deviations / readings of the text):

* Delta H_r is per kg of solution (the 70% value, 2021 kJ/kg), with liquid
  water as product, as eq. (18) does (:func:`thermochem.heat_of_decomposition`).
  The solution decomposes as a whole; its water is carried along.
* Temperature reference of C_p T_in: 0 degC (T_ref = 273.15 K), the zero of the
  steam tables that eq. (43) takes h_f, h_fg from.  The dissertation's own
  numbers require a near-zero liquid term: with Table 2-1 the 300 cm3 vessel at
  a 589 kPa drop heats at 279 kPa/s from (1 - k_cat) Delta H_r alone, 288 kPa/s
  with C_p (T_in - 273.15 K) at T_in = 293.15 K, but 412 kPa/s with C_p T_in in
  kelvin (C_p = 725.1 cal/(kg K) = 3034 J/(kg K) gives 889 kJ/kg, 44% of
  Delta H_r).  FIGURES.md quotes ~280 kPa/s, so kelvin is ruled out.
* Temperature in eq. (23): ``temperature`` argument, normally
  ``propellant.catalyst_temperature``, a constant as the text holds T_high
  constant (after eq. 24).  Not the liquid inlet temperature: at 293 to 300 K
  tau is 11 to 4 s, so the pressure would keep rising for seconds after the
  valve closed, against Fig. 2-6 (rise stops with the valve).  Not the
  product temperature of a fully hot bed (>= 450 K, tau <= 3 us): then eq. (23)
  is an instantaneous gain, while Ch. IV builds tau into the predictor's state
  matrix (eq. 11) as a lag comparable to the 15 ms delay.  The rigs use
  350 K (tau = 9.0 ms): a warm bed, lag felt by 50 ms pulses, not by 1 s ones.
* The rate mdot_D uses max(m_cat, 0) so that an integrator overshoot below
  zero does not release negative heat.

Gas temperature implied by this energy balance.  Each kg that reaches an
ideal-gas vessel brings h_in = C_p (T_in - T_ref) + (1 - k_cat) Delta H_r
= 1920 kJ/kg (Table 2-1, T_in = 293.15 K).  Filling a rigid vessel adiabatically
from (nearly) empty, dU = h_in dm with U = P V/(gamma - 1) gives
T = P V/(m R_m) = (gamma - 1) h_in / R_m = 1590 K (inflow stagnation
temperature h_in / c_p = 1198 K).  The adiabatic decomposition temperature of
70% H2O2 is about 506 K (handbooks; 538 K from our heats of formation without
heat of dilution, :func:`thermochem.adiabatic_decomposition_temperature`).  The
model thus puts roughly three times the physical P V per kg of propellant into
a vessel: Delta H_r with *liquid* water counts the latent heat of the steam
as sensible gas energy (with water vapour as product, 70% releases only
384 kJ/kg).  The wall losses k_cat and eq. (44) and the fitted constants
absorb this in the dissertation; the emulator and the observers both use the
model as written, so they agree with each other, not with a real steam
temperature.
"""

from __future__ import annotations

import math

from numba import njit

from pipeline.physics.thermochem import (
    ENTHALPY_REFERENCE_TEMPERATURE,
    decomposition_rate_constant,
    heat_of_decomposition,
)


@njit(cache=True)
def catalyst_pack_rates(m_cat, mdot_in, propellant, temperature):
    """(dm_cat/dt [kg/s], Q_D [W], H_out [W]) of the catalyst pack, Ch. II eqs. (19)-(23), (27), (33).

    Parameters:
        m_cat: undecomposed solution in the pack [kg].
        mdot_in: propellant mass flow reaching the bed [kg/s] (delayed inlet flow).
        propellant: :class:`pipeline.physics.params.PropellantParameters`.
        temperature: T of eq. (23) [K], normally ``propellant.catalyst_temperature``.

    Returns the rate of change of m_cat, the decomposition heat release rate
    Q_D = Delta H_r m_cat / tau, and the enthalpy rate delivered downstream
    H_out = mdot_in C_p (T_in - 273.15 K) + (1 - k_cat) Q_D.  Scalars.
    """
    rate = decomposition_rate_constant(propellant.pre_exponential_factor, propellant.activation_energy,
                                       temperature)
    mdot_decomposed = rate * max(m_cat, 0.0)
    heat_release = heat_of_decomposition(propellant.mass_fraction_h2o2) * mdot_decomposed
    heat_loss = propellant.catalyst_heat_loss * heat_release
    sensible = mdot_in * propellant.specific_heat * (propellant.inlet_temperature - ENTHALPY_REFERENCE_TEMPERATURE)
    return mdot_in - mdot_decomposed, heat_release, sensible + heat_release - heat_loss


@njit(cache=True)
def catalyst_pack_step(m_cat, mdot_in, propellant, temperature, dt):
    """Exact step of the pack over ``dt`` [s] with ``mdot_in`` held constant.

    Eqs. (21), (22) are linear in m_cat, so with k = 1/tau
    m(t + dt) = m e^{-k dt} + (mdot_in / k)(1 - e^{-k dt}), stable for any
    dt even when tau is microseconds (hot bed).  Returns
    (m_cat(t + dt), mean Q_D over the step [W], mean H_out over the step [W]),
    the means being the decomposed mass (mdot_in dt - (m_new - m)) times
    Delta H_r divided by dt, so energy is conserved exactly step by step.
    """
    rate = decomposition_rate_constant(propellant.pre_exponential_factor, propellant.activation_energy,
                                       temperature)
    m0 = max(m_cat, 0.0)
    decay = math.exp(-rate * dt)
    if rate > 0.0:
        m_new = m0 * decay + mdot_in / rate * (1.0 - decay)
    else:
        m_new = m0 + mdot_in * dt
    decomposed = m0 + mdot_in * dt - m_new
    heat_release = heat_of_decomposition(propellant.mass_fraction_h2o2) * decomposed / dt
    sensible = mdot_in * propellant.specific_heat * (propellant.inlet_temperature - ENTHALPY_REFERENCE_TEMPERATURE)
    return m_new, heat_release, sensible + (1.0 - propellant.catalyst_heat_loss) * heat_release
