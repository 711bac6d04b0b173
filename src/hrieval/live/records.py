"""What the live loop stores for every plan: one :class:`LivePlanRecord`, flattened to long-format metrics.

The paper stores, per iteration, "execution sequence, planner name, metric name, metric value" (§3.4); we
add the mode, the experiment, the input, the target, the outcome of the execution and the timestamps.
:meth:`LivePlanRecord.metric_rows` gives the long format (metric name → value; times in seconds, lengths
in rad or m as named); :meth:`LivePlanRecord.run_row` the rest.

Storage goes through :class:`RecordSink`: :class:`hrieval.live.storage.StoreSink` writes every plan to the
project's result database (:mod:`hrieval.store`, like a static run, one transaction per plan);
:class:`MemorySink` keeps records in memory (tests, summaries).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from hrieval.live.safety import PlanSafety


@dataclass(frozen=True)
class LivePlanRecord:
    """One plan of the live loop and what became of it."""

    run_id: str
    sequence: int
    """Execution sequence: 0, 1, 2, ... in the order the plans were made (the paper's iteration)."""
    mode: int
    """1: continuous operator tracking, 2: reaching task."""
    target: str
    """"track", "left" or "right"."""
    experiment: str
    planner: str
    input: str
    """Scene input: "depth", "pointcloud" or "ground_truth"."""
    seed: int
    """OMPL seed of this plan."""
    scene_time_s: float
    """Scene time the plan was requested."""
    wall_start: float
    """Unix time the plan started."""
    wall_end: float
    """Unix time the execution ended (or the plan, when not executed)."""
    start: tuple[float, ...]
    """Start joint state, rad."""
    goal_position: tuple[float, float, float]
    goal_orientation_xyzw: tuple[float, float, float, float]
    status: str
    """PlanStatus name (EXACT, TIMEOUT, INVALID_GOAL, ...)."""
    reason: str
    times_s: dict[str, float]
    """ppt, it, st, pt and T (paper Eq. 1), seconds (wall time)."""
    metrics: dict[str, float]
    """length, smoothness, clearance (mean), clearance_min, tcp_length_m, correct, waypoints (solved plans)."""
    metrics_time_s: float
    """Wall time of computing the metrics of this plan (the paper's 2.11 ms figure)."""
    outcome: str
    """"completed", "stopped" (the person stepped into it), "not_executed" (failed or invalid trajectory)."""
    replan_of: int | None = None
    """Sequence number of the stopped plan this one replaces."""
    trajectory_s: float = 0.0
    """Duration of the time-parameterised trajectory, seconds (scene time)."""
    executed_s: float = 0.0
    """Scene time spent executing it (including a stop)."""
    parameterize_time_s: float = 0.0
    scene_updates: int = 0
    """Scene updates applied while executing this plan."""
    safety: PlanSafety | None = None
    goal_nominal_position: tuple[float, float, float] | None = None
    """The reach point of Eqs. 6–7 for this target (``goal_position`` is the point planned to; they differ
    when the nominal point was blocked, see :func:`hrieval.live.reach.resolve_target`)."""
    goal_offset_deg: float = 0.0
    """Angle at the workspace centre between the nominal point and the point used, degrees."""
    goal_rule: str = "nominal"
    """"nominal", "nearest_valid" (the nominal point was blocked) or "blocked" (no acceptable point found)."""
    goal_displacement_m: float | None = None
    """Mode 2: distance from the mode-1 reach point to the point planned to, metres (the paper's 30 cm move);
    None for other plans. Computed by :func:`hrieval.live.reach.displacement_fields`."""
    goal_displacement_reason: str = ""
    """Mode 2: why ``goal_displacement_m`` is not the requested 0.30 m (empty when it is, ±1 cm)."""
    path: np.ndarray | None = field(default=None, repr=False, compare=False)
    """(N, dof) final path (not stored as metrics)."""

    def metric_rows(self) -> list[tuple[str, float]]:
        """(metric name, value) rows in long format."""
        rows: list[tuple[str, float]] = [(f"time_{k}", float(v)) for k, v in self.times_s.items()]
        rows += [(k, float(v)) for k, v in self.metrics.items()]
        rows += [
            ("metrics_time", float(self.metrics_time_s)),
            ("solved", float(self.status == "EXACT")),
            ("trajectory_duration", float(self.trajectory_s)),
            ("executed_duration", float(self.executed_s)),
            ("parameterize_time", float(self.parameterize_time_s)),
            ("scene_updates", float(self.scene_updates)),
            ("goal_offset_deg", float(self.goal_offset_deg)),
        ]
        if self.goal_displacement_m is not None:
            rows.append(("goal_displacement", float(self.goal_displacement_m)))
        s = self.safety
        if s is not None:
            rows += [("stops", float(s.stops)), ("replans", float(s.replans)), ("collisions", float(s.collisions))]
            rows += [("contact", float(s.contact)), ("penetration_max", float(s.penetration_max_m))]
            for prefix, fig in (("", s.figures), ("measured_", s.measured)):
                if fig is None:
                    continue
                rows += [
                    (f"{prefix}min_separation", fig.min_separation_m),
                    (f"{prefix}protective_distance_max", fig.protective_distance_max_m),
                    (f"{prefix}time_below_protective", fig.time_below_protective_s),
                    (f"{prefix}ssm_stops", float(fig.stops)),
                ]
        return rows

    def run_row(self) -> dict[str, Any]:
        """Everything but the metrics, JSON-friendly."""
        d = {k: v for k, v in asdict(self).items() if k not in ("metrics", "times_s", "safety", "path")}
        d["start"] = list(self.start)
        d["goal_position"] = list(self.goal_position)
        d["goal_orientation_xyzw"] = list(self.goal_orientation_xyzw)
        if self.goal_nominal_position is not None:
            d["goal_nominal_position"] = list(self.goal_nominal_position)
        return d


class RecordSink(Protocol):
    def begin_run(self, run_id: str, info: dict[str, Any]) -> None: ...

    def write(self, record: LivePlanRecord) -> None: ...

    def end_run(self, run_id: str, summary: dict[str, Any], *, state: str = "finished") -> None:
        """The run ended: ``state`` finished, interrupted (Ctrl-C, stop) or failed (an exception)."""
        ...

    def close(self) -> None: ...


class MemorySink:
    """Records kept in a list."""

    def __init__(self) -> None:
        self.records: list[LivePlanRecord] = []
        self.runs: dict[str, dict[str, Any]] = {}

    def begin_run(self, run_id: str, info: dict[str, Any]) -> None:
        self.runs[run_id] = dict(info)

    def write(self, record: LivePlanRecord) -> None:
        self.records.append(record)

    def event(self, run_id: str, event: dict[str, Any]) -> None:
        self.runs.setdefault(run_id, {}).setdefault("events", []).append(dict(event))

    def end_run(self, run_id: str, summary: dict[str, Any], *, state: str = "finished") -> None:
        self.runs.setdefault(run_id, {}).update(summary=summary, state=state)

    def close(self) -> None:
        pass


def read_metrics(db_path: str | Path, run_ids: list[str] | None = None) -> list[tuple[str, int, str, str, float]]:
    """(run_id, sequence, planner, metric, value) rows of the live runs stored in a result database, with
    the names of :meth:`LivePlanRecord.metric_rows` (the store's long table renames a few, see
    :data:`hrieval.store.dynamic.LIVE_METRIC_NAMES`)."""
    from hrieval.live.storage import read_records
    from hrieval.store.db import open_store

    if not run_ids:
        with open_store(db_path, readonly=True) as store:
            run_ids = [r[0] for r in store.conn.execute("SELECT run_key FROM dynamic_runs ORDER BY id")]
    return [
        (key, rec.sequence, rec.planner, name, value)
        for key in run_ids
        for rec in read_records(db_path, key)
        for name, value in rec.metric_rows()
    ]
