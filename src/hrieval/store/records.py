"""The record of one planning run: what a campaign worker returns and the store writes.

A record is plain data (numbers, strings, NumPy arrays, a JSON-able ``extra`` dict), so it pickles cheaply
between processes and machines and compares exactly between executors (:meth:`RunRecord.comparable`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

Roadmap = Literal["fresh", "reused"]

#: The labelled clearances beside ``clearance`` / ``clearance_min`` (the exact distance to everything):
#: exact to the person alone, exact to the static scene alone, the planner's conservative bound.
CLEARANCE_PARTS = (
    "clearance_person",
    "clearance_person_min",
    "clearance_static",
    "clearance_static_min",
    "clearance_bound",
    "clearance_bound_min",
)


@dataclass(frozen=True)
class RunKey:
    """What identifies a run inside a campaign: re-running a campaign skips the keys already stored."""

    experiment: str
    query: str
    """Query name inside the experiment (e.g. ``M1``)."""
    planner: str
    """Planner label in the scenario (the OMPL name unless the scenario gives a label)."""
    run: int
    """Run index, 0-based: the paper's execution sequence within (experiment, query, planner)."""


@dataclass(frozen=True)
class RunRecord:
    """One run: status, the four time parts, the path metrics and the paths themselves."""

    key: RunKey
    seed: int
    status: int
    """:class:`hrieval.planning.result.PlanStatus` value (OMPL's status enum, 0..9)."""
    status_name: str
    reason: str
    """Empty for an exact, correct solution; otherwise why not (also TIMEOUT / CRASH of the worker)."""
    time_plan_s: float = 0.0
    """ppt: IK of the goal + the planner's solve()."""
    time_interpolate_s: float = 0.0
    """it."""
    time_simplify_s: float = 0.0
    """st."""
    time_process_s: float = 0.0
    """pt: validating the final path and computing its metrics."""
    length: float = math.nan
    """Joint-space length of the final path (rad, in the scenario's distance)."""
    smoothness: float = math.nan
    clearance_mean: float = math.nan
    """Mean exact clearance (robot meshes + phone vs every shape) over the waypoints, metres; NaN when it was
    not computed (the bound is then in ``clearance_bound_mean``)."""
    clearance_min: float = math.nan
    """Minimum exact clearance over the waypoints and the segment samples, metres."""
    tcp_length_m: float = math.nan
    correct: bool = False
    waypoints: int = 0
    clearance_parts: dict[str, float] = field(default_factory=dict)
    """:data:`CLEARANCE_PARTS` name → metres: the person and static-scene clearances and the bound."""
    joint_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    """(N, dof) float64 final path, rad."""
    tcp_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """(N, 3) float64 world positions of tool0 along the path, metres."""
    roadmap: Roadmap | None = None
    """For multi-query planners run with roadmap reuse: whether this run built or reused the roadmap."""
    extra: dict[str, Any] = field(default_factory=dict)
    """JSON-able planner figures (motion checks, roadmap sizes, construction / query time)."""
    worker: str = ""
    """``host:pid`` of the process that ran it."""
    started_at: float = 0.0
    """Unix time the run started."""
    wall_s: float = 0.0
    """Wall time of the whole run in the worker (setup excluded)."""

    @property
    def solved(self) -> bool:
        """An exact solution (PlanStatus.EXACT)."""
        return self.status == 6

    @property
    def time_total_s(self) -> float:
        """T = ppt + it + st + pt (paper Eq. 1)."""
        return self.time_plan_s + self.time_interpolate_s + self.time_simplify_s + self.time_process_s

    def metrics(self) -> dict[str, float]:
        """The long-table metrics of this run (name -> value); path metrics only when the run has a path."""
        out: dict[str, float] = {
            "time": self.time_total_s,
            "ppt": self.time_plan_s,
            "it": self.time_interpolate_s,
            "st": self.time_simplify_s,
            "pt": self.time_process_s,
            "solved": float(self.solved),
            "correct": float(self.correct),
        }
        if self.waypoints > 0:
            out.update(
                length=self.length,
                smoothness=self.smoothness,
                clearance=self.clearance_mean,
                clearance_min=self.clearance_min,
                tcp_length=self.tcp_length_m,
                waypoints=float(self.waypoints),
            )
            out.update({k: float(v) for k, v in self.clearance_parts.items() if k in CLEARANCE_PARTS})
        if self.roadmap is not None:
            out["roadmap_fresh"] = float(self.roadmap == "fresh")
            for name, key in (("construction_time", "last_construction_time_s"), ("query_time", "last_query_time_s")):
                value = self.extra.get(key)
                if isinstance(value, int | float):
                    out[name] = float(value)
        return out

    def comparable(self) -> tuple:
        """Everything but timings and worker identity: equal for the same seeds on any executor."""

        def num(x: float) -> float | None:
            return None if math.isnan(x) else x

        return (
            self.key,
            self.seed,
            self.status,
            self.reason if self.status not in (4, 7) else "",
            num(self.length),
            num(self.smoothness),
            num(self.clearance_mean),
            num(self.clearance_min),
            num(self.tcp_length_m),
            tuple(sorted((k, num(v)) for k, v in self.clearance_parts.items())),
            self.correct,
            self.waypoints,
            self.joint_path.tobytes(),
            self.tcp_path.tobytes(),
            self.roadmap,
        )
