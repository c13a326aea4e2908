"""suggest-config on six differently shaped foreign files (pandas, csv and numpy writers), each checked by reading
the log with the draft: the right channels, in SI, equal to the values written."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.ingest import read_log
from pipeline.ingest.suggest import suggest_config

ATM = 101325.0


def _signals(rate: float, seconds: float = 4.0):
    t = np.arange(int(rate * seconds)) / rate
    x = 0.05 + 0.03 * np.sin(2 * np.pi * 0.5 * t)              # m
    vented = np.clip(t / 0.5 - 1.0, 0.0, 1.0)                   # chambers at the atmosphere for the first 0.5 s
    pa = ATM + vented * (3e5 + 1e5 * np.sin(2 * np.pi * 0.5 * t))  # Pa abs
    pb = ATM + vented * (2e5 - 0.8e5 * np.sin(2 * np.pi * 0.5 * t))
    f = 40.0 * np.sin(2 * np.pi * 0.5 * t + 0.3)                # N
    return t, x, pa, pb, f


def _pandas_comma_absolute_bar(path: Path):
    t, x, pa, pb, f = _signals(1000.0)
    pd.DataFrame({"time [s]": t, "x [mm]": x * 1e3, "p1 [bar]": pa / 1e5, "p2 [bar]": pb / 1e5,
                  "force [N]": f}).to_csv(path, index=False, float_format="%.6f")
    return {"position": x, "pressure_a": pa, "pressure_b": pb, "force": f}, {"pressure_a": False}


def _csv_semicolon_decimal_comma_german(path: Path):
    t, x, pa, _, f = _signals(200.0)
    with open(path, "w", newline="") as stream:
        w = csv.writer(stream, delimiter=";")
        w.writerow(["Zeit (ms)", "Weg (mm)", "Druck_A (kPa)", "Kraft (N)"])
        for row in zip(t * 1e3, x * 1e3, (pa - ATM) / 1e3, f):
            w.writerow([f"{v:.4f}".replace(".", ",") for v in row])
    return {"position": x, "pressure_a": pa, "force": f}, {"pressure_a": True}


def _numpy_tab_microseconds_psi(path: Path):
    t, x, pa, pb, _ = _signals(10_000.0, 1.0)
    spool = 0.2e-3 * np.sin(2 * np.pi * 3 * t)
    data = np.column_stack((t * 1e6, x, (pa - ATM) / 6894.757293168, (pb - ATM) / 6894.757293168, spool * 1e3))
    np.savetxt(path, data, delimiter="\t", fmt="%.6f", header="t_us\tpos_m\tpa_psi\tpb_psi\tspool_mm", comments="")
    return {"position": x, "pressure_a": pa, "pressure_b": pb, "spool_position": spool}, {"pressure_a": True}


def _pandas_headerless_20hz(path: Path):
    t, x, pa, _, _ = _signals(20.0, 10.0)
    pd.DataFrame({"t": t, "p": (pa - ATM) / 1e5, "x": x * 1e3}).to_csv(path, index=False, header=False,
                                                                        float_format="%.6f")
    return {"pressure_a": pa, "position": x}, {"pressure_a": True}


def _csv_epoch_position_first(path: Path):
    t, x, pa, _, _ = _signals(500.0)
    supply = np.full(t.size, ATM + 6e5)
    with open(path, "w", newline="") as stream:
        w = csv.writer(stream)
        w.writerow(["x_mm", "timestamp", "supply [kPa]", "p_a [kPa]"])
        for row in zip(x * 1e3, 1714564800.0 + t, supply / 1e3, pa / 1e3):
            w.writerow([f"{row[0]:.5f}", f"{row[1]:.4f}", f"{row[2]:.4f}", f"{row[3]:.4f}"])
    return {"position": x, "pressure_supply": supply, "pressure_a": pa}, {"pressure_a": False}


def _pandas_iso_tab_inches(path: Path):
    t, x, pa, _, _ = _signals(50.0)
    stamps = pd.Timestamp("2024-05-01T12:00:00+02:00") + pd.to_timedelta(t, unit="s")
    pd.DataFrame({"time": [s.isoformat(timespec="milliseconds") for s in stamps], "position [in]": x / 0.0254,
                  "pa [psig]": (pa - ATM) / 6894.757293168}).to_csv(path, sep="\t", index=False, float_format="%.6f")
    return {"position": x, "pressure_a": pa}, {}


SHAPES = [_pandas_comma_absolute_bar, _csv_semicolon_decimal_comma_german, _numpy_tab_microseconds_psi,
          _pandas_headerless_20hz, _csv_epoch_position_first, _pandas_iso_tab_inches]


@pytest.mark.parametrize("writer", SHAPES, ids=[w.__name__.strip("_") for w in SHAPES])
def test_draft_reads_the_file_into_the_right_channels(tmp_path, writer):
    path = tmp_path / f"{writer.__name__.strip('_')}.csv"
    expected, gauges = writer(path)
    draft = suggest_config(path)
    for line in draft.text.splitlines():  # every mapped line says why
        if line.startswith("[channels."):
            assert "#" in line, line
    config = tmp_path / "draft.toml"
    config.write_text(draft.text)
    log = read_log(path, config)
    assert set(expected) <= set(log.data.columns), draft.text
    for name, values in expected.items():
        got = log.channel(name)
        tol = 1e-3 * (np.max(np.abs(values)) or 1.0)
        np.testing.assert_allclose(got, values, atol=tol, err_msg=f"{name}\n{draft.text}")
    for name, gauge in gauges.items():
        block = draft.text.split(f"[channels.{name}]")[1].split("[channels.")[0]
        assert (f"gauge = {'true' if gauge else 'false'}" in block), block
