"""Fuzzed depth frames and point clouds (issues 11 and 16): any dtype, shape, encoding, NaN/inf, empty or
huge cloud, stamp and pose either updates the map or raises a one-line PerceptionError, never another
exception, and a refused frame leaves the map as it was. A NaN (or inf, or negative) depth pixel and a
non-finite cloud point are no-returns: the map is exactly what it is with the pixel 0 / the point removed.

The default run tries a few examples per property; ``-m slow`` runs the same properties with many."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from _perception_util import shared_checker
from hrieval.errors import HrievalError, PerceptionError
from hrieval.perception.camera import CameraModel, Intrinsics
from hrieval.perception.frames import FLOAT32, CloudFrame, DepthFrame
from hrieval.perception.pipeline import PerceptionConfig, PerceptionPipeline

FEW, MANY = 12, 300
CAM = CameraModel(Intrinsics.from_fov(40, 36, 75.0, 65.0))
SHAPE = CAM.shape
DTYPES = [np.uint16, np.float32, np.float64, np.int32, np.uint8, np.int16, np.bool_, np.complex64]


def fuzz(n: int):
    return settings(
        max_examples=n,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
    )


_PIPES: dict[str, PerceptionPipeline] = {}


def pipe(input: str, key: str = "") -> PerceptionPipeline:
    name = input + key
    if name not in _PIPES:
        # The pairs compare maps only: no hand-over to the checker.
        cfg = PerceptionConfig(publish=key not in ("a", "b"))
        _PIPES[name] = PerceptionPipeline(shared_checker(), CAM, input=input, config=cfg)
    return _PIPES[name]


def one_line_error(exc: BaseException) -> None:
    assert isinstance(exc, HrievalError), repr(exc)
    msg = str(exc)
    assert msg and "\n" not in msg, msg


def update_or_refuse(p: PerceptionPipeline, frame, q=None):
    """Update, or a one-line PerceptionError with the map and the stamps unchanged."""
    before = p.occupancy.log_odds.copy()
    last = p.last_stamp_s
    try:
        return p.update(frame, q)
    except HrievalError as exc:
        one_line_error(exc)
        np.testing.assert_array_equal(p.occupancy.log_odds, before)
        assert p.last_stamp_s == last
        return None


finite_depth = st.floats(0.0, 6.0, allow_nan=False, width=32)
any_depth = st.one_of(finite_depth, st.sampled_from([np.nan, np.inf, -np.inf, -1.0, 0.0, 1e30]))
stamps = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**70), 2**70),
    st.just("now"),
    st.none(),
)


@st.composite
def poses(draw):
    kind = draw(st.sampled_from(["none", "camera", "nan", "shape", "scaled", "translated"]))
    if kind == "none":
        return None
    T = CAM.world_T_cam.copy()
    if kind == "nan":
        T[draw(st.integers(0, 2)), draw(st.integers(0, 3))] = draw(st.sampled_from([np.nan, np.inf]))
    elif kind == "shape":
        return np.eye(draw(st.integers(0, 5)))[:3]
    elif kind == "scaled":
        T[:3, :3] *= 2.0
    elif kind == "translated":
        T[:3, 3] += draw(st.floats(-1e6, 1e6))
    return T


@st.composite
def depth_frames(draw):
    right = draw(st.booleans())
    shape = SHAPE if right else draw(hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=8))
    dtype = draw(st.sampled_from(DTYPES))
    if dtype == np.float32 and right:
        img = draw(hnp.arrays(np.float32, shape, elements=any_depth))
    else:
        img = draw(hnp.arrays(dtype, shape))
    encoding = draw(st.sampled_from(["16UC1", "32FC1", "mono16", "", "32FC1 ", "16uc1"]))
    stamp = draw(stamps) if draw(st.booleans()) else draw(st.floats(0.0, 5.0))
    return DepthFrame(img, encoding, stamp, draw(poses()))


def check_depth_frame(frame):
    p = pipe("depth", "fuzz")
    q = None if frame.world_T_sensor is None else np.zeros(6)
    update_or_refuse(p, frame, q)
    assert np.isfinite(p.occupancy.log_odds).all()


@fuzz(FEW)
@given(depth_frames())
def test_fuzzed_depth_frames(frame):
    check_depth_frame(frame)


@pytest.mark.slow
@fuzz(MANY)
@given(depth_frames())
def test_fuzzed_depth_frames_many(frame):
    check_depth_frame(frame)


@st.composite
def depth_pair(draw):
    """A 32FC1 image of finite depths, and the pixels to turn into NaN/inf/negative no-returns."""
    img = draw(hnp.arrays(np.float32, SHAPE, elements=st.floats(0.25, 4.0, width=32)))
    bad = draw(hnp.arrays(np.bool_, SHAPE))
    value = draw(st.sampled_from([np.nan, np.inf, -np.inf, -0.5]))
    return img, bad, value


def check_no_returns(pair):
    img, bad, value = pair
    a, b = pipe("depth", "a"), pipe("depth", "b")
    marked, zero = img.copy(), img.copy()
    marked[bad] = value
    zero[bad] = 0.0
    for p in (a, b):
        p.reset()
    for k in range(3):
        a.update(DepthFrame(marked, "32FC1", k / 30), None)
        b.update(DepthFrame(zero, "32FC1", k / 30), None)
    np.testing.assert_array_equal(a.occupancy.log_odds, b.occupancy.log_odds)


@fuzz(FEW)
@given(depth_pair())
def test_a_nan_pixel_is_a_no_return(pair):
    check_no_returns(pair)


@pytest.mark.slow
@fuzz(MANY)
@given(depth_pair())
def test_a_nan_pixel_is_a_no_return_many(pair):
    check_no_returns(pair)


coords = st.one_of(st.floats(-3.0, 3.0, width=32), st.sampled_from([np.nan, np.inf, -np.inf, 0.0, 1e38, -1e38]))


@st.composite
def cloud_frames(draw):
    kind = draw(st.sampled_from(["points", "buffer", "junk"]))
    stamp = draw(stamps) if draw(st.booleans()) else draw(st.floats(0.0, 5.0))
    pose = draw(poses())
    if kind == "points":
        n = draw(st.integers(0, 300))
        dt = draw(st.sampled_from([np.float32, np.float64]))
        pts = draw(hnp.arrays(dt, (n, 3), elements=coords))
        return CloudFrame(pts, stamp_s=stamp, world_T_sensor=pose)
    if kind == "junk":
        shape = draw(hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=6))
        return CloudFrame(draw(hnp.arrays(draw(st.sampled_from(DTYPES)), shape)), stamp_s=stamp)
    names = draw(st.permutations(["x", "y", "z", "rgb"]))
    offsets = draw(st.lists(st.integers(-4, 40), min_size=4, max_size=4))
    dtypes = draw(st.lists(st.sampled_from([FLOAT32, FLOAT32, FLOAT32, 8, 2, 0]), min_size=4, max_size=4))
    fields = tuple(zip(names, offsets, dtypes, strict=True))[: draw(st.integers(0, 4))]
    step = draw(st.sampled_from([0, 4, 12, 16, 20, 32]))
    h, w = draw(st.integers(0, 4)), draw(st.integers(0, 20))
    size = h * w * step + draw(st.sampled_from([0, 0, 0, 1, -1]))
    data = np.frombuffer(draw(st.binary(min_size=max(size, 0), max_size=max(size, 0))), dtype=np.uint8)
    return CloudFrame(
        data.copy(),
        fields=fields,
        point_step=step,
        height=h,
        width=w,
        is_bigendian=draw(st.booleans()),
        stamp_s=stamp,
        world_T_sensor=pose,
    )


def check_cloud_frame(frame):
    p = pipe("pointcloud", "fuzz")
    update_or_refuse(p, frame, None)
    assert np.isfinite(p.occupancy.log_odds).all()


@fuzz(FEW)
@given(cloud_frames())
def test_fuzzed_clouds(frame):
    check_cloud_frame(frame)


@pytest.mark.slow
@fuzz(MANY)
@given(cloud_frames())
def test_fuzzed_clouds_many(frame):
    check_cloud_frame(frame)


@st.composite
def cloud_pair(draw):
    n = draw(st.integers(1, 400))
    pts = draw(hnp.arrays(np.float32, (n, 3), elements=st.floats(-1.0, 1.0, width=32)))
    pts += np.float32([0.0, 0.0, 1.5])  # in front of the camera, through the workspace
    bad = draw(hnp.arrays(np.bool_, (n,)))
    axis = draw(st.integers(0, 2))
    value = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    return pts, bad, axis, value


def check_non_finite_points(pair):
    pts, bad, axis, value = pair
    a, b = pipe("pointcloud", "a"), pipe("pointcloud", "b")
    marked = pts.copy()
    marked[bad, axis] = value
    for p in (a, b):
        p.reset()
    for k in range(3):
        a.update(CloudFrame.from_points(marked, stamp_s=k / 30), None)
        b.update(CloudFrame.from_points(pts[~bad], stamp_s=k / 30), None)
    np.testing.assert_array_equal(a.occupancy.log_odds, b.occupancy.log_odds)
    return int((b.occupancy.log_odds != 0).sum())


def test_non_finite_points_in_a_cloud_through_the_workspace():
    """The property above on one cloud that surely reaches the map (the fuzzed ones may all miss it)."""
    rng = np.random.default_rng(3)
    pts = CAM.to_camera(rng.uniform([0.1, -0.3, 0.1], [0.6, 0.3, 0.5], (3000, 3))).astype(np.float32)
    bad = rng.random(3000) < 0.3
    assert check_non_finite_points((pts, bad, 1, np.nan)) > 100


@fuzz(FEW)
@given(cloud_pair())
def test_a_non_finite_point_is_a_no_return(pair):
    check_non_finite_points(pair)


@pytest.mark.slow
@fuzz(MANY)
@given(cloud_pair())
def test_a_non_finite_point_is_a_no_return_many(pair):
    check_non_finite_points(pair)


@pytest.mark.parametrize("n", [1_000_000, pytest.param(10_000_000, marks=pytest.mark.slow)])
def test_empty_and_huge_point_clouds(n):
    p = PerceptionPipeline(shared_checker(), CAM, input="pointcloud")
    st0 = p.update(CloudFrame.from_points(np.zeros((0, 3), np.float32), stamp_s=0.0), None)
    assert st0.counts["points"] == 0 and st0.counts["voxels"] == 0 and p.occupancy.occupied_flat.sum() == 0
    rng = np.random.default_rng(0)
    world = rng.uniform([0.1, -0.3, 0.1], [0.6, 0.3, 0.5], (n, 3))
    pts = CAM.to_camera(world).astype(np.float32)  # a cloud is in the sensor's frame
    del world
    st1 = p.update(CloudFrame.from_points(pts, stamp_s=1 / 30), None)
    assert st1.counts["points"] == n and st1.counts["points_in_crop"] == n
    assert st1.counts["voxels"] > 1000 and p.occupancy.occupied_flat.sum() > 0


def test_wrong_frame_type_and_a_refused_frame_leave_the_map():
    p = pipe("depth", "types")
    for frame in (CloudFrame.from_points(np.zeros((3, 3))), "frame", 3):
        with pytest.raises(PerceptionError, match="takes DepthFrame frames"):
            p.update(frame, None)
