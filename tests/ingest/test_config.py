"""Rig configs: parsing, errors naming file and key, and unit conversions through a config.

Expected values come from the unit definitions, not from pint: 1 lbf =
4.4482216152605 N and 1 in = 0.0254 m exactly, 1 bar = 1e5 Pa, standard
atmosphere 101325 Pa.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.ingest import read_log
from pipeline.ingest.config import CONFIG_DIR, load_config, parse_config, same_unit
from pipeline.ingest.errors import ChannelUnitError, ConfigError, MissingChannelError, UnknownTopicError

PSI = 4.4482216152605 / 0.0254**2  # Pa
ATM = 101325.0


def _csv(tmp_path, text: str, name: str = "run.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _toml(tmp_path, text: str, name: str = "rig.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ------------------------------------------------------------------ conversions


@pytest.mark.parametrize(
    ("unit", "extra", "raw", "expected", "gauge"),
    [
        ("psi", {}, 100.0, 100.0 * PSI, False),
        ("psig", {}, 100.0, 100.0 * PSI + ATM, True),
        ("psi", {"gauge": True}, 100.0, 100.0 * PSI + ATM, True),
        ("psia", {}, 100.0, 100.0 * PSI, False),
        ("bar", {}, 6.2, 6.2e5, False),
        ("barg", {}, 6.2, 6.2e5 + ATM, True),
        ("kPa gauge", {}, 620.0, 620e3 + ATM, True),
        ("kPa", {"gauge": True, "atmospheric_pressure": "98.0 kPa"}, 620.0, 620e3 + 98e3, True),
        ("MPa", {}, 2.07, 2.07e6, False),
    ],
)
def test_pressure_units_through_a_config(tmp_path, unit, extra, raw, expected, gauge):
    path = _csv(tmp_path, f"t,p\n0,{raw!r}\n1,{raw!r}\n")
    config = parse_config({"time": {"source": "t", "unit": "s"},
                           "channels": {"pressure_a": {"source": "p", "unit": unit, **extra}}})
    log = read_log(path, config)
    assert log.channel("pressure_a") == pytest.approx([expected, expected], rel=1e-12)
    info = log.metadata["channels"]["pressure_a"]
    assert info["source_unit"] == unit and info["unit"] == "Pa"
    assert info.get("gauge", False) is gauge


def test_gauge_flag_recorded_with_its_atmosphere(tmp_path):
    path = _csv(tmp_path, "t,p\n0,10\n")
    config = parse_config({"atmospheric_pressure": "14.5 psi", "time": {"source": "t", "unit": "s"},
                           "channels": {"pressure_b": {"source": "p", "unit": "psig"}}})
    log = read_log(path, config)
    assert log.channel("pressure_b")[0] == pytest.approx((10.0 + 14.5) * PSI, rel=1e-12)
    info = log.metadata["channels"]["pressure_b"]
    assert info["gauge"] is True and info["atmospheric_pressure"] == pytest.approx(14.5 * PSI, rel=1e-12)


@pytest.mark.parametrize(
    ("channel", "unit", "raw", "expected"),
    [
        ("position", "mm", 12.5, 0.0125),
        ("position", "in", 4.0, 0.1016),
        ("velocity", "mm/s", 250.0, 0.25),
        ("velocity", "in/s", 10.0, 0.254),
        ("acceleration", "mm/s^2", 4500.0, 4.5),
        ("valve_area", "mm^2", 2.38, 2.38e-6),
        ("mass_flow_inlet", "g/s", 1.5, 1.5e-3),
    ],
)
def test_length_and_derived_units_through_a_config(tmp_path, channel, unit, raw, expected):
    path = _csv(tmp_path, f"t,x\n0,{raw!r}\n")
    config = parse_config({"time": {"source": "t", "unit": "s"}, "channels": {channel: {"source": "x", "unit": unit}}})
    assert read_log(path, config).channel(channel)[0] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(("unit", "raw", "seconds"), [("ms", 2.5, 0.0025), ("us", 1500.0, 0.0015), ("min", 1.0, 60.0)])
def test_time_unit_from_the_config(tmp_path, unit, raw, seconds):
    path = _csv(tmp_path, f"t,x\n0,1\n{raw!r},2\n")
    config = parse_config({"time": {"source": "t", "unit": unit}, "channels": {"position": {"source": "x", "unit": "m"}}})
    assert read_log(path, config).time.tolist() == pytest.approx([0.0, seconds], rel=1e-15)


def test_volts_calibrations(tmp_path):
    # potentiometer 100 mm over 0..10 V centred at 5 V; transducer 0..10 V = 0..200 psig; 5 V tank sensor in bar
    path = _csv(tmp_path, "t,pot,pa,tank\n0,0.0,0.0,1.0\n1,5.0,2.5,2.0\n2,10.0,10.0,4.5\n")
    config = parse_config(
        {
            "time": {"source": "t", "unit": "s"},
            "channels": {
                "position": {"source": "pot", "unit": "V", "calibration": {"gain": "10 mm/V", "offset": "-50 mm"}},
                "pressure_a": {"source": "pa", "unit": "V", "gauge": True,
                               "calibration": {"gain": "20 psi/V", "offset": "0 psi"}},
                "pressure_tank": {"source": "tank", "unit": "mV",
                                  "calibration": {"gain": "2 bar/V", "offset": "-1 barg"}},
            },
        }
    )
    log = read_log(path, config)
    assert log.channel("position") == pytest.approx([-0.05, 0.0, 0.05], rel=1e-12, abs=1e-15)
    assert log.channel("pressure_a") == pytest.approx([ATM, 50 * PSI + ATM, 200 * PSI + ATM], rel=1e-12)
    # mV raw with a bar/V gain: 1 mV -> 2e-3 bar; offset -1 bar gauge -> absolute via the atmosphere
    expected_tank = [2e-3 * v * 1e5 - 1e5 + ATM for v in (1.0, 2.0, 4.5)]
    assert log.channel("pressure_tank") == pytest.approx(expected_tank, rel=1e-12)
    cal = log.metadata["channels"]["position"]["calibration"]
    assert cal["gain"] == "10 mm/V" and cal["scale_si"] == pytest.approx(0.01, rel=1e-15)
    assert log.metadata["channels"]["pressure_tank"]["gauge"] is True


def test_config_unit_must_agree_with_the_header(tmp_path):
    path = _csv(tmp_path, "time [s],pos [mm]\n0,1\n")
    agree = parse_config({"channels": {"position": {"source": "pos", "unit": "millimeter"}}})
    assert read_log(path, agree).channel("position")[0] == pytest.approx(1e-3, rel=1e-15)
    clash = parse_config({"channels": {"position": {"source": "pos", "unit": "in"}}})
    with pytest.raises(ChannelUnitError, match=r"'position'.*'mm'.*'in'"):
        read_log(path, clash)
    time_clash = parse_config({"time": {"unit": "ms"}, "channels": {"position": {"source": "pos"}}})
    with pytest.raises(ChannelUnitError, match=r"time column 'time'.*\[s\].*'ms'"):
        read_log(path, time_clash)


def test_header_unit_used_when_the_config_gives_none(tmp_path):
    path = _csv(tmp_path, "time [s],P1 [psig]\n0,0\n")
    config = parse_config({"channels": {"pressure_supply": {"source": "P1"}}})
    assert read_log(path, config).channel("pressure_supply")[0] == pytest.approx(ATM, rel=1e-15)


def test_same_unit():
    assert same_unit("ms", "millisecond") and same_unit("psig", "psi gauge") and same_unit("kPa", "kilopascal")
    assert not same_unit("psi", "psig") and not same_unit("degC", "K") and not same_unit("mm", "m")


# ------------------------------------------------------------------ mapping rules


def test_unknown_column_with_a_config_is_an_error_naming_it(tmp_path):
    path = _csv(tmp_path, "time [s],pos [m],mystery [V],other [V]\n0,1,2,3\n")
    config = parse_config({"channels": {"position": {"source": "pos"}}})
    with pytest.raises(UnknownTopicError) as info:
        read_log(path, config)
    assert "'mystery'" in str(info.value) and "'other'" in str(info.value) and "ignore" in str(info.value)
    ignoring = parse_config({"channels": {"position": {"source": "pos"}}, "ignore": ["mystery", "other"]})
    log = read_log(path, ignoring)
    assert list(log.data.columns) == ["position"]
    assert log.metadata["ignored_sources"] == ["mystery", "other"]


def test_unknown_column_without_config_is_dropped_with_a_warning(tmp_path):
    path = _csv(tmp_path, "time [s],position [m],mystery [V]\n0,1,2\n")
    log = read_log(path)
    assert list(log.data.columns) == ["position"]
    assert log.metadata["dropped_sources"] == ["mystery"]
    assert any("mystery" in w for w in log.warnings)


def test_no_canonical_column_without_config(tmp_path):
    path = _csv(tmp_path, "time [s],a [V],b [V]\n0,1,2\n")
    with pytest.raises(UnknownTopicError, match=r"no source is a canonical channel.*'a', 'b'.*rig config"):
        read_log(path)


def test_native_names_pass_through_a_config_unless_disabled(tmp_path):
    path = _csv(tmp_path, "time [s],position [m],pa [kPa]\n0,1,100\n")
    config = parse_config({"channels": {"pressure_a": {"source": "pa"}}})
    assert list(read_log(path, config).data.columns) == ["position", "pressure_a"]
    strict = parse_config({"native_names": False, "channels": {"pressure_a": {"source": "pa"}}})
    with pytest.raises(UnknownTopicError, match="'position'"):
        read_log(path, strict)


def test_mapped_source_missing_from_the_file_warns_and_required_fails(tmp_path):
    path = _csv(tmp_path, "time [s],pos [m]\n0,1\n")
    config = parse_config({"channels": {"position": {"source": "pos"}, "pressure_a": {"source": "pa", "unit": "Pa"}}})
    log = read_log(path, config)
    assert any("'pressure_a'" in w and "'pa'" in w for w in log.warnings)
    required = _toml(tmp_path, 'required = ["position", "pressure_a"]\n[channels.position]\nsource = "pos"\n'
                               '[channels.pressure_a]\nsource = "pa"\nunit = "Pa"\n')
    with pytest.raises(MissingChannelError) as info:
        read_log(path, required)
    assert "rig.toml" in str(info.value) and "pressure_a" in str(info.value) and str(path) in str(info.value)


def test_rig_metadata_from_the_config(tmp_path):
    path = _csv(tmp_path, "# meta.rig: \"old\"\ntime [s],position [m]\n0,1\n")
    config = parse_config({"rig": {"name": "festo_slt20", "experiment": "step", "operator": "lab"}})
    log = read_log(path, config)
    assert log.metadata["rig"] == "festo_slt20" and log.metadata["experiment"] == "step"
    assert log.metadata["operator"] == "lab"
    assert any("'rig'" in w and "festo_slt20" in w for w in log.warnings)


# ------------------------------------------------------------------ shipped examples


def test_example_configs_parse():
    names = sorted(p.stem for p in CONFIG_DIR.glob("*.toml"))
    assert {"lab_daq_semicolon", "mcap_state_message"} <= set(names)
    for name in names:
        config = load_config(name)
        assert config.path.name == f"{name}.toml" and config.channels and config.required


def test_example_lab_daq_config_reads_its_layout(tmp_path):
    # The layout the config's comments describe: ms; pot V; pa psig; pb psig; reservoir psig; inlet 0/1; status
    lines = ["0;0.0;0.0;0.0;100.0;0;7", "1;5.0;95.12;88.4;243.7;1;7", "2;10.0;200.0;150.0;250.0;0;7"]
    path = _csv(tmp_path, "\n".join(lines) + "\n", "daq.csv")
    log = read_log(path, "lab_daq_semicolon")
    assert log.time.tolist() == pytest.approx([0.0, 0.001, 0.002], abs=1e-18)
    assert log.channel("position") == pytest.approx([0.0, 0.05, 0.1], rel=1e-12, abs=1e-15)
    assert log.channel("pressure_a") == pytest.approx([ATM, 95.12 * PSI + ATM, 200 * PSI + ATM], rel=1e-12)
    assert log.channel("pressure_b") == pytest.approx([ATM, 88.4 * PSI + ATM, 150 * PSI + ATM], rel=1e-12)
    assert log.channel("pressure_reservoir") == pytest.approx([100 * PSI + ATM, 243.7 * PSI + ATM, 250 * PSI + ATM],
                                                              rel=1e-12)
    assert log.channel("inlet_valve").tolist() == [0.0, 1.0, 0.0]
    assert log.metadata["rig"] == "ch4_centralized"
    assert log.metadata["ignored_sources"] == ["daq_status"]
    assert log.metadata["config_file"].endswith("lab_daq_semicolon.toml")


# ------------------------------------------------------------------ config errors


@pytest.mark.parametrize(
    ("text", "key", "fragment"),
    [
        ("this is = = not toml", "", "not valid TOML"),
        ("bogus = 1\n", "bogus", "unknown key"),
        ("[channels.flux_capacitor]\nsource = 'x'\n", "channels.flux_capacitor", "not a canonical channel"),
        ("[channels.position]\nunit = 'mm'\n", "channels.position", "says nowhere"),
        ("[channels.position]\nsource = 'x'\nunit = 'blargh'\n", "channels.position.unit", "blargh"),
        ("[channels.position]\nsource = 'x'\nunit = 'Pa'\n", "channels.position.unit", "channel 'position' is in m"),
        ("[channels.position]\nsource = 'x'\nunit = 'mm'\ngauge = true\n", "channels.position.gauge", "pressure"),
        ("[channels.position]\nsource = 'x'\ncalibration = { gain = '10 mm/V' }\n", "channels.position.unit",
         "needs the unit of its raw values"),
        ("[channels.position]\nsource = 'x'\nunit = 'V'\ncalibration = { gain = '10 kPa/V' }\n",
         "channels.position.calibration", "not convertible to m"),
        ("[channels.position]\nsource = 'x'\nunit = 'V'\ncalibration = { gain = '10 mm/V', offset = '1 s' }\n",
         "channels.position.calibration", "offset unit"),
        ("[channels.position]\nsource = 'x'\nunit = 'V'\ncalibration = { offset = '1 mm' }\n",
         "channels.position.calibration.gain", "missing"),
        ("[channels.position]\nsource = 'x'\nunit = 'V'\ncalibration = { gain = 'ten mm/V' }\n",
         "channels.position.calibration.gain", "not '<number> <unit>'"),
        ("[channels.position]\nsource = 'x'\nsurce = 'y'\n", "channels.position.surce", "unknown key"),
        ("[channels.position]\nsource = 'x'\n[channels.velocity]\nsource = 'x'\n", "channels.velocity",
         "same source"),
        ("[time]\nunit = 'm'\n", "time.unit", "not a unit of time"),
        ("[csv]\ndelimiter = '|'\n", "csv.delimiter", "choose"),
        ("[csv]\ndelimiter = ','\ndecimal = ','\n", "csv.decimal", "another delimiter"),
        ("required = ['position', 'warp_drive']\n", "required[1]", "not a canonical channel"),
        ("required = 'position'\n", "required", "list of strings"),
        ("atmospheric_pressure = '-5 kPa'\n", "atmospheric_pressure", "positive"),
        ("format_version = 2\n", "format_version", "format_version = 1"),
        ("[mcap.topics.'/daq']\ntime_unit = 'fortnights'\n", "mcap", "time_unit"),
    ],
)
def test_config_errors_name_file_and_key(tmp_path, text, key, fragment):
    path = _toml(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert str(path) in message and fragment in message, message
    if key:
        assert f"'{key}'" in message, message


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read the rig config"):
        load_config(tmp_path / "nope.toml")


def test_config_column_beyond_the_file(tmp_path):
    path = _csv(tmp_path, "0,1\n1,2\n")
    config = parse_config({"csv": {"header": False}, "time": {"column": 5, "unit": "s"}})
    with pytest.raises(ConfigError, match=r"'time.column'.*5.*2 columns"):
        read_log(path, config)


def test_config_values_are_si_once_parsed():
    config = parse_config({"atmospheric_pressure": "1 bar",
                           "channels": {"pressure_a": {"source": "p", "unit": "psig"},
                                        "position": {"source": "x", "unit": "V",
                                                     "calibration": {"gain": "2.54 cm/V", "offset": "1 in"}}}})
    assert config.atmospheric_pressure == 1e5
    assert config.channels["pressure_a"].atmospheric_pressure == 1e5
    cal = config.channels["position"].calibration
    assert cal.scale == pytest.approx(0.0254, rel=1e-15) and cal.offset_si == pytest.approx(0.0254, rel=1e-15)
    assert np.isfinite(cal.scale)
