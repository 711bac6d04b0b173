"""Where the phone goes: the reach point of the paper's Eqs. 6–7 and the reaching-task targets (§4.2).

**Mode 1 (continuous operator tracking).** The robot's workspace is the sphere

.. math::

    (x - a)^2 + (y - b)^2 + (z - c)^2 = r^2 \\qquad \\text{(Eq. 6)}

centred on the robot base (a, b, c) with r = 0.5 m, the UR3's rated reach. Eq. 7 is the line from the base
to the person's monitored point p (printed in the plane as y − y_0 = m (x − x_0); we take the same line in
3-D). Its intersection with the sphere on the person's side is the *reach point*, the farthest the phone can
go towards the person:

.. math::

    \\mathbf{r} = \\mathbf{c} + r \\, \\frac{\\mathbf{p} - \\mathbf{c}}{\\lVert \\mathbf{p} - \\mathbf{c} \\rVert}.

**Mode 2 (reaching task).** "Move the end effector 30 cm to the left / right of the operator". A point
30 cm beside the reach point lies outside the workspace sphere by construction (it is already at the
maximum radius; IK finds no solution there for the UR3), and Algorithm 1 (line 5) computes Eqs. 6–7 again
in mode 2. So the mode-2 target is the reach point of the monitored point moved 0.30 m along the person's
left (or right) axis: the line from the base aims 30 cm beside the person and the phone stays on the
workspace sphere. With the person 1.05 m in front of the base this moves the phone about 0.13 m sideways.

Frames: world = robot ``base_link`` (x towards the person, z up), metres. The person faces −x in the
default placement, so the person's left is world −y; :func:`person_left_axis` derives it from a
:class:`~hrieval.scene.person.Placement`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from hrieval.errors import SceneError
from hrieval.scene.experiments import FACING_PERSON_XYZW
from hrieval.scene.person import Placement

Side = Literal["left", "right"]

#: The UR3's rated reach (Universal Robots UR3 technical specifications: 500 mm), the r of Eq. 6.
UR3_REACH_M = 0.5


@dataclass(frozen=True)
class Workspace:
    """The workspace sphere of Eq. 6."""

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """(a, b, c): world position of the robot base, metres."""
    radius_m: float = UR3_REACH_M
    """r, metres."""


@dataclass(frozen=True)
class ReachTarget:
    """A goal for the phone: a ``tool0`` pose facing the person."""

    position: np.ndarray
    """(3,) float64 world position of tool0, metres."""
    orientation_xyzw: np.ndarray
    """(4,) float64 unit quaternion (x, y, z, w); the phone screen faces the person."""
    monitored_m: np.ndarray
    """(3,) float64 the point the line of Eq. 7 aims at (the monitored point, shifted in mode 2)."""
    label: str
    """"track" (mode 1), "left" or "right" (mode 2)."""


def reach_point(monitored_m: np.ndarray, *, workspace: Workspace = Workspace()) -> np.ndarray:
    """(3,) intersection of the line base → monitored point with the workspace sphere (Eqs. 6–7).

    Args:
        monitored_m: (3,) float64 world position of the person's monitored point, metres.
        workspace: the sphere (centre = robot base, radius r).

    Raises:
        SceneError: the monitored point coincides with the base (the line of Eq. 7 is undefined).
    """
    p = np.asarray(monitored_m, dtype=np.float64)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise SceneError(f"monitored point must be a finite (3,) world position; got {p!r}")
    c = np.asarray(workspace.center, dtype=np.float64)
    d = p - c
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        raise SceneError(f"monitored point {p.tolist()} is at the workspace centre; Eq. 7 needs a direction")
    return c + workspace.radius_m * d / n


def person_left_axis(placement: Placement = Placement()) -> np.ndarray:
    """(3,) world direction of the person's left (the person frame's +y axis)."""
    return placement.world_T_person()[:3, 1].copy()


def track_target(
    monitored_m: np.ndarray,
    *,
    workspace: Workspace = Workspace(),
    orientation_xyzw: tuple[float, float, float, float] = FACING_PERSON_XYZW,
) -> ReachTarget:
    """Mode 1: the phone at the reach point of the monitored point, facing the person."""
    p = np.asarray(monitored_m, dtype=np.float64)
    return ReachTarget(reach_point(p, workspace=workspace), np.asarray(orientation_xyzw, float), p.copy(), "track")


def lateral_target(
    monitored_m: np.ndarray,
    side: Side,
    *,
    offset_m: float = 0.30,
    placement: Placement = Placement(),
    workspace: Workspace = Workspace(),
    orientation_xyzw: tuple[float, float, float, float] = FACING_PERSON_XYZW,
) -> ReachTarget:
    """Mode 2: the reach point of the monitored point moved ``offset_m`` to the person's ``side``."""
    if side not in ("left", "right"):
        raise SceneError(f"side must be 'left' or 'right'; got {side!r}")
    sign = 1.0 if side == "left" else -1.0
    aim = np.asarray(monitored_m, dtype=np.float64) + sign * offset_m * person_left_axis(placement)
    return ReachTarget(reach_point(aim, workspace=workspace), np.asarray(orientation_xyzw, float), aim, side)
