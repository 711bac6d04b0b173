"""A plan's three clearances, each labelled (docs/metrics.md §1): exact to everything, exact to the person and to the
static scene alone, and the conservative bound the planner's sphere model used.

The caller supplies per-waypoint distances (metres; ≤ 0 is contact) and the minima over the segment samples
between waypoints (:class:`hrieval.collision.clearance.ExactClearance` computes both on the real meshes).
Means are over the waypoints, ``(1/N) Σ_i max(0, c_i)`` as in :func:`hrieval.metrics.path.evaluate_path`;
minima over the waypoints and the segment samples, ``max(0, min c)``. A scene without a person has person
clearance +inf (stored as NULL). Values below :data:`~hrieval.metrics.tolerance.CLEARANCE_TOLERANCE` are 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hrieval.errors import HrievalError
from hrieval.metrics import _validate
from hrieval.metrics.tolerance import CLEARANCE_TOLERANCE, snap

#: Long-table metric names of :class:`ClearanceMetrics`, in the order a run writes them.
CLEARANCE_METRICS = (
    "clearance",
    "clearance_min",
    "clearance_person",
    "clearance_person_min",
    "clearance_static",
    "clearance_static_min",
    "clearance_bound",
    "clearance_bound_min",
)


@dataclass(frozen=True, slots=True)
class ClearanceMetrics:
    """The clearances of one path, metres."""

    mean: float
    """Exact mean distance to everything (robot meshes + phone vs all shapes) over the waypoints."""
    min: float
    """Exact minimum distance to everything over the waypoints and segment samples."""
    person_mean: float
    """Exact mean distance to the person's shapes alone."""
    person_min: float
    """Exact minimum distance to the person alone (the HRI safety figure)."""
    static_mean: float
    """Exact mean distance to the static scene alone (table, user obstacles)."""
    static_min: float
    """Exact minimum distance to the static scene."""
    bound_mean: float
    """Mean of the planner's conservative sphere-model bound over the waypoints (below the exact value)."""
    bound_min: float
    """Minimum of the bound over the waypoints."""

    def named(self) -> dict[str, float]:
        """Long-table name → value (:data:`CLEARANCE_METRICS`)."""
        values = (
            self.mean,
            self.min,
            self.person_mean,
            self.person_min,
            self.static_mean,
            self.static_min,
            self.bound_mean,
            self.bound_min,
        )
        return dict(zip(CLEARANCE_METRICS, values, strict=True))


def _mean_min(d: np.ndarray, segment_min: float) -> tuple[float, float]:
    clamped = np.maximum(d, 0.0)
    mean = float(clamped.mean())
    low = max(0.0, min(float(d.min()), segment_min))
    return snap(mean, CLEARANCE_TOLERANCE), snap(low, CLEARANCE_TOLERANCE)


def clearance_metrics(
    *,
    person: ArrayLike,
    static: ArrayLike,
    bound: ArrayLike,
    person_segment_min: float = math.inf,
    static_segment_min: float = math.inf,
) -> ClearanceMetrics:
    """The clearances of a path from per-waypoint distances.

    Args:
        person: (N,) float64 exact distance of each waypoint to the person (+inf: no person), metres.
        static: (N,) float64 exact distance to the static scene (+inf: none).
        bound: (N,) float64 the planner's clearance bound at each waypoint (0 where it calls the state invalid).
        person_segment_min: minimum exact person distance over the segment samples (+inf: none lower).
        static_segment_min: the same for the static scene.
    """
    p = _validate.float_1d("person", person, allow_inf=True)
    n = len(p)
    if n == 0:
        raise HrievalError("person has shape (0,); expected one distance per waypoint, (N >= 1,)")
    s = _validate.float_1d("static", static, n=n, allow_inf=True)
    b = _validate.float_1d("bound", bound, n=n, allow_inf=True)
    everything = np.minimum(p, s)
    mean, low = _mean_min(everything, min(person_segment_min, static_segment_min))
    p_mean, p_min = _mean_min(p, person_segment_min)
    s_mean, s_min = _mean_min(s, static_segment_min)
    b_mean, b_min = _mean_min(b, math.inf)
    return ClearanceMetrics(mean, low, p_mean, p_min, s_mean, s_min, b_mean, b_min)
