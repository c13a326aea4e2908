"""Instrument filters of the rigs' data loggers (Ch. III sec. 5, Ch. IV sec. 5 and 6), as discrete filters.

- :func:`analog_differentiator`: H(s) = s / (s/w_c + 1), w_c = 2 pi 50 Hz
  (velocity from the potentiometer, acceleration from the velocity);
- :func:`second_order_lowpass`: the pressure transducers' conditioning filter
  (Butterworth, 30 Hz in Ch. IV sec. 6).

Continuous filters are discretised with the bilinear transform
(scipy.signal.bilinear): low-pass filters prewarped at their corner, the
differentiator not (its low-frequency gain must stay exact).  Each filter is
causal and runs one sample at a time (``step``) or over an array
(``filter_array``) with identical numbers.  The emulator's sensors
(:mod:`pipeline.emulate.sensors`) and the condition stage's differentiator
emulation both use these, so the offline replica is the emulated instrument.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import signal

#: Corner [Hz] of the chamber-pressure transducers' 2nd-order Butterworth conditioning filter per packaged
#: rig: Ch. IV sec. 6 says 30 Hz; Ch. III gives none (100 Hz is the emulator's choice, SDE-16 class);
#: the Ch. II vessel and cylinder transducers are the emulator's choices.  The emulators build their
#: sensors from this table and the identification assumes it when a log does not say.
PRESSURE_FILTER_HZ: dict[str, float] = {"festo_slt20": 100.0, "ch4_centralized": 30.0,
                                        "ch2_vessel": 100.0, "ch2_cylinder": 200.0}
#: Where a log's metadata states the filter: (key, JSON field): the Ch. III and the Ch. IV emulator's spellings.
PRESSURE_FILTER_METADATA = (("pressure_sensor", "cutoff_hz"), ("pressure_sensors", "filter_hz"))


def pressure_filter_from_metadata(metadata: Mapping[str, Any]) -> float | None:
    """The transducer filter corner [Hz] a log's metadata states, or None (read in this one place)."""
    for key, field_name in PRESSURE_FILTER_METADATA:
        if key in metadata:
            try:
                return float(json.loads(metadata[key])[field_name])
            except (ValueError, KeyError, TypeError):
                pass
    return None


def _bilinear(b_s: np.ndarray, a_s: np.ndarray, sample_time: float,
              prewarp_hz: float | None) -> tuple[np.ndarray, np.ndarray]:
    fs = 1.0 / sample_time
    if prewarp_hz is None:
        b_z, a_z = signal.bilinear(b_s, a_s, fs=fs)
        return np.asarray(b_z, float), np.asarray(a_z, float)
    # Prewarp so the discrete corner sits exactly at prewarp_hz.
    w = 2 * np.pi * prewarp_hz
    k = w / np.tan(w / (2 * fs))
    b_z, a_z = signal.bilinear(b_s, a_s, fs=k / 2.0)
    return np.asarray(b_z, float), np.asarray(a_z, float)


@dataclass
class DiscreteFilter:
    """A causal IIR filter usable sample by sample and on arrays (same numbers).

    ``b`` and ``a`` are the discrete transfer-function coefficients (a[0] = 1).
    """

    b: np.ndarray
    a: np.ndarray
    _state: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.b = np.asarray(self.b, float) / self.a[0]
        self.a = np.asarray(self.a, float) / self.a[0]
        n = max(len(self.a), len(self.b))
        self.b = np.pad(self.b, (0, n - len(self.b)))
        self.a = np.pad(self.a, (0, n - len(self.a)))
        self._state = np.zeros(n - 1)

    def reset(self, initial_input: float = 0.0) -> None:
        """Start in steady state for a constant input ``initial_input``."""
        zi = signal.lfilter_zi(self.b, self.a) if len(self.a) > 1 else np.zeros(0)
        self._state = np.asarray(zi, float) * initial_input

    def initial_state(self, initial_input: float) -> np.ndarray:
        zi = signal.lfilter_zi(self.b, self.a) if len(self.a) > 1 else np.zeros(0)
        return np.asarray(zi, float) * initial_input

    def step(self, value: float) -> float:
        """Filter one sample (direct form II transposed)."""
        z = self._state
        y = self.b[0] * value + (z[0] if len(z) else 0.0)
        for i in range(len(z) - 1):
            z[i] = self.b[i + 1] * value + z[i + 1] - self.a[i + 1] * y
        if len(z):
            z[-1] = self.b[-1] * value - self.a[-1] * y
        return float(y)

    def filter_array(self, values: np.ndarray, initial_input: float | None = None) -> np.ndarray:
        """Filter a whole array from the current state (or steady state at ``initial_input``)."""
        zi = self._state.copy() if initial_input is None else self.initial_state(initial_input)
        y, _ = signal.lfilter(self.b, self.a, np.asarray(values, float), zi=zi)
        return y


def analog_differentiator(sample_time: float, cutoff_hz: float = 50.0) -> DiscreteFilter:
    """Differentiator with a first-order roll-off, H(s) = s/(s/w_c + 1) [1/s].

    Ch. III sec. 5 and Ch. IV sec. 5: velocity from the potentiometer signal
    and acceleration from the velocity signal, both rolled off at 50 Hz.
    """
    wc = 2 * np.pi * cutoff_hz
    # No prewarp: it would scale the low-frequency slope (the velocity itself)
    # by (w T/2)/tan(w T/2), 0.8% at 50 Hz and 1 kHz; the corner moves instead.
    b, a = _bilinear(np.array([wc, 0.0]), np.array([1.0, wc]), sample_time, None)
    return DiscreteFilter(b, a)


def second_order_lowpass(sample_time: float, cutoff_hz: float, damping: float = 1 / np.sqrt(2)) -> DiscreteFilter:
    """Second-order low-pass w^2/(s^2 + 2 zeta w s + w^2); Butterworth for zeta = 1/sqrt(2).

    The pressure-transducer conditioning filter of Ch. IV sec. 6 (30 Hz).
    """
    w = 2 * np.pi * cutoff_hz
    b, a = _bilinear(np.array([w * w]), np.array([1.0, 2 * damping * w, w * w]), sample_time, cutoff_hz)
    return DiscreteFilter(b, a)
