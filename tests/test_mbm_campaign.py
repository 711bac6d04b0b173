"""A MotionBenchMaker problem set as a campaign: one experiment per problem carrying its scene and request
identity, stored, resumable, exported as E1-E3 are; the per-scenario table counts invalid problems with their
reason (never dropped); bad problem-set arguments are one-line errors with exit code 2."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from _mbm_data import problem_texts, robot_dir
from hrieval.errors import CampaignError

SETS = ("box", "table_pick", "cage")


def _folder(tmp_path, robot="ur5", sets=SETS):
    for s in sets:
        scene, request = problem_texts(robot)[s]
        d = tmp_path / "problems" / f"{s}_{robot}"
        d.mkdir(parents=True)
        (d / "scene0001.yaml").write_text(scene)
        (d / "request0001.yaml").write_text(request)
    return tmp_path / "problems"


def _robot_args(robot="ur5"):
    d = robot_dir(robot)
    return {"robot": d / f"{robot}.urdf", "srdf": d / f"{robot}.srdf", "self_spheres": d / f"{robot}_spherized.urdf"}


def test_a_problem_set_is_a_scenario_with_the_problems_identity(tmp_path):
    from hrieval.campaign.problems import problem_set_scenario, select_problems

    folder = _folder(tmp_path)
    s = problem_set_scenario(folder, **_robot_args())
    assert [e.name for e in s.experiments] == ["box_0001", "cage_0001", "table_pick_0001"]
    e = s.experiments[2]
    scene, request = problem_texts("ur5")["table_pick"]
    assert e.scene.sha256 == hashlib.sha256(scene.encode()).hexdigest()
    assert e.problem.request_sha256 == hashlib.sha256(request.encode()).hexdigest()
    assert (e.problem.set, e.problem.index, e.person) == ("table_pick", 1, None)
    assert e.queries[0].start.joints == pytest.approx((1.57, -1.5707, 0, -1.5707, -1.57, 3.14))
    assert not s.table and s.srdf.endswith("ur5.srdf") and s.custom_world
    assert s.to_dict()["experiments"][2]["scene"]["sha256"] == e.scene.sha256
    assert select_problems(s, set_name="cage") == ["cage_0001"]
    assert select_problems(s, limit=1) == ["box_0001", "cage_0001", "table_pick_0001"]
    with pytest.raises(CampaignError, match="no scenario 'shelf'; scenarios: box, cage, table_pick"):
        select_problems(s, set_name="shelf")
    # another scene text is another problem (and so another campaign)
    (folder / "box_ur5" / "scene0001.yaml").write_text(scene)
    assert problem_set_scenario(folder, **_robot_args()).experiments[0].scene.sha256 == e.scene.sha256


def test_another_group_or_a_pose_goal_of_no_link_is_refused_naming_the_request(tmp_path):
    from hrieval.campaign.problems import problem_set_scenario

    folder = _folder(tmp_path, "panda", ("box",))
    with pytest.raises(CampaignError, match=r"request0001.yaml: group_name 'panda_arm' is not the robot's group"):
        problem_set_scenario(folder, **_robot_args("ur5"))
    folder, _, _ = _pose_goal_folder(tmp_path / "pose", link="gripper_link")
    with pytest.raises(CampaignError, match=r"request0001.yaml: goal_constraints\[0\].position_constraints\[0\]."
                       r"link_name: 'gripper_link' is not a link of"):  # fmt: skip
        problem_set_scenario(folder, **_robot_args())


def _pose_goal_folder(tmp_path, *, link=None, set_name="box"):
    """One UR5 problem whose request's joint goal is replaced by the pose of the tip link there (1 mm,
    0.01 rad): a MoveIt pose-goal request."""
    import yaml

    from hrieval.robot.kinematics import Kinematics
    from hrieval.robot.srdf import load_robot_srdf
    from hrieval.scene.moveit import parse_motion_request

    scene, request = problem_texts("ur5")[set_name]
    d = robot_dir("ur5")
    model, _ = load_robot_srdf(d / "ur5.urdf", d / "ur5.srdf")
    req = parse_motion_request(request, source="request0001.yaml")
    goal = req.vector(model.joint_names, req.joint_goal, "goal")
    tip = model.tip_link
    T = Kinematics(model, [tip]).poses(goal[None], [tip])[0, 0]
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_matrix(T[:3, :3]).as_quat()
    data = yaml.safe_load(request)
    data["goal_constraints"] = [
        {
            "position_constraints": [{
                "link_name": link or tip,
                "constraint_region": {
                    "primitives": [{"type": "sphere", "dimensions": [0.001]}],
                    "primitive_poses": [{"position": T[:3, 3].tolist(), "orientation": [0, 0, 0, 1]}],
                },
            }],
            "orientation_constraints": [{
                "link_name": link or tip, "orientation": xyzw.tolist(), "absolute_x_axis_tolerance": 0.01,
                "absolute_y_axis_tolerance": 0.01, "absolute_z_axis_tolerance": 0.01,
            }],
        }
    ]  # fmt: skip
    folder = tmp_path / "problems" / f"{set_name}_ur5"
    folder.mkdir(parents=True)
    (folder / "scene0001.yaml").write_text(scene)
    (folder / "request0001.yaml").write_text(yaml.safe_dump(data))
    return tmp_path / "problems", T, tip


def test_a_pose_goal_request_runs_as_a_campaign_through_ik(tmp_path):
    """A MoveIt pose-goal request is stored as a pose goal and solved by IK in the run: the plan ends at the
    pose within the request's tolerances."""
    from hrieval.campaign.problems import problem_set_scenario
    from hrieval.campaign.runner import run_campaign
    from hrieval.campaign.scenario import PoseSpec
    from hrieval.robot.kinematics import Kinematics
    from hrieval.store.db import open_store

    folder, T, tip = _pose_goal_folder(tmp_path)
    scenario = problem_set_scenario(folder, **_robot_args(), time_limit=2.0)
    goal = scenario.experiments[0].queries[0].goal
    assert isinstance(goal, PoseSpec) and goal.link == tip
    assert goal.position == pytest.approx(tuple(T[:3, 3])) and goal.position_tolerance == 0.001
    assert goal.orientation_tolerance == 0.01
    result = run_campaign(scenario, db_path=tmp_path / "pose.db", runs=1, workers=1)
    with open_store(tmp_path / "pose.db", readonly=True) as store:
        (run,) = store.records(result.campaign_id)
    assert run.status_name == "EXACT" and run.correct
    path = run.joint_path
    d = robot_dir("ur5")
    from hrieval.robot.srdf import load_robot_srdf

    model, _ = load_robot_srdf(d / "ur5.urdf", d / "ur5.srdf")
    end = Kinematics(model, [tip]).poses(path[-1:], [tip])[0, 0]
    assert np.linalg.norm(end[:3, 3] - T[:3, 3]) <= 0.001
    angle = np.arccos(np.clip((np.trace(end[:3, :3].T @ T[:3, :3]) - 1.0) / 2.0, -1.0, 1.0))
    assert angle <= 0.02  # within the per-axis tolerances (0.01 rad each)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    from hrieval.campaign.problems import problem_set_scenario
    from hrieval.campaign.runner import run_campaign

    tmp = tmp_path_factory.mktemp("mbm")
    scenario = problem_set_scenario(_folder(tmp), **_robot_args(), time_limit=2.0)
    db = tmp / "mbm.db"
    first = run_campaign(scenario, db_path=db, runs=1, workers=1)
    again = run_campaign(scenario, db_path=db, runs=1, workers=1)
    return scenario, db, first, again


def test_the_campaign_stores_every_problem_and_resumes(campaign):
    from hrieval.store.db import open_store

    scenario, db, first, again = campaign
    assert first.runs_recorded == 3 and again.runs_recorded == 0 and again.runs_skipped == 3
    with open_store(db, readonly=True) as store:
        exps = {e.name: e for e in store.experiments(first.campaign_id)}
        runs = {r["experiment"]: r for r in store.run_rows(first.campaign_id)}
    assert exps["table_pick_0001"].scene["problem"]["request_sha256"] == scenario.experiments[2].problem.request_sha256
    assert exps["table_pick_0001"].scene["scene"]["sha256"] == scenario.experiments[2].scene.sha256
    assert exps["box_0001"].posture == "" and exps["box_0001"].scene["person"] is None
    assert runs["box_0001"]["status_name"] == "EXACT"
    # MBM's grasp goal lies a few mm from the object: invalid in our conservative model, stored with the reason
    assert runs["table_pick_0001"]["status_name"] == "INVALID_GOAL"
    assert "in collision with the world" in runs["table_pick_0001"]["reason"]
    # ... while in the exact geometry (coal on the meshes) that goal is a few mm clear of the table's object
    assert 0.0 < runs["table_pick_0001"]["extra"]["exact_goal_m"] < 0.03
    assert runs["box_0001"]["extra"]["exact_free"] is True
    assert "exact_goal_m" not in runs["box_0001"]["extra"]


def test_the_problem_table_counts_per_scenario_and_lists_the_invalid(campaign, tmp_path):
    from hrieval.report.problems import format_problem_table, problem_table, write_problem_report

    _, db, first, _ = campaign
    table = problem_table(db, campaign=first.campaign_id)
    rows = {r.scenario: r for r in table.rows}
    assert (rows["box"].runs, rows["box"].valid, rows["box"].solved, rows["box"].exact_free) == (1, 1, 1, 1)
    assert (rows["table_pick"].valid, rows["table_pick"].exact_valid, rows["table_pick"].solved) == (0, 1, 0)
    assert rows["all"].runs == 3 and rows["all"].valid == rows["box"].valid + rows["cage"].valid
    assert [e for e, *_ in table.invalid] == [e for e in ("cage_0001", "table_pick_0001") if not rows[e[:-5]].valid]
    text = format_problem_table(table)
    assert "table_pick" in text and "runs with a start or goal invalid" in text
    report = write_problem_report(table, tmp_path).read_text()
    assert "table_pick_0001 RRTConnect: goal state invalid" in report and "exact geometry: clear by" in report


def test_the_problem_campaign_exports_as_ompl_logs(campaign, tmp_path):
    from hrieval.store.export import export

    _, db, first, _ = campaign
    logs = export(db, fmt="ompl", out=tmp_path / "logs", campaign=first.campaign_id)
    text = "".join(p.read_text() for p in logs)
    assert "box_0001" in text and "RRTConnect" in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--problems", "nowhere"], "needs --problems FOLDER|TARBALL, --robot URDF and --srdf SRDF"),
        (["--spheres", "x.urdf"], "needs --problems FOLDER|TARBALL, --robot URDF and --srdf SRDF"),
        (["paper_static", "--limit", "2"], "needs --problems"),
        (["--problems", "nowhere", "--robot", "{d}/ur5.urdf", "--srdf", "{d}/ur5.srdf"], "expected a folder or a .tar"),
        (["--problems", "{p}", "--robot", "{d}/ur5.urdf", "--srdf", "{d}/nope.srdf"], "SRDF {d}/nope.srdf does not"),
        (["--problems", "{p}", "--robot", "{d}/ur5.urdf", "--srdf", "{d}/ur5.srdf", "--scenario", "shelf"],
         "no scenario 'shelf'; scenarios: box, cage, table_pick"),
        (["--problems", "{p}", "--robot", "{d}/ur5.urdf", "--srdf", "{d}/ur5.srdf", "--limit", "0"],
         "limit per scenario must be at least 1"),
    ],
)  # fmt: skip
def test_bad_problem_arguments_are_one_line_errors(tmp_path, capsys, argv, message):
    from hrieval.cli import main

    d, p = robot_dir("ur5"), _folder(tmp_path)
    argv = [a.format(d=d, p=p) for a in argv]
    assert main(["bench", *argv, "--db", str(tmp_path / "x.db"), "--no-progress", "--no-report"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message.format(d=d) in err


def test_a_scenario_file_takes_a_urdf_srdf_robot_and_its_sphere_models(tmp_path):
    from hrieval.campaign.scenario import load_scenario
    from hrieval.campaign.scenes import custom_setup

    d = robot_dir("ur5")
    start = "[1.57, -1.5707, 0.0, -1.5707, -1.57, 3.14]"
    text = f"""
robot: {d / "ur5.urdf"}
srdf: {d / "ur5.srdf"}
self_spheres: {d / "ur5_spherized.urdf"}
table: false
attached: []
planners: [RRTConnect]
obstacles: [{{name: wall, type: box, size: [0.05, 2.0, 2.0], position: [-0.9, 0.0, 1.0]}}]
experiments:
  - name: A
    person: none
    queries: [{{name: q, start: {{joints: {start}}}, goal: {{joints: {start}}}}}]
"""
    (tmp_path / "ur5.yaml").write_text(text)
    s = load_scenario(tmp_path / "ur5.yaml")
    assert s.srdf.endswith("ur5.srdf") and s.to_dict()["srdf"]["file"] == "ur5.srdf"
    setup = custom_setup(s, s.experiments[0])
    assert setup.model.group == "manipulator" and setup.model.dof == 6
    assert "ee_link" not in setup.spheres.bodies  # VAMP's self model: its bodies, not the fit's
    (tmp_path / "bad.yaml").write_text(text.replace(f"robot: {d / 'ur5.urdf'}", "robot: ur5"))
    with pytest.raises(CampaignError, match=r"bad.yaml: srdf: an SRDF goes with a URDF robot"):
        load_scenario(tmp_path / "bad.yaml")


def test_exact_primitives_make_grasps_millimetres_from_the_object_valid(tmp_path):
    """MBM's goals are grasps a few millimetres from the object: the 1.5 cm grid alone calls the table_pick and
    bookshelf goals touching (its error bound, 1.3 cm), the exact distance to the boxes and cylinders does not;
    every goal it accepts is free of the shapes in the sphere model's exact geometry."""
    import numpy as np

    from hrieval.campaign.problems import problem_set_scenario
    from hrieval.campaign.scenes import custom_setup

    sets = ("table_pick", "bookshelf_small", "box")
    folder = _folder(tmp_path, sets=sets)
    d = robot_dir("ur5")
    args = {"robot": d / "ur5.urdf", "srdf": d / "ur5.srdf", "spheres": d / "ur5_spherized.urdf"}
    grid_valid, exact_valid = [], []
    for exact in (False, True):
        s = problem_set_scenario(folder, exact_primitives=exact, **args)
        assert s.exact_primitives is exact and (("exact_primitives" in s.to_dict()) is exact)
        for e in s.experiments:
            setup = custom_setup(s, e)
            assert setup.checker.exact_world is exact
            goal = np.array([e.queries[0].goal.joints])
            ok = bool(setup.checker.check(goal).valid[0])
            (exact_valid if exact else grid_valid).append(ok)
            if exact and ok:
                assert setup.checker.exact_free(goal).all()
    assert all(exact_valid) and not all(grid_valid)
    assert all(e for g, e in zip(grid_valid, exact_valid, strict=True) if g)  # nothing valid became invalid
