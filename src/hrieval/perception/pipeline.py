"""The scene-perception pipeline: a sensor frame and the robot's joint state in, an updated occupancy map,
distance field and collision checker out, every stage timed.

Stages (the paper's Fig. 9 has crop box, type conversion and voxel grid of the PointCloud input):

- ``depth``:      convert -> self_filter -> project (hits) -> free_space -> occupancy -> distance -> publish
- ``pointcloud``: convert -> crop -> voxel -> self_filter -> insert (hits + rays) -> occupancy -> distance
  -> publish
- ``raw_pointcloud``: convert -> transform -> self_filter -> insert (a ray per point) -> occupancy -> distance
  -> publish: the unfiltered cloud, no crop box, no voxel grid (:mod:`.rawcloud`; the paper's 0.4 Hz row)

``publish`` hands the distance field to the checker (``checker.set_dynamic_field``), after which
``checker.check(q)`` reports validity and clearance against the table, any static obstacle and everything
perceived. The occupancy update also sets the robot's own volume free and lets occupied cells that no frame
observes decay to unknown over ``occupancy.decay_s`` seconds of frame stamps (see :mod:`.occupancy`).
A frame that does not arrive (``update(None, q)``) is counted as dropped and changes nothing; a frame whose
stamp is not finite, goes backwards or jumps too far (:mod:`.stamps`) is counted as rejected and changes
nothing; a malformed frame (or pose) raises :class:`~hrieval.errors.PerceptionError` saying what is accepted,
and changes nothing either.

A frame's ``world_T_sensor`` is the pose of that frame only: a frame without one is seen from the
configured camera pose (``camera.world_T_cam``), whatever pose an earlier frame carried.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, cast

import numpy as np

from hrieval.collision.checker import CollisionChecker
from hrieval.errors import PerceptionError, unknown_name
from hrieval.perception.camera import CameraModel, check_pose
from hrieval.perception.depthmap import DepthMapInput
from hrieval.perception.distance import FAR_M, CheckerLink, DistanceField
from hrieval.perception.frames import CloudFrame, DepthFrame
from hrieval.perception.occupancy import OccupancyGrid, OccupancyParams
from hrieval.perception.pointcloud import PointCloudInput
from hrieval.perception.rawcloud import RawCloudInput
from hrieval.perception.selffilter import SelfFilter
from hrieval.perception.stamps import StampGuard, StampPolicy
from hrieval.perception.timing import StageTimes, Stopwatch, TimingLog
from hrieval.perception.workspace import crop_box, reach_box, workspace_spec
from hrieval.scene.field import GridSpec

InputKind = Literal["depth", "pointcloud", "raw_pointcloud"]
INPUTS = ("depth", "pointcloud", "raw_pointcloud")


@dataclass(frozen=True)
class PerceptionConfig:
    """Settings of the perception pipeline (saved with every run)."""

    resolution_m: float = 0.02
    """Edge of the occupancy cells, metres."""
    margin_m: float = 0.10
    """The map covers the robot's reach plus this, metres."""
    table_top_z: float = 0.0
    """World z of the table top, metres."""
    crop_above_table_m: float = 0.02
    """Points lower than this above the table top are cropped (the table is a static obstacle)."""
    self_padding_m: float = 0.03
    """Padding of the robot's spheres in the self filter, metres."""
    free_margin_m: float | None = None
    """DepthMap input: a cell is free when the surface is this much beyond it (None: h sqrt(3)/2)."""
    occupancy: OccupancyParams = field(default_factory=OccupancyParams)
    far_m: float = FAR_M
    """Distance where nothing is perceived, metres."""
    publish: bool = True
    """Hand the distance field to the checker after every frame."""
    ray_cache: bool = True
    """PointCloud input: precompute the clear-only rays of a sensor that stays put (see ``pointcloud``)."""
    stamps: StampPolicy = field(default_factory=StampPolicy)
    """Which frame stamps are accepted (see :mod:`.stamps`)."""


class PerceptionPipeline:
    """Occupancy map + distance field of one camera, feeding a collision checker."""

    def __init__(
        self,
        checker: CollisionChecker,
        camera: CameraModel,
        *,
        input: InputKind = "depth",
        config: PerceptionConfig = PerceptionConfig(),
        spec: GridSpec | None = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        """``clock``: seconds, monotonic (default ``time.monotonic``); bounds how far stamps may jump."""
        if input not in INPUTS:
            raise PerceptionError(unknown_name("perception input", input, INPUTS))
        self.checker = checker
        self.camera = camera
        self.input = input
        self.config = config
        self.spec = (
            spec
            if spec is not None
            else workspace_spec(
                checker,
                resolution=config.resolution_m,
                margin_m=config.margin_m,
                table_top_z=config.table_top_z,
                crop_above_table_m=config.crop_above_table_m,
            )
        )
        self.crop_lo, self.crop_hi = crop_box(self.spec)
        self.occupancy = OccupancyGrid(self.spec, config.occupancy)
        self.self_filter = SelfFilter(checker.model, checker.spheres, padding_m=config.self_padding_m)
        self.field = DistanceField(self.spec, far_m=config.far_m)
        reach_lo, _ = reach_box(checker)
        self.link = (
            CheckerLink(checker, self.spec, far_m=config.far_m, down_to_z=float(reach_lo[2] - config.margin_m))
            if config.publish
            else None
        )
        if input == "depth":
            self._depth = DepthMapInput(
                camera, self.spec, self.crop_lo, self.crop_hi, free_margin_m=config.free_margin_m
            )
        elif input == "raw_pointcloud":
            self._raw = RawCloudInput(self.spec)
        else:
            self._cloud = PointCloudInput(self.spec, self.crop_lo, self.crop_hi, ray_cache=config.ray_cache)
        self.log = TimingLog()
        self.observed: Callable[[OccupancyGrid], None] | None = None
        """Called with the occupancy grid once a frame's observations are flagged (``flags``: 2 hit, 1 miss) and
        before they are integrated: what this frame alone saw (a ROS node stops a move on it at once)."""
        self._frame = 0
        self._has_field = False
        self._last_pose: np.ndarray | None = None
        self.stamps = StampGuard(config.stamps) if clock is None else StampGuard(config.stamps, clock=clock)

    # -- results ------------------------------------------------------------------------------------
    @property
    def frames(self) -> int:
        """Frames seen, dropped ones included."""
        return self._frame

    @property
    def dropped(self) -> int:
        return self.log.dropped

    @property
    def rejected(self) -> int:
        """Frames whose stamp was refused (the map was left as it was)."""
        return self.log.rejected

    @property
    def last_stamp_s(self) -> float | None:
        """Stamp of the latest accepted frame, seconds."""
        return self.stamps.last_s

    # -- the update ---------------------------------------------------------------------------------
    def update(self, frame: DepthFrame | CloudFrame | None, q_robot: np.ndarray | None) -> StageTimes:
        """Integrate one frame seen while the robot was at ``q_robot`` (dof,) (None: no self filter)."""
        index = self._frame
        self._frame += 1
        if frame is None:
            st = StageTimes(index, float("nan"), self.input, {}, dropped=True)
            self.log.add(st)
            return st
        expected = DepthFrame if self.input == "depth" else CloudFrame
        if not isinstance(frame, expected):
            raise PerceptionError(
                f"the {self.input} input takes {expected.__name__} frames; got {type(frame).__name__}"
            )
        q_robot = self._check_q(q_robot)
        stamp = frame.stamp_s
        guard = self.stamps
        saved = guard.snapshot()
        verdict = guard.check(stamp)
        if not verdict.accepted:
            st = StageTimes(index, _as_float(stamp), self.input, {}, rejected=verdict.reason)
            self.log.add(st)
            return st
        watch = Stopwatch()
        try:
            # ``frame`` is of the input's type (checked above).
            if self.input == "depth":
                counts = self._update_depth(cast(DepthFrame, frame), q_robot, watch)
            elif self.input == "raw_pointcloud":
                counts = self._update_raw(cast(CloudFrame, frame), q_robot, watch)
            else:
                counts = self._update_cloud(cast(CloudFrame, frame), q_robot, watch)
        except BaseException:
            # A malformed frame leaves the map and the stamp guard as they were.
            guard.restore(saved)
            self.occupancy.flags[:] = 0
            raise
        grid = self.occupancy
        dt = verdict.dt_s
        if verdict.reason == "resync":
            counts["stamp_resync"] = 1
        if self.observed is not None:
            self.observed(grid)
        with watch.stage("occupancy"):
            updated, changed, decayed = grid.apply(dt)
        counts.update(updated=updated, changed=changed, decayed=decayed)
        with watch.stage("distance"):
            if changed or not self._has_field:
                counts["occupied"] = self.field.update(grid.occupied_flat)
            else:
                counts["occupied"] = self.field.occupied_count
        if self.link is not None:
            with watch.stage("publish"):
                if changed or not self._has_field:
                    self.link.publish(self.field)
        self._has_field = True
        st = StageTimes(index, float(stamp), self.input, watch.stages, counts)
        self.log.add(st)
        return st

    def _check_q(self, q_robot) -> np.ndarray | None:
        if q_robot is None:
            return None
        dof = len(self.checker.model.joint_names)
        try:
            q = np.asarray(q_robot, dtype=np.float64)
        except (TypeError, ValueError):
            q = np.full(0, np.nan)
        if q.shape != (dof,) or not np.isfinite(q).all():
            raise PerceptionError(
                f"the robot's joint state must be {dof} finite positions (rad), or None for no self filter; "
                f"got {np.asarray(q_robot, dtype=object).tolist()!r}"[:300]
            )
        return q

    def _self_filter(self, q_robot: np.ndarray | None) -> None:
        if q_robot is None:
            self.occupancy.mask[:] = 0
        else:
            self.self_filter.mark(self.spec, q_robot, self.occupancy.mask)

    def _pose(self, frame: DepthFrame | CloudFrame) -> np.ndarray:
        """(4, 4) pose of this frame: its own (validated; the last one is remembered), else the camera's."""
        T = frame.world_T_sensor
        configured = self.camera.world_T_cam
        if T is None or T is configured:
            return configured
        if isinstance(T, np.ndarray) and T.shape == (4, 4):
            if np.array_equal(T, configured):
                return configured
            if self._last_pose is not None and np.array_equal(T, self._last_pose):
                return self._last_pose
        self._last_pose = check_pose(T).copy()
        return self._last_pose

    def _update_depth(self, frame: DepthFrame, q_robot, watch: Stopwatch) -> dict[str, int]:
        src, grid = self._depth, self.occupancy
        pose = self._pose(frame)
        if pose is self.camera.world_T_cam or np.array_equal(pose, self.camera.world_T_cam):
            src.set_camera(self.camera)
        elif not np.array_equal(pose, src.camera.world_T_cam):
            src.set_camera(CameraModel(**{**self.camera.__dict__, "world_T_cam": pose}))
        with watch.stage("convert"):
            depth = src.convert(frame)
        with watch.stage("self_filter"):
            self._self_filter(q_robot)
        with watch.stage("project"):
            inside, removed = src.hits(depth, grid)
        with watch.stage("free_space"):
            freed = src.free(depth, grid)
        return {"points_in_crop": inside, "self_filtered": removed, "free_marked": freed}

    def _update_cloud(self, frame: CloudFrame, q_robot, watch: Stopwatch) -> dict[str, int]:
        src, grid = self._cloud, self.occupancy
        pose = self._pose(frame)
        eye = pose[:3, 3]
        with watch.stage("convert"):
            xyz = src.convert(frame)
        with watch.stage("crop"):
            inside, ends, excl, n_out = src.crop(xyz, pose)
        with watch.stage("voxel"):
            cells, centroids = src.voxel(inside)
        with watch.stage("self_filter"):
            self._self_filter(q_robot)
            keep = grid.mask[cells] == 0
        with watch.stage("insert"):
            visits = src.insert(grid, eye, cells, keep, centroids, ends, excl)
        return {
            "points": int(xyz.shape[0]),
            "points_in_crop": int(inside.shape[0]),
            "voxels": int(len(cells)),
            "self_filtered": int(len(cells) - keep.sum()),
            "clear_rays": int(len(ends)),
            "ray_visits": visits,
        }

    def _update_raw(self, frame: CloudFrame, q_robot, watch: Stopwatch) -> dict[str, int]:
        src, grid = self._raw, self.occupancy
        pose = self._pose(frame)
        with watch.stage("convert"):
            xyz = src.convert(frame)
        with watch.stage("transform"):
            world, cells, inside = src.transform(xyz, pose)
        with watch.stage("self_filter"):
            self._self_filter(q_robot)
            keep = np.zeros(len(cells), dtype=np.bool_)
            keep[inside] = grid.mask[cells[inside]] == 0
        with watch.stage("insert"):
            visits = src.insert(grid, pose[:3, 3], world, cells, keep)
        return {
            "points": int(xyz.shape[0]),
            "points_in_crop": int(inside.sum()),  # no crop: the returns inside the map
            "returns": int(len(world)),
            "self_filtered": int(inside.sum() - keep.sum()),
            "clear_rays": int(len(world)),
            "ray_visits": visits,
        }

    def reset(self) -> None:
        """Forget the map (and remove the perceived obstacles from the checker)."""
        self.occupancy.clear()
        self.field = DistanceField(self.spec, far_m=self.config.far_m)
        self._has_field = False
        self.stamps.reset()
        if self.link is not None:
            self.link.clear()


def _as_float(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")
