"""Can the robot present the phone at a pose in the live scene? The score :func:`~hrieval.live.reach.resolve_target`
needs.

For each candidate tool0 position (the orientation shared), :class:`GoalClearance`:

1. solves the IK (all solutions within the joint limits; analytic for the UR3);
2. keeps the solutions that are valid in the checker's *current* scene — the table, self-collision and
   the perceived person, exactly what the planner will be given for that goal — and within
   ``max_joint_distance_rad`` (L2) of :attr:`GoalClearance.reference` (the loop passes the run's ready
   configuration: the arm's working IK branch);
3. returns, over those, the largest distance of the robot from the perceived person: the smallest
   ``field(x_s) − r_s`` over all of the robot's collision spheres (:mod:`hrieval.robot.spheres`, the phone's
   included) in the *dynamic* field (the person, not the table; the same reading as
   :meth:`hrieval.live.safety.SeparationMonitor.measured_separation`). −inf when no solution is left, +inf
   when nothing is perceived.
"""

from __future__ import annotations

import numpy as np

from hrieval.live.safety import SeparationMonitor
from hrieval.planning.backend import PlanningContext
from hrieval.scene.field import DistanceGrid


class GoalClearance:
    """``score(positions (K, 3), orientation_xyzw (4,)) -> (K,)`` robot clearance at the pose, m (−inf: no IK).

    Call :meth:`prepare` with the newest scene and the robot's state before a search.
    """

    def __init__(self, context: PlanningContext, monitor: SeparationMonitor) -> None:
        self.context = context
        self.monitor = monitor
        self.field: DistanceGrid | None = None
        """The dynamic field of the newest scene update."""
        self.reference: np.ndarray | None = None
        """(dof,) float64 the IK branch reference (None: no joint-distance test)."""
        self.max_joint_distance_rad: float | None = None
        """Valid IK solutions farther than this from :attr:`reference` do not count (None: all count)."""

    def prepare(
        self, *, field: DistanceGrid | None, reference: np.ndarray | None, max_joint_distance_rad: float | None
    ) -> None:
        self.field = field
        self.reference = None if reference is None else np.asarray(reference, dtype=np.float64).copy()
        self.max_joint_distance_rad = max_joint_distance_rad

    def __call__(self, positions: np.ndarray, orientation_xyzw: np.ndarray) -> np.ndarray:
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        quat = np.asarray(orientation_xyzw, dtype=np.float64)
        sols, valid, owner = [], [], []
        for k, p in enumerate(pos):
            states = self.context.ik(p, quat)
            sols.append(states.solutions)
            valid.append(states.valid)
            owner += [k] * len(states.solutions)
        out = np.full(len(pos), -np.inf)
        if not owner:
            return out
        q_all = np.vstack(sols)
        ok = np.concatenate(valid)
        if self.reference is not None and self.max_joint_distance_rad is not None:
            ok &= np.linalg.norm(q_all - self.reference, axis=1) <= self.max_joint_distance_rad
        owner_arr = np.asarray(owner)
        for i in np.flatnonzero(ok):
            out[owner_arr[i]] = max(out[owner_arr[i]], self._clearance(q_all[i]))
        return out

    def _clearance(self, q: np.ndarray) -> float:
        """Distance (m) of the robot at joint state q (dof,) from the perceived person; +inf if none."""
        if self.field is None:
            return float("inf")
        centres, _ = self.monitor.centres(q)
        return self.monitor.measured_separation(centres, self.field)
