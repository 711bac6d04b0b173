"""Recorded sensor data: read ROS 1 and ROS 2 bags, and write the synthetic sensor's frames to one.

PyPI ``rosbags`` (pure Python, no ROS install; extra ``bags``) does the (de)serialisation; it is imported
here only. Read: ``sensor_msgs/Image`` depth (16UC1 mm, 32FC1 m), ``sensor_msgs/CameraInfo``,
``sensor_msgs/PointCloud2``, ``sensor_msgs/JointState`` and ``tf2_msgs/TFMessage`` (``/tf``, ``/tf_static``).
Write: the same topics under the Azure Kinect ROS driver's names (``/depth/image_raw``,
``/depth/camera_info``, ``/points2``), plus ``/joint_states`` and the camera's pose on ``/tf_static``
(``base_link`` -> ``depth_camera_link``). A path ending in ``.bag`` is ROS 1; anything else is a ROS 2 bag
folder (sqlite3).

A file or folder rosbags cannot read (random bytes, a fake or truncated header, a broken ``metadata.yaml``,
a message that does not decode as its declared type), a topic of the wrong message type, a CameraInfo
without a usable K and a JointState with fewer positions than names are each a one-line
:class:`~hrieval.errors.PerceptionError` naming the bag and what is accepted.

Gotchas handled: ROS 1 stores have no tf2_msgs (registered here), CameraInfo's K is ``K`` in ROS 1 and
``k`` in ROS 2, only ROS 1 headers have ``seq``, and rosbags refuses to overwrite (so do we).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hrieval.errors import MissingDependencyError, PerceptionError
from hrieval.perception.camera import CameraModel
from hrieval.perception.frames import DEPTH_ENCODINGS, CloudFrame, DepthFrame

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import Writer as Writer2

DEPTH_TOPIC = "/depth/image_raw"
INFO_TOPIC = "/depth/camera_info"
POINTS_TOPIC = "/points2"
JOINTS_TOPIC = "/joint_states"
CAMERA_FRAME = "depth_camera_link"
WORLD_FRAME = "base_link"

IMAGE = "sensor_msgs/msg/Image"
INFO = "sensor_msgs/msg/CameraInfo"
CLOUD = "sensor_msgs/msg/PointCloud2"
JOINTS = "sensor_msgs/msg/JointState"
TF = "tf2_msgs/msg/TFMessage"


def _rosbags():
    try:
        import rosbags  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError("reading and writing bags needs rosbags: pip install 'hrieval[bags]'") from exc


def _typestore(ros1: bool):
    _rosbags()
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if TF not in ts.types:
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF))
    return ts


ACCEPTED = (
    "a ROS 1 .bag file or a ROS 2 bag folder (metadata.yaml with .db3 or .mcap storage) holding "
    f"{IMAGE} (16UC1/32FC1) with {INFO}, or {CLOUD}"
)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "no details"
    return f"{type(exc).__name__}: {text[:200]}{'...' if len(text) > 200 else ''}"


@contextmanager
def _reading(path: Path, what: str) -> Iterator[None]:
    """Turn what rosbags (or the OS) raises while reading ``path`` into one PerceptionError."""
    try:
        yield
    except (PerceptionError, MissingDependencyError):
        raise
    except Exception as exc:  # rosbags raises many kinds (AnyReaderError, UnicodeDecodeError, struct, OSError)
        raise PerceptionError(f"bag {path}: {what} ({_one_line(exc)}); accepted: {ACCEPTED}") from None


# -- records -------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BagFrame:
    """One depth image (and the cloud, if the bag has one at the same stamp) with the robot's joint state."""

    stamp_s: float
    depth: DepthFrame | None
    cloud: CloudFrame | None
    q: np.ndarray | None
    """(dof,) joint positions from the latest JointState, in the JointState's order of ``joint_names``."""
    joint_names: tuple[str, ...] = ()


@dataclass(frozen=True)
class BagContents:
    """What a bag holds, by topic."""

    path: Path
    ros1: bool
    topics: dict[str, str]
    """Topic -> message type."""
    counts: dict[str, int]


# -- TF --------------------------------------------------------------------------------------------------
def _T(translation, rotation) -> np.ndarray:
    x, y, z, w = rotation.x, rotation.y, rotation.z, rotation.w
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = [translation.x, translation.y, translation.z]
    return T


def quaternion_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method)."""
    m = R
    tr = np.trace(m)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        return ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    i = int(np.argmax(np.diag(m)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k]) * 2
    q = np.zeros(4)
    q[i] = 0.25 * s
    q[j] = (m[j, i] + m[i, j]) / s
    q[k] = (m[k, i] + m[i, k]) / s
    q[3] = (m[k, j] - m[j, k]) / s
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


class TfBuffer:
    """Latest transforms parent -> child (static and dynamic), composed along the tree."""

    def __init__(self) -> None:
        self.parent: dict[str, tuple[str, np.ndarray]] = {}

    def add(self, msg) -> None:
        for tr in msg.transforms:
            child = tr.child_frame_id.lstrip("/")
            self.parent[child] = (tr.header.frame_id.lstrip("/"), _T(tr.transform.translation, tr.transform.rotation))

    def lookup(self, target: str, source: str) -> np.ndarray:
        """(4, 4) target_T_source; raises PerceptionError naming the known frames if they are not connected."""

        def chain(frame: str) -> list[tuple[str, np.ndarray]]:
            out, seen = [], set()
            while frame in self.parent and frame not in seen:
                seen.add(frame)
                p, T = self.parent[frame]
                out.append((frame, T))
                frame = p
            out.append((frame, np.eye(4)))
            return out

        def to_root(frame: str) -> tuple[str, np.ndarray]:
            T = np.eye(4)
            c = chain(frame)
            for _, Tp in c[:-1]:
                T = Tp @ T
            return c[-1][0], T

        source, target = source.lstrip("/"), target.lstrip("/")
        r1, root_T_src = to_root(source)
        r2, root_T_tgt = to_root(target)
        if r1 != r2:
            known = sorted(set(self.parent) | {p for p, _ in self.parent.values()})
            raise PerceptionError(
                f"no TF path from {target!r} to {source!r} in the bag; known frames: {', '.join(known) or 'none'} "
                "(give the camera's pose in the robot's frame as world_T_cam, or name another world frame)"
            )
        return np.linalg.inv(root_T_tgt) @ root_T_src


# -- reading -------------------------------------------------------------------------------------------------
def bag_contents(path: str | Path) -> BagContents:
    _rosbags()
    from rosbags.highlevel import AnyReader

    path = Path(path)
    if not path.exists():
        raise PerceptionError(f"bag {path} does not exist; accepted: {ACCEPTED}")
    ros1 = path.suffix == ".bag"
    if ros1 and not path.is_file():
        raise PerceptionError(f"bag {path} is not a file (a .bag path is a ROS 1 bag file); accepted: {ACCEPTED}")
    if not ros1 and not path.is_dir():
        raise PerceptionError(
            f"bag {path} is not a folder (a path not ending in .bag is a ROS 2 bag folder); accepted: {ACCEPTED}"
        )
    ts = _typestore(ros1)
    with (
        _reading(path, f"not a readable ROS {1 if ros1 else 2} bag"),
        AnyReader([path], default_typestore=ts) as reader,
    ):
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts: dict[str, int] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
    return BagContents(path, ros1, topics, counts)


def _stamp(header) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _image_frame(msg) -> DepthFrame:
    enc = msg.encoding
    if enc not in DEPTH_ENCODINGS:
        accepted = ", ".join(DEPTH_ENCODINGS)
        raise PerceptionError(f"depth image on the bag has encoding {enc!r}; accepted: {accepted}")
    dtype = DEPTH_ENCODINGS[enc][0].newbyteorder(">" if msg.is_bigendian else "<")
    row = msg.width * dtype.itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.step < row or data.size < msg.step * msg.height:
        raise PerceptionError(
            f"depth image {msg.width}x{msg.height} {enc}: step {msg.step} / {data.size} bytes do not fit"
        )
    img = data[: msg.step * msg.height].reshape(msg.height, msg.step)[:, :row].copy().view(dtype)
    return DepthFrame(img.astype(DEPTH_ENCODINGS[enc][0], copy=False), enc, _stamp(msg.header))


def _cloud_frame(msg) -> CloudFrame:
    fields = tuple((f.name, int(f.offset), int(f.datatype)) for f in msg.fields)
    return CloudFrame(
        np.asarray(msg.data, dtype=np.uint8).copy(),
        fields=fields,
        point_step=int(msg.point_step),
        height=int(msg.height),
        width=int(msg.width),
        is_bigendian=bool(msg.is_bigendian),
        stamp_s=_stamp(msg.header),
    )


def _camera_info(msg, ros1: bool) -> tuple[np.ndarray, int, int]:
    K = np.asarray(msg.K if ros1 else msg.k, dtype=float)
    if K.size != 9:
        raise PerceptionError(f"CameraInfo's K has {K.size} values; accepted: 9 (3x3, row-major)")
    return K.reshape(3, 3), int(msg.width), int(msg.height)


def _joint_state(msg, stamp_s: float) -> tuple[np.ndarray, tuple[str, ...]]:
    """(positions, names) of a JointState; one position per name, or PerceptionError."""
    q = np.asarray(msg.position, dtype=float)
    names = tuple(msg.name)
    if q.shape != (len(names),):
        raise PerceptionError(
            f"JointState at {stamp_s:.3f} s has {len(names)} names but {q.size} positions; accepted: one "
            "position per joint name"
        )
    return q, names


class BagReader:
    """The depth frames of a bag, in time order, with camera, TF and joint states resolved.

    ``camera`` is known after the first CameraInfo (and TF from ``world_frame`` to the image's frame);
    :meth:`frames` yields :class:`BagFrame` records with ``world_T_sensor`` filled in.
    """

    def __init__(self, path: str | Path, *, world_frame: str = WORLD_FRAME, world_T_cam: np.ndarray | None = None):
        self.contents = bag_contents(path)
        self.path = self.contents.path
        self.world_frame = world_frame
        self.world_T_cam = world_T_cam
        self.camera: CameraModel | None = None
        self._info: tuple[np.ndarray, int, int, str] | None = None  # the first CameraInfo: K, width, height, frame
        topics = self.contents.topics
        self.depth_topic = _depth_topic(topics)
        self.info_topic = _info_topic(topics, self.depth_topic)
        self.cloud_topic = next((t for t, m in topics.items() if m == CLOUD), None)
        self.joints_topic = next((t for t, m in topics.items() if m == JOINTS), None)
        if self.depth_topic is None and self.cloud_topic is None:
            listing = ", ".join(f"{t} ({m})" for t, m in topics.items()) or "no topics"
            raise PerceptionError(
                f"bag {self.path} has no depth image ({IMAGE}) or {CLOUD} topic; it has {listing}; accepted: {ACCEPTED}"
            )

    def frames(self) -> Iterator[BagFrame]:
        """Depth images (and clouds) in stamp order; a cloud without an image at its stamp comes alone."""
        from rosbags.highlevel import AnyReader

        ros1 = self.contents.ros1
        state = _ReadState()
        wanted = {self.depth_topic, self.info_topic, self.cloud_topic, self.joints_topic, "/tf", "/tf_static"}
        path = self.path
        reader = AnyReader([path], default_typestore=_typestore(ros1))
        with _reading(path, f"not a readable ROS {1 if ros1 else 2} bag"):
            reader.open()
        try:
            conns = [c for c in reader.connections if c.topic in wanted]
            for conn, t_ns, msg in _messages(reader, conns, path):
                try:
                    ready = self._on_message(state, conn, t_ns, msg)
                except PerceptionError as exc:
                    raise PerceptionError(
                        f"bag {path}, {conn.msgtype} on {conn.topic} at {t_ns * 1e-9:.3f} s: {exc}"
                    ) from None
                except (AttributeError, TypeError, ValueError, OverflowError) as exc:
                    raise PerceptionError(
                        f"bag {path}: a {conn.msgtype} message on {conn.topic} at {t_ns * 1e-9:.3f} s is malformed "
                        f"({_one_line(exc)}); accepted: {ACCEPTED}"
                    ) from None
                yield from ready
        finally:
            reader.close()

    def _on_message(self, state: _ReadState, conn, t_ns: int, msg) -> list[BagFrame]:
        """Take in one message of the bag; the frames it makes ready (none, one, or those held for CameraInfo)."""
        if conn.msgtype == TF:
            state.tf.add(msg)
        elif conn.topic == self.info_topic and self.camera is None:
            return self._on_camera_info(state, msg)
        elif conn.topic == self.joints_topic:
            state.q, state.names = _joint_state(msg, t_ns * 1e-9)
        elif conn.topic == self.depth_topic:
            return self._on_depth(state, msg)
        elif conn.topic == self.cloud_topic:
            pose = self._pose(state.tf, msg.header.frame_id)
            cloud = _cloud_frame(msg)
            cloud = CloudFrame(**{**cloud.__dict__, "world_T_sensor": pose})
            return [BagFrame(cloud.stamp_s, None, cloud, state.q, state.names)]
        return []

    def _on_camera_info(self, state: _ReadState, msg) -> list[BagFrame]:
        """Keep the first CameraInfo; with images already held, the camera (posed at the first) and those images."""
        K, w, h = _camera_info(msg, self.contents.ros1)
        self._info = (K, w, h, msg.header.frame_id)
        if not state.pending:
            return []
        first = state.pending[0].depth
        assert first is not None and first.world_T_sensor is not None  # see ``_ReadState.pending``
        self.camera = CameraModel.from_camera_info(K, w, h, first.world_T_sensor)
        ready, state.pending = state.pending, []
        return ready

    def _on_depth(self, state: _ReadState, msg) -> list[BagFrame]:
        """A posed depth frame; held back (returned later) while no CameraInfo has come."""
        pose = self._pose(state.tf, msg.header.frame_id)
        depth = _image_frame(msg)
        depth = DepthFrame(depth.image, depth.encoding, depth.stamp_s, pose)
        if self.camera is None and self._info is not None:
            K, w, h, _ = self._info
            self.camera = CameraModel.from_camera_info(K, w, h, pose)
        frame = BagFrame(depth.stamp_s, depth, None, state.q, state.names)
        if self.camera is None:
            state.pending.append(frame)
            return []
        return [frame]

    def _pose(self, tf: TfBuffer, frame_id: str) -> np.ndarray:
        if self.world_T_cam is not None:
            return np.asarray(self.world_T_cam, dtype=float)
        return tf.lookup(self.world_frame, frame_id)


def _depth_topic(topics: dict[str, str]) -> str | None:
    """The depth image topic: the driver's default, else the first image topic with "depth" in its name."""
    images = [t for t, m in topics.items() if m == IMAGE]
    return DEPTH_TOPIC if DEPTH_TOPIC in images else next((t for t in images if "depth" in t), None)


def _info_topic(topics: dict[str, str], depth_topic: str | None) -> str | None:
    """The CameraInfo topic next to the depth images, else the first CameraInfo topic."""
    infos = [t for t, m in topics.items() if m == INFO]
    return next((t for t in infos if (depth_topic or "").rsplit("/", 1)[0] in t), next(iter(infos), None))


@dataclass
class _ReadState:
    """What :meth:`BagReader.frames` carries from message to message."""

    tf: TfBuffer = field(default_factory=TfBuffer)
    q: np.ndarray | None = None
    names: tuple[str, ...] = ()
    pending: list[BagFrame] = field(default_factory=list)
    """Depth frames (posed) that came before their CameraInfo."""


def _messages(reader, conns, path: Path) -> Iterator[tuple]:
    """(connection, time ns, message) of a bag, read errors and undecodable messages as PerceptionError."""
    it = reader.messages(connections=conns)
    while True:
        with _reading(path, "reading stopped (a truncated or corrupt bag?)"):
            item = next(it, None)
        if item is None:
            return
        conn, t_ns, raw = item
        with _reading(path, f"a message on {conn.topic} does not decode as its declared type {conn.msgtype}"):
            msg = reader.deserialize(raw, conn.msgtype)
        yield conn, t_ns, msg


def read_messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, float, object]]:
    """(topic, message type, log time s, message) of a bag in log-time order, for ``topics`` (None: all); a bag
    rosbags cannot read or a message that does not decode is a one-line PerceptionError."""
    from rosbags.highlevel import AnyReader

    contents = bag_contents(path)
    wanted = None if topics is None else set(topics)
    reader = AnyReader([contents.path], default_typestore=_typestore(contents.ros1))
    with _reading(contents.path, f"not a readable ROS {1 if contents.ros1 else 2} bag"):
        reader.open()
    try:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn, t_ns, msg in _messages(reader, conns, contents.path):
            yield conn.topic, conn.msgtype, t_ns * 1e-9, msg
    finally:
        reader.close()


# -- writing -------------------------------------------------------------------------------------------------
def _time(ts, stamp_s: float):
    sec = int(np.floor(stamp_s))
    return ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((stamp_s - sec) * 1e9)))


def _header(ts, ros1: bool, stamp_s: float, frame_id: str, seq: int = 0):
    H = ts.types["std_msgs/msg/Header"]
    if ros1:
        return H(seq=seq, stamp=_time(ts, stamp_s), frame_id=frame_id)
    return H(stamp=_time(ts, stamp_s), frame_id=frame_id)


class BagWriter:
    """Writes synthetic frames (depth, optional cloud, joint states) and the camera to a new bag."""

    def __init__(self, path: str | Path, camera: CameraModel, *, joint_names: tuple[str, ...] = ()):
        _rosbags()
        self.path = Path(path)
        if self.path.exists():
            raise PerceptionError(f"bag {self.path} exists already; choose a new path (bags are never overwritten)")
        parent = self.path.absolute().parent
        if not parent.is_dir():
            raise PerceptionError(
                f"cannot write bag {self.path}: folder {parent} does not exist; accepted: a new path in an existing, "
                "writable folder (.bag: ROS 1 file, else a ROS 2 folder)"
            )
        self.ros1 = self.path.suffix == ".bag"
        self.ts = _typestore(self.ros1)
        self.camera = camera
        self.joint_names = tuple(joint_names)
        self._w: Writer1 | Writer2
        if self.ros1:
            from rosbags.rosbag1 import Writer

            self._w = Writer(self.path)
        else:
            from rosbags.rosbag2 import Writer as Writer2

            self._w = Writer2(self.path, version=9)
        self._conns: dict[str, Connection] = {}
        self._seq = 0
        self.frames_written = 0

    def __enter__(self) -> BagWriter:
        try:
            self._w.open()
        except Exception as exc:  # OSError, rosbags' WriterError
            raise PerceptionError(
                f"cannot write bag {self.path} ({_one_line(exc)}); accepted: a new path in an existing, writable "
                "folder (.bag: ROS 1 file, else a ROS 2 folder)"
            ) from None
        return self

    def __exit__(self, *exc) -> None:
        self._w.close()

    def _write(self, topic: str, msgtype: str, msg, stamp_s: float) -> None:
        if topic not in self._conns:
            self._conns[topic] = self._w.add_connection(topic, msgtype, typestore=self.ts)
        data = self.ts.serialize_ros1(msg, msgtype) if self.ros1 else self.ts.serialize_cdr(msg, msgtype)
        try:
            self._w.write(self._conns[topic], int(round(stamp_s * 1e9)), data)
        except OSError as exc:
            raise PerceptionError(f"writing bag {self.path} failed ({_one_line(exc)})") from None

    def write_static(self, stamp_s: float = 0.0) -> None:
        """The camera's pose (base_link -> depth_camera_link) on /tf_static."""
        types = self.ts.types
        T = self.camera.world_T_cam
        x, y, z, w = quaternion_from_matrix(T[:3, :3])
        tr = types["geometry_msgs/msg/TransformStamped"](
            header=_header(self.ts, self.ros1, stamp_s, WORLD_FRAME),
            child_frame_id=CAMERA_FRAME,
            transform=types["geometry_msgs/msg/Transform"](
                translation=types["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                rotation=types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
            ),
        )
        self._write("/tf_static", TF, types[TF](transforms=[tr]), stamp_s)

    def write(self, depth: DepthFrame, *, q: np.ndarray | None = None, cloud: CloudFrame | None = None) -> None:
        """One frame: depth image + camera info (+ cloud) (+ joint state), all at the depth frame's stamp."""
        if self.frames_written == 0:
            self.write_static(depth.stamp_s)
        types, ros1, stamp = self.ts.types, self.ros1, depth.stamp_s
        self._seq += 1
        if q is not None:  # before the image, so a reader has it when the image arrives
            js = types[JOINTS](
                header=_header(self.ts, ros1, stamp, "", self._seq),
                name=list(self.joint_names),
                position=np.asarray(q, dtype=np.float64),
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            self._write(JOINTS_TOPIC, JOINTS, js, stamp)
        img = np.ascontiguousarray(depth.image)
        h, w = img.shape
        msg = types[IMAGE](
            header=_header(self.ts, ros1, stamp, CAMERA_FRAME, self._seq),
            height=h,
            width=w,
            encoding=depth.encoding,
            is_bigendian=0,
            step=w * img.dtype.itemsize,
            data=img.view(np.uint8).reshape(-1),
        )
        self._write(DEPTH_TOPIC, IMAGE, msg, stamp)
        intr = self.camera.intrinsics
        K = intr.K.reshape(-1)
        P = np.zeros(12)
        P[[0, 2, 5, 6, 10]] = [intr.fx, intr.cx, intr.fy, intr.cy, 1.0]
        roi = types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        fields = {"D": np.zeros(5), "K": K, "R": np.eye(3).reshape(-1), "P": P}
        if not ros1:
            fields = {k.lower(): v for k, v in fields.items()}
        info = types[INFO](
            header=_header(self.ts, ros1, stamp, CAMERA_FRAME, self._seq),
            height=h,
            width=w,
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=roi,
            **fields,
        )
        self._write(INFO_TOPIC, INFO, info, stamp)
        if cloud is not None:
            PF = types["sensor_msgs/msg/PointField"]
            pc = types[CLOUD](
                header=_header(self.ts, ros1, stamp, CAMERA_FRAME, self._seq),
                height=cloud.height,
                width=cloud.width,
                fields=[PF(name=n, offset=o, datatype=d, count=1) for n, o, d in cloud.fields],
                is_bigendian=False,
                point_step=cloud.point_step,
                row_step=cloud.point_step * cloud.width,
                data=np.asarray(cloud.data, dtype=np.uint8),
                is_dense=False,
            )
            self._write(POINTS_TOPIC, CLOUD, pc, stamp)
        self.frames_written += 1
