"""The 2-D toy problems the roadmap planner tests share: the unit square [0, 1]^2 with axis-aligned boxes.

Obstacles sit behind a plain Python validity checker; motions are checked by OMPL's discrete motion
validator at a resolution of 0.005 of the extent.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
import pytest
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

Box = tuple[float, float, float, float]  # x0, y0, x1, y1 (closed)

TWO_ROOMS: list[Box] = [(0.48, 0.0, 0.52, 0.45), (0.48, 0.55, 0.52, 1.0)]  # a 0.1-wide door
# A closed square ring (walls 0.02 thick) around (0.8, 0.8): whatever is inside cannot be reached.
RING: list[Box] = [(0.7, 0.7, 0.9, 0.72), (0.7, 0.88, 0.9, 0.9), (0.7, 0.7, 0.72, 0.9), (0.88, 0.7, 0.9, 0.9)]
RESOLUTION = 0.005


@pytest.fixture(autouse=True, scope="module")
def quiet_ompl() -> Iterator[None]:
    """OMPL's info logging off for a test module (autouse there when imported into it)."""
    previous = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_ERROR)
    yield
    ou.setLogLevel(previous)


class PlanarProblem:
    """A 2-D SimpleSetup over [0, 1]^2 with box obstacles."""

    def __init__(self, boxes: Sequence[Box]) -> None:
        self.boxes = np.array(boxes, dtype=np.float64).reshape(-1, 4)
        self.space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0.0)
        bounds.setHigh(1.0)
        self.space.setBounds(bounds)
        self.ss = og.SimpleSetup(self.space)
        self.ss.setStateValidityChecker(self._valid)
        self.si = self.ss.getSpaceInformation()
        self.si.setStateValidityCheckingResolution(RESOLUTION)
        self.si.setup()
        self._a = self.si.allocState()
        self._b = self.si.allocState()

    def _valid(self, s: ob.State) -> bool:
        return self.free_xy(s[0], s[1])

    def free_xy(self, x: float, y: float) -> bool:
        return not any(x0 <= x <= x1 and y0 <= y <= y1 for x0, y0, x1, y1 in self.boxes.tolist())

    def state(self, xy: Sequence[float]) -> ob.State:
        s = self.si.allocState()
        s[0], s[1] = float(xy[0]), float(xy[1])
        return s

    def sees(self, p: Sequence[float], q: Sequence[float]) -> bool:
        self._a[0], self._a[1] = float(p[0]), float(p[1])
        self._b[0], self._b[1] = float(q[0]), float(q[1])
        return bool(self.si.checkMotion(self._a, self._b))

    def query(self, start: Sequence[float], goal: Sequence[float], time_s: float = 10.0) -> ob.PlannerStatus:
        self.ss.setStartAndGoalStates(self.state(start), self.state(goal))
        return self.ss.solve(time_s)


def path_xy(path: og.PathGeometric) -> np.ndarray:
    return np.array([[s[0], s[1]] for s in path.getStates()])


def status_of(result: ob.PlannerStatus) -> ob.PlannerStatus.StatusType:
    return result.getStatus()
