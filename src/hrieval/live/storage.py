"""The live loop's records into the project's result database (:mod:`hrieval.store`).

:class:`StoreSink` is the :class:`~hrieval.live.records.RecordSink` of ``hrieval live``, ``hrieval dynamic``
and ``hrieval serve``: every plan goes through :meth:`ResultStore.add_dynamic_plan` in one transaction (a
``runs`` row like a static run's, the paper's long-format metrics, the plan's dynamic row — see
:mod:`hrieval.store.dynamic`), so a killed run keeps every plan stored before it, and ``hrieval report`` and
``hrieval export`` read a dynamic campaign like a static one.

Campaigns: a sink given ``campaign=`` (the dynamic campaign) puts all its runs in that campaign; otherwise
every live run is a campaign of its own, named after the run (``live-E1-RRTConnect-depth-...``).

Reading them back (:func:`read_records`, :func:`read_events`, :func:`read_runs`, :func:`summary_of`) is
:mod:`hrieval.report.live_runs`, below this package so that the report reads live runs without importing
the loop; the names are importable from here too.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import threading
from pathlib import Path
from typing import Any, Literal

import numpy as np

from hrieval.errors import StoreError
from hrieval.report.live_runs import (
    LivePlanRecord,
    from_dynamic_plan,
    read_events,
    read_records,
    read_runs,
    summary_of,
)
from hrieval.store.db import ResultStore, open_store
from hrieval.store.dynamic import STATUS_VALUES, DynamicPlan, DynamicRunInfo, experiment_name, live_metrics
from hrieval.store.provenance import config_hash, provenance
from hrieval.store.records import RunKey, RunRecord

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

    def campaign_of(self, run_id: str) -> int | None:
        """The campaign id of a begun run (None: not begun)."""
        with self._lock:
            run = self._runs.get(run_id)
        return None if run is None else run.campaign_id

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


__all__ = [
    "StoreSink",
    "from_dynamic_plan",
    "read_events",
    "read_records",
    "read_runs",
    "record_dict",
    "summary_of",
    "to_dynamic_plan",
]
