"""Bags: ROS 1 and ROS 2 round trips of the synthetic sensor's frames, and ``run_sense`` on a bag the sensor
wrote itself."""

from __future__ import annotations

import numpy as np
import pytest

from _perception_util import HOME, camera

pytest.importorskip("rosbags")

from hrieval.errors import PerceptionError  # noqa: E402
from hrieval.perception.bag import BagReader, BagWriter, TfBuffer, quaternion_from_matrix  # noqa: E402
from hrieval.perception.frames import DepthFrame  # noqa: E402
from hrieval.perception.sensor import cloud_of_depth  # noqa: E402


@pytest.mark.parametrize("name", ["rec.bag", "rec_ros2"])
@pytest.mark.parametrize("encoding", ["16UC1", "32FC1"])
def test_round_trip(tmp_path, name, encoding):
    cam = camera("NFOV_2X2BINNED")
    rng = np.random.default_rng(0)
    frames = []
    for k in range(3):
        if encoding == "16UC1":
            img = rng.integers(0, 4000, cam.shape).astype(np.uint16)
        else:
            img = rng.uniform(0.5, 3.0, cam.shape).astype(np.float32)
            img[0, :5] = np.nan
        frames.append(DepthFrame(img, encoding, k / 30.0, cam.world_T_cam))
    names = ("a", "b", "c", "d", "e", "f")
    path = tmp_path / name
    with BagWriter(path, cam, joint_names=names) as w:
        for k, f in enumerate(frames):
            w.write(f, q=HOME + k, cloud=cloud_of_depth(f, cam) if k == 0 else None)
    reader = BagReader(path)
    got = list(reader.frames())
    depth = [g for g in got if g.depth is not None]
    clouds = [g for g in got if g.cloud is not None]
    assert len(depth) == 3 and len(clouds) == 1
    for g, f in zip(depth, frames, strict=True):
        np.testing.assert_array_equal(g.depth.image, f.image)
        assert g.depth.encoding == encoding and g.stamp_s == pytest.approx(f.stamp_s)
        np.testing.assert_allclose(g.depth.world_T_sensor, cam.world_T_cam, atol=1e-9)
    np.testing.assert_allclose(depth[2].q, HOME + 2)
    assert depth[0].joint_names == names
    assert reader.camera.intrinsics == cam.intrinsics
    np.testing.assert_array_equal(clouds[0].cloud.data, cloud_of_depth(frames[0], cam).data)
    with pytest.raises(PerceptionError, match="exists"):
        BagWriter(path, cam)


def test_tf_chain_and_quaternions():
    from types import SimpleNamespace as Ns

    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    x, y, z, w = quaternion_from_matrix(R)
    assert np.allclose([x, y, z, w], [0, 0, np.sqrt(0.5), np.sqrt(0.5)])

    def tr(parent, child, t, q):
        return Ns(
            header=Ns(frame_id=parent),
            child_frame_id=child,
            transform=Ns(translation=Ns(x=t[0], y=t[1], z=t[2]), rotation=Ns(x=q[0], y=q[1], z=q[2], w=q[3])),
        )

    tf = TfBuffer()
    tf.add(
        Ns(
            transforms=[
                tr("base_link", "camera_base", (1, 0, 0), (x, y, z, w)),
                tr("camera_base", "depth", (0, 1, 0), (0, 0, 0, 1)),
            ]
        )
    )
    T = tf.lookup("base_link", "depth")
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.0, 0.0], atol=1e-12)  # (1,0,0) + Rz(90) (0,1,0)
    with pytest.raises(PerceptionError, match="known frames"):
        tf.lookup("map", "depth")
