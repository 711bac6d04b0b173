"""One error base for the package, one subclass per area.

Every message says what was wrong and what is accepted. The CLI catches :class:`HrievalError` once at the
top and prints it; the library never prints or exits.
"""

from __future__ import annotations

from collections.abc import Iterable


class HrievalError(Exception):
    """Base of every error hrieval raises on purpose (bad input, missing optional part, ...)."""


class RobotModelError(HrievalError):
    """A robot description (URDF, meshes, joint names) could not be loaded or is inconsistent."""


class SceneError(HrievalError):
    """A scene, posture or experiment is unknown or malformed."""


class PerceptionError(HrievalError):
    """A sensor frame, camera mode or bag is malformed or of an unsupported kind."""


class PlanningError(HrievalError):
    """A planner name, planner config or query is invalid (a failed plan is a PlanResult, not this)."""


class StoreError(HrievalError):
    """A result database or export file is unreadable, of a wrong schema version, or not writable."""


class CampaignError(HrievalError):
    """A scenario file or campaign definition is invalid."""


class ServerError(HrievalError):
    """The bridge server could not start or was misconfigured."""


class MissingDependencyError(HrievalError):
    """An optional dependency is needed for this feature; the message names the extra (or package) to install."""


def unknown_name(kind: str, name: str, valid: Iterable[str]) -> str:
    """Message for an unknown name, listing the accepted ones (docs/conventions.md, "Code conventions")."""
    choices = ", ".join(sorted(valid))
    return f"unknown {kind} {name!r}; valid {kind}s: {choices}"
