"""The raw point-cloud input (the first row of the paper's update-rate comparison): no crop box, no voxel
grid, one ray per point; it keeps the pipeline's promises (a vacated cell is freed, the robot is filtered
out, an obstacle gives the expected clearance) and differs from the filtered cloud where it should."""

from __future__ import annotations

import numpy as np
import pytest

from _perception_util import HOME, camera, checker, renderer, robot, shared_checker
from hrieval.perception.noise import NoiseModel
from hrieval.perception.pipeline import INPUTS, PerceptionPipeline
from hrieval.perception.sensor import SyntheticKinect
from hrieval.scene.shapes import Box, Sphere


@pytest.fixture(scope="module")
def cam():
    return camera("NFOV_2X2BINNED")


@pytest.fixture(scope="module")
def sensor(cam):
    return SyntheticKinect(renderer(cam, with_robot=False), noise=None)


def _cloud(sensor, k, shapes, q=None):
    return sensor.cloud_frame(sensor.depth_frame(k, q, shapes))


def test_raw_cloud_is_one_of_the_three_inputs():
    assert INPUTS == ("depth", "pointcloud", "raw_pointcloud")


def test_raw_cloud_traces_one_ray_per_point_without_crop_or_voxel(cam, sensor):
    hand = (Sphere("hand", np.array([0.35, 0.0, 0.35]), 0.06),)
    raw = PerceptionPipeline(shared_checker(), cam, input="raw_pointcloud")
    filt = PerceptionPipeline(shared_checker(), cam, input="pointcloud")
    for k in range(4):
        f = _cloud(sensor, k, hand)
        a, b = raw.update(f, None), filt.update(f, None)
    # every return gets its own ray (the filtered cloud: one per voxel and one per cell a ray leaves through)
    assert a.counts["clear_rays"] == a.counts["returns"] > 3 * (b.counts["voxels"] + b.counts["clear_rays"])
    assert a.counts["ray_visits"] > 3 * b.counts["ray_visits"]  # 4.1 M vs 1.2 M measured
    assert "crop" not in a.stages and "voxel" not in a.stages and {"crop", "voxel"} <= set(b.stages)
    # the same points in the map: the same occupied cells, up to the voxel centroid vs point cell
    ra, fb = raw.occupancy.occupied(), filt.occupancy.occupied()
    assert ra.sum() > 10 and (ra & fb).sum() >= 0.9 * fb.sum()


def test_raw_cloud_frees_vacated_cells_and_filters_the_robot(cam, sensor):
    pipe = PerceptionPipeline(shared_checker(), cam, input="raw_pointcloud")
    hand = (Sphere("hand", np.array([0.35, 0.0, 0.35]), 0.06),)
    for k in range(8):
        pipe.update(_cloud(sensor, k, hand), None)
    was = pipe.occupancy.occupied().copy()
    assert was.sum() > 10
    for k in range(pipe.config.occupancy.frames_to_free + 1):
        pipe.update(_cloud(sensor, 8 + k, ()), None)
    assert not (pipe.occupancy.occupied() & was).any()
    sensor_robot = SyntheticKinect(renderer(cam), noise=NoiseModel(seed=3))
    q = HOME + np.array([0.8, 0.35, -0.4, 0.6, 0.9, 1.2]) * 0.5
    st = pipe.update(_cloud(sensor_robot, 40, (), q), q)
    assert st.counts["self_filtered"] > 0


def test_raw_cloud_obstacle_gives_the_expected_clearance(cam, sensor):
    box = Box("box", np.array([0.30, 0.30, 0.12]), np.array([0.07, 0.07, 0.07]))
    reference = checker(extra=(box,))
    perceived = shared_checker()
    pipe = PerceptionPipeline(perceived, cam, input="raw_pointcloud")
    for k in range(4):
        pipe.update(_cloud(sensor, k, (box,)), None)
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
    diff = got.clearance - ref.clearance[box_decides]
    assert np.all(np.abs(diff) <= pipe.spec.resolution + 1e-6), (diff.min(), diff.max())
    perceived.set_dynamic_field(None)
