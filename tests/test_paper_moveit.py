"""The paper_moveit scenario: MoveIt's benchmark settings, and SPARS growing to the time limit."""

from __future__ import annotations

from hrieval.campaign.scenario import load_scenario
from hrieval.planning.configs import planner_config
from hrieval.planning.runs import plan_runs


def test_paper_moveit_is_paper_static_with_moveits_settings():
    static = load_scenario("paper_static", check_reach=False)
    moveit = load_scenario("paper_moveit", check_reach=False)
    assert moveit.time_limit == 10.0
    assert moveit.pipeline.distance == "l1" and static.pipeline.distance == "l2"
    assert moveit.pipeline.simplify and moveit.pipeline.smoothness == "moveit"
    terms = {p.label: getattr(p.config, "termination", None) for p in moveit.planners}
    assert terms == {"RRT": None, "KPIECE1": None, "SPARS": "time_limit", "PRM": "time_limit", "RRTConnect": None}
    assert [e.name for e in moveit.experiments] == [e.name for e in static.experiments]
    assert [q.name for q in moveit.experiments[0].queries] == [q.name for q in static.experiments[0].queries]
    assert moveit.runs == static.runs == 50


def test_spars_to_the_time_limit_keeps_building_after_its_first_solution():
    first = next(iter(plan_runs("E1", planner_config("SPARS"), runs=1, manoeuvres=("M1",), time_limit=1.0, seed=3)))
    grown = next(
        iter(
            plan_runs(
                "E1",
                planner_config("SPARS", termination="time_limit"),
                runs=1,
                manoeuvres=("M1",),
                time_limit=1.0,
                seed=3,
            )
        )
    )
    assert first.result.extra["last_termination"] == "solved"
    assert grown.result.extra["last_termination"] in ("ptc", "max_failures")
    assert grown.result.status.name == "EXACT"
    assert grown.result.extra["iterations"] > first.result.extra["iterations"]
    assert grown.result.times.plan >= 0.9
