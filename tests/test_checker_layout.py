"""The compiled checker's data layout: the compact chain poses every point as the model's kinematics does, and
the certified check's motion bounds hold for every point and motion."""

from __future__ import annotations

import numpy as np
import pytest

from hrieval.collision import kernel
from hrieval.collision.layout import axis_reach, compact_chain, greedy_order, point_reach
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.model import load_robot

# A fixed joint between the base and the first moving joint, a revolute joint about a general axis, a fixed
# link after it, then a prismatic joint along a non-coordinate axis and a fixed tip: every folding case.
ARM = """<robot name="arm">
  <link name="base"/><link name="mount"/><link name="l1"/><link name="l1_tip"/><link name="slider"/><link name="tip"/>
  <joint name="fix0" type="fixed"><parent link="base"/><child link="mount"/>
    <origin xyz="0.1 -0.2 0.05" rpy="0.3 -0.2 0.9"/></joint>
  <joint name="j1" type="revolute"><parent link="mount"/><child link="l1"/><origin xyz="0 0.02 0.1" rpy="0.1 0 0"/>
    <axis xyz="0.6 0 0.8"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="fix1" type="fixed"><parent link="l1"/><child link="l1_tip"/><origin xyz="0.3 0 0" rpy="0 0.5 0"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1_tip"/><child link="slider"/><origin xyz="0 0.1 0" rpy="0 0 0.4"/>
    <axis xyz="0 0.6 -0.8"/><limit lower="0" upper="0.5" velocity="1" effort="1"/></joint>
  <joint name="j3" type="revolute"><parent link="slider"/><child link="tip"/><origin xyz="0.05 0 0"/>
    <axis xyz="0 0 -1"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
</robot>"""


# Two revolute joints about general axes, then a prismatic one: a slide two joints below an axis.
SLIDER = """<robot name="slider">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="slide"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0.05 0 0.1" rpy="0.2 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0.03 0" rpy="0 0.3 0"/>
    <axis xyz="0 0.8 0.6"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="slide"/><origin xyz="0.1 0 0.05" rpy="0.4 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-0.2" upper="0.3" velocity="1" effort="1"/></joint>
  <joint name="fix" type="fixed"><parent link="slide"/><child link="tip"/><origin xyz="0 0.05 0.02"/></joint>
</robot>"""


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "arm.urdf"
    path.write_text(ARM)
    return load_robot(path)


@pytest.fixture(scope="module")
def slider(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "slider.urdf"
    path.write_text(SLIDER)
    return load_robot(path)


@pytest.mark.parametrize("robot", ["arm", "ur3"])
def test_compact_chain_places_points_like_the_model(robot, request):
    model = request.getfixturevalue(robot)
    chain = compact_chain(model)
    assert len(chain.parent) == 1 + int((model.link_joint >= 0).sum())  # fixed joints are folded away
    rng = np.random.default_rng(3)
    q = rng.uniform(model.lower, model.upper, (25, model.dof))
    links = list(model.link_names)
    poses = Kinematics(model, links).poses(q, links)  # (N, L, 4, 4)
    local = rng.normal(size=(len(links), 3)) * 0.1  # one point per link, in that link's frame
    anchored = chain.to_anchor(np.arange(len(links)), local)
    K = len(chain.parent)
    R, p, pg = np.empty((K, 3, 3)), np.empty((K, 3)), np.empty((K, 3))
    origin = np.array([-1.0, -2.0, -3.0])
    for n in range(len(q)):
        kernel.chain_fk(q[n], chain.parent, chain.R0, chain.t0, chain.joint, chain.prismatic, origin, 50.0, R, p, pg)
        np.testing.assert_allclose(pg, (p - origin) * 50.0 + 0.5, atol=1e-12)
        for li in range(len(links)):
            a = chain.anchor[li]
            want = poses[n, li, :3, :3] @ local[li] + poses[n, li, :3, 3]
            np.testing.assert_allclose(R[a] @ anchored[li] + p[a], want, atol=1e-12)
            np.testing.assert_allclose(R[a] @ R[a].T, np.eye(3), atol=1e-12)


def test_greedy_order_rejects_most_states_first():
    hit = np.array(
        [
            [0, 1, 0, 1],
            [0, 1, 0, 0],
            [0, 1, 1, 0],
            [0, 0, 1, 0],
            [0, 0, 0, 1],
            [0, 0, 0, 0],
        ],
        dtype=bool,
    )
    # Sphere 1 rejects 3 states; of the rest, 2 and 3 reject one each (2 first: ties go to the lower index);
    # sphere 0 rejects nothing and comes last.
    assert greedy_order(hit).tolist() == [1, 2, 3, 0]
    assert sorted(greedy_order(np.zeros((3, 5), dtype=bool)).tolist()) == [0, 1, 2, 3, 4]


def _frame_points(chain, q, frames, points):
    """(N, M, 3) world positions of ``points`` (M, 3) given in compact ``frames`` (M,), at states q (N, dof)."""
    K = len(chain.parent)
    R, p, pg = np.empty((K, 3, 3)), np.empty((K, 3)), np.empty((K, 3))
    out = np.empty((len(q), len(points), 3))
    c = chain
    for n in range(len(q)):
        kernel.chain_fk(q[n], c.parent, c.R0, c.t0, c.joint, c.prismatic, np.zeros(3), 1.0, R, p, pg)
        out[n] = np.einsum("mij,mj->mi", R[frames], points) + p[frames]
    return out


@pytest.mark.parametrize("robot", ["arm", "slider", "ur3"])
def test_axis_reach_bounds_how_far_every_point_moves(robot, request):
    """A motion dq moves a point of a frame by at most ``axis_reach @ |dq|`` (the certified check's premise),
    and the bound is tight: one joint's small turn at a worst configuration comes within 2 % of it. The bound is
    never above :func:`point_reach`'s (the chain length from the joint's origin plus the point's radius)."""
    model = request.getfixturevalue(robot)
    chain = compact_chain(model)
    rng = np.random.default_rng(5)
    frames = np.repeat(np.arange(len(chain.parent)), 6)
    points = rng.normal(size=(len(frames), 3)) * 0.15
    lo, hi = model.lower, model.upper
    reach = np.stack([axis_reach(chain, lo, hi, int(f), x) for f, x in zip(frames, points, strict=True)])
    moving = {int(chain.anchor[i]): i for i in range(len(model.link_names)) if model.link_joint[i] >= 0} | {0: 0}
    for m, f in enumerate(frames):
        loose = point_reach(model, moving[int(f)], float(np.linalg.norm(points[m])))
        assert np.all(reach[m] <= loose + 1e-12), (m, reach[m], loose)
    qa = rng.uniform(lo, hi, (400, model.dof))
    dq = rng.normal(size=qa.shape) * rng.choice([0.02, 0.3, 1.0], size=(len(qa), 1))
    qb = np.clip(qa + dq, lo, hi)
    moved = np.linalg.norm(_frame_points(chain, qb, frames, points) - _frame_points(chain, qa, frames, points), axis=2)
    allowed = np.abs(qb - qa) @ reach.T  # (N, M)
    assert np.all(moved <= allowed + 1e-12), float((moved - allowed).max())
    # Tight: per point and joint, the worst of many states turned by 1e-4 along that joint alone.
    best = np.zeros_like(reach)
    q = rng.uniform(lo, hi, (3000, model.dof))
    base = _frame_points(chain, q, frames, points)
    for j in range(model.dof):
        step = np.zeros(model.dof)
        step[j] = 1e-4
        ok = q[:, j] + 1e-4 <= hi[j]
        d = np.linalg.norm(_frame_points(chain, q[ok] + step, frames, points) - base[ok], axis=2) / 1e-4
        best[:, j] = d.max(axis=0)
    on = reach > 0.01
    assert np.all(best[on] <= reach[on] * (1 + 1e-6))
    assert np.median(best[on] / reach[on]) > 0.98, np.median(best[on] / reach[on])
