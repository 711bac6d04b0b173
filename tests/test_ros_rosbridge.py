"""``hrieval ros --rosbridge``: the node's loop through a rosbridge server (hrieval's own endpoint, the only one
here), a roslibpy test client playing the cell: frames, joint states and markers in, JointTrajectory and plans out."""

from __future__ import annotations

import base64
import json
import threading
import time

import numpy as np
import pytest

from _bridge_util import wait_until
from hrieval.live.messages import BODY_ID_STRIDE, K4ABT_JOINTS, quaternion_xyzw
from hrieval.server.app import serve

roslibpy = pytest.importorskip("roslibpy")

GOAL_XYZ = (0.25, 0.0, 0.40)
FACING_XYZW = (0.0, 0.7071068, 0.0, 0.7071068)


def _stamp(t):
    s = int(t)
    return {"secs": s, "nsecs": int((t - s) * 1e9)}


def test_the_loop_runs_through_a_rosbridge_server(tmp_path):
    from hrieval.live.operator import SimulatedOperator
    from hrieval.live.session import planning_setup, ready_state
    from hrieval.live.storage import read_runs
    from hrieval.perception.camera import CameraModel
    from hrieval.perception.render import SceneRenderer
    from hrieval.perception.sensor import SyntheticKinect
    from hrieval.ros.config import RosConfig, StopRules
    from hrieval.ros.rosbridge_client import RosbridgeNode
    from hrieval.scene.experiments import get_experiment

    model, spheres, _c, context = planning_setup()
    q = ready_state(context)
    exp = get_experiment("E1")
    op = SimulatedOperator(exp.posture, placement=exp.placement, seed=0)
    camera = CameraModel.azure_kinect("NFOV_2X2BINNED")
    sensor = SyntheticKinect(SceneRenderer(camera, model=model, attached=spheres.attached), noise=None)
    cam_T_world = np.linalg.inv(camera.world_T_cam)
    db = tmp_path / "rb.db"
    stop = threading.Event()
    with serve(host="127.0.0.1", port=0, db_path=tmp_path / "srv.db", report_dir=tmp_path / "rep") as server:
        cell = roslibpy.Ros(host="127.0.0.1", port=server.port)
        cell.run(timeout=10)
        commands, plans = [], []
        pubs = {
            k: roslibpy.Topic(cell, t, typ)
            for k, t, typ in (
                ("tf", "/tf_static", "tf2_msgs/TFMessage"),
                ("info", "/depth/camera_info", "sensor_msgs/CameraInfo"),
                ("depth", "/depth/image_raw", "sensor_msgs/Image"),
                ("js", "/joint_states", "sensor_msgs/JointState"),
                ("body", "/body_tracking_data", "visualization_msgs/MarkerArray"),
                ("goal", "huro_move_robot_metric", "geometry_msgs/PoseStamped"),
                ("gp", "/hrieval/goal_planner", "std_msgs/String"),
            )
        }
        for p in pubs.values():
            p.advertise()
        roslibpy.Topic(cell, "/scaled_pos_joint_traj_controller/command", "trajectory_msgs/JointTrajectory").subscribe(
            commands.append
        )
        roslibpy.Topic(cell, "/hrieval/plan_metrics", "std_msgs/String").subscribe(
            lambda m: plans.append(json.loads(m["data"]))
        )
        T = camera.world_T_cam
        x, y, z, w = quaternion_xyzw(T[:3, :3])
        tf_msg = {
            "transforms": [
                {
                    "header": {"stamp": _stamp(time.time()), "frame_id": "base_link"},
                    "child_frame_id": "depth_camera_link",
                    "transform": {
                        "translation": dict(zip("xyz", map(float, T[:3, 3]), strict=True)),
                        "rotation": {"x": x, "y": y, "z": z, "w": w},
                    },
                }
            ]
        }

        def cell_loop():
            k = 0
            t0 = time.time()
            while not stop.is_set():
                now = time.time()
                t = now - t0
                if k % 10 == 0:
                    pubs["tf"].publish(roslibpy.Message(tf_msg))
                pubs["js"].publish(
                    roslibpy.Message(
                        {
                            "header": {"stamp": _stamp(now), "frame_id": ""},
                            "name": list(model.joint_names),
                            "position": [float(v) for v in q],
                            "velocity": [],
                            "effort": [],
                        }
                    )
                )
                pts = op.points(t)
                markers = []
                for name, j in K4ABT_JOINTS.items():
                    px, py, pz = cam_T_world[:3, :3] @ pts[name] + cam_T_world[:3, 3]
                    markers.append(
                        {
                            "header": {"stamp": _stamp(now), "frame_id": "depth_camera_link"},
                            "id": BODY_ID_STRIDE + j,
                            "type": 2,
                            "action": 0,
                            "pose": {
                                "position": {"x": px, "y": py, "z": pz},
                                "orientation": {"x": 0, "y": 0, "z": 0, "w": 1},
                            },
                        }
                    )
                pubs["body"].publish(roslibpy.Message({"markers": markers}))
                frame = sensor.encode(sensor.depth_m(k, q, op.shapes(t)), t)
                img = np.ascontiguousarray(frame.image)
                h, wd = img.shape
                hdr = {"stamp": _stamp(now), "frame_id": "depth_camera_link"}
                pubs["info"].publish(
                    roslibpy.Message(
                        {
                            "header": hdr,
                            "height": h,
                            "width": wd,
                            "K": [float(v) for v in camera.intrinsics.K.reshape(-1)],
                        }
                    )
                )
                pubs["depth"].publish(
                    roslibpy.Message(
                        {
                            "header": hdr,
                            "height": h,
                            "width": wd,
                            "encoding": frame.encoding,
                            "is_bigendian": 0,
                            "step": wd * img.dtype.itemsize,
                            "data": base64.b64encode(img.tobytes()).decode(),
                        }
                    )
                )
                k += 1
                time.sleep(max(0.0, 0.1 - (time.time() - now)))

        th = threading.Thread(target=cell_loop, daemon=True)
        th.start()
        rules = StopRules(max_depth_age_s=2.0, max_joint_age_s=2.0, max_body_gap_s=2.0, max_divergence_rad=10.0)
        node = RosbridgeNode(
            f"ws://127.0.0.1:{server.port}",
            experiment="E1",
            planner="RRTConnect",
            config=RosConfig(stop=rules, wait_for_app=True),
            db_path=str(db),
            time_limit_s=0.5,
        )
        try:
            node.start(timeout_s=30)
            time.sleep(1.0)
            pubs["gp"].publish(roslibpy.Message({"data": "PRM"}))
            qx, qy, qz, qw = FACING_XYZW
            pubs["goal"].publish(
                roslibpy.Message(
                    {
                        "header": {"frame_id": "base_link", "stamp": _stamp(time.time())},
                        "pose": {
                            "position": dict(zip("xyz", GOAL_XYZ, strict=True)),
                            "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
                        },
                    }
                )
            )
            wait_until(lambda: plans and commands, timeout_s=60, what="a plan and its JointTrajectory")
        finally:
            node.close()
            stop.set()
            th.join(5)
            cell.close()
    assert node.error is None, node.error
    plan = plans[0]
    assert plan["target"] == "external" and plan["planner"] == "PRM" and plan["status"] == "EXACT", plan
    traj = commands[0]
    assert traj["joint_names"] == list(model.joint_names) and len(traj["points"]) > 10
    assert np.allclose(traj["points"][-1]["positions"], plan_path_end(db), atol=1e-6)
    (run,) = read_runs(db)
    assert run.run_id.startswith("rosbridge-E1-RRTConnect-depth") and run.plans >= 1


def plan_path_end(db):
    from hrieval.live.storage import read_runs

    (run,) = read_runs(db)
    return run.records[0].path[-1]


@pytest.mark.parametrize(
    "url, expected",
    [
        ("http://cell:9090", "is not a WebSocket URL; accepted: ws://HOST:PORT"),
        ("cell:9090", "is not a WebSocket URL"),
    ],
)
def test_a_bad_rosbridge_url_is_one_line_error(url, expected, tmp_path):
    import subprocess
    import sys

    db = tmp_path / "x.db"
    proc = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "ros", "--rosbridge", url, "--db", str(db)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], proc.stderr
    assert not db.exists()
