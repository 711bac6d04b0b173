"""The console script ends ``hrieval plan`` without the interpreter's teardown, and loses no output."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from hrieval.cli import FAST_EXIT


def _hrieval(*argv: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # a pipe is block-buffered then
    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    return subprocess.run([sys.executable, "-m", "hrieval.cli", *argv], capture_output=True, text=True, env=env)


def test_plan_output_is_complete_through_a_pipe():
    """stdout is a pipe here (block-buffered): everything printed before the fast exit arrives."""
    assert "plan" in FAST_EXIT
    p = _hrieval("plan", "-e", "E2", "-p", "RRTConnect", "-n", "1", "--json")
    assert p.returncode == 0, p.stderr
    runs = [json.loads(line) for line in p.stdout.splitlines()]
    assert [r["query"] for r in runs] == ["E2/M1", "E2/M2"] and all(r["status"] == "EXACT" for r in runs)
    assert "leaked" not in p.stderr  # no native teardown noise either


def test_plan_errors_keep_their_exit_code_and_message():
    p = _hrieval("plan", "-e", "E2", "-p", "Foo")
    assert p.returncode == 2
    assert p.stderr.strip().startswith("hrieval: error: unknown planner 'Foo'")
    assert len(p.stderr.strip().splitlines()) == 1
