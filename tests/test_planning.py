"""Planning core: every planner on E1-E3, statuses with reasons, pose goals through IK, seeds."""

from __future__ import annotations

import numpy as np
import pytest

from hrieval.errors import PlanningError
from hrieval.planning.configs import PLANNERS, planner_config, resolve_planner
from hrieval.planning.result import JointGoal, PlanStatus, PoseGoal, Query
from hrieval.robot.ik import pose_matrix
from hrieval.robot.kinematics import Kinematics
from hrieval.scene.field import DistanceGrid

HOME = np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])


def _assert_good_plan(setup, query, result):
    assert result.status == PlanStatus.EXACT, result.reason
    assert result.metrics is not None and result.metrics.correct
    path = result.path
    assert len(path) >= 10
    np.testing.assert_allclose(path[0], query.start, atol=1e-9)
    assert setup.checker.check(path).valid.all()
    # Densely re-check the motion between waypoints too: free in the sphere model against the exact world.
    dense = np.concatenate([np.linspace(a, b, 8) for a, b in zip(path[:-1], path[1:], strict=True)])
    assert setup.checker.exact_free(dense).all()
    T = Kinematics(setup.model, ["tool0"]).poses(path[-1:], ["tool0"])[0, 0]
    target = pose_matrix(query.goal.position, query.goal.orientation_xyzw)
    np.testing.assert_allclose(T[:3, 3], target[:3, 3], atol=1e-3)
    t = result.times
    assert t.total == pytest.approx(t.plan + t.interpolate + t.simplify + t.process)
    assert min(t.plan, t.interpolate, t.simplify, t.process) >= 0


# Every planner runs in-process: AORRTC is hrieval's (OMPL 2.0.1's hangs, docs/planners.md; tests/test_aorrtc.py).
IN_PROCESS_PLANNERS = list(PLANNERS)


@pytest.mark.parametrize("planner", IN_PROCESS_PLANNERS)
def test_every_planner_solves_e2(setups, planner):
    s = setups("E2")
    q = s.queries[1]
    r = s.context.plan(q, planner, seed=3, time_limit=10.0)
    _assert_good_plan(s, q, r)
    assert r.planner == planner


@pytest.mark.parametrize("experiment", ["E1", "E3"])
@pytest.mark.parametrize("planner", ["RRT", "RRTConnect", "KPIECE1", "PRM", "SPARS"])
def test_paper_planners_solve_both_manoeuvres(setups, experiment, planner):
    s = setups(experiment)
    for q in s.queries:
        _assert_good_plan(s, q, s.context.plan(q, planner, seed=1, time_limit=10.0))


def test_same_seed_same_plan(setups):
    s = setups("E3")
    a = s.context.plan(s.queries[0], "RRT", seed=42)
    b = s.context.plan(s.queries[0], "RRT", seed=42)
    c = s.context.plan(s.queries[0], "RRT", seed=43)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.metrics.length == b.metrics.length
    assert not (len(a.path) == len(c.path) and np.array_equal(a.path, c.path))


def test_invalid_start_names_the_colliding_body(setups):
    s = setups("E1")
    below_table = np.array([0.0, 0.6, 0.0, 0.0, 0.0, 0.0])  # upper arm swung down through the table
    r = s.context.plan(Query(below_table, s.queries[0].goal), "RRTConnect")
    assert r.status == PlanStatus.INVALID_START
    assert "collision" in r.reason and r.path.shape == (0, 6) and r.metrics is None


def test_unreachable_pose_goal_is_invalid_goal(setups):
    s = setups("E1")
    far = PoseGoal(position=np.array([1.5, 0.0, 0.3]), orientation_xyzw=np.array([0, 0, 0, 1.0]))
    r = s.context.plan(Query(s.queries[0].start, far), "RRTConnect")
    assert r.status == PlanStatus.INVALID_GOAL and "unreachable" in r.reason


def test_colliding_pose_goal_is_invalid_goal(setups):
    s = setups("E1")
    in_table = PoseGoal(position=np.array([0.3, 0.0, -0.05]), orientation_xyzw=np.array([0, 0.7071068, 0, 0.7071068]))
    r = s.context.plan(Query(s.queries[0].start, in_table), "RRTConnect")
    assert r.status == PlanStatus.INVALID_GOAL and "invalid" in r.reason


@pytest.mark.parametrize(("planner", "expected"), [("RRTConnect", PlanStatus.APPROXIMATE), ("PRM", PlanStatus.TIMEOUT)])
def test_disconnected_goal_is_not_solved(setups, planner, expected):
    """Free space = two bubbles around the start and the goal: no path exists; OMPL's RRTConnect reports its
    closest approach (APPROXIMATE), PRM times out; neither is a solution."""
    from hrieval.collision.checker import CollisionChecker

    s = setups("E1")
    checker = CollisionChecker(s.model, s.spheres, s.world)
    from hrieval.planning.backend import PlanningContext

    ctx = PlanningContext(checker)
    start = s.queries[0].start
    goal = ctx.goal_states(s.queries[0].goal, start)[0]
    centres = np.vstack([checker.sphere_centres_world(start[None])[0], checker.sphere_centres_world(goal[None])[0]])
    pts = checker.spec.centers()
    near = np.zeros(len(pts), dtype=bool)
    for c in centres:
        near |= np.einsum("ij,ij->i", pts - c, pts - c) < 0.12**2
    values = np.where(near, 1.0, -1.0).astype(np.float32).reshape(checker.spec.shape)
    checker.set_dynamic_field(DistanceGrid(checker.spec, values))
    r = ctx.plan(Query(start, JointGoal(goal)), planner, time_limit=0.3, seed=0)
    assert r.status == expected and not r.solved
    assert ("0.3 s" in r.reason) if expected == PlanStatus.TIMEOUT else ("not reached" in r.reason)


def test_pipeline_switches(setups):
    from hrieval.planning.backend import PipelineConfig, PlanningContext

    s = setups("E2")
    ctx = PlanningContext(s.checker, pipeline=PipelineConfig(simplify=False, interpolate=False))
    r = ctx.plan(s.queries[0], "RRTConnect", seed=0)
    assert r.status == PlanStatus.EXACT
    assert r.times.simplify == 0.0 and r.times.interpolate == 0.0
    np.testing.assert_array_equal(r.path, r.raw_path)


def test_names_and_aliases():
    assert resolve_planner("kpiece") == "KPIECE1"
    assert resolve_planner("RRTCONNECT") == "RRTConnect"
    assert resolve_planner("geometric_PRM") == "PRM"
    with pytest.raises(PlanningError, match="RRTConnect"):
        resolve_planner("D*")


def test_config_overrides_are_validated():
    assert planner_config("RRT", range=0.5).range == 0.5
    with pytest.raises(PlanningError, match="goal_bias"):
        planner_config("RRT", gaol_bias=0.1)


def test_reuse_roadmap_keeps_prm_graph(setups):
    s = setups("E1")
    a = s.context.plan(s.queries[0], "SPARS", seed=0, reuse_roadmap=True)
    b = s.context.plan(s.queries[1], "SPARS", seed=1, reuse_roadmap=True)
    assert a.solved and b.solved
    assert b.extra["dense_nodes"] >= a.extra["dense_nodes"]


def test_tcp_poses_are_the_kinematics_bits(setups):
    """The context's tool poses (one compiled call) equal :meth:`Kinematics.poses` bit for bit, for the tip and
    for another link of the chain: the stored tool0 paths do not depend on which computes them."""
    ctx = setups("E2").context
    q = np.random.default_rng(4).uniform(ctx.model.lower, ctx.model.upper, (300, ctx.model.dof))
    kin = Kinematics(ctx.model, [ctx.model.tip_link])
    for link in (ctx.model.tip_link, "wrist_2_link"):
        assert ctx.tcp(q, link).tobytes() == kin.poses(q, [link])[:, 0].tobytes()
    assert ctx.tcp(q[:0]).shape == (0, 4, 4)
