"""URDF + SRDF robots: the MotionBenchMaker UR5 (Robotiq gripper) and Panda load, match yourdfpy's FK, take
the SRDF's group and disabled pairs, and their fitted sphere model is conservative against coal."""

from __future__ import annotations

import numpy as np
import pytest

from _mbm_data import problem_texts, robot_dir
from hrieval.errors import RobotModelError
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.srdf import load_robot_srdf, parse_srdf

ROBOTS = ("ur5", "panda")


def _load(robot):
    d = robot_dir(robot)
    return load_robot_srdf(d / f"{robot}.urdf", d / f"{robot}.srdf")


@pytest.mark.parametrize("robot", ROBOTS)
def test_group_tip_and_srdf_pairs(robot):
    model, srdf = _load(robot)
    expect = {"ur5": ("manipulator", 6, "tool0"), "panda": ("panda_arm", 7, "panda_link8")}[robot]
    assert (model.group, model.dof, model.tip_link) == expect
    assert srdf.disabled_pairs and srdf.disabled_pairs <= model.disabled_pairs
    assert len(srdf.disabled_pairs) == {"ur5": 88, "panda": 34}[robot]
    states = srdf.group_states[model.group]
    assert {"ur5": "home", "panda": "ready"}[robot] in states


@pytest.mark.parametrize("robot", ROBOTS)
def test_fk_equals_yourdfpy(robot):
    import yourdfpy

    model, _ = _load(robot)
    urdf = yourdfpy.URDF.load(str(robot_dir(robot) / f"{robot}.urdf"), load_meshes=False, build_scene_graph=True)
    kin = Kinematics(model)
    q = np.random.default_rng(0).uniform(model.lower, model.upper, (20, model.dof))
    poses = kin.poses(q, model.link_names)
    worst = 0.0
    for n in range(len(q)):
        urdf.update_cfg(dict(zip(model.joint_names, q[n], strict=True)))
        for k, link in enumerate(model.link_names):
            worst = max(worst, float(np.abs(urdf.get_transform(link, model.link_names[0]) - poses[n, k]).max()))
    assert worst < 1e-9


def test_group_restriction_freezes_other_joints(tmp_path):
    """A group of the first three Panda joints: the rest are frozen at the named state and FK agrees."""
    d = robot_dir("panda")
    text = (
        (d / "panda.srdf")
        .read_text()
        .replace(
            '<group name="hand">',
            '<group name="three"><joint name="panda_joint1"/><joint name="panda_joint2"/>'
            '<joint name="panda_joint3"/></group><group name="hand">',
        )
    )
    srdf = tmp_path / "panda.srdf"
    srdf.write_text(text)
    small, _ = load_robot_srdf(d / "panda.urdf", srdf, group="three", fixed_positions={"panda_joint4": -1.0})
    full, _ = load_robot_srdf(d / "panda.urdf", d / "panda.srdf")
    assert small.joint_names == ("panda_joint1", "panda_joint2", "panda_joint3")
    # joint 4 as given; joints 5-7 at the SRDF's first named state of their group ("ready").
    assert small.frozen_positions == {
        "panda_joint4": -1.0,
        "panda_joint5": 0.0,
        "panda_joint6": 1.571,
        "panda_joint7": 0.785,
    }
    q3 = np.array([[0.3, -0.2, 0.5]])
    q7 = np.array([[0.3, -0.2, 0.5, -1.0, 0.0, 1.571, 0.785]])
    a = Kinematics(small).poses(q3, ["panda_link8"])
    b = Kinematics(full).poses(q7, ["panda_link8"])
    assert np.abs(a - b).max() < 1e-10


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda s: s.replace("</robot>", ""), "not well-formed XML"),
        (lambda s: s.replace('link1="panda_link0"', 'link1="nolink"', 1), "disable_collisions link 'nolink'"),
        (lambda s: s.replace('tip_link="panda_link8"', 'tip_link="nolink"'), "group 'panda_arm'"),
        (
            lambda s: s.replace('<group_state group="panda_arm" name="ready">', '<group_state group="panda_arm">'),
            "name",
        ),
    ],
)
def test_bad_srdf_one_line_error(tmp_path, edit, message):
    d = robot_dir("panda")
    bad = tmp_path / "bad.srdf"
    bad.write_text(edit((d / "panda.srdf").read_text()))
    with pytest.raises(RobotModelError) as err:
        load_robot_srdf(d / "panda.urdf", bad)
    text = str(err.value)
    assert message in text and str(bad) in text and "\n" not in text


def test_bad_urdf_one_line_error(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        (robot_dir("ur5") / "ur5.urdf")
        .read_text()
        .replace("package://meshes/ur5/collision/base.stl", "package://meshes/none.stl")
    )
    with pytest.raises(RobotModelError) as err:
        load_robot_srdf(bad, robot_dir("ur5") / "ur5.srdf", package_dirs=(robot_dir("ur5"),))
    assert "none.stl" in str(err.value) and "\n" not in str(err.value)
    assert parse_srdf(robot_dir("ur5") / "ur5.srdf").robot_name == "ur5_robotiq85"


def _conservative(robot: str, n: int) -> tuple[int, int, int]:
    """(states the sphere model calls valid, of those in exact contact with the world, in exact self-contact)
    over n random states in table_pick scene 1; fitted spheres for the world, VAMP's spheres between links."""
    pytest.importorskip("coal")
    from hrieval.campaign.problems import load_problem_robot
    from hrieval.collision.checker import CollisionChecker
    from hrieval.collision.exact import ExactChecker
    from hrieval.scene.moveit import parse_planning_scene

    d = robot_dir(robot)
    model, spheres = load_problem_robot(
        d / f"{robot}.urdf", d / f"{robot}.srdf", spherized=d / f"{robot}_spherized.urdf"
    )
    scene = parse_planning_scene(problem_texts(robot)["table_pick"][0], source="table_pick/scene0001.yaml")
    world = scene.world()
    checker = CollisionChecker(model, spheres, world)
    exact = ExactChecker(model, spheres, world)
    q = np.random.default_rng(1).uniform(model.lower, model.upper, (n, model.dof))
    valid = checker.check(q).valid
    res = exact.contact(q[valid])
    self_contact = sum("/" in b for b in res.body)
    return int(valid.sum()), int(res.contact.sum()) - self_contact, self_contact


@pytest.mark.parametrize("robot", ROBOTS)
def test_fitted_spheres_conservative_against_coal(robot):
    """0 false-free against the world. VAMP's self model is not conservative (docs/robots.md: a few states
    per thousand touch themselves in coal), so self-contact is measured there, not asserted here."""
    valid, world_false_free, _ = _conservative(robot, 2000)
    assert valid > 500
    assert world_false_free == 0


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_fitted_spheres_conservative_against_coal_10k(robot):
    valid, world_false_free, _ = _conservative(robot, 10000)
    assert valid > 2500
    assert world_false_free == 0


@pytest.mark.parametrize("robot", ROBOTS)
def test_fitted_spheres_cover_meshes_spherized_do_not(robot):
    """The fitted model covers every link's surface; VAMP's spherized URDF leaves parts out (reported)."""
    from hrieval.robot.spheres import robot_spheres
    from hrieval.robot.spherized import mesh_coverage, spheres_from_urdf

    model, _ = _load(robot)
    fitted = mesh_coverage(model, robot_spheres(model), samples=2000)
    assert fitted.worst[1] == 0.0
    vamp = spheres_from_urdf(model, robot_dir(robot) / f"{robot}_spherized.urdf")
    assert len(vamp.fine) == {"ur5": 40, "panda": 59}[robot]
    assert mesh_coverage(model, vamp, samples=2000).worst[1] > 0.01
