"""The pipeline's promises: vacated cells become free within a bounded number of frames, the robot and the
phone never enter the map while moving, and an obstacle seen by the camera gives the checker the expected
clearance (within one cell)."""

from __future__ import annotations

import numpy as np
import pytest

from _perception_util import HOME, UP, camera, checker, renderer, robot, shared_checker
from hrieval.perception.noise import NoiseModel
from hrieval.perception.pipeline import PerceptionPipeline
from hrieval.perception.sensor import SyntheticKinect
from hrieval.scene.shapes import Box, Sphere

INPUTS = ("depth", "pointcloud")


@pytest.fixture(scope="module")
def cam():
    return camera("NFOV_2X2BINNED")  # 320x288: same geometry as NFOV unbinned, a quarter of the pixels


@pytest.fixture(scope="module")
def sensor_no_robot(cam):
    return SyntheticKinect(renderer(cam, with_robot=False), noise=None)


@pytest.fixture(scope="module")
def sensor_robot(cam):
    return SyntheticKinect(renderer(cam), noise=NoiseModel(seed=3))


def _frame(sensor, k, q, shapes, kind):
    f = sensor.depth_frame(k, q, shapes)
    return sensor.cloud_frame(f) if kind == "pointcloud" else f


@pytest.mark.parametrize("kind", INPUTS)
def test_cells_a_person_leaves_are_free_again_within_bounded_frames(kind, cam, sensor_no_robot):
    pipe = PerceptionPipeline(shared_checker(), cam, input=kind)
    hand = (Sphere("hand", np.array([0.35, 0.0, 0.35]), 0.06),)
    for k in range(8):  # saturate the hand's cells
        pipe.update(_frame(sensor_no_robot, k, None, hand, kind), None)
    was = pipe.occupancy.occupied().copy()
    assert was.sum() > 10
    bound = pipe.config.occupancy.frames_to_free
    for k in range(bound + 1):
        pipe.update(_frame(sensor_no_robot, 8 + k, None, (), kind), None)
        if k + 1 < bound:  # clamping bounds the memory from below too: not free before `bound` frames
            assert (pipe.occupancy.occupied() & was).any()
    assert not (pipe.occupancy.occupied() & was).any()
    assert pipe.field.occupied_count == 0


@pytest.mark.parametrize("kind", INPUTS)
def test_robot_and_phone_never_appear_in_the_map_while_moving(kind, cam, sensor_robot):
    model, _ = robot()
    pipe = PerceptionPipeline(shared_checker(), cam, input=kind)
    for k in range(24):
        t = k / 30.0
        q = HOME + np.array([0.8, 0.35, -0.4, 0.6, 0.9, 1.2]) * np.sin(2 * np.pi * 0.7 * t)
        st = pipe.update(_frame(sensor_robot, k, q, (), kind), q)
        assert st.counts["self_filtered"] > 0  # the robot is in view and was removed
        assert st.counts["occupied"] == 0, f"frame {k}: {st.counts}"
    res = pipe.checker.check(np.stack([HOME, UP]))
    assert res.valid.all()


@pytest.mark.parametrize("kind", INPUTS)
def test_obstacle_in_view_gives_the_expected_clearance(kind, cam, sensor_no_robot):
    box = Box("box", np.array([0.30, 0.30, 0.12]), np.array([0.07, 0.07, 0.07]))
    reference = checker(extra=(box,))
    perceived = shared_checker()
    pipe = PerceptionPipeline(perceived, cam, input=kind)
    for k in range(4):
        pipe.update(_frame(sensor_no_robot, k, None, (box,), kind), None)
    # Robot states whose spheres all lie on the camera's side of the box's front face (the face it sees).
    rng = np.random.default_rng(0)
    model, _ = robot()
    q = np.clip(HOME + rng.normal(scale=0.6, size=(3000, 6)), model.lower, model.upper)
    ref = reference.check(q)
    table_only = checker().check(q)
    centres = pipe.self_filter.centres_batch(q)
    facing = (centres[:, :, 1] < box.center[1] - box.half_extents[1]).all(axis=1)
    box_decides = ref.valid & table_only.valid & (ref.clearance < table_only.clearance - 1e-6) & facing
    assert box_decides.sum() >= 20
    got = perceived.check(q[box_decides])
    h = pipe.spec.resolution
    diff = got.clearance - ref.clearance[box_decides]
    assert np.all(np.abs(diff) <= h + 1e-6), (diff.min(), diff.max())
    perceived.set_dynamic_field(None)


def test_ray_cache_agrees_with_ray_stepping(cam, sensor_robot):
    """The fixed-sensor ray cache gives (nearly) the same map as stepping every ray with the DDA."""
    from hrieval.perception.pipeline import PerceptionConfig

    model, _ = robot()
    hand = (Sphere("hand", np.array([0.35, 0.05, 0.30]), 0.06),)
    maps = []
    for cache in (True, False):
        pipe = PerceptionPipeline(shared_checker(), cam, input="pointcloud", config=PerceptionConfig(ray_cache=cache))
        for k in range(6):
            q = HOME + 0.2 * np.sin(k / 3.0)
            pipe.update(sensor_robot.cloud_frame(sensor_robot.depth_frame(k, q, hand if k < 3 else ())), q)
        assert (pipe._cloud.cache is not None) == cache
        maps.append((pipe.occupancy.log_odds != 0, pipe.occupancy.occupied_flat.astype(bool)))
    (known_a, occ_a), (known_b, occ_b) = maps
    assert (known_a & known_b).sum() / (known_a | known_b).sum() > 0.97
    assert (occ_a == occ_b).all()
