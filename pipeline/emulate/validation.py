"""Ch. II model-validation rigs, open loop: water calibration, fixed vessel, held and moving cylinder.

The experiments of Ch. II sec. 4 and 5 (Figs. 2-5 to 2-9), emulated on the
truth plant of :mod:`pipeline.emulate.chemofluidic_plant` (the dissertation's
energy-balance model plus the effects of :class:`ValidationTruthEffects`):

- ``water_calibration`` (Fig. 2-5): water (rho = 1000 kg/m3, no reaction) from
  the blow-down tank through the inlet valve alone into a beaker at the
  atmosphere, 5 s openings at 138, 276, 414, 552, 690 kPa gauge, each twice.
  ``mass_flow_inlet`` is what the experimenter computed: the collected mass
  (scale with 2 mg RMS noise and 1 mg resolution) divided by the commanded
  5 s, logged over each opening (0 while closed).  The truth C_d rises
  slightly with the pressure drop (C_d ~ dP^0.02, a Reynolds-number effect:
  3% from 138 to 690 kPa), so a constant-C_d fit of eq. (4) has a residual.
- ``fixed_vessel`` (Fig. 2-6a..e, f): the 300 cm3 vessel from atmospheric,
  tank at 690 kPa gauge, inlet open 1 to 5 s from t = 1 s (separate logs,
  14 s of decay after closing), and 1 s open / 1 s closed, 5 cycles.
- ``held_cylinder`` (Figs. 2-7, 2-8): chamber "a" of the 4 in cylinder held at
  1 in (14.5 cm3 swept + 0.5 cm3 port) or at 4 in (58 cm3 + 0.5 cm3), tank at
  2.07 MPa gauge.  "a" runs: four 50 ms inlet pulses in one log, 3 s apart so
  the pressure settles between them (the text shows four separate runs whose
  initial pressures matched; here each pulse starts from what the previous one
  left).  "b" runs: start pressurised at 1.1 MPa (gas settled at the wall
  temperature), exhaust valve fully open for 120 ms at 0.5 s, re-pressurised by
  three 50 ms pulses (2.0, 2.5, 3.0 s), exhausted again for 120 ms at 5.0 s:
  the two cycles of Figs. 2-7b / 2-8b.
- ``variable_stroke`` (Fig. 2-9): 50 ms pulses every 1.5 s while a variable load
  moves the piston, x(t) = 2.5 in - 1 in cos(2 pi 0.2 t) (prescribed truth,
  logged through the potentiometer).

Logged channels (``pipeline.log.CHANNELS``): the vessel or chamber pressure
(``pressure_vessel`` / ``pressure_a``) and ``pressure_tank`` through their
transducers, ``inlet_valve`` (commanded state, 1 = open), ``exhaust_valve``
and ``position`` (cylinder runs), ``mass_flow_inlet`` (calibration); truth:
``truth/pressure_vessel`` or ``truth/pressure_a``, ``truth/temperature_a``
(cylinder; no vessel temperature channel exists), ``truth/position`` /
``truth/velocity`` (cylinder), ``truth/mass_flow_inlet``.

Pressure transducers (choices): Omega PX202-200GV on the vessel (0-200 psig)
and Entran EPXT on the cylinder (taken as 0-500 psig), Omega PX200 on the tank;
1 kPa (vessel, tank) / 2 kPa (cylinder) RMS white noise, a second-order
Butterworth conditioning filter of 100 Hz (vessel, tank) / 200 Hz (cylinder:
keeps the 50 ms pulses), the PCI-6031E 16-bit card with the 0-5 V sensor
output on its +/-10 V range (14 effective bits over the span).

Transport delay: the Ch. II pack "immediately follows" the valve; the truth
has 5 ms of liquid transport (a few cm of small-bore line), the Ch. II model 0.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from pipeline import __version__
from pipeline.emulate import chemofluidic_plant as plant
from pipeline.emulate.effects import CatalystTruthEffects
from pipeline.emulate.experiment import Experiment
from pipeline.emulate.sensors import PositionSensor, PressureSensor, quantise
from pipeline.errors import ParameterError, SimulationError
from pipeline.log import CHANNELS, Log
from pipeline.physics.params import ChemofluidicRig, load_rig
from pipeline.physics.sensors import PRESSURE_FILTER_HZ

__all__ = ["KINDS", "EXPERIMENTS", "ValidationTruthEffects", "simulate", "truth_setup", "stroke_trajectory",
           "WATER_DENSITY", "N_SUBSTEPS"]

KINDS: tuple[str, ...] = ("fixed_vessel", "held_cylinder", "variable_stroke", "water_calibration")

#: RK4 substeps per 1 ms sample.
N_SUBSTEPS = 10
#: Water of the calibration runs [kg/m^3].
WATER_DENSITY = 1000.0
INCH = 0.0254
PSI = 6894.757293168
#: Scale of the water calibration: RMS noise and resolution [kg].
SCALE_NOISE = 2e-6
SCALE_RESOLUTION = 1e-6

#: Transducers: (range [Pa], RMS noise [Pa], filter cut-off [Hz]); LSB = range / 2^14.
_VESSEL_SENSOR = (200 * PSI, 1000.0, PRESSURE_FILTER_HZ["ch2_vessel"])
_CYLINDER_SENSOR = (500 * PSI, 2000.0, PRESSURE_FILTER_HZ["ch2_cylinder"])
_TANK_SENSOR_LOW = (200 * PSI, 1000.0, 100.0)
_TANK_SENSOR_HIGH = (500 * PSI, 1000.0, 100.0)


@dataclass(frozen=True)
class ValidationTruthEffects(CatalystTruthEffects):
    """Unmodelled effects of the Ch. II rigs; every field is a size, 0 switches its effect off.

    Defaults (all ON) are the emulator's physical estimates; ``none()`` is the
    nominal Ch. II model.
    """

    #: Wall heat capacity of the 300 cm3 steel vessel [J/K] (~0.6 kg).  With the cylinder value below:
    #: dynamic wall heat exchange Q = G_gw (T_gas - T_wall) instead of eq. (44). 0: eq. (44).
    vessel_wall_heat_capacity: float = 300.0
    #: Vessel wall to ambient [W/K] (0.03 m2 at 8 W/(m2 K) plus the mounts).
    vessel_wall_outer_conductance: float = 0.3
    #: Wall heat capacity around chamber "a" of the aluminium cylinder [J/K]. 0: eq. (44).
    cylinder_wall_heat_capacity: float = 30.0
    #: Cylinder wall to ambient [W/K].
    cylinder_wall_outer_conductance: float = 0.1
    #: Leak through fittings to the atmosphere, effective area Cd A [m^2] (a 45 um hole at Cd 0.6;
    #: 1.6 mg/s at 1 MPa, against 0.25 g/s of propellant). 0: tight.
    leak_area: float = 1e-9
    #: Liquid transport delay valve -> bed [s] (the Ch. II model has none). 0: none.
    transport_delay: float = 0.005
    #: Exhaust valve (modified Micro-Air) opening / closing time constant [s]. 0: ideal.
    exhaust_valve_time_constant: float = 3e-3
    #: Rig-level scatter (relative RMS, seeded by the rig name) of the exhaust valve discharge coefficient C_e.
    exhaust_cd_scatter: float = 0.05

    #: Fields that switch an effect (the others are parameters of one of these).
    SWITCHES = ("catalyst_bed_heat_capacity", "catalyst_area_loss_max", "catalyst_area_drift_per_minute",
                "vessel_wall_heat_capacity", "cylinder_wall_heat_capacity", "leak_area", "transport_delay",
                "inlet_valve_time_constant", "exhaust_valve_time_constant", "inlet_cd_exponent",
                "tank_ullage_volume", "inlet_area_scatter", "catalyst_area_scatter", "exhaust_cd_scatter")


# ------------------------------------------------------------------------------------- catalogue

def _pulses(starts, width):
    return [[float(t), float(t) + width] for t in starts]


def _vessel(name, figures, schedule, duration, seed, desc, formats=("mcap",)):
    return Experiment(name=name, rig="ch2_vessel", kind="fixed_vessel", mode="open_loop", figures=figures,
                      duration=duration, seed=seed, description=desc, formats=formats,
                      settings={"inlet_open": schedule, "initial_pressure": None})


def _held(name, figures, inches, schedule, exhaust, duration, seed, desc, initial=None, formats=("mcap",)):
    return Experiment(name=name, rig="ch2_cylinder", kind="held_cylinder", mode="open_loop", figures=figures,
                      duration=duration, seed=seed, description=desc, formats=formats,
                      settings={"position": inches * INCH, "inlet_open": schedule, "exhaust_open": exhaust,
                                "initial_pressure": initial})


_FOUR_PULSES = _pulses((0.5, 3.5, 6.5, 9.5), 0.05)
_EXHAUST_CYCLES = [[0.5, 0.62], [5.0, 5.12]]
_REPRESSURISE = _pulses((2.0, 2.5, 3.0), 0.05)

EXPERIMENTS: list[Experiment] = [
    Experiment(
        name="ch2_water_calibration", rig="ch2_vessel", kind="water_calibration", mode="open_loop",
        figures=("2-5",), duration=100.0, seed=200,
        description="water through the inlet valve into a beaker, 5 s openings at 138-690 kPa gauge (each twice); "
                    "mass_flow_inlet = collected mass / 5 s",
        settings={"tank_pressures_gauge": [138e3, 276e3, 414e3, 552e3, 690e3], "repeats": 2,
                  "opening": 5.0, "segment": 10.0, "open_at": 2.0, "density": WATER_DENSITY}),
    *[_vessel(f"ch2_vessel_open_{n}s", (f"2-6{'abcde'[n - 1]}",), [[1.0, 1.0 + n]], 15.0 + n, 200 + n,
              f"300 cm3 vessel from atmospheric, 690 kPa gauge tank, inlet open {n} s at t = 1 s",
              formats=("mcap", "csv") if n == 1 else ("mcap",)) for n in range(1, 6)],
    _vessel("ch2_vessel_cyclic_1s", ("2-6f",), [[1.0 + 2 * i, 2.0 + 2 * i] for i in range(5)], 20.0, 206,
            "300 cm3 vessel, inlet 1 s open / 1 s closed, five cycles from t = 1 s"),
    _held("ch2_cyl_1in_pulses", ("2-7a",), 1.0, _FOUR_PULSES, [], 12.5, 207,
          "cylinder held at 1 in (14.5 cm3), 2.07 MPa gauge tank, four 50 ms inlet pulses 3 s apart",
          formats=("mcap", "csv")),
    _held("ch2_cyl_1in_exhaust", ("2-7b",), 1.0, _REPRESSURISE, _EXHAUST_CYCLES, 7.0, 208,
          "cylinder held at 1 in, start at 1.1 MPa, exhaust open 120 ms at 0.5 s and 5.0 s, "
          "three 50 ms pulses in between", initial=1.1e6),
    _held("ch2_cyl_4in_pulses", ("2-8a",), 4.0, _FOUR_PULSES, [], 12.5, 209,
          "cylinder held at 4 in (58 cm3), 2.07 MPa gauge tank, four 50 ms inlet pulses 3 s apart"),
    _held("ch2_cyl_4in_exhaust", ("2-8b",), 4.0, _REPRESSURISE, _EXHAUST_CYCLES, 7.0, 210,
          "cylinder held at 4 in, start at 1.1 MPa, exhaust open 120 ms at 0.5 s and 5.0 s, "
          "three 50 ms pulses in between", initial=1.1e6),
    Experiment(
        name="ch2_cyl_variable_stroke", rig="ch2_cylinder", kind="variable_stroke", mode="open_loop",
        figures=("2-9",), duration=10.0, seed=211,
        description="50 ms inlet pulses every 1.5 s while a variable load moves the piston between 1.5 and 3.5 in",
        settings={"inlet_open": _pulses((0.5, 2.0, 3.5, 5.0, 6.5, 8.0), 0.05), "exhaust_open": [],
                  "stroke_mean": 2.5 * INCH, "stroke_amplitude": 1.0 * INCH, "stroke_frequency": 0.2,
                  "initial_pressure": None}),
]


# ------------------------------------------------------------------------------------- truth set-up

@dataclass(frozen=True)
class TruthSetup:
    """What the truth plant of one run is: the rig it uses, its constants and initial bed temperature."""

    nominal: ChemofluidicRig
    rig: ChemofluidicRig
    constants: plant.PlantConstants
    bed_temperature: float
    delay_samples: int

    def parameters(self) -> dict[str, float]:
        """The truth values that differ from the nominal rig (for the log metadata)."""
        p, q = self.rig.propellant, self.nominal.propellant
        return {"inlet_area": p.inlet_area, "catalyst_area": p.catalyst_area,
                "catalyst_area_factor_start": self.constants.catalyst_area_factor,
                "catalyst_area_drift_per_s": self.constants.catalyst_area_drift,
                "exhaust_discharge_coefficient": self.rig.products.exhaust_discharge_coefficient,
                "bed_initial_temperature": self.bed_temperature,
                "transport_delay_samples": self.delay_samples,
                "nominal_catalyst_area": q.catalyst_area}


def truth_setup(experiment: Experiment, effects: ValidationTruthEffects) -> TruthSetup:
    """Truth rig (scatter), plant constants and initial conditions of one run."""
    nominal = load_rig(experiment.rig)
    if not isinstance(nominal, ChemofluidicRig):
        raise ParameterError(f"experiment {experiment.name}: rig {experiment.rig!r} is not chemofluidic")
    truth = plant.scatter_rig(nominal, {"propellant.inlet_area": effects.inlet_area_scatter,
                                        "propellant.catalyst_area": effects.catalyst_area_scatter,
                                        "products.exhaust_discharge_coefficient": effects.exhaust_cd_scatter})
    rng = plant.rng_for("run", experiment.seed)
    u_loss = rng.uniform()  # drawn even when the effect is off, so the other draws do not move
    loss = effects.catalyst_area_loss_min + u_loss * (effects.catalyst_area_loss_max - effects.catalyst_area_loss_min)
    bed_noise = rng.standard_normal()
    area_factor = 1.0 - loss if effects.catalyst_area_loss_max > 0.0 else 1.0
    if experiment.rig == "ch2_vessel":
        wall_c, wall_g = effects.vessel_wall_heat_capacity, effects.vessel_wall_outer_conductance
    else:
        wall_c, wall_g = effects.cylinder_wall_heat_capacity, effects.cylinder_wall_outer_conductance
    c = plant.plant_constants(
        truth,
        inlet_time_constant=effects.inlet_valve_time_constant,
        exhaust_time_constant=effects.exhaust_valve_time_constant,
        bed_heat_capacity=effects.catalyst_bed_heat_capacity, bed_conductance=effects.catalyst_bed_conductance,
        wall_heat_capacity=wall_c, wall_outer_conductance=wall_g,
        leak_area=effects.leak_area,
        inlet_cd_exponent=effects.inlet_cd_exponent,
        tank_ullage_volume=effects.tank_ullage_volume,
        catalyst_area_factor=area_factor,
        catalyst_area_drift=-effects.catalyst_area_drift_per_minute / 60.0,
    )
    bed_t0 = (effects.catalyst_bed_initial_temperature + effects.catalyst_bed_temperature_scatter * bed_noise
              if effects.catalyst_bed_heat_capacity > 0.0 else nominal.propellant.catalyst_temperature)
    delay = effects.transport_delay if effects.transport_delay > 0.0 else nominal.propellant.transport_delay
    return TruthSetup(nominal, truth, c, float(bed_t0), int(round(delay * experiment.sample_rate)))


def _schedule(time: np.ndarray, windows) -> np.ndarray:
    """1.0 inside any [start, end) window, else 0.0, on the sample grid."""
    out = np.zeros(time.size)
    for start, end in windows or ():
        out[(time >= start - 1e-9) & (time < end - 1e-9)] = 1.0
    return out


def stroke_trajectory(time: np.ndarray, settings: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Prescribed piston position and velocity of the variable-stroke run: x = x_m - A cos(2 pi f t)."""
    w = 2.0 * math.pi * settings["stroke_frequency"]
    x = settings["stroke_mean"] - settings["stroke_amplitude"] * np.cos(w * time)
    v = settings["stroke_amplitude"] * w * np.sin(w * time)
    return x, v


def _pressure_sensor(spec, dt, rng) -> PressureSensor:
    span, noise, cutoff = spec
    return PressureSensor(dt, cutoff_hz=cutoff, noise=noise, lsb=span / 2**14, rng=rng)


def _measure(sensor: PressureSensor, truth: np.ndarray, atmosphere: float) -> np.ndarray:
    """A gauge transducer's signal logged as absolute pressure: noise, filter, ADC on the gauge value."""
    sensor.reset(truth[0] - atmosphere)
    return np.array([sensor.step(p - atmosphere) for p in truth]) + atmosphere


# ------------------------------------------------------------------------------------- simulate

def simulate(experiment: Experiment, effects: ValidationTruthEffects | None = None) -> Log:
    """Run one Ch. II open-loop experiment and return its canonical log."""
    if experiment.kind not in KINDS:
        raise ParameterError(f"experiment {experiment.name}: kind {experiment.kind!r} is not a Ch. II validation run")
    if experiment.mode != "open_loop":
        raise ParameterError(f"experiment {experiment.name}: Ch. II runs are open loop, not {experiment.mode!r}")
    effects = ValidationTruthEffects() if effects is None else effects
    setup = truth_setup(experiment, effects)
    if experiment.kind == "water_calibration":
        cols, extra = _water_calibration(experiment, setup)
    else:
        cols, extra = _gas_run(experiment, setup)
    time = np.arange(len(next(iter(cols.values())))) / experiment.sample_rate
    for name, values in cols.items():
        if name not in CHANNELS:  # pragma: no cover - guarded by the tests
            raise SimulationError(f"validation emulator produced a non-canonical channel {name!r}")
        if not np.all(np.isfinite(values)):
            raise SimulationError(f"experiment {experiment.name}: channel {name} is not finite")
    data = pd.DataFrame(cols, index=pd.Index(time, name="time"))
    return Log(data=data, metadata=_metadata(experiment, effects, setup, extra))


def _gas_run(exp: Experiment, setup: TruthSetup) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    nominal, rig, c = setup.nominal, setup.rig, setup.constants
    fs = exp.sample_rate
    dt = 1.0 / fs
    n = int(round(exp.duration * fs)) + 1
    time = np.arange(n) * dt
    st = exp.settings
    cylinder = rig.cylinder
    if exp.kind == "fixed_vessel":
        x = v = None
        volume = np.full(n, rig.volume)
    elif exp.kind == "held_cylinder":
        x = np.full(n, float(st["position"]))
        v = np.zeros(n)
        volume = cylinder.dead_volume_a + cylinder.area_a * x
    else:
        x, v = stroke_trajectory(time, st)
        volume = cylinder.dead_volume_a + cylinder.area_a * x
    volume_rate = np.append(np.diff(volume) * fs, 0.0)
    command = _schedule(time, st.get("inlet_open"))
    exhaust = _schedule(time, st.get("exhaust_open"))
    delayed = np.concatenate([np.zeros(setup.delay_samples), command])[:n]
    p_atm = rig.atmospheric_pressure
    p0 = st.get("initial_pressure") or p_atm
    tank_set = np.full(n, rig.propellant.tank_pressure)
    out = plant.run_single_volume(delayed, exhaust, volume, volume_rate, tank_set, dt, N_SUBSTEPS,
                                  float(p0), c.ambient_temperature, setup.bed_temperature, rig.propellant, c)
    p_true, t_gas, mdot, p_tank = out[:, 0], out[:, 1], out[:, 5], out[:, 6]
    seed = exp.seed
    tank_spec = _TANK_SENSOR_LOW if rig.propellant.tank_pressure < 150 * PSI + p_atm else _TANK_SENSOR_HIGH
    tank_meas = _measure(_pressure_sensor(tank_spec, dt, np.random.default_rng([seed, 2])), p_tank, p_atm)
    cols: dict[str, np.ndarray] = {}
    if exp.kind == "fixed_vessel":
        cols["pressure_vessel"] = _measure(_pressure_sensor(_VESSEL_SENSOR, dt, np.random.default_rng([seed, 1])),
                                           p_true, p_atm)
    else:
        cols["pressure_a"] = _measure(_pressure_sensor(_CYLINDER_SENSOR, dt, np.random.default_rng([seed, 1])),
                                      p_true, p_atm)
    cols["pressure_tank"] = tank_meas
    cols["inlet_valve"] = command
    if exp.kind != "fixed_vessel":
        cols["exhaust_valve"] = exhaust
        sensor = PositionSensor(dt, rng=np.random.default_rng([seed, 3]))
        sensor.reset(float(x[0]))
        cols["position"] = np.array([sensor.step(float(xi))[0] for xi in x])
    if exp.kind == "fixed_vessel":
        cols["truth/pressure_vessel"] = p_true
    else:
        cols["truth/pressure_a"] = p_true
        cols["truth/temperature_a"] = t_gas
        cols["truth/position"] = x
        cols["truth/velocity"] = v
    factor_end = c.catalyst_area_factor + c.catalyst_area_drift * time[-1]
    open_end = plant.truth_inlet_mass_flow(rig.propellant, factor_end, c.inlet_cd_exponent,
                                           c.inlet_cd_reference_pressure, float(p_tank[-1]), float(p_true[-1]))
    cols["truth/mass_flow_inlet"] = plant.valve_side_flow(mdot, command, setup.delay_samples, open_end)
    extra = {"mass_in_total": float(out[-1, 8]), "mass_decomposed_total": float(out[-1, 9]),
             "catalyst_mass_end": float(out[-1, 4]), "initial_pressure": float(p0),
             "chamber_volume_start": float(volume[0])}
    return cols, extra


def _water_calibration(exp: Experiment, setup: TruthSetup) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    rig, c = setup.rig, setup.constants
    st = exp.settings
    fs = exp.sample_rate
    dt = 1.0 / fs
    n = int(round(exp.duration * fs)) + 1
    time = np.arange(n) * dt
    p_atm = rig.atmospheric_pressure
    levels = [p_atm + g for g in st["tank_pressures_gauge"] for _ in range(int(st["repeats"]))]
    segment, open_at, opening = float(st["segment"]), float(st["open_at"]), float(st["opening"])
    if len(levels) * segment > exp.duration + 1e-9:
        raise ParameterError(f"experiment {exp.name}: {len(levels)} segments of {segment} s exceed the duration")
    tank_set = np.full(n, levels[-1])
    windows = []
    for i, level in enumerate(levels):
        t0 = i * segment
        tank_set[(time >= t0 - 1e-9) & (time < t0 + segment - 1e-9)] = level
        windows.append((t0 + open_at, t0 + open_at + opening))
    command = _schedule(time, windows)
    prop = rig.propellant
    # the water leaves at the valve outlet: no transport delay to a catalyst bed here
    out = plant.run_water_calibration(command, tank_set, dt, N_SUBSTEPS, prop.inlet_discharge_coefficient,
                                      prop.inlet_area, float(st["density"]), p_atm, c)
    rng = np.random.default_rng([exp.seed, 4])
    measured = np.zeros(n)
    collected = []
    for start, end in windows:
        sel = (time >= start - 1e-9) & (time < end - 1e-9)
        # everything that flowed while this opening was commanded and during the closing, until the next segment
        after = (time >= start - 1e-9) & (time < start - open_at + segment - 1e-9)
        mass = float(np.sum(out[after, 0]) * dt)
        reading = float(quantise(mass + SCALE_NOISE * rng.standard_normal(), SCALE_RESOLUTION))
        collected.append(reading)
        measured[sel] = reading / opening
    tank_meas = _measure(_pressure_sensor(_TANK_SENSOR_LOW, dt, np.random.default_rng([exp.seed, 2])),
                         out[:, 1], p_atm)
    cols = {"pressure_tank": tank_meas, "inlet_valve": command, "mass_flow_inlet": measured,
            "truth/mass_flow_inlet": out[:, 0]}
    return cols, {"collected_mass": json.dumps(collected)}


def _metadata(exp: Experiment, effects: ValidationTruthEffects, setup: TruthSetup,
              extra: dict[str, Any]) -> dict[str, Any]:
    md: dict[str, Any] = {
        "rig": exp.rig, "experiment": exp.name, "kind": exp.kind, "mode": exp.mode,
        "figures": ",".join(exp.figures), "seed": exp.seed, "duration": exp.duration,
        "sample_rate": exp.sample_rate, "description": exp.description,
        "software_version": __version__, "truth_effects": effects.to_json(),
        "truth_parameters": json.dumps(setup.parameters(), sort_keys=True),
    }
    for key, value in exp.settings.items():
        md[key] = value if isinstance(value, (int, float, str)) else json.dumps(value)
    for key, value in extra.items():
        md[key] = value
    return md
