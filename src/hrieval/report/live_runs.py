"""The live loop's stored runs as values: one plan (:class:`LivePlanRecord`), one run (:class:`LiveSummary`),
and reading them back from the result database.

The live loop (:mod:`hrieval.live`) makes these records and :class:`hrieval.live.storage.StoreSink` stores
them (:mod:`hrieval.store.dynamic`); the dynamic report (:func:`hrieval.report.dynamic.write_dynamic_report`,
and :func:`hrieval.report.write_report` for a dynamic or live campaign) reads them back through this module,
so that the report does not import the loop. ``hrieval.live.records``, ``hrieval.live.session`` and
``hrieval.live.storage`` give the same names.

:func:`read_records` gives the :class:`LivePlanRecord` of a stored run back (equal to what was written, path
included), :func:`read_runs` the runs of a campaign as :class:`LiveSummary` with their records.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hrieval.errors import StoreError
from hrieval.metrics import SafetyFigures
from hrieval.metrics.safety import PlanSafety
from hrieval.store.db import open_store
from hrieval.store.dynamic import DynamicPlan, DynamicRunInfo
from hrieval.store.schema import SCHEMA_VERSION


# -- the values -----------------------------------------------------------------------------------------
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


@dataclass(frozen=True)
class LiveSummary:
    """What a live run did."""

    run_id: str
    experiment: str
    planner: str
    input: str
    seed: int
    plans: int
    solved: int
    completed: int
    """Plans executed to the end."""
    stops: int
    replans: int
    failures: int
    """Plans not executed (planner failure, invalid goal, invalid trajectory)."""
    collisions: int
    """Executed samples in contact with the person (ground truth); 0 is the requirement."""
    contact_plans: int
    """Executed plans with at least one such sample (the robot touched the person while moving or stopping)."""
    penetration_max_m: float
    """Deepest ground-truth overlap of the robot's collision spheres with the person over the run, metres."""
    mode2_targets: tuple[str, ...]
    """Targets of the mode-2 moves, in order (left, right, left, right per reaching task)."""
    scene_updates: int
    scene_update_ms_mean: float
    scene_update_hz: float
    """1 / mean wall time of a scene update (perception + merge): the paper's update-rate figure."""
    frames_received: int
    frames_dropped: int
    metrics_ms_mean: float
    """Mean wall time of computing a plan's metrics (the paper's 2.11 ms)."""
    frame_to_plan_ms_p50: float
    """Median wall time from a sensor frame to an evaluated, validated plan."""
    min_separation_m: float
    """Smallest ground-truth person–robot distance while moving or not, over the run."""
    scene_time_s: float
    wall_time_s: float
    db_path: str
    records: tuple[LivePlanRecord, ...] = field(repr=False, default=())
    notes: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("records")
        return d


# -- reading them back ------------------------------------------------------------------------------------
def from_dynamic_plan(plan: DynamicPlan) -> LivePlanRecord:
    """The live record back from the store (fields the stored record lacks take their defaults)."""
    return _build(LivePlanRecord, plan.record, path=plan.run.joint_path if plan.run.joint_path.size else None)


def _build(cls: type, data: dict[str, Any], *, fill: bool = False, **override: Any) -> Any:
    """``cls(**data)`` for a dataclass whose stored form may be older or newer: unknown keys are dropped,
    lists become the tuples the fields hold, nested safety dataclasses are rebuilt; with ``fill`` a field
    without a stored value or a default is 0, NaN, "" or () by its type (a summary field added later)."""
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name in override:
            kwargs[f.name] = override[f.name]
        elif f.name in data:
            kwargs[f.name] = _value(hints[f.name], data[f.name])
        elif fill and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            kwargs[f.name] = _neutral(hints[f.name])
    return cls(**kwargs)


def _neutral(hint: Any) -> Any:
    if hint is int:
        return 0
    if hint is float:
        return float("nan")
    if hint is str:
        return ""
    if hint is bool:
        return False
    if typing.get_origin(hint) is tuple:
        return ()
    return None


def _value(hint: Any, v: Any) -> Any:
    if v is None:
        return None
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType) and len(args) == 1:
        return _value(args[0], v)
    if hint in (PlanSafety, SafetyFigures):
        return _build(hint, v)
    if (origin is tuple or hint is tuple) and isinstance(v, list):
        return tuple(v)
    return v


def read_records(db_path: str | Path, run_key: str) -> list[LivePlanRecord]:
    """The stored plans of live run ``run_key``, by execution sequence."""
    with open_store(db_path, readonly=True) as store:
        row = store.conn.execute("SELECT id FROM dynamic_runs WHERE run_key = ?", (run_key,)).fetchone()
        if row is None:
            raise StoreError(f"no live run {run_key!r} in {db_path}")
        return [from_dynamic_plan(p) for p in store.dynamic_plans(int(row[0]))]


def read_events(db_path: str | Path, run_key: str) -> list[dict[str, Any]]:
    """The safety / stop events of live run ``run_key`` as they were stored, oldest first."""
    with open_store(db_path, readonly=True) as store:
        row = store.conn.execute("SELECT id FROM dynamic_runs WHERE run_key = ?", (run_key,)).fetchone()
        if row is None:
            raise StoreError(f"no live run {run_key!r} in {db_path}")
        return [e.data for e in store.dynamic_events(int(row[0]))]


def read_runs(db_path: str | Path, *, campaign: int | str | None = None) -> list[LiveSummary]:
    """The live runs of a campaign (default: the one updated last) as summaries with their records.

    A run that was killed has no stored summary: what its records tell (plans, solved, stops, safety) is
    computed from them, the loop's own figures (scene update rate, frames) are NaN / 0.
    """
    with open_store(db_path, readonly=True) as store:
        if store.schema_version < SCHEMA_VERSION:
            raise StoreError(
                f"{db_path} has schema version {store.schema_version}: its live runs (the live loop's old "
                f"live_* tables) are copied into the store by the migration to version {SCHEMA_VERSION}; "
                f"migrate it once with: hrieval migrate {db_path}"
            )
        info = store.campaign(campaign)
        runs = store.dynamic_runs(info.id)
        if not runs:
            raise StoreError(
                f"campaign {info.name} ({info.config_hash}) in {db_path} has no live run (it is a {info.kind} "
                "campaign); the dynamic report needs one from hrieval live or hrieval dynamic"
            )
        return [
            summary_of(run, [from_dynamic_plan(p) for p in store.dynamic_plans(run.id)], db_path=str(db_path))
            for run in runs
        ]


def summary_of(run: DynamicRunInfo, records: list[LivePlanRecord], *, db_path: str = "") -> LiveSummary:
    """The :class:`LiveSummary` of a stored run: its stored summary, else what its records give."""
    stored = dict(run.summary or {})
    nan = float("nan")
    derived: dict[str, Any] = {
        "run_id": run.run_key,
        "experiment": run.experiment,
        "planner": run.planner,
        "input": run.input,
        "seed": run.seed,
        **_plan_figures(records),
        **_safety_figures(records),
        "scene_update_ms_mean": nan,
        "scene_update_hz": nan,
        "frames_received": 0,
        "frames_dropped": 0,
        "frame_to_plan_ms_p50": nan,
        "db_path": db_path,
        "notes": () if run.summary is not None else ("killed: no summary stored, figures from the records",),
    }
    data = {**derived, **{k: v for k, v in stored.items() if v is not None}}
    data["db_path"] = db_path or data.get("db_path", "")
    return _build(LiveSummary, data, fill=True, records=tuple(records))


def _plan_figures(records: list[LivePlanRecord]) -> dict[str, Any]:
    """The summary's counts and times over a run's plan records."""
    return {
        "plans": len(records),
        "solved": sum(r.status == "EXACT" for r in records),
        "completed": sum(r.outcome == "completed" for r in records),
        "replans": sum(r.replan_of is not None for r in records),
        "failures": sum(r.outcome == "not_executed" for r in records),
        "mode2_targets": tuple(r.target for r in records if r.mode == 2 and r.replan_of is None),
        "scene_updates": sum(r.scene_updates for r in records),
        "metrics_ms_mean": float(np.mean([r.metrics_time_s for r in records]) * 1e3) if records else 0.0,
        "scene_time_s": max((r.scene_time_s for r in records), default=0.0),
        "wall_time_s": max((r.wall_end for r in records), default=0.0)
        - min((r.wall_start for r in records), default=0.0),
    }


def _safety_figures(records: list[LivePlanRecord]) -> dict[str, Any]:
    """The summary's safety figures over the plans that recorded one (stops, contacts, separation)."""
    safe = [r.safety for r in records if r.safety is not None]
    mins = [s.min_separation_true_m for s in safe]
    return {
        "stops": sum(s.stops for s in safe),
        "collisions": sum(s.collisions for s in safe),
        "contact_plans": sum(s.collisions > 0 for s in safe),
        "penetration_max_m": max((getattr(s, "penetration_max_m", 0.0) for s in safe), default=0.0),
        "min_separation_m": float(min(mins)) if mins else float("inf"),
    }


def read_metrics(db_path: str | Path, run_ids: list[str] | None = None) -> list[tuple[str, int, str, str, float]]:
    """(run_id, sequence, planner, metric, value) rows of the live runs stored in a result database, with
    the names of :meth:`LivePlanRecord.metric_rows` (the store's long table renames a few, see
    :data:`hrieval.store.dynamic.LIVE_METRIC_NAMES`)."""
    if not run_ids:
        with open_store(db_path, readonly=True) as store:
            run_ids = [r[0] for r in store.conn.execute("SELECT run_key FROM dynamic_runs ORDER BY id")]
    return [
        (key, rec.sequence, rec.planner, name, value)
        for key in run_ids
        for rec in read_records(db_path, key)
        for name, value in rec.metric_rows()
    ]
