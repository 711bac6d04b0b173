"""rosbridge v2 wire format: parsing and validating client frames, building server frames, compression.

Everything here is pure (no I/O, no state) so it can be unit-tested without a socket. The subset of the
protocol and its quirks are described in ``docs/rosbridge.md``; in short:

* every frame is a JSON object with a string ``op`` and maybe an ``id`` (a string or an integer), which a
  reply repeats;
* ROS 1 message conventions: times are ``{"secs": int, "nsecs": int}`` (see :func:`ros_time`), ``uint8[]``
  fields are base64 strings (``bytes`` values given to the in-process API are encoded that way by
  :func:`encode_json`);
* compression is chosen per subscription: ``png`` (the JSON text packed into an RGB PNG, base64, sent as
  ``{"op": "png", "data": ...}``) or ``cbor`` (the whole frame as one binary CBOR item).
"""

from __future__ import annotations

import base64
import io
import json
import math
import re
import time
from collections.abc import Callable, Mapping
from types import ModuleType
from typing import Any, Final, Literal

orjson_module: ModuleType | None
"""orjson when it is installed (the server extra), else None: the standard json module does the same, 5-10
times slower (the tests set it to None to exercise that fallback)."""
try:
    import orjson as orjson_module
except ImportError:  # pragma: no cover - exercised by the tests with orjson hidden
    orjson_module = None

#: Status levels of ``set_level`` / ``status``, from most to least verbose.
LEVELS: Final = ("info", "warning", "error", "none")
#: Compression modes a subscriber may ask for.
COMPRESSIONS: Final = ("none", "png", "cbor")
Compression = Literal["none", "png", "cbor"]

_STR = (str,)
_ID = (str, int)
_INT = (int,)
_NUM = (int, float)
_BOOL = (bool,)
_DICT = (dict,)
_ARGS = (dict, list)
_ANY = (object,)

# op -> ({required field: accepted types}, {optional field: accepted types}).
_FIELDS: Final[dict[str, tuple[dict[str, tuple[type, ...]], dict[str, tuple[type, ...]]]]] = {
    "advertise": ({"topic": _STR, "type": _STR}, {"id": _ID, "latch": _BOOL, "queue_size": _INT}),
    "unadvertise": ({"topic": _STR}, {"id": _ID}),
    "publish": ({"topic": _STR, "msg": _DICT}, {"id": _ID, "latch": _BOOL}),
    "subscribe": (
        {"topic": _STR},
        {
            "id": _ID,
            "type": _STR,
            "throttle_rate": _INT,
            "queue_length": _INT,
            "fragment_size": _INT,
            "compression": _STR,
        },
    ),
    "unsubscribe": ({"topic": _STR}, {"id": _ID}),
    "advertise_service": ({"service": _STR, "type": _STR}, {"id": _ID}),
    "unadvertise_service": ({"service": _STR}, {"id": _ID}),
    "call_service": (
        {"service": _STR},
        {"id": _ID, "args": _ARGS, "timeout": _NUM, "fragment_size": _INT, "compression": _STR},
    ),
    "service_response": ({"id": _ID}, {"service": _STR, "values": _ANY, "result": _BOOL}),
    "set_level": ({"level": _STR}, {"id": _ID}),
    "auth": (
        {"mac": _STR},
        {"client": _STR, "dest": _STR, "rand": _STR, "t": _ANY, "level": _STR, "end": _ANY},
    ),
    "fragment": ({"id": _ID, "data": _STR, "num": _INT, "total": _INT}, {}),
    "status": ({}, {"id": _ID, "level": _STR, "msg": _ANY}),
}
#: Every op a client may send.
OPS: Final = tuple(_FIELDS)
_NAME_FIELDS: Final = ("topic", "service")
#: Longest topic or service name, in characters.
MAX_NAME_CHARS: Final = 256
#: Longest message or service type name (``geometry_msgs/PoseStamped``), in characters.
MAX_TYPE_CHARS: Final = 128
#: Deepest nesting of objects and arrays in a message, its service args or its response values.
MAX_DEPTH: Final = 100
#: Integers in a message must fit a ROS integer type: int64 or uint64.
INT_RANGE: Final = (-(1 << 63), (1 << 64) - 1)
#: Inclusive bounds of the numeric fields (field -> (low, high)); the units are rosbridge's.
FIELD_RANGES: Final[dict[str, tuple[float, float]]] = {
    "throttle_rate": (0, 3_600_000),  # ms: one hour
    "queue_length": (0, 10_000),
    "queue_size": (0, 10_000),
    "fragment_size": (1, 1 << 30),
    "timeout": (0, 3600),  # s
    "num": (0, 1 << 20),
    "total": (1, 1 << 20),
}
_PAYLOAD_FIELDS: Final = {"publish": "msg", "call_service": "args", "service_response": "values"}
_RANGED: Final = frozenset(FIELD_RANGES)


class ProtocolError(ValueError):
    """A client frame is malformed; the message is sent back to that client as a ``status`` error.

    ``id`` is the request's id when one could be read, so the status can name the transaction.
    """

    def __init__(self, message: str, *, id: str | int | None = None) -> None:
        super().__init__(message)
        self.id = id


#: 19 digits in a row: maybe an integer beyond 64 bits, which orjson would read as a float.
_LONG_DIGITS_STR: Final = re.compile(r"[0-9]{19}", re.ASCII)  # JSON numbers have ASCII digits only
_LONG_DIGITS_BYTES: Final = re.compile(rb"[0-9]{19}")


def loads(data: str | bytes) -> Any:
    """``json.loads(data)``, by orjson when it is installed and reads ``data`` the same way.

    orjson refuses what the standard module accepts beyond RFC 8259 (``NaN``, ``Infinity``, lone
    surrogates, other encodings than UTF-8, nesting beyond 1024 levels): the standard module then decides,
    and words the error. Text with 19 digits in a row goes to the standard module too, since orjson reads an
    integer beyond 64 bits as a float, where the standard module keeps it an integer (refused later).
    """
    if orjson_module is not None:
        long_digits = _LONG_DIGITS_STR.search(data) if isinstance(data, str) else _LONG_DIGITS_BYTES.search(data)
        if long_digits is None:
            try:
                return orjson_module.loads(data)
            except orjson_module.JSONDecodeError:
                pass
    return json.loads(data)


def parse_frame(data: str | bytes) -> dict[str, Any]:
    """Decode one WebSocket frame into a validated rosbridge message (raises :class:`ProtocolError`)."""
    try:
        message = loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"malformed JSON: {exc}") from None
    except RecursionError:
        raise ProtocolError("malformed JSON: nested too deeply") from None
    if not isinstance(message, dict):
        raise ProtocolError(f"a rosbridge message is a JSON object, got {type(message).__name__}")
    validate(message)
    return message


def validate(message: Mapping[str, Any]) -> None:
    """Check ``op`` and the fields it needs (names, types, ranges); raise :class:`ProtocolError` if wrong."""
    raw_id = message.get("id")
    msg_id = raw_id if isinstance(raw_id, _ID) and not isinstance(raw_id, bool) else None
    op = message.get("op")
    if not isinstance(op, str):
        raise ProtocolError("missing string field 'op'", id=msg_id)
    if op not in _FIELDS:
        raise ProtocolError(f"unknown op {op!r}; supported ops: {', '.join(OPS)}", id=msg_id)
    _check_fields(op, message, msg_id)
    if not _RANGED.isdisjoint(message):
        _check_ranges(op, message, msg_id)
    payload = _PAYLOAD_FIELDS.get(op)
    if payload is not None and payload in message:
        check_payload(op, payload, message[payload], msg_id)
    if op in _OP_CHECKS:
        _OP_CHECKS[op](message, msg_id)


def _check_fields(op: str, message: Mapping[str, Any], msg_id: str | int | None) -> None:
    """The fields of ``op``: the required ones present, each field of its type, names well formed."""
    required, optional = _FIELDS[op]
    for name, types in required.items():
        if name not in message:
            raise ProtocolError(f"op {op!r} needs field {name!r}", id=msg_id)
        _check_type(op, name, message[name], types, msg_id)
    for name, types in optional.items():
        if name in message and message[name] is not None:
            _check_type(op, name, message[name], types, msg_id)
    for name in _NAME_FIELDS:
        if name in message:
            check_name(op, name, message[name], msg_id)
    if isinstance(message.get("type"), str) and len(message["type"]) > MAX_TYPE_CHARS:
        raise ProtocolError(f"op {op!r}: field 'type' must be at most {MAX_TYPE_CHARS} characters", id=msg_id)


def _check_ranges(op: str, message: Mapping[str, Any], msg_id: str | int | None) -> None:
    """Each field of :data:`FIELD_RANGES` the message has within its bounds."""
    for name, (low, high) in FIELD_RANGES.items():
        value = message.get(name)
        # Compared as Python numbers: an integer beyond float range is still ordered, never converted.
        if value is not None and not low <= value <= high:
            shown = value if len(str(value)) <= 24 else f"{str(value)[:20]}..."
            raise ProtocolError(f"op {op!r}: field {name!r} must be in {low}..{high}, got {shown}", id=msg_id)


def _check_subscribe(message: Mapping[str, Any], msg_id: str | int | None) -> None:
    compression = message.get("compression") or "none"
    if compression not in COMPRESSIONS:
        raise ProtocolError(
            f"compression {compression!r} is not supported; supported: {', '.join(COMPRESSIONS)}",
            id=msg_id,
        )


def _check_set_level(message: Mapping[str, Any], msg_id: str | int | None) -> None:
    if message["level"] not in LEVELS:
        raise ProtocolError(f"unknown level {message['level']!r}; valid levels: {', '.join(LEVELS)}", id=msg_id)


def _check_fragment(message: Mapping[str, Any], msg_id: str | int | None) -> None:
    if not 0 <= message["num"] < message["total"]:
        raise ProtocolError(
            f"op 'fragment': field 'num' is {message['num']}, outside 0..total-1 (total={message['total']})", id=msg_id
        )


#: the checks of one op beyond its fields' types and ranges
_OP_CHECKS: Final[dict[str, Callable[[Mapping[str, Any], str | int | None], None]]] = {
    "subscribe": _check_subscribe,
    "set_level": _check_set_level,
    "fragment": _check_fragment,
}


def check_payload(op: str, field: str, value: Any, msg_id: str | int | None = None) -> None:
    """Reject a message body nested deeper than :data:`MAX_DEPTH` or holding an integer no ROS type holds.

    Iterative, so a deep body cannot exhaust the stack here; the error names the field's path. A fast scan
    runs first; the paths are only built to describe a body it refused.
    """
    if not _payload_ok(value):
        _explain_payload(op, field, value, msg_id)


def _payload_ok(value: Any) -> bool:
    low, high = INT_RANGE
    if type(value) is int:
        return low <= value <= high
    if type(value) not in (dict, list):
        return True
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if depth > MAX_DEPTH:
            return False
        for child in item.values() if type(item) is dict else item:
            kind = type(child)
            if kind is dict or kind is list:
                stack.append((child, depth + 1))
            elif kind is int and not low <= child <= high:
                return False
    return True


def _explain_payload(op: str, field: str, value: Any, msg_id: str | int | None) -> None:
    low, high = INT_RANGE
    stack: list[tuple[Any, int, str]] = [(value, 1, field)]
    while stack:
        item, depth, path = stack.pop()
        if isinstance(item, dict | list):
            if depth > MAX_DEPTH:
                raise ProtocolError(f"op {op!r}: field {field!r} is nested deeper than {MAX_DEPTH} levels", id=msg_id)
            pairs = item.items() if isinstance(item, dict) else enumerate(item)
            stack.extend((v, depth + 1, f"{path}.{k}" if isinstance(item, dict) else f"{path}[{k}]") for k, v in pairs)
        elif isinstance(item, int) and not isinstance(item, bool) and not low <= item <= high:
            raise ProtocolError(
                f"op {op!r}: field {path[:200]!r} is an integer outside the int64/uint64 range", id=msg_id
            )


def _check_type(op: str, name: str, value: Any, types: tuple[type, ...], msg_id: str | int | None) -> None:
    # bool is an int in Python; a JSON true is never a valid integer field (nor an id).
    wrong_bool = isinstance(value, bool) and bool not in types and object not in types
    if wrong_bool or not isinstance(value, types):
        expected = " or ".join(_JSON_NAMES.get(t, t.__name__) for t in types)
        raise ProtocolError(f"op {op!r}: field {name!r} must be {expected}, got {type(value).__name__}", id=msg_id)
    if isinstance(value, float) and not math.isfinite(value):
        raise ProtocolError(f"op {op!r}: field {name!r} must be finite", id=msg_id)


_JSON_NAMES: Final = {
    str: "a string",
    int: "an integer",
    float: "a number",
    bool: "a boolean",
    dict: "an object",
}
_JSON_NAMES[list] = "an array"


def check_name(op: str, field: str, name: object, msg_id: str | int | None = None) -> None:
    """Reject a topic/service name no ROS name can be; names are otherwise kept exactly as given."""
    if (
        not isinstance(name, str)
        or not name
        or len(name) > MAX_NAME_CHARS
        or not name.isprintable()
        or name.split() != [name]  # whitespace: split() cuts at exactly the characters isspace() accepts
    ):
        raise ProtocolError(
            f"op {op!r}: {field} name {name!r} must be 1..{MAX_NAME_CHARS} printable characters without whitespace",
            id=msg_id,
        )


# ---------------------------------------------------------------------------------------------------------
# Server -> client frames


def encode_json(value: Any) -> str:
    """JSON text of ``value``; ``bytes`` become base64 strings (the rosbridge encoding of ``uint8[]``).

    Raises ``TypeError`` for values JSON cannot carry. NaN and infinities are written as ``NaN`` /
    ``Infinity`` like ROS 1 rosbridge does (Python's json); browsers' ``JSON.parse`` rejects them.
    """
    return json.dumps(value, separators=(",", ":"), default=_json_default)


def encode_parsed(value: Any) -> str:
    """:func:`encode_json` of a value :func:`loads` returned (JSON types only), by orjson when installed.

    The text may differ from :func:`encode_json`'s (UTF-8 instead of ``\\u`` escapes, ``1e16`` for
    ``1e+16``), the values it holds do not: orjson writes ``NaN`` and the infinities as ``null``, so a text
    holding ``null`` is written again by the standard module, as is a value orjson refuses (an integer
    beyond 64 bits, a lone surrogate).
    """
    if orjson_module is not None:
        try:
            out = orjson_module.dumps(value)
        except TypeError:
            pass
        else:
            if b"null" not in out:
                return out.decode("utf-8")
    return encode_json(value)


def _json_default(value: Any) -> Any:
    if isinstance(value, bytes | bytearray | memoryview):
        return base64.b64encode(bytes(value)).decode("ascii")
    if isinstance(value, tuple | set | frozenset):
        return list(value)
    # numpy scalars and arrays, without importing numpy here.
    tolist = getattr(value, "tolist", None)
    if callable(tolist):
        return tolist()
    raise TypeError(f"a {type(value).__name__} cannot be sent in a ROS message (JSON values only)")


def publish_frame(topic: str, msg_json: str) -> str:
    """``{"op":"publish","topic":...,"msg":...}`` built around an already encoded message."""
    return f'{{"op":"publish","topic":{json.dumps(topic)},"msg":{msg_json}}}'


def status_frame(msg: str, *, level: str = "error", id: str | int | None = None) -> str:
    """A rosbridge ``status`` message."""
    body: dict[str, Any] = {"op": "status", "level": level, "msg": msg}
    if id is not None:
        body["id"] = id
    return encode_json(body)


def service_response_frame(service: str, values: Any, *, result: bool, id: str | int | None) -> str:
    """A ``service_response``: ``values`` is the response dict, or the error text when ``result`` is false."""
    body: dict[str, Any] = {"op": "service_response", "service": service, "values": values, "result": result}
    if id is not None:
        body["id"] = id
    return encode_json(body)


def call_service_frame(service: str, args: Any, *, id: str) -> str:
    """A ``call_service`` forwarded to the client that provides ``service``."""
    return encode_json({"op": "call_service", "service": service, "args": args, "id": id})


def fragment_frames(frame: str, *, fragment_size: int, id: str) -> list[str]:
    """Split ``frame`` into ``fragment`` messages whose ``data`` concatenate back to it (rosbridge v2)."""
    chunks = [frame[i : i + fragment_size] for i in range(0, len(frame), fragment_size)]
    total = len(chunks)
    return [
        encode_json({"op": "fragment", "id": id, "data": chunk, "num": num, "total": total})
        for num, chunk in enumerate(chunks)
    ]


def png_frame(frame: str) -> str:
    """rosbridge's PNG "compression": the UTF-8 JSON packed into a square-ish RGB image padded with ``\\n``.

    Follows ``rosbridge_library/internal/pngcompression.py``: width = floor(sqrt(n/3)), height =
    ceil(n/3/width), the bytes padded with newlines to width*height*3, saved as PNG, base64-encoded.
    """
    from PIL import Image  # the server extra; imported lazily like every optional dependency

    raw = frame.encode("utf-8")
    n = max(len(raw), 3)
    width = max(1, math.floor(math.sqrt(n / 3.0)))
    height = math.ceil((n / 3.0) / width)
    raw = raw.ljust(width * height * 3, b"\n")
    buffer = io.BytesIO()
    Image.frombytes("RGB", (width, height), raw).save(buffer, "png")
    data = base64.b64encode(buffer.getvalue()).decode("ascii")
    return f'{{"op":"png","data":"{data}"}}'


def decode_png_frame(data_b64: str) -> str:
    """Inverse of :func:`png_frame` (for tests and Python clients): the JSON text, padding stripped."""
    from PIL import Image

    image = Image.open(io.BytesIO(base64.b64decode(data_b64)))
    return image.convert("RGB").tobytes().decode("utf-8").rstrip("\n")


def cbor_frame(frame: str) -> bytes:
    """The frame as one CBOR item (a binary WebSocket frame), with the same values as the JSON frame.

    ``uint8[]`` data stays a base64 string as in JSON: without message definitions the bridge cannot tell
    a ``uint8[]`` field from any other string, so no RFC 8746 typed arrays are produced.
    """
    import cbor2

    return cbor2.dumps(json.loads(frame))


# ---------------------------------------------------------------------------------------------------------
# ROS 1 message conventions


def ros_time(time_s: float | None = None) -> dict[str, int]:
    """ROS 1 ``time`` as rosbridge JSON: ``{"secs": int, "nsecs": int}``; now (wall clock) by default."""
    ns = time.time_ns() if time_s is None else round(time_s * 1e9)
    secs, nsecs = divmod(ns, 1_000_000_000)
    return {"secs": secs, "nsecs": nsecs}


def ros_time_to_s(stamp: Mapping[str, Any]) -> float:
    """Seconds from a ROS 1 ``{"secs", "nsecs"}`` (or ROS 2 ``{"sec", "nanosec"}``) stamp."""
    if "secs" in stamp:
        return stamp["secs"] + stamp["nsecs"] * 1e-9
    return stamp["sec"] + stamp["nanosec"] * 1e-9


def same_type(a: str, b: str) -> bool:
    """Whether two message type names agree; ROS 2's ``pkg/msg/Name`` equals ROS 1's ``pkg/Name``."""
    return not a or not b or _short_type(a) == _short_type(b)


def _short_type(name: str) -> str:
    parts = name.split("/")
    if len(parts) == 3 and parts[1] in ("msg", "srv"):
        return f"{parts[0]}/{parts[2]}"
    return name


class FragmentBuffer:
    """Reassembles inbound ``fragment`` messages of one client, with a cap on the bytes it holds.

    Every fragment costs its data's UTF-8 size plus :data:`FRAGMENT_OVERHEAD_BYTES` (so empty fragments are
    not free), against ``max_bytes`` for all the client's pending messages together: the same cap as one
    whole message, so fragmenting a message never lets it past the size limit.
    """

    def __init__(self, *, max_bytes: int, max_pending: int = 16) -> None:
        self._max_bytes = max_bytes
        self._max_pending = max_pending
        self._parts: dict[str | int, dict[int, str]] = {}
        self._totals: dict[str | int, int] = {}
        self._costs: dict[str | int, int] = {}
        self._bytes = 0

    @property
    def pending_bytes(self) -> int:
        """Bytes (as counted against the cap) held for messages not yet complete."""
        return self._bytes

    def add(self, message: Mapping[str, Any]) -> str | None:
        """Store one fragment (validated: ``0 <= num < total``); return the whole JSON text once every part
        arrived, else ``None``."""
        frag_id, num, total, data = message["id"], message["num"], message["total"], message["data"]
        if frag_id not in self._parts:
            if len(self._parts) >= self._max_pending:
                raise ProtocolError(f"more than {self._max_pending} fragmented messages pending", id=frag_id)
            self._parts[frag_id], self._totals[frag_id], self._costs[frag_id] = {}, total, 0
        if self._totals[frag_id] != total:
            self._drop(frag_id)
            raise ProtocolError(f"fragment total changed within message {frag_id!r}", id=frag_id)
        parts = self._parts[frag_id]
        old = parts.get(num)
        cost = _fragment_cost(data) - (_fragment_cost(old) if old is not None else 0)
        parts[num] = data
        self._costs[frag_id] += cost
        self._bytes += cost
        if self._bytes > self._max_bytes:
            self._drop(frag_id)
            raise ProtocolError(
                f"fragmented message exceeds {self._max_bytes} bytes (all pending fragments of this client, "
                f"{FRAGMENT_OVERHEAD_BYTES} bytes counted per fragment besides its data)",
                id=frag_id,
            )
        if len(parts) < total:
            return None
        whole = "".join(parts[i] for i in range(total))
        self._drop(frag_id)
        return whole

    def clear(self) -> None:
        """Forget every pending message (the client left)."""
        self._parts.clear()
        self._totals.clear()
        self._costs.clear()
        self._bytes = 0

    def _drop(self, frag_id: str | int) -> None:
        self._parts.pop(frag_id, None)
        self._totals.pop(frag_id, None)
        self._bytes -= self._costs.pop(frag_id, 0)


#: Bytes each inbound fragment counts against the size cap besides its data (its bookkeeping).
FRAGMENT_OVERHEAD_BYTES: Final = 64


def _fragment_cost(data: str) -> int:
    return len(data.encode("utf-8", "surrogatepass")) + FRAGMENT_OVERHEAD_BYTES
