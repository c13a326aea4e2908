"""Our observer chamber model: a gas temperature state, wall heat exchange and leaks (issue 13 item 4).

The dissertation's pneumatic observers hold the chamber thermodynamics fixed: the energy-based observer
is isothermal (Ch. III eq. 4, ``R T mdot``, gamma = 1 on dV/dt), the force-error observer adiabatic
(Ch. III eq. 2, ``gamma R T mdot``).  Neither has leaks.  With the realised valve opening fed in
(:mod:`pipeline.observe.valve_input`) what keeps them out of the text's band on the slow runs is the
leakage, and on the fast sweeps the chamber's heat exchange (docs/IDENTIFICATION.md).  Ours, for both
observers (``run --observer-chamber ours``), per chamber i = a, b:

mass (Ch. III eq. 3 for every path j, signed into the chamber)::

    dm_i/dt = sum_j mdot_ij                                                       (C1)

first law of an open volume of ideal gas (Ch. II eqs. 46, 47 applied to air; Ch. III eq. 2 plus heat),
with (gamma - 1) c_p = gamma R::

    dP_i/dt = [gamma R sum_j T_up,j mdot_ij - (gamma - 1) Q_i - gamma P_i dV_i/dt] / V_i           (C2)

wall heat exchange, Newton's law on the wall area (:mod:`pipeline.physics.wall_heat` eq. 1)::

    Q_i = h A_w,i (T_i - T_w),   T_i = P_i V_i / (m_i R)                          (C3)

The upstream temperature T_up,j is the supply's (inflow from the supply), the wall's (inflow from the
exhaust) or the chamber's own (outflow), so the gas temperature is a state and the law is neither
isothermal nor polytropic: h -> 0 gives the adiabatic eq. (2), h -> infinity holds T_i = T_w and gives
the isothermal eq. (4) (with T_w = the supply temperature, as in the rig file).  A polytropic exponent
n would fix P V^n along the motion whatever the flows; (C2)-(C3) let it follow from the motion's speed
(fast: near adiabatic; slow: near isothermal), which is what the emulated sweep needs.

Paths j (Ch. III eq. 3, effective areas, the same gas law):

- the valve: C_d(A) A from the supply to the chamber the spool opens to, and from the other chamber to
  the exhaust (eq. 23 sign convention, as the dissertation's observers);
- the valve-land leakage ``land_leak_area`` in parallel on all four paths (supply -> A, A -> exhaust,
  supply -> B, B -> exhaust) whatever the spool does: a spool valve's clearance at its metering lands;
- the piston-seal leak ``piston_leak_area`` between the chambers.

Wall area A_w: the two end faces of the bore and the barrel over the chamber's length V_i / A_i
(:func:`chamber_wall_area`; the rod's surface is left out: h is an effective coefficient on this area).
T_w is held at the rig's gas temperature.  h and the two leak areas are not rig values: they are
identified from sensors runs (:mod:`pipeline.replay.identify_chamber`), jointly with C_d(opening).

Observers with this chamber: the energy-based observer is the open-loop copy of (C1)-(C3) (its
estimate converges for the reason the dissertation's does, the dissipative orifice law); the
force-error observer adds the correction k_i dF of Ch. III eq. (10) to dP_i/dt with the gains of
eqs. (15)-(18) (gamma of the gas; the derivation involves only the -gamma dV/dt P term, which (C2)
shares), and the same correction to the mass, k_i dF V_i / (R T_i), so that a correction changes the
gas content at the estimated temperature rather than heating the gas.

Ch. IV (a :class:`~pipeline.physics.params.ChemofluidicRig`; ``run --observer-chamber ours`` on a Ch. IV log,
issue 13 item 4).  The same (C1)-(C3) on the chambers of the dissertation's energy-based observer, Ch. IV
eq. (22) dP/dt = (R/c_v)/V [H_in - H_out - Q] - gamma (dV/dt / V) P, with only its flow law and its Q replaced:

- the flows are eq. (22)'s: the orifice law (Ch. IV eq. 7) at the valve gas temperature T_e between the
  measured reservoir pressure (or the atmosphere) and the chamber, each kilogram carrying the products'
  enthalpy phi of eq. (17) (:func:`pipeline.observe.energy.chemofluidic_observer_constants`), so the pressure
  equation is eq. (22)'s term for term; what the gas temperature state adds is the mass, moved with each
  enthalpy flow at the upstream gas's temperature, H / (c_p T_up) (T_up = T_in, the hot reservoir gas, on
  inflow; the chamber's own T on outflow; the ambient for air drawn back in), the bookkeeping of the Ch. IV
  truth plant (:mod:`pipeline.emulate.chemofluidic_plant`, "Gas temperature");
- Q is (C3), h A_w (T - T_w) on the chamber's wall area with T_w the ambient (the propellant inlet
  temperature), in place of eq. (44)'s constant 14.7 W (which drains a chamber sealed in the spool's overlap by
  ~1 atm/s): it fades as the gas cools and a resting chamber is not pulled below the wall temperature;
- the leak is the one the emulated Ch. IV rig has: each chamber to the atmosphere (``vent_leak_area``, in
  parallel with the valve's exhaust path; no valve-land or piston-seal leak there).

h -> 0 with no vent is eq. (22) with Q = 0 whatever T_in (the pressure depends on the enthalpy flows only);
h, the vent and T_in are identified by ``identify --valve-model --chamber-model`` on Ch. IV sensors runs
(:func:`pipeline.replay.identify_valve_chemo.identify_chamber_model_chemofluidic`).

Initial state: the given pressure at the wall temperature.  Inputs are held over each sample as in
:mod:`pipeline.observe.energy` (valve area, supply, velocity v_k), but the position moves inside the sample,
x_k + v_k tau, and the volume with it: with a temperature state, a volume held at the midpoint while dV/dt
acts would bias T = P V / (m R), and through the wall heat the pressure, by P dV dt / (2 V) (1.3 kPa at
0.4 m/s, 1 kHz).  (P, m) are carried from sample to sample; the force-error gains use the midpoint volumes
as the dissertation's observer.  Integration: classical RK4 on
(P_a, m_a, P_b, m_b) with sub-steps of at most :data:`MAX_SUBSTEP` and short enough for the fastest
rate of the sample (outflow, wall heat, correction gain; at most :data:`MAX_SUBSTEPS_PER_SAMPLE`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from ..errors import BadInputError
from ..physics.orifice import orifice_mass_flow
from ..physics.params import ChemofluidicRig, PneumaticRig
from . import _inputs
from ._ode import VOLUME_FLOOR
from .energy import held_volumes
from .force_error import DEFAULT_GAIN_RATE_LIMIT, bounded_gains, pressure_force_from_motion

__all__ = ["ChamberModel", "CHAMBER_MODELS", "chamber_wall_area", "chamber_state_rates", "chamber_observer",
           "chamber_observer_pneumatic", "simulate_chamber_model", "chemofluidic_chamber_constants",
           "read_chamber_model", "MAX_SUBSTEP"]

#: The observers' chamber law: the dissertation's (eq. 4 isothermal / eq. 2 adiabatic) or ours (this module).
CHAMBER_MODELS = ("dissertation", "ours")
#: Longest observer step [s] with our chamber: a 1 kHz log is integrated on a sub-grid of this step with the
#: inputs interpolated linearly (:mod:`pipeline.observe.substep`; the held velocity's left-Riemann position
#: bias, ~2 kPa on a 2 Hz run at 1 ms, falls with the step).
OURS_MAX_STEP = 2.5e-4
#: Longest RK4 sub-step [s].
MAX_SUBSTEP = 2.5e-4
#: Most RK4 sub-steps per log sample.
MAX_SUBSTEPS_PER_SAMPLE = 400
#: Largest RK4 step times the fastest rate of the sample (RK4 is stable to 2.78).
_STEP_RATE = 0.5
_MASS_FLOOR = 1e-12


@dataclass(frozen=True)
class ChamberModel:
    """h [W/(m^2 K)] and the effective leak areas [m^2] of our chamber model (module docstring).

    ``vent_leak_area``: each chamber to the exhaust (the Ch. IV fittings' leak, :mod:`pipeline.emulate`);
    ``inflow_temperature`` [K]: the temperature at which the Ch. IV hot gas enters a chamber (its mass
    H / (c_p T_in)); 0: the rig's valve gas temperature.  Both unused (0) on the pneumatic rig.
    """

    heat_transfer_coefficient: float
    land_leak_area: float
    piston_leak_area: float
    source: str = ""
    vent_leak_area: float = 0.0
    inflow_temperature: float = 0.0


@njit(cache=True)
def chamber_wall_area(volume, chamber_area, bore_area):
    """A_w [m^2]: two bore faces and the barrel (perimeter 2 sqrt(pi A_bore)) over L = V / A_chamber."""
    return 2.0 * bore_area + 2.0 * math.sqrt(math.pi * bore_area) * volume / chamber_area


@njit(cache=True)
def _path(area, p_ext, t_ext, p_ch, t_ch, r, g, t_flow, t_phi):
    """(mass flow into the chamber [kg/s], its enthalpy flow [W]/(c_p)) through one path: T_up by direction.

    ``t_flow`` 0: air (Ch. III), the orifice law at T_up and enthalpy c_p T_up per kg.  ``t_flow`` > 0: the
    Ch. IV products (eqs. 7, 17), the orifice law at the valve gas temperature ``t_flow`` carrying
    phi = c_p ``t_phi`` per kg, and the mass that enthalpy is, H / (c_p T_up), moved at the upstream gas's
    temperature (the truth plant's bookkeeping, :mod:`pipeline.emulate.chemofluidic_plant`).
    """
    if area <= 0.0:
        return 0.0, 0.0
    t_up = t_ext if p_ext >= p_ch else t_ch
    if t_flow > 0.0:
        e = orifice_mass_flow(area, p_ext, p_ch, t_flow, r, g) * t_phi
        return e / t_up, e
    m = orifice_mass_flow(area, p_ext, p_ch, t_up, r, g)
    return m, t_up * m


@njit(cache=True)
def chamber_state_rates(pa, ma, pb, mb, va, vb, dva, dvb, eff, ps, p_atm, t_s, t_w, r, g, h, land, piston,
                        bore, k1, k2, force, area_a, area_b, vent=0.0, t_flow=0.0, t_phi=0.0):
    """d/dt of (P_a, m_a, P_b, m_b), eqs. (C1)-(C3) of the module docstring, plus the k_i dF correction.

    ``eff`` the signed effective valve area C_d(A) A [m^2] (+: A to supply, B to exhaust); ``ps`` supply,
    ``p_atm`` exhaust [Pa]; ``t_s`` supply (Ch. IV: the inflowing gas), ``t_w`` wall (and exhaust air)
    temperature [K]; ``h`` [W/(m^2 K)], ``land`` / ``piston`` / ``vent`` (each chamber to the exhaust,
    Ch. IV) leak areas [m^2]; ``bore`` the bore area [m^2]; ``k1``, ``k2`` [Pa/(N s)] the force-error
    gains with ``force`` the pressure force the motion requires (0, 0 for the energy observer);
    ``t_flow``, ``t_phi`` the flow law of :func:`_path` (0: air).
    """
    ta = pa * va / (ma * r)
    tb = pb * vb / (mb * r)
    sup_a = (eff if eff > 0.0 else 0.0) + land
    exh_b = sup_a
    sup_b = (-eff if eff < 0.0 else 0.0) + land
    exh_a = sup_b
    m1, e1 = _path(sup_a, ps, t_s, pa, ta, r, g, t_flow, t_phi)
    m2, e2 = _path(exh_a + vent, p_atm, t_w, pa, ta, r, g, t_flow, t_phi)
    m3, e3 = _path(sup_b, ps, t_s, pb, tb, r, g, t_flow, t_phi)
    m4, e4 = _path(exh_b + vent, p_atm, t_w, pb, tb, r, g, t_flow, t_phi)
    m5, e5 = _path(piston, pb, tb, pa, ta, r, g, t_flow, t_phi)  # B -> A through the seal
    qa = h * chamber_wall_area(va, area_a, bore) * (ta - t_w) if h > 0.0 else 0.0
    qb = h * chamber_wall_area(vb, area_b, bore) * (tb - t_w) if h > 0.0 else 0.0
    dpa = (g * r * (e1 + e2 + e5) - (g - 1.0) * qa - g * pa * dva) / va
    dpb = (g * r * (e3 + e4 - e5) - (g - 1.0) * qb - g * pb * dvb) / vb
    dma = m1 + m2 + m5
    dmb = m3 + m4 - m5
    if k1 != 0.0 or k2 != 0.0:
        df = force - (area_a * pa - area_b * pb)
        dpa += k1 * df
        dpb += k2 * df
        dma += k1 * df * va / (r * ta)
        dmb += k2 * df * vb / (r * tb)
    return dpa, dma, dpb, dmb


@njit(cache=True)
def _fastest_rate(pa, ma, pb, mb, va, vb, eff, r, g, h, land, piston, bore, area_a, area_b, k1, k2, vent):
    """An upper estimate of the sample's fastest rate [1/s]: choked outflow, wall heat, correction."""
    ta = max(pa * va / (ma * r), 1.0)
    tb = max(pb * vb / (mb * r), 1.0)
    area = abs(eff) + 2.0 * land + piston + vent
    flow = g * area * math.sqrt(r * max(ta, tb)) * 0.7 / min(va, vb)
    cv = r / (g - 1.0)
    heat = 0.0
    if h > 0.0:
        heat = max(h * chamber_wall_area(va, area_a, bore) / (ma * cv),
                   h * chamber_wall_area(vb, area_b, bore) / (mb * cv)) * g
    gain = max(abs(k1), abs(k2)) * max(area_a, area_b)
    return flow + heat + gain


@njit(cache=True)
def _volumes(x, v, cylinder):
    """(V_a, V_b, dV_a/dt, dV_b/dt) at position ``x`` (clamped to the stroke; no volume rate at a stop)."""
    xc = min(max(x, 0.0), cylinder.stroke)
    va = max(cylinder.dead_volume_a + cylinder.area_a * xc, VOLUME_FLOOR)
    vb = max(cylinder.dead_volume_b + cylinder.area_b * (cylinder.stroke - xc), VOLUME_FLOOR)
    if xc != x or (xc == 0.0 and v < 0.0) or (xc == cylinder.stroke and v > 0.0):
        return va, vb, 0.0, 0.0
    return va, vb, cylinder.area_a * v, -cylinder.area_b * v


@njit(cache=True)
def _rates_at(tau, y0, y1, y2, y3, x, v, cylinder, eff, ps, p_atm, t_s, t_w, r, g, h, land, piston, k1, k2, force,
              vent, t_flow, t_phi):
    va, vb, dva, dvb = _volumes(x + v * tau, v, cylinder)
    return chamber_state_rates(y0, y1, y2, y3, va, vb, dva, dvb, eff, ps, p_atm, t_s, t_w, r, g, h, land, piston,
                               cylinder.area_a, k1, k2, force, cylinder.area_a, cylinder.area_b, vent, t_flow, t_phi)


@njit(cache=True)
def _advance(pa, ma, pb, mb, x, v, cylinder, eff, ps, p_atm, t_s, t_w, r, g, h, land, piston, k1, k2, force, dt,
             vent, t_flow, t_phi):
    """RK4 over ``dt``: position x + v tau inside the sample (the volume moves with it, so T = P V / (m R)
    stays the gas law's at every stage); sub-steps of at most MAX_SUBSTEP and _STEP_RATE / rate."""
    va, vb, _, _ = _volumes(x, v, cylinder)
    rate = _fastest_rate(pa, ma, pb, mb, va, vb, eff, r, g, h, land, piston, cylinder.area_a, cylinder.area_a,
                         cylinder.area_b, k1, k2, vent)
    n = int(math.ceil(max(dt / MAX_SUBSTEP, dt * rate / _STEP_RATE) - 1e-9))
    n = min(max(n, 1), MAX_SUBSTEPS_PER_SAMPLE)
    s = dt / n
    args = (x, v, cylinder, eff, ps, p_atm, t_s, t_w, r, g, h, land, piston, k1, k2, force, vent, t_flow, t_phi)
    tau = 0.0
    for _ in range(n):
        a1, b1, c1, d1 = _rates_at(tau, pa, ma, pb, mb, *args)
        a2, b2, c2, d2 = _rates_at(tau + 0.5 * s, pa + 0.5 * s * a1, ma + 0.5 * s * b1, pb + 0.5 * s * c1,
                                   mb + 0.5 * s * d1, *args)
        a3, b3, c3, d3 = _rates_at(tau + 0.5 * s, pa + 0.5 * s * a2, ma + 0.5 * s * b2, pb + 0.5 * s * c2,
                                   mb + 0.5 * s * d2, *args)
        a4, b4, c4, d4 = _rates_at(tau + s, pa + s * a3, ma + s * b3, pb + s * c3, mb + s * d3, *args)
        pa = max(pa + s * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0, 1.0)
        ma = max(ma + s * (b1 + 2.0 * b2 + 2.0 * b3 + b4) / 6.0, _MASS_FLOOR)
        pb = max(pb + s * (c1 + 2.0 * c2 + 2.0 * c3 + c4) / 6.0, 1.0)
        mb = max(mb + s * (d1 + 2.0 * d2 + 2.0 * d3 + d4) / 6.0, _MASS_FLOOR)
        tau += s
    return pa, ma, pb, mb


@njit(cache=True)
def _run(time, x, v, acc, area, ps, pa0, pb0, ta0, tb0, cylinder, load, cd, p_atm, t_s, t_w, r, g, h, land, piston,
         correct, rate_limit, split, vent, t_flow, t_phi):
    """The chamber model (and, ``correct``, the force-error correction) over a log; returns (P_a, P_b, T_a, T_b)."""
    n = time.size
    out_pa = np.empty(n)
    out_pb = np.empty(n)
    out_ta = np.empty(n)
    out_tb = np.empty(n)
    pa, pb = pa0, pb0
    va, vb, _, _ = _volumes(x[0], v[0], cylinder)
    ma = pa * va / (r * ta0)
    mb = pb * vb / (r * tb0)
    out_pa[0], out_pb[0], out_ta[0], out_tb[0] = pa, pb, ta0, tb0
    scalar_ps = ps.size == 1
    for k in range(n - 1):
        dt = time[k + 1] - time[k]
        k1, k2, force = 0.0, 0.0, 0.0
        if correct:
            # the gains at the sample's midpoint volumes, as the dissertation's force-error observer
            hva, hvb, hdva, hdvb = held_volumes(x[k], v[k], dt, cylinder)
            k1, k2 = bounded_gains(hva, hvb, hdva, hdvb, cylinder.area_a, cylinder.area_b, g, rate_limit, split)
            force = pressure_force_from_motion(v[k], acc[k], p_atm, cylinder, load)
        p_s = ps[0] if scalar_ps else ps[k]
        pa, ma, pb, mb = _advance(pa, ma, pb, mb, x[k], v[k], cylinder, cd * area[k], p_s, p_atm, t_s, t_w, r, g,
                                  h, land, piston, k1, k2, force, dt, vent, t_flow, t_phi)
        # (P, m) carried to the next sample; its volume comes from the next measured position
        va, vb, _, _ = _volumes(x[k + 1], v[k + 1], cylinder)
        out_pa[k + 1], out_pb[k + 1] = pa, pb
        out_ta[k + 1], out_tb[k + 1] = pa * va / (ma * r), pb * vb / (mb * r)
    return out_pa, out_pb, out_ta, out_tb


def _check_model(model: ChamberModel, where: str) -> None:
    values = (model.heat_transfer_coefficient, model.land_leak_area, model.piston_leak_area, model.vent_leak_area,
              model.inflow_temperature)
    if not all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0 for v in values):
        raise BadInputError(f"{where}: chamber_model needs heat_transfer_coefficient, land_leak_area, "
                            f"piston_leak_area, vent_leak_area and inflow_temperature finite and >= 0, got {values}")


def simulate_chamber_model(time, position, velocity, valve_area, supply_pressure, rig: PneumaticRig | ChemofluidicRig,
                           model: ChamberModel, initial_pressure=None, initial_temperature=None,
                           acceleration=None, gain_rate_limit: float = DEFAULT_GAIN_RATE_LIMIT,
                           gain_split: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(P_a, P_b [Pa], T_a, T_b [K]) of our chamber model over a log (module docstring).

    Inputs as :func:`pipeline.observe.energy.energy_observer_pneumatic` (``valve_area`` the signed area the
    observers take: the rig's C_nom is applied).  ``initial_temperature``: None (the wall temperature,
    the rig's gas temperature), a scalar or a pair.  ``acceleration`` given: the force-error observer
    (Ch. III eq. 10 correction, gains as :func:`pipeline.observe.force_error.force_error_gains`), else the
    energy-based observer's open-loop model.  A :class:`ChemofluidicRig`: the Ch. IV chambers of
    :func:`chemofluidic_chamber_constants` (``supply_pressure`` the measured reservoir pressure).
    """
    _check_model(model, model.source or "chamber model")
    t, x, v, a, ps, pa0, pb0 = _inputs.servo_inputs(rig, "our chamber model", time, position, velocity, valve_area,
                                                    supply_pressure, initial_pressure,
                                                    kinds=(PneumaticRig, ChemofluidicRig))
    n = t.size
    if isinstance(rig, ChemofluidicRig):
        gas = rig.products.gas
        t_w, t_in, t_flow, t_phi = chemofluidic_chamber_constants(rig, model)
    else:
        gas = rig.gas
        t_w = float(rig.gas.temperature)
        t_in, t_flow, t_phi = t_w, 0.0, 0.0
    ta0, tb0 = (t_w, t_w) if initial_temperature is None else _inputs.initial_pressures(initial_temperature, t_w)
    correct = acceleration is not None
    acc = _inputs.channel(acceleration, "acceleration", n) if correct else np.zeros(n)
    limit = float(gain_rate_limit)
    if not limit > 0.0:
        raise BadInputError(f"gain_rate_limit must be > 0 1/s, got {gain_rate_limit!r}")
    split = -1.0 if gain_split is None else float(gain_split)
    if gain_split is not None and not 0.0 <= split <= 1.0:
        raise BadInputError(f"gain_split must be None or in [0, 1], got {gain_split!r}")
    return _run(t, x, v, acc, a, ps, pa0, pb0, ta0, tb0, rig.cylinder, rig.load, rig.valve.discharge_coefficient,
                rig.atmospheric_pressure, t_in, t_w, gas.gas_constant, gas.gamma,
                float(model.heat_transfer_coefficient), float(model.land_leak_area), float(model.piston_leak_area),
                correct, limit, split, float(model.vent_leak_area), t_flow, t_phi)


def chemofluidic_chamber_constants(rig: ChemofluidicRig, model: ChamberModel) -> tuple[float, float, float, float]:
    """(T_w, T_in, T_e, phi / c_p) [K] of our chamber model on the Ch. IV rig (module docstring, "Ch. IV").

    T_w the wall and the air outside (the rig's ambient, the propellant inlet temperature); T_in the
    inflowing gas (``model.inflow_temperature``, 0: T_e); T_e the valve gas temperature of the orifice law
    (Ch. IV eq. 7) and phi the products' specific enthalpy of eq. (17) (as the eq. 22 observer:
    :func:`pipeline.observe.energy.chemofluidic_observer_constants`), over c_p = gamma R / (gamma - 1).
    """
    from .energy import chemofluidic_observer_constants

    phi, _ = chemofluidic_observer_constants(rig)
    gas = rig.products.gas
    cp = gas.gamma * gas.gas_constant / (gas.gamma - 1.0)
    t_e = float(gas.temperature)
    t_in = float(model.inflow_temperature) if model.inflow_temperature > 0.0 else t_e
    return float(rig.propellant.inlet_temperature), t_in, t_e, phi / cp


def chamber_observer(time, position, velocity, valve_area, supply_pressure, rig: PneumaticRig | ChemofluidicRig,
                     model: ChamberModel, initial_pressure=None, acceleration=None,
                     **gain_options: Any) -> tuple[np.ndarray, np.ndarray]:
    """Estimated (P_a, P_b) [Pa] of the energy-based observer (``acceleration`` None) or the force-error
    observer (``acceleration`` given) with our chamber model (:func:`simulate_chamber_model`), Ch. III or IV."""
    pa, pb, _, _ = simulate_chamber_model(time, position, velocity, valve_area, supply_pressure, rig, model,
                                          initial_pressure, None, acceleration, **gain_options)
    return pa, pb


#: The Ch. III name of :func:`chamber_observer` (the same function).
chamber_observer_pneumatic = chamber_observer


def chamber_force_error_observer_pneumatic(time, position, velocity, acceleration, valve_area, supply_pressure,
                                           rig: PneumaticRig, model: ChamberModel | None = None, initial_pressure=None,
                                           **gain_options: Any) -> tuple[np.ndarray, np.ndarray]:
    """The force-error observer on our chamber model, in the argument order of
    :func:`pipeline.observe.force_error.force_error_observer_pneumatic` (``model`` required)."""
    if model is None:
        raise BadInputError("the force-error observer on our chamber model needs a ChamberModel")
    return chamber_observer(time, position, velocity, valve_area, supply_pressure, rig, model, initial_pressure,
                            acceleration, **gain_options)


def chamber_record(model: ChamberModel) -> dict[str, Any]:
    """The JSON-ready record of the chamber model a run used (``metrics.observer_inputs.chamber_model``)."""
    return {"model": "ours (pipeline.observe.chamber_model)", "source": model.source,
            "heat_transfer_coefficient": model.heat_transfer_coefficient, "land_leak_area": model.land_leak_area,
            "piston_leak_area": model.piston_leak_area, "vent_leak_area": model.vent_leak_area,
            "inflow_temperature": model.inflow_temperature, "observers": ["energy", "force_error"]}


def _number(table: dict, key: str, path: Path, default: float | None = None) -> float:
    if default is not None and key not in table:
        return default
    entry = table.get(key)
    value = entry.get("value") if isinstance(entry, dict) else entry
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0.0:
        raise BadInputError(f"{path}: chamber_model.{key} must be a finite number >= 0, got {value!r}")
    return float(value)


def read_chamber_model(path: str | os.PathLike) -> ChamberModel:
    """The :class:`ChamberModel` of the ``[chamber_model]`` table of a valve-model file
    (``identify --valve-model --chamber-model``); a BadInputError (exit 2) naming the file otherwise."""
    p = Path(path)
    try:
        table = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise BadInputError(f"{p}: not a valve/chamber-model file ({exc})") from exc
    model = table.get("chamber_model")
    if not isinstance(model, dict):
        raise BadInputError(f"{p}: no [chamber_model] table (observer_chamber='ours' needs a file written by "
                            "`identify --valve-model --chamber-model`)")
    h, land, piston = (_number(model, k, p) for k in ("heat_transfer_coefficient", "land_leak_area",
                                                      "piston_leak_area"))
    vent, t_in = (_number(model, k, p, 0.0) for k in ("vent_leak_area", "inflow_temperature"))
    return ChamberModel(h, land, piston, source=str(p), vent_leak_area=vent, inflow_temperature=t_in)


#: Rigs with a valve + chamber model identified from the shipped runs (package data next to this module).
_PACKAGED = {"festo_slt20": "valve_chamber_model_festo_slt20.toml",
             "ch4_centralized": "valve_chamber_model_ch4_centralized.toml"}


def packaged_chamber_model_path(rig_name: str) -> Path | None:
    """The packaged valve + chamber model file of ``rig_name``, or None."""
    name = _PACKAGED.get(str(rig_name))
    return Path(__file__).with_name(name) if name else None


def resolve_chamber_model(valve_model: Any, rig: Any) -> tuple[Path, ChamberModel] | str:
    """(file, ChamberModel) for ``observer_chamber='ours'``: the given valve-model file (it must hold a
    ``[chamber_model]`` table, else BadInputError) or the rig's packaged one; a reason string without one."""
    if not isinstance(rig, (PneumaticRig, ChemofluidicRig)):
        return "observer_chamber='ours' is our chamber model of the Ch. III / IV servos; this is not a servo rig"
    if valve_model is not None and not isinstance(valve_model, (str, os.PathLike)):
        raise BadInputError("observer_chamber='ours' needs a valve-model file (with [chamber_model]), not a "
                            f"{type(valve_model).__name__}")
    path = Path(valve_model) if valve_model is not None else packaged_chamber_model_path(getattr(rig, "name", ""))
    if path is None:
        return (f"observer_chamber='ours' needs a chamber model for rig {getattr(rig, 'name', '?')!r}: identify one "
                "with `identify LOG --also LOG... --valve-model --chamber-model -o FILE` and pass --valve-model FILE")
    model = read_chamber_model(path)
    if valve_model is None:
        model = dataclasses.replace(model, source=f"packaged {path.name}")
    return path, model
