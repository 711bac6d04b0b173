"""The operator in front of the robot as body capsules, in the paper's three postures (Fig. 4).

The person is *seated* at the table, as in an upper-limb rehabilitation session. Body dimensions are
those of a 50th-percentile adult (rounded from ISO 7250-style anthropometric tables; see
``docs/conventions.md``):

=====================  ======  ==================================================
segment                 metres  note
=====================  ======  ==================================================
seat height             0.45    floor to seat
seated shoulder height  1.04    floor to acromion (0.59 above the seat)
shoulder half-breadth   0.20    torso axis to shoulder joint
upper arm               0.30    shoulder to elbow, capsule radius 0.050
forearm                 0.26    elbow to wrist, capsule radius 0.040
hand                    0.19    wrist to fingertip, capsule radius 0.045
torso                   0.55–1.00 above the floor, capsule radius 0.14
head                    centre 1.20 above the floor, radius 0.10
thighs / shanks         radius 0.07 / 0.05
=====================  ======  ==================================================

Person frame: origin on the floor under the torso axis, x forward (towards the robot), y to the person's
left, z up. :class:`Placement` puts it in the world (by default 1.05 m in front of the robot base along
+x, facing the robot, floor 0.75 m below the table top).

Postures: ``E1`` arms relaxed (hanging at the sides), ``E2`` right arm at maximum frontal extension
(horizontal, at shoulder height), ``E3`` both arms extended.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from hrieval.errors import SceneError, unknown_name
from hrieval.scene.shapes import Capsule, Sphere

Posture = Literal["E1", "E2", "E3"]
POSTURES: tuple[str, ...] = ("E1", "E2", "E3")

SHOULDER_Z = 1.04
SHOULDER_Y = 0.20
UPPER_ARM, FOREARM, HAND = 0.30, 0.26, 0.19
RADIUS = {"upper_arm": 0.05, "forearm": 0.04, "hand": 0.045}


@dataclass(frozen=True)
class Placement:
    """Where the person is: position of the person frame's origin in the world and heading."""

    x: float = 1.05
    """World x of the torso axis, metres (in front of the robot base)."""
    y: float = 0.0
    floor_z: float = -0.75
    """World z of the floor (the table top is z = 0)."""
    yaw: float = np.pi
    """Heading of the person's x axis in the world, rad (pi: facing the robot at the origin)."""

    def world_T_person(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = [self.x, self.y, self.floor_z]
        return T


def _arm(side: int, extended: bool) -> dict[str, np.ndarray]:
    """Joint points of one arm in the person frame; side +1 = left, -1 = right."""
    y = side * SHOULDER_Y
    shoulder = np.array([0.0, y, SHOULDER_Z])
    if extended:
        direction = np.array([1.0, 0.0, 0.0])
        elbow = shoulder + UPPER_ARM * direction
        wrist = elbow + FOREARM * direction
        tip = wrist + HAND * direction
    else:
        yy = side * (SHOULDER_Y + 0.04)
        elbow = np.array([-0.02, yy, SHOULDER_Z - UPPER_ARM])
        wrist = np.array([0.0, yy, SHOULDER_Z - UPPER_ARM - FOREARM])
        tip = np.array([0.01, yy, SHOULDER_Z - UPPER_ARM - FOREARM - HAND])
    return {"shoulder": shoulder, "elbow": elbow, "wrist": wrist, "hand_tip": tip}


def skeleton(posture: str, *, placement: Placement = Placement()) -> dict[str, np.ndarray]:
    """World positions (3,) of the tracked body points (what a body tracker would publish)."""
    if posture not in POSTURES:
        raise SceneError(unknown_name("posture", posture, POSTURES))
    right_ext = posture in ("E2", "E3")
    left_ext = posture == "E3"
    pts = {
        "pelvis": np.array([0.0, 0.0, 0.55]),
        "neck": np.array([0.0, 0.0, 1.00]),
        "head": np.array([0.0, 0.0, 1.20]),
    }
    for side, ext, tag in ((1, left_ext, "left"), (-1, right_ext, "right")):
        for key, p in _arm(side, ext).items():
            pts[f"{key}_{tag}"] = p
    for side, tag in ((1, "left"), (-1, "right")):
        pts[f"hip_{tag}"] = np.array([0.0, side * 0.10, 0.50])
        pts[f"knee_{tag}"] = np.array([0.45, side * 0.10, 0.50])
        pts[f"ankle_{tag}"] = np.array([0.45, side * 0.10, 0.07])
    T = placement.world_T_person()
    return {k: T[:3, :3] @ v + T[:3, 3] for k, v in pts.items()}


def body_shapes(points: dict[str, np.ndarray]) -> tuple[Capsule | Sphere, ...]:
    """Capsules (and the head sphere) of a body from its skeleton points (world frame)."""
    shapes: list[Capsule | Sphere] = [
        Capsule("torso", points["pelvis"], points["neck"], 0.14),
        Sphere("head", points["head"], 0.10),
    ]
    for tag in ("left", "right"):
        shapes += [
            Capsule(f"upper_arm_{tag}", points[f"shoulder_{tag}"], points[f"elbow_{tag}"], RADIUS["upper_arm"]),
            Capsule(f"forearm_{tag}", points[f"elbow_{tag}"], points[f"wrist_{tag}"], RADIUS["forearm"]),
            Capsule(f"hand_{tag}", points[f"wrist_{tag}"], points[f"hand_tip_{tag}"], RADIUS["hand"]),
            Capsule(f"thigh_{tag}", points[f"hip_{tag}"], points[f"knee_{tag}"], 0.07),
            Capsule(f"shank_{tag}", points[f"knee_{tag}"], points[f"ankle_{tag}"], 0.05),
        ]
    return tuple(shapes)


def person_shapes(posture: str, *, placement: Placement = Placement()) -> tuple[Capsule | Sphere, ...]:
    """The person's capsules in ``posture`` at ``placement``."""
    return body_shapes(skeleton(posture, placement=placement))
