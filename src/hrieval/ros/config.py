"""Settings of the ROS node: topic names, frames, the stop rules; from defaults, a YAML file and remaps.

Topic defaults are those of the Azure Kinect ROS driver (``/depth/image_raw``, ``/depth/camera_info``,
``/points2``, ``/body_tracking_data``), ur_robot_driver (``/joint_states``,
``/scaled_pos_joint_traj_controller/command``) and the paper's app (``/huro_app_circle``,
``/hu_app_user_tracking``, ``huro_move_robot_metric``). A remap is ``KEY:=/name`` with KEY a key of
:data:`DEFAULT_TOPICS` or a default name itself (``/depth/image_raw:=/k4a/depth/image_raw``, as rosrun's).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from hrieval.errors import HrievalError

DEFAULT_TOPICS: dict[str, str] = {
    "depth": "/depth/image_raw",
    "camera_info": "/depth/camera_info",
    "points": "/points2",
    "joint_states": "/joint_states",
    "body": "/body_tracking_data",
    "circle": "/huro_app_circle",
    "tracking": "/hu_app_user_tracking",
    "goal": "huro_move_robot_metric",
    "goal_planner": "/hrieval/goal_planner",
    "command": "/scaled_pos_joint_traj_controller/command",
    "plan_metrics": "/hrieval/plan_metrics",
    "loop_state": "/hrieval/loop_state",
    "markers": "/hrieval/markers",
    "safety": "/hrieval/safety_events",
}
INPUTS = ("depth", "pointcloud", "body")


@dataclass(frozen=True)
class StopRules:
    """When the node stops the robot (hold the current position) and plans nothing until fresh data."""

    max_depth_age_s: float = 0.2
    """No depth frame (or cloud) for longer than this (wall time since the last one arrived)."""
    max_joint_age_s: float = 0.2
    """No /joint_states for longer than this."""
    max_body_gap_s: float = 0.5
    """No tracked body for longer than this (the Azure Kinect driver's markers live 0.25 s)."""
    max_divergence_rad: float = 0.1
    """/joint_states differ from the commanded trajectory sample by more than this (any joint)."""
    divergence_lag_s: float = 0.15
    """... from every sample commanded for the joint state's stamp or up to this long before it (the
    controller starts a move when its message has arrived)."""
    hold_time_s: float = 0.05
    """``time_from_start`` of the single point of the hold command."""
    frame_hits: int = 3
    """A move also stops along its path when the newest frame hit at least this many cells within
    ``hit_margin_m`` of the robot's spheres on the rest of it, before the occupancy map marks them occupied
    (three frames for a cell seen free; :mod:`hrieval.ros.intrusion`). 0: only the map stops it."""
    hit_margin_m: float = 0.018
    """A hit cell's centre this close to a sphere's surface (plus the 5 mm the sampling of the path allows) is on
    the path: 23 mm, half a map cell (the distance field's ``-h/2``) plus the checker grid's error bound
    (13 mm), so the fast path stops only where the map would once the cells were occupied."""


@dataclass(frozen=True)
class RosConfig:
    """Everything the node reads from ROS and how (``--config ros.yaml`` has these keys)."""

    topics: dict[str, str] = field(default_factory=lambda: dict(DEFAULT_TOPICS))
    input: str = "depth"
    """"depth" (Image + CameraInfo), "pointcloud" (PointCloud2) or "body" (the tracked body's capsules only)."""
    planning_frame: str = "base_link"
    """The robot base frame: the planning (world) frame."""
    camera_frame: str = ""
    """Frame of the depth data when its header has none ("" : the header's)."""
    body_id: int | None = None
    """Tracked body to follow (None: the one whose pelvis is nearest the robot base)."""
    stop: StopRules = StopRules()
    tf_timeout_s: float = 0.05
    markers_hz: float = 5.0
    """RViz markers (occupied cells, person capsules, tool path, target) per second."""
    wait_for_app: bool = False
    """Wait for the app's /hu_app_user_tracking before tracking (as ``hrieval serve``)."""

    def __post_init__(self) -> None:
        if self.input not in INPUTS:
            raise HrievalError(f"ROS input {self.input!r} is not known; accepted: {', '.join(INPUTS)}")
        unknown = sorted(set(self.topics) - set(DEFAULT_TOPICS))
        if unknown:
            raise HrievalError(f"unknown topic key(s) {', '.join(unknown)}; accepted: {', '.join(DEFAULT_TOPICS)}")


def remap(config: RosConfig, remaps: list[str] | tuple[str, ...]) -> RosConfig:
    """``config`` with ``KEY:=/name`` remaps applied (KEY: a topic key or a default topic name)."""
    topics = dict(config.topics)
    by_name = {v: k for k, v in DEFAULT_TOPICS.items()}
    for item in remaps:
        if ":=" not in item:
            raise HrievalError(f"topic remap {item!r} is not KEY:=/name (KEY: {', '.join(DEFAULT_TOPICS)})")
        key, name = (s.strip() for s in item.split(":=", 1))
        key = key if key in DEFAULT_TOPICS else by_name.get(key, by_name.get("/" + key.lstrip("/"), key))
        if key not in DEFAULT_TOPICS or not name:
            raise HrievalError(f"topic remap {item!r}: {key!r} is not a topic key or default name")
        topics[key] = name
    return replace(config, topics=topics)


def load_config(path: str | Path | None = None, *, remaps: tuple[str, ...] = (), **override: Any) -> RosConfig:
    """Defaults, then the YAML file's keys (``topics``, ``input``, ``planning_frame``, ``stop``, ...), then
    ``override`` (the command line), then the remaps. Raises HrievalError on an unknown key or bad value."""
    data = _read_settings(path) if path is not None else {}
    known = {f.name for f in fields(RosConfig)}
    bad = sorted(set(data) - known)
    if bad:
        raise HrievalError(f"ROS config {path}: unknown key(s) {', '.join(bad)}; accepted: {', '.join(sorted(known))}")
    if "topics" in data:
        data["topics"] = {**DEFAULT_TOPICS, **{str(k): str(v) for k, v in (data["topics"] or {}).items()}}
    if "stop" in data:
        data["stop"] = _stop_rules(path, data["stop"])
    data.update({k: v for k, v in override.items() if v is not None})
    try:
        cfg = RosConfig(**data)
    except TypeError as exc:
        raise HrievalError(f"ROS config {path}: {exc}") from None
    return remap(cfg, remaps)


def _read_settings(path: str | Path) -> dict[str, Any]:
    """The mapping of settings of a ROS config YAML file (empty for an empty file)."""
    import yaml

    try:
        loaded = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise HrievalError(f"cannot read the ROS config {path}: {exc}") from None
    if loaded is not None and not isinstance(loaded, dict):
        raise HrievalError(f"ROS config {path} must be a mapping of settings; got {type(loaded).__name__}")
    return dict(loaded or {})


def _stop_rules(path: str | Path | None, raw: Any) -> StopRules:
    """The ``stop`` settings of a ROS config as :class:`StopRules` (``frame_hits`` a whole number)."""
    stop_known = {f.name for f in fields(StopRules)}
    stop = dict(raw or {})
    if set(stop) - stop_known:
        raise HrievalError(f"ROS config {path}: unknown stop rule(s) {', '.join(sorted(set(stop) - stop_known))}")
    values: dict[str, Any] = {k: int(v) if k == "frame_hits" else float(v) for k, v in stop.items()}
    return StopRules(**values)
