"""``hrieval sense`` as a library call: run the perception pipeline over synthetic or recorded frames and
report the scene update rate and every stage's time.

Synthetic run (:class:`SenseScene`): the experiment's table, the floor and a wall behind the scene, the
person following a script (default: :func:`~hrieval.perception.motion.default_script` in the experiment's
posture) and the UR3 with the phone
moving back and forth between the starts of the experiment's two manoeuvres (minimum-jerk in joint space,
4 s per leg), seen by a synthetic Azure Kinect (NFOV unbinned, default pose) with noise. The checker's
static world is the table only: the person is known to the checker only through perception.

Recorded run: depth images (or PointCloud2) of a bag, with the camera from CameraInfo and TF and the
robot's joint state from JointState (no self filter if the bag has none). Frames missing from a bag's
stream (a stamp gap of more than 1.5 periods, up to ``MAX_DROP_GAP_S``) are counted as dropped; a longer
gap (a paused recording, bags joined together) is reported as a gap, not as frames. Frames whose stamp the
pipeline refuses (:mod:`.stamps`) are counted as rejected.

The first ``warmup`` processed frames (numba compilation, caches) are left out of the statistics; a run with
no more processed frames than that keeps them in and says so in its notes.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from hrieval.collision.checker import CollisionChecker
from hrieval.errors import PerceptionError
from hrieval.perception.camera import CameraModel
from hrieval.perception.frames import CloudFrame, DepthFrame
from hrieval.perception.motion import PersonMotion, PersonScript, default_script, min_jerk
from hrieval.perception.noise import NoiseModel
from hrieval.perception.pipeline import INPUTS, InputKind, PerceptionConfig, PerceptionPipeline
from hrieval.perception.render import SceneRenderer
from hrieval.perception.sensor import SyntheticKinect, cloud_of_depth
from hrieval.perception.timing import StageSummary
from hrieval.scene.shapes import Box
from hrieval.scene.world import Table, World

if TYPE_CHECKING:
    from hrieval.perception.bag import BagFrame, BagReader

SENSE_REPORT_VERSION = 1
#: Longest stamp gap of a bag counted as dropped frames, seconds; a longer one is reported as a gap.
MAX_DROP_GAP_S = 1.0
#: Gaps listed in a report (all are counted).
MAX_GAPS_LISTED = 20


class SenseScene:
    """The synthetic dynamic scene of an experiment: robot trajectory, person motion, sensor."""

    def __init__(
        self,
        experiment: str = "E2",
        *,
        seed: int = 0,
        script: PersonScript | None = None,
        camera: CameraModel | None = None,
        noise: NoiseModel | None = None,
        drop_rate: float = 0.0,
        resolution_m: float = 0.02,
        encoding: Literal["16UC1", "32FC1"] = "16UC1",
    ) -> None:
        from hrieval.planning.experiment import setup_experiment
        from hrieval.robot.kinematics import Kinematics

        setup = setup_experiment(experiment)
        self.experiment = setup.experiment
        self.model = setup.model
        self.spheres = setup.spheres
        exp = setup.experiment
        self.script = script if script is not None else default_script(exp.posture, placement=exp.placement, seed=seed)
        self.motion = PersonMotion(self.script)
        self.waypoints = np.stack([q.start for q in setup.queries])
        self.camera = camera if camera is not None else CameraModel.azure_kinect()
        table = Table().shape()
        floor_z = exp.placement.floor_z
        floor = Box("floor", np.array([0.5, 0.0, floor_z - 0.01]), np.array([4.0, 4.0, 0.01]))
        # The lab wall facing the camera, 1.6 m behind the robot: rays without a return clear nothing.
        wall = Box("wall", np.array([0.5, 1.6, 0.5]), np.array([4.0, 0.01, 2.0]))
        attached = self.spheres.attached
        self.renderer = SceneRenderer(
            self.camera, model=self.model, attached=attached, static_shapes=(table, floor, wall)
        )
        self.sensor = SyntheticKinect(
            self.renderer,
            noise=NoiseModel(seed=seed) if noise is None else noise,
            encoding=encoding,
            drop_rate=drop_rate,
            seed=seed,
        )
        self.checker = CollisionChecker(self.model, self.spheres, World((table,)), resolution=resolution_m)
        self._kin = Kinematics(self.model, [a.link for a in attached] or ["tool0"])
        self._phone = attached[0] if attached else None

    def q(self, t: float) -> np.ndarray:
        """(dof,) robot joint state at time t: min-jerk legs of 4 s between the manoeuvre starts."""
        leg = 4.0
        n = len(self.waypoints)
        i = int(t // leg)
        a, b = self.waypoints[i % n], self.waypoints[(i + 1) % n]
        return a + min_jerk((t - i * leg) / leg) * (b - a)

    def phone_position(self, t: float) -> np.ndarray:
        """(3,) world centre of the phone (tool0 if there is none) at time t."""
        link = self._phone.link if self._phone else "tool0"
        T = self._kin.poses(self.q(t)[None], [link])[0, 0]
        if self._phone is not None:
            T = T @ self._phone.link_T_box
        return T[:3, 3]

    def frame(self, k: int) -> tuple[float, np.ndarray, tuple, DepthFrame | None]:
        """(t, q, person shapes, depth frame or None if dropped) of frame k."""
        t = k / self.camera.fps
        q = self.q(t)
        shapes = self.motion.shapes(t, phone=self.phone_position)
        return t, q, shapes, self.sensor.depth_frame(k, q, shapes)


@dataclass(frozen=True)
class SenseReport:
    """What ``hrieval sense`` prints and stores."""

    source: str
    """"synthetic:<experiment>" or "bag:<path>"."""
    input: str
    frames: int
    """Frames in the stream, dropped ones included."""
    processed: int
    dropped: int
    update_rate_hz: float
    """1 / median total update time."""
    stages: tuple[StageSummary, ...]
    render_fps: float | None
    """Synthetic frames rendered per second (rendering + noise + encoding), None for bags."""
    records: tuple[dict, ...] = field(repr=False)
    """Per-frame, per-stage timings (long format) for the result store."""
    config: dict = field(default_factory=dict)
    bag_written: str | None = None
    version: int = SENSE_REPORT_VERSION
    rejected: int = 0
    """Frames whose stamp was refused (not finite, backwards, or a jump beyond the bound): nothing updated."""
    gaps: int = 0
    """Stamp jumps of a bag longer than ``MAX_DROP_GAP_S`` (or backwards), not counted as dropped frames."""
    gap_list: tuple[tuple[float, float], ...] = ()
    """(stamp before the gap, jump) in seconds, the first ``MAX_GAPS_LISTED`` gaps."""
    notes: tuple[str, ...] = ()
    """What the reader of the table should know (warm-up frames kept in the statistics, ...)."""

    def stage(self, name: str) -> StageSummary:
        for s in self.stages:
            if s.stage == name:
                return s
        raise PerceptionError(f"no stage {name!r}; stages: {', '.join(s.stage for s in self.stages)}")

    def table(self) -> str:
        """The text ``hrieval sense`` prints: update rate, frames, then median and p95 of every stage."""
        lines = [
            f"{self.source}  input={self.input}  frames={self.frames} processed={self.processed} "
            f"dropped={self.dropped}" + (f" rejected={self.rejected}" if self.rejected else ""),
            f"scene update rate {self.update_rate_hz:.1f} Hz"
            + (f"   synthetic rendering {self.render_fps:.0f} frames/s" if self.render_fps else ""),
            f"{'stage':14s}{'median ms':>11s}{'p95 ms':>9s}",
        ]
        lines += [f"{s.stage:14s}{s.median_ms:11.2f}{s.p95_ms:9.2f}" for s in self.stages]
        if self.gaps:
            shown = ", ".join(f"{j:+.3f} s after {t:.3f} s" for t, j in self.gap_list)
            more = f" (first {len(self.gap_list)} listed)" if self.gaps > len(self.gap_list) else ""
            lines.append(f"{self.gaps} stamp gap(s) in the bag, not counted as dropped frames{more}: {shown}")
        lines += [f"note: {n}" for n in self.notes]
        if self.bag_written:
            lines.append(f"frames written to {self.bag_written}")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["stages"] = [asdict(s) for s in self.stages]
        return d


def _report(
    pipe: PerceptionPipeline,
    source: str,
    render_fps,
    bag_written,
    warmup: int,
    *,
    missing: int = 0,
    gaps: list[tuple[float, float]] | None = None,
    gap_count: int = 0,
) -> SenseReport:
    processed = pipe.frames - pipe.dropped - pipe.rejected
    notes = []
    skip = warmup
    if processed == 0:
        notes.append(f"no frame was processed ({pipe.dropped + missing} dropped, {pipe.rejected} rejected): no times")
    elif processed <= warmup:
        skip = 0
        notes.append(
            f"only {processed} frame(s) processed, not more than the {warmup} warm-up frames: the statistics "
            "include them (the first frames include compilation); run more frames for steady-state times"
        )
    if pipe.rejected:
        notes.append(
            f"{pipe.rejected} frame(s) rejected for their stamp (not finite, backwards or a jump); map unchanged"
        )
    stages = tuple(pipe.log.summary(skip=skip))
    total = next((s for s in stages if s.stage == "total"), None)
    rate = 1e3 / total.median_ms if total and total.median_ms > 0 else 0.0
    cfg = asdict(pipe.config)
    cfg.update(grid_shape=list(pipe.spec.shape), grid_origin=list(pipe.spec.origin), camera_mode=pipe.camera.mode)
    return SenseReport(
        source,
        pipe.input,
        pipe.frames + missing,
        processed,
        pipe.dropped + missing,
        rate,
        stages,
        render_fps,
        tuple(pipe.log.records()),
        cfg,
        bag_written,
        rejected=pipe.rejected,
        gaps=gap_count,
        gap_list=tuple(gaps or ()),
        notes=tuple(notes),
    )


def _check_counts(frames: int | None, warmup: int) -> None:
    if frames is not None and (isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1):
        raise PerceptionError(
            f"frames must be a whole number >= 1; got {frames!r} (without a count a bag is read to its end)"
        )
    if isinstance(warmup, bool) or not isinstance(warmup, (int, np.integer)) or warmup < 0:
        raise PerceptionError(f"warmup must be a whole number of frames >= 0; got {warmup!r}")


def run_sense(
    experiment: str = "E2",
    input: InputKind = "depth",
    frames: int | None = 300,
    *,
    bag: str | Path | None = None,
    write_bag: str | Path | None = None,
    seed: int = 0,
    config: PerceptionConfig = PerceptionConfig(),
    noise: NoiseModel | None = None,
    drop_rate: float = 0.0,
    warmup: int = 3,
    world_frame: str = "base_link",
    world_T_cam: np.ndarray | None = None,
) -> SenseReport:
    """Run the perception pipeline over ``frames`` synthetic frames of ``experiment`` (or over a bag).

    ``write_bag``: also write the rendered frames (depth, camera info, TF, joint states) to this new bag
    (``.bag``: ROS 1, else a ROS 2 folder). ``warmup`` frames are left out of the statistics (compilation,
    caches) unless no more than that were processed (the report's notes say so). ``frames`` (>= 1) limits a
    bag run too (None: all; a synthetic run: 300). For a bag, the camera's pose comes from TF
    (``world_frame`` to the image's frame, e.g. a calibrated ``base_link -> depth_camera_link``) or, for a
    recording without that link, from ``world_T_cam`` (4, 4).
    """
    if input not in INPUTS:
        raise PerceptionError(f"unknown input {input!r}; valid inputs: {', '.join(INPUTS)}")
    _check_counts(frames, warmup)
    if bag is not None:
        return _run_bag(Path(bag), input, frames, config, warmup, experiment, world_frame, world_T_cam)
    frames = 300 if frames is None else int(frames)
    scene = SenseScene(experiment, seed=seed, noise=noise, drop_rate=drop_rate, resolution_m=config.resolution_m)
    pipe = PerceptionPipeline(scene.checker, scene.camera, input=input, config=config)
    writer = None
    if write_bag is not None:
        from hrieval.perception.bag import BagWriter

        writer = BagWriter(write_bag, scene.camera, joint_names=scene.model.joint_names).__enter__()
    render_s = []
    try:
        for k in range(frames):
            t0 = time.perf_counter()
            t, q, _shapes, depth = scene.frame(k)
            frame: DepthFrame | CloudFrame | None = depth
            if depth is not None and input in ("pointcloud", "raw_pointcloud"):
                frame = scene.sensor.cloud_frame(depth)
            render_s.append(time.perf_counter() - t0)
            pipe.update(frame, q)
            if writer is not None and depth is not None:
                writer.write(depth, q=q)
    finally:
        if writer is not None:
            writer.__exit__(None, None, None)
    fps = 1.0 / float(np.median(render_s[warmup:] or render_s)) if render_s else None
    return _report(pipe, f"synthetic:{scene.experiment.name}", fps, str(write_bag) if write_bag else None, warmup)


def _run_bag(
    path: Path,
    input: InputKind,
    frames: int | None,
    config: PerceptionConfig,
    warmup: int,
    experiment: str,
    world_frame: str,
    world_T_cam: np.ndarray | None,
) -> SenseReport:
    from hrieval.perception.bag import BagReader
    from hrieval.planning.experiment import setup_experiment

    reader = BagReader(path, world_frame=world_frame, world_T_cam=world_T_cam)
    setup = setup_experiment(experiment)
    checker = CollisionChecker(setup.model, setup.spheres, World((Table().shape(),)), resolution=config.resolution_m)
    names = setup.model.joint_names
    pipe = None
    count = 0
    gaps = _StampGaps()
    for bf in reader.frames():
        if not _bag_frame_wanted(bf, input, reader):
            continue
        if pipe is None:
            pipe = PerceptionPipeline(checker, _bag_camera(path, reader, bf, input), input=input, config=config)
        q = _bag_q(bf, names)
        before = pipe.last_stamp_s
        st = pipe.update(_bag_input(bf, input, pipe.camera), q)
        if not st.rejected and before is not None:
            gaps.add(before, st.stamp_s - before, 1.0 / pipe.camera.fps)
        count += 1
        if frames and count >= frames:
            break
    if pipe is None:
        raise PerceptionError(f"bag {path} has no frames for the {input} input")
    return _report(
        pipe, f"bag:{path}", None, None, warmup, missing=gaps.missing, gaps=gaps.listed, gap_count=gaps.count
    )


def _bag_frame_wanted(bf: BagFrame, input: InputKind, reader: BagReader) -> bool:
    """Whether a bag frame feeds ``input``: a depth image for depth, a cloud for clouds when the bag has any."""
    if input == "depth" and bf.depth is None:
        return False
    return not (input in ("pointcloud", "raw_pointcloud") and bf.cloud is None and reader.cloud_topic is not None)


def _bag_camera(path: Path, reader: BagReader, bf: BagFrame, input: InputKind) -> CameraModel:
    """The camera of a bag run: from its CameraInfo, or for a cloud-only bag the first cloud's pose."""
    camera = reader.camera
    if camera is None and input == "depth":
        raise PerceptionError(f"bag {path}: no CameraInfo on {reader.info_topic or 'any topic'}")
    if camera is None:  # a cloud-only bag: the cloud carries its own pose; intrinsics are not used
        assert bf.cloud is not None  # BagReader yields a depth frame only after its CameraInfo
        camera = CameraModel.azure_kinect(world_T_cam=bf.cloud.world_T_sensor)
    return camera


def _bag_q(bf: BagFrame, names: tuple[str, ...]) -> np.ndarray | None:
    """The robot's joint vector (in ``names`` order) of a bag frame, None without a joint state naming them all."""
    if bf.q is None or not bf.joint_names:
        return None
    try:
        return np.array([bf.q[bf.joint_names.index(n)] for n in names])
    except ValueError:
        return None


def _bag_input(bf: BagFrame, input: InputKind, camera: CameraModel) -> DepthFrame | CloudFrame | None:
    """What the pipeline is given for a bag frame: its depth image, its cloud, or a cloud made of its depth."""
    if input == "depth":
        return bf.depth
    if bf.cloud is not None:
        return bf.cloud
    assert bf.depth is not None  # a BagFrame holds a depth image or a cloud
    return cloud_of_depth(bf.depth, camera)


@dataclass
class _StampGaps:
    """Stamp jumps of a bag: frames missing from the stream, and gaps too long to count as dropped frames."""

    missing: int = 0
    count: int = 0
    listed: list[tuple[float, float]] = field(default_factory=list)

    def add(self, before: float, jump: float, period: float) -> None:
        # Counted, never materialised: a gap of 1e5 s is one number, not 3 million dropped-frame records.
        if 1.5 * period < jump <= MAX_DROP_GAP_S:
            self.missing += int(round(jump / period)) - 1
        elif jump > MAX_DROP_GAP_S or jump < 0:
            self.count += 1
            if len(self.listed) < MAX_GAPS_LISTED:
                self.listed.append((before, jump))
