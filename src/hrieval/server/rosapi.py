"""The ``/rosapi/*`` pseudo-services that roslibjs and roslibpy call for introspection.

Answered inside the bridge from its own registry: ``/rosapi/topics``, ``/rosapi/topic_type``,
``/rosapi/topics_for_type``, ``/rosapi/services``, ``/rosapi/service_type``, ``/rosapi/services_for_type``,
``/rosapi/nodes``, ``/rosapi/get_time`` and a small in-memory parameter server (``get_param``,
``set_param``, ``has_param``, ``delete_param``, ``get_param_names``; values are JSON strings as in rosapi).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any, Final, Protocol

from hrieval.server.protocol import ros_time, same_type

#: The node name the bridge reports for itself.
NODE_NAME: Final = "/hrieval_bridge"


class ParamError(ValueError):
    """A ``set_param`` the parameter store refuses (too large); the call fails with this message."""


class ParamStore:
    """The in-memory parameter server: name -> JSON string, bounded per value and in total.

    Parameters are global, as on a ROS parameter server: they outlive the client that set them, which is why
    the store is bounded. Sizes are UTF-8 bytes; the total counts every name and value.
    """

    def __init__(self, *, max_value_bytes: int, max_total_bytes: int) -> None:
        self.max_value_bytes = max_value_bytes
        self.max_total_bytes = max_total_bytes
        self._values: dict[str, str] = {}
        self._sizes: dict[str, int] = {}
        self.total_bytes = 0
        """Bytes held now (names and values)."""

    def get(self, name: str, default: str) -> str:
        return self._values.get(name, default)

    def __contains__(self, name: object) -> bool:
        return name in self._values

    def names(self) -> list[str]:
        return sorted(self._values)

    def set(self, name: str, value: str) -> None:
        """Store ``value`` under ``name``; :class:`ParamError` (nothing changed) when a bound is exceeded."""
        value_bytes = len(value.encode("utf-8", "surrogatepass"))
        if value_bytes > self.max_value_bytes:
            raise ParamError(f"parameter {name[:80]!r}: value of {value_bytes} bytes exceeds {self.max_value_bytes}")
        size = len(name.encode("utf-8", "surrogatepass")) + value_bytes
        total = self.total_bytes - self._sizes.get(name, 0) + size
        if total > self.max_total_bytes:
            raise ParamError(
                f"parameter {name[:80]!r}: the parameter store would hold {total} bytes, over its "
                f"{self.max_total_bytes}-byte limit; delete parameters first"
            )
        self._values[name], self._sizes[name], self.total_bytes = value, size, total

    def delete(self, name: str) -> None:
        if name in self._values:
            del self._values[name]
            self.total_bytes -= self._sizes.pop(name)


class Registry(Protocol):
    """What the rosapi services read: the bridge's topics and services, and the parameters."""

    params: ParamStore

    def topic_types(self) -> dict[str, str]:
        """Active topic -> message type ("" when unknown)."""
        ...

    def service_types(self) -> dict[str, str]:
        """Available service -> service type."""
        ...


Handler = Callable[[Registry, dict[str, Any]], dict[str, Any]]


def _topics(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    items = sorted(reg.topic_types().items())
    return {"topics": [t for t, _ in items], "types": [ty for _, ty in items]}


def _topic_type(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    return {"type": reg.topic_types().get(str(args.get("topic", "")), "")}


def _topics_for_type(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    wanted = str(args.get("type", ""))
    return {"topics": sorted(t for t, ty in reg.topic_types().items() if ty and same_type(ty, wanted))}


def _services(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    return {"services": sorted(reg.service_types())}


def _service_type(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    return {"type": reg.service_types().get(str(args.get("service", "")), "")}


def _services_for_type(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    wanted = str(args.get("type", ""))
    return {"services": sorted(s for s, ty in reg.service_types().items() if same_type(ty, wanted))}


def _nodes(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    return {"nodes": [NODE_NAME]}


def _get_time(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    return {"time": ros_time()}


def _get_param(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    name = str(args.get("name", ""))
    default = args.get("default") or "null"
    return {"value": reg.params.get(name, str(default))}


def _set_param(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    value = args.get("value", "null")
    if not isinstance(value, str):
        value = json.dumps(value)
    reg.params.set(str(args.get("name", "")), value)
    return {}


def _has_param(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    return {"exists": str(args.get("name", "")) in reg.params}


def _delete_param(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    reg.params.delete(str(args.get("name", "")))
    return {}


def _get_param_names(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    return {"names": reg.params.names()}


def resolve(name: str) -> str | None:
    """The rosapi service ``name`` calls, or ``None``; roslibjs 2.x says ``rosapi/topics`` without the slash.

    The bridge node lives in the root namespace, so ROS resolves the relative name to ``/rosapi/topics``.
    """
    absolute = name if name.startswith("/") else f"/{name}"
    return absolute if absolute in SERVICES else None


#: service name -> (service type, handler).
SERVICES: Final[dict[str, tuple[str, Handler]]] = {
    "/rosapi/topics": ("rosapi/Topics", _topics),
    "/rosapi/topic_type": ("rosapi/TopicType", _topic_type),
    "/rosapi/topics_for_type": ("rosapi/TopicsForType", _topics_for_type),
    "/rosapi/services": ("rosapi/Services", _services),
    "/rosapi/service_type": ("rosapi/ServiceType", _service_type),
    "/rosapi/services_for_type": ("rosapi/ServicesForType", _services_for_type),
    "/rosapi/nodes": ("rosapi/Nodes", _nodes),
    "/rosapi/get_time": ("rosapi/GetTime", _get_time),
    "/rosapi/get_param": ("rosapi/GetParam", _get_param),
    "/rosapi/set_param": ("rosapi/SetParam", _set_param),
    "/rosapi/has_param": ("rosapi/HasParam", _has_param),
    "/rosapi/delete_param": ("rosapi/DeleteParam", _delete_param),
    "/rosapi/get_param_names": ("rosapi/GetParamNames", _get_param_names),
}
