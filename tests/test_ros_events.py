"""The ROS node's safety events are stored as they happen: a node killed with SIGKILL keeps them."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from hrieval.live.storage import read_events, read_records, read_runs

SCRIPT = textwrap.dedent(
    """
    import os, signal, sys, types
    from hrieval.ros.worker import CellWorker
    from hrieval.live.storage import StoreSink

    published = []
    transport = types.SimpleNamespace(publish_string=lambda key, text: published.append((key, text)))
    worker = CellWorker(transport, experiment="E1", planner="RRTConnect", db_path=sys.argv[1])
    worker.sink = StoreSink(sys.argv[1], source="hrieval ros")
    worker.sink.begin_run("ros-kill", {"experiment": "E1", "planner": "RRTConnect", "input": "depth"})
    worker.loop = types.SimpleNamespace(run_id="ros-kill")
    worker._event("stop", "no depth frame for 0.31 s (limit 0.2 s)", sequence=4, moving=True)
    worker._event("resume", "fresh data again after: no depth frame for 0.31 s (limit 0.2 s)")
    assert [k for k, _ in published] == ["safety", "safety"]
    print("events", flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def test_a_killed_node_keeps_its_stop_events(tmp_path):
    pytest.importorskip("hrieval.ros")
    db = tmp_path / "ros.db"
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(db)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    assert "events" in proc.stdout
    events = read_events(db, "ros-kill")
    assert [e["kind"] for e in events] == ["stop", "resume"]
    assert events[0]["reason"] == "no depth frame for 0.31 s (limit 0.2 s)"
    assert events[0]["sequence"] == 4 and events[0]["moving"] is True
    assert events[0]["time"] <= events[1]["time"]
    assert read_records(db, "ros-kill") == []
    (run,) = read_runs(db)
    assert run.notes == ("killed: no summary stored, figures from the records",)


def test_a_database_without_events_reads_none(tmp_path):
    from hrieval.live.storage import StoreSink

    db = tmp_path / "live.db"
    sink = StoreSink(db)
    sink.begin_run("r", {"experiment": "E1", "planner": "RRTConnect", "input": "depth"})
    sink.close()
    assert read_events(db, "r") == []
    with pytest.raises(Exception, match="no live run 'x'"):
        read_events(db, "x")
    assert os.path.getsize(db) > 0
