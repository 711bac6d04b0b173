"""The ROS message conversion of the node: :mod:`hrieval.live.messages` (pure NumPy, shared with the bag replay)."""

from hrieval.live.messages import (
    BODY_ID_STRIDE,
    K4ABT_JOINT_COUNT,
    K4ABT_JOINTS,
    MARKER_ADD,
    TrackedBody,
    cloud_frame,
    depth_frame,
    quaternion_xyzw,
    stamp_s,
    to_world,
    tracked_bodies,
    transform_matrix,
)

__all__ = [
    "BODY_ID_STRIDE",
    "K4ABT_JOINTS",
    "K4ABT_JOINT_COUNT",
    "MARKER_ADD",
    "TrackedBody",
    "cloud_frame",
    "depth_frame",
    "quaternion_xyzw",
    "stamp_s",
    "to_world",
    "tracked_bodies",
    "transform_matrix",
]
