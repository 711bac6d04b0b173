"""A ROS 1 cell for the tests of ``hrieval ros``: a real roscore on a free port, and one rospy node (this test
process) that is the robot driver, the depth camera and the body tracker.

- :class:`Roscore`: ``roscore -p PORT`` with its own ``ROS_MASTER_URI``, ``ROS_HOME`` and log directory;
  stopped by the PIDs of roscore, rosmaster and rosout.
- :class:`Cell`: follows ``trajectory_msgs/JointTrajectory`` commands as ros_control's joint trajectory
  controller does (a new message replaces the current one; it starts at its header stamp, 0 = now; linear interpolation
  between points, from the current position to the first) and publishes ``/joint_states`` at 125 Hz; renders
  depth frames of the simulated person and the robot at its current joint state with the synthetic Azure
  Kinect (16UC1, with CameraInfo and the camera pose on /tf_static); publishes the person's skeleton as the
  Azure Kinect driver's ``/body_tracking_data`` markers (``id = body * 100 + K4ABT joint``, depth camera frame).
  The person (E1) sways and reaches for the phone where the robot holds it, every 7 s.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np

from hrieval.ros import import_rospy

CAMERA_FRAME = "depth_camera_link"
BASE_FRAME = "base_link"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(x) for x in text.split()]


class Roscore:
    """A private ROS master: ``with Roscore(tmp) as core: core.env`` (ROS_MASTER_URI etc.)."""

    def __init__(self, home: Path) -> None:
        self.port = free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        home.mkdir(parents=True, exist_ok=True)
        self.env = {
            **os.environ,
            "ROS_MASTER_URI": self.uri,
            "ROS_IP": "127.0.0.1",
            "ROS_HOME": str(home),
            "ROS_LOG_DIR": str(home / "log"),
        }
        self.proc: subprocess.Popen | None = None
        self.pids: list[int] = []

    def __enter__(self) -> Roscore:
        self.proc = subprocess.Popen(
            ["roscore", "-p", str(self.port)],
            env=self.env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        import xmlrpc.client

        master = xmlrpc.client.ServerProxy(self.uri)
        deadline = time.monotonic() + 30.0
        while True:
            try:
                code, _, _ = master.getSystemState("/probe")
                nodes = [n for _, ns in master.getSystemState("/probe")[2][0] for n in ns]
                if code == 1 and "/rosout" in nodes:
                    break
            except (OSError, xmlrpc.client.Error, IndexError):
                pass
            if time.monotonic() > deadline or self.proc.poll() is not None:
                self.__exit__()
                raise RuntimeError("roscore did not come up within 30 s")
            time.sleep(0.1)
        self.pids = [self.proc.pid] + _children(self.proc.pid)
        for pid in list(self.pids[1:]):
            self.pids += _children(pid)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.proc is None:
            return
        pids = [self.proc.pid] + [p for p in self.pids if p != self.proc.pid]
        pids += [c for p in pids for c in _children(p) if c not in pids]
        for pid in reversed(pids):  # rosout and rosmaster first, then roscore
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGINT if pid == self.proc.pid else signal.SIGTERM)
        try:
            self.proc.wait(10.0)
        except subprocess.TimeoutExpired:
            for pid in pids:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            self.proc.wait(5.0)
        for pid in pids[1:]:  # reap nothing (not our children), but make sure they are gone
            deadline = time.monotonic() + 5.0
            while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
                time.sleep(0.05)
        self.proc = None


class Cell:
    """Driver, camera and body tracker of the tests, as one rospy node of this process."""

    def __init__(
        self,
        *,
        experiment: str = "E1",
        fps: float = 15.0,
        mode: str = "NFOV_2X2BINNED",
        joint_rate_hz: float = 125.0,
        command_topic: str = "/scaled_pos_joint_traj_controller/command",
    ) -> None:
        rospy = import_rospy()
        import tf2_ros
        from geometry_msgs.msg import TransformStamped
        from sensor_msgs.msg import CameraInfo, Image, JointState
        from trajectory_msgs.msg import JointTrajectory
        from visualization_msgs.msg import MarkerArray

        from hrieval.live.operator import SimulatedOperator
        from hrieval.live.session import planning_setup, ready_state
        from hrieval.perception.camera import CameraModel
        from hrieval.perception.render import SceneRenderer
        from hrieval.perception.sensor import SyntheticKinect
        from hrieval.ros.convert import quaternion_xyzw
        from hrieval.scene.experiments import get_experiment

        self.rospy = rospy
        model, spheres, checker, context = planning_setup()
        self.model, self.spheres = model, spheres
        self.joint_names = list(model.joint_names)
        exp = get_experiment(experiment)
        self.operator = SimulatedOperator(exp.posture, placement=exp.placement, seed=0)
        self.camera = CameraModel.azure_kinect(mode)
        renderer = SceneRenderer(self.camera, model=model, attached=spheres.attached)
        self.sensor = SyntheticKinect(renderer, noise=None)
        self.cam_T_world = np.linalg.inv(self.camera.world_T_cam)
        from hrieval.live.safety import SeparationMonitor

        self.monitor = SeparationMonitor(model, spheres)
        self.fps = fps
        self.joint_period_s = 1.0 / joint_rate_hz
        self._lock = threading.Lock()
        self.q = ready_state(context).copy()
        self._traj: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None  # (t0, times, Q, q_start)
        self.commands: list[tuple[float, object]] = []
        """(time.monotonic() received, JointTrajectory)."""
        self.frames: list[tuple[float, float]] = []
        """(time.monotonic() published, scene time rendered)."""
        self.camera_on = threading.Event()
        self.camera_on.set()
        self.body_on = threading.Event()
        self.body_on.set()
        self._stop = threading.Event()
        self.t0 = time.monotonic()
        self.operator.phone_goal = self.phone_position
        rospy.init_node("hrieval_test_cell", anonymous=True, disable_signals=True)
        self._pub_js = rospy.Publisher("/joint_states", JointState, queue_size=10, tcp_nodelay=True)
        self._pub_img = rospy.Publisher("/depth/image_raw", Image, queue_size=2, tcp_nodelay=True)
        self._pub_info = rospy.Publisher("/depth/camera_info", CameraInfo, queue_size=2)
        self._pub_body = rospy.Publisher("/body_tracking_data", MarkerArray, queue_size=2, tcp_nodelay=True)
        self._sub = rospy.Subscriber(command_topic, JointTrajectory, self._on_command, queue_size=10, tcp_nodelay=True)
        self._static = tf2_ros.StaticTransformBroadcaster()
        T = self.camera.world_T_cam
        tr = TransformStamped()
        tr.header.stamp = rospy.Time.now()
        tr.header.frame_id, tr.child_frame_id = BASE_FRAME, CAMERA_FRAME
        tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z = (
            float(v) for v in T[:3, 3]
        )
        qx, qy, qz, qw = quaternion_xyzw(T[:3, :3])
        tr.transform.rotation.x, tr.transform.rotation.y, tr.transform.rotation.z, tr.transform.rotation.w = (
            qx,
            qy,
            qz,
            qw,
        )
        self._static.sendTransform(tr)
        self._threads = [
            threading.Thread(target=self._joints_loop, name="cell-joints", daemon=True),
            threading.Thread(target=self._camera_loop, name="cell-camera", daemon=True),
        ]
        for th in self._threads:
            th.start()

    # -- time and state ---------------------------------------------------------------------------
    def scene_time(self) -> float:
        return time.monotonic() - self.t0

    def joints(self) -> np.ndarray:
        with self._lock:
            return self.q.copy()

    def tcp(self, q: np.ndarray) -> np.ndarray:
        return self.monitor.centres(np.asarray(q, float))[1]

    def phone_position(self) -> np.ndarray:
        return self.tcp(self.joints())

    def reachable_point(self, q: np.ndarray, lo: float = 0.5, hi: float = 0.95) -> tuple[int, np.ndarray] | None:
        """(sample index, point): the centre of the robot's collision sphere at a sample of trajectory ``q``
        (N, dof), between fractions ``lo`` and ``hi`` of it, that the person's right hand reaches deepest into
        (the extended arm ends a hand's radius beyond its tip). The hand put there (``operator.intrude``) is on
        the rest of the path. None when it would not reach 2 cm into any sphere there."""
        from hrieval.scene.person import FOREARM, HAND, RADIUS, UPPER_ARM

        shoulder = self.operator.points(self.scene_time())["shoulder_right"]
        reach = UPPER_ARM + FOREARM + HAND + RADIUS["hand"]
        best = None
        for k in range(int(lo * (len(q) - 1)), int(hi * (len(q) - 1)) + 1):
            centres = self.monitor.centres(np.asarray(q[k], float))[0]
            gap = np.linalg.norm(centres - shoulder, axis=1) - self.monitor.radius  # to the sphere's surface
            s = int(np.argmin(gap))
            if best is None or gap[s] < best[0]:
                best = (float(gap[s]), k, centres[s].copy())
        if best is None or best[0] > reach - 0.02:
            return None
        return best[1], best[2]

    def moving(self) -> bool:
        with self._lock:
            if self._traj is None:
                return False
            t0, times, _, _ = self._traj
            return time.monotonic() - t0 < times[-1]

    # -- driver -----------------------------------------------------------------------------------
    def _on_command(self, msg) -> None:
        now = time.monotonic()
        stamp = msg.header.stamp.to_sec()
        start = now - max(0.0, self.rospy.get_time() - stamp) if stamp > 0 else now  # stamp 0: start now
        idx = [list(msg.joint_names).index(n) for n in self.joint_names]
        times = np.array([p.time_from_start.to_sec() for p in msg.points])
        Q = np.array([[p.positions[i] for i in idx] for p in msg.points])
        with self._lock:
            self._traj = (start, times, Q, self.q.copy())
            self.commands.append((now, msg))

    def _advance(self, now: float) -> None:
        with self._lock:
            if self._traj is None:
                return
            t0, times, Q, q_start = self._traj
            t = now - t0
            if t >= times[-1]:
                self.q = Q[-1].copy()
            elif t < times[0]:
                w = t / times[0] if times[0] > 0 else 1.0
                self.q = q_start + w * (Q[0] - q_start)
            else:
                k = int(np.searchsorted(times, t, side="right")) - 1
                w = (t - times[k]) / max(times[k + 1] - times[k], 1e-9)
                self.q = Q[k] + w * (Q[k + 1] - Q[k])

    def _joints_loop(self) -> None:
        from sensor_msgs.msg import JointState

        rospy = self.rospy
        nxt = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            self._advance(now)
            msg = JointState()
            msg.header.stamp = rospy.Time.now()
            msg.name = self.joint_names
            msg.position = [float(x) for x in self.joints()]
            self._pub_js.publish(msg)
            nxt += self.joint_period_s
            time.sleep(max(0.0, nxt - time.monotonic()))

    # -- camera and body tracker --------------------------------------------------------------------
    def _camera_loop(self) -> None:
        from sensor_msgs.msg import CameraInfo, Image

        rospy = self.rospy
        k = 0
        nxt = time.monotonic()
        intr = self.camera.intrinsics
        while not self._stop.is_set():
            nxt += 1.0 / self.fps
            t = self.scene_time()
            q = self.joints()
            stamp = rospy.Time.now()  # the capture: the image shows the robot at q (a camera stamps its exposure)
            shapes = self.operator.shapes(t)
            if self.body_on.is_set():
                self._publish_body(self.operator.points(t))
            if self.camera_on.is_set():
                frame = self.sensor.encode(self.sensor.depth_m(k, q, shapes), t)
                img = np.ascontiguousarray(frame.image)
                msg = Image()
                msg.header.stamp, msg.header.frame_id, msg.header.seq = stamp, CAMERA_FRAME, k
                msg.height, msg.width = img.shape
                msg.encoding, msg.is_bigendian, msg.step = frame.encoding, 0, img.shape[1] * img.dtype.itemsize
                msg.data = img.tobytes()
                info = CameraInfo()
                info.header = msg.header
                info.height, info.width = img.shape
                info.K = [float(x) for x in intr.K.reshape(-1)]
                self._pub_info.publish(info)
                self._pub_img.publish(msg)
                with self._lock:
                    self.frames.append((time.monotonic(), t))
                k += 1
            time.sleep(max(0.0, nxt - time.monotonic()))

    def _publish_body(self, points: dict[str, np.ndarray]) -> None:
        from visualization_msgs.msg import Marker, MarkerArray

        from hrieval.ros.convert import BODY_ID_STRIDE, K4ABT_JOINTS

        rospy = self.rospy
        stamp = rospy.Time.now()
        out = MarkerArray()
        R, p = self.cam_T_world[:3, :3], self.cam_T_world[:3, 3]
        for name, joint in K4ABT_JOINTS.items():
            if name not in points:
                continue
            m = Marker()
            m.header.stamp, m.header.frame_id = stamp, CAMERA_FRAME
            m.id = 1 * BODY_ID_STRIDE + joint
            m.type, m.action = Marker.SPHERE, Marker.ADD
            m.lifetime = rospy.Duration(0.25)
            x, y, z = R @ points[name] + p
            m.pose.position.x, m.pose.position.y, m.pose.position.z = float(x), float(y), float(z)
            m.pose.orientation.w = 1.0
            out.markers.append(m)
        self._pub_body.publish(out)

    def close(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(5.0)
        self._sub.unregister()
