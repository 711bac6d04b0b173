"""Hypothesis-fuzzed rosbridge frames against a running bridge, through a real WebSocket.

Each example sends a handful of frames: ops with random (often hostile) field values, including issue 16's
cases (integers beyond float and int64 range, deep nesting, long names and types, fragments with ``num`` at
or past ``total``, huge ``timeout`` / ``throttle_rate`` / ``queue_length``, parameters over the size bound).
Whatever arrives, the bridge must answer with a status error or a normal reply, never an "internal error",
never log a traceback, keep the connection open, and stay within its bounds (parameters, topics, ids).

The default run uses a few dozen examples (seconds); ``-m slow`` runs 1,000.
"""

from __future__ import annotations

import json
import logging

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from _bridge_util import ros_client, running_bridge
from hrieval.server import protocol

LIMITS = {"max_param_bytes": 2048, "max_params_total_bytes": 8192, "max_topics": 64, "max_topics_per_client": 16}

_huge_ints = st.sampled_from([2**63, 2**64, -(2**63) - 1, 10**400, -(10**400)])
_ints = st.one_of(st.integers(-5, 5), st.integers(), _huge_ints)
_numbers = st.one_of(_ints, st.floats(allow_nan=False, allow_infinity=False), st.sampled_from([1e308, -1e308]))
_names = st.one_of(
    st.sampled_from(["/a", "/b", "huro_move_robot_metric", "/rosapi/topics", "rosapi/get_param", "/rosapi/set_param"]),
    st.text(min_size=0, max_size=12),
    st.integers(250, 300).map(lambda n: "/" + "n" * n),
)
_scalars = st.one_of(st.none(), st.booleans(), _numbers, st.text(max_size=8))
_json = st.recursive(
    _scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=4), inner, max_size=4)),
    max_leaves=12,
)


def _deep(levels: int) -> str:
    return '{"a":' * levels + "1" + "}" * levels


#: Issue 16's frames, always run as explicit examples (each was an internal error, a traceback or unbounded).
ISSUE_16 = [
    '{"op":"subscribe","topic":"/q","id":"s","queue_length":' + str(2**63) + "}",
    '{"op":"subscribe","topic":"/q","id":"s","throttle_rate":1' + "0" * 400 + "}",
    '{"op":"call_service","service":"/rosapi/get_time","id":"c","timeout":1' + "0" * 400 + "}",
    '{"op":"publish","topic":"/deep","msg":' + _deep(980) + "}",
    '{"op":"publish","topic":"huro_move_robot_metric","msg":{"pose":{"position":{"x":1' + "0" * 400 + "}}}}",
    '{"op":"fragment","id":"f","data":"{","num":2,"total":2}',
    json.dumps({"op": "advertise", "topic": "/" + "t" * 999, "type": "std_msgs/String"}),
    json.dumps({"op": "call_service", "service": "/rosapi/set_param", "args": {"name": "/p", "value": "v" * 9000}}),
]


@st.composite
def frames(draw) -> str:
    """One frame as JSON text: mostly well-formed ops with hostile values, sometimes raw hostile text."""
    kind = draw(st.integers(0, 9))
    if kind == 0:  # raw text: deep nesting, huge numbers, junk
        topic = json.dumps(draw(_names))
        return draw(
            st.sampled_from(
                [
                    '{"op":"publish","topic":' + topic + ',"msg":' + _deep(draw(st.integers(90, 990))) + "}",
                    '{"op":"publish","topic":' + topic + ',"msg":{"x":1e400,"y":-1e400}}',
                    '{"op":"subscribe","topic":' + topic + ',"throttle_rate":1' + "0" * 400 + "}",
                    '{"op":"call_service","service":"/rosapi/get_time","timeout":1' + "0" * 400 + "}",
                    '{"op":"fragment","id":"f","data":"{","num":1' + "0" * 30 + ',"total":2}',
                    "[" * 2000,
                    "{not json",
                ]
            )
        )
    op = draw(st.sampled_from(protocol.OPS + ("unknown_op",)))
    message: dict = {"op": op}
    optional = {
        "id": st.one_of(st.text(max_size=6), st.integers(-3, 3), _huge_ints),
        "topic": _names,
        "service": _names,
        "type": st.one_of(st.sampled_from(["std_msgs/String", "geometry_msgs/PoseStamped"]), st.text(max_size=140)),
        "msg": _json,
        "args": _json,
        "values": _json,
        "latch": st.booleans(),
        "throttle_rate": _numbers,
        "queue_length": _numbers,
        "queue_size": _numbers,
        "fragment_size": _numbers,
        "timeout": _numbers,
        "compression": st.sampled_from(["none", "png", "cbor", "cbor-raw", "bson", ""]),
        "level": st.sampled_from(["info", "warning", "error", "none", "debug"]),
        "data": st.text(max_size=20),
        "num": _ints,
        "total": _ints,
        "mac": st.text(max_size=8),
        "result": st.booleans(),
    }
    for name in draw(st.lists(st.sampled_from(sorted(optional)), max_size=6, unique=True)):
        message[name] = draw(optional[name])
    if op == "call_service" and message.get("service") == "/rosapi/set_param" and draw(st.booleans()):
        message["args"] = {"name": draw(st.text(max_size=6)), "value": json.dumps("v" * draw(st.integers(0, 4000)))}
    return json.dumps(message)


@pytest.fixture(scope="module")
def bridge():
    with running_bridge(**LIMITS) as server:
        yield server


def _run(bridge, batch: list[str], caplog) -> None:
    caplog.clear()
    with ros_client(bridge, max_size=None) as c:
        for frame in batch:
            c.ws.send(frame)
        replies = c.barrier()  # the connection is still open and every frame was handled
    internal = [r for r in replies if r.get("op") == "status" and "internal error" in str(r.get("msg"))]
    assert not internal, (batch, internal)
    tracebacks = [r for r in caplog.records if r.levelno >= logging.ERROR and r.name.startswith("hrieval.server")]
    assert not tracebacks, [r.getMessage() for r in tracebacks]
    stats = bridge.stats()
    assert stats.params_bytes <= LIMITS["max_params_total_bytes"] and stats.topics <= LIMITS["max_topics"]
    assert stats.dropped_clients == 0


_fuzz_settings = {"deadline": None, "suppress_health_check": [HealthCheck.function_scoped_fixture]}

# The bridge runs in a thread beside the test; websockets' keep-alive ping there draws its payload from the
# `random` module (random.getrandbits), which Hypothesis, seeing the global RNG move while it generates an
# example, reports as "random used inside strategies". Nothing in the strategies uses it.
pytestmark = pytest.mark.filterwarnings("ignore::hypothesis.errors.HypothesisDeprecationWarning")


@settings(max_examples=25, **_fuzz_settings)
@given(batch=st.lists(frames(), min_size=1, max_size=8))
@example(batch=ISSUE_16)
@example(batch=[json.dumps({"op": "subscribe", "topic": "/ids", "id": i}) for i in range(300)])
def test_fuzzed_frames_never_cause_an_internal_error(bridge, caplog, batch):
    _run(bridge, batch, caplog)


@pytest.mark.slow
@settings(max_examples=1000, **_fuzz_settings)
@given(batch=st.lists(frames(), min_size=1, max_size=8))
def test_fuzzed_frames_never_cause_an_internal_error_many(bridge, caplog, batch):
    _run(bridge, batch, caplog)
