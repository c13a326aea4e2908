"""Issue 10 item 8: thousands separators, ISO-8601 and epoch time, the time unit guessed where unambiguous."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.ingest import read_log
from pipeline.ingest.errors import ChannelUnitError, ConfigError


def _w(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_thousands_separator(tmp_path):
    log = _w(tmp_path, "th.csv", "time;position [mm]\n1.003.000;1,5\n1.003.010;1,6\n1.003.020;1.001,7\n")
    cfg = _w(tmp_path, "th.toml", '[csv]\nthousands = "."\n[time]\nunit = "ms"\n')
    out = read_log(log, cfg)
    np.testing.assert_allclose(out.time, [1003.0, 1003.01, 1003.02])
    np.testing.assert_allclose(out.channel("position"), [1.5e-3, 1.6e-3, 1.0017])
    with pytest.raises(ConfigError, match="csv.thousands"):
        read_log(log, _w(tmp_path, "bad.toml", '[csv]\nthousands = ","\ndecimal = ","\ndelimiter = ";"\n'))


def test_iso_8601_time_column(tmp_path):
    text = ("timestamp,position [m]\n2024-05-01T12:00:00.000+02:00,0.1\n2024-05-01T12:00:00.010+02:00,0.2\n"
            "2024-05-01T12:00:00.030+02:00,0.3\n")
    log = read_log(_w(tmp_path, "iso.csv", text))
    np.testing.assert_allclose(log.time, [0.0, 0.01, 0.03])
    assert log.metadata["time_origin_ns"] == 1714557600_000_000_000  # 10:00 UTC
    assert any("ISO-8601" in w for w in log.warnings)


def test_epoch_seconds_and_milliseconds(tmp_path):
    for unit, scale in (("s", 1.0), ("ms", 1e3)):
        text = "t,position [m]\n" + "".join(f"{(1714564800.0 + k * 0.01) * scale:.3f},{k}\n" for k in range(5))
        log = read_log(_w(tmp_path, f"ep_{unit}.csv", text))
        np.testing.assert_allclose(log.time, np.arange(5) * 0.01, atol=1e-6)
        assert log.metadata["time_origin_ns"] == pytest.approx(1714564800e9, abs=1e3)
        assert any(f"epoch timestamps in {unit}" in w for w in log.warnings)


def test_time_unit_guessed_only_when_one_unit_fits(tmp_path):
    log = read_log(_w(tmp_path, "ms.csv", "time,position [m]\n0,1\n10,2\n20,3\n30,4\n"))
    np.testing.assert_allclose(log.time, [0.0, 0.01, 0.02, 0.03])
    assert any("'ms' guessed" in w for w in log.warnings)
    log = read_log(_w(tmp_path, "name.csv", "t_us,position [m]\n0,1\n100,2\n200,3\n"))
    np.testing.assert_allclose(log.time, [0.0, 1e-4, 2e-4])
    with pytest.raises(ChannelUnitError, match=r"fits s and ms .*write 'time \[s\]'"):
        read_log(_w(tmp_path, "amb.csv", "time,position [m]\n0,1\n0.1,2\n0.2,3\n"))
