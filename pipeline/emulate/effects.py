"""The truth plants' unmodelled effects: one base for the switch logic, one for the shared H2O2 feed.

Every field of a ``*TruthEffects`` dataclass is a size; 0 switches its effect off.  ``SWITCHES`` names
the fields that switch an effect (the others are parameters of one of these).  The Ch. II validation
rigs (:mod:`pipeline.emulate.validation`) and the Ch. IV servo (:mod:`pipeline.emulate.chemofluidic`)
share the same propellant feed (tank, inlet valve, catalyst pack), hence :class:`CatalystTruthEffects`.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import ClassVar, TypeVar

_E = TypeVar("_E", bound="TruthEffects")


@dataclass(frozen=True)
class TruthEffects:
    """Switch logic shared by every truth plant's effects."""

    SWITCHES: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def none(cls: type[_E]) -> _E:
        """The nominal model: every effect switched off."""
        return cls(**{name: 0.0 for name in cls.SWITCHES})

    @classmethod
    def only(cls: type[_E], *names: str) -> _E:
        """Only the named effects on (at their default sizes)."""
        unknown = set(names) - set(cls.SWITCHES)
        if unknown:
            raise ValueError(f"unknown truth effects {sorted(unknown)}")
        default = cls()
        return dataclasses.replace(cls.none(), **{n: getattr(default, n) for n in names})

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)


@dataclass(frozen=True)
class CatalystTruthEffects(TruthEffects):
    """The H2O2 feed's effects, the same on the Ch. II and Ch. IV rigs (docs/MODEL.md)."""

    #: Catalyst-bed heat capacity C_b [J/K] (reaction zone: ~1 cm of Shell 405 granules and steel tube,
    #: 0.6 + 2 J/K).  The bed temperature replaces the fixed 350 K of Ch. II eq. (23) / Ch. IV eq. (5).
    #: 0: fixed catalyst temperature.
    catalyst_bed_heat_capacity: float = 2.5
    #: Bed-to-ambient conductance G_b [W/K] (C_b/G_b = 25 s; steady bed 293 + 0.08 Q_D / 0.1 K).
    catalyst_bed_conductance: float = 0.1
    #: Bed temperature at the start of a run [K]: warm from earlier firings, below the model's 350 K
    #: (tau = 46 ms against 9 ms).
    catalyst_bed_initial_temperature: float = 335.0
    #: Run-to-run scatter of that temperature (normal, RMS) [K].
    catalyst_bed_temperature_scatter: float = 5.0
    #: Loss of catalyst effective area at the start of a run: uniform between min and max (seeded by the
    #: run); the text: A_cat "changes slowly over a period of time".  0 (max): nominal A_cat.
    catalyst_area_loss_max: float = 0.08
    catalyst_area_loss_min: float = 0.03
    #: Further loss of A_cat during a run, per minute (linear).  0: none.
    catalyst_area_drift_per_minute: float = 0.01
    #: Inlet valve (Parker series 9) opening / closing time constant [s] (10-90% in 3.3 ms). 0: ideal.
    inlet_valve_time_constant: float = 1.5e-3
    #: Exponent n of the inlet valve's C_d = C_d,nom (dP_valve / 300 kPa)^n. 0: constant C_d.
    inlet_cd_exponent: float = 0.02
    #: Nitrogen ullage of the blow-down tank [m^3] (tank pressure falls 0.3% per 0.75 cm3 of liquid).
    #: 0: constant tank pressure.
    tank_ullage_volume: float = 250e-6
    #: Rig-level scatter (relative RMS, seeded by the rig name) of the inlet orifice area A_0.
    inlet_area_scatter: float = 0.02
    #: ... of the catalyst effective area A_cat.
    catalyst_area_scatter: float = 0.03


__all__ = ["CatalystTruthEffects", "TruthEffects"]
