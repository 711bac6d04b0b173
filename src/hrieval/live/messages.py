"""ROS messages ↔ hrieval's data, pure NumPy, without rospy: shared by the ROS node (:mod:`hrieval.ros`) and the
bag replay (:mod:`hrieval.live.replay`) (messages are read by attribute, so any message object with
the fields of its ROS type works: rospy's, a bag reader's).

- depth ``sensor_msgs/Image`` (16UC1 mm, 32FC1 m) → :class:`~hrieval.perception.frames.DepthFrame`;
  ``sensor_msgs/PointCloud2`` (float32 x, y, z; organised or not) → :class:`~hrieval.perception.frames.CloudFrame`;
- ``geometry_msgs/Transform`` → (4, 4) matrix;
- a ``std_msgs/String`` carrying a JSON object of known keys → a dict (:func:`string_json_object`);
- the Azure Kinect ROS driver's ``/body_tracking_data`` (``visualization_msgs/MarkerArray``) → the skeleton
  points of :func:`hrieval.scene.person.skeleton`'s names. The driver (``src/k4a_ros_device.cpp``,
  ``getBodyMarker``) publishes one SPHERE marker per joint and tracked body, ``id = body.id * 100 + joint``
  with ``joint`` the K4ABT joint index (``k4abt_joint_id_t``), in the depth camera's frame
  (``depth_camera_link``), in metres, lifetime 0.25 s.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrieval.errors import PerceptionError
from hrieval.perception.frames import DEPTH_ENCODINGS, CloudFrame, DepthFrame

#: Marker id stride of the Azure Kinect ROS driver: ``id = body_id * BODY_ID_STRIDE + joint index``.
BODY_ID_STRIDE = 100
#: K4ABT joint indices (Azure Kinect Body Tracking SDK, ``k4abt_joint_id_t``) of the skeleton points the
#: person model uses (:func:`hrieval.scene.person.body_shapes`). K4ABT's left/right are the person's own.
K4ABT_JOINTS: dict[str, int] = {
    "pelvis": 0,
    "neck": 3,
    "shoulder_left": 5,
    "elbow_left": 6,
    "wrist_left": 7,
    "hand_tip_left": 9,
    "shoulder_right": 12,
    "elbow_right": 13,
    "wrist_right": 14,
    "hand_tip_right": 16,
    "hip_left": 18,
    "knee_left": 19,
    "ankle_left": 20,
    "hip_right": 22,
    "knee_right": 23,
    "ankle_right": 24,
    "head": 26,
}
K4ABT_JOINT_COUNT = 32
MARKER_ADD = 0


def string_data(data: object) -> str:
    """A ``std_msgs/String`` message's ``data``. Raises ValueError when it is not a string."""
    if not isinstance(data, str):
        raise ValueError(f"data must be a string (std_msgs/String); got {type(data).__name__}")
    return data


def string_json_object(text: str, keys: tuple[str, ...], shape: str) -> dict[str, Any]:
    """The JSON object ``text`` holds, with no key outside ``keys`` (all optional). Raises ValueError: not JSON,
    not an object (the message shows ``shape``, the object expected), or an unknown key (the accepted ones
    listed)."""
    try:
        spec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not JSON: {exc}") from None
    if not isinstance(spec, dict):
        raise ValueError(f"JSON must be an object {shape}")
    unknown = sorted(set(spec) - set(keys))
    if unknown:
        raise ValueError(f"unknown key(s) {', '.join(unknown)}; accepted: {', '.join(keys)}")
    return spec


def stamp_s(header) -> float:
    """Seconds of a ROS 1 header's stamp (rospy: ``secs``/``nsecs``; ROS 2 style: ``sec``/``nanosec``)."""
    st = header.stamp
    if hasattr(st, "secs"):
        return float(st.secs) + 1e-9 * float(st.nsecs)
    return float(st.sec) + 1e-9 * float(st.nanosec)


def _bytes(data) -> np.ndarray:
    if isinstance(data, (bytes, bytearray, memoryview)):
        return np.frombuffer(data, dtype=np.uint8)
    return np.asarray(data, dtype=np.uint8)


def depth_frame(msg, world_T_sensor: np.ndarray | None) -> DepthFrame:
    """The depth image of a ``sensor_msgs/Image``; raises PerceptionError for another encoding or a short buffer."""
    enc = msg.encoding
    if enc not in DEPTH_ENCODINGS:
        raise PerceptionError(f"depth image has encoding {enc!r}; accepted: {', '.join(DEPTH_ENCODINGS)}")
    base = DEPTH_ENCODINGS[enc][0]
    dtype = base.newbyteorder(">" if msg.is_bigendian else "<")
    row = int(msg.width) * dtype.itemsize
    data = _bytes(msg.data)
    if int(msg.step) < row or data.size < int(msg.step) * int(msg.height):
        raise PerceptionError(
            f"depth image {msg.width}x{msg.height} {enc}: step {msg.step} / {data.size} bytes do not fit"
        )
    img = data[: int(msg.step) * int(msg.height)].reshape(int(msg.height), int(msg.step))[:, :row]
    img = np.ascontiguousarray(img).view(dtype).astype(base, copy=False)
    return DepthFrame(img, enc, stamp_s(msg.header), world_T_sensor)


def cloud_frame(msg, world_T_sensor: np.ndarray | None) -> CloudFrame:
    """The cloud of a ``sensor_msgs/PointCloud2`` (float32 x, y, z at any offsets; the pipeline checks them)."""
    fields = tuple((f.name, int(f.offset), int(f.datatype)) for f in msg.fields)
    return CloudFrame(
        _bytes(msg.data).copy(),
        fields=fields,
        point_step=int(msg.point_step),
        height=int(msg.height),
        width=int(msg.width),
        is_bigendian=bool(msg.is_bigendian),
        stamp_s=stamp_s(msg.header),
        world_T_sensor=world_T_sensor,
    )


def transform_matrix(translation, rotation) -> np.ndarray:
    """(4, 4) float64 of a ``geometry_msgs/Transform``'s translation (x, y, z) and rotation (x, y, z, w)."""
    x, y, z, w = (float(rotation.x), float(rotation.y), float(rotation.z), float(rotation.w))
    n = np.sqrt(x * x + y * y + z * z + w * w)
    if not n > 1e-9:
        raise PerceptionError("transform has a zero rotation quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = [float(translation.x), float(translation.y), float(translation.z)]
    return T


def quaternion_xyzw(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = ((R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s)
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (R[j, i] + R[i, j]) / s
        v[k] = (R[k, i] + R[i, k]) / s
        q = (v[0], v[1], v[2], (R[k, j] - R[j, k]) / s)
    unit = np.asarray(q, dtype=float)
    unit /= np.linalg.norm(unit)
    return float(unit[0]), float(unit[1]), float(unit[2]), float(unit[3])


@dataclass(frozen=True)
class TrackedBody:
    """One body of a body-tracking message, in the markers' frame."""

    body_id: int
    frame_id: str
    stamp_s: float
    points: dict[str, np.ndarray]
    """Skeleton point name (:data:`K4ABT_JOINTS`) → (3,) float64 position, metres, in ``frame_id``."""

    def complete(self) -> bool:
        """All the points of the person model are there."""
        return all(name in self.points for name in K4ABT_JOINTS)


def tracked_bodies(markers) -> list[TrackedBody]:
    """The bodies of a ``visualization_msgs/MarkerArray`` from the Azure Kinect driver, by body id."""
    index = {j: name for name, j in K4ABT_JOINTS.items()}
    bodies: dict[int, dict] = {}
    for m in markers.markers:
        if int(getattr(m, "action", MARKER_ADD)) != MARKER_ADD:
            continue
        body, joint = divmod(int(m.id), BODY_ID_STRIDE)
        name = index.get(joint)
        if name is None or joint >= K4ABT_JOINT_COUNT:
            continue
        p = m.pose.position
        xyz = np.array([float(p.x), float(p.y), float(p.z)])
        if not np.isfinite(xyz).all():
            continue
        b = bodies.setdefault(body, {"frame": m.header.frame_id, "stamp": stamp_s(m.header), "points": {}})
        b["points"][name] = xyz
    return [TrackedBody(k, v["frame"], v["stamp"], v["points"]) for k, v in sorted(bodies.items())]


def to_world(body: TrackedBody, world_T_frame: np.ndarray) -> dict[str, np.ndarray]:
    """The body's points in the world (planning) frame."""
    R, t = world_T_frame[:3, :3], world_T_frame[:3, 3]
    return {k: R @ v + t for k, v in body.points.items()}


def nearest_body(
    bodies: list[TrackedBody], pose_of: Callable[[str], np.ndarray | None], *, body_id: int | None = None
) -> tuple[TrackedBody, np.ndarray] | None:
    """The body to track and world_T_frame of its frame: ``body_id`` if given (None when it is not there),
    else the one whose pelvis is nearest the robot's base (the world origin); None without a pose."""
    if body_id is not None:
        bodies = [b for b in bodies if b.body_id == body_id]
    poses: dict[str, np.ndarray | None] = {}
    best, chosen = np.inf, None
    for b in bodies:
        if b.frame_id not in poses:
            poses[b.frame_id] = pose_of(b.frame_id)
        pose = poses[b.frame_id]
        if pose is None or "pelvis" not in b.points:
            continue
        d = float(np.linalg.norm(pose[:3, :3] @ b.points["pelvis"] + pose[:3, 3]))
        if d < best:
            best, chosen = d, b
    if chosen is None:
        return None
    pose = poses[chosen.frame_id]
    assert pose is not None  # only bodies with a pose are chosen
    return chosen, pose
