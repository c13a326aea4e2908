"""The rig override TOML written from an identification (``write_params``, ``identify_to_file``)."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from pipeline.log import Log
from pipeline.physics.params import PneumaticRig, load_rig, rig_names

from .results import IdentificationError, IdentificationResult
from .inputs import _as_log
from .fit import identify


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
