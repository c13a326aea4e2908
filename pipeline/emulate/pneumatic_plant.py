"""Truth plant of the Ch. III pneumatic servo axis (Festo SLT-20-150 + two ganged MPYE-5 valves).

What the rig does and the observers / the sliding-mode controller do not model:

- **Chamber energy balance with the gas temperature as a state** and finite
  heat exchange with the walls (Ch. II eqs. 44, 47 applied to air): the
  chambers sit between the isothermal law of the energy observer (Ch. III
  eq. 4) and the adiabatic law of Ch. III eq. (2).  State per chamber: the
  pressure P (``pipeline.physics.chamber.energy_pressure_rate`` with
  H = c_p T_up mdot) and the gas mass m; T = P V / (m R).  Walls at ambient.
- **Discharge coefficient that falls at small openings** (Ch. III sec. 6: "at
  small valve openings ... the discharge coefficient is much lower than the
  average value"): Cd(A) = Cd_peak (1 - exp(-A/A_c)), with Cd_peak chosen so
  the mean of Cd(A) over 0 <= A <= A_max equals the nominal (average) Cd:
  Cd_peak = Cd_avg / (1 - (A_c/A_max)(1 - exp(-A_max/A_c))).
- **Spool dynamics**: the MPYE's internal position loop as a 2nd-order lag
  (100 Hz, damping 0.7), driven by the spool command, which carries the 100 Hz
  **dither** of Ch. III sec. 6.
- **Tubes between valve and chambers**: a transport delay tau = L/c on the
  valve opening felt at the chamber (the tube holds no gas; its volume is part
  of the dead volume) and a flow loss as an orifice in series with each valve
  path (the series rule 1/A^2 = 1/A_1^2 + 1/A_2^2 of Ch. II eq. 7's C*).
- **Stribeck friction**: level F_c + (F_s - F_c) exp(-(v/v_s)^2) plus viscous
  B v, with static F_s > Coulomb F_c; Karnopp stiction of
  ``pipeline.physics.load.piston_acceleration`` with a stick capture at
  velocity reversals in the integrator.
- **Leakage**: across the piston seal (an orifice between the chambers) and
  across the valve lands at null (a constant clearance orifice from the supply
  to each chamber and from each chamber to the exhaust).
- **Parameter scatter between runs** (seeded; truth only, the observer and the
  controller keep the nominal rig values): mass, friction, Cd.

Everything is switchable through :class:`PneumaticTruthEffects`
(``PneumaticTruthEffects.none()`` gives the nominal model: adiabatic chambers,
constant Cd, ideal spool, no tubes, Coulomb + viscous friction, no leakage,
no scatter).

Integration: classical RK4 with a fixed substep (20 per 1 ms sample by
default) in numba; the spool command and the external force are held /
interpolated over the sample.  The delayed valve opening comes from a ring
buffer of the opening on the substep grid (the delay is rounded to a whole
number of substeps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from pipeline.emulate.effects import TruthEffects
from pipeline.physics.chamber import (
    chamber_volume_rates,
    chamber_volumes,
    energy_pressure_rate,
    wall_heat_loss_rate,
)
from pipeline.physics.load import piston_acceleration, pneumatic_force
from pipeline.physics.orifice import orifice_mass_flow
from pipeline.physics.params import (
    CylinderGeometry,
    LoadParameters,
    PneumaticRig,
    ValveParameters,
)
from pipeline.physics.valve import spool_to_area

#: State vector layout of the truth plant.
STATE_NAMES = ("position", "velocity", "pressure_a", "mass_a", "pressure_b", "mass_b", "spool", "spool_rate")
IX, IV, IPA, IMA, IPB, IMB, IS, ISD = range(8)
N_STATES = 8


@dataclass(frozen=True)
class PneumaticTruthEffects(TruthEffects):
    """Unmodelled effects of the truth plant; every field is a size, 0 switches it off.

    Defaults are the emulator's best physical guesses for the Ch. III rig (all
    ON); ``none()`` is the nominal model the observer and SMC are built on.
    """

    #: Chamber wall heat transfer coefficient h [W/(m^2 K)] on the bore + end faces (walls at
    #: ambient); 30 W/(m^2 K) gives a thermal time constant m c_v/(h A_w) of ~0.7 s at mid-stroke and
    #: 540 kPa (measured small-cylinder values are a few tenths of a second to a few seconds).
    #: 0: adiabatic chambers (Ch. III eq. 2).
    heat_transfer_coefficient: float = 30.0
    #: Cd fall-off opening A_c as a fraction of the full valve area: Cd(A) = Cd_peak (1 - exp(-A/A_c)),
    #: mean over the opening = nominal Cd; 0.1 gives Cd(5% open) = 0.31, Cd(full) = 0.78 for Cd_avg = 0.7.
    #: 0: constant Cd.
    cd_falloff_fraction: float = 0.1
    #: Bandwidth of the MPYE's internal spool position loop [Hz] (2nd order, damping below). 0: ideal spool.
    spool_bandwidth_hz: float = 100.0
    #: Damping ratio of the spool loop (parameter of the effect above).
    spool_damping: float = 0.7
    #: Dither on the spool command [m amplitude], Ch. III sec. 6 ("100 Hz, small amplitude"):
    #: 5% of the 1 mm full spool stroke. 0: no dither.
    dither_amplitude: float = 5e-5
    #: Dither frequency [Hz] (parameter of the effect above).
    dither_frequency_hz: float = 100.0
    #: Tube length valve -> chamber [m]: transport delay L/c, c = sqrt(gamma R T) (0.3 m -> 0.87 ms,
    #: the 0.3 m of tube counted in the rig's dead volume). 0: no delay.
    tube_length: float = 0.3
    #: Effective series orifice area of tube + fittings [m^2]: PUN-4 tube (2.6 mm bore, 5.3 mm^2),
    #: loss coefficient K ~ f L/D + fittings ~ 5.5 -> A/sqrt(K) = 2.3 mm^2 (-19% flow at the full
    #: 1.67 mm^2 effective valve opening, -1% at 20% opening).
    #: 0: lossless.
    tube_loss_area: float = 2.3e-6
    #: Stribeck excess (F_s - F_c)/F_c of the static over the Coulomb friction. 0: Coulomb only.
    static_friction_excess: float = 0.5
    #: Stribeck velocity v_s [m/s] (parameter of the effect above).
    stribeck_velocity: float = 5e-3
    #: Effective (Cd included) orifice area of the piston-seal leak between the chambers [m^2]:
    #: 1e-9 m^2 ~ 3.5 Nl/h choked at 5 bar (a sound seal; worn seals leak ten times more). 0: tight.
    piston_leak_area: float = 1e-9
    #: Effective orifice area of the valve clearance leak at each metering land [m^2], supply -> chamber
    #: and chamber -> exhaust, independent of the spool: 1e-8 m^2 (0.6% of the full effective area)
    #: ~ 0.85 Nl/min per land when choked; holding mid-stroke (chambers at ~540/620 kPa) the valve passes
    #: ~1.4 Nl/min of supply air (the order of a zero-lapped spool valve; MPYE data not re-verified). 0: off.
    valve_null_leak_area: float = 1e-8
    #: Scatter of the moving mass between runs (uniform, +/- fraction). 0: nominal.
    mass_scatter: float = 0.03
    #: Scatter of the friction (B, F_c, F_s; one common factor) between runs (uniform, +/- fraction).
    friction_scatter: float = 0.10
    #: Scatter of the average discharge coefficient between runs (uniform, +/- fraction).
    cd_scatter: float = 0.05

    #: Fields that switch an effect (the others are parameters of one of these).
    SWITCHES = ("heat_transfer_coefficient", "cd_falloff_fraction", "spool_bandwidth_hz", "dither_amplitude",
                "tube_length", "tube_loss_area", "static_friction_excess", "piston_leak_area",
                "valve_null_leak_area", "mass_scatter", "friction_scatter", "cd_scatter")


class PlantParameters(NamedTuple):
    """Numbers of one truth plant (after scatter), numba-friendly. SI units."""

    cylinder: CylinderGeometry
    load: LoadParameters  # scattered mass, B, F_c
    valve: ValveParameters  # geometry for spool_to_area; Cd is the scattered average
    static_friction: float  # F_s [N] (= F_c when Stribeck is off)
    stribeck_velocity: float  # [m/s]
    atmospheric_pressure: float  # exhaust and ambient [Pa]
    supply_pressure: float  # [Pa]
    supply_temperature: float  # [K]
    wall_temperature: float  # [K]
    gas_constant: float
    gamma: float
    cd_peak: float  # Cd_peak of the fall-off law (or the constant Cd)
    cd_falloff_area: float  # A_c [m^2]; 0 = constant Cd
    spool_omega: float  # [rad/s]; 0 = ideal spool
    spool_damping: float
    tube_loss_area: float  # [m^2]; 0 = lossless
    delay_substeps: int  # tube transport delay in substeps; 0 = none
    heat_transfer_coefficient: float  # [W/(m^2 K)]
    piston_leak_area: float  # [m^2]
    valve_leak_area: float  # [m^2]
    piston_locked: float  # 1.0 holds the piston (tests of the chamber thermodynamics)
    rest_velocity: float  # Karnopp band [m/s]


def cd_peak_for_average(cd_average: float, falloff_area: float, max_area: float) -> float:
    """Cd_peak such that the mean of Cd_peak (1 - exp(-A/A_c)) over 0..A_max is ``cd_average``."""
    if falloff_area <= 0.0:
        return cd_average
    ratio = falloff_area / max_area
    return cd_average / (1.0 - ratio * (1.0 - math.exp(-1.0 / ratio)))


def plant_parameters(rig: PneumaticRig, effects: PneumaticTruthEffects, seed: int | None = 0,
                     substep: float = 5e-5, piston_locked: bool = False) -> PlantParameters:
    """Truth-plant numbers from the nominal rig, the effects and the run's seed (scatter).

    The scatter draws come from their own stream (``numpy.random.default_rng([seed, 7])``),
    so the sensor noise streams do not shift them.
    """
    rng = np.random.default_rng([0 if seed is None else seed, 7])
    u_mass, u_fric, u_cd = rng.uniform(-1.0, 1.0, size=3)
    mass = rig.load.mass * (1.0 + effects.mass_scatter * u_mass)
    fric = 1.0 + effects.friction_scatter * u_fric
    cd_avg = rig.valve.discharge_coefficient * (1.0 + effects.cd_scatter * u_cd)
    load = LoadParameters(mass, rig.load.viscous_friction * fric, rig.load.coulomb_friction * fric)
    valve = rig.valve._replace(discharge_coefficient=cd_avg)
    falloff = effects.cd_falloff_fraction * rig.valve.max_area
    gas = rig.gas
    if effects.tube_length > 0.0:
        sound = math.sqrt(gas.gamma * gas.gas_constant * gas.temperature)
        delay_substeps = max(1, int(round(effects.tube_length / sound / substep)))
    else:
        delay_substeps = 0
    return PlantParameters(
        cylinder=rig.cylinder, load=load, valve=valve,
        static_friction=load.coulomb_friction * (1.0 + effects.static_friction_excess),
        stribeck_velocity=max(effects.stribeck_velocity, 1e-9),
        atmospheric_pressure=rig.atmospheric_pressure, supply_pressure=rig.supply_pressure,
        supply_temperature=gas.temperature, wall_temperature=gas.temperature,
        gas_constant=gas.gas_constant, gamma=gas.gamma,
        cd_peak=cd_peak_for_average(cd_avg, falloff, rig.valve.max_area), cd_falloff_area=falloff,
        spool_omega=2.0 * math.pi * effects.spool_bandwidth_hz, spool_damping=effects.spool_damping,
        tube_loss_area=effects.tube_loss_area, delay_substeps=delay_substeps,
        heat_transfer_coefficient=effects.heat_transfer_coefficient,
        piston_leak_area=effects.piston_leak_area, valve_leak_area=effects.valve_null_leak_area,
        piston_locked=1.0 if piston_locked else 0.0, rest_velocity=1e-6,
    )


# --------------------------------------------------------------------------------------------
# Component laws (njit, scalars)
# --------------------------------------------------------------------------------------------

@njit(cache=True)
def discharge_coefficient(geometric_area: float, p: PlantParameters) -> float:
    """Cd at an opening |A| [m^2]: Cd_peak (1 - exp(-|A|/A_c)), or the constant average Cd."""
    if p.cd_falloff_area <= 0.0:
        return p.cd_peak
    return p.cd_peak * (1.0 - math.exp(-abs(geometric_area) / p.cd_falloff_area))


@njit(cache=True)
def valve_effective_area(spool: float, p: PlantParameters) -> float:
    """Signed effective valve area Cd(A) A [m^2] at a spool position (+: A to supply, B to exhaust)."""
    a = spool_to_area(spool, p.valve)
    return discharge_coefficient(a, p) * a


@njit(cache=True)
def series_area(valve_area: float, tube_area: float) -> float:
    """Effective area of a valve path and the tube in series, 1/A^2 = 1/A_v^2 + 1/A_t^2 (0 tube = lossless)."""
    if tube_area <= 0.0 or valve_area <= 0.0:
        return valve_area
    r = valve_area / tube_area
    return valve_area / math.sqrt(1.0 + r * r)


@njit(cache=True)
def port_flow(effective_area: float, p_ext: float, t_ext: float, p_ch: float, t_ch: float,
              gas_constant: float, gamma: float) -> tuple[float, float]:
    """(mass flow INTO the chamber [kg/s], enthalpy flow INTO it [W]) through one orifice.

    The upstream side sets the temperature of the gas that flows (c_p T_up mdot),
    Ch. II eq. (41)/(43) applied to air; Ch. III eq. (3) for the mass flow.
    """
    if effective_area <= 0.0:
        return 0.0, 0.0
    t_up = t_ext if p_ext >= p_ch else t_ch
    mdot = orifice_mass_flow(effective_area, p_ext, p_ch, t_up, gas_constant, gamma)
    cp = gamma * gas_constant / (gamma - 1.0)
    return mdot, cp * t_up * mdot


@njit(cache=True)
def wall_area(volume: float, chamber_area: float, bore_area: float) -> float:
    """Wall area [m^2] of a chamber: two end faces of the bore plus the bore over L = V / A_chamber."""
    perimeter = math.sqrt(4.0 * math.pi * bore_area)
    return 2.0 * bore_area + perimeter * volume / chamber_area


@njit(cache=True)
def friction_level(velocity: float, p: PlantParameters) -> float:
    """Stribeck friction level F_c + (F_s - F_c) exp(-(v/v_s)^2) [N] (excluding the viscous part)."""
    fc = p.load.coulomb_friction
    r = velocity / p.stribeck_velocity
    return fc + (p.static_friction - fc) * math.exp(-r * r)


@njit(cache=True)
def chamber_temperatures(y: np.ndarray, p: PlantParameters) -> tuple[float, float]:
    """(T_a, T_b) [K] from the state: T = P V / (m R)."""
    va, vb = chamber_volumes(y[IX], p.cylinder)
    return y[IPA] * va / (y[IMA] * p.gas_constant), y[IPB] * vb / (y[IMB] * p.gas_constant)


@njit(cache=True)
def plant_rhs(y: np.ndarray, spool_command: float, external_force: float, chamber_valve_area: float,
              p: PlantParameters) -> np.ndarray:
    """Time derivative of the truth state.

    ``chamber_valve_area`` is the signed effective valve area Cd(A) A felt at the
    chambers (the spool's opening, delayed by the tubes when that effect is on).
    Mass: dm/dt = sum of port flows; pressure: first law (Ch. II eq. 47) with
    the wall heat loss h A_w (T - T_w) (eq. 44); motion: Ch. III eq. (1) with
    Stribeck friction, via ``physics.load.piston_acceleration``.
    """
    dy = np.zeros(N_STATES)
    x = y[IX]
    v = y[IV]
    pa = y[IPA]
    pb = y[IPB]
    cyl = p.cylinder
    R = p.gas_constant
    g = p.gamma
    va, vb = chamber_volumes(x, cyl)
    dva, dvb = chamber_volume_rates(v, cyl)
    ta = pa * va / (y[IMA] * R)
    tb = pb * vb / (y[IMB] * R)
    ps = p.supply_pressure
    ts = p.supply_temperature
    patm = p.atmospheric_pressure
    tw = p.wall_temperature

    a_main = chamber_valve_area
    leak = p.valve_leak_area
    sup_a = series_area((a_main if a_main > 0.0 else 0.0) + leak, p.tube_loss_area)
    exh_a = series_area((-a_main if a_main < 0.0 else 0.0) + leak, p.tube_loss_area)
    sup_b = series_area((-a_main if a_main < 0.0 else 0.0) + leak, p.tube_loss_area)
    exh_b = series_area((a_main if a_main > 0.0 else 0.0) + leak, p.tube_loss_area)

    m1, h1 = port_flow(sup_a, ps, ts, pa, ta, R, g)
    m2, h2 = port_flow(exh_a, patm, tw, pa, ta, R, g)
    m3, h3 = port_flow(sup_b, ps, ts, pb, tb, R, g)
    m4, h4 = port_flow(exh_b, patm, tw, pb, tb, R, g)
    # piston-seal leak, seen from chamber A (flow from B into A)
    m5, h5 = port_flow(p.piston_leak_area, pb, tb, pa, ta, R, g)

    mdot_a = m1 + m2 + m5
    mdot_b = m3 + m4 - m5
    h_a = h1 + h2 + h5
    h_b = h3 + h4 - h5
    hc = p.heat_transfer_coefficient
    q_a = wall_heat_loss_rate(hc * wall_area(va, cyl.area_a, cyl.area_a), ta - tw) if hc > 0.0 else 0.0
    q_b = wall_heat_loss_rate(hc * wall_area(vb, cyl.area_b, cyl.area_a), tb - tw) if hc > 0.0 else 0.0
    if p.piston_locked > 0.0:
        dva = 0.0
        dvb = 0.0
    dy[IPA] = energy_pressure_rate(pa, va, dva, h_a, 0.0, q_a, g)
    dy[IPB] = energy_pressure_rate(pb, vb, dvb, h_b, 0.0, q_b, g)
    dy[IMA] = mdot_a
    dy[IMB] = mdot_b

    if p.piston_locked > 0.0:
        dy[IX] = 0.0
        dy[IV] = 0.0
    else:
        force = pneumatic_force(pa, pb, patm, cyl) + external_force
        load = LoadParameters(p.load.mass, p.load.viscous_friction, friction_level(v, p))
        dy[IX] = v
        dy[IV] = piston_acceleration(x, v, force, cyl, load, p.rest_velocity)

    if p.spool_omega > 0.0:
        w = p.spool_omega
        u = min(max(spool_command, -p.valve.max_spool), p.valve.max_spool)
        dy[IS] = y[ISD]
        dy[ISD] = w * w * (u - y[IS]) - 2.0 * p.spool_damping * w * y[ISD]
    return dy


@njit(cache=True)
def _driving_force(y: np.ndarray, external_force: float, p: PlantParameters) -> float:
    return pneumatic_force(y[IPA], y[IPB], p.atmospheric_pressure, p.cylinder) + external_force


@njit(cache=True)
def _constrain(y: np.ndarray, v_before: float, external_force: float, p: PlantParameters) -> None:
    """End stops (inelastic) and the stick capture at a velocity reversal."""
    if p.piston_locked > 0.0:
        return
    stroke = p.cylinder.stroke
    if y[IX] <= 0.0 and y[IV] <= 0.0:
        y[IX] = 0.0
        y[IV] = 0.0
    elif y[IX] >= stroke and y[IV] >= 0.0:
        y[IX] = stroke
        y[IV] = 0.0
    elif v_before != 0.0 and y[IV] * v_before <= 0.0:
        # The velocity went through zero inside the substep: stick if the
        # driving force cannot break the static friction (Karnopp).
        if abs(_driving_force(y, external_force, p)) <= p.static_friction:
            y[IV] = 0.0


@njit(cache=True)
def advance_sample(y: np.ndarray, spool_command: float, force_start: float, force_end: float,
                   sample_time: float, n_substeps: int, history: np.ndarray, head: int,
                   p: PlantParameters) -> int:
    """Integrate the plant over one controller sample (RK4, ``n_substeps`` fixed substeps), in place.

    ``spool_command`` is held over the sample (zero-order hold of the D/A card);
    the external force is interpolated linearly from ``force_start`` to
    ``force_end``.  ``history`` is the ring buffer of the effective valve area on
    the substep grid (length ``delay_substeps + 1``; ``head`` indexes the newest
    entry); the new ``head`` is returned.  With an ideal spool the spool state is
    set to the command at the start of the sample.
    """
    h = sample_time / n_substeps
    d = p.delay_substeps
    n_hist = history.shape[0]
    if p.spool_omega <= 0.0:
        # ideal spool: the opening steps at the sample instant
        y[IS] = min(max(spool_command, -p.valve.max_spool), p.valve.max_spool)
        y[ISD] = 0.0
        history[head] = valve_effective_area(y[IS], p)
    tmp = np.empty(N_STATES)
    a0 = 0.0
    am = 0.0
    a1 = 0.0
    for i in range(n_substeps):
        f0 = force_start + (force_end - force_start) * (i / n_substeps)
        fm = force_start + (force_end - force_start) * ((i + 0.5) / n_substeps)
        f1 = force_start + (force_end - force_start) * ((i + 1.0) / n_substeps)
        if d > 0:
            # opening felt now = opening d substeps ago (oldest entries of the ring)
            a0 = history[(head - d) % n_hist]
            a1 = history[(head - d + 1) % n_hist]
            am = 0.5 * (a0 + a1)
        v_before = y[IV]
        if d == 0:
            a0 = valve_effective_area(y[IS], p)
        k1 = plant_rhs(y, spool_command, f0, a0, p)
        for j in range(N_STATES):
            tmp[j] = y[j] + 0.5 * h * k1[j]
        if d == 0:
            am = valve_effective_area(tmp[IS], p)
        k2 = plant_rhs(tmp, spool_command, fm, am, p)
        for j in range(N_STATES):
            tmp[j] = y[j] + 0.5 * h * k2[j]
        if d == 0:
            am = valve_effective_area(tmp[IS], p)
        k3 = plant_rhs(tmp, spool_command, fm, am, p)
        for j in range(N_STATES):
            tmp[j] = y[j] + h * k3[j]
        if d == 0:
            a1 = valve_effective_area(tmp[IS], p)
        k4 = plant_rhs(tmp, spool_command, f1, a1, p)
        for j in range(N_STATES):
            y[j] = y[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        _constrain(y, v_before, f1, p)
        head = (head + 1) % n_hist
        history[head] = valve_effective_area(y[IS], p)
    return head


@njit(cache=True)
def chamber_area_now(history: np.ndarray, head: int, y: np.ndarray, p: PlantParameters) -> float:
    """Effective valve area felt at the chambers at the current instant."""
    if p.delay_substeps > 0:
        return history[(head - p.delay_substeps) % history.shape[0]]
    return valve_effective_area(y[IS], p)


def initial_state(position: float, pressure_a: float, pressure_b: float, p: PlantParameters,
                  temperature_a: float | None = None, temperature_b: float | None = None,
                  velocity: float = 0.0, spool: float = 0.0) -> np.ndarray:
    """State vector at rest (by default) with the gas at the wall temperature."""
    ta = p.wall_temperature if temperature_a is None else temperature_a
    tb = p.wall_temperature if temperature_b is None else temperature_b
    va, vb = chamber_volumes(position, p.cylinder)
    y = np.zeros(N_STATES)
    y[IX], y[IV], y[IS] = position, velocity, spool
    y[IPA], y[IMA] = pressure_a, pressure_a * va / (p.gas_constant * ta)
    y[IPB], y[IMB] = pressure_b, pressure_b * vb / (p.gas_constant * tb)
    return y


class TruthPlant:
    """The truth plant stepped one controller sample at a time (state, ring buffer, outputs).

    ``step(spool_command, force_start, force_end)`` advances one sample;
    ``outputs(external_force)`` gives the truth channels at the current instant.
    """

    def __init__(self, params: PlantParameters, y0: np.ndarray, sample_time: float = 1e-3,
                 n_substeps: int = 20) -> None:
        self.p = params
        self.y = np.array(y0, dtype=float)
        self.sample_time = sample_time
        self.n_substeps = n_substeps
        self.history = np.full(params.delay_substeps + 1, valve_effective_area(self.y[IS], params))
        self.head = 0

    def step(self, spool_command: float, force_start: float = 0.0, force_end: float | None = None) -> None:
        force_end = force_start if force_end is None else force_end
        self.head = advance_sample(self.y, float(spool_command), float(force_start), float(force_end),
                                   self.sample_time, self.n_substeps, self.history, self.head, self.p)
        if not np.all(np.isfinite(self.y)):
            from pipeline.errors import SimulationError

            raise SimulationError(f"pneumatic truth plant diverged: state {self.y}")

    def chamber_area(self) -> float:
        return float(chamber_area_now(self.history, self.head, self.y, self.p))

    def acceleration(self, spool_command: float, external_force: float) -> float:
        return float(plant_rhs(self.y, spool_command, external_force, self.chamber_area(), self.p)[IV])

    def temperatures(self) -> tuple[float, float]:
        ta, tb = chamber_temperatures(self.y, self.p)
        return float(ta), float(tb)

    def valve_area(self) -> float:
        """Effective signed valve area at the valve now (Cd(A) A of the actual spool position)."""
        return float(valve_effective_area(self.y[IS], self.p))


def thermal_time_constant(mass: float, volume: float, chamber_area: float, p: PlantParameters) -> float:
    """m c_v / (h A_w) [s]: relaxation of a closed, fixed-volume chamber's gas to the wall temperature."""
    cv = p.gas_constant / (p.gamma - 1.0)
    return mass * cv / (p.heat_transfer_coefficient * wall_area(volume, chamber_area, p.cylinder.area_a))
