"""Bad bags and bad bag paths give one line naming the problem and what is accepted (exit 2 in the CLI),
never a traceback (issues 11 and 16): random bytes, a fake ROS 1 header, a broken ROS 2 metadata.yaml, a
truncated bag, a topic of the wrong type, a CameraInfo of zeros or NaN, a JointState with fewer positions
than names, an unwritable --write-bag; and a +1e5 s stamp gap is reported, not materialised as frames."""

from __future__ import annotations

import subprocess
import sys
from types import SimpleNamespace as Ns

import numpy as np
import pytest

from _perception_util import HOME, camera

pytest.importorskip("rosbags")

from hrieval.cli import main  # noqa: E402
from hrieval.errors import PerceptionError  # noqa: E402
from hrieval.perception.bag import DEPTH_TOPIC, JOINTS, JOINTS_TOPIC, BagReader, BagWriter  # noqa: E402
from hrieval.perception.frames import DepthFrame  # noqa: E402
from hrieval.perception.sense import run_sense  # noqa: E402

NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
ACCEPTED = "accepted: a ROS 1 .bag file or a ROS 2 bag folder"


def write_bag(path, *, stamps=(0.0, 1 / 30, 2 / 30), K=None, q=HOME, names=NAMES, extra=None):
    """A small bag of the synthetic sensor's kind: flat 1.5 m depth at ``stamps``, optionally with a forged
    camera matrix ``K`` (9 values), joint state ``q`` for ``names``, and ``extra(writer)`` messages."""
    cam = camera("NFOV_2X2BINNED")
    writer_cam = cam
    if K is not None:
        K = np.asarray(K, dtype=float)
        intr = Ns(K=K.reshape(3, 3), fx=K[0], cx=K[2], fy=K[4], cy=K[5])
        writer_cam = Ns(intrinsics=intr, world_T_cam=cam.world_T_cam)
    with BagWriter(path, writer_cam, joint_names=names) as w:
        if extra is not None:
            extra(w)
        for s in stamps:
            w.write(DepthFrame(np.full(cam.shape, 1500, np.uint16), "16UC1", s, cam.world_T_cam), q=q)
    return path


def _cli(capsys, *argv) -> str:
    code = main(["sense", *argv])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hrieval: error: "), err
    return lines[0]


@pytest.fixture(scope="module")
def good_bag(tmp_path_factory):
    return write_bag(tmp_path_factory.mktemp("bags") / "good.bag")


def test_random_bytes_fake_header_broken_metadata(tmp_path, capsys):
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    fake = tmp_path / "fake.bag"
    fake.write_bytes(b"#ROSBAG V2.0\n\x04\x00\x00\x00abcd")
    ros2 = tmp_path / "ros2"
    ros2.mkdir()
    (ros2 / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    not_a_folder = tmp_path / "plain"
    not_a_folder.write_text("x")
    for path, what in [
        (garbage, "not a readable ROS 1 bag"),
        (fake, "not a readable ROS 1 bag"),
        (ros2, "not a readable ROS 2 bag"),
        (not_a_folder, "not a folder"),
        (tmp_path / "missing.bag", "does not exist"),
    ]:
        line = _cli(capsys, "--bag", str(path), "--out", str(tmp_path / "out"))
        assert what in line and ACCEPTED in line, line
    assert not (tmp_path / "out").exists()  # nothing created for a run that failed


@pytest.mark.parametrize("kind", ["ros1", "ros2"])
def test_truncated_bag(tmp_path, kind):
    if kind == "ros1":
        path = write_bag(tmp_path / "t.bag")
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    else:
        path = write_bag(tmp_path / "t2")
        db = next(path.glob("*.db3"))
        db.write_bytes(db.read_bytes()[:3000])
    with pytest.raises(PerceptionError, match=f"not a readable ROS {kind[-1]} bag.*{ACCEPTED}"):
        list(BagReader(path).frames())


def test_topic_of_the_wrong_type(tmp_path):
    def wrong(w):
        w._write(DEPTH_TOPIC, "std_msgs/msg/String", w.ts.types["std_msgs/msg/String"](data="x"), 0.0)

    path = tmp_path / "wrong.bag"
    cam = camera("NFOV_2X2BINNED")
    with BagWriter(path, cam) as w:
        wrong(w)
    with pytest.raises(PerceptionError, match=r"no depth image \(sensor_msgs/msg/Image\).*String.*accepted"):
        BagReader(path)


@pytest.mark.parametrize("K", [np.zeros(9), np.full(9, np.nan)], ids=["zeros", "nan"])
def test_camera_matrix_of_zeros_or_nan_in_a_bag(tmp_path, capsys, K):
    path = write_bag(tmp_path / "k.bag", K=K)
    with pytest.raises(PerceptionError, match="CameraInfo on /depth/camera_info.*intrinsics.*not usable"):
        list(BagReader(path).frames())
    assert "not usable" in _cli(capsys, "--bag", str(path), "--out", str(tmp_path))


def test_joint_state_with_fewer_positions_than_names(tmp_path, capsys):
    path = write_bag(tmp_path / "j.bag", q=HOME[:3])
    line = _cli(capsys, "--bag", str(path), "--out", str(tmp_path))
    assert "JointState at 0.000 s has 6 names but 3 positions" in line and "one position per joint name" in line


def test_joint_state_with_matching_lengths_gives_q(tmp_path):
    def odd(w):  # an extra joint the robot does not have, in another order: mapped by name
        js = w.ts.types[JOINTS](
            header=w.ts.types["std_msgs/msg/Header"](
                seq=0, stamp=w.ts.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""
            ),
            name=["gripper", *NAMES[::-1]],
            position=np.array([9.0, *HOME[::-1]]),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )
        w._write(JOINTS_TOPIC, JOINTS, js, 0.0)

    path = write_bag(tmp_path / "ok.bag", q=None, extra=odd)
    frames = list(BagReader(path).frames())
    assert len(frames) == 3 and frames[0].joint_names[0] == "gripper"


def test_write_bag_where_it_cannot_be_written(tmp_path, capsys):
    for bad in ("/proc/x.bag", str(tmp_path / "no" / "such" / "x.bag"), "/proc/x_ros2"):
        line = _cli(capsys, "--frames", "2", "--write-bag", bad, "--out", str(tmp_path))
        assert "cannot write bag" in line and "writable folder" in line, line


def test_a_1e5_s_gap_is_reported_not_materialised(tmp_path):
    """Main: 3,000,000 phantom dropped frames (1.94 GB). Now: a short gap of 2 missing frames is 2 dropped
    frames, the +1e5 s jump one reported gap; the two frames after it are rejected until the third confirms
    the new timeline."""
    s = [k / 30 for k in (0, 1, 2, 5, 6)] + [1e5 + k / 30 for k in range(5)]
    path = write_bag(tmp_path / "gap.bag", stamps=s)
    rep = run_sense("E2", "depth", None, bag=path, warmup=0)
    assert rep.dropped == 2 and rep.rejected == 2 and rep.processed == 8
    assert rep.frames == 12 and rep.gaps == 1
    ((before, jump),) = rep.gap_list
    assert before == pytest.approx(6 / 30) and jump == pytest.approx(1e5 - 6 / 30 + 2 / 30, rel=1e-9)
    assert len(rep.records) < 100
    table = rep.table()
    assert "1 stamp gap(s)" in table and "rejected=2" in table


def test_sense_on_a_bag_via_the_installed_cli(tmp_path, good_bag):
    """The command as a user runs it (a subprocess): the good bag works, a garbage one is one line, exit 2."""
    ok = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "sense", "--bag", str(good_bag), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert ok.returncode == 0, ok.stderr
    assert "frames=3 processed=3 dropped=0" in ok.stdout and "note: only 3 frame(s) processed" in ok.stdout
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"\xff" * 300)
    bad = subprocess.run(
        [sys.executable, "-m", "hrieval.cli", "sense", "--bag", str(garbage)], capture_output=True, text=True
    )
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert "not a readable ROS 1 bag" in bad.stderr


def test_a_bag_corrupt_after_its_index(tmp_path, good_bag):
    """The index reads, the records after it do not (or do not decode): both are one-line errors. Four bytes
    0x7fffffff are written at offsets through the records of the first chunk until both kinds were seen."""
    data = good_bag.read_bytes()
    seen = set()
    for i in range(5000, 8000, 7):
        bad = bytearray(data)
        bad[i : i + 4] = b"\xff\xff\xff\x7f"
        path = tmp_path / "c.bag"
        path.write_bytes(bytes(bad))
        try:
            list(BagReader(path).frames())
        except PerceptionError as exc:
            assert "\n" not in str(exc) and str(path) in str(exc)
            seen |= {k for k in ("reading stopped", "does not decode") if k in str(exc)}
        if len(seen) == 2:
            break
    assert seen == {"reading stopped", "does not decode"}
