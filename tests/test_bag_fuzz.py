"""Fuzzed bags (issues 11 and 16): random bytes, a ROS 1 magic line followed by random bytes, a valid bag
truncated anywhere or with bytes flipped, a ROS 2 folder with a random metadata.yaml or storage file, and
a depth topic carrying another message type or encoding. Reading (and feeding what is read to a pipeline)
either works or raises a one-line PerceptionError naming the bag, never another exception.

The default run tries a few examples per property; ``-m slow`` runs many."""

from __future__ import annotations

import shutil
import tempfile
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _perception_util import HOME, camera, shared_checker

pytest.importorskip("rosbags")

from hrieval.errors import HrievalError  # noqa: E402
from hrieval.perception.bag import DEPTH_TOPIC, IMAGE, BagReader, BagWriter  # noqa: E402
from hrieval.perception.frames import DepthFrame  # noqa: E402
from hrieval.perception.pipeline import PerceptionConfig, PerceptionPipeline  # noqa: E402

FEW, MANY = 10, 200
NAMES = ("a", "b", "c", "d", "e", "f")


def fuzz(n: int):
    return settings(max_examples=n, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@cache
def workdir() -> Path:
    return Path(tempfile.mkdtemp(prefix="hrieval_bagfuzz_"))


@cache
def valid(kind: str) -> bytes | Path:
    """A valid 3-frame bag: the ROS 1 file's bytes, or the ROS 2 folder."""
    cam = camera("NFOV_2X2BINNED")
    path = workdir() / ("valid.bag" if kind == "ros1" else "valid_ros2")
    with BagWriter(path, cam, joint_names=NAMES) as w:
        for k in range(3):
            img = np.full(cam.shape, 1200 + 100 * k, np.uint16)
            w.write(DepthFrame(img, "16UC1", k / 30, cam.world_T_cam), q=HOME)
    return path.read_bytes() if kind == "ros1" else path


@cache
def pipeline() -> PerceptionPipeline:
    return PerceptionPipeline(
        shared_checker(), camera("NFOV_2X2BINNED"), input="depth", config=PerceptionConfig(publish=False)
    )


def read_all(path: Path) -> int:
    """Frames read and integrated, or a one-line HrievalError naming the bag."""
    try:
        n = 0
        for bf in BagReader(path).frames():
            if bf.depth is not None:
                pipeline().update(bf.depth, None)  # a frame of another shape is a PerceptionError too
                n += 1
        return n
    except HrievalError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, msg
        assert str(path) in msg or "depth image" in msg or "stamp" in msg, msg
        return -1


def _file(data: bytes, name: str = "f.bag") -> Path:
    d = Path(tempfile.mkdtemp(dir=workdir()))
    path = d / name
    path.write_bytes(data)
    return path


@st.composite
def ros1_files(draw):
    kind = draw(st.sampled_from(["random", "magic", "truncated", "flipped"]))
    if kind == "random":
        return draw(st.binary(max_size=4000))
    if kind == "magic":
        return b"#ROSBAG V2.0\n" + draw(st.binary(max_size=2000))
    data = bytearray(valid("ros1"))
    if kind == "truncated":
        return bytes(data[: draw(st.integers(0, len(data) - 1))])
    # Half the time inside the first 8 kB (headers, connections, small messages), not in the image data.
    top = 8000 if draw(st.booleans()) else len(data) - 1
    for _ in range(draw(st.integers(1, 8))):
        i = draw(st.integers(0, top))
        data[i] = draw(st.integers(0, 255))
    return bytes(data)


def check_ros1(data: bytes) -> None:
    path = _file(data)
    try:
        read_all(path)
    finally:
        shutil.rmtree(path.parent, ignore_errors=True)


@fuzz(FEW)
@given(ros1_files())
def test_fuzzed_ros1_bags(data):
    check_ros1(data)


@pytest.mark.slow
@fuzz(MANY)
@given(ros1_files())
def test_fuzzed_ros1_bags_many(data):
    check_ros1(data)


@st.composite
def ros2_damage(draw):
    what = draw(st.sampled_from(["metadata", "storage", "missing_storage"]))
    return what, draw(st.binary(max_size=3000)), draw(st.text(max_size=400))


def check_ros2(damage) -> None:
    what, blob, text = damage
    d = Path(tempfile.mkdtemp(dir=workdir())) / "bag"
    shutil.copytree(valid("ros2"), d)
    try:
        db = next(d.glob("*.db3"))
        if what == "metadata":
            (d / "metadata.yaml").write_text(text)
        elif what == "storage":
            db.write_bytes(blob)
        else:
            db.unlink()
        read_all(d)
    finally:
        shutil.rmtree(d.parent, ignore_errors=True)


@fuzz(FEW)
@given(ros2_damage())
def test_fuzzed_ros2_bags(damage):
    check_ros2(damage)


@pytest.mark.slow
@fuzz(MANY)
@given(ros2_damage())
def test_fuzzed_ros2_bags_many(damage):
    check_ros2(damage)


@st.composite
def odd_messages(draw):
    """What the depth topic carries: another type, or an Image of another encoding / size / step."""
    kind = draw(st.sampled_from(["String", "JointState", "encoding", "size"]))
    return (
        kind,
        draw(st.sampled_from(["rgb8", "mono16", "16UC3", "", "32FC1", "16UC1"])),
        draw(st.tuples(st.integers(0, 400), st.integers(0, 400), st.integers(0, 2000))),
    )


def check_odd(message) -> None:
    kind, encoding, (w, h, step) = message
    d = Path(tempfile.mkdtemp(dir=workdir()))
    path = d / "odd.bag"
    try:
        with BagWriter(path, camera("NFOV_2X2BINNED")) as bw:
            t = bw.ts.types
            hdr = t["std_msgs/msg/Header"](
                seq=0, stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="depth_camera_link"
            )
            if kind == "String":
                bw._write(DEPTH_TOPIC, "std_msgs/msg/String", t["std_msgs/msg/String"](data="x"), 0.0)
            elif kind == "JointState":
                msg = t["sensor_msgs/msg/JointState"](
                    header=hdr, name=["a"], position=np.zeros(1), velocity=np.zeros(0), effort=np.zeros(0)
                )
                bw._write(DEPTH_TOPIC, "sensor_msgs/msg/JointState", msg, 0.0)
            else:
                size = min(step * h, 200_000) if kind == "size" else 320 * 288 * 2
                img = t[IMAGE](
                    header=hdr,
                    height=h if kind == "size" else 288,
                    width=w if kind == "size" else 320,
                    encoding=encoding,
                    is_bigendian=0,
                    step=step if kind == "size" else 640,
                    data=np.zeros(size, np.uint8),
                )
                bw.write_static(0.0)
                bw._write(DEPTH_TOPIC, IMAGE, img, 0.0)
        read_all(path)
    finally:
        shutil.rmtree(d, ignore_errors=True)


@fuzz(FEW)
@given(odd_messages())
def test_depth_topic_with_odd_messages(message):
    check_odd(message)


@pytest.mark.slow
@fuzz(MANY)
@given(odd_messages())
def test_depth_topic_with_odd_messages_many(message):
    check_odd(message)


def test_the_valid_bags_read():
    assert read_all(_file(valid("ros1"))) == 3
    assert read_all(valid("ros2")) == 3
