"""Names, defaults and result types of the identification (:mod:`pipeline.replay.identify`)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from pipeline.errors import BadInputError
from pipeline.physics.sensors import PRESSURE_FILTER_HZ
from pipeline.physics.params import ChemofluidicRig, PneumaticRig, with_overrides


class IdentificationError(BadInputError):
    """The log cannot support the identification asked for (missing channels, no data in the window)."""


# --------------------------------------------------------------------------------------------
# Names and defaults
# --------------------------------------------------------------------------------------------

#: Accepted names in ``what`` -> canonical item.
PARAMETER_ALIASES: dict[str, str] = {
    "discharge_coefficient": "discharge_coefficient", "cd": "discharge_coefficient",
    "valve.discharge_coefficient": "discharge_coefficient", "c_e": "discharge_coefficient",
    "discharge_coefficient_curve": "discharge_coefficient_curve", "cd_curve": "discharge_coefficient_curve",
    "spool_lag": "spool_lag",
    "friction": "friction", "mass": "mass", "load.mass": "mass",
    "viscous_friction": "friction", "coulomb_friction": "friction",
    "catalyst_area": "catalyst_area", "a_cat": "catalyst_area", "propellant.catalyst_area": "catalyst_area",
    "k_cat": "catalyst_heat_loss", "catalyst_heat_loss": "catalyst_heat_loss",
    "propellant.catalyst_heat_loss": "catalyst_heat_loss",
    "catalyst_temperature": "catalyst_temperature", "propellant.catalyst_temperature": "catalyst_temperature",
}

#: Opening fractions |A|/A_max of the piecewise-linear Cd(f) knots.
DEFAULT_KNOTS: tuple[float, ...] = (0.02, 0.05, 0.1, 0.2, 0.4, 0.7, 1.0)

#: Transducer conditioning filter per packaged rig when the log does not say [Hz] (physics/sensors.py).
DEFAULT_SENSOR_CUTOFF_HZ: dict[str, float] = PRESSURE_FILTER_HZ

#: Pressure-rate samples the lag of the filter needs before the residual counts [s].
FILTER_SETTLE = 0.02
#: |Jacobian-column correlation| above which two parameters are treated as not separately identifiable.
CORRELATION_LIMIT = 0.99
#: Relative standard error above which a parameter is flagged as poorly determined.
POORLY_DETERMINED = 0.10
#: Inlet pulses shorter than this [s] (median) also fit the pack's lag by default (catalyst_temperature).
SHORT_PULSE = 0.2

_UNITS = {"valve.discharge_coefficient": "", "load.viscous_friction": "N*s/m", "load.coulomb_friction": "N",
          "load.mass": "kg", "propellant.catalyst_area": "m^2", "propellant.catalyst_heat_loss": "",
          "propellant.catalyst_temperature": "K", "spool_time_constant": "s",
          "discharge_coefficient_with_lag": ""}


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FittedParameter:
    """One identified value (SI units).

    ``rig_key`` is the dotted rig field it replaces in a parameter file, or None
    for values that are reported only (spool lag, the Cd of the lag model).
    ``std`` is the larger of ``std_white`` (s^2 (J^T J)^-1) and ``std_block``
    (block sandwich); ``ci95`` is value +/- 1.96 std.
    """

    name: str
    value: float
    std: float
    std_white: float
    std_block: float
    nominal: float | None
    unit: str
    rig_key: str | None
    group: str

    @property
    def ci95(self) -> tuple[float, float]:
        return (self.value - 1.96 * self.std, self.value + 1.96 * self.std)

    @property
    def relative_std(self) -> float:
        return abs(self.std / self.value) if self.value else math.inf

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["ci95"] = list(self.ci95)
        return d


@dataclass
class FitGroup:
    """One least-squares problem: what was fitted on which data, and how well.

    ``residual`` statistics are in the residual's unit (Pa for pressures, N for
    the load equation): rms/max after the fit and ``rms_nominal`` / ``max_nominal``
    with the rig's values.  ``data`` says which channels, time windows and
    samples were used; ``correlation`` is the parameter correlation matrix
    (order of ``parameters``).
    """

    name: str
    model: str
    parameters: list[str]
    residual: dict[str, float]
    data: dict[str, Any]
    correlation: list[list[float]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class IdentificationResult:
    """Everything :func:`identify` found.

    ``parameters`` by name (``"valve.discharge_coefficient"``, ``"load.viscous_friction"``,
    ``"propellant.catalyst_area"``, ...); ``groups`` the fits; ``curves`` the
    Cd(opening) fit if asked for; ``warnings`` where the data do not support a
    parameter (or the fit is doubtful).
    """

    rig: str
    kind: str
    log: str
    parameters: dict[str, FittedParameter]
    groups: list[FitGroup]
    curves: dict[str, Any]
    warnings: list[str]
    options: dict[str, Any]
    created: str

    def value(self, name: str) -> float:
        return self.parameters[name].value

    def rig_overrides(self) -> dict[str, float]:
        """{dotted rig key: value} of every identified value that belongs in a rig file."""
        return {p.rig_key: p.value for p in self.parameters.values() if p.rig_key}

    def apply(self, rig: PneumaticRig | ChemofluidicRig) -> PneumaticRig | ChemofluidicRig:
        """``rig`` with the identified values (:func:`pipeline.physics.params.with_overrides`)."""
        return with_overrides(rig, self.rig_overrides())

    def to_dict(self) -> dict[str, Any]:
        return {"rig": self.rig, "kind": self.kind, "log": self.log, "created": self.created,
                "parameters": {k: v.to_dict() for k, v in self.parameters.items()},
                "groups": [g.to_dict() for g in self.groups], "curves": self.curves,
                "warnings": list(self.warnings), "options": self.options}
