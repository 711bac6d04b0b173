"""live stage of hrieval: the paper's Algorithm 1 in real time or scene time, trajectory execution on a
simulated UR3 or a real UR over RTDE, per-plan metrics and safety figures, and the dynamic campaign.

Entry points: :func:`run_live` (``hrieval live``), :func:`run_dynamic` (``hrieval dynamic``),
:func:`build_live` (an assembled :class:`LiveLoop`, for the server and tests).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

_EXPORTS = {
    "run_live": "hrieval.live.session",
    "build_live": "hrieval.live.session",
    "LiveSummary": "hrieval.live.session",
    "run_dynamic": "hrieval.live.dynamic",
    "DynamicSummary": "hrieval.live.dynamic",
    "DynamicCampaign": "hrieval.live.dynamic",
    "LiveLoop": "hrieval.live.loop",
    "LoopConfig": "hrieval.live.loop",
    "LiveEvent": "hrieval.live.loop",
    "LivePlanRecord": "hrieval.live.records",
}

if TYPE_CHECKING:
    from hrieval.live.dynamic import DynamicCampaign, DynamicSummary, run_dynamic
    from hrieval.live.loop import LiveEvent, LiveLoop, LoopConfig
    from hrieval.live.records import LivePlanRecord
    from hrieval.live.session import LiveSummary, build_live, run_live


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'hrieval.live' has no attribute {name!r}")


__all__ = [
    "DynamicCampaign",
    "DynamicSummary",
    "LiveEvent",
    "LiveLoop",
    "LivePlanRecord",
    "LiveSummary",
    "LoopConfig",
    "build_live",
    "run_dynamic",
    "run_live",
]
