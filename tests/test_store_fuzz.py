"""Fuzzing the two files a user hands hrieval: scenario documents (YAML / TOML) and result databases.

Each input either loads, or fails with one line of a :class:`HrievalError` subclass naming the problem;
never another exception, and a database that existed before is unchanged (issue 11, "Also to do"). The
default run tries a few examples of each; ``-m slow`` tries many.
"""

from __future__ import annotations

import os
import sqlite3
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _store_util import make_db
from hrieval.campaign import loads_scenario
from hrieval.campaign.runner import campaign_hash
from hrieval.errors import HrievalError
from hrieval.store import SCHEMA_VERSION, export, open_store
from hrieval.store.db import migrate_store
from test_campaign_runner import TINY

# The damaged databases are drawn as bytes of a real file (hundreds of kB); Hypothesis warns that their repr is
# large (HypothesisWarning), which the project's warnings-as-errors turns into a failure of the example.
pytestmark = pytest.mark.filterwarnings("ignore:Generating overly large repr:hypothesis.errors.HypothesisWarning")

FEW = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
MANY = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# -- scenario documents -----------------------------------------------------------------------------------
_BASE = yaml.safe_load(TINY)
_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
)
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
_KEYS = ("name", "time_limit", "runs", "seed", "planners", "experiments", "robot", "resolution", "pipeline")


def _paths(doc, prefix=()):
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


_BASE_PATHS = [p for p in _paths(_BASE) if p]


@st.composite
def scenario_documents(draw):
    """The tiny scenario with one field replaced, or a document of random fields."""
    if draw(st.booleans()):
        doc = yaml.safe_load(TINY)
        path = draw(st.sampled_from(_BASE_PATHS))
        node = doc
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = draw(_values)
        return doc
    return draw(st.dictionaries(st.sampled_from(_KEYS) | st.text(max_size=6), _values, max_size=6))


def _toml(doc) -> str | None:
    try:
        import tomli_w
    except ImportError:
        return None
    try:
        return tomli_w.dumps(doc)
    except (TypeError, ValueError):
        return None  # TOML cannot hold None or mixed lists: nothing to feed


def _check_scenario(doc) -> None:
    texts = [("yaml", yaml.safe_dump(doc, allow_unicode=True))]
    if (t := _toml(doc)) is not None:
        texts.append(("toml", t))
    for fmt, text in texts:
        try:
            loads_scenario(text, fmt=fmt, filename=f"fuzz.{fmt}", check_reach=False)
        except HrievalError as exc:
            msg = str(exc)
            assert msg and "\n" not in msg, msg


@FEW
@given(scenario_documents())
def test_fuzzed_scenario_documents_load_or_fail_in_one_line(doc):
    _check_scenario(doc)


@pytest.mark.slow
@MANY
@given(scenario_documents())
def test_fuzzed_scenario_documents_load_or_fail_in_one_line_many(doc):
    _check_scenario(doc)


@FEW
@given(st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_raw_scenario_bytes_load_or_fail_in_one_line(data):
    for fmt in ("yaml", "toml"):
        try:
            loads_scenario(data.decode("utf-8", "replace"), fmt=fmt, filename=f"raw.{fmt}", check_reach=False)
        except HrievalError as exc:
            assert str(exc) and "\n" not in str(exc)


# -- stored databases -------------------------------------------------------------------------------------
_GOOD: dict[str, bytes] = {}


def _good_bytes() -> bytes:
    if "db" not in _GOOD:
        with tempfile.TemporaryDirectory() as d:
            _GOOD["db"] = make_db(Path(d) / "good.db", runs=2).read_bytes()
    return _GOOD["db"]


@st.composite
def damaged_databases(draw):
    good = _good_bytes()
    kind = draw(st.sampled_from(["truncated", "random", "flipped", "foreign", "newer"]))
    if kind == "truncated":
        return kind, good[: draw(st.integers(1, len(good) - 1))]
    if kind == "random":
        return kind, draw(st.binary(min_size=1, max_size=4096))
    if kind == "flipped":  # bytes overwritten somewhere
        data = bytearray(good)
        for _ in range(draw(st.integers(1, 8))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        return kind, bytes(data)
    if kind == "foreign":
        return kind, draw(st.sampled_from(["CREATE TABLE runs (id INTEGER)", "CREATE TABLE meta (k, v)"]))
    return kind, draw(st.integers(SCHEMA_VERSION + 1, 2**31 - 1))


def _materialise(kind: str, value, path: Path) -> None:
    if kind == "foreign":
        conn = sqlite3.connect(path)
        conn.execute(value)
        conn.commit()
        conn.close()
    elif kind == "newer":
        path.write_bytes(_good_bytes())
        conn = sqlite3.connect(path)
        conn.execute(f"PRAGMA user_version = {value}")
        conn.commit()
        conn.close()
    else:
        path.write_bytes(value)


_TINY_SCENARIO: list = []


def _operations(db: Path, out: Path):
    if not _TINY_SCENARIO:
        _TINY_SCENARIO.append(loads_scenario(TINY, filename="tiny.yaml", check_reach=False))
    yield "open read-only", lambda: open_store(db, readonly=True).close()
    yield "open writable", lambda: open_store(db).close()

    def read_all():
        with open_store(db, readonly=True) as store:
            c = store.campaign()
            store.records(c.id)
            list(store.metrics_long(c.id))
            store.sessions(c.id)

    yield "read everything", read_all
    yield "export csv", lambda: export(db, fmt="csv", out=out)
    yield "export ompl", lambda: export(db, fmt="ompl", out=out)
    yield "migrate", lambda: migrate_store(db)

    def bench_store_steps():  # what hrieval bench does with the file before it starts a worker
        with open_store(db) as store:
            cid = store.ensure_campaign(
                name="tiny",
                config_hash=campaign_hash(_TINY_SCENARIO[0], reuse_roadmap=False),
                scenario=_TINY_SCENARIO[0].to_dict(),
                source="tiny.yaml",
                seed=0,
                reuse_roadmap=False,
                runs_requested=1,
            )
            store.mark_stale_sessions(cid)
            for e in store.experiments(cid):
                store.count_stored(e.id, "M1", "RRT", 1)
            store.check_file()

    yield "bench", bench_store_steps


def _check_database(kind: str, value) -> None:
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d) / "db"
        folder.mkdir()
        db = folder / "x.db"
        _materialise(kind, value, db)
        before = db.read_bytes()
        for name, op in _operations(db, Path(d) / "out"):
            try:
                op()
            except HrievalError as exc:
                msg = str(exc)
                assert msg and "\n" not in msg, (name, msg)
                assert db.read_bytes() == before, f"{name} failed on a {kind} file and changed it"
                assert sorted(os.listdir(folder)) == ["x.db"], (name, os.listdir(folder))
            else:
                # It read the file (a flip in an unused byte): a writer may then write, so start again from it.
                before = db.read_bytes()


@FEW
@given(damaged_databases())
def test_damaged_databases_fail_in_one_line_and_are_never_changed(case):
    _check_database(*case)


@pytest.mark.slow
@MANY
@given(damaged_databases())
def test_damaged_databases_fail_in_one_line_and_are_never_changed_many(case):
    _check_database(*case)
