"""MoveIt planning scenes and requests: one scene and one request of each MotionBenchMaker scenario parse into
exactly the objects and states of the YAML; the .scene text format; bad files give one-line errors."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from _mbm_data import SCENARIOS, problem_texts
from hrieval.errors import SceneError
from hrieval.scene.moveit import load_scene_text, parse_motion_request, parse_planning_scene
from hrieval.scene.shapes import Box, Cylinder, Sphere


def _T(pose) -> np.ndarray:
    T = np.eye(4)
    if pose:
        T[:3, :3] = Rotation.from_quat(pose.get("orientation", [0, 0, 0, 1])).as_matrix()
        T[:3, 3] = pose.get("position", [0, 0, 0])
    return T


@pytest.mark.parametrize("robot", ["ur5", "panda"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_scene_objects_equal_the_yaml(robot, scenario):
    text, _ = problem_texts(robot)[scenario]
    raw = yaml.safe_load(text)
    scene = parse_planning_scene(text, source=f"{scenario}/scene0001.yaml")
    objs = raw["world"]["collision_objects"]
    assert [o.id for o in scene.objects] == [o["id"] for o in objs]
    for obj, parsed in zip(objs, scene.objects, strict=True):
        assert len(parsed.shapes) == len(obj["primitives"])
        for prim, pose, shape in zip(obj["primitives"], obj["primitive_poses"], parsed.shapes, strict=True):
            T = _T(obj.get("pose")) @ _T(pose)
            dims = prim["dimensions"]
            if prim["type"] == "box":
                assert isinstance(shape, Box)
                np.testing.assert_allclose(shape.half_extents, np.asarray(dims) / 2, atol=1e-12)
                np.testing.assert_allclose(shape.rotation, T[:3, :3], atol=1e-9)
            elif prim["type"] == "cylinder":
                assert isinstance(shape, Cylinder)
                assert (shape.height, shape.radius) == (dims[0], dims[1])
                np.testing.assert_allclose(shape.rotation[:, 2], T[:3, 2], atol=1e-9)
            else:
                assert isinstance(shape, Sphere) and shape.radius == dims[0]
            np.testing.assert_allclose(shape.center, T[:3, 3], atol=1e-9)
    if "robot_state" in raw:
        js = raw["robot_state"]["joint_state"]
        assert scene.joint_state == dict(zip(js["name"], map(float, js["position"]), strict=True))
    acm = raw.get("allowed_collision_matrix")
    if acm:
        n = acm["entry_names"]
        expect = {frozenset((n[i], n[j])) for i, row in enumerate(acm["entry_values"]) for j, v in enumerate(row) if v}
        assert scene.allowed == expect


@pytest.mark.parametrize("robot", ["ur5", "panda"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_request_equals_the_yaml(robot, scenario):
    _, text = problem_texts(robot)[scenario]
    raw = yaml.safe_load(text)
    req = parse_motion_request(text, source=f"{scenario}/request0001.yaml")
    js = raw["start_state"]["joint_state"]
    assert req.start == dict(zip(js["name"], map(float, js["position"]), strict=True))
    jc = raw["goal_constraints"][0]["joint_constraints"]
    assert req.joint_goal == {c["joint_name"]: float(c["position"]) for c in jc}
    assert req.group == {"ur5": "manipulator", "panda": "panda_arm"}[robot]
    assert (req.planner_id, req.allowed_planning_time) == (raw["planner_id"], float(raw["allowed_planning_time"]))


def test_cylinder_signed_distance():
    c = Cylinder("c", np.zeros(3), 0.1, 0.4, Rotation.from_euler("x", 90, degrees=True).as_matrix())
    pts = np.array([[0, 0, 0], [0, 0.3, 0], [0, 0, 0.3], [0.2, 0.0, 0.0], [0.0, 0.2 + 0.3, 0.1 + 0.4]])
    np.testing.assert_allclose(c.signed_distance(pts), [-0.1, 0.1, 0.2, 0.1, 0.5], atol=1e-12)


def test_pose_goal_request():
    text = """
group_name: panda_arm
start_state: {joint_state: {name: [a], position: [0.5]}}
goal_constraints:
  - position_constraints:
      - link_name: panda_link8
        constraint_region:
          primitives: [{type: sphere, dimensions: [0.01]}]
          primitive_poses: [{position: [0.4, 0.1, 0.5], orientation: [0, 0, 0, 1]}]
    orientation_constraints:
      - link_name: panda_link8
        orientation: [1, 0, 0, 0]
        absolute_x_axis_tolerance: 0.05
        absolute_y_axis_tolerance: 0.05
        absolute_z_axis_tolerance: 0.1
allowed_planning_time: 2
"""
    req = parse_motion_request(text)
    assert req.joint_goal is None and req.pose_goal.link == "panda_link8"
    np.testing.assert_allclose(req.pose_goal.position, [0.4, 0.1, 0.5])
    np.testing.assert_allclose(req.pose_goal.orientation_xyzw, [1, 0, 0, 0])
    assert (req.pose_goal.position_tolerance, req.pose_goal.orientation_tolerance) == (0.01, 0.1)


def test_scene_text_format(tmp_path):
    path = tmp_path / "lab.scene"
    path.write_text(
        "lab+\n* table\n1 0 0\n0 0 0 1\n2\nbox\n1 0.5 0.1\n0 0 0.5\n0 0 0 1\n0 0 0 0\n"
        "cylinder\n0.05 0.3\n0 0 1\n0 0 0 1\n1 0 0 1\n0\n"
        "* ball\n0 0 0\n0 0 0 1\n1\nsphere\n0.1\n0 1 0\n0 0 0 1\n0 0 0 0\n0\n.\n"
    )
    scene = load_scene_text(path)
    assert scene.name == "lab" and [o.id for o in scene.objects] == ["table", "ball"]
    box, cyl = scene.objects[0].shapes
    np.testing.assert_allclose(box.center, [1, 0, 0.5])
    np.testing.assert_allclose(box.half_extents, [0.5, 0.25, 0.05])
    assert (cyl.radius, cyl.height) == (0.05, 0.3)
    np.testing.assert_allclose(cyl.center, [1, 0, 1])
    np.testing.assert_allclose(scene.objects[1].shapes[0].center, [0, 1, 0])


BAD_SCENE_TEXTS = [
    ("", "line 1: empty file; expected the scene name"),
    ("lab\ntable\n", "line 2: expected '* <object id>', got 'table'"),
    ("lab\n* a\n1\ncone\n", "line 4: unsupported shape 'cone'; accepted: box, sphere, cylinder, mesh"),
    ("lab\n* a\n1\nbox\n1 2 3\n", "line 6: file ends where object 'a' shape 0 position was expected"),
    ("lab\n* a\n1\nbox\n1 2\n", "line 5 (object 'a' box dimensions): expected 3 numbers, got 2"),
    ("lab+\n* a\n0 0 0\n0 0 0 0\n0\n0\n", "object 'a' pose.orientation: quaternion has zero length"),
    (
        "lab\n* a\n1\nmesh\n1 1\n0 0 0\n0 0 1\n0 0 0\n0 0 0 1\n0 0 0 1\n0 0 0 1\n",
        "line 11: expected '* <object id>', got '0 0 0 1'",
    ),
]


@pytest.mark.parametrize(("text", "what"), BAD_SCENE_TEXTS)
def test_bad_scene_text_names_the_line(tmp_path, text, what):
    path = tmp_path / "bad.scene"
    path.write_text(text)
    with pytest.raises(SceneError) as err:
        load_scene_text(path)
    assert str(err.value) == f"scene {path}: {what}"


BAD_SCENES = [
    (
        "world: {collision_objects: [{id: a, primitives: [{type: cone, dimensions: [1, 2]}], primitive_poses: [{}]}]}",
        "world.collision_objects[0].primitives[0].type",
    ),
    (
        "world: {collision_objects: [{id: a, primitives: [{type: box, dimensions: [1, 2]}], primitive_poses: [{}]}]}",
        "world.collision_objects[0].primitives[0].dimensions",
    ),
    (
        "world: {collision_objects: [{id: a, primitives: [{type: box, dimensions: [1, 2, 3]}]}]}",
        "world.collision_objects[0].primitive_poses",
    ),
    ("world: {collision_objects: [{primitives: []}]}", "world.collision_objects[0].id"),
    ("allowed_collision_matrix: {entry_names: [a, b], entry_values: [[false, true]]}", "allowed_collision_matrix"),
    ("world: [1, 2", "not valid YAML"),
]


@pytest.mark.parametrize(("text", "field"), BAD_SCENES)
def test_bad_scene_one_line_error(text, field):
    with pytest.raises(SceneError) as err:
        parse_planning_scene(text, source="bad_scene.yaml")
    msg = str(err.value)
    assert "bad_scene.yaml" in msg and field in msg and "\n" not in msg


_S = "start_state: {joint_state: {name: [a], position: [0]}}\n"
_G = "goal_constraints: [{joint_constraints: [{joint_name: a, position: %s}]}]"


_S = "start_state: {joint_state: {name: [a], position: [0]}}\n"
_G = "goal_constraints: [{joint_constraints: [{joint_name: a, position: %s}]}]"


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (
            _S + _G % 1,
            "group_name",
        ),
        ("group_name: g\nstart_state: {joint_state: {name: [a, b], position: [0]}}", "start_state.joint_state"),
        (
            "group_name: g\nstart_state: {joint_state: {name: [a], position: [0]}}\ngoal_constraints: []",
            "goal_constraints",
        ),
        (
            "group_name: g\n" + _S + _G % "x",
            "joint_constraints[0].position",
        ),
    ],
)
def test_bad_request_one_line_error(text, field):
    with pytest.raises(SceneError) as err:
        parse_motion_request(text, source="bad_request.yaml")
    msg = str(err.value)
    assert "bad_request.yaml" in msg and field in msg and "\n" not in msg
