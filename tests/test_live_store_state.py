"""A live run's stored end state is how it really ended, a bad time limit is refused before the run, and
``hrieval live --db`` refuses a missing folder as ``hrieval bench`` does (issue 16)."""

from __future__ import annotations

import pytest

from hrieval.cli import main
from hrieval.errors import PlanningError, StoreError
from hrieval.live.loop import LiveLoop, LoopConfig
from hrieval.live.session import build_live, run_live
from hrieval.live.storage import StoreSink
from hrieval.store import open_store


def _states(db):
    with open_store(db, readonly=True) as store:
        runs = [r[0] for r in store.conn.execute("SELECT state FROM dynamic_runs ORDER BY id")]
        sessions = [r[0] for r in store.conn.execute("SELECT state FROM sessions ORDER BY id")]
    return runs, sessions


def test_live_db_in_a_missing_folder_is_refused_and_not_created(tmp_path, capsys):
    target = tmp_path / "no" / "such" / "live.db"
    assert main(["live", "--db", str(target), "--iterations", "1", "--input", "ground_truth", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "does not exist" in err and str(target.parent) in err
    assert not (tmp_path / "no").exists()


@pytest.mark.parametrize("limit", [0.0, -1.0, float("nan")])
def test_a_time_limit_not_above_zero_is_refused_before_the_run(limit):
    with pytest.raises(PlanningError, match="time_limit_s .* > 0"):
        build_live("E1", "RRTConnect", input="ground_truth", iterations=1, config=LoopConfig(time_limit_s=limit))


@pytest.mark.parametrize(("ended", "session"), [("finished", "finished"), ("failed", "failed"), (None, "interrupted")])
def test_the_sink_stores_how_a_run_ended(tmp_path, ended, session):
    db = tmp_path / "r.db"
    sink = StoreSink(db)
    sink.begin_run("run-1", {"experiment": "E1", "planner": "RRTConnect", "input": "depth", "seed": 0})
    if ended is not None:
        sink.end_run("run-1", {"plans": 0}, state=ended)
    sink.close()
    assert _states(db) == ([ended or "interrupted"], [session])
    with pytest.raises(StoreError, match="valid: failed, finished, interrupted"):
        StoreSink(db).end_run("x", {}, state="done")


def test_a_live_run_that_raises_is_stored_as_failed(tmp_path, monkeypatch):
    db = tmp_path / "r.db"

    def crash(self):
        raise RuntimeError("planner blew up")

    monkeypatch.setattr(LiveLoop, "run", crash)
    with pytest.raises(RuntimeError, match="blew up"):
        run_live("E1", "RRTConnect", input="ground_truth", iterations=1, db_path=str(db))
    assert _states(db) == (["failed"], ["failed"])
