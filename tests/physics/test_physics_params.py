"""Rig loader: the packaged rigs, gauge conversion, override files and every error path."""

from __future__ import annotations

import math
import os
import textwrap
from pathlib import Path

import numba
import pytest

from pipeline.errors import ParameterError
from pipeline.physics.chamber import chamber_volumes
from pipeline.physics.orifice import critical_pressure_ratio, orifice_mass_flow
from pipeline.physics.params import (
    RIGS_DIRECTORY,
    ChemofluidicRig,
    PneumaticRig,
    load_rig,
    rig_names,
    rig_sources,
    with_overrides,
)
from pipeline.physics.thermochem import (
    mean_ideal_gas_specific_heat,
    mixture_gamma,
    mixture_gas_constant,
    saturated_water_enthalpies,
)

ATM = 101325.0
INCH = 0.0254


def test_packaged_rigs_load_with_their_kinds():
    assert set(rig_names()) >= {"festo_slt20", "ch2_vessel", "ch2_cylinder", "ch4_centralized"}
    assert isinstance(load_rig("festo_slt20"), PneumaticRig)
    for name in ("ch2_vessel", "ch2_cylinder", "ch4_centralized"):
        rig = load_rig(name)
        assert isinstance(rig, ChemofluidicRig) and rig.name == name
    assert load_rig(RIGS_DIRECTORY / "festo_slt20.toml") == load_rig("festo_slt20")


def test_every_packaged_value_says_where_it_comes_from():
    for name in rig_names():
        sources = rig_sources(name)
        missing = [key for key, note in sources.items() if not note.strip()]
        assert not missing, f"{name}: no source for {missing}"


def test_festo_rig_against_datasheet_and_text():
    rig = load_rig("festo_slt20")
    assert rig.supply_pressure == pytest.approx(620e3 + ATM)
    assert rig.cylinder.area_a * 6e5 == pytest.approx(188.0, rel=5e-3)  # datasheet force at 6 bar
    assert rig.cylinder.area_b * 6e5 == pytest.approx(158.0, rel=5e-3)
    assert rig.cylinder.rod_area == pytest.approx(rig.cylinder.area_a - rig.cylinder.area_b)
    assert rig.cylinder.stroke == pytest.approx(0.150)
    assert rig.load.mass >= 3.6
    # the valve's Cd * A reproduces the MPYE-5-M5 nominal flow: 100 l/min ANR at 6 bar gauge, 1 bar drop
    p1 = 6e5 + ATM
    mdot = orifice_mass_flow(rig.valve.discharge_coefficient * rig.valve.max_area, p1, p1 - 1e5, 293.15,
                             287.05, 1.4)
    assert mdot / (1e5 / (287.05 * 293.15)) * 60e3 == pytest.approx(100.0, rel=0.01)


def test_chapter_2_rigs_against_table_2_1_and_text():
    vessel = load_rig("ch2_vessel")
    p, g = vessel.propellant, vessel.products
    assert vessel.volume == pytest.approx(300e-6)
    assert p.tank_pressure == pytest.approx(690e3 + ATM)
    assert p.specific_heat == pytest.approx(725.1 * 4.184)
    assert (p.inlet_discharge_coefficient, p.inlet_area, p.catalyst_area, p.density) == (
        pytest.approx(0.78), pytest.approx(7.3e-9), pytest.approx(7e-9), pytest.approx(1035.0))
    assert (p.pre_exponential_factor, p.activation_energy, p.catalyst_heat_loss) == (
        pytest.approx(1e18), pytest.approx(106.9e3), pytest.approx(0.08))
    assert (g.gas.gamma, g.gas.gas_constant, g.exhaust_discharge_coefficient, g.dryness_fraction) == (
        pytest.approx(1.327), pytest.approx(394.96), pytest.approx(0.4), pytest.approx(0.35))
    # the file's numbers agree with the thermochemistry they stand for
    assert g.gas.gas_constant == pytest.approx(mixture_gas_constant(p.mass_fraction_h2o2), rel=1e-3)
    assert g.gas.gamma == pytest.approx(mixture_gamma(p.mass_fraction_h2o2, g.gas.temperature), abs=1e-3)
    assert g.oxygen_specific_heat == pytest.approx(
        mean_ideal_gas_specific_heat("Oxygen", 273.15, g.exhaust_temperature), rel=2e-3)
    assert round(float(critical_pressure_ratio(g.gas.gamma)), 3) == 0.541
    assert (g.saturated_liquid_enthalpy, g.vaporisation_enthalpy) == pytest.approx(
        saturated_water_enthalpies(g.exhaust_temperature))

    cylinder_rig = load_rig("ch2_cylinder")
    assert cylinder_rig.propellant.tank_pressure == pytest.approx(2.07e6 + ATM)
    assert cylinder_rig.propellant._replace(tank_pressure=p.tank_pressure) == p  # only that changed
    cyl = cylinder_rig.cylinder
    assert cyl.stroke == pytest.approx(4 * INCH)
    assert chamber_volumes(1 * INCH, cyl)[0] == pytest.approx(14.5e-6, rel=0.05)
    assert chamber_volumes(4 * INCH, cyl)[0] == pytest.approx(58e-6, rel=0.02)


def test_chapter_4_rig():
    rig = load_rig("ch4_centralized")
    assert rig.volume == pytest.approx(75e-6)
    assert rig.propellant.transport_delay == pytest.approx(0.015)
    assert rig.cylinder.stroke == pytest.approx(4 * INCH)
    assert rig.load.mass == pytest.approx(2.0)
    assert rig.valve.bandwidth == pytest.approx(25.0)
    assert rig.valve.overlap < rig.valve.max_spool


def test_rigs_are_numba_arguments():
    @numba.njit
    def piston_area_and_delay(rig):
        return rig.cylinder.area_a, rig.propellant.transport_delay

    rig = load_rig("ch4_centralized")
    assert piston_area_and_delay(rig) == (rig.cylinder.area_a, rig.propellant.transport_delay)


# --------------------------------------------------------------------------- override files and gauge


def write(directory: Path, name: str, text: str) -> Path:
    path = directory / name
    path.write_text(textwrap.dedent(text))
    return path


def test_override_file_changes_only_what_it_says(tmp_path):
    path = write(tmp_path, "festo_identified.toml", """
        base = "festo_slt20"
        [valve]
        discharge_coefficient = { value = "0.62", source = "identified from run 7" }
        [load]
        viscous_friction = "55 N*s/m"
        """)
    base, rig = load_rig("festo_slt20"), load_rig(path)
    assert rig.name == "festo_identified"
    assert rig.valve.discharge_coefficient == pytest.approx(0.62)
    assert rig.load.viscous_friction == pytest.approx(55.0)
    assert rig._replace(name=base.name, valve=base.valve, load=base.load) == base
    assert rig.valve._replace(discharge_coefficient=base.valve.discharge_coefficient) == base.valve
    sources = rig_sources(path)
    assert sources["valve.discharge_coefficient"] == "identified from run 7"
    assert sources["valve.max_area"] == rig_sources("festo_slt20")["valve.max_area"]


def test_override_chain_and_gauge_follow_the_final_atmosphere(tmp_path):
    write(tmp_path, "first.toml", 'base = "festo_slt20"\natmospheric_pressure = "90 kPa"\n')
    second = write(tmp_path, "second.toml", 'base = "first.toml"\nsupply_pressure = "5 bar gauge"\n')
    rig = load_rig(second)
    assert rig.atmospheric_pressure == pytest.approx(90e3)
    assert rig.supply_pressure == pytest.approx(5e5 + 90e3)
    assert load_rig(tmp_path / "first.toml").supply_pressure == pytest.approx(620e3 + 90e3)


def test_units_absolute_suffix_psi_and_celsius(tmp_path):
    path = write(tmp_path, "units.toml", """
        base = "ch2_vessel"
        [propellant]
        tank_pressure = "314.7 psi absolute"
        inlet_temperature = "25 degC"
        transport_delay = "15 ms"
        """)
    p = load_rig(path).propellant
    assert p.tank_pressure == pytest.approx(314.7 * 6894.757, rel=1e-6)
    assert p.inlet_temperature == pytest.approx(298.15)
    assert p.transport_delay == pytest.approx(0.015)


def test_with_overrides():
    rig = load_rig("ch2_vessel")
    changed = with_overrides(rig, {"products.gas.gamma": 1.3}, valve__discharge_coefficient=0.5)
    assert changed.products.gas.gamma == 1.3 and changed.valve.discharge_coefficient == 0.5
    assert changed._replace(products=rig.products, valve=rig.valve) == rig
    hotter = with_overrides(rig, {"products.exhaust_temperature": 453.15})
    assert hotter.products.saturated_liquid_enthalpy == pytest.approx(saturated_water_enthalpies(453.15)[0])
    with pytest.raises(ParameterError, match="valve.max_area"):
        with_overrides(rig, {"valve.max_area": -1e-6})
    with pytest.raises(ParameterError, match="valve.nonsense"):
        with_overrides(rig, {"valve.nonsense": 1.0})


def test_override_may_switch_from_diameters_to_areas(tmp_path):
    path = write(tmp_path, "areas.toml", """
        base = "festo_slt20"
        [cylinder]
        area_a = "3.10 cm^2"
        area_b = "2.60 cm^2"
        """)
    cyl = load_rig(path).cylinder
    assert (cyl.area_a, cyl.area_b, cyl.rod_area) == pytest.approx((3.10e-4, 2.60e-4, 0.50e-4))


def test_cache_sees_edits(tmp_path):
    path = write(tmp_path, "edit.toml", 'base = "festo_slt20"\n[load]\nmass = "5 kg"\n')
    assert load_rig(path).load.mass == 5.0
    path.write_text('base = "festo_slt20"\n[load]\nmass = "6 kg"\n')
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    assert load_rig(path).load.mass == 6.0


# --------------------------------------------------------------------------- errors name file and key

BAD_OVERRIDES = [
    ("[valve]\nflow = \"1 mm^2\"\n", "valve.flow", "unknown key"),
    ("[turbo]\nboost = \"1 bar\"\n", "turbo.boost", "unknown section"),
    ("[valve]\nmax_area = \"2 mm\"\n", "valve.max_area", "wrong dimension"),
    ("[valve]\nmax_area = \"two mm^2\"\n", "valve.max_area", "cannot parse"),
    ("[valve]\nmax_area = \"0 mm^2\"\n", "valve.max_area", "positive"),
    ("[cylinder]\ndead_volume_a = \"-1 cm^3\"\n", "cylinder.dead_volume_a", "positive"),
    ("[cylinder]\nstroke = \"150 mm gauge\"\n", "cylinder.stroke", "gauge"),
    ("[load]\nmass = 4.1\n", "load.mass", "needs a unit"),
    ("[valve]\ndischarge_coefficient = 1.2\n", "valve.discharge_coefficient", "(0, 1]"),
    ("[valve]\noverlap = \"2 mm\"\n", "valve.overlap", "max_spool"),
    ("[gas]\ngamma = 0.9\n", "gas.gamma", "(1, 5/3]"),
    ("supply_pressure = \"50 kPa\"\n", "supply_pressure", "above atmospheric"),
    ("[load]\nmass = { value = \"4 kg\", note = \"x\" }\n", "load.mass", "unknown field"),
    ("[load]\nmass = true\n", "load.mass", "quantity string"),
    ("[cylinder]\narea_a = \"3 cm^2\"\nbore = \"20 mm\"\n", "cylinder.area_a", "either bore"),
    ("kind = \"chemofluidic\"\n", "kind", "differs"),
    ("[gas]\ntemperature = \"nan K\"\n", "gas.temperature", "finite"),
]


@pytest.mark.parametrize("body, key, problem", BAD_OVERRIDES)
def test_bad_values_name_file_and_key(tmp_path, body, key, problem):
    path = write(tmp_path, "bad.toml", 'base = "festo_slt20"\n' + body)
    with pytest.raises(ParameterError) as info:
        load_rig(path)
    message = str(info.value)
    assert str(path) in message and key in message and problem in message
    assert info.value.key == key and Path(info.value.path) == path


BAD_CHEMO = [
    ("[products]\nwall_temperature_difference = \"150 degC\"\n", "products.wall_temperature_difference",
     "temperature difference"),
    ("[products]\nexhaust_temperature = \"700 K\"\n", "products.exhaust_temperature", "saturation range"),
    ("[propellant]\ncatalyst_heat_loss = 1.0\n", "propellant.catalyst_heat_loss", "[0, 1)"),
    ("[propellant]\nactivation_energy = \"106.9 kJ/kg\"\n", "propellant.activation_energy", "wrong dimension"),
    ("[propellant]\ntank_pressure = \"0.5 bar gauge\"\nmass_fraction_h2o2 = 0.7\n",
     "propellant.tank_pressure", None),
]


@pytest.mark.parametrize("body, key, problem", BAD_CHEMO)
def test_bad_chemofluidic_values(tmp_path, body, key, problem):
    path = write(tmp_path, "bad_chemo.toml", 'base = "ch2_vessel"\n' + body)
    if problem is None:  # a valid gauge value: 0.5 bar gauge is above atmospheric
        assert load_rig(path).propellant.tank_pressure == pytest.approx(0.5e5 + ATM)
        return
    with pytest.raises(ParameterError) as info:
        load_rig(path)
    assert str(path) in str(info.value) and key in str(info.value) and problem in str(info.value)


def test_missing_key_names_the_file(tmp_path):
    text = (RIGS_DIRECTORY / "festo_slt20.toml").read_text()
    lines = [line for line in text.splitlines() if not line.startswith("coulomb_friction")]
    path = write(tmp_path, "incomplete.toml", "\n".join(lines))
    with pytest.raises(ParameterError, match=r"incomplete\.toml: load\.coulomb_friction: missing"):
        load_rig(path)


def test_error_in_a_base_file_names_the_base(tmp_path):
    base = write(tmp_path, "base.toml", 'base = "festo_slt20"\n[valve]\nmax_area = "1 kg"\n')
    child = write(tmp_path, "child.toml", 'base = "base.toml"\n')
    with pytest.raises(ParameterError) as info:
        load_rig(child)
    assert Path(info.value.path) == base and info.value.key == "valve.max_area"


@pytest.mark.parametrize("text, key, problem", [
    ('base = "no_such_rig"\n', "base", "not found"),
    ('description = "x"\n', "kind", "missing"),
    ('kind = "hydraulic"\natmospheric_pressure = "1 bar"\n', "kind", "unknown kind"),
    ("kind = 'pneumatic\n", "(syntax)", "not valid TOML"),
    ("kind = 3\n", "kind", "must be a string"),
])
def test_file_level_errors(tmp_path, text, key, problem):
    path = write(tmp_path, "broken.toml", text)
    with pytest.raises(ParameterError) as info:
        load_rig(path)
    assert str(path) in str(info.value) and info.value.key == key and problem in str(info.value)


def test_circular_base(tmp_path):
    write(tmp_path, "a.toml", 'base = "b.toml"\n')
    write(tmp_path, "b.toml", 'base = "a.toml"\n')
    with pytest.raises(ParameterError, match="circular"):
        load_rig(tmp_path / "a.toml")


def test_unknown_rig_name_lists_the_packaged_ones():
    with pytest.raises(ParameterError, match="festo_slt20"):
        load_rig("festo_slt99")
    assert math.isnan(load_rig("ch2_vessel").products._field_defaults["saturated_liquid_enthalpy"])
