"""The paper's static experiments E1–E3 (Section 4, Fig. 4): a posture and two manoeuvres each.

Every manoeuvre moves the phone between two ``tool0`` poses with the screen facing the person (tool0 z
along world +x, the phone upright: tool0 x along world +z). The person does not move during a manoeuvre.

- **M1, sweep over the arms**: from the person's right-hand side to the left, 0.45 m above the table, over
  the extended arm(s) of E2/E3.
- **M2, low to high**: from low in front of the base (0.15 m) up to 0.50 m on the other side, which in
  E2/E3 means passing above, below or between the extended arms.

With the person 1.05 m from the base (fingertips of an extended arm 0.30 m from it), every start and goal
is reachable without collision in all three postures, and the straight joint-space motion between them is
free in E1 and blocked by the arms in E2 and E3.

The start of each manoeuvre is resolved to a joint state once (the IK solution closest to ``HOME``), so all
planners get the identical query; the goal stays a pose goal, solved through IK by the planner, as in
MoveIt. ``docs/conventions.md`` draws the layout.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hrieval.errors import SceneError, unknown_name
from hrieval.scene.person import Placement

#: Phone facing the person, upright (tool0 x = world z, tool0 y = -world y, tool0 z = world x), as x, y, z, w.
FACING_PERSON_XYZW = (0.0, 0.7071067811865476, 0.0, 0.7071067811865476)
#: The reference configuration IK solutions are chosen near (elbow up, wrist towards the person).
HOME = (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0)


@dataclass(frozen=True)
class Manoeuvre:
    name: str
    start_position: tuple[float, float, float]
    """World position of tool0 at the start, metres."""
    goal_position: tuple[float, float, float]
    orientation_xyzw: tuple[float, float, float, float] = FACING_PERSON_XYZW
    description: str = ""


@dataclass(frozen=True)
class Experiment:
    name: str
    posture: str
    """Person posture (E1, E2, E3)."""
    manoeuvres: tuple[Manoeuvre, ...]
    placement: Placement = field(default_factory=Placement)
    description: str = ""


_M1 = Manoeuvre("M1", (0.28, 0.22, 0.45), (0.28, -0.22, 0.45), description="sweep over the arms, right to left")
_M2 = Manoeuvre("M2", (0.22, -0.15, 0.15), (0.25, 0.15, 0.50), description="low to high across the arms")

EXPERIMENTS: dict[str, Experiment] = {
    "E1": Experiment("E1", "E1", (_M1, _M2), description="arms relaxed"),
    "E2": Experiment("E2", "E2", (_M1, _M2), description="right arm at maximum frontal extension"),
    "E3": Experiment("E3", "E3", (_M1, _M2), description="both arms extended"),
}


def get_experiment(name: str) -> Experiment:
    key = name.strip().upper()
    if key not in EXPERIMENTS:
        raise SceneError(unknown_name("experiment", name, EXPERIMENTS))
    return EXPERIMENTS[key]


def home() -> np.ndarray:
    return np.array(HOME)
