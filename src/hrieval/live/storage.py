"""The live loop's records in the project's result database (:mod:`hrieval.store`), and back.

:class:`StoreSink` is the :class:`~hrieval.live.records.RecordSink` of ``hrieval live``, ``hrieval dynamic``
and ``hrieval serve``: every plan goes through :meth:`ResultStore.add_dynamic_plan` in one transaction (a
``runs`` row like a static run's, the paper's long-format metrics, the plan's dynamic row — see
:mod:`hrieval.store.dynamic`), so a killed run keeps every plan stored before it, and ``hrieval report`` and
``hrieval export`` read a dynamic campaign like a static one.

Campaigns: a sink given ``campaign=`` (the dynamic campaign) puts all its runs in that campaign; otherwise
every live run is a campaign of its own, named after the run (``live-E1-RRTConnect-depth-...``).

Reading: :func:`read_records` gives the :class:`~hrieval.live.records.LivePlanRecord` of a stored run back
(equal to what was written, path included), :func:`read_runs` the runs of a campaign as
:class:`~hrieval.live.session.LiveSummary` with their records, which is what the dynamic report
(:func:`hrieval.report.dynamic.write_dynamic_report`) takes.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import threading
import types
import typing
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from hrieval.errors import StoreError
from hrieval.live.records import LivePlanRecord
from hrieval.live.safety import PlanSafety
from hrieval.metrics import SafetyFigures
from hrieval.store.db import ResultStore, open_store
from hrieval.store.dynamic import STATUS_VALUES, DynamicPlan, DynamicRunInfo, experiment_name, live_metrics
from hrieval.store.provenance import config_hash, provenance
from hrieval.store.records import RunKey, RunRecord
from hrieval.store.schema import SCHEMA_VERSION

if TYPE_CHECKING:
    from hrieval.live.session import LiveSummary

Kind = Literal["live", "dynamic"]


# -- records <-> the store ----------------------------------------------------------------------------------
def to_dynamic_plan(record: LivePlanRecord, *, worker: str = "") -> DynamicPlan:
    """The store's form of a live record (``runs`` row + long metrics + dynamic row)."""
    m = record.metrics or {}
    t = record.times_s or {}
    path = np.zeros((0, 0)) if record.path is None else np.asarray(record.path, dtype=np.float64)
    if path.ndim != 2:
        path = path.reshape(len(path), -1) if path.size else np.zeros((0, 0))
    waypoints = int(path.shape[0]) if path.size else int(m.get("waypoints", 0) or 0)
    nan = float("nan")
    run = RunRecord(
        key=RunKey(experiment_name(record.experiment, record.input), record.target, record.planner, record.sequence),
        seed=int(record.seed),
        status=STATUS_VALUES.get(record.status, 0),
        status_name=record.status,
        reason=record.reason,
        time_plan_s=float(t.get("ppt", 0.0)),
        time_interpolate_s=float(t.get("it", 0.0)),
        time_simplify_s=float(t.get("st", 0.0)),
        time_process_s=float(t.get("pt", 0.0)),
        length=float(m.get("length", nan)),
        smoothness=float(m.get("smoothness", nan)),
        clearance_mean=float(m.get("clearance", nan)),
        clearance_min=float(m.get("clearance_min", nan)),
        tcp_length_m=float(m.get("tcp_length_m", nan)),
        correct=bool(m.get("correct", 0.0)),
        waypoints=waypoints if path.size else 0,
        joint_path=path,
        worker=worker,
        started_at=float(record.wall_start),
        wall_s=float(record.wall_end) - float(record.wall_start),
    )
    return DynamicPlan(
        run=run,
        mode=int(record.mode),
        target=record.target,
        input=record.input,
        scene_time_s=float(record.scene_time_s),
        wall_start=float(record.wall_start),
        wall_end=float(record.wall_end),
        outcome=record.outcome,
        replan_of=record.replan_of,
        metrics={**live_metrics(record.metric_rows(), run), "mode": float(record.mode)},
        record=record_dict(record),
    )


def record_dict(record: LivePlanRecord) -> dict[str, Any]:
    """Every field of the record but the path, JSON-able (the safety figures as nested dicts)."""
    return dataclasses.asdict(dataclasses.replace(record, path=None)) | {"path": None}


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


# -- the sink -------------------------------------------------------------------------------------------
class StoreSink:
    """Live records into the result database at ``db_path``: one transaction per plan.

    Args:
        db_path: the result database (created or migrated to the current schema).
        kind: "live" (``hrieval live`` / ``serve``) or "dynamic" (``hrieval dynamic``).
        campaign: name of the campaign all runs of this sink go into; None: a campaign per run.
        campaign_key: what makes that campaign a new one (e.g. the invocation's time stamp); its config
            hash is made from kind, name, key and ``scenario``.
        scenario: JSON-able description of the campaign (experiments, planners, inputs, iterations, loop
            config), stored with it.
        source: what ran it, stored with the campaign.
    """

    def __init__(
        self,
        db_path: str | Path,
        *,
        kind: Kind = "live",
        campaign: str | None = None,
        campaign_key: str = "",
        scenario: dict[str, Any] | None = None,
        source: str = "",
    ) -> None:
        if kind not in ("live", "dynamic"):
            raise StoreError(f"unknown live campaign kind {kind!r}; valid: live, dynamic")
        self.db_path = Path(db_path)
        folder = self.db_path.parent
        if not folder.is_dir():  # as hrieval bench: a mistyped --db is reported, not created, before the run
            raise StoreError(
                f"cannot create result database {self.db_path}: folder {folder} does not exist; create it first"
            )
        self.kind = kind
        self.campaign = campaign
        self.campaign_key = campaign_key
        self.scenario = dict(scenario or {})
        self.source = source or f"hrieval {kind}"
        self.worker = f"{socket.gethostname()}:{os.getpid()}"
        self._lock = threading.Lock()  # the bridge writes from its loop thread; calls are serialised
        self._store: ResultStore | None = None
        self._sessions: dict[int, int] = {}  # campaign id -> session id
        self._runs: dict[str, DynamicRunInfo] = {}
        self._ended: dict[str, str] = {}  # run key -> end state
        self._campaign_id: int | None = None
        self._prov: dict[str, Any] | None = None

    @property
    def store(self) -> ResultStore:
        if self._store is None:
            self._store = open_store(self.db_path, shared=True)
        return self._store

    def _provenance(self) -> dict[str, Any]:
        if self._prov is None:
            self._prov = provenance() | {"kind": self.kind, "source": self.source}
        return self._prov

    def _campaign_for(self, run_id: str, info: dict[str, Any]) -> int:
        if self.campaign is not None and self._campaign_id is not None:
            return self._campaign_id
        name = self.campaign or run_id
        scenario = self.scenario or {
            "kind": self.kind,
            "experiments": [info.get("experiment")],
            "planners": [{"planner": info.get("planner")}],
            "inputs": [info.get("input")],
            "iterations": (info.get("config") or {}).get("iterations"),
        }
        scenario = {"kind": self.kind, **scenario}
        key = self.campaign_key if self.campaign is not None else run_id
        cid = self.store.ensure_campaign(
            name=name,
            config_hash=config_hash({"kind": self.kind, "name": name, "key": key, "scenario": scenario}),
            scenario=scenario,
            source=self.source,
            seed=int(info.get("seed") or 0),
            reuse_roadmap=False,
            runs_requested=int(scenario.get("runs_requested") or scenario.get("iterations") or 0),
            kind=self.kind,
        )
        if self.campaign is not None:
            self._campaign_id = cid
        if cid not in self._sessions:
            self._sessions[cid] = self.store.begin_session(
                executor=self.kind, workers=1, provenance=self._provenance(), campaign_id=cid
            )
        return cid

    def begin_run(self, run_id: str, info: dict[str, Any]) -> None:
        """Register a live run: its campaign (new or this sink's), experiment row, planner and session."""
        with self._lock:
            self._begin(run_id, info)

    def _begin(self, run_id: str, info: dict[str, Any]) -> DynamicRunInfo:
        cid = self._campaign_for(run_id, info)
        config = dict(info.get("config") or {})
        experiment, inp = str(info.get("experiment") or ""), str(info.get("input") or "")
        planner = str(info.get("planner") or config.get("planner") or "")
        scene = {
            "input": inp,
            "placement": config.get("placement"),
            "workspace": config.get("workspace"),
            "frame_rate_hz": config.get("frame_rate_hz"),
        }
        exp_id = self.store.ensure_experiment(
            cid,
            name=experiment_name(experiment, inp),
            posture=experiment,
            robot=str(info.get("robot", "ur3")),
            time_limit=float(config.get("time_limit_s", 0.0) or 0.0),
            scene=scene,
            queries=[],
            provenance=self._provenance(),
            scene_type="dynamic",
        )
        run = self.store.begin_dynamic_run(
            campaign_id=cid,
            experiment_id=exp_id,
            planner_config_id=self.store.ensure_planner(planner, _planner_settings(planner)),
            session_id=self._sessions.get(cid),
            run_key=run_id,
            kind=self.kind,
            experiment=experiment,
            planner=planner,
            input=inp,
            seed=int(info.get("seed") or 0),
            info=info,
        )
        self._runs[run_id] = run
        return run

    def write(self, record: LivePlanRecord) -> None:
        """Store one plan (one transaction). A run that was not begun is begun from the record."""
        with self._lock:
            run = self._runs.get(record.run_id)
            if run is None:
                run = self._begin(
                    record.run_id,
                    {
                        "kind": self.kind,
                        "experiment": record.experiment,
                        "planner": record.planner,
                        "input": record.input,
                        "seed": record.seed,
                    },
                )
            if record.planner and record.planner != run.planner:  # a goal's own planner (handle_goal(planner=))
                pid = self.store.ensure_planner(record.planner, _planner_settings(record.planner))
                run = dataclasses.replace(run, planner_config_id=pid)
            self.store.add_dynamic_plan(run, to_dynamic_plan(record, worker=self.worker))

    def event(self, run_id: str, event: dict[str, Any]) -> None:
        """Store a safety / stop event of run ``run_id`` now (its own transaction): a killed run keeps it."""
        with self._lock:
            run = self._runs.get(run_id)
            if run is None:
                raise StoreError(f"live run {run_id!r} was not begun; begin_run before storing its events")
            self.store.add_dynamic_event(run.id, event)

    def end_run(self, run_id: str, summary: dict[str, Any], *, state: str = "finished") -> None:
        """Store the run's summary and how it ended (finished, interrupted or failed)."""
        if state not in ("finished", "interrupted", "failed"):
            raise StoreError(f"unknown end state {state!r} of live run {run_id}; valid: failed, finished, interrupted")
        with self._lock:
            run = self._runs.get(run_id)
            if run is not None:
                self.store.end_dynamic_run(run.id, summary=summary, state=state)
                self._ended[run_id] = state

    def close(self) -> None:
        with self._lock:
            if self._store is None:
                return
            for sid in self._sessions.values():
                runs = [r for r in self._runs.values() if r.session_id == sid]
                plans = sum(
                    self._store.conn.execute(
                        "SELECT COUNT(*) FROM dynamic_plans WHERE dynamic_run_id = ?", (r.id,)
                    ).fetchone()[0]
                    for r in runs
                )
                for r in runs:  # a run never ended was cut short
                    if r.run_key not in self._ended:
                        self._store.end_dynamic_run(r.id, summary=None, state="interrupted")
                # The session ends as its worst run.
                states = {self._ended.get(r.run_key, "interrupted") for r in runs}
                state = next((s for s in ("failed", "interrupted") if s in states), "finished")
                self._store.end_session(sid, state=state, runs_recorded=int(plans))
            self._store.close()
            self._store = None


def _planner_settings(planner: str) -> dict[str, Any]:
    """The resolved config the loop plans with (the planner's defaults, as a static campaign stores them)."""
    from hrieval.planning.configs import planner_config

    try:
        return {"label": planner, **planner_config(planner).settings()}
    except Exception:  # a planner name the configs do not know (e.g. an external goal's): the name only
        return {"label": planner, "planner": planner}


# -- reading ----------------------------------------------------------------------------------------------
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
    from hrieval.live.session import LiveSummary

    stored = dict(run.summary or {})
    safe = [r.safety for r in records if r.safety is not None]
    mins = [s.min_separation_true_m for s in safe]
    nan = float("nan")
    derived: dict[str, Any] = {
        "run_id": run.run_key,
        "experiment": run.experiment,
        "planner": run.planner,
        "input": run.input,
        "seed": run.seed,
        "plans": len(records),
        "solved": sum(r.status == "EXACT" for r in records),
        "completed": sum(r.outcome == "completed" for r in records),
        "stops": sum(s.stops for s in safe),
        "replans": sum(r.replan_of is not None for r in records),
        "failures": sum(r.outcome == "not_executed" for r in records),
        "collisions": sum(s.collisions for s in safe),
        "contact_plans": sum(s.collisions > 0 for s in safe),
        "penetration_max_m": max((getattr(s, "penetration_max_m", 0.0) for s in safe), default=0.0),
        "mode2_targets": tuple(r.target for r in records if r.mode == 2 and r.replan_of is None),
        "scene_updates": sum(r.scene_updates for r in records),
        "scene_update_ms_mean": nan,
        "scene_update_hz": nan,
        "frames_received": 0,
        "frames_dropped": 0,
        "metrics_ms_mean": float(np.mean([r.metrics_time_s for r in records]) * 1e3) if records else 0.0,
        "frame_to_plan_ms_p50": nan,
        "min_separation_m": float(min(mins)) if mins else float("inf"),
        "scene_time_s": max((r.scene_time_s for r in records), default=0.0),
        "wall_time_s": max((r.wall_end for r in records), default=0.0)
        - min((r.wall_start for r in records), default=0.0),
        "db_path": db_path,
        "notes": () if run.summary is not None else ("killed: no summary stored, figures from the records",),
    }
    data = {**derived, **{k: v for k, v in stored.items() if v is not None}}
    data["db_path"] = db_path or data.get("db_path", "")
    return _build(LiveSummary, data, fill=True, records=tuple(records))
