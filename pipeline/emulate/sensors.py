"""Sensor models of the rigs' data loggers (Ch. III sec. 5, Ch. IV sec. 5 and 6).

Each sensor is causal, so the closed-loop emulator can run it one sample at a
time (``step``) exactly as the rig's electronics did, and the same filter can
be applied to a whole array (``filter_array``, scipy.signal.lfilter) for
offline emulation; both give identical numbers.

- Potentiometer with white noise and ADC quantisation.
- Analog differentiator with a first-order roll-off: H(s) = s / (s/w_c + 1),
  w_c = 2 pi 50 Hz (Ch. III sec. 5, Ch. IV sec. 5); acceleration is the same
  differentiator applied to the velocity signal.
- Pressure transducer with a second-order low-pass conditioning filter
  (Butterworth, 30 Hz in Ch. IV sec. 6) and white noise.

Continuous filters are discretised with the bilinear transform
(scipy.signal.bilinear): low-pass filters prewarped at their corner, the
differentiator not (its low-frequency gain must stay exact).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# the filters are the instruments' own (physics/sensors.py): re-exported for the emulator's callers
from pipeline.physics.sensors import DiscreteFilter, analog_differentiator, second_order_lowpass  # noqa: F401


def quantise(value, lsb: float):
    """ADC quantisation to a step of ``lsb`` (round to nearest)."""
    return np.round(np.asarray(value) / lsb) * lsb


@dataclass
class PositionSensor:
    """Potentiometer + ADC + analog differentiators for velocity and acceleration.

    ``noise`` is the RMS white noise of the potentiometer signal [m];
    ``adc_bits`` over ``adc_span`` [m] sets the quantisation step of the logged
    position.  The differentiators act on the analog (noisy, unquantised)
    signal, as on the rig; their outputs are quantised by the same ADC with a
    span of ``velocity_span`` and ``acceleration_span``.
    """

    sample_time: float
    noise: float = 20e-6
    adc_bits: int = 16
    adc_span: float = 0.15
    differentiator_cutoff_hz: float = 50.0
    velocity_span: float = 4.0
    acceleration_span: float = 400.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    def __post_init__(self) -> None:
        self._vel = analog_differentiator(self.sample_time, self.differentiator_cutoff_hz)
        self._acc = analog_differentiator(self.sample_time, self.differentiator_cutoff_hz)
        self._lsb = self.adc_span / 2**self.adc_bits
        self._lsb_v = self.velocity_span / 2**self.adc_bits
        self._lsb_a = self.acceleration_span / 2**self.adc_bits

    def reset(self, position: float) -> None:
        self._vel.reset(position)
        self._acc.reset(0.0)

    def step(self, true_position: float) -> tuple[float, float, float]:
        """One sample: (position, velocity, acceleration) as logged."""
        analog = true_position + self.noise * self.rng.standard_normal()
        v = self._vel.step(analog)
        a = self._acc.step(v)
        return (float(quantise(analog, self._lsb)), float(quantise(v, self._lsb_v)),
                float(quantise(a, self._lsb_a)))


@dataclass
class PressureSensor:
    """Pressure transducer: white noise, then a second-order conditioning filter, then the ADC.

    ``noise`` RMS [Pa] before the filter; ``cutoff_hz`` of the conditioning
    filter (30 Hz on the Ch. IV rig); ``lsb`` [Pa] of the ADC.
    """

    sample_time: float
    cutoff_hz: float = 30.0
    noise: float = 2000.0
    lsb: float = 30.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(1))

    def __post_init__(self) -> None:
        self._filter = second_order_lowpass(self.sample_time, self.cutoff_hz)

    def reset(self, pressure: float) -> None:
        self._filter.reset(pressure)

    def step(self, true_pressure: float) -> float:
        y = self._filter.step(true_pressure + self.noise * self.rng.standard_normal())
        return float(quantise(y, self.lsb))
