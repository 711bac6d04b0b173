"""Recommend for a scene not measured yet, from the nearest scenes measured before (several databases).

A scene is described as it is stored with every experiment: the robot, the person (posture, floor position
x, y in m, heading yaw in rad), the obstacles (the scene's ``obstacles`` list, by name, when it has one) and
the queries (start and goal of tool0, or joint states). The **distance** between two scenes is in metres:

.. math::

    d = \\|\\Delta(x, y)\\| + 0.1\\,|\\Delta\\mathrm{yaw}| + 0.5\\,[\\text{posture differs}]
        + 0.25\\,|\\text{obstacles}_a \\,\\triangle\\, \\text{obstacles}_b| + \\bar d_\\text{query}

with yaw in rad (wrapped to [0, π]), the obstacle term counting the obstacles in one scene and not the other,
and :math:`\\bar d_\\text{query}` the mean over the new scene's queries of the distance to the nearest stored
query (start and goal tool0 positions, metres: ``‖Δstart‖ + ‖Δgoal‖``; joint states: the joint-space
distance in rad, counted as metres — a rough 0.3 m per rad for a UR3's reach). A different robot is not
comparable (d = ∞). 0.5 m for another posture is "as different as standing half a metre away"; the
weights are a documented convention, not a fitted model, and the recommendation always says how far its
evidence is.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hrieval.errors import StoreError
from hrieval.report.recommend import Recommendation, RecommendError, recommend
from hrieval.store.db import open_store

POSTURE_M = 0.5
YAW_M_PER_RAD = 0.1
OBSTACLE_M = 0.25
JOINT_M_PER_RAD = 0.3


@dataclass(frozen=True)
class SceneDistance:
    db_path: Path
    campaign: str
    experiment: str
    distance_m: float
    """Total distance (metre-equivalent, see the module docstring)."""
    parts: Mapping[str, float]
    """position, yaw, posture, obstacles, queries: each term of the distance (m)."""


@dataclass(frozen=True)
class HistoryRecommendation:
    nearest: tuple[SceneDistance, ...]
    """Measured scenes, nearest first."""
    recommendation: Recommendation
    """The ranking on the nearest measured scene."""
    advice: str


def _xyz(state: Any) -> np.ndarray | None:
    if isinstance(state, Mapping) and "position" in state:
        return np.asarray(state["position"], dtype=np.float64)
    return None


def _joints(state: Any) -> np.ndarray | None:
    if isinstance(state, Mapping) and "joints" in state:
        return np.asarray(state["joints"], dtype=np.float64)
    return None


def _query_distance(a: Mapping, b: Mapping) -> float:
    total = 0.0
    for end in ("start", "goal"):
        pa, pb = _xyz(a.get(end)), _xyz(b.get(end))
        if pa is not None and pb is not None:
            total += float(np.linalg.norm(pa - pb))
            continue
        ja, jb = _joints(a.get(end)), _joints(b.get(end))
        if ja is not None and jb is not None and ja.shape == jb.shape:
            total += JOINT_M_PER_RAD * float(np.linalg.norm(ja - jb))
        elif a.get(end) is not None and b.get(end) is not None:
            total += 1.0  # a pose against a joint state: not comparable, counted as 1 m
    return total


def scene_distance(new: Mapping[str, Any], old: Mapping[str, Any]) -> tuple[float, dict[str, float]]:
    """Distance (m) between two scene descriptions ``{robot, person, obstacles?, queries}`` and its terms."""
    if new.get("robot", "ur3") != old.get("robot", "ur3"):
        return math.inf, {"robot": math.inf}
    pa, pb = new.get("person") or {}, old.get("person") or {}  # None: no person
    pos = math.hypot(float(pa.get("x", 0)) - float(pb.get("x", 0)), float(pa.get("y", 0)) - float(pb.get("y", 0)))
    dyaw = abs((float(pa.get("yaw", 0)) - float(pb.get("yaw", 0)) + math.pi) % (2 * math.pi) - math.pi)
    posture = POSTURE_M * float(pa.get("posture") != pb.get("posture"))
    oa = {str(o.get("name", o)) if isinstance(o, Mapping) else str(o) for o in new.get("obstacles", [])}
    ob = {str(o.get("name", o)) if isinstance(o, Mapping) else str(o) for o in old.get("obstacles", [])}
    obstacles = OBSTACLE_M * len(oa ^ ob)
    qa, qb = list(new.get("queries", [])), list(old.get("queries", []))
    queries = float(np.mean([min(_query_distance(q, r) for r in qb) for q in qa])) if qa and qb else 0.0
    parts = {
        "position": pos,
        "yaw": YAW_M_PER_RAD * dyaw,
        "posture": posture,
        "obstacles": obstacles,
        "queries": queries,
    }
    return float(sum(parts.values())), parts


def measured_scenes(db_paths: Sequence[str | Path]) -> list[tuple[Path, str, str, dict]]:
    """(db, campaign name, experiment name, scene description) of every static experiment with runs."""
    out = []
    seen: set[tuple[Path, str, str]] = set()
    for db in map(Path, db_paths):
        if not db.exists():
            raise StoreError(f"no result database {db}; give databases that hrieval bench wrote")
        with open_store(db, readonly=True) as store:
            for c in store.campaigns():
                if c.kind != "static":
                    continue
                for e in store.experiments(c.id):
                    if (db, c.name, e.name) in seen:  # e.g. the trial campaigns of one tune study
                        continue
                    seen.add((db, c.name, e.name))
                    desc = dict(e.scene)
                    desc["robot"] = e.robot
                    desc["queries"] = e.queries
                    out.append((db, c.name, e.name, desc))
    return out


def recommend_for_scene(
    scene: Mapping[str, Any], db_paths: Sequence[str | Path], *, objective: str = "tpix", **kwargs: Any
) -> HistoryRecommendation:
    """Rank planner configs for ``scene`` (``{robot, person, obstacles?, queries}``, as stored) from the nearest
    measured scene of ``db_paths``; ``kwargs`` go to :func:`hrieval.report.recommend.recommend`."""
    found = measured_scenes(db_paths)
    if not found:
        raise StoreError(f"no measured static scene in {', '.join(map(str, db_paths))}; run hrieval bench first")
    dists = []
    for db, camp, exp, desc in found:
        d, parts = scene_distance(scene, desc)
        dists.append(SceneDistance(db, camp, exp, d, parts))
    dists.sort(key=lambda s: s.distance_m)
    best = dists[0]
    if not math.isfinite(best.distance_m):
        robots = sorted({desc.get("robot", "?") for *_, desc in found})
        raise RecommendError(
            f"no measured scene with robot {scene.get('robot')!r}; measured robots: {', '.join(robots)}"
        )
    rec = recommend(best.db_path, objective=objective, experiments=[best.experiment], **kwargs)
    # the pooled scene that holds the nearest campaign's experiment (campaigns of one scene are pooled)
    scenes = tuple(s for s in rec.scenes if best.campaign in s.campaigns)[:1]
    rec = dataclasses.replace(rec, scenes=scenes)
    terms = ", ".join(f"{k} {v:.2f}" for k, v in best.parts.items() if v > 0) or "identical"
    head = rec.scenes[0].advice if rec.scenes else "no ranking"
    advice = f"from {best.campaign}/{best.experiment} at distance {best.distance_m:.2f} m ({terms}): {head}" + (
        f"; next nearest {dists[1].campaign}/{dists[1].experiment} at {dists[1].distance_m:.2f} m"
        if len(dists) > 1
        else ""
    )
    return HistoryRecommendation(tuple(dists), rec, advice)
