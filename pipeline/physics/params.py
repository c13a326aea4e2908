"""Rig parameter sets: numba-friendly NamedTuples loaded from TOML files in ``rigs/``.

Every value in a rig file is a quantity string with its unit (``"20 mm"``,
``"620 kPa gauge"``, ``"725.1 cal/(kg*K)"``), or a table ``{ value = "...",
source = "..." }`` saying where it comes from.  Dimensionless values may be
bare numbers (``0.78``) or strings (``"0.78"``).  Pressures written with the
suffix ``gauge`` are made absolute by adding the file's ``atmospheric_pressure``
(``absolute``/``abs`` may be written for clarity).  pint converts everything to
SI once, here at the edge; the NamedTuples hold plain floats in SI units, so
the same object can be passed into ``numba.njit`` kernels (observers, emulator
plants).

File layout (keys are the NamedTuple field names)::

    kind = "pneumatic"            # or "chemofluidic"
    description = "..."
    atmospheric_pressure = "101.325 kPa"
    supply_pressure = "620 kPa gauge"           # pneumatic
    volume = "300 cm^3"                         # chemofluidic
    exhaust_max_area = "2 mm^2"                 # chemofluidic
    [gas]        gas_constant, gamma, temperature                   (pneumatic)
    [propellant] every field of PropellantParameters                (chemofluidic)
    [products]   gas_constant, gamma, temperature and the other fields of
                 ProductGasParameters except the two derived ones  (chemofluidic)
    [cylinder]   stroke, dead_volume_a, dead_volume_b and either
                 (bore, rod_diameter) or (area_a, area_b[, rod_area])
    [load]       mass, viscous_friction, coulomb_friction
    [valve]      discharge_coefficient, max_area, max_spool, overlap, bandwidth

An override file names another rig with ``base = "festo_slt20"`` (a packaged
rig name, or a path relative to the override file) and restates only the
values it changes; the identification stage writes such files.

Derived, not input: ``ProductGasParameters.saturated_liquid_enthalpy`` and
``vaporisation_enthalpy`` are evaluated with CoolProp at the exhaust
temperature when the rig is built, so njit code gets plain floats.  The
critical pressure ratio (Table 2-1's P_cr = 0.541) is never stored: it follows
from gamma (:func:`pipeline.physics.orifice.critical_pressure_ratio`).

Every problem with a file (missing or unknown key, unparsable quantity, wrong
dimension, physically impossible value, missing base) raises
:class:`pipeline.errors.ParameterError` whose message starts with the file and
the key; the exception also carries ``.path`` and ``.key``.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from pipeline.errors import ParameterError


class GasProperties(NamedTuple):
    """Working gas: air for the pneumatic rig, H2O2 products for chemofluidic ones."""

    gas_constant: float  # R [J/(kg K)]
    gamma: float  # ratio of specific heats
    temperature: float  # nominal gas (supply) temperature used by the models [K]


class CylinderGeometry(NamedTuple):
    """Double-acting cylinder; x = 0 is the end where chamber A is smallest.

    V_a = dead_volume_a + area_a * x and V_b = dead_volume_b + area_b * (stroke - x)
    (Ch. II eqs. 49, 50 with dead volumes added).
    """

    area_a: float  # piston area on side A [m^2]
    area_b: float  # annulus area on side B [m^2]
    rod_area: float  # A_r [m^2]
    stroke: float  # L [m]
    dead_volume_a: float  # [m^3]
    dead_volume_b: float  # [m^3]


class LoadParameters(NamedTuple):
    """Piston-rod-load assembly, Ch. III eq. (1)."""

    mass: float  # M [kg]
    viscous_friction: float  # B [N s/m]
    coulomb_friction: float  # F_c [N]


class ValveParameters(NamedTuple):
    """Proportional 4-way valve: signed orifice area as a function of spool position.

    area(s) = max_area * clip((|s| - overlap) / (max_spool - overlap), 0, 1) * sign(s).
    """

    discharge_coefficient: float  # C_e, average over the opening
    max_area: float  # geometric orifice area at full opening, per flow path [m^2]
    max_spool: float  # spool displacement at full opening [m]
    overlap: float  # spool overlap (dead band) [m]
    bandwidth: float  # closed-loop spool bandwidth [Hz] (Ch. IV: 25 Hz)


class PneumaticRig(NamedTuple):
    """Ch. III pneumatic servo axis (Festo)."""

    name: str
    atmospheric_pressure: float  # [Pa]
    supply_pressure: float  # [Pa absolute]
    gas: GasProperties
    cylinder: CylinderGeometry
    load: LoadParameters
    valve: ValveParameters


class PropellantParameters(NamedTuple):
    """Liquid H2O2 supply, inlet valve and catalyst pack (Ch. II sec. 3.1 to 3.2, Table 2-1)."""

    mass_fraction_h2o2: float  # peroxide concentration (0.70)
    density: float  # rho [kg/m^3]
    specific_heat: float  # C_p of the liquid [J/(kg K)]
    inlet_temperature: float  # T_in [K]
    tank_pressure: float  # P_1, blow-down tank [Pa absolute]
    inlet_discharge_coefficient: float  # C_d of the inlet valve
    inlet_area: float  # A_0 [m^2]
    catalyst_area: float  # A_cat, effective area of the catalyst bed [m^2]
    catalyst_discharge_coefficient: float  # C_d inside C_2 = C_d sqrt(2 rho)
    pre_exponential_factor: float  # K_o [1/s]
    activation_energy: float  # E_a [J/mol]
    catalyst_temperature: float  # T put into eq. (23) [K]
    catalyst_heat_loss: float  # k_cat, fraction of Q_D lost through the walls
    transport_delay: float  # valve to catalyst bed [s] (Ch. IV: 15 ms)


class ProductGasParameters(NamedTuple):
    """Hot products (steam + O2): Ch. II eqs. (43), (52), Table 2-1.

    The last two fields were added for the loader (derived with CoolProp at
    ``exhaust_temperature``, so njit code can evaluate eq. 43 without CoolProp).
    They default to NaN so that a hand-built tuple that forgets them poisons
    every result instead of silently using a wrong enthalpy.

    Heat loss, eq. (44): Q = (k_ch A / l)(T_high - T_atm) with T_high held
    constant (text).  Table 2-1's "K_ch = 0.1" has no unit and eq. (44) needs
    A/l as well; the rigs read it as the lumped conductance k_ch A/l = 0.1 W/K
    (``chamber_heat_loss``) and take T_high - T_atm = T_ex - 293.15 K = 146.85 K
    (``wall_temperature_difference``), so Q = 14.7 W per gas volume:
    -16 kPa/s in the 300 cm3 vessel, -83 kPa/s in 58 cm3, -331 kPa/s in 14.5 cm3
    (with gamma = 1.327).  Being constant, it does not stop when the gas has
    cooled; a caller simulating long idle spans should switch it off once the
    chamber is back near ambient (e.g. P <= P_atm).
    """

    gas: GasProperties  # R_m, gamma, temperature of the gas at the valves
    oxygen_specific_heat: float  # (c_p)_O2 [J/(kg K)]
    exhaust_temperature: float  # T_ex [K]
    dryness_fraction: float  # x of the exhausted steam (0.35)
    exhaust_discharge_coefficient: float  # C_e of the exhaust / 4-way valve
    chamber_heat_loss: float  # k_ch A / l [W/K] of eq. (44)
    wall_temperature_difference: float  # T_high - T_atm of eq. (44), held constant [K]
    saturated_liquid_enthalpy: float = math.nan  # h_f at T_ex [J/kg] (derived, CoolProp)
    vaporisation_enthalpy: float = math.nan  # h_fg at T_ex [J/kg] (derived, CoolProp)


class ChemofluidicRig(NamedTuple):
    """Ch. II validation rigs and the Ch. IV centralized servo axis.

    ``volume`` is the fixed volume of the vessel or reservoir (Ch. II 300 cm3
    vessel, Ch. IV 75 cm3 reservoir; for ``ch2_cylinder`` the 58 cm3 chamber
    at full stroke).  Rigs without a cylinder still carry one (the
    held-position Ch. II cylinder), used only where a stage needs it.
    """

    name: str
    atmospheric_pressure: float  # [Pa]
    volume: float  # fixed vessel / reservoir volume [m^3]
    propellant: PropellantParameters
    products: ProductGasParameters
    cylinder: CylinderGeometry
    load: LoadParameters
    valve: ValveParameters
    exhaust_max_area: float  # exhaust valve area when fully open (Ch. II) [m^2]


# --------------------------------------------------------------------------- schema

#: Where the packaged rig files live.
RIGS_DIRECTORY = Path(__file__).with_name("rigs")


@dataclass(frozen=True)
class _Spec:
    unit: str  # SI unit the value is converted to ("" = dimensionless)
    check: str  # name of the value check, see _CHECKS
    required: bool = True


_POS, _NONNEG = "positive", "non-negative"
_CD = "coefficient"  # 0 < v <= 1
_FRAC = "fraction"  # 0 <= v <= 1
_LOSS = "loss"  # 0 <= v < 1
_GAMMA = "gamma"  # 1 < v <= 5/3

_CYLINDER = {
    "stroke": _Spec("m", _POS),
    "dead_volume_a": _Spec("m**3", _POS),
    "dead_volume_b": _Spec("m**3", _POS),
    "bore": _Spec("m", _POS, False),
    "rod_diameter": _Spec("m", _NONNEG, False),
    "area_a": _Spec("m**2", _POS, False),
    "area_b": _Spec("m**2", _POS, False),
    "rod_area": _Spec("m**2", _NONNEG, False),
}
_LOAD = {
    "mass": _Spec("kg", _POS),
    "viscous_friction": _Spec("N*s/m", _NONNEG),
    "coulomb_friction": _Spec("N", _NONNEG),
}
_VALVE = {
    "discharge_coefficient": _Spec("", _CD),
    "max_area": _Spec("m**2", _POS),
    "max_spool": _Spec("m", _POS),
    "overlap": _Spec("m", _NONNEG),
    "bandwidth": _Spec("Hz", _POS),
}
_GAS = {
    "gas_constant": _Spec("J/(kg*K)", _POS),
    "gamma": _Spec("", _GAMMA),
    "temperature": _Spec("K", _POS),
}
_PROPELLANT = {
    "mass_fraction_h2o2": _Spec("", _CD),
    "density": _Spec("kg/m**3", _POS),
    "specific_heat": _Spec("J/(kg*K)", _POS),
    "inlet_temperature": _Spec("K", _POS),
    "tank_pressure": _Spec("Pa", _POS),
    "inlet_discharge_coefficient": _Spec("", _CD),
    "inlet_area": _Spec("m**2", _POS),
    "catalyst_area": _Spec("m**2", _POS),
    "catalyst_discharge_coefficient": _Spec("", _CD),
    "pre_exponential_factor": _Spec("1/s", _POS),
    "activation_energy": _Spec("J/mol", _POS),
    "catalyst_temperature": _Spec("K", _POS),
    "catalyst_heat_loss": _Spec("", _LOSS),
    "transport_delay": _Spec("s", _NONNEG),
}
_PRODUCTS = {
    **_GAS,
    "oxygen_specific_heat": _Spec("J/(kg*K)", _POS),
    "exhaust_temperature": _Spec("K", _POS),
    "dryness_fraction": _Spec("", _FRAC),
    "exhaust_discharge_coefficient": _Spec("", _CD),
    "chamber_heat_loss": _Spec("W/K", _NONNEG),
    "wall_temperature_difference": _Spec("K", _NONNEG),
}

#: section -> key -> spec; section "" is the top level of the file.
_SCHEMAS: dict[str, dict[str, dict[str, _Spec]]] = {
    "pneumatic": {
        "": {"atmospheric_pressure": _Spec("Pa", _POS), "supply_pressure": _Spec("Pa", _POS)},
        "gas": _GAS,
        "cylinder": _CYLINDER,
        "load": _LOAD,
        "valve": _VALVE,
    },
    "chemofluidic": {
        "": {"atmospheric_pressure": _Spec("Pa", _POS), "volume": _Spec("m**3", _POS),
             "exhaust_max_area": _Spec("m**2", _POS)},
        "propellant": _PROPELLANT,
        "products": _PRODUCTS,
        "cylinder": _CYLINDER,
        "load": _LOAD,
        "valve": _VALVE,
    },
}
_BY_DIAMETER = ("bore", "rod_diameter")
_BY_AREA = ("area_a", "area_b", "rod_area")
_META_KEYS = {"kind", "name", "description", "base"}
_PRESSURE_KEYS = {("", "supply_pressure"), ("propellant", "tank_pressure")}
_TEMPERATURE_DIFFERENCE_KEYS = {("products", "wall_temperature_difference")}
# CoolProp's saturation table for water (triple point to critical point).
_WATER_TRIPLE_K, _WATER_CRITICAL_K = 273.16, 647.096


def _check_value(check: str, value: float) -> str | None:
    """The reason ``value`` is impossible for ``check``, or None."""
    if not math.isfinite(value):
        return f"must be finite, got {value}"
    if check == _POS and not value > 0.0:
        return f"must be positive, got {value:g}"
    if check == _NONNEG and not value >= 0.0:
        return f"must not be negative, got {value:g}"
    if check == _CD and not 0.0 < value <= 1.0:
        return f"must be in (0, 1], got {value:g}"
    if check == _FRAC and not 0.0 <= value <= 1.0:
        return f"must be in [0, 1], got {value:g}"
    if check == _LOSS and not 0.0 <= value < 1.0:
        return f"must be in [0, 1), got {value:g}"
    if check == _GAMMA and not 1.0 < value <= 5.0 / 3.0:
        return f"must be in (1, 5/3], got {value:g}"
    return None


def _error(path: Path | str, key: str, problem: str) -> ParameterError:
    err = ParameterError(f"{path}: {key}: {problem}")
    err.path = str(path)  # type: ignore[attr-defined]
    err.key = key  # type: ignore[attr-defined]
    return err


def _dotted(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


# --------------------------------------------------------------------------- units (pint at the edge)

_UREG = None
_NUMBER_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
_SUFFIX = re.compile(r"\s+(gauge|absolute|abs)\s*$", re.IGNORECASE)


def _ureg():
    global _UREG
    if _UREG is None:
        import pint

        _UREG = pint.UnitRegistry()
    return _UREG


def _to_si(text: str, unit: str, *, difference: bool) -> float:
    """Convert a quantity string to ``unit``; raises ValueError with a readable reason."""
    import pint

    ureg = _ureg()
    match = _NUMBER_UNIT.match(text)
    try:
        if match:
            # number and unit apart, so offset units ("20 degC") parse as a temperature
            quantity = ureg.Quantity(float(match.group(1)), match.group(2) or "dimensionless")
        else:
            quantity = ureg.Quantity(text)
    except (pint.errors.PintError, AttributeError, TypeError, ValueError, SyntaxError) as exc:
        raise ValueError(f"cannot parse quantity {text!r} ({exc})") from None
    target = unit or "dimensionless"
    try:
        if difference and ureg.Quantity(0.0, quantity.units).to(target).magnitude != 0.0:
            # an offset unit (degC, degF) would turn a difference into an absolute temperature
            raise ValueError(f"{text!r} is a temperature difference: write K or delta_degC, not an offset unit")
        return float(quantity.to(target).magnitude)
    except pint.errors.DimensionalityError:
        wanted = "dimensionless" if not unit else f"a quantity in {unit}"
        raise ValueError(f"{text!r} has the wrong dimension, expected {wanted}") from None


# --------------------------------------------------------------------------- reading files


@dataclass(frozen=True)
class _Entry:
    raw: Any  # str or number from the file
    source: str
    path: Path  # the file that set this value


def _resolve(name_or_path: str | os.PathLike, relative_to: Path | None = None) -> Path:
    text = os.fspath(name_or_path)
    looks_like_path = text.endswith(".toml") or os.sep in text or "/" in text
    if looks_like_path:
        candidate = Path(text)
        if not candidate.is_absolute() and relative_to is not None:
            candidate = relative_to / candidate
        return candidate
    if relative_to is not None and (relative_to / f"{text}.toml").is_file():
        return relative_to / f"{text}.toml"
    return RIGS_DIRECTORY / f"{text}.toml"


def rig_names() -> list[str]:
    """Names of the packaged rigs (files in ``physics/rigs/``)."""
    return sorted(p.stem for p in RIGS_DIRECTORY.glob("*.toml"))


def _read_toml(path: Path, key_for_missing: str) -> dict[str, Any]:
    if not path.is_file():
        known = ", ".join(rig_names())
        raise _error(path, key_for_missing, f"rig file not found (packaged rigs: {known})")
    try:
        with path.open("rb") as handle:
            return tomllib.load(handle)
    except tomllib.TOMLDecodeError as exc:
        raise _error(path, "(syntax)", f"not valid TOML: {exc}") from None
    except OSError as exc:
        raise _error(path, "(file)", f"cannot read: {exc}") from None


def _flatten(document: dict[str, Any], path: Path) -> tuple[dict[str, Any], dict[tuple[str, str], _Entry]]:
    """Split a TOML document into meta keys and {(section, key): entry}."""
    meta: dict[str, Any] = {}
    entries: dict[tuple[str, str], _Entry] = {}

    def entry(section: str, key: str, value: Any) -> _Entry:
        where = _dotted(section, key)
        if isinstance(value, dict):
            extra = set(value) - {"value", "source"}
            if extra:
                raise _error(path, where, f"unknown field(s) {sorted(extra)} in value table (use value, source)")
            if "value" not in value:
                raise _error(path, where, "value table without 'value'")
            source = value.get("source", "")
            if not isinstance(source, str):
                raise _error(path, where, "'source' must be a string")
            value = value["value"]
        else:
            source = ""
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise _error(path, where, f"expected a quantity string, got {type(value).__name__}")
        return _Entry(value, source, path)

    for key, value in document.items():
        if key in _META_KEYS:
            if not isinstance(value, str):
                raise _error(path, key, "must be a string")
            meta[key] = value
        elif isinstance(value, dict) and "value" not in value:
            for sub_key, sub_value in value.items():
                entries[(key, sub_key)] = entry(key, sub_key, sub_value)
        else:
            entries[("", key)] = entry("", key, value)
    return meta, entries


def _read_chain(path: Path, seen: tuple[Path, ...] = ()) -> tuple[dict[str, Any], dict[tuple[str, str], _Entry]]:
    """Read a rig file and the chain of ``base`` files below it, merged (the file wins)."""
    resolved = path.resolve()
    if resolved in seen:
        raise _error(path, "base", "circular base chain: " + " -> ".join(str(p) for p in (*seen, resolved)))
    document = _read_toml(path, "(file)")
    meta, entries = _flatten(document, path)
    if "base" not in meta:
        if "kind" not in meta:
            raise _error(path, "kind", "missing (\"pneumatic\" or \"chemofluidic\")")
        return meta, entries
    base_path = _resolve(meta["base"], relative_to=path.parent)
    if not base_path.is_file():
        raise _error(path, "base", f"base rig {meta['base']!r} not found ({base_path})")
    base_meta, base_entries = _read_chain(base_path, (*seen, resolved))
    if "kind" in meta and meta["kind"] != base_meta["kind"]:
        raise _error(path, "kind", f"{meta['kind']!r} differs from the base rig's {base_meta['kind']!r}")
    merged_meta = {**base_meta, **{k: v for k, v in meta.items() if k != "base"}}
    merged_meta.pop("name", None)
    if "name" in meta:
        merged_meta["name"] = meta["name"]
    # a file that gives the piston by areas replaces a base that gives it by diameters, and back
    for mine, theirs in ((_BY_AREA, _BY_DIAMETER), (_BY_DIAMETER, _BY_AREA)):
        if any(("cylinder", k) in entries for k in mine):
            base_entries = {key: item for key, item in base_entries.items()
                            if not (key[0] == "cylinder" and key[1] in theirs)}
    return merged_meta, {**base_entries, **entries}


def _convert(entries: dict[tuple[str, str], _Entry], schema: dict[str, dict[str, _Spec]],
             top_path: Path) -> dict[tuple[str, str], float]:
    """Check the keys against the schema and convert every value to SI."""
    for (section, key), item in entries.items():
        if section not in schema:
            raise _error(item.path, _dotted(section, key), f"unknown section [{section}]")
        if key not in schema[section]:
            raise _error(item.path, _dotted(section, key), "unknown key")
    for section, specs in schema.items():
        for key, spec in specs.items():
            if spec.required and (section, key) not in entries:
                raise _error(top_path, _dotted(section, key), "missing")

    atmosphere_entry = entries[("", "atmospheric_pressure")]
    values: dict[tuple[str, str], float] = {}

    def convert_one(section: str, key: str, item: _Entry) -> float:
        spec = schema[section][key]
        where = _dotted(section, key)
        raw = item.raw
        if isinstance(raw, (int, float)):
            if spec.unit:
                raise _error(item.path, where, f"bare number {raw!r} needs a unit ({spec.unit})")
            value = float(raw)
        else:
            text = raw
            suffix = _SUFFIX.search(text)
            if suffix:
                if (section, key) not in _PRESSURE_KEYS:
                    raise _error(item.path, where, f"'{suffix.group(1)}' only applies to supply/tank pressures")
                text = text[: suffix.start()]
            try:
                value = _to_si(text, spec.unit, difference=(section, key) in _TEMPERATURE_DIFFERENCE_KEYS)
            except ValueError as exc:
                raise _error(item.path, where, str(exc)) from None
            if suffix and suffix.group(1).lower() == "gauge":
                value += values[("", "atmospheric_pressure")]
        problem = _check_value(spec.check, value)
        if problem:
            raise _error(item.path, where, problem)
        return value

    values[("", "atmospheric_pressure")] = convert_one("", "atmospheric_pressure", atmosphere_entry)
    for (section, key), item in entries.items():
        if (section, key) != ("", "atmospheric_pressure"):
            values[(section, key)] = convert_one(section, key, item)
    return values


# --------------------------------------------------------------------------- building the tuples


def _water_enthalpies(exhaust_temperature: float, where: Path, key: str) -> tuple[float, float]:
    if not _WATER_TRIPLE_K <= exhaust_temperature < _WATER_CRITICAL_K:
        raise _error(where, key, f"{exhaust_temperature:g} K is outside the saturation range of water "
                                 f"({_WATER_TRIPLE_K} to {_WATER_CRITICAL_K} K) needed for h_f, h_fg")
    from pipeline.physics.thermochem import saturated_water_enthalpies

    h_f, h_fg = saturated_water_enthalpies(exhaust_temperature)
    return float(h_f), float(h_fg)


def _cylinder(values: dict[tuple[str, str], float], entries: dict[tuple[str, str], _Entry],
              top_path: Path) -> CylinderGeometry:
    def get(key: str) -> float | None:
        return values.get(("cylinder", key))

    def path_of(key: str) -> Path:
        item = entries.get(("cylinder", key))
        return item.path if item else top_path

    by_diameter = get("bore") is not None or get("rod_diameter") is not None
    by_area = get("area_a") is not None or get("area_b") is not None or get("rod_area") is not None
    if by_diameter and by_area:
        key = next(k for k in (*_BY_AREA, *_BY_DIAMETER) if get(k) is not None)
        raise _error(path_of(key), f"cylinder.{key}", "give either bore/rod_diameter or area_a/area_b, not both")
    if by_diameter:
        for key in ("bore", "rod_diameter"):
            if get(key) is None:
                raise _error(top_path, f"cylinder.{key}", "missing (bore and rod_diameter go together)")
        bore, rod = get("bore"), get("rod_diameter")
        if rod >= bore:
            raise _error(path_of("rod_diameter"), "cylinder.rod_diameter", "must be smaller than the bore")
        area_a = math.pi / 4.0 * bore**2
        rod_area = math.pi / 4.0 * rod**2
        area_b = area_a - rod_area
    else:
        for key in ("area_a", "area_b"):
            if get(key) is None:
                raise _error(top_path, f"cylinder.{key}", "missing (or give bore and rod_diameter)")
        area_a, area_b = get("area_a"), get("area_b")
        rod_area = get("rod_area")
        if rod_area is None:
            if area_b > area_a:
                raise _error(path_of("area_b"), "cylinder.area_b",
                             "larger than area_a: give rod_area explicitly for a non-single-rod cylinder")
            rod_area = area_a - area_b
    return CylinderGeometry(area_a, area_b, rod_area, get("stroke"), get("dead_volume_a"), get("dead_volume_b"))


def _section(values: dict[tuple[str, str], float], section: str, cls: type, **extra: Any):
    fields = {name: values[(section, name)] for name in cls._fields if (section, name) in values}
    return cls(**fields, **extra)


def _cross_checks(kind: str, rig: Any, entries: dict[tuple[str, str], _Entry], top_path: Path) -> None:
    def fail(section: str, key: str, problem: str) -> ParameterError:
        item = entries.get((section, key))
        return _error(item.path if item else top_path, _dotted(section, key), problem)

    if rig.valve.overlap >= rig.valve.max_spool:
        raise fail("valve", "overlap", "must be smaller than max_spool")
    if kind == "pneumatic":
        if rig.supply_pressure <= rig.atmospheric_pressure:
            raise fail("", "supply_pressure", "must be above atmospheric pressure")
    else:
        if rig.propellant.tank_pressure <= rig.atmospheric_pressure:
            raise fail("propellant", "tank_pressure", "must be above atmospheric pressure")


def _build(kind: str, name: str, values: dict[tuple[str, str], float],
           entries: dict[tuple[str, str], _Entry], top_path: Path) -> PneumaticRig | ChemofluidicRig:
    cylinder = _cylinder(values, entries, top_path)
    load = _section(values, "load", LoadParameters)
    valve = _section(values, "valve", ValveParameters)
    atmosphere = values[("", "atmospheric_pressure")]
    if kind == "pneumatic":
        rig = PneumaticRig(name, atmosphere, values[("", "supply_pressure")],
                           _section(values, "gas", GasProperties), cylinder, load, valve)
    else:
        gas = _section(values, "products", GasProperties)
        t_ex = values[("products", "exhaust_temperature")]
        t_ex_path = entries[("products", "exhaust_temperature")].path
        h_f, h_fg = _water_enthalpies(t_ex, t_ex_path, "products.exhaust_temperature")
        products = ProductGasParameters(
            gas=gas,
            **{k: values[("products", k)] for k in ProductGasParameters._fields[1:7]},
            saturated_liquid_enthalpy=h_f,
            vaporisation_enthalpy=h_fg,
        )
        rig = ChemofluidicRig(name, atmosphere, values[("", "volume")],
                              _section(values, "propellant", PropellantParameters), products,
                              cylinder, load, valve, values[("", "exhaust_max_area")])
    _cross_checks(kind, rig, entries, top_path)
    return rig


# --------------------------------------------------------------------------- public API

_CACHE: dict[tuple[str, ...], Any] = {}


def _load(name_or_path: str | os.PathLike):
    path = _resolve(name_or_path)
    if not path.is_file():
        known = ", ".join(rig_names())
        raise _error(path, "(file)", f"no rig {os.fspath(name_or_path)!r} (packaged rigs: {known})")
    meta, entries = _read_chain(path)
    kind = meta["kind"]
    if kind not in _SCHEMAS:
        raise _error(path, "kind", f"unknown kind {kind!r} (\"pneumatic\" or \"chemofluidic\")")
    values = _convert(entries, _SCHEMAS[kind], path)
    name = meta.get("name", path.stem)
    return _build(kind, name, values, entries, path), entries


def _cache_key(name_or_path: str | os.PathLike) -> tuple[str, ...]:
    # key on every file of the chain with its modification time, so edits are seen
    path = _resolve(name_or_path)
    key: list[str] = []
    seen: set[Path] = set()
    while path.is_file() and path.resolve() not in seen and len(key) < 64:
        seen.add(path.resolve())
        key += [str(path.resolve()), str(path.stat().st_mtime_ns)]
        try:
            with path.open("rb") as handle:
                base = tomllib.load(handle).get("base")
        except (OSError, tomllib.TOMLDecodeError):
            break
        if not isinstance(base, str):
            break
        path = _resolve(base, relative_to=path.parent)
    return tuple(key) or (os.fspath(name_or_path),)


def load_rig(name_or_path: str | os.PathLike) -> PneumaticRig | ChemofluidicRig:
    """Load a rig by packaged name (``"festo_slt20"``) or from a TOML file path.

    Returns a :class:`PneumaticRig` or :class:`ChemofluidicRig` in SI units.
    Raises :class:`pipeline.errors.ParameterError` naming the file and key on
    any problem.  Results are cached per file (and modification time).
    """
    key = _cache_key(name_or_path)
    if key not in _CACHE:
        _CACHE[key] = _load(name_or_path)
    return _CACHE[key][0]


def rig_sources(name_or_path: str | os.PathLike) -> dict[str, str]:
    """Where each value of a rig comes from: ``{"section.key": source note}``.

    The note of the file that set the value (an override file's note replaces
    its base's); ``""`` where the file gives none.  Derived values are listed too.
    """
    key = _cache_key(name_or_path)
    if key not in _CACHE:
        _CACHE[key] = _load(name_or_path)
    rig, entries = _CACHE[key]
    sources = {_dotted(section, k): item.source for (section, k), item in entries.items()}
    if isinstance(rig, ChemofluidicRig):
        derived = "derived: CoolProp saturated water at products.exhaust_temperature"
        sources["products.saturated_liquid_enthalpy"] = derived
        sources["products.vaporisation_enthalpy"] = derived
    return sources


def with_overrides(rig: PneumaticRig | ChemofluidicRig, overrides: Mapping[str, float] | None = None,
                   **fields: float) -> PneumaticRig | ChemofluidicRig:
    """A copy of ``rig`` with some SI values replaced.

    Keys are dotted field paths of the NamedTuples (``"valve.discharge_coefficient"``,
    ``"products.gas.gamma"``); as keyword arguments use ``__`` for the dots
    (``valve__discharge_coefficient=0.6``).  Values are plain SI floats and
    pass the same checks as a rig file.  Changing ``products.exhaust_temperature``
    re-derives h_f and h_fg unless those are overridden too.
    """
    changes = dict(overrides or {})
    changes.update({k.replace("__", "."): v for k, v in fields.items()})
    origin = Path("<with_overrides>")

    def spec_for(parts: list[str]) -> _Spec | None:
        kind = "pneumatic" if isinstance(rig, PneumaticRig) else "chemofluidic"
        schema = _SCHEMAS[kind]
        if len(parts) == 1:
            return schema[""].get(parts[0])
        if len(parts) == 2:
            return schema.get(parts[0], {}).get(parts[1])
        if len(parts) == 3 and parts[:2] == ["products", "gas"]:
            return _PRODUCTS.get(parts[2])
        return None

    def replace(node: Any, parts: list[str], value: float, dotted: str) -> Any:
        head = parts[0]
        if not hasattr(node, "_fields") or head not in node._fields:
            raise _error(origin, dotted, "no such field")
        if len(parts) == 1:
            return node._replace(**{head: value})
        return node._replace(**{head: replace(getattr(node, head), parts[1:], value, dotted)})

    result = rig
    for dotted, value in changes.items():
        parts = dotted.split(".")
        if parts[-1] == "name":
            raise _error(origin, dotted, "not a numeric field")
        value = float(value)
        spec = spec_for(parts)
        # fields outside the file schema (the derived enthalpies) only need to be finite
        problem = _check_value(spec.check if spec else "", value)
        if problem:
            raise _error(origin, dotted, problem)
        result = replace(result, parts, value, dotted)
    if isinstance(result, ChemofluidicRig) and "products.exhaust_temperature" in changes:
        keep_f = "products.saturated_liquid_enthalpy" in changes
        keep_fg = "products.vaporisation_enthalpy" in changes
        if not (keep_f and keep_fg):
            h_f, h_fg = _water_enthalpies(result.products.exhaust_temperature, origin,
                                          "products.exhaust_temperature")
            result = result._replace(products=result.products._replace(
                saturated_liquid_enthalpy=result.products.saturated_liquid_enthalpy if keep_f else h_f,
                vaporisation_enthalpy=result.products.vaporisation_enthalpy if keep_fg else h_fg))
    _cross_checks("pneumatic" if isinstance(result, PneumaticRig) else "chemofluidic", result, {}, origin)
    return result
