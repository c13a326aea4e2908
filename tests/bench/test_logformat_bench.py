"""The ``logformat`` bench area at its smallest scale: structure and the size relation, never speed."""

from pipeline.bench import suite


def test_logformat_area_reports_sizes_and_both_readers(tmp_path):
    out = suite.run_suite(tmp_path, ["logformat"], scale=0.01)  # one 8 s tile
    r = out["results"]["logformat"]
    b = r["bytes"]
    # sizes are deterministic (fixed data, fixed zstd levels): v2 is the smallest, message indexes cost in v1
    assert b["v2"] < b["v1_without_message_indexes"] / 2.5 < b["v1"] / 2.5
    assert 0.5 < r["message_index_share_of_v1"] < 0.8
    assert set(r["read_log_s"]) == set(r["read_mcap_native_s"]) == {"v1", "v2"}
    assert suite.format_area("logformat", r)
