"""Scenario files: the built-in ones load and match the paper's experiments; bad files fail at load time
naming the file, the field and what is accepted."""

from __future__ import annotations

import textwrap

import pytest

from hrieval.campaign import load_scenario, loads_scenario, run_seed, scenario_names
from hrieval.campaign.scenario import JointState, PoseSpec
from hrieval.errors import CampaignError
from hrieval.planning.configs import PAPER_PLANNERS
from hrieval.scene.experiments import EXPERIMENTS

MINIMAL = """
name: tiny
planners: [RRTConnect]
experiments:
  - name: E1
    person: {posture: E1}
    queries:
      - name: Q
        start: {joints: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]}
        goal: {position: [0.28, 0.22, 0.45], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
"""


def test_builtin_scenarios_load():
    assert {"paper_static", "example_joint_goals"} <= set(scenario_names())
    toml = load_scenario("example_joint_goals", check_reach=False)
    assert toml.planner_labels == ("RRTConnect", "RRT", "KPIECE1-wide")
    assert toml.planner("KPIECE1-wide").config.range == 0.5
    assert isinstance(toml.experiments[0].queries[0].start, JointState)
    assert isinstance(toml.experiments[0].queries[1].goal, PoseSpec)


def test_paper_scenario_is_the_papers_static_evaluation():
    s = load_scenario("paper_static", check_reach=False)
    assert s.runs == 50 and s.time_limit > 0
    assert s.planner_labels == PAPER_PLANNERS
    assert s.experiment_names == ("E1", "E2", "E3")
    assert [a.name for a in s.attached] == ["phone"] and s.attached[0].size == (0.156, 0.075, 0.008)
    for spec in s.experiments:
        ref = EXPERIMENTS[spec.name]
        assert spec.person.posture == ref.posture
        assert spec.person.placement() == ref.placement
        assert [q.name for q in spec.queries] == [m.name for m in ref.manoeuvres]
        for q, m in zip(spec.queries, ref.manoeuvres, strict=True):
            assert q.start.position == m.start_position and q.goal.position == m.goal_position
            assert q.start.orientation_xyzw == pytest.approx(m.orientation_xyzw, abs=1e-15)
            assert q.goal.orientation_xyzw == pytest.approx(m.orientation_xyzw, abs=1e-15)
    # identical queries for every experiment (the person's posture is what changes)
    assert s.experiments[0].queries == s.experiments[1].queries == s.experiments[2].queries


def test_scenario_round_trips_through_its_dict_and_selection_keeps_identity():
    s = load_scenario("paper_static", check_reach=False)
    d = s.to_dict()
    assert d["planners"][1]["planner"] == "KPIECE1" and d["experiments"][2]["person"]["posture"] == "E3"
    sub = s.select(experiments=["e2"], planners=["KPIECE", "RRT"])
    assert sub.experiment_names == ("E2",) and sub.planner_labels == ("RRT", "KPIECE1")
    with pytest.raises(CampaignError, match="experiments: E1, E2, E3"):
        s.select(experiments=["E9"])


def test_run_seeds_are_stable_and_distinct():
    assert (
        run_seed(0, "E1", "M1", "RRT", 0) == run_seed(0, "E1", "M1", "RRT", 0) == 1480707598
    )  # golden: changing the derivation changes every stored seed
    seeds = {
        run_seed(0, e, q, p, k) for e in ("E1", "E2") for q in ("M1", "M2") for p in ("RRT", "PRM") for k in range(50)
    }
    assert len(seeds) == 2 * 2 * 2 * 50
    assert all(1 <= x < 2**31 for x in seeds)
    assert run_seed(1, "E1", "M1", "RRT", 0) != run_seed(0, "E1", "M1", "RRT", 0)


def test_minimal_yaml_and_toml_and_defaults():
    s = loads_scenario(MINIMAL, check_reach=False)
    assert s.name == "tiny" and s.robot == "ur3" and s.runs == 50 and s.time_limit == 5.0
    toml = loads_scenario(
        textwrap.dedent("""
        name = "t"
        planners = ["RRT"]
        [[experiments]]
        name = "A"
        person = { posture = "E3" }
        [[experiments.queries]]
        name = "Q"
        start = { joints = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0] }
        goal = { joints = [0.1, -1.5708, 1.5708, -1.5708, -1.5708, 0.0] }
        """),
        fmt="toml",
        check_reach=False,
    )
    assert toml.experiments[0].person.posture == "E3"


@pytest.mark.parametrize(
    ("change", "fmt", "expected"),
    [
        (
            lambda t: t.replace("[RRTConnect]", "[RRTConnect, Dijkstra]"),
            "yaml",
            r"planners\[1\]: unknown planner 'Dijkstra'; valid planners: .*KPIECE1",
        ),
        (
            lambda t: t.replace("[RRTConnect]", "[{planner: RRT, rnage: 0.1}]"),
            "yaml",
            r"planners\[0\]: planner RRT has no parameter\(s\) rnage; valid: goal_bias, range",
        ),
        (
            lambda t: t.replace("    person: {posture: E1}\n", ""),
            "yaml",
            r"experiments\[0\]: missing required field 'person'",
        ),
        (
            lambda t: t.replace("posture: E1", "posture: E7"),
            "yaml",
            r"experiments\[0\]\.person\.posture: unknown posture 'E7'; valid postures: E1, E2, E3",
        ),
        (lambda t: t.replace("name: tiny", "name: tiny\ntime_limit: -1"), "yaml", r"time_limit: expected a number > 0"),
        (
            lambda t: t.replace("name: tiny", "name: tiny\ntimelimit: 3"),
            "yaml",
            r"top level: unknown field\(s\) timelimit; accepted fields: .*time_limit",
        ),
        (
            lambda t: t.replace("[0.28, 0.22, 0.45]", "[0.28, 0.22]"),
            "yaml",
            r"experiments\[0\]\.queries\[0\]\.goal\.position: expected \[x, y, z\]",
        ),
        (
            lambda t: t.replace("0.7071067811865476, 0.0, 0.7071067811865476]}", "0.5, 0.0, 0.5]}"),
            "yaml",
            r"goal\.orientation_xyzw: expected a unit quaternion",
        ),
        (
            lambda t: t.replace("planners: [RRTConnect]", "planners: [RRTConnect"),
            "yaml",
            r"malformed YAML at line \d+, column \d+",
        ),
        (lambda t: 'name = "x"\nplanners = [', "toml", r"malformed TOML"),
    ],
)
def test_bad_scenarios_name_the_file_the_field_and_what_is_accepted(change, fmt, expected):
    with pytest.raises(CampaignError, match=expected) as info:
        loads_scenario(change(MINIMAL), fmt=fmt, filename="bad." + fmt, check_reach=False)
    assert str(info.value).startswith("bad." + fmt)


def test_pose_out_of_reach_and_bad_joint_states_fail_at_load(tmp_path):
    far = tmp_path / "far.yaml"
    far.write_text(MINIMAL.replace("[0.28, 0.22, 0.45]", "[1.5, 0.0, 0.45]"))
    with pytest.raises(CampaignError, match=r"far\.yaml: experiment E1, query Q, goal\.position: .*out of reach"):
        load_scenario(far)
    short = tmp_path / "short.yaml"
    short.write_text(MINIMAL.replace("[0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]", "[0.0, 1.0]"))
    with pytest.raises(CampaignError, match=r"start\.joints: expected 6 values"):
        load_scenario(short)
    limits = tmp_path / "limits.yaml"
    limits.write_text(MINIMAL.replace("[0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]", "[9.0, 0, 0, 0, 0, 0]"))
    with pytest.raises(CampaignError, match=r"shoulder_pan_joint = 9\.0000 is outside its limits"):
        load_scenario(limits)


def test_unknown_scenario_name_lists_the_builtin_ones(tmp_path):
    with pytest.raises(CampaignError, match="paper_static"):
        load_scenario("no_such_scenario")
    with pytest.raises(CampaignError, match="does not exist"):
        load_scenario(tmp_path / "missing.yaml")
