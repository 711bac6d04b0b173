"""Robot model: URDF loading, batched FK against yourdfpy, IK round trips, clear errors."""

from __future__ import annotations

import numpy as np
import pytest
import yourdfpy

from hrieval.errors import RobotModelError
from hrieval.robot.ik import InverseKinematics, pose_matrix, quaternion_xyzw, wrap_into_limits
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.model import load_robot

UR_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)


def test_ur3_joints_and_limits(ur3):
    assert ur3.joint_names == UR_JOINTS
    assert ur3.dof == 6
    np.testing.assert_allclose(ur3.lower, -np.pi, atol=1e-9)
    np.testing.assert_allclose(ur3.upper, np.pi, atol=1e-9)
    np.testing.assert_allclose(ur3.velocity_limit, [2.16, 2.16, 3.15, 3.2, 3.2, 3.2])
    assert "tool0" in ur3.link_names and set(ur3.collision) >= {"upper_arm_link", "forearm_link"}


def test_full_range_variant_has_two_pi_limits():
    m = load_robot("ur3_full_range")
    assert m.upper[0] == pytest.approx(2 * np.pi, abs=1e-9)
    assert m.upper[2] == pytest.approx(np.pi, abs=1e-9)  # the elbow stays within ±π


@pytest.mark.parametrize("links", [["tool0"], ["forearm_link", "wrist_3_link", "tool0"]])
def test_batched_fk_matches_yourdfpy(ur3, links):
    kin = Kinematics(ur3)
    q = np.random.default_rng(0).uniform(-3, 3, (20, 6))
    ours = kin.poses(q, links)
    ref = yourdfpy.URDF.load(str(ur3.urdf_path), build_scene_graph=True, load_meshes=False)
    for n in range(len(q)):
        ref.update_cfg(q[n])
        for k, link in enumerate(links):
            np.testing.assert_allclose(ours[n, k], ref.get_transform(link, "world"), atol=1e-9)


def test_float32_fk_agrees_to_micrometres(ur3):
    kin = Kinematics(ur3, ["tool0"])
    q = np.random.default_rng(1).uniform(-3, 3, (100, 6))
    _, p64 = kin.forward(q)
    _, p32 = kin.forward(q, dtype=np.float32)
    i = ur3.link_index("tool0")
    assert np.abs(p64[i] - p32[i]).max() < 5e-6


def test_fk_rejects_wrong_shape(ur3):
    with pytest.raises(RobotModelError, match=r"shape \(N, 6\)"):
        Kinematics(ur3).poses(np.zeros((3, 5)), ["tool0"])


def test_unknown_robot_lists_known_ones():
    with pytest.raises(RobotModelError, match="ur3_full_range"):
        load_robot("kuka_lbr")


def test_invalid_urdf_names_file_and_problem(tmp_path):
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'>")
    with pytest.raises(RobotModelError, match="broken.urdf"):
        load_robot(bad)


def test_missing_mesh_is_named(tmp_path):
    urdf = tmp_path / "one.urdf"
    urdf.write_text(
        "<robot name='one'><link name='base'><collision><geometry><mesh filename='nowhere.stl'/></geometry>"
        "</collision></link></robot>"
    )
    with pytest.raises(RobotModelError, match="nowhere.stl"):
        load_robot(urdf)


def test_simple_urdf_with_primitives_loads(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        """<robot name="arm">
  <link name="base"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="l1"><collision><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.03" length="0.3"/></geometry>
  </collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.05"/>
    <axis xyz="0.6 0 0.8"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>"""
    )
    m = load_robot(urdf)
    assert m.joint_names == ("j1",) and m.lower[0] == -1.0
    # A general (non-coordinate) axis goes through the Rodrigues path: compare against yourdfpy.
    q = np.array([[0.7]])
    ref = yourdfpy.URDF.load(str(urdf), load_meshes=False)
    ref.update_cfg(q[0])
    np.testing.assert_allclose(Kinematics(m).poses(q, ["l1"])[0, 0], ref.get_transform("l1", "base"), atol=1e-12)


def test_analytic_ik_round_trip(ur3):
    kin = Kinematics(ur3, ["tool0"])
    ik = InverseKinematics(ur3)
    assert ik.analytic
    rng = np.random.default_rng(2)
    for _ in range(20):
        q0 = rng.uniform(-3, 3, 6)
        T = kin.poses(q0[None], ["tool0"])[0, 0]
        sol = ik.solve(T, reference=q0)
        assert len(sol.q) >= 1
        np.testing.assert_allclose(sol.q[0], q0, atol=1e-6)  # the closest solution is the original
        for q in sol.q:
            np.testing.assert_allclose(kin.poses(q[None], ["tool0"])[0, 0], T, atol=1e-8)


def test_numerical_ik_reaches_the_pose(ur3):
    kin = Kinematics(ur3, ["tool0"])
    ik = InverseKinematics(ur3, analytic=False, seed=3)
    q0 = np.array([0.3, -1.2, 1.1, -1.4, -1.5, 0.2])
    T = kin.poses(q0[None], ["tool0"])[0, 0]
    sol = ik.solve(T)
    assert len(sol.q) >= 1
    np.testing.assert_allclose(kin.poses(sol.q[:1], ["tool0"])[0, 0][:3, 3], T[:3, 3], atol=1e-4)


def test_unreachable_pose_has_no_solution(ur3):
    sol = InverseKinematics(ur3).solve(pose_matrix(np.array([2.0, 0.0, 0.3]), np.array([0, 0, 0, 1.0])))
    assert sol.q.shape == (0, 6)


def test_wrap_into_limits_shifts_by_two_pi():
    out = wrap_into_limits(np.array([[4.0, 0.0]]), np.array([-np.pi, -np.pi]), np.array([np.pi, np.pi]))
    np.testing.assert_allclose(out, [[4.0 - 2 * np.pi, 0.0]])


def test_quaternion_round_trip():
    q = np.array([0.1, -0.3, 0.2, 0.9])
    q /= np.linalg.norm(q)
    T = pose_matrix(np.zeros(3), q)
    back = quaternion_xyzw(T[:3, :3])
    assert np.allclose(back, q) or np.allclose(back, -q)
