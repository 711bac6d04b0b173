"""The OMPL benchmark logs of a small stored campaign, byte for byte against golden files written by the code
before it was split by concern (issue 15): any change of the format shows up here, not only in Planner Arena.

Only the first line (``OMPL version <installed ompl>``) depends on the machine; it is compared apart.
Never regenerated to make the test pass; for an intended format change, write the fixture's text to
:data:`GOLDEN` by hand and say so in the commit.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from _store_util import make_db
from hrieval.store import export

GOLDEN = Path(__file__).parent / "data" / "ompl_logs_golden.txt"

#: a session with everything the log's header reads (machine, versions, a dirty git checkout)
PROVENANCE = {
    "machine": {
        "hostname": "test host",
        "cpu": "Test CPU @ 1 GHz",
        "cpu_count": 2,
        "memory_bytes": 1 << 30,
        "platform": "Linux-test",
    },
    "versions": {"hrieval": "0.0.test"},
    "git": {"commit": "0123abc", "dirty": True},
}


def _logs(tmp_path: Path, name: str, **kwargs) -> str:
    db = make_db(tmp_path / f"{name}.db", runs=2, **kwargs)
    paths = export(db, fmt="ompl", out=tmp_path / name)
    parts = []
    for p in sorted(paths, key=lambda p: p.name):
        text = p.read_bytes().decode("utf-8")
        first, rest = text.split("\n", 1)
        assert re.fullmatch(r"OMPL version \S+", first), first
        parts.append(f"=== {name}/{p.name}\nOMPL version <installed>\n{rest}")
    return "".join(parts)


@pytest.fixture
def exported(tmp_path: Path) -> str:
    return _logs(tmp_path, "plain") + _logs(tmp_path, "full", provenance=PROVENANCE)


def test_ompl_logs_are_byte_identical_to_the_golden_files(exported: str) -> None:
    assert exported.encode("utf-8") == GOLDEN.read_bytes()
