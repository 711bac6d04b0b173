"""Observed scene-update rates beside capacities: the paper's raw cloud / filtered cloud / depth map
comparison (§5.2: 0.4 / 0.7 / 1.96 Hz).

The *capacity* of an input is 1 / (mean processing time of a frame): how often it could update the scene
if frames were waiting. The *observed* rate is what a running system gets: the sensor delivers a frame every
1/30 s, one worker takes the newest frame whenever it is free and updates the scene with it, so an update
can only start on a frame that has arrived: a worker faster than the sensor waits for it (0.02 s per frame:
30 Hz observed, 50 Hz capacity), and one whose times vary waits after its fast frames (0.02 and 0.2 s in
turn: 8.6 Hz observed, 9.1 Hz capacity). The rate of a live run, where planning and execution share the
loop with the scene updates, is the loop's own (:mod:`hrieval.report.dynamic`: updates per second of scene
time of each run).
:func:`paced_updates` plays that schedule in scene time with a given processing time per frame;
:func:`measure_update_rates` does it with the real pipeline on the synthetic frames of
:class:`~hrieval.perception.sense.SenseScene`, each frame's measured processing time advancing scene time
(rendering a frame is the sensor's work, not counted). Updates per second of scene time is the observed
rate.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import cast

import numpy as np

from hrieval.errors import PerceptionError

#: The paper's rows (§5.2), Hz: raw point cloud, PCL-filtered point cloud, depth map.
PAPER_RATES_HZ = {"raw_pointcloud": 0.4, "pointcloud": 0.7, "depth": 1.96}
#: The order of the paper's comparison.
RATE_INPUTS = ("raw_pointcloud", "pointcloud", "depth")


@dataclass(frozen=True)
class Update:
    start_s: float
    """Scene time the update started (a frame had arrived)."""
    frame: int
    """Index of the frame it used (the newest one)."""
    process_s: float


@dataclass(frozen=True)
class RateRow:
    input: str
    updates: int
    duration_s: float
    """Scene time of the run, seconds."""
    observed_hz: float
    """Updates per second of scene time."""
    capacity_hz: float
    """1 / mean processing time."""
    mean_ms: float
    median_ms: float
    frames_skipped: int
    """Frames the sensor delivered that no update used."""
    sensor_hz: float
    paper_hz: float | None = None

    def as_dict(self) -> dict:
        return asdict(self)


def paced_updates(
    process_s: Callable[[int], float], *, sensor_hz: float = 30.0, duration_s: float = 10.0
) -> list[Update]:
    """The updates of one worker fed by a sensor at ``sensor_hz`` over ``duration_s`` of scene time.

    ``process_s(k)`` updates the scene with frame k and returns its processing time, seconds (≥ 0). Frame k
    arrives at k / sensor_hz; a free worker takes the newest arrived frame, or waits for the next one.
    """
    if not (sensor_hz > 0 and math.isfinite(sensor_hz)):
        raise PerceptionError(f"sensor rate must be a finite rate > 0 Hz; got {sensor_hz!r}")
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise PerceptionError(f"duration must be a finite time > 0 s; got {duration_s!r}")
    out: list[Update] = []
    t, last = 0.0, -1
    while t < duration_s - 1e-9:
        k = int(math.floor(t * sensor_hz + 1e-9))
        if k <= last:  # the newest frame was used: wait for the next one
            k = last + 1
            t = k / sensor_hz
            if t >= duration_s - 1e-9:
                break
        p = float(process_s(k))
        if not (p >= 0 and math.isfinite(p)):
            raise PerceptionError(f"a processing time must be finite and >= 0 s; got {p!r} for frame {k}")
        out.append(Update(t, k, p))
        last = k
        t += p
    return out


def rate_row(input: str, updates: Sequence[Update], *, sensor_hz: float = 30.0, duration_s: float) -> RateRow:
    """Observed rate and capacity of a run's updates."""
    p = np.array([u.process_s for u in updates], dtype=np.float64)
    mean = float(p.mean()) if len(p) else math.nan
    frames = int(math.floor(duration_s * sensor_hz - 1e-9)) + 1
    return RateRow(
        input=input,
        updates=len(updates),
        duration_s=float(duration_s),
        observed_hz=len(updates) / duration_s,
        capacity_hz=1.0 / mean if mean > 0 else math.inf,
        mean_ms=mean * 1e3,
        median_ms=float(np.median(p)) * 1e3 if len(p) else math.nan,
        frames_skipped=max(0, frames - len(updates)),
        sensor_hz=float(sensor_hz),
        paper_hz=PAPER_RATES_HZ.get(input),
    )


def measure_update_rates(
    *,
    experiment: str = "E2",
    inputs: Sequence[str] = RATE_INPUTS,
    duration_s: float = 10.0,
    seed: int = 0,
    warmup: int = 3,
) -> list[RateRow]:
    """One row per input: the real pipeline on the synthetic frames of ``experiment``, paced as above.

    ``warmup`` frames per input are processed first and not counted (compilation, caches).
    """
    from hrieval.perception.pipeline import INPUTS, InputKind, PerceptionPipeline
    from hrieval.perception.sense import SenseScene

    for name in inputs:
        if name not in INPUTS:
            raise PerceptionError(f"unknown input {name!r}; valid inputs: {', '.join(INPUTS)}")
    rows = []
    for name in inputs:
        scene = SenseScene(experiment, seed=seed)
        pipe = PerceptionPipeline(scene.checker, scene.camera, input=cast(InputKind, name))  # checked above
        fps = float(scene.camera.fps)

        def process(k: int, scene=scene, pipe=pipe, name=name) -> float:
            _, q, _, depth = scene.frame(k)
            frame = scene.sensor.cloud_frame(depth) if depth is not None and name != "depth" else depth
            return pipe.update(frame, q).total_s

        for k in range(warmup):
            process(10_000 + k)  # far from the counted frames; the map is reset below
        pipe.reset()
        rows.append(rate_row(name, paced_updates(process, sensor_hz=fps, duration_s=duration_s), sensor_hz=fps,
                             duration_s=duration_s))  # fmt: skip
    return rows


def rates_markdown(rows: Sequence[RateRow]) -> str:
    """The comparison table (Markdown)."""
    lines = [
        "| input | updates | scene time (s) | observed (Hz) | capacity (Hz) | mean (ms) | median (ms) | frames skipped "
        "| paper (Hz) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        paper = f"{r.paper_hz:g}" if r.paper_hz is not None else "–"
        lines.append(
            f"| {r.input} | {r.updates} | {r.duration_s:g} | {r.observed_hz:.2f} | {r.capacity_hz:.2f} | "
            f"{r.mean_ms:.1f} | {r.median_ms:.1f} | {r.frames_skipped} | {paper} |"
        )
    return "\n".join(lines) + "\n"
