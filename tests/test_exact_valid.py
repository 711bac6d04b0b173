"""EXACT means valid everywhere: every stored waypoint passes ``check()``, every segment is certified, and the
path is free against the exact world (issue 10, item 1).

The certified motion check used to accept motions whose states in between fail ``check()`` inside the
near-obstacle band (the grid lookup jumps by h·sqrt(3) between cells), so a path interpolated along them
could store an invalid waypoint under status EXACT. These are the cases that showed it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hrieval.collision.checker import CollisionChecker
from hrieval.scene.world import experiment_world


def _assert_valid_everywhere(checker: CollisionChecker, path: np.ndarray) -> None:
    """Every waypoint passes check(), every segment is certified and densely free against the exact world."""
    assert len(path) >= 2
    check = checker.check(path)
    assert check.valid.all(), f"waypoints {np.flatnonzero(~check.valid).tolist()} of {len(path)} fail check()"
    t = np.linspace(0.0, 1.0, 33)[:, None]
    for i, (a, b) in enumerate(zip(path[:-1], path[1:], strict=True)):
        assert checker.check_motion(a, b)[0], f"segment {i} is not certified"
        dense = a + t * (b - a)
        assert checker.check(dense).valid.all(), f"segment {i} has states that fail check()"
        assert checker.exact_free(dense).all(), f"segment {i} touches the exact world"


def test_quick_campaign_e3_m1_kpiece1_run0_is_valid_everywhere():
    """`hrieval bench --quick --seed 1` stored E3/M1/KPIECE1/0 as EXACT with waypoint 29 of 34 invalid."""
    from hrieval.campaign.jobs import make_jobs
    from hrieval.campaign.runner import QUICK_RUNS
    from hrieval.campaign.scenario import load_scenario
    from hrieval.campaign.worker import execute_job, scene

    scenario = dataclasses.replace(load_scenario("paper_static"), seed=1)
    jobs, _ = make_jobs(scenario, runs=QUICK_RUNS)
    job = next(
        j
        for j in jobs
        if j.experiment == "E3" and j.planner == "KPIECE1" and j.runs[0].key.query == "M1" and j.runs[0].key.run == 0
    )
    records = []
    execute_job(job, records.append)
    (rec,) = records
    assert rec.seed == 1716518363  # the run's seed in that campaign (sha256 of its identity)
    assert rec.status_name == "EXACT" and rec.correct and rec.reason == ""
    assert rec.clearance_min > 0.0
    _assert_valid_everywhere(scene(scenario, "E3").setup.checker, rec.joint_path)


def test_e2_m2_rrtconnect_seed_1705444915_is_valid_everywhere(setups):
    """`hrieval plan -e E2 -p RRTConnect -m M2 --seed 1705444915 -n 1` gave EXACT with waypoint 28 invalid."""
    s = setups("E2")
    query = next(q for q in s.queries if q.name == "E2/M2")
    r = s.context.plan(query, "RRTConnect", seed=1705444915)
    assert r.status.name == "EXACT" and r.metrics.correct and r.reason == ""
    _assert_valid_everywhere(s.checker, r.path)


def _near_person_states(checker: CollisionChecker, lower, upper, n: int, rng) -> np.ndarray:
    """n valid states with a sphere above the table within 2 cm (the conservative bound) of the person."""
    out: list[np.ndarray] = []
    while sum(len(x) for x in out) < n:
        q = rng.uniform(lower, upper, (20_000, len(lower)))
        r = checker.check(q)
        q = q[r.valid & (r.clearance < 0.02)]
        d, _ = checker.sphere_distances(q)
        above = checker.sphere_centres_world(q)[..., 2] - checker.env_radii[None] > 0.05
        out.append(q[np.where(above, d, np.inf).min(axis=1) < 0.02])
    return np.concatenate(out)[:n]


@pytest.mark.parametrize("posture", ["E2", "E3"])
def test_certified_motions_near_the_person_keep_every_state_valid(posture, ur3, ur3_spheres):
    """600 random short motions per scene from states 2 cm (bound) from the person's arms: wherever a certified
    motion is interpolated, the state passes check() (uniform and random fractions, 1,281 per motion)."""
    checker = CollisionChecker(ur3, ur3_spheres, experiment_world(posture))
    rng = np.random.default_rng(1)
    a = _near_person_states(checker, ur3.lower, ur3.upper, 600, rng)
    d = rng.normal(size=a.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    b = np.clip(a + rng.uniform(0.05, 0.4, (len(a), 1)) * d, ur3.lower, ur3.upper)
    accepted = 0
    for qa, qb in zip(a, b, strict=True):
        if not checker.check_motion(qa, qb)[0]:
            continue
        accepted += 1
        t = np.concatenate([np.linspace(0.0, 1.0, 1025), rng.uniform(0.0, 1.0, 256)])[:, None]
        dense = qa + t * (qb - qa)
        assert checker.check(dense).valid.all(), "a certified motion has a state that fails check()"
        assert checker.exact_free(dense[::16]).all()
    assert accepted > 250  # most of these motions are free, and they are certified


def test_straight_joint_motion_is_as_the_docs_state(setups):
    """docs/conventions.md (from scripts/straight_motion.py): in the sphere model the straight joint motion to
    the nearest IK goal is free in E1 and blocked in E2 and E3, but E2/M2 has another IK goal reachable in a
    straight line; E3 has none."""
    free = {}
    for name in ("E1", "E2", "E3"):
        s = setups(name)
        for q in s.queries:
            goals = s.context.goal_states(q.goal, q.start)
            goals = goals[np.argsort(np.linalg.norm(goals - q.start, axis=1))]
            free[q.name] = [s.checker.check_motion(q.start, g)[0] for g in goals]
    assert free["E1/M1"][0] and free["E1/M2"][0]
    assert not any(free["E2/M1"]) and free["E2/M2"] == [False, False, True, False]
    assert not any(free["E3/M1"]) and not any(free["E3/M2"])
