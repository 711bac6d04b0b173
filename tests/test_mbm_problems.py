"""MotionBenchMaker problem sets: a folder of scene/request pairs becomes problems and queries in the robot's
joint order; missing files and unknown scenarios are one-line errors; invalid problems are outcomes."""

from __future__ import annotations

import numpy as np
import pytest

from _mbm_data import problem_texts, robot_dir
from hrieval.campaign.problems import iter_problems, problem_query
from hrieval.errors import CampaignError


def _folder(tmp_path, robot, scenarios=("table_pick", "cage")):
    for s in scenarios:
        scene, request = problem_texts(robot)[s]
        d = tmp_path / "problems" / f"{s}_{robot}"
        d.mkdir(parents=True)
        (d / "scene0001.yaml").write_text(scene)
        (d / "request0001.yaml").write_text(request)
    return tmp_path / "problems"


def test_folder_to_queries(tmp_path):
    from hrieval.robot.srdf import load_robot_srdf

    d = robot_dir("ur5")
    model, _ = load_robot_srdf(d / "ur5.urdf", d / "ur5.srdf")
    probs = list(iter_problems(_folder(tmp_path, "ur5")))
    assert [p.name for p in probs] == ["cage/0001", "table_pick/0001"]
    q = problem_query(probs[1], model)
    np.testing.assert_allclose(q.start, [1.57, -1.5707, 0, -1.5707, -1.57, 3.14])
    np.testing.assert_allclose(q.goal.q[0], 1.438775553350176)
    assert [p.name for p in iter_problems(tmp_path / "problems", scenario="cage")] == ["cage/0001"]


def test_problem_set_errors(tmp_path):
    root = _folder(tmp_path, "panda", ("box",))
    with pytest.raises(CampaignError, match="no scenario 'shelf'; scenarios: box"):
        list(iter_problems(root, scenario="shelf"))
    (root / "box_panda" / "request0001.yaml").unlink()
    with pytest.raises(CampaignError, match="request0001.yaml is missing"):
        list(iter_problems(root))
    with pytest.raises(CampaignError, match="expected a folder or a .tar.bz2"):
        list(iter_problems(tmp_path / "nothing.zip"))


def test_wrong_group_is_an_error(tmp_path):
    from hrieval.robot.srdf import load_robot_srdf

    d = robot_dir("panda")
    model, _ = load_robot_srdf(d / "panda.urdf", d / "panda.srdf")
    ur5_problem = next(iter_problems(_folder(tmp_path, "ur5", ("box",))))
    with pytest.raises(CampaignError, match="group_name 'manipulator' is not the robot's group 'panda_arm'"):
        problem_query(ur5_problem, model)


@pytest.mark.slow
def test_run_problem_counts_invalid_with_reason(tmp_path):
    from hrieval.campaign.problems import load_problem_robot, run_problem

    d = robot_dir("ur5")
    model, spheres = load_problem_robot(d / "ur5.urdf", d / "ur5.srdf", spherized=d / "ur5_spherized.urdf")
    out = {p.scenario: run_problem(p, model, spheres, time_limit=1.0, exact_check=True)
           for p in iter_problems(_folder(tmp_path, "ur5", ("box", "table_pick")))}  # fmt: skip
    assert out["box"].valid and out["box"].solved and out["box"].exact_free
    assert not out["table_pick"].valid and "in collision with the world" in out["table_pick"].reason
