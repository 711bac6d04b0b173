"""Numerical tolerances: a metric value below its tolerance is 0 (docs/metrics.md, "Tolerance").

A straight path's smoothness comes out as 1e-16..4e-16 from the law of cosines in floating point; it is a
0 that rounding did not reach, and dividing such values by each other (Table 1's percentage columns) gives
noise. So a value whose magnitude is below its metric's tolerance is stored as 0, and a percentage column
whose largest mean is below the tolerance is all-equal (every planner V = 1.0; see
:func:`hrieval.metrics.tpix.percentage_values`).

The tolerances are far below any value a metric takes on a real path: the smoothness floor 1e-9 is one
turn of 1.6e-4 rad (0.009°) on a 100-waypoint path (MoveIt variant, (2θ)²/N), while a straight path's noise is
1e-16; a length, time or clearance of 1e-12 / 1e-9 (rad or m, s, m) is no motion, no time, contact.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

SMOOTHNESS_TOLERANCE = 1e-9
"""Smoothness below this (either variant, either distance) is 0."""

LENGTH_TOLERANCE = 1e-12
"""Joint-space (rad) or Cartesian (m) length below this is 0."""

CLEARANCE_TOLERANCE = 1e-9
"""Clearance (m) below this is 0 (contact)."""

ZERO_TOLERANCE: Mapping[str, float] = MappingProxyType(
    {
        "smoothness": SMOOTHNESS_TOLERANCE,
        "length": LENGTH_TOLERANCE,
        "tcp_length": LENGTH_TOLERANCE,
        "clearance": CLEARANCE_TOLERANCE,
        "clearance_min": CLEARANCE_TOLERANCE,
        "clearance_person": CLEARANCE_TOLERANCE,
        "clearance_person_min": CLEARANCE_TOLERANCE,
        "clearance_static": CLEARANCE_TOLERANCE,
        "clearance_static_min": CLEARANCE_TOLERANCE,
        "clearance_bound": CLEARANCE_TOLERANCE,
        "clearance_bound_min": CLEARANCE_TOLERANCE,
        "time": 1e-12,
    }
)
"""Metric name (long-table names) → tolerance; a metric not listed has tolerance 0."""


def snap(value: float, tolerance: float) -> float:
    """``value``, or 0.0 when ``|value| < tolerance`` (NaN and inf pass through)."""
    return 0.0 if abs(value) < tolerance else value
