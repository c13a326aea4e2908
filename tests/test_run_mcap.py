"""The vectorised MCAP writer of the run outputs (pipeline.run.write_derived_mcap)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.errors import BadInputError
from pipeline.log import CHANNELS
from pipeline.logformat import COMPACT_DECIMALS, read_mcap_native
from pipeline.run import write_derived_mcap


def _columns(n=5000, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    cols = {
        "position": 0.075 + 0.03 * np.sin(2 * np.pi * t) + 1e-6 * rng.standard_normal(n),
        "pressure_a": 4e5 + 1e5 * rng.standard_normal(n),
        "valve_area": 1e-6 * np.sin(7 * t),
        "observer/energy/pressure_b": -np.abs(1e5 * rng.standard_normal(n)) + 1e6,  # large values
        "condition/acceleration": 3.0 * rng.standard_normal(n),  # negative and small values
    }
    cols["pressure_a"][[3, 17, n - 7]] = np.nan  # absent samples
    return t, cols


def _read(path):
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        msgs = {}
        for _, channel, message in reader.iter_messages():
            msgs.setdefault(channel.topic, []).append((message.log_time, message.sequence,
                                                       json.loads(message.data)["value"], message.data))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    return summary, msgs, meta


def test_native_layout_round_trip_through_read_mcap_native(tmp_path):
    t, cols = _columns()
    md = {"rig": "festo_slt20", "experiment": "x", "seed": 3, "gains": {"k": [1, 2.5]}}
    path = write_derived_mcap(cols, t, tmp_path / "native.mcap", md, prefix="", format_name="pipeline-native-mcap",
                              warnings=["w1"], completeness="complete")
    log = read_mcap_native(path)
    assert log.metadata["seed"] == 3 and log.metadata["gains"] == {"k": [1, 2.5]}
    assert log.warnings == ["w1"] and log.completeness == "complete"
    np.testing.assert_allclose(log.time, t, rtol=0, atol=1e-12)
    for name, values in cols.items():
        step = 10.0 ** -COMPACT_DECIMALS[CHANNELS[name].unit]
        got = log.channel(name)
        assert np.array_equal(np.isnan(got), np.isnan(values))
        ok = ~np.isnan(values)
        # fixed decimals: within half a unit of the last decimal (plus float rounding of the product)
        assert np.max(np.abs(got[ok] - values[ok])) <= 0.5 * step + 4e-16 * np.max(np.abs(values[ok]))


def test_prefixed_topics_statistics_and_text(tmp_path):
    t, cols = _columns(n=40000)  # several 1 MiB chunks
    path = write_derived_mcap(cols, t, tmp_path / "d.mcap", {"rig": "festo_slt20"}, chunk_size=256 * 1024)
    summary, msgs, meta = _read(path)
    assert {c.topic for c in summary.channels.values()} == {f"/derived/{c}" for c in cols}
    assert all(c.message_encoding == "json" for c in summary.channels.values())
    assert {s.name for s in summary.schemas.values()} == {f"pipeline.Sample[{CHANNELS[c].unit}]" for c in cols}
    assert len(summary.chunk_indexes) > 2
    assert summary.statistics.message_count == sum(int(np.isfinite(v).sum()) for v in cols.values())
    assert meta["pipeline.logformat"]["format"] == "pipeline-derived-mcap"
    for name, values in cols.items():
        got = msgs[f"/derived/{name}"]
        assert [g[1] for g in got] == list(range(len(got)))  # per-channel sequence
        times = np.array([g[0] for g in got])
        assert np.array_equal(times, np.rint(t[np.isfinite(values)] * 1e9).astype(np.int64))
    # the text is "%.nf" of the value for these (no ties)
    a = msgs["/derived/condition/acceleration"][:200]
    vals = cols["condition/acceleration"][:200]
    assert [m[3] for m in a] == [b'{"value":%s}' % (b"%.6f" % v) for v in vals]


def test_time_order_across_channels(tmp_path):
    t, cols = _columns(n=300)
    path = write_derived_mcap(cols, t, tmp_path / "o.mcap", {})
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        stamps = [m.log_time for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]
    assert stamps == sorted(stamps)


def test_no_columns_still_a_valid_file(tmp_path):
    path = write_derived_mcap({}, np.arange(10) * 1e-3, tmp_path / "e.mcap", {"rig": "x"})
    summary, msgs, _ = _read(path)
    assert msgs == {} and summary.statistics.message_count == 0


def test_refuses_bad_input(tmp_path):
    t = np.arange(5) * 1e-3
    with pytest.raises(BadInputError):
        write_derived_mcap({"not/a/channel": np.zeros(5)}, t, tmp_path / "x.mcap", {})
    with pytest.raises(BadInputError):
        write_derived_mcap({"position": np.zeros(5)}, np.zeros(5), tmp_path / "x.mcap", {})
    with pytest.raises(BadInputError):
        write_derived_mcap({"pressure_a": np.full(5, 1e14)}, t, tmp_path / "x.mcap", {})
    assert not (tmp_path / "x.mcap").exists()
