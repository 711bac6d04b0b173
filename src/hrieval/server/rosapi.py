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


class Registry(Protocol):
    """What the rosapi services read: the bridge's topics and services, and the parameters."""

    params: dict[str, str]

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
    return {"value": reg.params.get(name, default)}


def _set_param(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    value = args.get("value", "null")
    if not isinstance(value, str):
        value = json.dumps(value)
    reg.params[str(args.get("name", ""))] = value
    return {}


def _has_param(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    return {"exists": str(args.get("name", "")) in reg.params}


def _delete_param(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    reg.params.pop(str(args.get("name", "")), None)
    return {}


def _get_param_names(reg: Registry, args: dict[str, Any]) -> dict[str, Any]:
    return {"names": sorted(reg.params)}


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
