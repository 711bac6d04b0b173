"""hrieval on a real cell: the live loop as a ROS 1 node (``hrieval ros``, :mod:`hrieval.ros.node`).

ROS stays optional: nothing here imports rospy at import time. :func:`import_rospy` makes Debian's ROS 1
Python packages (``apt-get install python3-rospy ...``, built for ``/usr/bin/python3``) visible to the
project's interpreter by *appending* their directory (:data:`DEBIAN_DIST_PACKAGES`) to ``sys.path`` — pure
Python packages, so any 3.11 interpreter can import them; appended, so the project's own numpy and yaml stay
in front. Only this package does it. See ``docs/ros.md``.
"""

from __future__ import annotations

import importlib
import os
import sys
from types import ModuleType

from hrieval.errors import MissingDependencyError

#: Where Debian installs the ROS 1 Python packages (override with HRIEVAL_ROS_PYTHONPATH, ':'-separated).
DEBIAN_DIST_PACKAGES = "/usr/lib/python3/dist-packages"


def _ros_paths() -> list[str]:
    extra = os.environ.get("HRIEVAL_ROS_PYTHONPATH", "")
    return [p for p in extra.split(os.pathsep) if p] + [DEBIAN_DIST_PACKAGES]


def import_rospy() -> ModuleType:
    """``rospy``, importable from Debian's ROS 1 packages; raises MissingDependencyError saying how to get it."""
    try:
        return importlib.import_module("rospy")
    except ImportError:
        pass
    for path in _ros_paths():
        if os.path.isdir(path) and path not in sys.path:
            sys.path.append(path)
    try:
        return importlib.import_module("rospy")
    except ImportError as exc:
        raise MissingDependencyError(
            "hrieval ros needs ROS 1's rospy: on Debian 12, apt-get install ros-core python3-rospy "
            "python3-sensor-msgs python3-tf2-ros python3-trajectory-msgs python3-visualization-msgs "
            f"(looked in {', '.join(_ros_paths())}; see docs/ros.md)"
        ) from exc


def ros_available() -> bool:
    """Whether rospy and the message packages the node uses can be imported."""
    try:
        import_rospy()
        for name in ("sensor_msgs.msg", "trajectory_msgs.msg", "visualization_msgs.msg", "tf2_ros"):
            importlib.import_module(name)
    except (MissingDependencyError, ImportError):
        return False
    return True
