"""Obstacles in scenario files: boxes, cylinders, spheres and meshes parsed into the scene the checker sees;
a scene without the table or the person; a grid fitted to the obstacles stays conservative; bad obstacle
fields are one-line errors naming the file and the field (exit code 2 from the CLI)."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from hrieval.campaign.scenario import loads_scenario
from hrieval.errors import CampaignError

HOME = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
CELL = f"""
name: cell
robot: ur3
table: false
attached: []
planners: [RRTConnect]
obstacles:
  - {{name: shelf, type: box, size: [0.3, 0.6, 0.02], position: [0.35, 0.0, 0.55]}}
  - {{name: post, type: cylinder, radius: 0.03, height: 0.5, position: [-0.3, 0.3, 0.25],
      orientation_xyzw: [0.0, 0.0, 0.0, 1.0]}}
experiments:
  - name: A
    person: none
    obstacles:
      - {{name: ball, type: sphere, radius: 0.05, position: [0.0, -0.35, 0.3]}}
    queries:
      - {{name: Q, start: {{joints: {HOME}}}, goal: {{joints: [0.5, -1.2, 1.2, -1.5708, -1.5708, 0.0]}}}}
"""


def _load(text: str, tmp_path, name="cell.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    from hrieval.campaign.scenario import load_scenario

    return load_scenario(path, check_reach=False)


def test_obstacles_are_parsed_and_part_of_the_identity(tmp_path):
    s = _load(CELL, tmp_path)
    shelf, post = s.obstacles
    assert (shelf.kind, shelf.size, shelf.position) == ("box", (0.3, 0.6, 0.02), (0.35, 0.0, 0.55))
    assert (post.kind, post.size) == ("cylinder", (0.03, 0.5))
    e = s.experiments[0]
    assert e.person is None and e.obstacles[0].kind == "sphere" and e.obstacles[0].size == (0.05,)
    assert not s.table and s.custom_world
    d = s.to_dict()
    assert [o["name"] for o in d["obstacles"]] == ["shelf", "post"] and d["table"] is False
    assert d["experiments"][0]["obstacles"][0]["type"] == "sphere" and d["experiments"][0]["person"] is None
    moved = _load(CELL.replace("[0.35, 0.0, 0.55]", "[0.36, 0.0, 0.55]"), tmp_path, "moved.yaml")
    assert moved.to_dict()["obstacles"] != d["obstacles"]


def test_the_paper_scenario_has_no_world_fields():
    from hrieval.campaign.scenario import load_scenario

    d = load_scenario("paper_static", check_reach=False).to_dict()
    assert not {"obstacles", "table", "srdf", "self_spheres"} & set(d)
    assert not load_scenario("paper_static", check_reach=False).custom_world


def test_a_mesh_obstacle_is_read_from_its_file(tmp_path):
    import trimesh

    trimesh.creation.box((0.1, 0.1, 0.1)).export(tmp_path / "cube.stl")
    text = CELL.replace(
        "  - {name: post, type: cylinder",
        "  - {name: cube, type: mesh, file: cube.stl, scale: 2.0, position: [0.0, 0.4, 0.3]}\n"
        "  - {name: post, type: cylinder",
    )
    s = _load(text, tmp_path)
    cube = s.obstacles[1]
    assert cube.kind == "mesh" and cube.size == (2.0,) and len(cube.sha256) == 64
    shape = cube.shape()
    np.testing.assert_allclose(shape.vertices.min(axis=0), [-0.1, 0.3, 0.2], atol=1e-9)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("size: [0.3, 0.6, 0.02]", "size: [0.3, 0.6]", r"obstacles\[0\]\.size: expected 3 edge lengths"),
        ("type: box", "type: boks", r"obstacles\[0\]\.type: unknown obstacle type 'boks'; valid types: box, cyl"),
        (
            "radius: 0.05",
            "radius: 0.05, height: 0.1",
            r"experiments\[0\]\.obstacles\[0\]: a sphere takes radius, not height",
        ),
        ("radius: 0.03, height: 0.5", "radius: 0.03", r"obstacles\[1\]: missing required field 'height'"),
        ("radius: 0.03", "radius: -0.03", r"obstacles\[1\]\.radius: expected a number > 0; got -0\.03"),
        (
            "size: [0.3, 0.6, 0.02]",
            "size: [0.3, 0.6, 0.02], file: x.stl",
            r"obstacles\[0\]: a box takes size, not file",
        ),
        ("name: post", "name: shelf", r"obstacles\[1\]\.name: obstacle name 'shelf' is used twice"),
        ("person: none", "person: nobody", r"experiments\[0\]\.person: expected a mapping"),
        ("table: false", "table: no-thanks", r"table: expected true or false"),
    ],
)
def test_bad_obstacles_name_the_file_and_field(tmp_path, old, new, message):
    text = CELL.replace(old, new, 1)
    assert text != CELL
    with pytest.raises(CampaignError, match=message) as info:
        _load(text, tmp_path, "bad.yaml")
    assert "bad.yaml" in str(info.value) and "\n" not in str(info.value)


def test_a_missing_mesh_file_is_an_error_naming_the_field(tmp_path):
    text = CELL.replace("type: box, size: [0.3, 0.6, 0.02]", "type: mesh, file: nowhere.stl")
    with pytest.raises(CampaignError, match=r"obstacles\[0\]\.file: file 'nowhere.stl' does not exist"):
        _load(text, tmp_path)


def test_the_cli_refuses_a_bad_obstacle_with_one_line_and_exit_2(tmp_path, capsys):
    from hrieval.cli import main

    path = tmp_path / "bad.yaml"
    path.write_text(CELL.replace("type: sphere, radius: 0.05", "type: sphere"))
    assert main(["bench", str(path), "--no-progress", "--no-report", "--db", str(tmp_path / "x.db")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "missing required field 'radius'" in err and "bad.yaml" in err


def _setup(scenario):
    from hrieval.campaign.scenes import custom_setup

    return custom_setup(scenario, scenario.experiments[0])


def test_obstacles_reach_the_checker_and_the_grid_fits_them():
    base = loads_scenario(CELL, check_reach=False)
    setup = _setup(base)
    q = np.array([HOME])
    assert setup.checker.check(q).valid[0]
    # a box around tool0 at HOME: that state is now in collision with the world, naming the body
    tcp = setup.context.tcp(q, "tool0")[0][:3, 3]
    boxed = CELL.replace("[0.35, 0.0, 0.55]", f"[{tcp[0]:.4f}, {tcp[1]:.4f}, {tcp[2]:.4f}]")
    blocked = _setup(loads_scenario(boxed, check_reach=False))
    assert not blocked.checker.check(q).valid[0]
    assert "in collision with the world" in blocked.context.diagnose(q[0])
    # the fitted grid covers the obstacles' box, not the whole reach
    from hrieval.collision.checker import CollisionChecker

    full = CollisionChecker(setup.model, setup.spheres, setup.world, resolution=base.resolution)
    assert np.prod(setup.checker.spec.shape) < 0.8 * np.prod(full.spec.shape)


def test_a_fitted_grid_is_as_conservative_as_the_full_one():
    """Every state the fitted grid calls valid is free of the exact obstacles in the sphere model (the clamped
    lookups outside the grid included): 4,000 random states, some of them far outside the grid."""
    setup = _setup(loads_scenario(CELL, check_reach=False))
    m = setup.model
    q = np.random.default_rng(3).uniform(m.lower, m.upper, (4000, m.dof))
    valid = setup.checker.check(q).valid
    ref = setup.checker.check_reference(q).valid
    assert valid.sum() > 500 and (~valid).sum() > 100
    free = setup.checker.exact_free(q)
    assert not (valid & ~free).any()
    np.testing.assert_array_equal(valid, ref)  # the NumPy path clamps per axis as the kernel does


def test_a_file_that_is_no_mesh_is_an_error(tmp_path):
    (tmp_path / "bad.stl").write_text("solid nothing\nendsolid nothing\n")
    text = CELL.replace("type: box, size: [0.3, 0.6, 0.02]", "type: mesh, file: bad.stl")
    with pytest.raises(CampaignError, match=r"mesh .*bad.stl: (has no triangles|cannot be read)"):
        _load(text, tmp_path)


SCENE_TEXT = """cell+
* crate
0.5 0 0.4
0 0 0 1
1
box
0.2 0.2 0.2
0 0 0
0 0 0 1
0 0 0 0
0
.
"""


def test_a_moveit_scene_file_joins_the_experiment_world(tmp_path):
    (tmp_path / "cell.scene").write_text(SCENE_TEXT)
    s = _load(CELL.replace("    person: none\n", "    person: none\n    scene: cell.scene\n"), tmp_path)
    spec = s.experiments[0]
    assert spec.scene is not None and len(spec.scene.sha256) == 64
    assert s.to_dict()["experiments"][0]["scene"] == {"file": "cell.scene", "sha256": spec.scene.sha256}
    from hrieval.campaign.scenes import experiment_world

    world = experiment_world(s, spec, ())
    crate = next(x for x in world.shapes if x.name.startswith("crate"))
    np.testing.assert_allclose(crate.center, [0.5, 0.0, 0.4])
    assert {x.name for x in world.shapes} >= {"shelf", "post", "ball"}
    (tmp_path / "cell.scene").write_text(SCENE_TEXT.replace("box", "torus"))
    with pytest.raises(
        CampaignError, match=r"experiments\[0\]\.scene: scene .*cell.scene: .*unsupported shape 'torus'"
    ):
        _load(CELL.replace("    person: none\n", "    person: none\n    scene: cell.scene\n"), tmp_path, "again.yaml")


def test_a_fitted_grid_calls_no_far_sphere_in_contact():
    """A state whose spheres all stand clear of the exact obstacles by more than twice the grid's error is
    valid with the fitted grid too: a centre outside the grid (clamped onto its face) reads as far, not as
    touching (with a grid fitted tight around the obstacles, spheres in line with them read as in contact)."""
    setup = _setup(loads_scenario(CELL, check_reach=False))
    c, m = setup.checker, setup.model
    q = np.random.default_rng(5).uniform(m.lower, m.upper, (4000, m.dof))
    centres = c.sphere_centres_world(q)
    exact = setup.world.signed_distance(centres.reshape(-1, 3)).reshape(centres.shape[:2]) - c.env_radii[None]
    clear = (exact > 2.0 * c.spec.error_bound).all(axis=1) & ~c.self_colliding(q)
    outside = ((centres < c.spec.origin) | (centres > c.spec.upper)).any(axis=2).any(axis=1)
    assert (clear & outside).sum() > 200
    assert c.check(q).valid[clear].all()


def test_a_world_with_a_cylinder_is_rechecked_not_given_a_wrong_exact_clearance():
    """The exact clearance measures boxes, capsules and spheres only: a world with a cylinder is refused by it
    (it once reported such a shape as infinitely far), and the campaign re-checks those runs with coal's
    contact and distance instead (the planner's bound stored, as for a problem set)."""
    from hrieval.campaign.worker import build_scene
    from hrieval.collision.clearance import ExactClearance, exact_clearance_supports
    from hrieval.errors import SceneError

    scenario = loads_scenario(CELL, check_reach=False)
    setup = _setup(scenario)
    assert not exact_clearance_supports(setup.world)
    with pytest.raises(SceneError, match="'post' is a Cylinder"):
        ExactClearance(setup.model, setup.spheres, setup.world)
    built = build_scene(scenario, scenario.experiments[0])
    assert built.recheck and built.exact is None and built.coal_checker is not None

    boxes = loads_scenario(
        CELL.replace("type: cylinder, radius: 0.03, height: 0.5", "type: box, size: [0.06, 0.06, 0.5]"),
        check_reach=False,
    )
    built = build_scene(boxes, boxes.experiments[0])
    assert not built.recheck and built.exact is not None
