"""Queries and plan results: a failed plan is a result with a status and a reason, never None."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hrieval.metrics import PathMetrics


class PlanStatus(enum.IntEnum):
    """OMPL's ``PlannerStatus`` values (the numbers of the status enum in OMPL benchmark logs)."""

    UNKNOWN = 0
    INVALID_START = 1
    INVALID_GOAL = 2
    UNRECOGNIZED_GOAL_TYPE = 3
    TIMEOUT = 4
    APPROXIMATE = 5
    EXACT = 6
    CRASH = 7
    ABORT = 8
    INFEASIBLE = 9

    @property
    def ompl_string(self) -> str:
        """The text OMPL's ``PlannerStatus::asString`` prints (ABORT and INFEASIBLE print 'Unknown status')."""
        return OMPL_STATUS_STRINGS[self.value]


OMPL_STATUS_STRINGS = (
    "Unknown status",
    "Invalid start",
    "Invalid goal",
    "Unrecognized goal type",
    "Timeout",
    "Approximate solution",
    "Exact solution",
    "Crash",
    "Unknown status",
    "Unknown status",
)


@dataclass(frozen=True)
class JointGoal:
    """A goal joint state."""

    q: np.ndarray
    """(dof,) float64, rad."""


@dataclass(frozen=True)
class PoseGoal:
    """A goal pose of ``link`` (geometry_msgs/PoseStamped in the world frame), solved through IK."""

    position: np.ndarray
    """(3,) float64 world position, metres."""
    orientation_xyzw: np.ndarray
    """(4,) float64 unit quaternion (x, y, z, w)."""
    link: str = "tool0"
    position_tolerance: float = 1e-3
    """Metres; a final waypoint farther than this from the goal makes the plan not correct."""
    orientation_tolerance: float = 1e-2
    """Rad."""


@dataclass(frozen=True)
class Query:
    """A start state and a goal; ``name`` identifies it in campaigns (e.g. "E2/M1")."""

    start: np.ndarray
    """(dof,) float64, rad."""
    goal: JointGoal | PoseGoal
    name: str = ""


@dataclass(frozen=True)
class PlanTimes:
    """The parts of the planning time T = ppt + it + st + pt (paper Eq. 1), seconds."""

    plan: float = 0.0
    """ppt: the planner's solve() (IK of a pose goal included)."""
    interpolate: float = 0.0
    """it: densifying the path to its waypoints."""
    simplify: float = 0.0
    """st: shortcutting and smoothing."""
    process: float = 0.0
    """pt: validating the final path and computing its metrics."""

    @property
    def total(self) -> float:
        return self.plan + self.interpolate + self.simplify + self.process


@dataclass(frozen=True)
class PlanResult:
    planner: str
    status: PlanStatus
    reason: str
    """Empty for an exact solution; otherwise why not (which body collides, which goal is unreachable)."""
    times: PlanTimes
    path: np.ndarray
    """(N, dof) float64 final path (interpolated when interpolation is on); (0, dof) when unsolved."""
    raw_path: np.ndarray
    """(K, dof) float64 path as the planner returned it, before simplification."""
    metrics: PathMetrics | None
    tcp_path: np.ndarray
    """(N, 3) float64 world positions of tool0 along ``path``."""
    seed: int | None = None
    config: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    """Planner-specific figures (roadmap sizes, construction vs query time, goal state index)."""

    @property
    def solved(self) -> bool:
        return self.status == PlanStatus.EXACT
