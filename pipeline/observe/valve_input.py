"""The realised valve opening as an observer input (``valve_source="identified"``; issue 13 item 4).

The dissertation's observers integrate the commanded area with one average C_d (Ch. III sec. 6: "the
mass flow rate calculations are based on the average discharge coefficient ... at small valve openings
... much lower").  What is known on the rig is fed instead:

- the **opening**: the measured spool position where the log has it (``spool_position``, which carries
  the spool loop's lag and the 100 Hz dither as they happened); otherwise the spool command
  (``spool_command``, dither included) through the identified spool loop (2nd order, omega_n and zeta;
  or a first-order lag); otherwise the commanded ``valve_area`` through the same loop (no dither: it is
  not in that channel);
- the **discharge coefficient of that opening**: C_d(A) = C_peak (1 - exp(-|A| / A_c)), identified by
  ``identify --valve-model`` (:mod:`pipeline.replay.identify_valve`); on the Ch. IV rig
  C_d(A) = C_peak (1 - d exp(-|A| / A_c)) with the depth d free and a series tube area A_t (the text's
  "frictional losses ... due to the connecting tubes", Ch. IV sec. 6), identified by
  :mod:`pipeline.replay.identify_valve_chemo`.

Every observer takes the signed area and applies the rig's C_nom, so the area handed over is
A_obs = C_d(A) A / C_nom (:func:`observer_valve_area`).  The model is a small TOML file
(``[valve_model]``, :func:`read_valve_model`); :func:`packaged_valve_model` is the one identified from
the shipped Ch. III runs, used when no file is given and the log's rig is that rig.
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

from pipeline.errors import BadInputError
from pipeline.physics.valve import area_to_spool, spool_to_area

__all__ = ["spool_positions_to_area", "ValveModel", "discharge_coefficient_of_opening", "observer_valve_area",
           "lagged_spool", "second_order_spool",
           "read_valve_model", "packaged_valve_model_path", "resolve_valve_model", "realised_valve_area"]

#: Rigs with a valve model identified from the shipped runs (package data next to this module).
_PACKAGED = {"festo_slt20": "valve_model_festo_slt20.toml", "ch4_centralized": "valve_model_ch4_centralized.toml"}


@njit(cache=True)
def _spool_areas(spool, valve):
    out = np.empty(spool.size)
    for k in range(spool.size):
        out[k] = spool_to_area(spool[k], valve)
    return out


def spool_positions_to_area(spool_position: np.ndarray, valve) -> np.ndarray:
    """Signed geometric valve area [m^2] of each spool position [m] (:func:`physics.valve.spool_to_area`)."""
    return _spool_areas(np.ascontiguousarray(spool_position, dtype=float), valve)


@dataclass(frozen=True)
class ValveModel:
    """Identified valve: C_peak and A_c as a fraction of the full area (0: constant C_d); the spool loop.

    Spool: 2nd order ``spool_bandwidth_hz`` / ``spool_damping`` when the bandwidth is > 0, else a
    first-order lag ``spool_lag`` [s] (0: the command is the spool).
    """

    spool_lag: float
    cd_peak: float
    falloff_fraction: float
    source: str = ""
    spool_bandwidth_hz: float = 0.0
    spool_damping: float = 0.0
    #: depth d of the fall-off, C_d(A) = C_peak (1 - d exp(-|A| / A_c)): 1 = the Ch. III law (C_d(0) = 0); the
    #: Ch. IV fit (:mod:`pipeline.replay.identify_valve_chemo`) leaves it free
    cd_drop: float = 1.0
    #: series tube area A_t as a fraction of the valve's full area (0: none): A_eff = e A_t / sqrt(e^2 + A_t^2)
    tube_fraction: float = 0.0

    def spool(self, command: np.ndarray, sample_time: float) -> np.ndarray:
        """The spool position this model gives for ``command`` (module docstring)."""
        if self.spool_bandwidth_hz > 0.0:
            return second_order_spool(command, self.spool_bandwidth_hz, self.spool_damping, sample_time)
        return lagged_spool(command, self.spool_lag, sample_time)

    def describe_spool(self) -> str:
        if self.spool_bandwidth_hz > 0.0:
            return f"2nd-order spool loop {self.spool_bandwidth_hz:.4g} Hz, damping {self.spool_damping:.3g}"
        return f"first-order lag {1e3 * self.spool_lag:.3g} ms"


def discharge_coefficient_of_opening(area, cd_peak: float, falloff_area: float, drop: float = 1.0) -> np.ndarray:
    """C_d(A) = C_peak (1 - d exp(-|A| / A_c)), d = ``drop`` (1: C_d(0) = 0); C_peak where ``falloff_area`` is 0."""
    a = np.abs(np.asarray(area, dtype=float))
    if falloff_area <= 0.0:
        return np.full(a.shape, float(cd_peak))
    if drop == 1.0:
        return cd_peak * -np.expm1(-a / falloff_area)
    return cd_peak * (1.0 - drop * np.exp(-a / falloff_area))


def observer_valve_area(realised_area, rig: Any, model: ValveModel) -> np.ndarray:
    """The area to feed an observer that applies the rig's C_nom: C_d(A) A / C_nom (module docstring).

    With a series tube (``model.tube_fraction`` > 0) the effective area e = C_d(A) |A| is combined with the
    tube's A_t as two orifices in series (the rule of Ch. II eq. 7): e A_t / sqrt(e^2 + A_t^2).
    """
    a = np.asarray(realised_area, dtype=float)
    cd = discharge_coefficient_of_opening(a, model.cd_peak, model.falloff_fraction * rig.valve.max_area, model.cd_drop)
    effective = cd * a
    if model.tube_fraction > 0.0:
        tube = model.tube_fraction * rig.valve.max_area
        effective = effective * tube / np.sqrt(effective * effective + tube * tube)
    return effective / rig.valve.discharge_coefficient


def lagged_spool(command, tau: float, sample_time: float, initial: float | None = None) -> np.ndarray:
    """The spool position of a first-order lag ``tau`` driven by ``command`` (zero-order hold, exact)."""
    from scipy.signal import lfilter

    u = np.asarray(command, dtype=float)
    if tau <= 0.0 or u.size == 0:
        return u.copy()
    a = math.exp(-sample_time / tau)
    s0 = float(u[0] if initial is None else initial)
    # s[k+1] = a s[k] + (1 - a) u[k]
    out, _ = lfilter([0.0, 1.0 - a], [1.0, -a], u, zi=[a * s0])
    out[0] = s0
    return out


def second_order_spool(command, bandwidth_hz: float, damping: float, sample_time: float,
                       initial: float | None = None) -> np.ndarray:
    """The spool of a 2nd-order loop w^2 / (s^2 + 2 zeta w s + w^2) driven by ``command`` (zero-order hold, exact).

    Starts at rest at ``initial`` (default: the first command).
    """
    from scipy.signal import cont2discrete, lfilter, lfiltic

    u = np.asarray(command, dtype=float)
    if u.size == 0:
        return u.copy()
    w = 2.0 * math.pi * bandwidth_hz
    num, den, _ = cont2discrete(([w * w], [1.0, 2.0 * damping * w, w * w]), sample_time, method="zoh")
    b, a = np.ravel(num), np.ravel(den)
    s0 = float(u[0] if initial is None else initial)
    # rest at s0 with the command at s0 before the log: past outputs and inputs all s0
    zi = lfiltic(b, a, [s0, s0], [s0, s0])
    out, _ = lfilter(b, a, u, zi=zi)
    return out


def _number(table: dict, key: str, path: Path, default: float | None = None) -> float:
    entry = table.get(key)
    if entry is None and default is not None:
        return default
    value = entry.get("value") if isinstance(entry, dict) else entry
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise BadInputError(f"{path}: valve_model.{key} must be a finite number, got {value!r}")
    return float(value)


def read_valve_model(path: str | os.PathLike) -> ValveModel:
    """The :class:`ValveModel` of a file written by ``identify --valve-model`` (``[valve_model]`` table)."""
    p = Path(path)
    try:
        table = tomllib.loads(p.read_text(encoding="utf-8"))["valve_model"]
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError) as exc:
        raise BadInputError(f"{p}: not a valve-model file (needs a [valve_model] table: {exc})") from exc
    lag, peak, frac = (_number(table, k, p) for k in ("spool_lag", "cd_peak", "falloff_fraction"))
    bandwidth, damping = (_number(table, k, p, 0.0) for k in ("spool_bandwidth_hz", "spool_damping"))
    drop, tube = _number(table, "cd_drop", p, 1.0), _number(table, "tube_fraction", p, 0.0)
    if lag < 0.0 or not 0.0 < peak <= 2.0 or frac < 0.0 or bandwidth < 0.0 or damping < 0.0 \
            or (bandwidth > 0.0 and damping <= 0.0) or not 0.0 <= drop <= 1.0 or tube < 0.0:
        raise BadInputError(f"{p}: valve_model needs spool_lag >= 0 s, 0 < cd_peak <= 2, falloff_fraction >= 0, "
                            f"spool_bandwidth_hz >= 0 and spool_damping > 0 with it, 0 <= cd_drop <= 1, "
                            f"tube_fraction >= 0; got {lag}, {peak}, {frac}, {bandwidth}, {damping}, {drop}, {tube}")
    return ValveModel(lag, peak, frac, source=str(p), spool_bandwidth_hz=bandwidth, spool_damping=damping,
                      cd_drop=drop, tube_fraction=tube)


def packaged_valve_model_path(rig_name: str) -> Path | None:
    """The packaged valve-model file of ``rig_name`` (identified from the shipped runs), or None."""
    name = _PACKAGED.get(str(rig_name))
    return Path(__file__).with_name(name) if name else None


def resolve_valve_model(model: ValveModel | str | os.PathLike | None, rig: Any) -> ValveModel | str:
    """``model`` as a ValveModel: itself, read from a file, or (None) the rig's packaged one; else a reason."""
    if isinstance(model, ValveModel):
        return model
    if model is not None:
        return read_valve_model(model)
    path = packaged_valve_model_path(getattr(rig, "name", ""))
    if path is None:
        return (f"valve_source='identified' needs a valve model for rig {getattr(rig, 'name', '?')!r}: "
                "identify one with `identify LOG --valve-model -o FILE` and pass --valve-model FILE")
    return dataclasses.replace(read_valve_model(path), source=f"packaged {path.name}")


def realised_valve_area(log: Any, rig: Any, model: ValveModel, filled: Any) -> tuple[np.ndarray, str] | str:
    """(observer area, source) of ``log`` through ``model`` (module docstring), or the reason it cannot be made.

    ``filled(name)`` returns a channel with its gaps held, or None (``observe.offline._filled``).
    """
    how = f"identified valve model ({model.source or 'given'})"
    spool = filled("spool_position")
    if spool is not None:
        area, what = spool_positions_to_area(spool, rig.valve), "spool_to_area(spool_position)"
    else:
        dt = float(np.median(np.diff(log.time))) if log.time.size > 1 else 0.0
        command = filled("spool_command")
        what = "spool_command"
        if command is None:
            commanded = filled("valve_area")
            if commanded is None:
                return "valve_source='identified' needs spool_position, spool_command or valve_area in the log"
            command = np.array([area_to_spool(float(a), rig.valve) for a in commanded])
            what = "area_to_spool(valve_area) (no dither: not in that channel)"
        command = np.clip(command, -rig.valve.max_spool, rig.valve.max_spool)
        area = spool_positions_to_area(model.spool(command, dt), rig.valve)
        what = f"spool_to_area({model.describe_spool()} of {what})"
    drop = "" if model.cd_drop == 1.0 else f"{model.cd_drop:.4g} "
    cd = f"C_d(A) = {model.cd_peak:.4g} (1 - {drop}exp(-|A| / {model.falloff_fraction:.4g} A_max))"
    if model.tube_fraction > 0.0:
        cd += f" in series with a tube of {model.tube_fraction:.4g} A_max"
    return observer_valve_area(area, rig, model), f"{what}, {cd} / C_nom; {how}"
