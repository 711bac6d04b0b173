"""Parameter sweeps: expansion into named configs, one stored row set per config, OMPL export, sweep figure."""

from __future__ import annotations

import pytest

from hrieval.campaign import loads_scenario, run_campaign
from hrieval.errors import CampaignError
from hrieval.store import open_store

QUERY = """
experiments:
  - name: E1
    person: {posture: E1}
    queries:
      - name: M1
        start: {position: [0.28, 0.22, 0.45], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
        goal: {position: [0.28, -0.22, 0.45], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
"""


def _scenario(planners: str):
    return loads_scenario(f"name: sweep\ntime_limit: 2.0\nplanners:\n{planners}\n{QUERY}", filename="s.yaml")


def _configs(planners: str) -> dict[str, dict]:
    return {p.label: p.config.settings() for p in _scenario(planners).planners}


def test_list_log_linear_and_integer_sweeps_expand_to_named_configs():
    got = _configs(
        "  - {planner: RRTConnect, range: [0.05, 0.1, 0.2]}\n"
        "  - {planner: RRT, goal_bias: {log: [0.01, 1.0], n: 3}}\n"
        "  - {planner: KPIECE, border_fraction: {linear: [0.5, 0.9], n: 3}}\n"
        "  - {planner: PRM, max_nearest_neighbors: {linear: [5, 10], n: 4}}\n"
        "  - RRT\n"
    )
    assert list(got) == [
        "RRTConnect[range=0.05]",
        "RRTConnect[range=0.1]",
        "RRTConnect[range=0.2]",
        "RRT[goal_bias=0.01]",
        "RRT[goal_bias=0.1]",
        "RRT[goal_bias=1]",
        "KPIECE1[border_fraction=0.5]",
        "KPIECE1[border_fraction=0.7]",
        "KPIECE1[border_fraction=0.9]",
        "PRM[max_nearest_neighbors=5]",
        "PRM[max_nearest_neighbors=7]",
        "PRM[max_nearest_neighbors=8]",
        "PRM[max_nearest_neighbors=10]",
        "RRT",
    ]
    assert got["RRTConnect[range=0.1]"]["range"] == 0.1
    assert got["RRT[goal_bias=0.1]"]["goal_bias"] == pytest.approx(0.1)
    assert got["KPIECE1[border_fraction=0.7]"]["border_fraction"] == pytest.approx(0.7)
    assert got["KPIECE1[border_fraction=0.7]"]["projection"] == (0, 1)  # a tuple parameter is no sweep
    nn = [got[f"PRM[max_nearest_neighbors={k}]"]["max_nearest_neighbors"] for k in (5, 7, 8, 10)]
    assert nn == [5, 7, 8, 10] and all(type(k) is int for k in nn)


def test_cartesian_product_and_user_label():
    got = _configs("  - {planner: RRT, label: fast, range: [0.1, 0.2], goal_bias: {values: [0.05, 0.5]}}\n")
    assert list(got) == [
        "fast[range=0.1,goal_bias=0.05]",
        "fast[range=0.1,goal_bias=0.5]",
        "fast[range=0.2,goal_bias=0.05]",
        "fast[range=0.2,goal_bias=0.5]",
    ]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("range: {log: [0.0, 1.0], n: 3}", "a log sweep needs a, b > 0"),
        ("range: {linear: [0.1, 1.0]}", r"needs two numbers a, b and an integer k >= 2"),
        ("range: {steps: [0.1, 1.0]}", "a sweep is a list of values"),
        ("range: []", "at least one value"),
        ("range: [0.1, fast]", "values must be numbers"),
    ],
)
def test_bad_sweeps_say_what_is_accepted(spec, message):
    with pytest.raises(CampaignError, match=message) as err:
        _scenario(f"  - {{planner: RRT, {spec}}}\n")
    assert "s.yaml: planners[0].range" in str(err.value)


def test_integer_parameter_refuses_fractions():
    with pytest.raises(CampaignError, match="planners.0..max_nearest_neighbors: this parameter is an integer"):
        _scenario("  - {planner: PRM, max_nearest_neighbors: [5, 7.5]}\n")


def test_sweep_campaign_stores_one_row_set_per_config_resumes_and_exports(tmp_path):
    from hrieval.report import write_report
    from hrieval.store.export import export

    scenario = _scenario("  - {planner: RRTConnect, range: [0.1, 0.3]}\n")
    db = tmp_path / "s.db"
    s = run_campaign(scenario, db_path=db, runs=2, workers=1)
    assert (s.runs_total, s.runs_recorded) == (4, 4)
    again = run_campaign(scenario, db_path=db, runs=2, workers=1)
    assert (again.runs_recorded, again.runs_skipped) == (0, 4)
    with open_store(db, readonly=True) as store:
        rows = store.run_rows(store.campaign().id)
        settings = store.planner_settings()
    by_label: dict[str, list] = {}
    for r in rows:
        by_label.setdefault(r["planner"], []).append(r)
    assert sorted(by_label) == ["RRTConnect[range=0.1]", "RRTConnect[range=0.3]"]
    assert all(len(v) == 2 for v in by_label.values())
    ranges = {lab: settings[v[0]["planner_config_id"]][1]["range"] for lab, v in by_label.items()}
    assert ranges == {"RRTConnect[range=0.1]": 0.1, "RRTConnect[range=0.3]": 0.3}

    (log,) = export(db, fmt="ompl", out=tmp_path / "logs")
    text = log.read_text()
    # one planner block per config (OMPL's parser keeps no '=' in a name), each listing its parameters
    blocks = text.split("\ngeometric_")[1:]
    assert [b.split("\n", 1)[0] for b in blocks] == ["RRTConnect[range_0.1]", "RRTConnect[range_0.3]"]
    assert "\nrange = 0.1\n" in blocks[0] and "\nrange = 0.3\n" in blocks[1]

    paths = write_report(db, tmp_path / "report")
    assert "sweep" in paths.figures and paths.figures["sweep"][0].stat().st_size > 1000
    assert "Metrics against the swept planner parameters" in paths.html.read_text()
