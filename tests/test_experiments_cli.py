"""The paper's experiments as built-in data, and the CLI over them."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from hrieval.errors import SceneError
from hrieval.scene.experiments import get_experiment


@pytest.mark.parametrize("name", ["E1", "E2", "E3"])
def test_queries_are_valid_and_blocked_where_the_arms_are(setups, name):
    s = setups(name)
    assert [q.name for q in s.queries] == [f"{name}/M1", f"{name}/M2"]
    for q in s.queries:
        assert s.checker.check(q.start[None]).valid[0]
        goals = s.context.goal_states(q.goal, q.start)
        assert len(goals) >= 1
        g = goals[np.argmin(np.linalg.norm(goals - q.start, axis=1))]
        straight = s.checker.check(np.linspace(q.start, g, 200)).valid.all()
        assert straight == (name == "E1"), f"{q.name}: straight line {'free' if straight else 'blocked'}"


def test_unknown_experiment_lists_valid_ones():
    with pytest.raises(SceneError, match="E1, E2, E3"):
        get_experiment("E4")


def _run(*args):
    return subprocess.run([sys.executable, "-m", "hrieval.cli", *args], capture_output=True, text=True, timeout=300)


def test_cli_plan_prints_every_run_with_metrics():
    p = _run("plan", "--experiment", "E2", "--planner", "RRTConnect", "--runs", "2")
    assert p.returncode == 0, p.stderr
    rows = [line for line in p.stdout.splitlines() if line.startswith(("M1", "M2"))]
    assert len(rows) == 4 and all("EXACT" in r for r in rows)


def test_cli_plan_json():
    p = _run("plan", "-e", "E1", "-p", "KPIECE", "-n", "1", "-m", "M1", "--json")
    assert p.returncode == 0, p.stderr
    rec = json.loads(p.stdout.strip().splitlines()[-1])
    assert rec["planner"] == "KPIECE1" and rec["status"] == "EXACT"
    assert set(rec["times_s"]) == {"T", "ppt", "it", "st", "pt"} and rec["metrics"]["correct"]


def test_cli_bad_names_exit_2_with_the_valid_ones():
    p = _run("plan", "--planner", "nope")
    assert p.returncode == 2 and "RRTConnect" in p.stderr
