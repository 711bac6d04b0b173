"""The bridge's JSON: orjson where it reads and writes the same values as the standard module, the
standard module everywhere else (NaN, infinities, integers beyond 64 bits, lone surrogates), and the same
results with orjson missing."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from hrieval.server import protocol

# Hypothesis warns "do not use the random module inside strategies" when the global random state moves while it
# draws; a thread left running by an earlier test of the suite (a server's, Dask's) can move it. The warning is
# about that other thread, not about these strategies (they use none), and the pytest settings make it an error.
pytestmark = pytest.mark.filterwarnings("ignore:Do not use the `random` module inside strategies")

_numbers = st.one_of(
    st.integers(),
    st.sampled_from([2**63 - 1, 2**63, 2**64 - 1, 2**64, -(2**63), -(2**63) - 1, 10**30, -(10**30)]),
    st.floats(),
)
_text = st.text(st.characters(codec=None), max_size=8)  # lone surrogates included
_values = st.recursive(
    st.one_of(st.none(), st.booleans(), _numbers, _text),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(_text, inner, max_size=4)),
    max_leaves=16,
)


def same(a, b) -> bool:
    """Equal values of equal types (NaN equals NaN, 1 is not 1.0)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return list(a) == list(b) and all(same(a[k], b[k]) for k in a)
    return a == b


def _std(text):
    try:
        return json.loads(text), None
    except (ValueError, RecursionError) as exc:
        return None, type(exc)


@pytest.fixture(params=["orjson", "json only"])
def json_impl(request, monkeypatch):
    if request.param == "orjson":
        pytest.importorskip("orjson")
    else:
        monkeypatch.setattr(protocol, "orjson_module", None)
    return request.param


@settings(max_examples=100, deadline=None)
@given(value=_values, ascii_only=st.booleans())
@example(value={"big": 2**64, "nan": math.nan, "inf": -math.inf}, ascii_only=False)
@example(value=["\ud800", 1e16, -0.0, 12345678901234567890], ascii_only=True)
def test_loads_reads_what_json_reads(value, ascii_only):
    for impl in ("orjson", "json only"):
        saved = protocol.orjson_module
        if impl == "json only":
            protocol.orjson_module = None
        try:
            text = json.dumps(value, ensure_ascii=ascii_only)
            assert same(protocol.loads(text), json.loads(text))
            if not any("\ud800" <= c <= "\udfff" for c in text):  # else it has no UTF-8 form
                data = text.encode("utf-8")
                assert same(protocol.loads(data), json.loads(data))
        finally:
            protocol.orjson_module = saved


@settings(max_examples=100, deadline=None)
@given(text=st.one_of(st.text(max_size=30), st.text(alphabet='{}[]",:0123456789.eE+-truefalsnNaIiy \\u', max_size=30)))
@example(text="[NaN]")
@example(text="[1e400]")
@example(text="\ufeff[1]")
@example(text='"\\ud800"')
@example(text="[" * 2000 + "]" * 2000)
def test_loads_refuses_what_json_refuses_and_reads_the_rest_alike(text):
    expected, error = _std(text)
    try:
        got = protocol.loads(text)
    except (ValueError, RecursionError) as exc:
        assert error is not None and type(exc) is error
    else:
        assert error is None and same(got, expected)


@pytest.mark.usefixtures("json_impl")
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(value=_values)
@example(value={"a": math.nan, "b": None})
@example(value={"n": 2**64, "s": "\udc00"})
def test_encode_parsed_writes_the_values_encode_json_writes(value):
    text = json.dumps(value)
    parsed = protocol.loads(text)
    out = protocol.encode_parsed(parsed)
    assert same(json.loads(out), json.loads(protocol.encode_json(parsed)))


def test_publish_of_nan_and_big_integers_is_forwarded_as_the_standard_module_reads_it():
    frame = '{"op":"publish","topic":"/t","msg":{"a":NaN,"b":-Infinity,"c":18446744073709551615,"d":1.5}}'
    message = protocol.parse_frame(frame)
    out = json.loads(protocol.encode_parsed(message["msg"]))
    assert math.isnan(out["a"]) and out["b"] == -math.inf and out["c"] == 2**64 - 1 and out["d"] == 1.5
    with pytest.raises(protocol.ProtocolError, match="int64/uint64"):
        protocol.parse_frame('{"op":"publish","topic":"/t","msg":{"c":18446744073709551616}}')


def _old_name_rule(name: str) -> bool:
    return not any(c.isspace() or not c.isprintable() for c in name)


@settings(max_examples=200, deadline=None)
@given(name=st.text(st.characters(codec=None), min_size=1, max_size=12))
@example(name="/a\x1cb")
@example(name="/a\u2028")
@example(name="/a\u00a0b")
@example(name="/ok/name_1")
def test_name_check_accepts_exactly_printable_names_without_whitespace(name):
    try:
        protocol.check_name("publish", "topic", name)
        accepted = True
    except protocol.ProtocolError:
        accepted = False
    assert accepted == _old_name_rule(name)
