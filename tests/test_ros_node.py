"""``hrieval ros`` on a real roscore: a driver node following JointTrajectory commands at 125 Hz, depth frames
of the synthetic Azure Kinect, body-tracking markers of a person reaching for the phone (tests/_ros_cell.py).

The node runs as the ``hrieval ros`` command in its own process. The tests run in order on one session
(module fixture): plans are made from the topics and executed by the driver; the person stepping into a move
stops it (intrusion frame → stop command measured); silencing the camera holds the robot; everything is
stored. Each wait is bounded; every process started is stopped.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from hrieval.ros import ros_available

pytestmark = [
    pytest.mark.slow,
    # rospy (Debian's 1.15) leaves sockets of closed connections to the garbage collector.
    pytest.mark.filterwarnings("ignore::ResourceWarning"),
    pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning"),
    pytest.mark.skipif(
        not ros_available() or shutil.which("roscore") is None,
        reason="ROS 1 is not installed (apt-get install ros-core python3-rospy ...; see docs/ros.md)",
    ),
]

GOALS = ((0.25, 0.0, 0.40), (0.30, 0.15, 0.30))
"""Two goals for moves one after the other; the second ends within the person's reach (the intrusion)."""
FACING_XYZW = (0.0, 0.7071068, 0.0, 0.7071068)
MAX_FRAME_AGE_S = 0.4
"""The depth-age rule of these tests (default 0.2 s): the cell renders its frames in this process, and on a
loaded 2-core machine a frame now and then comes more than 200 ms after the last. For the same reason the
divergence rule allows 0.4 s for a trajectory to reach the driver (default 0.15 s)."""
INTRUSION_TO_STOP_BOUND_S = 1.0
"""Generous: the occupancy map marks a cell after a few frames (15 Hz here), on a loaded 2-core machine."""


def wait_until(cond, *, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = cond()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")


class Session:
    def __init__(self, tmp, core, cell, node):
        self.tmp, self.core, self.cell, self.node = tmp, core, cell, node
        self.db = tmp / "ros.db"
        self.plans: list[dict] = []
        self.safety: list[dict] = []
        self.warnings: list[str] = []
        self.marker_ns: dict[str, int] = {}
        self.lock = threading.Lock()

    def plans_where(self, **kv) -> list[dict]:
        with self.lock:
            return [p for p in self.plans if all(p.get(k) == v for k, v in kv.items())]

    def send_goal(self, xyz) -> None:
        from geometry_msgs.msg import PoseStamped

        msg = PoseStamped()
        msg.header.frame_id = "base_link"
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = xyz
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = FACING_XYZW
        self.goal_pub.publish(msg)

    def far_goal(self) -> tuple[float, float, float]:
        tcp = self.cell.phone_position()
        return max(GOALS, key=lambda g: float(np.linalg.norm(np.asarray(g) - tcp)))

    def goal_command(self, xyz, after: int, timeout_s: float = 60.0):
        """The first command after index ``after`` whose last point puts tool0 at ``xyz`` (the goal's move)."""

        def find():
            for k, (t, msg) in enumerate(list(self.cell.commands)[after:], start=after):
                q_end = np.array(msg.points[-1].positions)
                if len(msg.points) > 5 and np.linalg.norm(self.cell.tcp(q_end) - np.asarray(xyz)) < 0.01:
                    return k, t, msg
            return None

        return wait_until(find, timeout_s=timeout_s, what=f"the driver to receive the move to {xyz}")


def _start(tmp):
    sys.path.insert(0, os.path.dirname(__file__))
    from _ros_cell import Cell, Roscore

    core = Roscore(tmp / "ros_home").__enter__()
    for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME", "ROS_LOG_DIR"):
        os.environ[k] = core.env[k]
    cell = node = None
    try:
        cell = Cell()
        config = tmp / "ros.yaml"
        config.write_text(f"stop: {{max_depth_age_s: {MAX_FRAME_AGE_S}, max_body_gap_s: 1.0, divergence_lag_s: 0.4}}\n")
        with open(tmp / "node.log", "w") as out:
            node = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "hrieval.cli",
                    "ros",
                    "--db",
                    str(tmp / "ros.db"),
                    "--time-limit",
                    "0.5",
                    "--config",
                    str(config),
                ],  # fmt: skip
                env=dict(os.environ),
                stdout=out,
                stderr=subprocess.STDOUT,
            )
        s = Session(tmp, core, cell, node)
        from geometry_msgs.msg import PoseStamped
        from rosgraph_msgs.msg import Log
        from std_msgs.msg import String
        from visualization_msgs.msg import MarkerArray

        rospy = cell.rospy

        def on_plan(m):
            with s.lock:
                s.plans.append({**json.loads(m.data), "_received": time.monotonic()})

        def on_safety(m):
            with s.lock:
                s.safety.append({**json.loads(m.data), "_received": time.monotonic()})

        def on_markers(m):
            with s.lock:
                for mk in m.markers:
                    s.marker_ns[mk.ns] = max(s.marker_ns.get(mk.ns, 0), len(mk.points) or 1)

        def on_log(m):
            if m.name == "/hrieval" and m.level >= Log.WARN:
                with s.lock:
                    s.warnings.append(m.msg)

        s.subs = [
            rospy.Subscriber("/hrieval/plan_metrics", String, on_plan),
            rospy.Subscriber("/hrieval/safety_events", String, on_safety),
            rospy.Subscriber("/rosout_agg", Log, on_log),
            rospy.Subscriber("/hrieval/markers", MarkerArray, on_markers),
        ]
        s.goal_pub = rospy.Publisher("huro_move_robot_metric", PoseStamped, queue_size=5)
        return s
    except BaseException:
        _stop(core, cell, node)
        raise


def _stop(core, cell, node):
    try:
        if node is not None and node.poll() is None:
            node.send_signal(signal.SIGTERM)
            try:
                node.wait(30)
            except subprocess.TimeoutExpired:
                node.kill()
                node.wait(5)
        if cell is not None:
            cell.close()
    finally:
        core.__exit__()


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ros")
    s = _start(tmp)
    try:
        yield s
    finally:
        _stop(s.core, s.cell, s.node)


def test_plans_from_the_topics_are_executed_by_the_driver(session):
    s = session
    done = wait_until(lambda: s.plans_where(outcome="completed"), timeout_s=150, what="a completed plan")[0]
    # The plan's goal is where the driver took tool0 (it followed the JointTrajectory to its end).
    assert len(s.cell.commands) >= 1
    ends = [s.cell.tcp(np.array(m.points[-1].positions)) for _, m in list(s.cell.commands)]
    assert min(np.linalg.norm(e - np.asarray(done["goal_position_m"])) for e in ends) < 0.005
    last = s.cell.commands[0][1]  # the first move, whole
    assert list(last.joint_names)[0] == "shoulder_pan_joint" and len(last.points) > 5
    dt = np.diff([p.time_from_start.to_sec() for p in last.points])
    assert np.allclose(dt, 0.008, atol=1e-6)  # the UR's control period
    for key in ("planning_time_s", "length", "smoothness", "clearance_mean_m", "min_separation_measured_m"):
        assert key in done, key
    assert done["input"] == "depth" and done["experiment"] == "E1" and done["planner"] == "RRTConnect"
    # RViz: occupied cells (the person seen), the person's capsules, the tool path and the target.
    ns = wait_until(
        lambda: s.marker_ns.get("occupied", 0) > 50 and len(s.marker_ns) >= 4 and dict(s.marker_ns),
        timeout_s=20,
        what="the RViz markers",
    )
    assert set(ns) == {"occupied", "person", "tool_path", "target"} and ns["occupied"] > 50, ns


def test_the_person_stepping_into_the_path_stops_the_robot(session):
    s = session
    cell = s.cell
    wait_until(lambda: not cell.moving(), timeout_s=30, what="the robot to be still")
    goal = GOALS[1]  # towards the person: the hand reaches the rest of the move
    if s.far_goal() != goal:  # the robot is there already: away first
        before = len(cell.commands)
        s.send_goal(GOALS[0])
        s.goal_command(GOALS[0], before)
        wait_until(lambda: not cell.moving(), timeout_s=30, what="the robot to be still")
    before, stopped_before = len(cell.commands), len(s.plans_where(target="external", outcome="stopped"))
    s.send_goal(goal)
    k, _t_cmd, msg = s.goal_command(goal, before)
    q = np.array([p.positions for p in msg.points])
    got = cell.reachable_point(q)
    assert got is not None, "the person cannot reach the rest of the goal's path"
    into = got[1]
    t_intrude = cell.scene_time()
    cell.operator.intrude(t_intrude, into, duration_s=0.001)  # the hand is there from the next frame on
    try:
        frame = wait_until(
            lambda: next((f for f in list(cell.frames) if f[1] >= t_intrude), None), timeout_s=5, what="a frame"
        )
        q_goal = q

        def stop_along_path():
            # The first command after the goal's that starts at a sample of the goal's trajectory and has more
            # than one point: the loop's stop along the path (a hold of a stop rule has one; a new plan starts
            # where the robot is, between samples).
            for c in list(cell.commands)[k + 1 :]:
                first = np.array(c[1].points[0].positions)
                if len(c[1].points) > 1 and np.min(np.max(np.abs(q_goal - first), axis=1)) < 1e-6:
                    return c
            return None

        stop = wait_until(stop_along_path, timeout_s=10, what="the stop along the path")
        latency = stop[0] - frame[0]
        print(f"intrusion frame -> stop command: {latency * 1e3:.0f} ms")
        assert latency < INTRUSION_TO_STOP_BOUND_S
        stop_q = np.array([p.positions for p in stop[1].points])
        off_path = [float(np.min(np.max(np.abs(q - x), axis=1))) for x in stop_q]
        assert max(off_path) < 0.03, max(off_path)  # it stays on the goal's path
        assert np.allclose([p.velocities for p in stop[1].points][-1], 0.0, atol=1e-6)  # ends at rest
        assert np.linalg.norm(cell.tcp(stop_q[-1]) - np.asarray(goal)) > 0.02  # short of the goal
        rec = wait_until(
            lambda: s.plans_where(target="external", outcome="stopped")[stopped_before:], timeout_s=10, what="record"
        )
        assert rec[-1]["stops"] == 1 and rec[-1]["executed_s"] < rec[-1]["trajectory_s"]
        assert any(e["kind"] == "person_stop" for e in s.safety)
    finally:
        cell.operator.release(cell.scene_time())


def test_silencing_the_camera_stops_the_robot(session):
    s = session
    cell = s.cell
    wait_until(lambda: not cell.moving(), timeout_s=30, what="the robot to be still")
    time.sleep(1.5)  # the person's hand is back (released 0.8 s)
    goal = s.far_goal()
    before = len(cell.commands)
    s.send_goal(goal)
    k, _, _ = s.goal_command(goal, before)
    cell.camera_on.clear()
    try:
        t_last = cell.frames[-1][0]
        hold = wait_until(
            lambda: next((c for c in list(cell.commands)[k + 1 :] if len(c[1].points) == 1), None),
            timeout_s=5,
            what="the hold command",
        )
        assert hold[0] - t_last < MAX_FRAME_AGE_S + 0.5  # the frame-age rule, checked every control period
        q_hold = np.array(hold[1].points[0].positions)
        assert np.allclose(q_hold, cell.joints(), atol=0.02)  # hold where the robot is
        wait_until(
            lambda: [e for e in s.safety if e["kind"] == "stop" and "no depth frame" in e["reason"]],
            timeout_s=5,
            what="the safety event",
        )
        wait_until(lambda: any("safety stop" in w for w in s.warnings), timeout_s=5, what="the /rosout warning")
        n = len(cell.commands)
        time.sleep(1.0)
        assert len(cell.commands) == n  # nothing planned or commanded without fresh frames
    finally:
        cell.camera_on.set()
    wait_until(lambda: [e for e in s.safety if e["kind"] == "resume"], timeout_s=5, what="the resume event")


def test_every_plan_and_event_is_stored(session):
    from hrieval.live.storage import read_runs

    s = session
    s.node.send_signal(signal.SIGTERM)
    assert s.node.wait(60) == 0, (s.tmp / "node.log").read_text()[-2000:]
    runs = read_runs(s.db)
    assert len(runs) == 1
    run = runs[0]
    assert run.input == "depth" and run.experiment == "E1"
    assert run.plans == len(s.plans) and run.plans >= 3
    assert sum(r.target == "external" for r in run.records) >= 2
    events = [json.loads(n) for n in run.notes]
    kinds = [e["kind"] for e in events]
    assert "person_stop" in kinds and "stop" in kinds and "resume" in kinds
    assert any("no depth frame" in e["reason"] for e in events if e["kind"] == "stop")
    from hrieval.live.storage import read_events

    assert read_events(s.db, run.run_id) == events  # stored as they happened, the same as in the summary
