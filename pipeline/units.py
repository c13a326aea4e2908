"""Unit conversion at the edges of the pipeline (pint).

Inside the pipeline everything is SI (Pa absolute, m, s, kg, K, m^2); this
module is the only place where other units appear.  It converts arrays read
from files (psi, bar, mm, in, ms, degC, ...) to the SI unit of their dimension,
and formats units for file headers.

Unit strings are pint syntax (``"m/s**2"``, ``"m/s^2"``, ``"kPa"``, ``"degC"``,
``"in**2"``, ``"dimensionless"``, ``"%"``) plus pressure qualifiers that pint
does not know:

- gauge: ``"psig"``, ``"barg"``, ``"kPa gauge"``, ``"psi (g)"``, ``"bar(gauge)"``;
- absolute (the default, stated explicitly): ``"psia"``, ``"bara"``,
  ``"kPa abs"``, ``"kPa absolute"``, ``"psi (a)"``.

A qualifier is honoured only after a pressure unit.  Gauge values become
absolute by adding the atmospheric pressure (101325 Pa unless given; the
dissertation quotes e.g. "2070 kPa (300 psig)", Ch. II, i.e. 300 psi above
atmosphere).

Temperatures: ``degC`` and ``degF`` are offset units and convert as absolute
temperatures (0 degC -> 273.15 K).  Inside a compound unit (``degC/s``) pint
treats them as temperature differences, which is what a rate means.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import BadInputError, UnitError

if TYPE_CHECKING:  # pint is imported lazily: building the registry costs ~0.6 s
    import pint

__all__ = [
    "STANDARD_ATMOSPHERE",
    "ParsedUnit",
    "format_unit",
    "from_si",
    "parse_unit",
    "quantity_value",
    "si_unit_of",
    "to_si",
    "ureg",
]

#: Default atmospheric pressure for gauge readings [Pa] (standard atmosphere).
STANDARD_ATMOSPHERE = 101325.0


@lru_cache(maxsize=1)
def _registry() -> "pint.UnitRegistry":
    # One registry per process.  cache_folder=":auto:" keeps pint's parsed definition files in the
    # user cache folder (pint's own option, via flexcache): 0.1 s instead of 1-2 s per process start
    # (measured by `python -m pipeline bench startup`).  An unusable cache folder falls back to parsing.
    import pint

    try:
        return pint.UnitRegistry(cache_folder=":auto:")
    except OSError:
        return pint.UnitRegistry()


def __getattr__(name: str) -> Any:
    # ``ureg`` is built on first use so importing the package stays fast.
    if name == "ureg":
        return _registry()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# SI unit (pint syntax, as in pipeline.log.CHANNELS) for each dimension we name;
# other dimensions fall back to pint's base units (which are SI).
_SI_UNITS = (
    "Pa", "m", "s", "m/s", "m/s**2", "m**2", "m**3", "m**3/s", "kg", "kg/s", "kg/m**3",
    "K", "K/s", "N", "J", "W", "J/kg", "J/(kg*K)", "1/s", "dimensionless",
)


@lru_cache(maxsize=1)
def _si_by_dimension() -> dict[Any, str]:
    # Keyed by pint's dimensionality (order-independent: lbf and N match).
    ureg = _registry()
    return {ureg.parse_units(name).dimensionality: name for name in _SI_UNITS}


# "kPa gauge", "psi (g)", "bar(abs)", "kPa absolute": qualifier as a separate word
# or in parentheses.  Checked before pint parses the string, because pint would
# read "kPa a" as kPa*year and "kPa g" as kPa*gram.
_WORD_QUALIFIER = re.compile(
    r"^(?P<stem>.*?\S)\s*\(\s*(?P<paren>gauge|g|absolute|abs|a)\s*\)$"
    r"|^(?P<stem2>.*?\S)\s+(?P<word>gauge|g|absolute|abs|a)$",
    re.IGNORECASE,
)


@dataclass(frozen=True)
class ParsedUnit:
    """A unit string understood: the pint unit, its SI unit and the gauge flag.

    Attributes:
        text: the string as given.
        unit: the pint unit without the gauge/absolute qualifier.
        si_unit: SI unit of the dimension, pint syntax (``"Pa"``, ``"m/s**2"``).
        gauge: True if the string says gauge (``psig``, ``kPa gauge``).
        explicit_absolute: True if the string says absolute (``psia``).
    """

    text: str
    unit: "pint.Unit"
    si_unit: str
    gauge: bool
    explicit_absolute: bool

    @property
    def is_pressure(self) -> bool:
        return self.si_unit == "Pa"


def _parse_plain(text: str) -> "pint.Unit":
    ureg = _registry()
    try:
        return ureg.parse_units(text)
    except Exception as exc:  # pint raises several unrelated types on bad syntax
        raise UnitError(text, f"not a unit pint understands ({exc})") from exc


def _pressure_or_none(text: str) -> "pint.Unit | None":
    try:
        unit = _parse_plain(text)
    except UnitError:
        return None
    return unit if _si_name(unit, text) == "Pa" else None


def _si_name(unit: "pint.Unit", text: str) -> str:
    table = _si_by_dimension()
    if unit.dimensionality in table:
        return table[unit.dimensionality]
    # Any other dimension: pint's base units are SI (kg, m, s, K, A, mol, cd).
    base = _registry().Quantity(1.0, unit).to_base_units().units
    name = format(base, "~C")
    if not name:
        raise UnitError(text, "cannot name its SI unit")
    return name


@lru_cache(maxsize=512)
def parse_unit(unit: str) -> ParsedUnit:
    """Parse a unit string, with the pressure qualifiers of this module.

    Raises:
        UnitError: the string is not a unit, or carries a gauge/absolute
            qualifier on something that is not a pressure.
    """
    if not isinstance(unit, str):
        raise UnitError(repr(unit), "a unit must be a string")
    text = unit.strip()
    gauge = absolute = False
    match = _WORD_QUALIFIER.match(text)
    parsed: "pint.Unit | None" = None
    if match:
        stem = match.group("stem") or match.group("stem2")
        qualifier = (match.group("paren") or match.group("word")).lower()
        parsed = _pressure_or_none(stem)
        if parsed is None and qualifier in ("gauge", "absolute", "abs"):
            try:
                _parse_plain(stem)
            except UnitError as exc:  # name the whole string, not the stem
                raise UnitError(unit, exc.reason) from exc
            raise UnitError(unit, "gauge/absolute qualifiers apply to pressure units only")
        if parsed is not None:  # else "kg a": the letter may be a unit; parse the whole
            gauge = qualifier in ("gauge", "g")
            absolute = not gauge
    if parsed is None:
        try:
            parsed = _parse_plain(text)
        except UnitError:
            # "psig", "barg", "psia", "bara": qualifier letter glued to a pressure unit.
            if text[-1:].lower() in ("g", "a") and (stem_unit := _pressure_or_none(text[:-1])):
                parsed = stem_unit
                gauge = text[-1].lower() == "g"
                absolute = not gauge
            else:
                raise UnitError(unit, "not a unit pint understands") from None
    return ParsedUnit(unit, parsed, _si_name(parsed, unit), gauge, absolute)


def si_unit_of(unit: str) -> str:
    """SI unit of the dimension of ``unit``, pint syntax as in ``CHANNELS``.

    ``si_unit_of("psig") == "Pa"``, ``si_unit_of("mm/s") == "m/s"``,
    ``si_unit_of("degC") == "K"``, ``si_unit_of("%") == "dimensionless"``.
    """
    return parse_unit(unit).si_unit


def _gauge_flag(parsed: ParsedUnit, gauge: bool | None) -> bool:
    if gauge is None:
        return parsed.gauge
    if gauge and not parsed.is_pressure:
        raise UnitError(parsed.text, "gauge=True needs a pressure unit")
    if (gauge and parsed.explicit_absolute) or (not gauge and parsed.gauge):
        raise UnitError(parsed.text, f"the unit string contradicts gauge={gauge}")
    return gauge


def _check_expected(parsed: ParsedUnit, expect: str | None) -> None:
    if expect is not None and parse_unit(expect).si_unit != parsed.si_unit:
        raise UnitError(
            parsed.text, f"has SI unit {parsed.si_unit}, expected {parse_unit(expect).si_unit}"
        )


def to_si(
    values: Any,
    unit: str,
    *,
    gauge: bool | None = None,
    atmospheric_pressure: Any = STANDARD_ATMOSPHERE,
    expect: str | None = None,
) -> np.ndarray:
    """Convert values in ``unit`` to the SI unit of its dimension (float64 array).

    Args:
        values: scalar or array-like of numbers in ``unit``.
        unit: pint unit string, optionally with a gauge/absolute qualifier.
        gauge: None = as the string says; True = the values are gauge pressures
            (``to_si(v, "psi", gauge=True)``); False = absolute.  Contradicting
            the string (``"psig"`` with ``gauge=False``) is an error.
        atmospheric_pressure: absolute pressure [Pa] added to gauge values
            (scalar or array broadcastable to ``values``).
        expect: if given, an SI (or any) unit whose dimension the result must
            have, e.g. the channel's unit from ``CHANNELS``.

    Returns:
        ``np.ndarray`` of float64 in ``si_unit_of(unit)``; pressures absolute.

    Raises:
        UnitError: unknown unit, wrong dimension, misplaced qualifier.
    """
    parsed = parse_unit(unit)
    is_gauge = _gauge_flag(parsed, gauge)
    _check_expected(parsed, expect)
    magnitude = np.asarray(values, dtype=float)
    ureg = _registry()
    converted = ureg.Quantity(magnitude, parsed.unit).to(parsed.si_unit).magnitude
    result = np.asarray(converted, dtype=float)
    if is_gauge:
        result = result + np.asarray(atmospheric_pressure, dtype=float)
    return result


def quantity_value(value: Any, unit: str, what: str) -> float:
    """A setting in ``unit`` from a config file: a plain number is taken as already in ``unit`` (SI in
    our files), a string is a pint quantity (``"0.4 atm"``, ``"2 ms"``) converted to ``unit``.

    Args:
        value: the number or quantity string as read (TOML).
        unit: the target unit (``""`` = dimensionless, so ``"10 %"`` gives 0.1).
        what: where the value comes from, for the message (``"file.toml: criteria.x"``).

    Raises:
        UnitError: a string that is not a quantity of ``unit``'s dimension.
        BadInputError: neither a number nor a string, or not finite.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise BadInputError(f"{what} must be a number or a quantity string, got {value!r}")
    if isinstance(value, str):
        try:
            number = float(_registry().Quantity(value).to(unit or "dimensionless").magnitude)
        except Exception as exc:  # pint raises several unrelated classes
            raise UnitError(value, f"{what} needs a quantity in {unit or 'a fraction'} ({exc})") from exc
    else:
        number = float(value)
    if not np.isfinite(number):
        raise BadInputError(f"{what} must be finite, got {value!r}")
    return number


def from_si(
    values: Any,
    unit: str,
    *,
    gauge: bool | None = None,
    atmospheric_pressure: Any = STANDARD_ATMOSPHERE,
) -> np.ndarray:
    """Inverse of :func:`to_si`: SI values (pressures absolute) to ``unit``."""
    parsed = parse_unit(unit)
    is_gauge = _gauge_flag(parsed, gauge)
    magnitude = np.asarray(values, dtype=float)
    if is_gauge:
        magnitude = magnitude - np.asarray(atmospheric_pressure, dtype=float)
    ureg = _registry()
    return np.asarray(ureg.Quantity(magnitude, parsed.si_unit).to(parsed.unit).magnitude, dtype=float)


_ASCII_SYMBOLS = (("Δ°C", "delta_degC"), ("Δ°F", "delta_degF"), ("°C", "degC"), ("°F", "degF"))


def format_unit(unit: str) -> str:
    """Short ASCII form of a unit for headers: ``"m/s^2"``, ``"Pa"``, ``"psi gauge"``.

    Pint abbreviations, ``^`` for powers, ``1`` for dimensionless; the result
    parses back to the same unit with :func:`parse_unit`.
    """
    parsed = parse_unit(unit)
    text = format(parsed.unit, "~C").replace("**", "^")
    for symbol, ascii_name in _ASCII_SYMBOLS:
        text = text.replace(symbol, ascii_name)
    if not text:
        text = "1"
    if parsed.gauge:
        text += " gauge"
    return text
