"""Frame checks: bad frames are rejected saying what is accepted, no-returns never become obstacles or free
space, dropped frames are counted."""

from __future__ import annotations

import numpy as np
import pytest

from _perception_util import HOME, camera, shared_checker
from hrieval.errors import PerceptionError
from hrieval.perception.frames import CloudFrame, DepthFrame, cloud_to_xyz, depth_to_metres
from hrieval.perception.pipeline import PerceptionPipeline


@pytest.fixture(scope="module")
def depth_pipe():
    return PerceptionPipeline(shared_checker(), camera("NFOV_2X2BINNED"), input="depth")


@pytest.fixture(scope="module")
def cloud_pipe():
    return PerceptionPipeline(shared_checker(), camera("NFOV_2X2BINNED"), input="pointcloud")


def test_wrong_shape_dtype_encoding_are_rejected_naming_what_is_accepted(depth_pipe):
    shape = depth_pipe.camera.shape
    with pytest.raises(PerceptionError, match=r"shape .*\(288, 320\)"):
        depth_pipe.update(DepthFrame(np.zeros((10, 10), np.uint16), "16UC1"), HOME)
    with pytest.raises(PerceptionError, match="16UC1.*32FC1"):
        depth_pipe.update(DepthFrame(np.zeros(shape, np.float64), "32FC1"), HOME)
    with pytest.raises(PerceptionError, match="accepted: 16UC1"):
        depth_pipe.update(DepthFrame(np.zeros(shape, np.uint8), "mono8"), HOME)
    with pytest.raises(PerceptionError, match="CloudFrame|DepthFrame"):
        depth_pipe.update(CloudFrame.from_points(np.zeros((3, 3), np.float32)), HOME)


def test_no_returns_are_neither_obstacles_nor_free_space(depth_pipe):
    shape = depth_pipe.camera.shape
    img = np.full(shape, np.nan, np.float32)
    img[::2] = np.inf
    img[::3] = 0.0
    img[::5] = -1.0
    img[::7] = -np.inf
    before = depth_pipe.occupancy.log_odds.copy()
    st = depth_pipe.update(DepthFrame(img, "32FC1"), None)  # no robot: its own volume would count as free
    assert st.counts["points_in_crop"] == 0 and st.counts["free_marked"] == 0
    st = depth_pipe.update(DepthFrame(np.zeros(shape, np.uint16), "16UC1"), None)
    assert st.counts["updated"] == 0 and st.counts["occupied"] == 0
    np.testing.assert_array_equal(depth_pipe.occupancy.log_odds, before)
    np.testing.assert_array_equal(depth_to_metres(DepthFrame(img, "32FC1")), np.zeros(img.size, np.float32))


def test_non_finite_cloud_points_are_no_returns(cloud_pipe):
    pts = np.array([[np.nan, 0, 1], [np.inf, 0, 1], [0, -np.inf, 1], [0, 0, 0]], np.float32)
    st = cloud_pipe.update(CloudFrame.from_points(pts), None)
    assert st.counts["points_in_crop"] == 0 and st.counts["clear_rays"] == 0 and st.counts["occupied"] == 0


def test_dropped_frames_are_counted_not_fatal(depth_pipe):
    n0, d0 = depth_pipe.frames, depth_pipe.dropped
    st = depth_pipe.update(None, HOME)
    assert st.dropped and depth_pipe.dropped == d0 + 1 and depth_pipe.frames == n0 + 1
    st = depth_pipe.update(DepthFrame(np.zeros(depth_pipe.camera.shape, np.uint16), "16UC1"), HOME)
    assert not st.dropped
    assert any(r["stage"] == "dropped" for r in depth_pipe.log.records())


def test_pointcloud2_buffer_conversion_any_layout():
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(50, 3)).astype(np.float32)
    # x, y, z at offsets 8, 0, 16 in 24-byte points (an unusual but valid layout)
    rec = np.zeros((50, 6), np.float32)
    rec[:, 2], rec[:, 0], rec[:, 4] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    frame = CloudFrame(
        rec.view(np.uint8).reshape(-1), fields=(("x", 8, 7), ("y", 0, 7), ("z", 16, 7)), point_step=24, width=50
    )
    np.testing.assert_array_equal(cloud_to_xyz(frame), xyz)
    with pytest.raises(PerceptionError, match="FLOAT32"):
        cloud_to_xyz(CloudFrame(rec.view(np.uint8).reshape(-1), fields=(("x", 0, 8),), point_step=24, width=50))
    with pytest.raises(PerceptionError, match="does not match"):
        cloud_to_xyz(CloudFrame(rec.view(np.uint8).reshape(-1), point_step=16, width=50))
    with pytest.raises(PerceptionError, match=r"\(N, 3\)"):
        cloud_to_xyz(CloudFrame(np.zeros((4, 2), np.float32)))
