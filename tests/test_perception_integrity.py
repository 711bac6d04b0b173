"""One bad frame must not change the perceived world for good (issue 16): a frame stamped 1e300, NaN, or
backwards is rejected and counted with the map untouched; a frame's own camera pose is that frame's only; a
camera matrix of zeros or NaN, a non-finite pose or joint state is refused with a PerceptionError.

Each test runs a frame sequence and checks the map before and after."""

from __future__ import annotations

import numpy as np
import pytest

from _perception_util import UP, camera, renderer, shared_checker
from hrieval.errors import HrievalError, PerceptionError
from hrieval.perception.camera import CameraModel, Intrinsics, look_at
from hrieval.perception.frames import DepthFrame
from hrieval.perception.pipeline import PerceptionConfig, PerceptionPipeline
from hrieval.perception.sensor import SyntheticKinect
from hrieval.perception.stamps import StampGuard, StampPolicy
from hrieval.scene.shapes import Sphere

FPS = 30.0
HAND = Sphere("hand", np.array([0.35, 0.05, 0.30]), 0.06)


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture(scope="module")
def scene():
    """Camera, one rendered frame with the hand (metres) and one of the scene without a return anywhere."""
    cam = camera("NFOV_2X2BINNED")
    sensor = SyntheticKinect(renderer(cam, with_robot=False), noise=None)
    hand = sensor.depth_m(0, None, (HAND,))
    return cam, sensor, hand


def _pipe(cam, *, clock=None, input="depth", **cfg) -> PerceptionPipeline:
    return PerceptionPipeline(shared_checker(), cam, input=input, config=PerceptionConfig(**cfg), clock=clock)


def _frame(sensor, depth_m, stamp, pose=None) -> DepthFrame:
    f = sensor.encode(depth_m, stamp)
    return DepthFrame(f.image, f.encoding, stamp, pose)


def _state(pipe):
    return pipe.occupancy.log_odds.copy(), int(pipe.occupancy.occupied_flat.sum())


def _see_hand(pipe, sensor, hand, frames=12, t0=0.0):
    for k in range(frames):
        st = pipe.update(_frame(sensor, hand, t0 + k / FPS), None)
        assert not st.rejected
    return t0 + (frames - 1) / FPS


@pytest.mark.parametrize("bad", [1e300, float("nan"), float("inf"), -float("inf"), -5.0, 200.0])
def test_a_bad_stamp_is_rejected_and_decay_goes_on(scene, bad):
    cam, sensor, hand = scene
    clock = FakeClock()
    pipe = _pipe(cam, clock=clock)
    t = _see_hand(pipe, sensor, hand)
    before, occupied = _state(pipe)
    assert occupied > 20
    st = pipe.update(_frame(sensor, hand * 0, bad), None)  # an empty frame with the bad stamp
    assert st.rejected and "stamp" in st.rejected
    after, occ_after = _state(pipe)
    np.testing.assert_array_equal(after, before)  # map untouched
    assert occ_after == occupied and pipe.rejected == 1 and pipe.last_stamp_s == pytest.approx(t)
    # Decay still runs on the good stamps: frames without any return, 1 s later half-decayed (occupied), after
    # decay_s (2 s) all back to unknown.
    nothing = np.zeros_like(hand)
    pipe.update(_frame(sensor, nothing, t + 1.0), None)
    assert _state(pipe)[1] == occupied
    pipe.update(_frame(sensor, nothing, t + 2.0 + 1e-3), None)
    assert _state(pipe)[1] == 0
    assert pipe.rejected == 1 and pipe.dropped == 0


def test_stamp_bound_follows_the_clock_and_equal_stamps_are_repeats():
    clock = FakeClock()
    g = StampGuard(StampPolicy(max_step_s=10.0), clock=clock)
    assert g.check(5.0).accepted
    assert g.check(5.0).accepted and g.check(5.0).dt_s == 0.0  # a repeat decays nothing
    assert not g.check(100.0).accepted  # 95 s later by its stamp, 0 s by the clock
    clock.t = 100.0
    v = g.check(100.0)  # the sensor really paused: 95 s on the clock too
    assert v.accepted and v.dt_s == pytest.approx(95.0)
    assert not g.check(99.0).accepted and "before" in g.check(99.0).reason
    assert g.rejected == 3
    with pytest.raises(PerceptionError, match="max_step_s"):
        StampPolicy(max_step_s=float("nan"))
    with pytest.raises(PerceptionError, match="resync_frames"):
        StampPolicy(resync_frames=0)


def test_a_stream_that_really_jumped_is_taken_after_resync_frames(scene):
    """A bag with a +1e5 s gap (or a sensor restarting at 0): the first frames after the jump are rejected,
    the third one, consistent with them, starts the new timeline; the old map fades over decay_s of the new
    one, it is not wiped by the jump."""
    cam, sensor, hand = scene
    pipe = _pipe(cam, clock=FakeClock())
    t = _see_hand(pipe, sensor, hand)
    before, occupied = _state(pipe)
    nothing = np.zeros_like(hand)
    per_frame = pipe.occupancy.decay_per(1 / FPS)
    for i, jump in enumerate((1e5, -t - 50.0)):
        start = pipe.last_stamp_s + jump
        sts = [pipe.update(_frame(sensor, nothing, start + k / FPS), None) for k in range(3)]
        assert [bool(s.rejected) for s in sts] == [True, True, False], jump
        assert sts[2].counts["stamp_resync"] == 1
        assert _state(pipe)[1] == occupied  # decayed by one frame period, not by the jump
        assert np.abs(_state(pipe)[0] - before).max() == pytest.approx((i + 1) * per_frame, rel=1e-3)
    assert pipe.rejected == 4 and pipe.stamps.resyncs == 2
    # an isolated bad stamp in between good ones never resyncs
    s = pipe.last_stamp_s
    for k in range(1, 10):
        pipe.update(_frame(sensor, nothing, 1e300 if k % 2 else s + k / FPS), None)
    assert pipe.stamps.resyncs == 2 and pipe.rejected == 9


def test_a_frames_own_pose_is_for_that_frame_only(scene):
    """Frame 1 carries a pose looking away from the workspace; frame 2 has none and is seen from the
    configured pose (on main it was seen from frame 1's pose: 0 points)."""
    cam, sensor, hand = scene
    ref = _pipe(cam)
    st_ref = ref.update(_frame(sensor, hand, 0.0), None)
    assert st_ref.counts["points_in_crop"] > 100
    away = look_at(np.array([0.35, -1.45, 1.05]), np.array([0.35, -5.0, 1.05]))
    for input in ("depth", "pointcloud"):
        pipe = _pipe(cam, input=input)
        f_away = _frame(sensor, hand, 0.0, away)
        f_plain = _frame(sensor, hand, 1 / FPS)
        if input == "pointcloud":
            f_away = sensor.cloud_frame(f_away)
            f_away = type(f_away)(**{**f_away.__dict__, "world_T_sensor": away})
            f_plain = sensor.cloud_frame(f_plain)
            f_plain = type(f_plain)(**{**f_plain.__dict__, "world_T_sensor": None})
        st_away = pipe.update(f_away, None)
        assert st_away.counts["points_in_crop"] == 0
        st = pipe.update(f_plain, None)
        assert st.counts["points_in_crop"] > 100, input
        if input == "depth":
            assert st.counts["points_in_crop"] == st_ref.counts["points_in_crop"]


@pytest.mark.parametrize(
    "K",
    [np.zeros(9), np.full(9, np.nan), np.array([500.0, 0, 160, 0, np.inf, 144, 0, 0, 1]), np.ones(4)],
    ids=["zeros", "nan", "inf", "four"],
)
def test_a_camera_matrix_of_zeros_or_nan_is_refused(K):
    with pytest.raises(PerceptionError, match="(intrinsics|K must be 9)"):
        CameraModel.from_camera_info(K, 320, 288, camera().world_T_cam)


def test_bad_intrinsics_size_fps_pose_and_joint_state_are_refused(scene):
    cam, sensor, hand = scene
    with pytest.raises(PerceptionError, match="intrinsics"):
        Intrinsics(0, 288, 100.0, 100.0, 1.0, 1.0)
    with pytest.raises(PerceptionError, match="frame rate"):
        CameraModel(cam.intrinsics, cam.world_T_cam, fps=float("nan"))
    bad_pose = cam.world_T_cam.copy()
    bad_pose[0, 3] = np.inf
    with pytest.raises(PerceptionError, match="finite"):
        CameraModel(cam.intrinsics, bad_pose)
    pipe = _pipe(cam)
    _see_hand(pipe, sensor, hand, frames=3)
    before, _ = _state(pipe)
    last = pipe.last_stamp_s
    for q, pose in [(None, bad_pose), (np.full(6, np.nan), None), (UP[:3], None)]:
        with pytest.raises(HrievalError, match="(finite|joint state)"):
            pipe.update(_frame(sensor, hand, last + 1 / FPS, pose), q)
        np.testing.assert_array_equal(_state(pipe)[0], before)
        assert pipe.last_stamp_s == last  # the refused frame did not advance the stamps
