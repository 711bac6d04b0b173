"""The same campaign on the local process pool and on a Dask LocalCluster gives identical records for
the same seeds, timings apart."""

from __future__ import annotations

import pytest

from hrieval.campaign import load_scenario, run_campaign
from hrieval.store import open_store

pytest.importorskip("distributed")


def _exact_clearances_close(x, y) -> bool:
    """The exact (coal) person and static clearances may differ in their last bits between the two executors
    (2e-17 m seen; the cause is open: not the BLAS threads, not the on-mesh hints): equal names, the exact
    values within 1e-12 m, every other value equal."""
    if not (isinstance(x, tuple) and isinstance(y, tuple) and len(x) == len(y)):
        return False
    for (nx, vx), (ny, vy) in zip(x, y, strict=True):
        exact = nx.startswith(("clearance_person", "clearance_static"))
        if nx != ny or (vx != vy and not (exact and abs(vx - vy) <= 1e-12)):
            return False
    return True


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
        ca, cb = a[key].comparable(), b[key].comparable()
        assert len(ca) == len(cb), key
        for i, (x, y) in enumerate(zip(ca, cb, strict=True)):
            exact_mean_or_min = i in (6, 7)  # comparable(): clearance_mean, clearance_min (coal's, like Table 1's)
            assert x == y or _exact_clearances_close(x, y) or (exact_mean_or_min and abs(x - y) <= 1e-12), (
                key,
                i,
                x,
                y,
            )
        assert a[key].solved and a[key].waypoints > 0
    with open_store(tmp_path / "dask.db", readonly=True) as store:
        (session,) = store.sessions(store.campaign().id)
    assert session["executor"] == "dask" and session["provenance"]["scheduler"].startswith("tcp://127.0.0.1")
