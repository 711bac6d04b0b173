"""Synthetic result databases for the store and report tests (no planning: fast and exact)."""

from __future__ import annotations

import math
import zlib
from pathlib import Path

import numpy as np

from hrieval.store import RunKey, RunRecord, open_store

PLANNERS = ("RRT", "KPIECE1", "PRM")
EXPERIMENTS = ("E1", "E2")
QUERIES = ("M1", "M2")


def synthetic_record(exp: str, query: str, planner: str, run: int, *, failed: bool = False) -> RunRecord:
    """A run whose metrics depend on the planner (KPIECE1 slow, long, clear, rough) plus noise."""
    rng = np.random.default_rng(zlib.crc32(f"{exp}|{query}|{planner}|{run}".encode()))
    key = RunKey(exp, query, planner, run)
    if failed:
        return RunRecord(
            key=key,
            seed=run + 1,
            status=4,
            status_name="TIMEOUT",
            reason="no solution within 5 s",
            time_plan_s=5.0,
            worker="test:1",
            started_at=1.0e9 + run,
            wall_s=5.0,
        )
    scale = {"RRT": 1.0, "KPIECE1": 3.0, "PRM": 0.8}[planner]
    n = 20 + run
    path = np.cumsum(rng.normal(0, 0.05, size=(n, 6)), axis=0)
    tcp = np.cumsum(rng.normal(0, 0.01, size=(n, 3)), axis=0)
    return RunRecord(
        key=key,
        seed=run + 1,
        status=6,
        status_name="EXACT",
        reason="",
        time_plan_s=0.01 * scale + 0.001 * rng.random(),
        time_interpolate_s=1e-5,
        time_simplify_s=0.005 * scale,
        time_process_s=0.001,
        length=4.0 * scale + rng.random(),
        smoothness=0.1 * scale + 0.01 * rng.random(),
        clearance_mean=0.05 * (1.5 if planner == "KPIECE1" else 1.0) + 0.001 * rng.random(),
        clearance_min=0.02,
        tcp_length_m=0.5 * scale,
        correct=True,
        waypoints=n,
        joint_path=path,
        tcp_path=tcp,
        extra={"motion_checks": 10 + run, "note": "synthetic"},
        worker="test:1",
        started_at=1.0e9 + run,
        wall_s=0.02 * scale,
    )


def make_db(path: Path, *, runs: int = 4, failures: bool = True, provenance: dict | None = None) -> Path:
    """A database with one campaign: EXPERIMENTS × QUERIES × PLANNERS × runs (RRT's run 0 of E2/M1 fails);
    ``provenance``: the session's (default: only the machine's host name)."""
    with open_store(path) as store:
        prov = {"machine": {"hostname": "testhost"}} if provenance is None else provenance
        session = store.begin_session(executor="local", workers=1, provenance=prov)
        cid = store.ensure_campaign(
            name="synthetic",
            config_hash="0123456789abcdef",
            scenario={"name": "synthetic"},
            source="test",
            seed=0,
            reuse_roadmap=False,
            runs_requested=runs,
        )
        store.set_session_campaign(session, cid)
        pids = {p: store.ensure_planner(p, {"planner": p, "label": p, "range": 0.0}) for p in PLANNERS}
        for e in EXPERIMENTS:
            eid = store.ensure_experiment(
                cid,
                name=e,
                posture=e,
                robot="ur3",
                time_limit=5.0,
                scene={"person": {"posture": e, "x": 1.05, "y": 0.0, "yaw": math.pi}},
                queries=[{"name": q, "start_joints": [0.0] * 6} for q in QUERIES],
                provenance={},
            )
            for q in QUERIES:
                for p in PLANNERS:
                    for k in range(runs):
                        failed = failures and (e, q, p, k) == ("E2", "M1", "RRT", 0)
                        store.add_run(
                            synthetic_record(e, q, p, k, failed=failed),
                            campaign_id=cid,
                            experiment_id=eid,
                            planner_config_id=pids[p],
                            session_id=session,
                        )
        store.end_session(
            session, state="finished", runs_recorded=len(EXPERIMENTS) * len(QUERIES) * len(PLANNERS) * runs
        )
    return path
