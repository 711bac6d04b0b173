"""The same campaign on the local process pool and on a Dask LocalCluster gives identical records for
the same seeds, timings apart."""

from __future__ import annotations

import pytest

from hrieval.campaign import load_scenario, run_campaign
from hrieval.store import open_store

pytest.importorskip("distributed")


def _records(db):
    with open_store(db, readonly=True) as store:
        return {r.key: r for r in store.records(store.campaign().id)}


@pytest.mark.filterwarnings("ignore")  # distributed's own deprecation / port warnings
def test_local_pool_and_dask_local_cluster_give_identical_records(tmp_path):
    scenario = load_scenario("paper_static", check_reach=False)
    kw = dict(runs=1, experiments=["E2"], planners=["RRTConnect", "KPIECE1"])
    local = run_campaign(scenario, db_path=tmp_path / "local.db", workers=1, **kw)
    dask = run_campaign(scenario, db_path=tmp_path / "dask.db", executor="dask", workers=2, **kw)
    assert local.config_hash == dask.config_hash and dask.executor == "dask" and dask.workers == 2
    a, b = _records(tmp_path / "local.db"), _records(tmp_path / "dask.db")
    assert set(a) == set(b) and len(a) == 4
    for key in a:
        assert a[key].comparable() == b[key].comparable(), key
        assert a[key].solved and a[key].waypoints > 0
    with open_store(tmp_path / "dask.db", readonly=True) as store:
        (session,) = store.sessions(store.campaign().id)
    assert session["executor"] == "dask" and session["provenance"]["scheduler"].startswith("tcp://127.0.0.1")
