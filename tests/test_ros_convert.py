"""The ROS node's parts that need no ROS: message conversion, the body-tracking id convention, settings and
remaps, the stop rules (message objects are plain namespaces with the fields of their ROS types)."""

from __future__ import annotations

import os
import subprocess
import sys
from types import SimpleNamespace as Msg

import numpy as np
import pytest

from hrieval.errors import HrievalError, PerceptionError
from hrieval.ros.config import DEFAULT_TOPICS, StopRules, load_config, remap
from hrieval.ros.convert import (
    K4ABT_JOINTS,
    depth_frame,
    quaternion_xyzw,
    to_world,
    tracked_bodies,
    transform_matrix,
)
from hrieval.ros.sources import TopicDriver, TopicScene, TrackedPerson, Watchdog


def _header(frame="depth_camera_link", t=12.5):
    return Msg(frame_id=frame, stamp=Msg(secs=int(t), nsecs=int(round((t % 1) * 1e9))))


def _marker(mid, xyz, action=0):
    return Msg(id=mid, action=action, header=_header(), pose=Msg(position=Msg(x=xyz[0], y=xyz[1], z=xyz[2])))


def test_body_tracking_markers_follow_the_azure_kinect_driver_id_convention():
    # id = body_id * 100 + K4ABT joint index (k4a_ros_device.cpp, getBodyMarker)
    markers = [_marker(3 * 100 + j, (j, 0.0, 1.0)) for j in range(32)]
    markers += [_marker(7 * 100 + 26, (0.0, 0.5, 2.0)), _marker(7 * 100 + 16, (9.0, 9.0, 9.0), action=2)]
    bodies = tracked_bodies(Msg(markers=markers))
    assert [b.body_id for b in bodies] == [3, 7]
    b3, b7 = bodies
    assert b3.complete() and not b7.complete()
    assert np.allclose(b3.points["head"], (26, 0, 1)) and np.allclose(b3.points["hand_tip_right"], (16, 0, 1))
    assert np.allclose(b3.points["pelvis"], (0, 0, 1)) and np.allclose(b3.points["neck"], (3, 0, 1))
    assert set(b7.points) == {"head"}  # the DELETE marker is ignored
    assert b3.frame_id == "depth_camera_link" and b3.stamp_s == pytest.approx(12.5)
    T = np.eye(4)
    T[:3, 3] = (1.0, 2.0, 3.0)
    assert np.allclose(to_world(b3, T)["head"], (27, 2, 4))
    assert len(K4ABT_JOINTS) == 17 and K4ABT_JOINTS["hand_tip_left"] == 9


def test_depth_images_16uc1_with_row_padding_big_endian_and_32fc1():
    img = np.arange(12, dtype=np.uint16).reshape(3, 4) * 100
    padded = np.zeros((3, 5), dtype=">u2")
    padded[:, :4] = img
    msg = Msg(encoding="16UC1", is_bigendian=1, width=4, height=3, step=10, data=padded.tobytes(), header=_header())
    f = depth_frame(msg, np.eye(4))
    assert f.image.dtype == np.uint16 and np.array_equal(f.image, img) and f.stamp_s == pytest.approx(12.5)
    m = np.array([[0.5, np.nan], [1.25, 2.0]], dtype="<f4")
    msg = Msg(encoding="32FC1", is_bigendian=0, width=2, height=2, step=8, data=m.tobytes(), header=_header())
    assert np.array_equal(depth_frame(msg, None).image, m, equal_nan=True)
    with pytest.raises(PerceptionError, match="accepted: 16UC1, 32FC1"):
        depth_frame(Msg(**{**msg.__dict__, "encoding": "mono8"}), None)
    with pytest.raises(PerceptionError, match="do not fit"):
        depth_frame(Msg(**{**msg.__dict__, "data": m.tobytes()[:10]}), None)


def test_transform_and_quaternion_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        T = transform_matrix(Msg(x=1, y=2, z=3), Msg(x=q[0], y=q[1], z=q[2], w=q[3]))
        assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3)) and np.isclose(np.linalg.det(T[:3, :3]), 1.0)
        back = np.array(quaternion_xyzw(T[:3, :3]))
        assert np.allclose(back, q) or np.allclose(back, -q)
    with pytest.raises(PerceptionError):
        transform_matrix(Msg(x=0, y=0, z=0), Msg(x=0, y=0, z=0, w=0))


def test_topics_are_remapped_by_key_or_default_name_and_read_from_yaml(tmp_path):
    cfg = load_config(remaps=("depth:=/k4a/depth/image_raw", "/joint_states:=/ur/joint_states"))
    assert cfg.topics["depth"] == "/k4a/depth/image_raw" and cfg.topics["joint_states"] == "/ur/joint_states"
    assert cfg.topics["command"] == DEFAULT_TOPICS["command"]
    with pytest.raises(HrievalError, match="not KEY:=/name"):
        remap(cfg, ["depth=/x"])
    with pytest.raises(HrievalError, match="not a topic key"):
        remap(cfg, ["/nope:=/x"])
    path = tmp_path / "ros.yaml"
    path.write_text("input: pointcloud\ntopics: {points: /k4a/points2}\nstop: {max_depth_age_s: 0.3}\n")
    cfg = load_config(path, remaps=("points:=/cam/points",))
    assert cfg.input == "pointcloud" and cfg.topics["points"] == "/cam/points"  # the command line wins
    assert cfg.stop == StopRules(max_depth_age_s=0.3)
    path.write_text("stop_rules: {}\n")
    with pytest.raises(HrievalError, match="unknown key"):
        load_config(path)
    with pytest.raises(HrievalError, match="accepted: depth, pointcloud, body"):
        load_config(input="stereo")


def test_a_bad_remap_on_the_command_line_exits_2_with_one_line():
    r = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "ros", "--topic", "depth"], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "KEY:=/name" in r.stderr


def test_the_stop_rules_name_what_is_stale_or_diverging(monkeypatch):
    rules = StopRules()
    person, driver = TrackedPerson(), TopicDriver(("a", "b"))
    scene = TopicScene.__new__(TopicScene)  # only its arrival time matters here
    scene.last_wall = -np.inf
    dog = Watchdog(rules, scene, person, driver)
    assert "no /joint_states for ever" in dog.check()
    driver.put(["b", "a"], [2.0, 1.0])  # by name, in the robot's order
    assert np.allclose(driver.state().q, (1.0, 2.0))
    driver.put(["a"], [0.0])  # a joint missing: rejected
    assert driver.rejected == 1
    assert "no depth frame" in dog.check()
    scene.last_wall = driver.last_wall
    assert "no tracked body" in dog.check()
    person.put({"head": np.zeros(3)}, body_id=1, complete=False)
    now = max(driver.last_wall, person.last_wall)
    scene.last_wall = now
    assert dog.check(now) is None
    assert "no /joint_states for 250 ms (limit 200 ms)" in dog.check(now + 0.25)  # joint states first
    lax = StopRules(max_joint_age_s=1.0, max_body_gap_s=1.0)
    assert "no depth frame for 250 ms (limit 200 ms)" in Watchdog(lax, scene, person, driver).check(now + 0.25)
    # Divergence: the measured state against the sample commanded for the measurement's time (its stamp).
    clock = [100.0]
    drv = TopicDriver(("a", "b"), period_s=0.01, clock=lambda: clock[0])
    drv.last_wall = driver.last_wall
    dog = Watchdog(rules, scene, person, drv)
    for k in range(10):  # joint a moves at 10 rad/s: 0.1 rad per period
        drv.command(np.array((0.1 * k, 2.0)), np.zeros(2), 0.0)  # due at 100.01 + 0.01 k
        clock[0] += 0.01
    drv.put(["a", "b"], [0.3, 2.0], stamp_s=100.041)  # late by 50 ms, but where the trajectory was then
    assert drv.divergence() == pytest.approx(0.0, abs=1e-9) and dog.check(now) is None
    drv.put(["a", "b"], [0.3, 2.0], stamp_s=100.081)  # the robot stalled: 0.4 rad behind
    assert "diverge from the commanded trajectory by 0.400 rad" in dog.check(now)
    drv.put(["a", "b"], [5.0, 2.0], stamp_s=99.0)  # older than every command: nothing to compare with
    assert drv.divergence() == 0.0
    drv.put(["a", "b"], [5.0, 2.0], stamp_s=100.5)  # newer than the last command (the loop was busy)
    assert drv.divergence() == 0.0
    drv.put(["a", "b"], [0.3, 2.0], stamp_s=100.081)
    driver = drv
    driver.stop(1.0)
    assert dog.check(now) is None
    assert Watchdog(lax, scene, person, driver, needs_frames=False).check(now + 0.25) is None


def test_without_rospy_the_command_exits_2_saying_what_to_install(tmp_path):
    db = str(tmp_path / "x.db")
    code = (
        "import hrieval.ros as r; r.DEBIAN_DIST_PACKAGES = '/nonexistent'; "
        f"from hrieval.cli import main; raise SystemExit(main(['ros', '--db', {db!r}]))"
    )
    env = {k: v for k, v in os.environ.items() if k != "HRIEVAL_ROS_PYTHONPATH"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "apt-get install ros-core python3-rospy" in r.stderr
    assert not (tmp_path / "x.db").exists()  # nothing stored
