"""pipeline.units: conversions against unit definitions (NIST SP 811 / SI), not pint's output."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import BadInputError, UnitError
from pipeline.log import CHANNELS
from pipeline.units import STANDARD_ATMOSPHERE, format_unit, from_si, parse_unit, si_unit_of, to_si, ureg

# Exact definitions: international inch and pound, standard gravity.
INCH = 0.0254  # m
POUND_FORCE = 0.45359237 * 9.80665  # N
PSI = POUND_FORCE / INCH**2  # 6894.757293168361 Pa


def test_psi_to_pascal_from_definition():
    assert to_si([1.0], "psi")[0] == pytest.approx(PSI, rel=1e-12)
    assert PSI == pytest.approx(6894.757, abs=5e-4)


def test_psig_adds_standard_atmosphere():
    # Ch. II: "2070 kPa (300 psig)", the gauge reading rounded to 3 digits.
    absolute = to_si(300.0, "psig")
    assert float(absolute) == pytest.approx(300 * PSI + 101325.0, rel=1e-12)
    assert float(absolute) - STANDARD_ATMOSPHERE == pytest.approx(2070e3, rel=2e-3)


@pytest.mark.parametrize("text", ["psig", "psi gauge", "psi (g)", "psi(gauge)", "psi GAUGE", "psi g"])
def test_gauge_spellings(text):
    assert float(to_si(10.0, text)) == pytest.approx(10 * PSI + 101325.0, rel=1e-12)
    assert parse_unit(text).gauge


@pytest.mark.parametrize("text", ["kPa gauge", "kPag"])
def test_kpa_gauge(text):
    assert float(to_si(250.0, text)) == pytest.approx(351325.0, rel=1e-12)


def test_gauge_keyword_and_atmosphere_argument():
    values = np.array([0.0, 1.0, 2.0])
    out = to_si(values, "bar", gauge=True, atmospheric_pressure=98000.0)
    np.testing.assert_allclose(out, 98000.0 + 1e5 * values, rtol=1e-14)
    # a per-sample atmosphere (logged barometer) broadcasts
    atm = np.array([100000.0, 101000.0, 102000.0])
    np.testing.assert_allclose(to_si(values, "barg", atmospheric_pressure=atm), atm + 1e5 * values, rtol=1e-14)


@pytest.mark.parametrize("text", ["psia", "psi abs", "psi absolute", "psi (a)", "Pa a", "bara"])
def test_absolute_spellings_add_nothing(text):
    expected = PSI if text.startswith("psi") else (1.0 if text.startswith("Pa") else 1e5)
    assert float(to_si(1.0, text)) == pytest.approx(expected, rel=1e-12)
    assert not parse_unit(text).gauge and parse_unit(text).explicit_absolute


@pytest.mark.parametrize(
    ("text", "factor"),
    [
        ("bar", 1e5),
        ("kPa", 1e3),
        ("MPa", 1e6),
        ("mbar", 100.0),
        ("atm", 101325.0),
        ("mmHg", 133.322387415),  # conventional millimetre of mercury (defined value)
        ("mm", 1e-3),
        ("in", INCH),
        ("inch", INCH),
        ("ms", 1e-3),
        ("us", 1e-6),
        ("mm/s", 1e-3),
        ("in/s", INCH),
        ("in**2", INCH**2),
        ("mm^2", 1e-6),
        ("g/s", 1e-3),
        ("lbf", POUND_FORCE),
        ("kN", 1e3),
        ("L/min", 1e-3 / 60),
        ("%", 0.01),
        ("dimensionless", 1.0),
        ("1", 1.0),
    ],
)
def test_multiplicative_factors(text, factor):
    values = np.array([0.0, 1.0, -2.5])
    np.testing.assert_allclose(to_si(values, text), factor * values, rtol=1e-12, atol=0)


def test_units_ending_in_g_or_a_are_not_qualifiers():
    assert float(to_si(1.0, "kg")) == 1.0 and not parse_unit("kg").gauge
    assert float(to_si(1.0, "mmHg")) == pytest.approx(133.322387415) and not parse_unit("mmHg").gauge
    assert float(to_si(1.0, "Pa")) == 1.0 and not parse_unit("Pa").explicit_absolute


def test_celsius_and_fahrenheit_are_offset_temperatures():
    np.testing.assert_allclose(to_si([0.0, 100.0, -273.15], "degC"), [273.15, 373.15, 0.0], atol=1e-12)
    np.testing.assert_allclose(to_si([32.0, 212.0], "degF"), [273.15, 373.15], atol=1e-12)
    # differences and rates carry no offset
    assert float(to_si(5.0, "delta_degC")) == pytest.approx(5.0)
    assert float(to_si(5.0, "degC/s")) == pytest.approx(5.0)
    assert si_unit_of("degC") == "K"


@pytest.mark.parametrize(
    ("text", "si"),
    [
        ("psi", "Pa"),
        ("psig", "Pa"),
        ("mm", "m"),
        ("ms", "s"),
        ("mm/s", "m/s"),
        ("in/s^2", "m/s**2"),
        ("mm**2", "m**2"),
        ("g/min", "kg/s"),
        ("degC", "K"),
        ("lbf", "N"),
        ("%", "dimensionless"),
    ],
)
def test_si_unit_of(text, si):
    assert si_unit_of(text) == si


def test_every_channel_unit_is_its_own_si_unit():
    for channel in CHANNELS.values():
        assert si_unit_of(channel.unit) == channel.unit, channel.name
        np.testing.assert_array_equal(to_si([1.5, -2.0], channel.unit), [1.5, -2.0])


@pytest.mark.parametrize(
    ("text", "header"),
    [("m/s**2", "m/s^2"), ("m**2", "m^2"), ("dimensionless", "1"), ("Pa", "Pa"), ("kg/s", "kg/s"),
     ("psig", "psi gauge"), ("degC", "degC"), ("millimeter", "mm")],
)
def test_format_unit(text, header):
    assert format_unit(text) == header


@pytest.mark.parametrize("text", ["m/s**2", "psig", "degC", "mm^2", "kg/s", "dimensionless", "kPa", "in", "%"])
def test_format_unit_parses_back_to_the_same_conversion(text):
    values = np.array([-3.0, 0.0, 1.0, 250.0])
    np.testing.assert_allclose(to_si(values, format_unit(text)), to_si(values, text), rtol=1e-15)


@pytest.mark.parametrize("text", ["psig", "degC", "mm", "in**2", "bar", "degF", "%"])
def test_from_si_inverts_to_si(text):
    values = np.array([-1.0, 0.0, 3.5, 1234.5])
    np.testing.assert_allclose(from_si(to_si(values, text), text), values, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("text", ["furlongz", "m//", "2*m", "psiq", "", "Pa Pa Pa gauge x"])
def test_bad_unit_raises_unit_error_naming_it(text):
    if text == "":  # the empty string is pint's dimensionless, a valid unit
        assert si_unit_of(text) == "dimensionless"
        return
    with pytest.raises(UnitError) as info:
        to_si([1.0], text)
    assert isinstance(info.value, BadInputError)
    assert info.value.unit == text
    assert repr(text) in str(info.value)


def test_misplaced_and_contradicting_qualifiers():
    with pytest.raises(UnitError, match="'m gauge'"):
        to_si(1.0, "m gauge")
    with pytest.raises(UnitError, match="'mm'"):
        to_si(1.0, "mm", gauge=True)
    with pytest.raises(UnitError, match="'psig'"):
        to_si(1.0, "psig", gauge=False)
    with pytest.raises(UnitError, match="'psia'"):
        to_si(1.0, "psia", gauge=True)


def test_expect_checks_the_dimension():
    np.testing.assert_allclose(to_si([2.0], "mm", expect="m"), [2e-3])
    with pytest.raises(UnitError, match="'mm'.*expected Pa"):
        to_si([2.0], "mm", expect="Pa")


def test_non_string_unit_is_unit_error():
    with pytest.raises(UnitError):
        to_si(1.0, 3)  # type: ignore[arg-type]


def test_registry_is_one_shared_object():
    from pipeline import units

    assert units.ureg is ureg
    assert ureg.Quantity(1.0, "psi").to("Pa").magnitude == pytest.approx(PSI, rel=1e-12)


def test_error_names_the_whole_string_with_its_qualifier():
    with pytest.raises(UnitError) as info:
        to_si(1.0, "PSI gauge")  # pint units are case-sensitive: PSI is not psi
    assert info.value.unit == "PSI gauge" and "'PSI gauge'" in str(info.value)


def test_quantity_value_numbers_strings_and_errors():
    from pipeline.errors import BadInputError, UnitError
    from pipeline.units import quantity_value

    assert quantity_value(0.3, "s", "x") == 0.3  # a plain number is taken as already in the unit
    assert quantity_value("0.4 atm", "Pa", "x") == pytest.approx(40530.0)
    assert quantity_value("2 ms", "s", "x") == pytest.approx(0.002)
    assert quantity_value("10 %", "", "x") == pytest.approx(0.1)
    with pytest.raises(UnitError, match="f.toml: c.y needs a quantity in Pa"):
        quantity_value("3 mm", "Pa", "f.toml: c.y")
    with pytest.raises(BadInputError, match="number or a quantity string"):
        quantity_value(True, "Pa", "x")
    with pytest.raises(BadInputError, match="finite"):
        quantity_value(float("inf"), "Pa", "x")
