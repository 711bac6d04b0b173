"""Cells the camera cannot observe again do not stay occupied: the robot's own volume is set free every
frame, and occupied cells that no frame observes decay to unknown over ``OccupancyParams.decay_s``.

Without these a hand seen at the phone leaves occupied cells behind the phone (occluded) or against a
background that returns nothing, and every later plan through them fails."""

from __future__ import annotations

import numpy as np
import pytest

from _perception_util import camera, robot, shared_checker
from hrieval.errors import PerceptionError
from hrieval.perception.occupancy import OccupancyGrid, OccupancyParams
from hrieval.perception.pipeline import PerceptionConfig, PerceptionPipeline
from hrieval.perception.render import SceneRenderer
from hrieval.perception.sensor import SyntheticKinect
from hrieval.scene.field import GridSpec
from hrieval.scene.shapes import Box, Sphere

FPS = 30.0


def _grid(params: OccupancyParams = OccupancyParams()) -> OccupancyGrid:
    return OccupancyGrid(GridSpec(origin=(0.0, 0.0, 0.0), resolution=0.02, shape=(4, 4, 4)), params)


def _saturate(grid: OccupancyGrid, cells: np.ndarray, frames: int = 12) -> None:
    for _ in range(frames):
        grid.flags[cells] = 2
        grid.apply(1.0 / FPS)


def test_own_volume_is_free_after_one_frame():
    grid = _grid()
    cells = np.array([5, 6, 21])
    _saturate(grid, cells)
    assert grid.occupied_flat[cells].all()
    grid.mask[cells[:2]] = 2  # the robot moved into two of them
    grid.flags[cells] = 2  # even a hit there (a depth pixel on the robot's surface) does not count
    grid.apply(0.0)
    l_min = grid.params.log_odds[2]
    assert not grid.occupied_flat[cells[:2]].any()
    np.testing.assert_allclose(grid.log_odds[cells[:2]], l_min, rtol=1e-6)
    assert grid.occupied_flat[cells[2]]  # outside the robot: the hit counts


def test_unobserved_occupied_cells_decay_to_unknown_after_decay_s():
    params = OccupancyParams(decay_s=2.0)
    grid = _grid(params)
    strong, weak, seen, free = 1, 2, 3, 4
    _saturate(grid, np.array([strong, seen]))
    grid.flags[weak] = 2
    grid.flags[free] = 1
    grid.apply(0.0)  # weak: one hit; free: one miss
    l_hit, l_miss, _, l_max, _ = params.log_odds
    assert grid.log_odds[strong] == pytest.approx(l_max)
    dt = 0.1
    steps = round(params.decay_s / dt)
    for k in range(1, steps + 1):
        grid.flags[seen] = 1  # seen through every frame: cleared by misses, never decayed
        grid.apply(dt)
        t = k * dt
        assert grid.log_odds[strong] == pytest.approx(max(0.0, l_max * (1 - t / params.decay_s)), abs=2e-4)
        assert bool(grid.occupied_flat[strong]) == (k < steps), t
        assert bool(grid.occupied_flat[weak]) == (t < l_hit / l_max * params.decay_s - 1e-9), t
        assert bool(grid.occupied_flat[seen]) == (k < params.frames_to_free), k
    assert grid.log_odds[strong] == 0.0 and grid.log_odds[weak] == 0.0  # unknown, not free
    assert grid.log_odds[free] == pytest.approx(l_miss)  # a free cell does not decay (it is not occupied)
    assert not grid.known().reshape(-1)[strong]


def test_no_decay_keeps_unobserved_cells_and_bad_decay_is_refused():
    grid = _grid(OccupancyParams(decay_s=None))
    _saturate(grid, np.array([7]))
    for _ in range(100):
        grid.apply(1.0)
    assert grid.occupied_flat[7]
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(PerceptionError, match="decay_s"):
            OccupancyParams(decay_s=bad)


WALL = Box("wall", np.array([0.5, 1.6, 0.5]), np.array([4.0, 0.01, 2.0]))
HAND = Sphere("hand", np.array([0.35, 0.05, 0.30]), 0.05)
#: A plate between the camera and where the hand was: it hides the hand's cells once the hand has gone, as
#: the phone hides the cells behind it.
PLATE = Box("plate", np.array([0.35, -0.12, 0.36]), np.array([0.12, 0.005, 0.12]))


@pytest.mark.parametrize("kind", ["depth", "pointcloud"])
@pytest.mark.parametrize("background", ["occluded", "no_return"])
def test_cells_hidden_after_the_hand_left_are_forgotten(kind, background):
    """The hand is seen, then leaves; its cells are then hidden behind a plate (or the pixels behind them
    return nothing). With decay they are gone ``decay_s`` after the last hit; without, they stay."""
    cam = camera("NFOV_2X2BINNED")
    model, spheres = robot()
    static = (WALL,) if background == "occluded" else ()
    sensor = SyntheticKinect(SceneRenderer(cam, model=None, static_shapes=static), noise=None)
    pipes = {
        decay: PerceptionPipeline(
            shared_checker(), cam, input=kind, config=PerceptionConfig(occupancy=OccupancyParams(decay_s=decay))
        )
        for decay in (None, 1.0)
    }
    after = (PLATE,) if background == "occluded" else ()
    frames = 6 + int(1.0 * FPS) + 2
    for k in range(frames):
        shapes = (HAND,) if k < 6 else after
        f = sensor.depth_frame(k, None, shapes)
        if kind == "pointcloud":
            f = sensor.cloud_frame(f)
        for pipe in pipes.values():
            pipe.update(f, None)
        if k == 5:
            hand_cells = pipes[None].occupancy.occupied().copy()
            assert hand_cells.sum() > 10
    stale = (pipes[None].occupancy.occupied() & hand_cells).sum()
    assert stale > 0.5 * hand_cells.sum()  # what this guards against: most of the hand stays forever
    assert not (pipes[1.0].occupancy.occupied() & hand_cells).any()
    assert pipes[1.0].field.occupied_count == (pipes[1.0].occupancy.occupied_flat.sum())


def _distance_to(points: np.ndarray, shapes) -> np.ndarray:
    from hrieval.scene.shapes import Capsule

    best = np.full(len(points), np.inf)
    for s in shapes:
        if isinstance(s, Capsule):
            ab = s.b - s.a
            t = np.clip((points - s.a) @ ab / (ab @ ab), 0.0, 1.0)
            d = np.linalg.norm(points - s.a - t[:, None] * ab, axis=1) - s.radius
        else:
            d = np.linalg.norm(points - s.center, axis=1) - s.radius
        best = np.minimum(best, d)
    return best


@pytest.mark.parametrize(("kind", "decay"), [("depth", 2.0), ("pointcloud", 2.0), ("depth", None)])
def test_live_tracking_plan_after_the_touch_is_solved(kind, decay):
    """The issue's scenario: E1 in the live loop's scene, the robot holding the phone at the ready pose,
    the person's hand reaching and touching the phone (4.0–5.3 s) and retracting (until 6.1 s), scene updates
    at 10 Hz. The live scene has nothing behind the person, so the pixels behind where the arm was return
    nothing once it has gone. Then, at 9 s, a tracking plan to the reach point of Eqs. 6–7: solved, and no
    occupied cell left away from the person. Without decay (the old map) those cells stay, and the plan
    fails with INVALID_GOAL (the phone at the reach point is in the remembered arm) for the rest of the run.
    """
    from hrieval.live.reach import track_target
    from hrieval.live.records import MemorySink
    from hrieval.live.session import build_live
    from hrieval.planning.result import PoseGoal, Query

    loop, operator = build_live("E1", "RRTConnect", input=kind, iterations=1, sink=MemorySink())
    scene = loop.scene
    scene.pipeline = PerceptionPipeline(
        scene.checker, scene.pipeline.camera, input=kind,
        config=PerceptionConfig(occupancy=OccupancyParams(decay_s=decay)),
    )  # fmt: skip
    q = np.asarray(loop.driver.state().q, dtype=np.float64)
    s = operator.script
    assert s.reach_start_s + s.reach_s + s.hold_s + s.retract_s < 6.2  # the timing the docstring describes
    t_end = 9.0
    for k in range(int(t_end * 10) + 1):
        scene.update(k / 10.0, q)
    occupied = scene.pipeline.occupancy.occupied_centres()
    far = _distance_to(occupied, operator.shapes(t_end)) > 0.04
    target = track_target(operator.points(t_end)[loop.config.monitored], workspace=loop.config.workspace)
    goal = PoseGoal(np.asarray(target.position, float), np.asarray(target.orientation_xyzw, float))
    result = loop.context.plan(Query(start=q, goal=goal), "RRTConnect", time_limit=2.0, seed=0)
    scene.checker.set_dynamic_field(None)
    if decay is None:  # the failure this guards against
        assert far.sum() > 50
        assert result.status.name == "INVALID_GOAL", (result.status, result.reason)
        return
    assert far.sum() == 0, occupied[far][:10]
    assert result.status.name == "EXACT", (result.status, result.reason)
