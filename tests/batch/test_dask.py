"""The Dask path (``scheduler=ADDRESS``) runs the same process_log and gives the same records as the local pool."""

from __future__ import annotations

import pytest

from batch_helpers import CSV, OTHER, PASSING, copy, strip_volatile
from pipeline.batch import BatchOptions, run_batch

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as c:
        yield c


def _inputs(tmp_path):
    root = tmp_path / "in"
    copy(PASSING, root)
    copy(CSV, root)
    (root / "empty.mcap").write_bytes(b"")
    return root


def test_dask_same_records_as_local_pool(tmp_path, cluster):
    root = _inputs(tmp_path)
    local = run_batch([root], tmp_path / "local", BatchOptions(workers=2, report=False, progress="none"))
    remote = run_batch([root], tmp_path / "dask", BatchOptions(scheduler=cluster.scheduler_address, report=False,
                                                               progress="none"))
    assert remote.status == local.status == 2
    assert strip_volatile(remote.summary["logs"]) == strip_volatile(local.summary["logs"])
    assert remote.summary["options"]["scheduler"] == cluster.scheduler_address
    assert (tmp_path / "dask" / "runs" / "ch2_cyl_1in_exhaust_mcap" / "summary.json").is_file()
    assert not (tmp_path / "dask" / ".tmp").exists()


def test_dask_timeout_enforced_in_a_killable_child(tmp_path, cluster):
    root = tmp_path / "in"
    copy(PASSING, root)
    copy(OTHER, root)
    result = run_batch([root], tmp_path / "out", BatchOptions(scheduler=cluster.scheduler_address, report=False,
                                                              timeout=0.01, progress="none"))
    assert [r["error"]["type"] for r in result.summary["logs"]] == ["LogTimeoutError"] * 2
