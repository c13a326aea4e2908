"""Identification of the rig parameters the observers depend on, from a log with pressure sensors.

``identify(log, rig, what=...) -> IdentificationResult`` fits, by least squares
(:func:`scipy.optimize.least_squares`, :func:`numpy.linalg.lstsq`):

* **Valve discharge coefficient** (``"discharge_coefficient"``) of the 4-way
  valve, pneumatic (Ch. III) or hot-gas (Ch. IV).  *The model fitted is the
  observer's own*: the energy-based observer (Ch. III eq. 4, isothermal
  chambers, or Ch. IV eq. 22 fed by the measured reservoir pressure) run by
  :func:`pipeline.observe.energy_observer_pneumatic` /
  :func:`~pipeline.observe.energy_observer_chemofluidic` on the logged position,
  velocity, commanded valve area and supply pressure, started at the measured
  chamber pressures.  The observer is an open-loop copy of the chamber model
  (its estimate converges because the flow law is dissipative, not because it
  is corrected by a measurement), so its error after convergence *is* the
  trajectory error of that model: the Cd that minimises the output error of
  the observer model on a sensors run is the Cd that makes the observer best
  on that run.  The adiabatic law (Ch. III eq. 2) would give a different,
  "more physical" number that the observer would then use in the wrong model.
  Residual: S(P_model) - P_measured per chamber, where S is the transducer's
  conditioning filter (2nd-order Butterworth, 100 Hz Ch. III choice, 30 Hz
  Ch. IV text) applied to the prediction, so the filter's ~2 ms (100 Hz) or
  7.5 ms (30 Hz) group delay does not bias Cd.  The constant Cd goes into the
  rig file (the observer uses one number).  The valve input is the commanded
  ``valve_area`` by default or the area of the measured spool
  (``valve_source="spool_position"``): fit with the input the observer will use.
  The best constant depends on the motion (a slow run lives at small openings,
  where the valve's Cd falls and the spool dynamics act: 0.35 at 0.25 Hz,
  0.68 at 2 Hz on the emulated Festo rig): identify on a run like the
  sensorless one (docs/IDENTIFICATION.md).
* **Cd as a function of the opening** (``"discharge_coefficient_curve"``):
  Cd(f), f = |A|/A_max, either exponential saturation
  Cd_peak (1 - exp(-f/f_c)) (``cd_curve="saturation"``) or piecewise linear
  over ``knots`` (``cd_curve="piecewise"``), applied as the effective area
  Cd(f) A fed to the same observer with Cd = 1.  A knot is fitted only where
  the data hold at least ``min_support`` samples of opening near it (hat-function
  weight); others are dropped with a warning.  The curve is reported (and
  written as a comment): the observer and the rig format carry a constant Cd only.
  Knots or law parameters that end on their bounds are flagged.
* **Spool lag** (``"spool_lag"``): a first-order lag tau on the commanded area,
  fitted jointly with a constant Cd (the commanded area leads the spool; the
  MPYE's internal loop is not modelled by the observer).  Reported with the Cd
  of that joint fit; the rig file keeps the observer-model Cd (the observer
  runs without the lag).
* **Friction** (``"friction"``, optionally ``"mass"``): viscous B and Coulomb
  F_c from the load equation (Ch. III eq. 1, Ch. IV eq. 8)
  M a + B v + F_c sgn(v) = P_a A_a - P_b A_b - P_atm A_r, linear least squares
  on the samples moving faster than ``min_speed``.  The pressures are filtered
  by the transducers, so the regressors (a, v, sgn v from zero-lag estimates)
  are passed through the same filter: S is linear, S(F) = M S(a) + B S(v) + F_c S(sgn v).
* **Catalyst pack** (``"catalyst_area"`` = A_cat, ``"k_cat"`` =
  ``catalyst_heat_loss``, optionally ``"catalyst_temperature"``, the T of eq. 23
  that sets the pack's lag): the vessel / held-chamber / reservoir pressure of
  Ch. II eqs. (7), (19)-(23), (33), (44), (47) and Ch. IV eqs. (3), (4), (6), (9)
  driven by the inlet valve state (delayed by the rig's transport delay), the
  measured tank pressure, the volume and the outflow (Ch. II exhaust valve to
  the atmosphere; Ch. IV 4-way valve to the chamber it charges, at the
  measured chamber pressure).  Fitted on windows around each inlet opening,
  each started at the measured pressure with an empty pack.  In every
  pressure-only model of the dissertation A_cat and k_cat enter only through
  the product C*(A_cat) ((1 - k_cat) Delta H_r + C_p (T_in - T_ref)), i.e. the
  enthalpy delivered per unit time: they cannot be told apart from pressures
  (the sensible term is 3% of the total).  Asked for both, the fit checks the
  correlation of their Jacobian columns; above ``0.99`` it fits A_cat only
  (the one the text says drifts), holds k_cat at the rig value and warns.

Uncertainty.  Standard errors from the Jacobian at the optimum, two ways:
white-noise s^2 (J^T J)^-1 and a block "sandwich" (J^T J)^-1 (sum_b g_b g_b^T)
(J^T J)^-1, g_b = J_b^T r_b over contiguous blocks a few residual correlation
lengths long (model error is not white: it repeats with the motion).  The
reported ``std`` is the larger; 95% intervals are +/- 1.96 std.  Run-to-run
scatter (another run of the same rig) is larger still; the before/after
evaluation on a held-out log measures what the number is worth.

``write_params`` writes a rig override TOML (``base = "festo_slt20"`` plus the
identified values with units and a source line) that
:func:`pipeline.physics.params.load_rig` reads; ``observer_error_before_after``
and ``catalyst_model_error_before_after`` report the observer's (or the
reservoir model's) error with the nominal and with the identified rig on
held-out logs.

Units SI throughout (Pa absolute, m, s, kg, K, m^2).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import functools
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from numba import njit
from scipy import signal
from scipy.optimize import least_squares

from pipeline.errors import BadInputError
from pipeline.log import Log
from pipeline.physics.catalyst import catalyst_pack_step
from pipeline.physics.chamber import energy_pressure_rate
from pipeline.physics.liquid import inlet_flow_coefficient
from pipeline.physics.load import pneumatic_force
from pipeline.physics.orifice import orifice_mass_flow
from pipeline.physics.params import ChemofluidicRig, PneumaticRig, load_rig, rig_names, with_overrides
from pipeline.physics.thermochem import heat_of_decomposition, product_enthalpy, product_mass_fractions

__all__ = [
    "IdentificationError",
    "FittedParameter",
    "FitGroup",
    "IdentificationResult",
    "identify",
    "write_params",
    "identify_to_file",
    "observer_error_before_after",
    "catalyst_model_error_before_after",
    "discharge_coefficient_curve",
    "simulate_catalyst_volume",
    "sensor_filter",
    "shipped_datasets_before_after",
    "PARAMETER_ALIASES",
    "DEFAULT_KNOTS",
]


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

#: Transducer conditioning filter per packaged rig when the log does not say [Hz]: Ch. III SDE-16
#: (the emulator's choice, the text gives none), Ch. IV 30 Hz (text), Ch. II vessel / cylinder
#: transducers (the emulator's choices).
DEFAULT_SENSOR_CUTOFF_HZ: dict[str, float] = {"festo_slt20": 100.0, "ch4_centralized": 30.0,
                                              "ch2_vessel": 100.0, "ch2_cylinder": 200.0}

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


# --------------------------------------------------------------------------------------------
# Inputs: log, rig, velocity, sensor filter
# --------------------------------------------------------------------------------------------

def _read(path: str | os.PathLike) -> Log:
    try:
        from pipeline.ingest import read_log
    except ImportError:  # pragma: no cover - ingest is part of the package
        read_log = None
    if read_log is not None:
        return read_log(path)
    from pipeline.logformat import read_mcap_native  # pragma: no cover

    return read_mcap_native(path)  # pragma: no cover


def _as_log(log: Log | str | os.PathLike) -> tuple[Log, str]:
    """The Log and a name for it (source file, experiment or "<log>")."""
    if isinstance(log, Log):
        md = log.metadata
        name = md.get("source_file") or md.get("experiment") or "<log>"
        return log, os.path.basename(str(name))
    if isinstance(log, (str, os.PathLike)):
        return _read(log), os.path.basename(os.fspath(log))
    raise IdentificationError(f"expected a Log or a log file path, got {type(log).__name__}")


def _as_rig(rig, log: Log):
    if rig is None:
        name = log.metadata.get("rig_parameters") or log.metadata.get("rig")
        if not name:
            from pipeline.physics.rig_template import NO_RIG_HELP

            raise IdentificationError(f"no rig given and the log's metadata names none; {NO_RIG_HELP}")
        rig = name
    if isinstance(rig, (str, os.PathLike)):
        return load_rig(rig), os.fspath(rig)
    if isinstance(rig, (PneumaticRig, ChemofluidicRig)):
        return rig, rig.name
    raise IdentificationError(f"rig must be a rig name, a TOML path or a rig tuple, got {type(rig).__name__}")


def _uniform_time(t: np.ndarray, what: str) -> float:
    if t.size < 10:
        raise IdentificationError(f"{what}: the log has only {t.size} samples")
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not (dt > 0.0) or np.max(np.abs(steps - dt)) > 0.01 * dt:
        raise IdentificationError(f"{what}: needs a uniform time axis (median step {dt!r} s, "
                                  f"largest deviation {float(np.max(np.abs(steps - dt)))!r} s); resample first")
    return dt


def _channel(log: Log, name: str, what: str) -> np.ndarray:
    if not log.has(name):
        raise IdentificationError(f"{what} needs the channel {name!r}, which the log does not have")
    values = log.channel(name)
    if not np.all(np.isfinite(values)):
        bad = int(np.count_nonzero(~np.isfinite(values)))
        raise IdentificationError(f"{what}: channel {name!r} has {bad} missing or non-finite samples")
    return values


def _motion(log: Log, method: str) -> tuple[np.ndarray, np.ndarray, str]:
    """(velocity, acceleration, where they came from).

    ``method``: "auto" (the condition stage's zero-lag channels if the log has
    them, else :func:`pipeline.condition.derivatives.estimate_derivatives` on the
    position), "estimate" (always estimate), "logged" (the rig's analog channels).
    """
    t = log.time
    if method not in ("auto", "estimate", "logged"):
        raise IdentificationError(f"velocity must be 'auto', 'estimate' or 'logged', got {method!r}")
    if method == "logged":
        return (_channel(log, "velocity", "logged velocity"), _channel(log, "acceleration", "logged acceleration"),
                "velocity, acceleration (logged analog differentiators)")
    if method == "auto" and log.has("condition/velocity") and log.has("condition/acceleration"):
        v, a = log.channel("condition/velocity"), log.channel("condition/acceleration")
        if np.all(np.isfinite(v)) and np.all(np.isfinite(a)):
            return v, a, "condition/velocity, condition/acceleration"
    from pipeline.condition.derivatives import estimate_derivatives

    x = _channel(log, "position", "velocity estimate")
    v, a, _info = estimate_derivatives(t, x, "auto")
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
        raise IdentificationError("the velocity estimate has gaps; condition the log first")
    return v, a, "estimate_derivatives(position, 'auto') (zero-lag)"


def _sensor_cutoff(log: Log, rig_name: str, override: float | None, warnings: list[str]) -> float:
    """Cut-off [Hz] of the pressure transducers' conditioning filter (0: none)."""
    if override is not None:
        return float(override)
    md = log.metadata
    for key, field_name in (("pressure_sensor", "cutoff_hz"), ("pressure_sensors", "filter_hz")):
        if key in md:
            try:
                return float(json.loads(md[key])[field_name])
            except (ValueError, KeyError, TypeError):
                pass
    stem = Path(rig_name).stem
    base = stem if stem in DEFAULT_SENSOR_CUTOFF_HZ else str(md.get("rig", ""))
    if base in DEFAULT_SENSOR_CUTOFF_HZ:
        cutoff = DEFAULT_SENSOR_CUTOFF_HZ[base]
        warnings.append(f"pressure transducer filter not in the log's metadata: assumed the {base} "
                        f"default, a 2nd-order Butterworth of {cutoff:g} Hz (sensor_cutoff_hz= to change)")
        return cutoff
    warnings.append("pressure transducer filter unknown: the prediction is not filtered (sensor_cutoff_hz= to set)")
    return 0.0


def sensor_filter(values: np.ndarray, sample_time: float, cutoff_hz: float) -> np.ndarray:
    """The pressure transducers' conditioning filter applied to a predicted pressure [Pa].

    2nd-order Butterworth low-pass w^2/(s^2 + sqrt(2) w s + w^2), bilinear
    transform prewarped at the corner (the discretisation of the rig's sensor
    model), started in steady state at the first sample.  ``cutoff_hz`` <= 0
    returns the input unchanged.  Ch. IV sec. 6: 30 Hz; Ch. III: 100 Hz (chosen).
    """
    x = np.asarray(values, dtype=float)
    if cutoff_hz <= 0.0 or x.size == 0:
        return x.copy()
    coefficients = _lowpass_coefficients(float(sample_time), float(cutoff_hz))
    if coefficients is None:
        return x.copy()  # corner at or above Nyquist: the filter cannot be represented, nor matters
    b, a, zi = coefficients
    return signal.lfilter(b, a, x, zi=zi * x[0])[0]


@functools.lru_cache(maxsize=64)
def _lowpass_coefficients(sample_time: float, cutoff_hz: float):
    """(b, a, steady-state zi per unit input) of :func:`sensor_filter`, or None above Nyquist."""
    w = 2.0 * math.pi * cutoff_hz
    if w * sample_time / 2.0 >= math.pi / 2.0 * 0.999:
        return None
    k = w / math.tan(w * sample_time / 2.0)
    b, a = signal.bilinear([w * w], [1.0, math.sqrt(2.0) * w, w * w], fs=k / 2.0)
    return b, a, signal.lfilter_zi(b, a)


def _first_order_lag(values: np.ndarray, sample_time: float, time_constant: float) -> np.ndarray:
    """Exact zero-order-hold discretisation of 1/(tau s + 1), started in steady state."""
    if time_constant <= 0.0:
        return values
    alpha = math.exp(-sample_time / time_constant)
    return signal.lfilter([1.0 - alpha], [1.0, -alpha], values, zi=[alpha * values[0]])[0]


# --------------------------------------------------------------------------------------------
# Least squares with honest standard errors
# --------------------------------------------------------------------------------------------

def _correlation_length(r: np.ndarray) -> int:
    """Samples to the first zero crossing of the residual's autocorrelation (>= 1)."""
    x = r - r.mean()
    n = x.size
    if n < 4 or not np.any(x):
        return 1
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    acf /= acf[0]
    below = np.flatnonzero(acf <= 0.0)
    return int(below[0]) if below.size else n


def _blocks(segments: Sequence[int], residual: np.ndarray, min_blocks: int) -> tuple[list[slice], int]:
    """Contiguous blocks for the sandwich covariance: 4 correlation lengths, within each segment."""
    edges = np.concatenate([[0], np.cumsum(segments)])
    lengths = [_correlation_length(residual[edges[i]:edges[i + 1]]) for i in range(len(segments))]
    block = max(10, 4 * int(np.median(lengths)) if lengths else 10)
    total = int(edges[-1])
    block = min(block, max(10, total // max(min_blocks, 1)))
    out: list[slice] = []
    for i in range(len(segments)):
        start, stop = int(edges[i]), int(edges[i + 1])
        for b in range(start, stop, block):
            out.append(slice(b, min(b + block, stop)))
    return out, block


def _covariances(jac: np.ndarray, residual: np.ndarray, blocks: list[slice]) -> tuple[np.ndarray, np.ndarray]:
    """(white-noise covariance, block-sandwich covariance) of the parameters."""
    m, p = jac.shape
    hess = jac.T @ jac
    try:
        inv = np.linalg.inv(hess)
    except np.linalg.LinAlgError:
        inv = np.linalg.pinv(hess)
    dof = max(m - p, 1)
    white = inv * float(residual @ residual) / dof
    meat = np.zeros((p, p))
    for b in blocks:
        g = jac[b].T @ residual[b]
        meat += np.outer(g, g)
    sandwich = inv @ meat @ inv * (m / dof)
    return white, sandwich


def _correlation(cov: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        c = cov / np.outer(d, d)
    return np.nan_to_num(c, nan=0.0)


def _column_correlation(jac: np.ndarray) -> np.ndarray:
    """Cosines between Jacobian columns: +/-1 means the data see only a combination of the two."""
    norms = np.linalg.norm(jac, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (jac.T @ jac) / np.outer(norms, norms)
    return np.nan_to_num(c, nan=0.0)


@dataclass
class _Fit:
    x: np.ndarray
    residual: np.ndarray
    jac: np.ndarray
    white: np.ndarray
    sandwich: np.ndarray
    block: int
    n_blocks: int
    nominal_residual: np.ndarray
    success: bool
    message: str
    nfev: int


def _least_squares(fun: Callable[[np.ndarray], np.ndarray], x0: Sequence[float], lower: Sequence[float],
                   upper: Sequence[float], segments: Sequence[int], x_nominal: Sequence[float] | None = None,
                   diff_step: float = 1e-3) -> _Fit:
    x0 = np.asarray(x0, float)
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    x0 = np.clip(x0, lo + 1e-12 * np.abs(lo), hi - 1e-12 * np.abs(hi))
    res = least_squares(fun, x0, bounds=(lo, hi), jac="3-point", diff_step=diff_step, x_scale="jac",
                        xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=400)
    r = res.fun
    blocks, block = _blocks(segments, r, min_blocks=10 * len(x0))
    white, sandwich = _covariances(res.jac, r, blocks)
    nominal = fun(np.asarray(x_nominal, float)) if x_nominal is not None else fun(x0)
    return _Fit(res.x, r, res.jac, white, sandwich, block, len(blocks), nominal, bool(res.success),
                str(res.message), int(res.nfev))


def _residual_stats(fit: _Fit, unit: str) -> dict[str, float]:
    r, r0 = fit.residual, fit.nominal_residual
    return {"unit": unit, "samples": int(r.size), "rms": float(np.sqrt(np.mean(r * r))),
            "max": float(np.max(np.abs(r))), "mean": float(np.mean(r)),
            "rms_nominal": float(np.sqrt(np.mean(r0 * r0))), "max_nominal": float(np.max(np.abs(r0))),
            "block_samples": int(fit.block), "blocks": int(fit.n_blocks)}


def _parameters(names: Sequence[str], values: np.ndarray, scale: Sequence[float], fit: _Fit,
                nominal: Sequence[float | None], rig_keys: Sequence[str | None], group: str,
                warnings: list[str]) -> dict[str, FittedParameter]:
    """FittedParameters from a fit in scaled variables (value = x * scale)."""
    out: dict[str, FittedParameter] = {}
    s = np.asarray(scale, float)
    sw = np.sqrt(np.maximum(np.diag(fit.white), 0.0)) * np.abs(s)
    sb = np.sqrt(np.maximum(np.diag(fit.sandwich), 0.0)) * np.abs(s)
    for i, name in enumerate(names):
        std = float(max(sw[i], sb[i]))
        p = FittedParameter(name=name, value=float(values[i]), std=std, std_white=float(sw[i]),
                            std_block=float(sb[i]), nominal=nominal[i], unit=_UNITS.get(name, ""),
                            rig_key=rig_keys[i], group=group)
        if p.relative_std > POORLY_DETERMINED:
            warnings.append(f"{group}: {name} = {p.value:.4g} is poorly determined by these data "
                            f"(std {p.std:.2g}, {100 * p.relative_std:.0f}% of the value)")
        out[name] = p
    if fit.n_blocks < 10 * len(names):
        warnings.append(f"{group}: only {fit.n_blocks} independent blocks of {fit.block} samples for "
                        f"{len(names)} parameter(s): the block standard errors are rough")
    if not fit.success:
        warnings.append(f"{group}: least squares did not converge ({fit.message})")
    return out


# --------------------------------------------------------------------------------------------
# Valve discharge coefficient (observer model)
# --------------------------------------------------------------------------------------------

def discharge_coefficient_curve(opening_fraction, curve: Mapping[str, Any]) -> np.ndarray:
    """Cd at opening fractions f = |A|/A_max for a curve from :attr:`IdentificationResult.curves`.

    ``{"model": "constant", "value"}``, ``{"model": "saturation", "peak", "falloff_fraction"}``
    (Cd_peak (1 - exp(-f/f_c))) or ``{"model": "piecewise", "knots", "values"}``
    (linear between knots, constant outside).
    """
    f = np.abs(np.asarray(opening_fraction, dtype=float))
    model = curve["model"]
    if model == "constant":
        return np.full_like(f, float(curve["value"]))
    if model == "saturation":
        return float(curve["peak"]) * (1.0 - np.exp(-f / float(curve["falloff_fraction"])))
    if model == "piecewise":
        return np.interp(f, np.asarray(curve["knots"], float), np.asarray(curve["values"], float))
    raise IdentificationError(f"unknown Cd curve model {model!r}")


@dataclass
class _ValveData:
    """What the observer model needs from a sensors log, on the fit window."""

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    area: np.ndarray  # commanded signed geometric area
    supply: np.ndarray  # supply (pneumatic) or measured reservoir (chemofluidic) pressure
    pa: np.ndarray
    pb: np.ndarray
    dt: float
    cutoff: float
    counted: np.ndarray  # boolean mask of the samples whose residual counts
    rig: PneumaticRig | ChemofluidicRig
    max_area: float
    info: dict[str, Any]


def _valve_area(log: Log, rig, source: str, what: str) -> tuple[np.ndarray, str]:
    """Signed geometric valve area [m^2]: the commanded ``valve_area`` or the area of the measured spool."""
    if source == "auto":
        source = "valve_area" if log.has("valve_area") else "spool_position"
    if source == "valve_area":
        return _channel(log, "valve_area", what), "valve_area"
    if source == "spool_position":
        from pipeline.observe.offline import spool_positions_to_area

        return (spool_positions_to_area(_channel(log, "spool_position", what), rig.valve),
                "spool_to_area(spool_position)")
    raise IdentificationError(f"valve_source must be 'auto', 'valve_area' or 'spool_position', got {source!r}")


def _valve_data(log: Log, rig, rig_name: str, velocity: str, cutoff: float | None, window, warnings,
                valve_source: str = "valve_area") -> _ValveData:
    what = "discharge-coefficient identification"
    t_all = log.time
    sel = _window_mask(t_all, window)
    sub = Log(log.data.loc[sel], log.metadata)
    t = sub.time
    dt = _uniform_time(t, what)
    x = _channel(sub, "position", what)
    area, area_source = _valve_area(sub, rig, valve_source, what)
    pa, pb = _channel(sub, "pressure_a", what), _channel(sub, "pressure_b", what)
    if isinstance(rig, PneumaticRig):
        supply = _channel(sub, "pressure_supply", what) if sub.has("pressure_supply") else \
            np.full(t.size, rig.supply_pressure)
        supply_name = "pressure_supply" if sub.has("pressure_supply") else "rig supply_pressure"
    else:
        supply = _channel(sub, "pressure_reservoir", what)
        supply_name = "pressure_reservoir"
    v, _a, v_source = _motion(sub, velocity)
    fc = _sensor_cutoff(log, rig_name, cutoff, warnings)
    counted = t >= t[0] + (FILTER_SETTLE if fc > 0 else 0.0)
    info = {"channels": ["position", area_source, "pressure_a", "pressure_b", supply_name],
            "velocity": v_source, "time_window": [float(t[0]), float(t[-1])],
            "samples_per_chamber": int(np.count_nonzero(counted)), "sensor_filter_hz": fc,
            "initial_pressures": [float(pa[0]), float(pb[0])]}
    return _ValveData(t, x, v, area, supply, pa, pb, dt, fc, counted, rig, rig.valve.max_area, info)


def _window_mask(t: np.ndarray, window) -> np.ndarray:
    if window is None:
        return np.ones(t.size, bool)
    start, end = window
    start = -np.inf if start is None else float(start)
    end = np.inf if end is None else float(end)
    mask = (t >= start) & (t <= end)
    if np.count_nonzero(mask) < 10:
        raise IdentificationError(f"the time window {window} holds fewer than 10 samples")
    return mask


def _observer_model(d: _ValveData) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """effective signed area [m^2] -> filtered (pa, pb) of the observer model, started at the measured pressures."""
    from pipeline.observe import energy_observer_chemofluidic, energy_observer_pneumatic

    unit_rig = with_overrides(d.rig, {"valve.discharge_coefficient": 1.0})
    start = (float(d.pa[0]), float(d.pb[0]))
    observer = energy_observer_pneumatic if isinstance(d.rig, PneumaticRig) else energy_observer_chemofluidic

    def run(effective_area: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pa, pb = observer(d.time, d.position, d.velocity, effective_area, d.supply, unit_rig, initial_pressure=start)
        return sensor_filter(pa, d.dt, d.cutoff), sensor_filter(pb, d.dt, d.cutoff)

    return run


def _valve_residual(d: _ValveData, run, area_of: Callable[[np.ndarray], np.ndarray]):
    def fun(theta: np.ndarray) -> np.ndarray:
        pa, pb = run(area_of(theta))
        return np.concatenate([(pa - d.pa)[d.counted], (pb - d.pb)[d.counted]])
    return fun


def _fit_constant_cd(d: _ValveData, run, nominal_cd: float, warnings: list[str]):
    fun = _valve_residual(d, run, lambda th: th[0] * d.area)
    n = int(np.count_nonzero(d.counted))
    fit = _least_squares(fun, [nominal_cd], [0.02], [1.0], [n, n], x_nominal=[nominal_cd])
    params = _parameters(["valve.discharge_coefficient"], fit.x, [1.0], fit, [nominal_cd],
                         ["valve.discharge_coefficient"], "valve", warnings)
    cd = params["valve.discharge_coefficient"]
    if cd.value >= 0.999:
        warnings.append("valve: the fitted Cd is at its upper bound 1.0: the observer model cannot explain "
                        "the measured pressures with a physical Cd (check the valve area scaling)")
    group = FitGroup("valve", "energy observer model (Ch. III eq. 4 / Ch. IV eq. 22), constant Cd",
                     list(params), _residual_stats(fit, "Pa"), d.info, _correlation(fit.sandwich).tolist())
    return params, group, fit


def _fit_lag(d: _ValveData, run, cd0: float, warnings: list[str]):
    def area_of(th):
        return th[0] * _first_order_lag(d.area, d.dt, th[1] * 1e-3)

    fun = _valve_residual(d, run, area_of)
    n = int(np.count_nonzero(d.counted))
    # tau in ms for conditioning; bounds 0.01 ms .. 50 ms
    fit = _least_squares(fun, [cd0, 1.0], [0.02, 0.01], [1.0, 50.0], [n, n], x_nominal=[cd0, 0.01])
    params = _parameters(["discharge_coefficient_with_lag", "spool_time_constant"], fit.x * [1.0, 1e-3],
                         [1.0, 1e-3], fit, [None, None], [None, None], "valve_lag", warnings)
    tau = params["spool_time_constant"]
    if tau.value <= 2e-5:
        warnings.append("valve_lag: the fitted spool lag is at its lower bound: the data show no lag of the "
                        "valve behind its command")
    group = FitGroup("valve_lag", "energy observer model with a first-order lag tau on the commanded area",
                     list(params), _residual_stats(fit, "Pa"), d.info, _correlation(fit.sandwich).tolist(),
                     {"bandwidth_equivalent_hz": 1.0 / (2.0 * math.pi * tau.value)})
    return params, group


def _knot_support(fraction: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """Hat-function weight of the open samples at each knot (samples 'at' the knot)."""
    open_ = fraction > 0.0
    f = np.minimum(fraction[open_], knots[-1])
    support = np.zeros(knots.size)
    for i in range(knots.size):
        left = knots[i - 1] if i > 0 else 0.0
        right = knots[i + 1] if i + 1 < knots.size else None
        w = np.zeros(f.size)
        up = (f >= left) & (f <= knots[i])
        w[up] = 1.0 if knots[i] == left else (f[up] - left) / (knots[i] - left)
        if right is not None:
            down = (f > knots[i]) & (f <= right)
            w[down] = (right - f[down]) / (right - knots[i])
        support[i] = w.sum()
    return support


def _fit_cd_curve(d: _ValveData, run, cd0: float, model: str, knots: Sequence[float], min_support: int,
                  warnings: list[str]):
    fraction = np.abs(d.area) / d.max_area
    counted_fraction = fraction[d.counted]
    n = int(np.count_nonzero(d.counted))
    info = dict(d.info)
    if model == "saturation":
        support_small = int(np.count_nonzero((counted_fraction > 0) & (counted_fraction <= 0.2)))
        info["samples_at_opening_below_0.2"] = support_small
        if support_small < min_support:
            warnings.append(f"valve_curve: only {support_small} samples open below 20% (need {min_support}): "
                            "the data do not support a fall-off of Cd at small openings; curve not fitted")
            return {}, None, None

        def area_of(th):
            return th[0] * (1.0 - np.exp(-fraction / th[1])) * d.area

        fun = _valve_residual(d, run, area_of)
        fit = _least_squares(fun, [min(cd0 * 1.1, 1.0), 0.1], [0.02, 0.002], [1.0, 2.0], [n, n],
                             x_nominal=[cd0, 0.002])
        params = _parameters(["cd_curve.peak", "cd_curve.falloff_fraction"], fit.x, [1.0, 1.0], fit,
                             [None, None], [None, None], "valve_curve", warnings)
        peak, fc = fit.x
        if peak >= 0.9999 or fc >= 1.999 or fc <= 0.0021:
            warnings.append(f"valve_curve: the saturation law ended on a bound (peak {peak:.3g}, falloff "
                            f"{fc:.3g}): the data do not determine the fall-off")
        curve = {"model": "saturation", "peak": float(peak), "falloff_fraction": float(fc),
                 "peak_std": params["cd_curve.peak"].std,
                 "falloff_fraction_std": params["cd_curve.falloff_fraction"].std,
                 "mean_over_opening": float(peak * (1.0 - fc * (1.0 - math.exp(-1.0 / fc)))),
                 "formula": "Cd(f) = peak (1 - exp(-f / falloff_fraction)), f = |A|/A_max"}
        group = FitGroup("valve_curve", "energy observer model, Cd(f) exponential saturation", list(params),
                         _residual_stats(fit, "Pa"), info, _correlation(fit.sandwich).tolist())
        return params, group, curve
    if model != "piecewise":
        raise IdentificationError(f"cd_curve must be 'saturation' or 'piecewise', got {model!r}")
    k = np.asarray(sorted(float(q) for q in knots), float)
    if k.size < 2 or k[0] <= 0.0 or k[-1] > 1.0 + 1e-12:
        raise IdentificationError(f"knots must be at least two opening fractions in (0, 1], got {list(knots)}")
    support = _knot_support(counted_fraction, k)
    keep = support >= min_support
    info["knot_support_samples"] = {f"{q:g}": float(s) for q, s in zip(k, support)}
    dropped = [f"{q:g}" for q, ok in zip(k, keep) if not ok]
    if dropped:
        warnings.append(f"valve_curve: knots at opening {', '.join(dropped)} have fewer than {min_support} "
                        "samples near them: not supported by the data, dropped (Cd held constant beyond the "
                        "supported range)")
    kk = k[keep]
    if kk.size < 2:
        warnings.append("valve_curve: fewer than two supported knots: the data do not support Cd(opening)")
        return {}, None, None

    def area_of(th):
        return np.interp(fraction, kk, th) * d.area

    fun = _valve_residual(d, run, area_of)
    fit = _least_squares(fun, np.full(kk.size, cd0), np.full(kk.size, 0.02), np.full(kk.size, 1.0), [n, n],
                         x_nominal=np.full(kk.size, cd0))
    names = [f"cd_curve.at_{q:g}" for q in kk]
    params = _parameters(names, fit.x, np.ones(kk.size), fit, [None] * kk.size, [None] * kk.size,
                         "valve_curve", warnings)
    at_bound = [f"{q:g}" for q, v in zip(kk, fit.x) if v <= 0.0201 or v >= 0.9999]
    if at_bound:
        warnings.append(f"valve_curve: Cd at opening {', '.join(at_bound)} ended on its bound (0.02 or 1): "
                        "the observer model cannot explain the data there with a physical Cd (unmodelled "
                        "valve behaviour near null, e.g. spool lag or dither, dominates)")
    curve = {"model": "piecewise", "knots": kk.tolist(), "values": fit.x.tolist(),
             "std": [params[nm].std for nm in names], "support_samples": support[keep].tolist(),
             "formula": "Cd(f) linear between knots, constant outside, f = |A|/A_max"}
    group = FitGroup("valve_curve", "energy observer model, Cd(f) piecewise linear", names,
                     _residual_stats(fit, "Pa"), info, _correlation(fit.sandwich).tolist())
    return params, group, curve


# --------------------------------------------------------------------------------------------
# Friction (load equation, linear least squares)
# --------------------------------------------------------------------------------------------

def _fit_friction(log: Log, rig, rig_name: str, velocity: str, cutoff: float | None, window, fit_mass: bool,
                  min_speed: float, warnings: list[str]):
    what = "friction identification"
    sel = _window_mask(log.time, window)
    sub = Log(log.data.loc[sel], log.metadata)
    t = sub.time
    dt = _uniform_time(t, what)
    x = _channel(sub, "position", what)
    pa, pb = _channel(sub, "pressure_a", what), _channel(sub, "pressure_b", what)
    v, a, v_source = _motion(sub, velocity)
    fc = _sensor_cutoff(log, rig_name, cutoff, warnings)
    cyl = rig.cylinder
    force = pneumatic_force(pa, pb, rig.atmospheric_pressure, cyl)  # already filtered by the transducers
    s_a, s_v, s_sgn = (sensor_filter(q, dt, fc) for q in (a, v, np.sign(v)))
    # samples whose filtered regressors only saw motion faster than min_speed (filter memory ~ 4/(2 pi fc))
    fast = np.abs(v) > min_speed
    memory = int(math.ceil(4.0 / (2.0 * math.pi * fc) / dt)) if fc > 0 else 0
    if memory > 0:
        slow = np.convolve((~fast).astype(float), np.ones(memory + 1), mode="full")[:fast.size] > 0
        fast = ~slow
    margin = 0.005  # end stops: the load equation does not hold against a stop
    fast &= (x > margin) & (x < cyl.stroke - margin)
    fast &= t >= t[0] + FILTER_SETTLE
    idx = np.flatnonzero(fast)
    if idx.size < 50:
        raise IdentificationError(f"{what}: only {idx.size} samples move faster than {min_speed} m/s "
                                  "away from the end stops (need 50)")
    n_pos, n_neg = int(np.count_nonzero(v[idx] > 0)), int(np.count_nonzero(v[idx] < 0))
    if min(n_pos, n_neg) < 20:
        warnings.append(f"friction: motion mostly in one direction ({n_pos} samples +, {n_neg} -): "
                        "Coulomb friction and a force offset cannot be told apart")
    if "disturbance_windows" in log.metadata or "disturbance_amplitude" in log.metadata:
        warnings.append("friction: the log's metadata announce an external force (disturbance): it enters the "
                        "load equation as an unmodelled force and biases B and F_c")
    mass = rig.load.mass
    if fit_mass:
        columns = [s_a[idx], s_v[idx], s_sgn[idx]]
        y = force[idx]
        names = ["load.mass", "load.viscous_friction", "load.coulomb_friction"]
        nominal = [mass, rig.load.viscous_friction, rig.load.coulomb_friction]
    else:
        columns = [s_v[idx], s_sgn[idx]]
        y = force[idx] - mass * s_a[idx]
        names = ["load.viscous_friction", "load.coulomb_friction"]
        nominal = [rig.load.viscous_friction, rig.load.coulomb_friction]
    jac = np.column_stack(columns)
    theta, *_ = np.linalg.lstsq(jac, y, rcond=None)
    r = jac @ theta - y
    r0 = jac @ np.asarray(nominal) - y
    # contiguous runs of kept samples are the segments of the block covariance
    breaks = np.flatnonzero(np.diff(idx) > 1)
    seg_lengths = np.diff(np.concatenate([[0], breaks + 1, [idx.size]])).tolist()
    blocks, block = _blocks(seg_lengths, r, min_blocks=10 * len(names))
    white, sandwich = _covariances(jac, r, blocks)
    fit = _Fit(theta, r, jac, white, sandwich, block, len(blocks), r0, True, "linear least squares", 1)
    params = _parameters(names, theta, np.ones(len(names)), fit, nominal, names, "friction", warnings)
    for nm in names:
        if params[nm].value < 0.0:
            warnings.append(f"friction: {nm} came out negative ({params[nm].value:.3g}); not physical, "
                            "it is clipped to 0 in a parameter file")
    info = {"channels": ["position", "pressure_a", "pressure_b"], "velocity": v_source,
            "time_window": [float(t[0]), float(t[-1])], "samples": int(idx.size), "min_speed": min_speed,
            "samples_positive": n_pos, "samples_negative": n_neg, "sensor_filter_hz": fc,
            "mass": "fitted" if fit_mass else f"rig value {mass:g} kg"}
    group = FitGroup("friction", "load equation M a + B v + F_c sgn(v) = P_a A_a - P_b A_b - P_atm A_r "
                     "(Ch. III eq. 1), regressors through the transducer filter", names,
                     _residual_stats(fit, "N"), info, _correlation(fit.sandwich).tolist())
    return params, group


# --------------------------------------------------------------------------------------------
# Catalyst pack: vessel / held chamber / reservoir pressure model
# --------------------------------------------------------------------------------------------

#: Heat-loss ramp above atmospheric [Pa] (as the energy observer and the nominal plant).
HEAT_LOSS_RAMP = 1000.0


@njit(cache=True)
def _volume_rate(p, volume, volume_rate, h_cat, port_area, port_pressure, gamma, gas_constant, t_valve, phi,
                 q_loss, p_atm):
    h_out = 0.0
    if port_area > 0.0:
        h_out = orifice_mass_flow(port_area, p, port_pressure, t_valve, gas_constant, gamma) * phi
    ramp = (p - p_atm) / HEAT_LOSS_RAMP
    ramp = 0.0 if ramp < 0.0 else (1.0 if ramp > 1.0 else ramp)
    return energy_pressure_rate(p, volume, volume_rate, h_cat, h_out, q_loss * ramp, gamma)


@njit(cache=True)
def _catalyst_volume_kernel(inlet, tank, volume, volume_rate, port_area, port_pressure, dt, n_sub, p0, prop,
                            c_star, gamma, gas_constant, t_valve, phi, q_loss, p_atm):
    """Pressure [Pa] at every sample of a gas volume fed by the catalyst pack (inputs held per sample).

    Per substep: the liquid flow u C* sqrt(P_tank - P) (Ch. II eq. 7, clipped at
    0, P extrapolated to the substep's middle), the pack advanced exactly
    (:func:`pipeline.physics.catalyst.catalyst_pack_step`, eqs. 19-23, 33),
    then RK4 on the first law (eq. 47 / Ch. IV eq. 6) with the pack's mean
    enthalpy output held; outflow through ``port_area`` (Cd A) to
    ``port_pressure`` with enthalpy phi per kg (eq. 43 / Ch. IV eq. 17); wall
    loss eq. (44) above atmospheric.  The pack starts empty.
    """
    n = inlet.size
    out = np.empty(n)
    h = dt / n_sub
    p = p0
    m_cat = 0.0
    rate = 0.0
    temperature = prop.catalyst_temperature
    for k in range(n):
        out[k] = p
        if k == n - 1:
            break
        for j in range(n_sub):
            v0 = volume[k] + volume_rate[k] * j * h
            vr = volume_rate[k]
            mdot = 0.0
            if inlet[k] > 0.0:
                gap = tank[k] - (p + 0.5 * h * rate)
                if gap > 0.0:
                    mdot = inlet[k] * c_star * math.sqrt(gap)
            m_cat, _q_d, h_cat = catalyst_pack_step(m_cat, mdot, prop, temperature, h)
            a1 = _volume_rate(p, v0, vr, h_cat, port_area[k], port_pressure[k], gamma, gas_constant, t_valve, phi,
                              q_loss, p_atm)
            a2 = _volume_rate(p + 0.5 * h * a1, v0 + 0.5 * h * vr, vr, h_cat, port_area[k], port_pressure[k], gamma,
                              gas_constant, t_valve, phi, q_loss, p_atm)
            a3 = _volume_rate(p + 0.5 * h * a2, v0 + 0.5 * h * vr, vr, h_cat, port_area[k], port_pressure[k], gamma,
                              gas_constant, t_valve, phi, q_loss, p_atm)
            a4 = _volume_rate(p + h * a3, v0 + h * vr, vr, h_cat, port_area[k], port_pressure[k], gamma,
                              gas_constant, t_valve, phi, q_loss, p_atm)
            p += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            rate = a4
            if p < 1.0:
                p = 1.0
    return out


def _product_enthalpy(rig: ChemofluidicRig) -> float:
    """phi [J/kg] of the valve flows, Ch. II eq. (43) / Ch. IV eq. (17)."""
    pr = rig.products
    x_h2o, x_o2 = product_mass_fractions(rig.propellant.mass_fraction_h2o2)
    h_f, h_fg = pr.saturated_liquid_enthalpy, pr.vaporisation_enthalpy
    if not (math.isfinite(h_f) and math.isfinite(h_fg)):
        from pipeline.physics.thermochem import saturated_water_enthalpies

        h_f, h_fg = saturated_water_enthalpies(pr.exhaust_temperature)
    return float(product_enthalpy(x_o2, pr.oxygen_specific_heat, pr.exhaust_temperature, x_h2o, h_f, h_fg,
                                  pr.dryness_fraction))


@dataclass
class _VolumeData:
    """Inputs of the catalyst-fed volume model over a whole log (SI, per sample)."""

    kind: str  # "vessel", "cylinder" or "reservoir"
    time: np.ndarray
    dt: float
    measured: np.ndarray
    inlet: np.ndarray  # delayed valve state 0/1
    inlet_raw: np.ndarray
    tank: np.ndarray
    volume: np.ndarray
    volume_rate: np.ndarray
    port_area_geometric: np.ndarray  # exhaust opening x max area, or |A_v| of the 4-way valve [m^2]
    port_pressure: np.ndarray
    port_cd_key: str  # rig field whose Cd multiplies the port area
    cutoff: float
    info: dict[str, Any]


def _volume_data(log: Log, rig: ChemofluidicRig, rig_name: str, cutoff: float | None, warnings) -> _VolumeData:
    what = "catalyst identification"
    t = log.time
    dt = _uniform_time(t, what)
    inlet_raw = _channel(log, "inlet_valve", what)
    tank = log.channel("pressure_tank") if log.has("pressure_tank") else np.full(t.size, rig.propellant.tank_pressure)
    tank_name = "pressure_tank" if log.has("pressure_tank") else "rig tank_pressure"
    if not np.all(np.isfinite(tank)):
        raise IdentificationError(f"{what}: pressure_tank has non-finite samples")
    cyl = rig.cylinder
    n = t.size
    port_area = np.zeros(n)
    port_pressure = np.full(n, rig.atmospheric_pressure)
    channels = ["inlet_valve", tank_name]
    if log.has("pressure_reservoir") and log.has("valve_area"):
        kind = "reservoir"
        measured = _channel(log, "pressure_reservoir", what)
        volume = np.full(n, rig.volume)
        volume_rate = np.zeros(n)
        area = _channel(log, "valve_area", what)
        if log.has("pressure_a") and log.has("pressure_b"):
            pa, pb = _channel(log, "pressure_a", what), _channel(log, "pressure_b", what)
            chamber_source = "pressure_a, pressure_b (measured)"
        elif log.has("estimate/pressure_a") and log.has("estimate/pressure_b"):
            pa, pb = log.channel("estimate/pressure_a"), log.channel("estimate/pressure_b")
            chamber_source = "estimate/pressure_a, estimate/pressure_b (on-board observer)"
            warnings.append("catalyst: the reservoir outflow uses the on-board observer's chamber pressures "
                            "(no pressure sensors in this log)")
        else:
            raise IdentificationError(f"{what}: the reservoir outflow needs chamber pressures (measured or estimate/)")
        port_area = np.abs(area)
        port_pressure = np.where(area > 0.0, pa, pb)
        channels += ["pressure_reservoir", "valve_area", chamber_source]
        port_cd_key = "valve.discharge_coefficient"
    elif log.has("pressure_vessel"):
        kind = "vessel"
        measured = _channel(log, "pressure_vessel", what)
        volume = np.full(n, rig.volume)
        volume_rate = np.zeros(n)
        channels.append("pressure_vessel")
        port_cd_key = "products.exhaust_discharge_coefficient"
        if log.has("exhaust_valve"):
            port_area = np.clip(log.channel("exhaust_valve"), 0.0, 1.0) * rig.exhaust_max_area
    elif log.has("pressure_a") and not log.has("valve_area"):
        kind = "cylinder"
        measured = _channel(log, "pressure_a", what)
        x = _channel(log, "position", what)
        volume = cyl.dead_volume_a + cyl.area_a * x
        moving = float(np.ptp(x)) > 1e-3
        if moving:
            v, _a, _src = _motion(log, "auto")
            volume_rate = cyl.area_a * v
        else:
            # held piston: its potentiometer noise is not a volume change
            volume = np.full(n, cyl.dead_volume_a + cyl.area_a * float(np.median(x)))
            volume_rate = np.zeros(n)
        channels += ["pressure_a", "position"]
        port_cd_key = "products.exhaust_discharge_coefficient"
        if log.has("exhaust_valve"):
            port_area = np.clip(log.channel("exhaust_valve"), 0.0, 1.0) * rig.exhaust_max_area
            channels.append("exhaust_valve")
    else:
        raise IdentificationError(f"{what} needs a vessel (pressure_vessel), held-chamber (pressure_a, position) "
                                  "or reservoir (pressure_reservoir, valve_area) log with inlet_valve")
    delay = int(round(rig.propellant.transport_delay / dt))
    inlet = np.concatenate([np.zeros(delay), inlet_raw])[:n] if delay > 0 else inlet_raw.copy()
    fc = _sensor_cutoff(log, rig_name, cutoff, warnings)
    info = {"channels": channels, "model_volume": kind, "transport_delay_samples": delay, "sensor_filter_hz": fc}
    return _VolumeData(kind, t, dt, measured, inlet, inlet_raw, tank, volume, volume_rate, port_area,
                       port_pressure, port_cd_key, fc, info)


def _activity_windows(d: _VolumeData, pre: float, tail: float, quiet: float) -> list[slice]:
    """Sample windows around each (delayed) inlet opening: from ``pre`` before it to ``tail`` after it closes.

    A window ends early where the next opening's window begins; openings
    closer than ``quiet`` to the previous closing join its window (the pack
    would not be empty at the start).
    """
    u = d.inlet > 0.5
    n = u.size
    edges = np.flatnonzero(np.diff(u.astype(int)))
    opens = [int(e) + 1 for e in edges if not u[e]]
    closes = [int(e) + 1 for e in edges if u[e]]
    if u[0]:
        opens = [0] + opens
    pulses: list[list[int]] = []
    for o in opens:
        c = next((c for c in closes if c > o), n)
        if pulses and (o - pulses[-1][1]) * d.dt < quiet:
            pulses[-1][1] = c
        else:
            pulses.append([o, c])
    n_pre, n_tail = int(round(pre / d.dt)), int(round(tail / d.dt))
    windows: list[slice] = []
    for i, (o, c) in enumerate(pulses):
        start = max(0, o - n_pre)
        stop = min(n, c + n_tail)
        if i + 1 < len(pulses):
            stop = min(stop, max(start + 2, pulses[i + 1][0] - n_pre))
        if windows and start < windows[-1].stop:
            start = windows[-1].stop
        if stop - start >= 5:
            windows.append(slice(start, stop))
    return windows


def simulate_catalyst_volume(d: _VolumeData, rig: ChemofluidicRig, window: slice | None = None,
                             p0: float | None = None, n_sub: int = 10) -> np.ndarray:
    """Model pressure [Pa] of the catalyst-fed volume over ``window`` (whole log by default).

    Unfiltered; starts at ``p0`` (default the measured pressure at the window's
    first sample) with an empty pack.  See :func:`_catalyst_volume_kernel`.
    """
    s = window or slice(0, d.time.size)
    gas = rig.products.gas
    cd = rig.valve.discharge_coefficient if d.port_cd_key == "valve.discharge_coefficient" else \
        rig.products.exhaust_discharge_coefficient
    prop = rig.propellant
    q = float(rig.products.chamber_heat_loss * rig.products.wall_temperature_difference)
    start = float(d.measured[s][0]) if p0 is None else float(p0)
    return _catalyst_volume_kernel(np.ascontiguousarray(d.inlet[s]), np.ascontiguousarray(d.tank[s]),
                                   np.ascontiguousarray(d.volume[s]), np.ascontiguousarray(d.volume_rate[s]),
                                   np.ascontiguousarray(cd * d.port_area_geometric[s]),
                                   np.ascontiguousarray(d.port_pressure[s]), d.dt, n_sub, start, prop,
                                   float(inlet_flow_coefficient(prop)), gas.gamma, gas.gas_constant,
                                   gas.temperature, _product_enthalpy(rig), q, rig.atmospheric_pressure)


_CATALYST_FIELDS = {"catalyst_area": "propellant.catalyst_area",
                    "catalyst_heat_loss": "propellant.catalyst_heat_loss",
                    "catalyst_temperature": "propellant.catalyst_temperature"}
#: Bounds of the fitted variables: A_cat as a factor of the rig value, k_cat itself, T_cat [K].
_CATALYST_BOUNDS = {"catalyst_area": (0.05, 20.0), "catalyst_heat_loss": (0.0, 0.95),
                    "catalyst_temperature": (250.0, 1000.0)}


def _catalyst_rig(rig: ChemofluidicRig, items: Sequence[str], values: np.ndarray) -> ChemofluidicRig:
    prop = rig.propellant._replace(**{_CATALYST_FIELDS[k].split(".")[1]: float(v) for k, v in zip(items, values)})
    return rig._replace(propellant=prop)


def _fit_catalyst(log: Log, rig: ChemofluidicRig, rig_name: str, items: list[str], cutoff: float | None,
                  pre: float, tail: float, warnings: list[str]):
    d = _volume_data(log, rig, rig_name, cutoff, warnings)
    windows = _activity_windows(d, pre, tail, quiet=pre + 0.01)
    if not windows:
        raise IdentificationError("catalyst identification: the inlet valve never opens in this log")
    width = _median_pulse_width(d.inlet, d.dt)
    if width < SHORT_PULSE and "catalyst_temperature" not in items:
        warnings.append(f"catalyst: the inlet pulses are short (median {1e3 * width:.0f} ms): their pressure rise "
                        "is shaped by the pack's lag (eq. 23) as much as by A_cat; add 'catalyst_temperature' "
                        "to what= or A_cat absorbs the lag error")
    counted = [np.arange(w.stop - w.start) * d.dt >= (FILTER_SETTLE if d.cutoff > 0 else 0.0) for w in windows]
    profile = d.kind == "reservoir"
    prop = rig.propellant
    nominal = {"catalyst_area": prop.catalyst_area, "catalyst_heat_loss": prop.catalyst_heat_loss,
               "catalyst_temperature": prop.catalyst_temperature}
    scale = {"catalyst_area": prop.catalyst_area, "catalyst_heat_loss": 1.0, "catalyst_temperature": 1.0}

    def make_fun(names: list[str]):
        sc = np.array([scale[k] for k in names])

        def fun(theta: np.ndarray) -> np.ndarray:
            r = _catalyst_rig(rig, names, theta * sc)
            parts = []
            for w, c in zip(windows, counted):
                model = sensor_filter(simulate_catalyst_volume(d, r, w), d.dt, d.cutoff)
                res = (model - d.measured[w])[c]
                if profile and res.size:
                    res = res - res.mean()  # the window's start pressure is profiled out
                parts.append(res)
            return np.concatenate(parts)
        return fun, sc

    # A_cat and k_cat only enter as the product (1 - k_cat) C*(A_cat): check before fitting both
    if "catalyst_area" in items and "catalyst_heat_loss" in items:
        probe_names = ["catalyst_area", "catalyst_heat_loss"]
        fun, sc = make_fun(probe_names)
        x_nom = np.array([nominal[k] / scale[k] for k in probe_names])
        steps = np.array([1e-3 * max(abs(x_nom[0]), 1e-3), 1e-3])
        base = fun(x_nom)
        cols = [(fun(x_nom + np.eye(2)[i] * steps[i]) - base) / steps[i] for i in range(2)]
        corr = float(_column_correlation(np.column_stack(cols))[0, 1])
        if abs(corr) > CORRELATION_LIMIT:
            warnings.append(f"catalyst: catalyst_area and k_cat are not separately identifiable from these data "
                            f"(Jacobian columns correlated {corr:+.4f}; only (1 - k_cat) C*(A_cat) is seen): "
                            f"k_cat held at the rig value {prop.catalyst_heat_loss:g}, catalyst_area fitted")
            items = [k for k in items if k != "catalyst_heat_loss"]
    names = [k for k in ("catalyst_area", "catalyst_heat_loss", "catalyst_temperature") if k in items]
    fun, sc = make_fun(names)
    x0 = np.array([nominal[k] / scale[k] for k in names])
    lower = [_CATALYST_BOUNDS[k][0] for k in names]
    upper = [_CATALYST_BOUNDS[k][1] for k in names]
    seg = [int(np.count_nonzero(c)) for c in counted]
    fit = _least_squares(fun, x0, lower, upper, seg, x_nominal=x0)
    values = fit.x * sc
    rig_keys = [_CATALYST_FIELDS[k] for k in names]
    params = _parameters(rig_keys, values, sc, fit, [nominal[k] for k in names], rig_keys, "catalyst", warnings)
    fitted = _catalyst_rig(rig, names, values)
    info = dict(d.info)
    info.update({"windows": [[float(d.time[w.start]), float(d.time[w.stop - 1])] for w in windows],
                 "window_count": len(windows), "samples": int(sum(seg)),
                 "start_pressure": "profiled out per window" if profile else "measured at each window start",
                 "held": {f: float(getattr(prop, f.split(".")[1])) for k, f in _CATALYST_FIELDS.items()
                          if k not in names}})
    c_star = float(inlet_flow_coefficient(fitted.propellant))
    dh = float(heat_of_decomposition(prop.mass_fraction_h2o2))
    sensible = prop.specific_heat * (prop.inlet_temperature - 273.15)
    gain = c_star * (sensible + (1.0 - fitted.propellant.catalyst_heat_loss) * dh)
    gain0 = float(inlet_flow_coefficient(prop)) * (sensible + (1.0 - prop.catalyst_heat_loss) * dh)
    group = FitGroup("catalyst", f"catalyst-fed {d.kind} (Ch. II eqs. 7, 19-23, 33, 44, 47; Ch. IV eqs. 3, 4, 6, 9)",
                     rig_keys, _residual_stats(fit, "Pa"), info, _correlation(fit.sandwich).tolist(),
                     {"enthalpy_gain": gain, "enthalpy_gain_nominal": gain0,
                      "enthalpy_gain_note": "C*(A_cat) (C_p (T_in - T_ref) + (1 - k_cat) dH_r) [W/sqrt(Pa)]: the "
                                            "combination the pressure data determine"})
    return params, group


# --------------------------------------------------------------------------------------------
# identify
# --------------------------------------------------------------------------------------------

def _median_pulse_width(inlet: np.ndarray, dt: float) -> float:
    """Median duration [s] of the inlet valve's openings (inf if it never closes after opening)."""
    u = np.concatenate([[0], (np.asarray(inlet) > 0.5).astype(int), [0]])
    edges = np.diff(u)
    opens, closes = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if opens.size == 0:
        return math.inf
    return float(np.median(closes - opens) * dt)


def _default_what(log: Log, rig) -> tuple[str, ...]:
    if isinstance(rig, PneumaticRig):
        return ("discharge_coefficient", "friction")
    items = ["catalyst_area"]
    if log.has("inlet_valve") and _median_pulse_width(log.channel("inlet_valve"), float(np.median(np.diff(log.time)))) \
            < SHORT_PULSE:
        items.append("catalyst_temperature")  # short pulses: their shape is the pack's lag
    if log.has("pressure_reservoir") and log.has("valve_area") and log.has("pressure_a") and log.has("pressure_b"):
        items = ["discharge_coefficient", "friction"] + items
    return tuple(items)


def _canonical_items(what: Iterable[str] | str | None, log: Log, rig) -> list[str]:
    if what is None:
        what = _default_what(log, rig)
    if isinstance(what, str):
        what = (what,)
    items: list[str] = []
    for w in what:
        key = PARAMETER_ALIASES.get(str(w).strip().lower()) or PARAMETER_ALIASES.get(str(w).strip())
        if key is None:
            raise IdentificationError(f"unknown parameter {w!r} in what= (known: {', '.join(sorted(set(PARAMETER_ALIASES.values())))})")
        if key not in items:
            items.append(key)
    catalyst = {"catalyst_area", "catalyst_heat_loss", "catalyst_temperature"}
    if isinstance(rig, PneumaticRig) and catalyst & set(items):
        raise IdentificationError(f"{sorted(catalyst & set(items))} need a chemofluidic rig; {rig.name!r} is pneumatic")
    return items


def identify(log: Log | str | os.PathLike, rig=None, *, what: Iterable[str] | str | None = None,
             cd_curve: str = "saturation", knots: Sequence[float] = DEFAULT_KNOTS, min_support: int = 200,
             velocity: str = "auto", sensor_cutoff_hz: float | None = None,
             window: tuple[float | None, float | None] | None = None, min_speed: float = 0.02,
             catalyst_window: tuple[float, float] = (0.05, 0.3),
             valve_source: str = "valve_area") -> IdentificationResult:
    """Fit the parameters the observers depend on from a log with pressure sensors (module docstring).

    Args:
        log: a canonical :class:`~pipeline.log.Log` or a log file (read by ``pipeline.ingest.read_log``).
        rig: the nominal rig (name, TOML path or rig tuple); default the log's ``rig`` metadata.
        what: items to fit (aliases in :data:`PARAMETER_ALIASES`): ``"discharge_coefficient"``,
            ``"discharge_coefficient_curve"``, ``"spool_lag"``, ``"friction"``, ``"mass"``,
            ``"catalyst_area"`` / ``"A_cat"``, ``"k_cat"``, ``"catalyst_temperature"``.  Default:
            pneumatic ("discharge_coefficient", "friction"); Ch. IV sensors run
            ("discharge_coefficient", "friction", "catalyst_area"); Ch. II vessel / cylinder ("catalyst_area",).
        cd_curve: ``"saturation"`` or ``"piecewise"`` (with ``knots``, opening fractions) for the curve.
        min_support: samples of opening a knot (or the small-opening range of the
            saturation law) needs to be fitted.
        velocity: "auto", "estimate" or "logged" (see :func:`_motion`).
        sensor_cutoff_hz: the transducers' filter corner; default the log's metadata, else the rig default.
        window: (start, end) [s] of the valve and friction fits; None = the whole log.
        min_speed: [m/s] slowest motion used for friction (Coulomb friction is undefined at rest).
        catalyst_window: (before opening, after closing) [s] of each catalyst fit window.
        valve_source: the valve input of the observer model: "valve_area" (the commanded area,
            what the on-board observer used), "spool_position" (the area of the measured spool)
            or "auto" (valve_area if logged).  Fit with the input the observer will be run with.

    Returns an :class:`IdentificationResult`.  Raises :class:`IdentificationError`
    when the log lacks what an item needs.
    """
    log_obj, log_name = _as_log(log)
    rig_obj, rig_name = _as_rig(rig, log_obj)
    items = _canonical_items(what, log_obj, rig_obj)
    warnings: list[str] = []
    params: dict[str, FittedParameter] = {}
    groups: list[FitGroup] = []
    curves: dict[str, Any] = {}
    valve_items = {"discharge_coefficient", "discharge_coefficient_curve", "spool_lag"} & set(items)
    if valve_items:
        d = _valve_data(log_obj, rig_obj, rig_name, velocity, sensor_cutoff_hz, window, warnings, valve_source)
        run = _observer_model(d)
        nominal_cd = rig_obj.valve.discharge_coefficient
        p_cd, g_cd, fit_cd = _fit_constant_cd(d, run, nominal_cd, warnings)
        cd0 = p_cd["valve.discharge_coefficient"].value
        if "discharge_coefficient" in items:
            params.update(p_cd)
            groups.append(g_cd)
        if "spool_lag" in items:
            p_lag, g_lag = _fit_lag(d, run, cd0, warnings)
            params.update(p_lag)
            groups.append(g_lag)
        if "discharge_coefficient_curve" in items:
            p_cv, g_cv, curve = _fit_cd_curve(d, run, cd0, cd_curve, knots, min_support, warnings)
            if g_cv is not None:
                params.update(p_cv)
                groups.append(g_cv)
                curves["discharge_coefficient"] = curve
    if "friction" in items or "mass" in items:
        p_f, g_f = _fit_friction(log_obj, rig_obj, rig_name, velocity, sensor_cutoff_hz, window,
                                 "mass" in items, min_speed, warnings)
        params.update(p_f)
        groups.append(g_f)
    cat_items = [k for k in ("catalyst_area", "catalyst_heat_loss", "catalyst_temperature") if k in items]
    if cat_items:
        # the reservoir's outflow goes through the 4-way valve: use the Cd just identified, if any
        cat_rig = rig_obj
        if "valve.discharge_coefficient" in params:
            cat_rig = with_overrides(rig_obj, {"valve.discharge_coefficient":
                                               params["valve.discharge_coefficient"].value})
        p_c, g_c = _fit_catalyst(log_obj, cat_rig, rig_name, cat_items, sensor_cutoff_hz, catalyst_window[0],
                                 catalyst_window[1], warnings)
        params.update(p_c)
        groups.append(g_c)
    options = {"what": items, "cd_curve": cd_curve, "knots": list(knots), "min_support": min_support,
               "velocity": velocity, "sensor_cutoff_hz": sensor_cutoff_hz, "window": window,
               "min_speed": min_speed, "catalyst_window": list(catalyst_window), "valve_source": valve_source}
    kind = "pneumatic" if isinstance(rig_obj, PneumaticRig) else "chemofluidic"
    return IdentificationResult(rig=rig_name, kind=kind, log=log_name, parameters=params, groups=groups,
                                curves=curves, warnings=warnings, options=options,
                                created=_dt.date.today().isoformat())


# --------------------------------------------------------------------------------------------
# Parameter file
# --------------------------------------------------------------------------------------------

#: Units written for each rig key (pint syntax, as the packaged rig files).
_FILE_UNITS = {"valve.discharge_coefficient": "", "load.viscous_friction": "N*s/m",
               "load.coulomb_friction": "N", "load.mass": "kg", "propellant.catalyst_area": "m^2",
               "propellant.catalyst_heat_loss": "", "propellant.catalyst_temperature": "K"}
_LIMITS = {"valve.discharge_coefficient": (1e-6, 1.0), "propellant.catalyst_heat_loss": (0.0, 0.999),
           "load.viscous_friction": (0.0, None), "load.coulomb_friction": (0.0, None)}


def _quote(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)


def write_params(result: IdentificationResult, base_rig_name: str | os.PathLike, path: str | os.PathLike, *,
                 date: str | None = None) -> Path:
    """Write the identified values as a rig override TOML that :func:`~pipeline.physics.params.load_rig` reads.

    ``base_rig_name`` is a packaged rig name (``"festo_slt20"``) or a rig file
    path (written absolute).  Each value carries its unit and a source line
    ``"identified from <log> on <date>: value +/- std (1 sigma) ..."``; the
    Cd(opening) curve and the spool lag, which the rig format has no field for,
    are written as comments.  Values outside the rig file's physical range (a
    negative friction) are clipped, with a note in the source line.  The file
    is loaded back before returning (a ParameterError if it does not load).
    """
    base = os.fspath(base_rig_name)
    if base not in rig_names():
        base_path = Path(base)
        if not base_path.is_file():
            raise IdentificationError(f"base rig {base!r} is neither a packaged rig ({', '.join(rig_names())}) "
                                      "nor a file")
        base = str(base_path.resolve())
    base_rig = load_rig(base)
    kind = "pneumatic" if isinstance(base_rig, PneumaticRig) else "chemofluidic"
    if kind != result.kind:
        raise IdentificationError(f"the result is for a {result.kind} rig, the base {base!r} is {kind}")
    when = date or result.created
    out = Path(path)
    sections: dict[str, list[str]] = {}
    for p in result.parameters.values():
        if not p.rig_key:
            continue
        section, key = p.rig_key.split(".")
        unit = _FILE_UNITS.get(p.rig_key, "")
        value = p.value
        note = ""
        lo, hi = _LIMITS.get(p.rig_key, (None, None))
        if lo is not None and value < lo:
            value, note = lo, f"; fitted {p.value:.6g} clipped to {lo:g}"
        if hi is not None and value > hi:
            value, note = hi, f"; fitted {p.value:.6g} clipped to {hi:g}"
        text = f"{value:.6g}" + (f" {unit}" if unit else "")
        nominal = f"; rig value {p.nominal:.6g}" if p.nominal is not None else ""
        source = (f"identified from {result.log} on {when}: {p.value:.6g} +/- {p.std:.2g}"
                  f"{(' ' + unit) if unit else ''} (1 sigma, {p.group} fit){nominal}{note}")
        sections.setdefault(section, []).append(f"{key} = {{ value = {_quote(text)}, source = {_quote(source)} }}")
    lines = [f"# Rig parameters identified by pipeline.replay.identify from {result.log} on {when}.",
             f"# Only the identified values are restated; everything else comes from the base rig.",
             f"base = {_quote(base)}",
             f"description = {_quote(f'{base_rig.name} with values identified from {result.log} ({when})')}"]
    for w in result.warnings:
        lines.append(f"# warning: {w}")
    for name in ("spool_time_constant", "discharge_coefficient_with_lag"):
        if name in result.parameters:
            p = result.parameters[name]
            lines.append(f"# reported, not used by the observer: {name} = {p.value:.6g} +/- {p.std:.2g}"
                         f"{(' ' + p.unit) if p.unit else ''}")
    curve = result.curves.get("discharge_coefficient")
    if curve:
        lines.append(f"# Cd(opening), not used by the observer (the rig format holds one Cd): {json.dumps(curve)}")
    if not sections:
        lines.append("# (no value identified that belongs in a rig file)")
    for section in sorted(sections, key=lambda s: ("propellant", "products", "load", "valve").index(s)
                          if s in ("propellant", "products", "load", "valve") else 9):
        lines.append("")
        lines.append(f"[{section}]")
        lines.extend(sections[section])
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, out)
    load_rig(out)  # must load; raises ParameterError naming the key otherwise
    return out


def identify_to_file(log: Log | str | os.PathLike, path: str | os.PathLike, rig=None, *,
                     what: Iterable[str] | str | None = None, **options: Any) -> tuple[IdentificationResult, Path]:
    """:func:`identify` then :func:`write_params` (base: ``rig`` if a name/path, else the log's rig).

    The library entry point for an ``identify LOG -o FILE`` command; the file
    is what ``run LOG --params FILE`` (``pipeline.run.run_log(params=...)``) reads.
    """
    log_obj, _ = _as_log(log)
    result = identify(log_obj, rig, what=what, **options)
    if isinstance(rig, (str, os.PathLike)):
        base = rig
    else:
        base = (log_obj.metadata.get("rig_parameters") or log_obj.metadata.get("rig")
                or (rig.name if rig is not None else None))
    if not base:
        from pipeline.physics.rig_template import NO_RIG_HELP

        raise IdentificationError(f"no base rig for the parameter file; {NO_RIG_HELP}")
    return result, write_params(result, base, path)


# --------------------------------------------------------------------------------------------
# Before / after
# --------------------------------------------------------------------------------------------

def _observer_errors(log: Log, rig, velocity: str, initial_pressure, settle: float,
                     observers: Sequence[str] = ("energy",), valve_source: str = "valve_area") -> dict[str, Any]:
    """Observers on ``log`` with ``rig``: error after convergence per chamber against truth and measured.

    ``observers``: "energy" (Ch. III eq. 4 / Ch. IV eq. 22; depends on Cd) and,
    pneumatic only, "force_error" (Ch. III eqs. 10-18; depends on Cd and on M,
    B, F_c through the force balance).  Result keys: "energy" (and
    "force_error") -> {"truth": ..., "measured": ...}; the energy observer's
    numbers are also at the top level (``"truth"``, ``"measured"``).
    """
    from pipeline.emulate.quicklook import observer_error_after_convergence
    from pipeline.observe import (energy_observer_chemofluidic, energy_observer_pneumatic,
                                  force_error_observer_pneumatic)

    t = log.time
    x = _channel(log, "position", "observer evaluation")
    v, a, v_source = _motion(log, velocity)
    area, _src = _valve_area(log, rig, valve_source, "observer evaluation")
    estimates: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if isinstance(rig, PneumaticRig):
        supply = log.channel("pressure_supply") if log.has("pressure_supply") else rig.supply_pressure
        if "energy" in observers:
            estimates["energy"] = energy_observer_pneumatic(t, x, v, area, supply, rig,
                                                            initial_pressure=initial_pressure)
        if "force_error" in observers:
            estimates["force_error"] = force_error_observer_pneumatic(t, x, v, a, area, supply, rig,
                                                                      initial_pressure=initial_pressure)
    elif "energy" in observers:
        supply = _channel(log, "pressure_reservoir", "observer evaluation")
        estimates["energy"] = energy_observer_chemofluidic(t, x, v, area, supply, rig,
                                                           initial_pressure=initial_pressure)
    out: dict[str, Any] = {"velocity": v_source}
    for name, (pa, pb) in estimates.items():
        block: dict[str, Any] = {}
        for ref, prefix in (("truth", "truth/"), ("measured", "")):
            if not (log.has(f"{prefix}pressure_a") and log.has(f"{prefix}pressure_b")):
                continue
            per: dict[str, Any] = {}
            for ch, est in (("a", pa), ("b", pb)):
                per[ch] = observer_error_after_convergence(t, est, log.channel(f"{prefix}pressure_{ch}"),
                                                           settle=settle)
            per["max_error"] = float(max(per["a"]["max_error"], per["b"]["max_error"]))
            per["rms_error"] = float(math.sqrt(0.5 * (per["a"]["rms_error"] ** 2 + per["b"]["rms_error"] ** 2)))
            per["convergence_time"] = float(max(per["a"]["convergence_time"], per["b"]["convergence_time"]))
            block[ref] = per
        out[name] = block
    if "energy" in out:
        out.update({k: v for k, v in out["energy"].items()})
    return out


def observer_error_before_after(log_with_sensors: Log | str | os.PathLike | None,
                                held_out_log_or_same: Log | str | os.PathLike | Sequence[Log | str | os.PathLike],
                                rig=None, params_file: str | os.PathLike | None = None, *,
                                what: Iterable[str] | str | None = ("discharge_coefficient",),
                                velocity: str = "auto", initial_pressure=None, settle: float = 0.5,
                                observers: Sequence[str] = ("energy",), valve_source: str = "valve_area",
                                **identify_options: Any) -> dict[str, Any]:
    """The energy observer's error after convergence with the nominal rig and with identified parameters.

    Identifies ``what`` on ``log_with_sensors`` and writes ``params_file`` (if
    ``log_with_sensors`` is None, ``params_file`` must exist and is used as is),
    then runs the energy observer on each held-out log (or the same one) from
    ``initial_pressure`` (default atmospheric) with the nominal rig ("before")
    and with ``load_rig(params_file)`` ("after").  Errors are from
    :func:`pipeline.emulate.quicklook.observer_error_after_convergence` (0.1 atm
    band, ``settle`` s) against the truth channels (emulated logs) and against
    the measured pressures (sensors logs), per chamber, in Pa.  ``observers``
    may add "force_error" (pneumatic), which also depends on the friction and
    mass in the file.

    Returns ``{"identified": result dict or None, "params_file", "held_out": [{"log",
    "before", "after", "improvement_truth_max", "improvement_measured_max"}]}``.
    """
    result = None
    if log_with_sensors is not None:
        fit_log, _ = _as_log(log_with_sensors)
        rig_obj, rig_name = _as_rig(rig, fit_log)
        result = identify(fit_log, rig_obj, what=what, velocity=velocity, valve_source=valve_source,
                          **identify_options)
        if params_file is None:
            raise IdentificationError("params_file: where to write the identified rig file")
        base = rig if isinstance(rig, (str, os.PathLike)) else (fit_log.metadata.get("rig") or rig_obj.name)
        write_params(result, base, params_file)
    elif params_file is None or not Path(params_file).is_file():
        raise IdentificationError("without a sensors log, params_file must be an existing rig file")
    after_rig = load_rig(params_file)
    held = held_out_log_or_same
    if isinstance(held, (Log, str, os.PathLike)):
        held = [held]
    rows = []
    for item in held:
        h_log, h_name = _as_log(item)
        before_rig = _as_rig(rig, h_log)[0]
        before = _observer_errors(h_log, before_rig, velocity, initial_pressure, settle, observers, valve_source)
        after = _observer_errors(h_log, after_rig, velocity, initial_pressure, settle, observers, valve_source)
        row: dict[str, Any] = {"log": h_name, "before": before, "after": after}
        for ref in ("truth", "measured"):
            if ref in before:
                row[f"improvement_{ref}_max"] = before[ref]["max_error"] - after[ref]["max_error"]
                row[f"improvement_{ref}_rms"] = before[ref]["rms_error"] - after[ref]["rms_error"]
        rows.append(row)
    return {"identified": result.to_dict() if result else None, "params_file": os.fspath(params_file),
            "values": {k: v for k, v in (result.rig_overrides() if result else {}).items()},
            "held_out": rows}


def catalyst_model_error_before_after(log_for_fit: Log | str | os.PathLike | None,
                                      held_out: Log | str | os.PathLike | Sequence[Log | str | os.PathLike],
                                      rig=None, params_file: str | os.PathLike | None = None, *,
                                      what: Iterable[str] | str | None = ("catalyst_area",),
                                      **identify_options: Any) -> dict[str, Any]:
    """The catalyst-fed volume model's pressure error with the nominal rig and with identified A_cat / k_cat.

    The model (:func:`simulate_catalyst_volume`, started at the first measured
    sample, the transducer filter applied) is run over each held-out log
    end to end; NRMSE = RMS(model - measured) / (max - min of measured), and the
    max error [Pa], over the whole log and over the windows around the inlet
    openings (the rise, where A_cat acts).
    """
    result = None
    if log_for_fit is not None:
        fit_log, _ = _as_log(log_for_fit)
        rig_obj, _ = _as_rig(rig, fit_log)
        result = identify(fit_log, rig_obj, what=what, **identify_options)
        base = rig if isinstance(rig, (str, os.PathLike)) else (fit_log.metadata.get("rig") or rig_obj.name)
        if params_file is None:
            raise IdentificationError("params_file: where to write the identified rig file")
        write_params(result, base, params_file)
    elif params_file is None or not Path(params_file).is_file():
        raise IdentificationError("without a log to fit, params_file must be an existing rig file")
    after_rig = load_rig(params_file)
    if isinstance(held_out, (Log, str, os.PathLike)):
        held_out = [held_out]
    rows = []
    for item in held_out:
        h_log, h_name = _as_log(item)
        before_rig = _as_rig(rig, h_log)[0]
        row: dict[str, Any] = {"log": h_name}
        for label, r in (("before", before_rig), ("after", after_rig)):
            warn: list[str] = []
            d = _volume_data(h_log, r, os.fspath(h_log.metadata.get("rig", "")), None, warn)
            model = sensor_filter(simulate_catalyst_volume(d, r), d.dt, d.cutoff)
            err = model - d.measured
            span = float(np.ptp(d.measured)) or 1.0
            windows = _activity_windows(d, 0.05, 0.3, 0.06)
            w_err = np.concatenate([(sensor_filter(simulate_catalyst_volume(d, r, w), d.dt, d.cutoff)
                                     - d.measured[w]) for w in windows]) if windows else np.zeros(1)
            row[label] = {"nrmse": float(np.sqrt(np.mean(err ** 2)) / span), "max_error": float(np.max(np.abs(err))),
                          "windows_nrmse": float(np.sqrt(np.mean(w_err ** 2)) / span),
                          "windows_max_error": float(np.max(np.abs(w_err))), "model": d.kind}
        rows.append(row)
    return {"identified": result.to_dict() if result else None, "params_file": os.fspath(params_file),
            "values": result.rig_overrides() if result else {}, "held_out": rows}


# --------------------------------------------------------------------------------------------
# The numbers of docs/IDENTIFICATION.md
# --------------------------------------------------------------------------------------------

#: (fit log, items, held-out logs, evaluation) of :func:`shipped_datasets_before_after`.
SHIPPED_PLAN: dict[str, dict[str, Any]] = {
    "pneumatic_observer": {
        "fit": "pneu_sine_2hz_sensors", "what": ("discharge_coefficient", "friction"), "evaluate": "observer",
        "held_out": ["pneu_sine_0p25hz_sensors", "pneu_sine_0p5hz_sensors", "pneu_sine_2hz_sensors",
                     "pneu_sine_2hz_disturbance_sensors", "pneu_sine_2p5hz_sensors", "pneu_sine_3hz_sensors",
                     "pneu_square_0p5hz_sensors", "pneu_square_1hz_sensors", "pneu_sine_0p25hz_observer",
                     "pneu_sine_0p5hz_observer", "pneu_sine_2p5hz_observer", "pneu_square_0p5hz_observer",
                     "pneu_sweep_observer"]},
    "chemofluidic_observer": {
        "fit": "chemo_sine_1hz_sensors", "what": ("discharge_coefficient", "friction"), "evaluate": "observer",
        "held_out": ["chemo_sine_0p5hz_sensors", "chemo_sine_1hz_sensors", "chemo_sine_2hz_sensors",
                     "chemo_square_0p5hz_sensors", "chemo_sine_0p5hz_observer", "chemo_sine_1hz_observer",
                     "chemo_sine_2hz_observer", "chemo_square_0p5hz_observer"]},
    "pneumatic_pairs": {
        "pairs": [("pneu_sine_0p25hz_sensors", ["pneu_sine_0p25hz_observer"]),
                  ("pneu_sine_0p5hz_sensors", ["pneu_sine_0p5hz_observer"]),
                  ("pneu_sine_2p5hz_sensors", ["pneu_sine_2p5hz_observer"]),
                  ("pneu_square_0p5hz_sensors", ["pneu_square_0p5hz_observer"])],
        "what": ("discharge_coefficient",), "evaluate": "observer"},
    "chemofluidic_pairs": {
        "pairs": [("chemo_sine_0p5hz_sensors", ["chemo_sine_0p5hz_observer"]),
                  ("chemo_sine_1hz_sensors", ["chemo_sine_1hz_observer"]),
                  ("chemo_sine_2hz_sensors", ["chemo_sine_2hz_observer"]),
                  ("chemo_square_0p5hz_sensors", ["chemo_square_0p5hz_observer"])],
        "what": ("discharge_coefficient",), "evaluate": "observer"},
    "vessel_catalyst": {
        "fit": "ch2_vessel_open_3s", "what": ("catalyst_area",), "evaluate": "catalyst",
        "held_out": ["ch2_vessel_open_1s", "ch2_vessel_open_2s", "ch2_vessel_open_3s", "ch2_vessel_open_4s",
                     "ch2_vessel_open_5s", "ch2_vessel_cyclic_1s"]},
    "cylinder_catalyst": {
        "fit": "ch2_cyl_4in_pulses", "what": ("catalyst_area", "catalyst_temperature"), "evaluate": "catalyst",
        "held_out": ["ch2_cyl_1in_pulses", "ch2_cyl_1in_exhaust", "ch2_cyl_4in_pulses", "ch2_cyl_4in_exhaust",
                     "ch2_cyl_variable_stroke"]},
    "reservoir_catalyst": {
        "fit": "chemo_sine_1hz_sensors", "what": ("discharge_coefficient", "catalyst_area", "catalyst_temperature"),
        "evaluate": "catalyst",
        "held_out": ["chemo_sine_0p5hz_sensors", "chemo_sine_1hz_sensors", "chemo_sine_2hz_sensors",
                     "chemo_square_0p5hz_sensors"]},
}


def shipped_datasets_before_after(datasets_dir: str | os.PathLike = "datasets",
                                  out_dir: str | os.PathLike = "identified", *,
                                  plan: Mapping[str, Mapping[str, Any]] | None = None,
                                  velocity: str = "auto") -> dict[str, Any]:
    """Run :data:`SHIPPED_PLAN`: identify on shipped logs, write ``out_dir/<case>[_<fit>].toml``, evaluate held-out logs.

    A case has one ``fit`` log and its ``held_out`` logs, or ``pairs`` of
    (sensors log to fit, logs to evaluate): the sensors/observer pairs of the
    same experiment.  Observer cases report the energy observer (and, for the
    pneumatic single-fit case, the force-error observer) from atmospheric
    pressure, before (nominal rig) and after (the file); catalyst cases the
    catalyst-fed volume model's NRMSE and max error.
    Returns {case: {"fits": [{"fit", "values", "params_file", "warnings", "held_out": rows}]}}.
    """
    directory = Path(datasets_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {}
    for case, spec in (plan or SHIPPED_PLAN).items():
        pairs = spec.get("pairs") or [(spec["fit"], spec["held_out"])]
        fits = []
        for fit_name, held_names in pairs:
            fit_path = directory / f"{fit_name}.mcap"
            held = [directory / f"{name}.mcap" for name in held_names]
            params_file = out / (f"{case}.toml" if "pairs" not in spec else f"{case}_{fit_name}.toml")
            if spec["evaluate"] == "observer":
                observers = ("energy", "force_error") if case == "pneumatic_observer" else ("energy",)
                res = observer_error_before_after(fit_path, held, None, params_file, what=spec["what"],
                                                  velocity=velocity, observers=observers)
            else:
                res = catalyst_model_error_before_after(fit_path, held, None, params_file, what=spec["what"])
            identified = res["identified"] or {}
            fits.append({"fit": fit_name, "what": list(spec["what"]), "params_file": str(params_file),
                         "values": {k: {"value": v["value"], "std": v["std"], "nominal": v["nominal"]}
                                    for k, v in identified.get("parameters", {}).items()},
                         "warnings": identified.get("warnings", []), "held_out": res["held_out"]})
        report[case] = {"fits": fits}
    return report
