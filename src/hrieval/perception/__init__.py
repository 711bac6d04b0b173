"""Perception: a synthetic or recorded depth camera -> occupancy map with free-space clearing -> distance
field -> the collision checker (paper Section 5.2).

Modules follow the data flow: ``camera`` (Azure Kinect modes, intrinsics, pose), ``render`` / ``noise`` /
``sensor`` (synthetic frames), ``motion`` (the person over time), ``frames`` (frame records and checks),
``depthmap`` and ``pointcloud`` (the two inputs), ``selffilter``, ``occupancy``, ``distance``,
``workspace``, ``timing``, ``pipeline`` (ties them together), ``sense`` (the ``hrieval sense`` run),
``bag`` (ROS bags through rosbags), ``figure`` (the stage-time figure). ``kernels`` holds the compiled
loops and is the only module of this package importing numba.

Names are imported lazily so ``import hrieval.perception`` stays cheap.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "CameraModel": "camera",
    "DepthMode": "camera",
    "Intrinsics": "camera",
    "AZURE_KINECT_MODES": "camera",
    "DepthFrame": "frames",
    "CloudFrame": "frames",
    "SceneRenderer": "render",
    "NoiseModel": "noise",
    "SyntheticKinect": "sensor",
    "MotionStep": "motion",
    "PersonScript": "motion",
    "PersonMotion": "motion",
    "default_script": "motion",
    "OccupancyGrid": "occupancy",
    "OccupancyParams": "occupancy",
    "SelfFilter": "selffilter",
    "DistanceField": "distance",
    "CheckerLink": "distance",
    "StageTimes": "timing",
    "TimingLog": "timing",
    "PerceptionConfig": "pipeline",
    "PerceptionPipeline": "pipeline",
    "SenseReport": "sense",
    "SenseScene": "sense",
    "run_sense": "sense",
    "BagReader": "bag",
    "BagWriter": "bag",
    "write_stage_figure": "figure",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"hrieval.perception.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'hrieval.perception' has no attribute {name!r}")
