"""``hrieval live --bag``: the live loop on a recorded session (ROS 1 bag written here with rosbags)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rosbags")

from hrieval.cli import main  # noqa: E402
from hrieval.live.messages import BODY_ID_STRIDE, K4ABT_JOINTS, quaternion_xyzw  # noqa: E402

BASE, CAMERA = "base_link", "depth_camera_link"
SECONDS, FPS = 4.0, 15.0
GOAL_AT_S = 2.0
GOAL_XYZ = (0.22, 0.12, 0.40)


def _write_bag(path, *, with_body: bool = True, joints_type: str = "sensor_msgs/msg/JointState") -> dict:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from hrieval.live.operator import SimulatedOperator
    from hrieval.live.session import planning_setup, ready_state
    from hrieval.perception.camera import CameraModel
    from hrieval.perception.render import SceneRenderer
    from hrieval.perception.sensor import SyntheticKinect
    from hrieval.scene.experiments import FACING_PERSON_XYZW, get_experiment

    ts = get_typestore(Stores.ROS1_NOETIC)
    TF = "tf2_msgs/msg/TFMessage"
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF))
    T_ = ts.types
    model, spheres, _checker, context = planning_setup()
    q = ready_state(context)
    exp = get_experiment("E1")
    operator = SimulatedOperator(exp.posture, placement=exp.placement, seed=0)
    camera = CameraModel.azure_kinect("NFOV_2X2BINNED")
    sensor = SyntheticKinect(SceneRenderer(camera, model=model, attached=spheres.attached), noise=None)
    cam_T_world = np.linalg.inv(camera.world_T_cam)
    t0 = 1_700_000_000.0

    def stamp(t):
        sec = int(np.floor(t0 + t))
        return T_["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t0 + t - sec) * 1e9)))

    def header(t, frame, seq=0):
        return T_["std_msgs/msg/Header"](seq=seq, stamp=stamp(t), frame_id=frame)

    def vec(x, y, z):
        return T_["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def point(x, y, z):
        return T_["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))

    def quat(x, y, z, w):
        return T_["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w))

    frames = 0
    with Writer(path) as w:
        conns = {}

        def put(topic, msgtype, msg, t):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], int(round((t0 + t) * 1e9)), ts.serialize_ros1(msg, msgtype))

        Tw = camera.world_T_cam
        tr = T_["geometry_msgs/msg/TransformStamped"](
            header=header(0.0, BASE),
            child_frame_id=CAMERA,
            transform=T_["geometry_msgs/msg/Transform"](
                translation=vec(*Tw[:3, 3]), rotation=quat(*quaternion_xyzw(Tw[:3, :3]))
            ),
        )
        put("/tf_static", TF, T_[TF](transforms=[tr]), 0.0)
        intr = camera.intrinsics
        roi = T_["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        for k in range(int(SECONDS * FPS)):
            t = k / FPS
            if joints_type == "sensor_msgs/msg/JointState":
                js = T_[joints_type](
                    header=header(t, "", k),
                    name=list(model.joint_names),
                    position=np.asarray(q, dtype=np.float64),
                    velocity=np.zeros(0),
                    effort=np.zeros(0),
                )
            else:
                js = T_[joints_type](data=True)
            put("/joint_states", joints_type, js, t)
            if with_body:
                pts = operator.points(t)
                markers = []
                for name, joint in K4ABT_JOINTS.items():
                    x, y, z = cam_T_world[:3, :3] @ pts[name] + cam_T_world[:3, 3]
                    markers.append(
                        T_["visualization_msgs/msg/Marker"](
                            header=header(t, CAMERA),
                            ns="",
                            id=1 * BODY_ID_STRIDE + joint,
                            type=2,
                            action=0,
                            pose=T_["geometry_msgs/msg/Pose"](position=point(x, y, z), orientation=quat(0, 0, 0, 1)),
                            scale=vec(0.05, 0.05, 0.05),
                            color=T_["std_msgs/msg/ColorRGBA"](r=1.0, g=0.0, b=0.0, a=1.0),
                            lifetime=T_["builtin_interfaces/msg/Duration"](sec=0, nanosec=250_000_000),
                            frame_locked=False,
                            points=[],
                            colors=[],
                            text="",
                            mesh_resource="",
                            mesh_use_embedded_materials=False,
                        )
                    )
                put(
                    "/body_tracking_data",
                    "visualization_msgs/msg/MarkerArray",
                    T_["visualization_msgs/msg/MarkerArray"](markers=markers),
                    t,
                )
            frame = sensor.encode(sensor.depth_m(k, q, operator.shapes(t)), t)
            img = np.ascontiguousarray(frame.image)
            h, wd = img.shape
            put(
                "/depth/image_raw",
                "sensor_msgs/msg/Image",
                T_["sensor_msgs/msg/Image"](
                    header=header(t, CAMERA, k),
                    height=h,
                    width=wd,
                    encoding=frame.encoding,
                    is_bigendian=0,
                    step=wd * img.dtype.itemsize,
                    data=img.view(np.uint8).reshape(-1),
                ),
                t,
            )
            P = np.zeros(12)
            put(
                "/depth/camera_info",
                "sensor_msgs/msg/CameraInfo",
                T_["sensor_msgs/msg/CameraInfo"](
                    header=header(t, CAMERA, k),
                    height=h,
                    width=wd,
                    distortion_model="plumb_bob",
                    D=np.zeros(5),
                    K=intr.K.reshape(-1).astype(np.float64),
                    R=np.eye(3).reshape(-1),
                    P=P,
                    binning_x=0,
                    binning_y=0,
                    roi=roi,
                ),
                t,
            )
            frames += 1
            if abs(t - GOAL_AT_S) < 0.5 / FPS:
                goal = T_["geometry_msgs/msg/PoseStamped"](
                    header=header(t, BASE, 1),
                    pose=T_["geometry_msgs/msg/Pose"](position=point(*GOAL_XYZ), orientation=quat(*FACING_PERSON_XYZW)),
                )
                put("huro_move_robot_metric", "geometry_msgs/msg/PoseStamped", goal, t)
    return {"frames": frames}


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    d = tmp_path_factory.mktemp("bag")
    path = d / "session.bag"
    info = _write_bag(path)
    return path, info


def test_a_recorded_session_is_replayed_planned_and_stored(session, tmp_path, capsys):
    from hrieval.live.storage import read_runs

    path, info = session
    db = tmp_path / "replay.db"
    rc = main(["live", "--bag", str(path), "--db", str(db), "--iterations", "20", "--quiet", "-p", "RRTConnect"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert f"{info['frames']} frames, 1 goals replayed" in out
    (run,) = read_runs(db)
    assert run.run_id.startswith("bag-E1-RRTConnect-depth")
    assert run.input == "depth" and run.planner == "RRTConnect"
    assert run.plans >= 2 and run.solved == run.plans and run.completed == run.plans
    assert all(r.planner == "RRTConnect" for r in run.records)
    (goal,) = [r for r in run.records if r.target == "external"]
    assert np.allclose(goal.goal_position, GOAL_XYZ)
    # the recorded robot is filtered at its recorded joint state, not taken for an obstacle once the replay's
    # simulated robot has moved away from it
    assert goal.status == "EXACT" and goal.outcome == "completed", goal.reason
    assert goal.scene_time_s >= GOAL_AT_S - 0.1
    own = [r for r in run.records if r.target != "external"]
    assert own and own[0].status == "EXACT"
    assert run.frames_received == info["frames"]
    assert run.scene_updates > 0


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "live", *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize(
    "kind, expected",
    [
        ("missing", "does not exist"),
        ("garbage", "not a readable ROS 1 bag"),
        ("no_body", "/body_tracking_data (visualization_msgs/msg/MarkerArray)"),
        ("wrong_type", "/joint_states is std_msgs/msg/Bool; accepted: sensor_msgs/msg/JointState"),
    ],
)
def test_bad_bags_are_one_line_errors(kind, expected, tmp_path):
    path = tmp_path / "bad.bag"
    if kind == "garbage":
        path.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 8)
    elif kind == "no_body":
        _write_short(path, with_body=False)
    elif kind == "wrong_type":
        _write_short(path, joints_type="std_msgs/msg/Bool")
    db = tmp_path / "r.db"
    proc = _cli("--bag", str(path), "--db", str(db))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hrieval: error: "), proc.stderr
    assert expected in lines[0]
    assert not db.exists()


def _write_short(path, **kw):
    global SECONDS
    old, SECONDS = SECONDS, 0.2
    try:
        _write_bag(path, **kw)
    finally:
        SECONDS = old


def test_bag_with_ground_truth_input_is_refused(tmp_path):
    proc = _cli("--bag", str(tmp_path / "x.bag"), "--input", "ground_truth")
    assert proc.returncode == 2
    assert "--input depth or pointcloud" in proc.stderr
