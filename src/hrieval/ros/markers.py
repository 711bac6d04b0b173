"""RViz markers of the node's scene (``visualization_msgs/MarkerArray``, planning frame): the occupied cells
of the occupancy map, the tracked person's capsules, the planned tool path and the target."""

from __future__ import annotations

from typing import Any

import numpy as np

from hrieval.ros.convert import quaternion_xyzw
from hrieval.scene.shapes import Capsule

_MAX_CELLS = 20_000


def _axis_rotation(d: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion turning z onto the unit vector d."""
    z = d / max(float(np.linalg.norm(d)), 1e-12)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return quaternion_xyzw(np.column_stack([x, y, z]))


def scene_markers(node: Any, rospy: Any):
    """The MarkerArray of ``node`` (a :class:`~hrieval.ros.worker.CellWorker`) now."""
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker, MarkerArray

    frame = node.config.planning_frame
    stamp = rospy.Time.now()
    out = MarkerArray()

    def marker(ns: str, mid: int, kind: int, rgba: tuple[float, float, float, float]) -> Marker:
        m = Marker()
        m.header.frame_id = frame
        m.header.stamp = stamp
        m.ns, m.id, m.type, m.action = ns, mid, kind, Marker.ADD
        m.pose.orientation.w = 1.0
        m.color.r, m.color.g, m.color.b, m.color.a = rgba
        m.lifetime = rospy.Duration(1.0)
        return m

    pipeline = getattr(node.scene, "pipeline", None)
    if pipeline is not None:
        centres = pipeline.occupancy.occupied_centres()[:_MAX_CELLS]
        m = marker("occupied", 0, Marker.CUBE_LIST, (0.9, 0.5, 0.1, 0.6))
        h = float(pipeline.spec.resolution)
        m.scale.x = m.scale.y = m.scale.z = h
        m.points = [Point(float(x), float(y), float(z)) for x, y, z in centres]
        out.markers.append(m)
    for k, s in enumerate(node.person.shapes()):
        r = float(s.radius)
        if isinstance(s, Capsule):
            a, b = np.asarray(s.a, float), np.asarray(s.b, float)
            m = marker("person", k, Marker.CYLINDER, (0.2, 0.6, 1.0, 0.5))
            c, d = 0.5 * (a + b), b - a
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in c)
            qx, qy, qz, qw = _axis_rotation(d) if np.linalg.norm(d) > 1e-9 else (0.0, 0.0, 0.0, 1.0)
            m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = qx, qy, qz, qw
            m.scale.x = m.scale.y = 2 * r
            m.scale.z = max(float(np.linalg.norm(d)), 1e-3)
        else:
            m = marker("person", k, Marker.SPHERE, (0.2, 0.6, 1.0, 0.5))
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in s.center)
            m.scale.x = m.scale.y = m.scale.z = 2 * r
        out.markers.append(m)
    traj_q = node.tool_path_q
    if traj_q is not None and len(traj_q):
        m = marker("tool_path", 0, Marker.LINE_STRIP, (0.1, 0.8, 0.2, 1.0))
        m.scale.x = 0.01
        step = max(1, len(traj_q) // 100)
        for q in list(traj_q[::step]) + [traj_q[-1]]:
            _, tcp = node.loop.monitor.centres(q)
            m.points.append(Point(float(tcp[0]), float(tcp[1]), float(tcp[2])))
        out.markers.append(m)
    if node.target_position is not None:
        m = marker("target", 0, Marker.SPHERE, (1.0, 0.1, 0.1, 0.9))
        m.pose.position.x, m.pose.position.y, m.pose.position.z = node.target_position
        m.scale.x = m.scale.y = m.scale.z = 0.04
        out.markers.append(m)
    return out
