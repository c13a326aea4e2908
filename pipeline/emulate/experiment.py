"""What one emulated experiment is: a catalogue entry and the log it produces.

Each family module (``pneumatic``, ``chemofluidic``, ``validation``) exports
``EXPERIMENTS: list[Experiment]`` and ``simulate(experiment, effects=None) -> Log``;
``catalogue`` collects them.  Experiments are deterministic: the seed drives
every random draw (sensor noise, parameter scatter).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: How the controller is fed (Ch. III sec. 5, Ch. IV sec. 5).
MODES = ("sensors", "observer", "open_loop")


@dataclass(frozen=True)
class Experiment:
    """One catalogue entry.

    Attributes:
        name: unique id, also the dataset file stem (e.g. ``pneu_sine_0p5hz_sensors``).
        rig: rig parameter set for :func:`pipeline.physics.params.load_rig`.
        kind: which simulator runs it (``pneumatic_servo``, ``chemofluidic_servo``,
            ``fixed_vessel``, ``held_cylinder``, ``variable_stroke``, ``water_calibration``).
        mode: ``sensors`` (SMC fed by the pressure sensors), ``observer`` (SMC fed by
            the energy-based observer; pressure sensors unplugged) or ``open_loop``.
        figures: the FIGURES.md ids this experiment reproduces (``"3-4"``, ``"2-6a"``, ...).
        duration: simulated time [s].
        seed: seed of every random draw.
        description: one line for ``simulate --list`` and the log metadata.
        settings: experiment-specific settings in SI units (reference amplitude [m],
            frequency [Hz], valve programme, disturbance windows [s], ...).
        formats: dataset files to write (``mcap`` always, ``csv`` for a few).
        sample_rate: logger rate [Hz].
    """

    name: str
    rig: str
    kind: str
    mode: str
    figures: tuple[str, ...]
    duration: float
    seed: int
    description: str
    settings: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    formats: tuple[str, ...] = ("mcap",)
    sample_rate: float = 1000.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"experiment {self.name}: mode {self.mode!r} not in {MODES}")
