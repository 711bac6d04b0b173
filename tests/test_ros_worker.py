"""The node's worker without ROS: frames taken into the map once (the newest), the self filter at the frame's
joint state, the stop's fast path (the newest frame's hits on the rest of a move), the loop's public stop and
re-validation, and the JointTrajectory points packed for the wire."""

from __future__ import annotations

import numpy as np
import pytest

from hrieval.live.loop import LoopConfig
from hrieval.live.session import build_live, planning_setup, ready_state
from hrieval.ros.intrusion import SweptPath
from hrieval.ros.sources import FrameScene, TopicDriver, TrackedPerson

FACING_XYZW = np.array([0.0, 0.7071068, 0.0, 0.7071068])
TOWARDS_PERSON = np.array([0.30, 0.15, 0.30])
"""A goal whose move ends within the E1 person's reach."""


@pytest.fixture
def setup():
    """The run's robot, checker and context (cached per process): the perceived obstacles of other tests are
    removed before, and this test's after."""
    s = planning_setup()
    s[2].set_dynamic_field(None)
    yield s
    s[2].set_dynamic_field(None)


@pytest.fixture(scope="module")
def camera():
    from hrieval.perception.camera import CameraModel

    return CameraModel.azure_kinect("NFOV_2X2BINNED")


def _sensor(setup, camera):
    from hrieval.perception.render import SceneRenderer
    from hrieval.perception.sensor import SyntheticKinect

    model, spheres, _, _ = setup
    return SyntheticKinect(SceneRenderer(camera, model=model, attached=spheres.attached), noise=None)


def _frame(sensor, camera, k, q, shapes, stamp):
    from hrieval.perception.frames import DepthFrame

    f = sensor.encode(sensor.depth_m(k, q, shapes), stamp)
    return DepthFrame(f.image, f.encoding, stamp, camera.world_T_cam)


def _scene(setup, camera, **kw):
    scene = FrameScene(setup[2], input="depth", person=TrackedPerson(), **kw)
    scene.put_camera_info(camera.intrinsics.K, camera.intrinsics.width, camera.intrinsics.height)
    return scene


def test_a_frame_is_taken_into_the_map_once_and_only_the_newest(setup, camera):
    from hrieval.live.operator import SimulatedOperator
    from hrieval.scene.experiments import get_experiment

    q = ready_state(setup[3])
    exp = get_experiment("E1")
    op = SimulatedOperator(exp.posture, placement=exp.placement, seed=0)
    sensor = _sensor(setup, camera)
    asked: list[float] = []
    scene = _scene(setup, camera, q_at=lambda s: asked.append(s) or q)
    hits: list[np.ndarray] = []
    scene.on_hits = hits.append
    assert not scene.fresh and scene.update(0.0, q).process_time_s == 0.0  # nothing yet: the empty field
    scene.put(_frame(sensor, camera, 0, q, op.shapes(0.0), 10.0))
    assert scene.fresh
    first = scene.update(0.0, q)
    assert first.published and first.process_time_s > 0 and scene.integrated == 1 and not scene.fresh
    assert asked == [10.0]  # the self filter's joint state is the frame's
    again = scene.update(0.01, q)  # no new frame: the map as it is, nothing integrated again
    assert again.process_time_s == 0.0 and again.grid is first.grid and scene.integrated == 1
    assert scene.pipeline.frames == 1
    for k, t in ((1, 10.1), (2, 10.2)):  # two arrive before the next update: the older is dropped
        scene.put(_frame(sensor, camera, k, q, op.shapes(t - 10.0), t))
    scene.update(0.2, q)
    assert scene.integrated == 2 and scene.dropped == 1 and asked[-1] == 10.2 and scene.pipeline.frames == 2
    assert len(hits) == 1  # the hook is set by the first frame, called for every frame taken after it


def test_the_self_filter_removes_the_robot_where_the_frame_shows_it(setup, camera):
    """The frame shows the arm where it was when it was taken; by the time the frame is perceived the newest
    joint state has the arm elsewhere. Filtered at that newest state, the arm of the frame would be an obstacle."""
    from hrieval.live.safety import SeparationMonitor

    model, spheres, _, context = setup
    q_then = ready_state(context)
    q_now = q_then + np.array([0.8, 0.0, 0.0, 0.0, 0.0, 0.0])  # the base turned since
    sensor = _sensor(setup, camera)
    centres = SeparationMonitor(model, spheres).centres(q_then)[0]

    def near_arm(scene) -> int:
        seen: list[np.ndarray] = []
        scene.on_hits = seen.append
        for k in range(2):  # the hook is set by the first frame
            scene.put(_frame(sensor, camera, k, q_then, (), 10.0 + 0.1 * k))
            scene.update(0.1 * k, q_now)
        d = np.linalg.norm(seen[-1][:, None] - centres[None], axis=2)
        return int((d.min(axis=1) < 0.08).sum())

    assert near_arm(_scene(setup, camera, q_at=lambda s: q_then)) == 0
    assert near_arm(_scene(setup, camera)) > 20


def test_a_frame_joint_state_is_interpolated_at_its_stamp():
    d = TopicDriver(("a", "b"))
    assert d.q_at(5.0) is None
    d.put(["b", "a"], [2.0, 1.0], stamp_s=10.0)
    d.put(["a", "b"], [3.0, 4.0], stamp_s=10.1)
    assert np.allclose(d.q_at(10.05), [2.0, 3.0])
    assert np.allclose(d.q_at(9.0), [1.0, 2.0]) and np.allclose(d.q_at(11.0), [3.0, 4.0])
    assert np.allclose(d.state().q, [3.0, 4.0])


def test_points_count_on_the_rest_of_a_path_as_the_spheres_of_every_sample_say(setup):
    from hrieval.live.safety import SeparationMonitor

    model, spheres, _, context = setup
    q0 = ready_state(context)
    Q = q0 + np.linspace(0.0, 1.0, 120)[:, None] * np.array([0.6, -0.3, 0.4, 0.0, 0.5, 0.0])
    margin = 0.01
    path = SweptPath(model, spheres, Q, margin_m=margin)
    mon = SeparationMonitor(model, spheres)
    centres = np.stack([mon.centres(q)[0] for q in Q])  # (N, S, 3): the oracle, sample by sample
    rng = np.random.default_rng(3)
    pts = centres[rng.integers(0, len(Q), 60), rng.integers(0, centres.shape[1], 60)] + rng.normal(0, 0.05, (60, 3))
    gap = np.linalg.norm(pts[:, None, None] - centres[None], axis=3) - mon.radius  # (M, N, S)
    for after in (-1, 30, 80, 118, 119):
        exact = (gap[:, after + 1 :] <= margin).any(axis=(1, 2)) if after < len(Q) - 1 else np.zeros(60, bool)
        loose = (gap[:, after + 1 :] <= margin + 0.0101).any(axis=(1, 2)) if after < len(Q) - 1 else exact
        count, first = path.hits(pts, after)
        assert exact.sum() <= count <= loose.sum(), (after, exact.sum(), count, loose.sum())
        if exact.any():
            k_exact = int(np.flatnonzero((gap[exact][:, after + 1 :] <= margin).any(axis=(0, 2)))[0]) + after + 1
            assert after < first <= k_exact
        elif count == 0:
            assert first is None
    assert path.hits(np.array([[1.5, 0.0, 0.3]]), after=-1) == (0, None)  # far from the arm
    assert path.hits(np.zeros((0, 3)), after=-1) == (0, None)


def test_the_first_frame_of_a_hand_on_the_path_has_its_hits_there(setup, camera):
    """The stop's fast path: the frame that first shows the hand on the rest of a move hits cells on it; the
    frames before it (the person swaying beside the moving arm) hit none there."""
    from hrieval.live.operator import SimulatedOperator
    from hrieval.live.trajectory import parameterize
    from hrieval.planning.result import PoseGoal, Query
    from hrieval.ros.config import StopRules
    from hrieval.scene.experiments import get_experiment

    model, spheres, _, context = setup
    q0 = ready_state(context)
    res = context.plan(Query(q0, PoseGoal(TOWARDS_PERSON, FACING_XYZW)), "RRTConnect", time_limit=0.5, seed=0)
    traj = parameterize(
        res.path, velocity_limit=model.velocity_limit, acceleration_limit=model.acceleration_limit, period_s=0.008
    )
    rules = StopRules()
    path = SweptPath(model, spheres, traj.q, margin_m=rules.hit_margin_m)
    exp = get_experiment("E1")
    op = SimulatedOperator(exp.posture, placement=exp.placement, seed=0)
    from hrieval.live.safety import SeparationMonitor

    mon = SeparationMonitor(model, spheres)
    k_in = len(traj) - 5
    centres, _ = mon.centres(traj.q[k_in])
    into = centres[int(np.argmin(np.linalg.norm(centres - op.points(0.0)["shoulder_right"], axis=1)))]
    sensor = _sensor(setup, camera)
    scene = _scene(setup, camera)
    seen: list[np.ndarray] = []
    scene.on_hits = seen.append
    on_path = []
    for f in range(12):
        t = f / 15.0
        idx = min(4 * f, len(traj) - 1)
        if f == 8:
            op.intrude(t - 0.01, into, duration_s=0.001)  # there when frame 8 is taken
        scene.put(_frame(sensor, camera, f, traj.q[idx], op.shapes(t), 100.0 + t))
        seen.clear()
        scene.update(t, traj.q[idx])
        on_path.append(path.hits(seen[-1], idx)[0] if seen else 0)
    assert max(on_path[:8]) < rules.frame_hits, on_path
    assert on_path[8] >= rules.frame_hits, on_path


def test_the_loop_stops_along_its_path_when_told_and_revalidates_on_demand():
    sink_events = []
    loop, op = build_live(
        "E1", "RRTConnect", input="ground_truth", iterations=5, config=LoopConfig(simulated_touch=False)
    )
    loop.on_event = sink_events.append
    assert loop.executing_index is None and not loop.stop_along_path("nothing moves") and not loop.revalidate()
    told = {}

    def on_tick():
        index = loop.executing_index
        if index is not None and index >= 10 and not told:
            told["clear"] = loop.revalidate()  # nothing in the way
            told["stopped"] = loop.stop_along_path("told to", blocked_index=index + 20)
            told["after"] = loop.executing_index

    rec = loop.handle_goal(np.array([0.25, 0.0, 0.40]), FACING_XYZW, perceive=False, on_tick=on_tick)
    assert told == {"clear": False, "stopped": True, "after": None}
    assert rec.outcome == "stopped" and rec.executed_s < rec.trajectory_s
    stop = [e for e in sink_events if e.kind == "stop"]
    assert len(stop) == 1 and stop[0].data["reason"] == "told to" and len(stop[0].data["trajectory"]) > 1


def test_the_trajectory_points_are_packed_as_rospy_serializes_them():
    from hrieval.ros import ros_available

    if not ros_available():
        pytest.skip("rospy is not installed (docs/ros.md)")
    import io

    import rospy
    from std_msgs.msg import Header
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from hrieval.ros.node import packed_trajectory, points_bytes

    rng = np.random.default_rng(1)
    q, qd = rng.normal(size=(40, 6)), rng.normal(size=(40, 6))
    t = np.arange(40) * 0.008 + 0.05
    header = Header(seq=7, stamp=rospy.Time.from_sec(1797854748.5585833), frame_id="")
    names = [f"j{i}" for i in range(6)]
    points = [
        JointTrajectoryPoint(positions=list(a), velocities=list(b), time_from_start=rospy.Duration.from_sec(x))
        for a, b, x in zip(q.tolist(), qd.tolist(), t.tolist(), strict=True)
    ]
    ref, packed = io.BytesIO(), io.BytesIO()
    JointTrajectory(header=header, joint_names=names, points=points).serialize(ref)
    packed_trajectory(header, names, points_bytes(q, qd, t)).serialize(packed)
    assert packed.getvalue() == ref.getvalue()
    back = JointTrajectory()
    back.deserialize(packed.getvalue())
    assert np.allclose([p.positions for p in back.points], q) and back.points[3].time_from_start.to_sec() == 0.074
