"""Per-frame, per-stage timing of the perception pipeline (the paper's Fig. 9), as plain records.

Every :meth:`PerceptionPipeline.update` returns a :class:`StageTimes`; a :class:`TimingLog` keeps them and
summarises each stage by median and 95th percentile. :meth:`TimingLog.records` gives the long format the
result store takes (one row per frame and stage: frame, stamp, input, stage, seconds).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class StageTimes:
    """Timing of one frame's update."""

    frame: int
    """Index of the frame in the stream (dropped frames included)."""
    stamp_s: float
    input: str
    """"depth" or "pointcloud"."""
    stages: dict[str, float]
    """Stage name -> wall time, seconds, in pipeline order."""
    counts: dict[str, int] = field(default_factory=dict)
    """Sizes seen by the stages (points in the crop box, hits, occupied cells, ...)."""
    dropped: bool = False
    """True when no frame arrived (nothing was updated)."""
    rejected: str = ""
    """Why the frame was refused ("" when it was not): its stamp was not finite, went backwards or jumped
    too far (see :mod:`hrieval.perception.stamps`); nothing was updated."""

    @property
    def total_s(self) -> float:
        return float(sum(self.stages.values()))


@dataclass(frozen=True)
class StageSummary:
    stage: str
    median_ms: float
    p95_ms: float
    mean_ms: float
    frames: int


class Stopwatch:
    """Collects named stage durations (perf_counter) for one frame."""

    def __init__(self) -> None:
        self.stages: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.stages[name] = self.stages.get(name, 0.0) + time.perf_counter() - t0


class TimingLog:
    """All frames' StageTimes of a run."""

    def __init__(self) -> None:
        self.frames: list[StageTimes] = []

    def add(self, st: StageTimes) -> None:
        self.frames.append(st)

    @property
    def dropped(self) -> int:
        return sum(1 for f in self.frames if f.dropped)

    @property
    def rejected(self) -> int:
        return sum(1 for f in self.frames if f.rejected)

    @property
    def processed(self) -> list[StageTimes]:
        return [f for f in self.frames if not f.dropped and not f.rejected]

    def stage_names(self) -> list[str]:
        names: dict[str, None] = {}
        for f in self.processed:
            names.update(dict.fromkeys(f.stages))
        return list(names)

    def summary(self, *, skip: int = 0) -> list[StageSummary]:
        """Median / p95 / mean per stage and for the total, over processed frames after the first ``skip``."""
        frames = self.processed[skip:]
        out = []
        for name in [*self.stage_names(), "total"]:
            vals = np.array([f.total_s if name == "total" else f.stages.get(name, 0.0) for f in frames]) * 1e3
            if len(vals):
                out.append(
                    StageSummary(
                        name, float(np.median(vals)), float(np.percentile(vals, 95)), float(vals.mean()), len(vals)
                    )
                )
        return out

    def records(self) -> list[dict]:
        """Long-format rows: frame, stamp_s, input, stage, seconds (dropped frames: stage "dropped", rejected
        ones: stage "rejected", 0 s)."""
        rows = []
        for f in self.frames:
            if f.dropped or f.rejected:
                stage = "dropped" if f.dropped else "rejected"
                rows.append({"frame": f.frame, "stamp_s": f.stamp_s, "input": f.input, "stage": stage, "seconds": 0.0})
                continue
            for name, sec in f.stages.items():
                rows.append({"frame": f.frame, "stamp_s": f.stamp_s, "input": f.input, "stage": name, "seconds": sec})
        return rows
