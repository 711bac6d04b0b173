"""TPIx, the paper's planner performance index (Hernández et al. 2024, §3.4, Eq. 5; docs/metrics.md §1).

For the planners compared on one experiment, each metric m's per-planner mean is turned into a
"percentage value" V_m ∈ [0, 1], and

.. math::

    \\mathrm{TPIx} = \\frac{1}{n} \\sum_{m=1}^{n} \\big((1 - p_m) V_m + p_m (1 - V_m)\\big)

with polarity p_m = 1 when lower is better (time, length, smoothness) and p_m = 0 when higher is better
(clearance). TPIx ∈ [0, 1]; higher is better.

V_m is, by default, the planner's mean divided by the largest mean among the planners (``"percent"``) —
the reading that reproduces the percentage columns of the paper's Table 1 — or min–max scaled
(``"minmax"``). Values that are already percentages pass through with ``normalisation="none"``.

Table 1 of the paper cannot be recomputed from itself: its percentage columns (time / length /
clearance / smoothness) are KPIECE 1.00/1.00/1.00/1.00, PRM 0.04/0.09/0.84/0.00, RRT 0.10/0.12/0.87/0.09,
SPARS 0.17/0.16/0.86/0.24, which by Eq. 5 give PRM 0.9275, RRT 0.89, SPARS 0.8225, KPIECE 0.25, while the
printed TPIx column reads 0.94 / 0.91 / 0.86 / 0.40. We implement Eq. 5 as printed and do not fudge it to
the printed column.

:func:`tpix_with_separation` is our extension, not the paper's: it adds the minimum person–robot
separation (higher is better) as a fifth metric.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Literal

from hrieval.errors import HrievalError
from hrieval.metrics import _validate
from hrieval.metrics.tolerance import ZERO_TOLERANCE

Normalisation = Literal["percent", "minmax"]
"""How per-planner means become percentage values V: mean / max, or (x − min) / (max − min)."""

TpixInput = Literal["percent", "minmax", "none"]
"""As :data:`Normalisation`, plus ``"none"`` for values that are already percentage values in [0, 1]."""

DEFAULT_POLARITY: Mapping[str, int] = MappingProxyType({"time": 1, "length": 1, "smoothness": 1, "clearance": 0})
"""Polarity of the paper's four metrics: 1 = lower is better, 0 = higher is better."""

SEPARATION_POLARITY: Mapping[str, int] = MappingProxyType({**DEFAULT_POLARITY, "min_separation": 0})
"""The paper's polarities plus ``min_separation`` (minimum person–robot distance, higher is better)."""

Table = Mapping[str, Mapping[str, float]]
"""planner name → metric name → value."""


def _metric_names(table: Table) -> list[str]:
    """The metric names shared by every planner of ``table``; refuse empty or ragged tables."""
    if not table:
        raise HrievalError("no planners given; expected a mapping planner -> {metric: value}")
    planners = list(table)
    names = list(table[planners[0]])
    if not names:
        raise HrievalError(f"planner {planners[0]!r} has no metrics; expected at least one")
    for planner in planners[1:]:
        if set(table[planner]) != set(names):
            raise HrievalError(
                f"planner {planner!r} has metrics {sorted(table[planner])}; expected the same metrics as "
                f"{planners[0]!r}: {sorted(names)}"
            )
    return names


def _value(planner: str, metric: str, value: float) -> float:
    x = float(value)
    if not math.isfinite(x):
        raise HrievalError(f"{metric} of planner {planner!r} is {x}; expected a finite number")
    return x


def percentage_values(
    means: Table, *, normalisation: Normalisation = "percent", tolerance: Mapping[str, float] = ZERO_TOLERANCE
) -> dict[str, dict[str, float]]:
    """Per-planner percentage values V of every metric, relative to the other planners.

    - ``"percent"``: ``V = x / max_planners x`` (Table 1's reading). Needs non-negative means. When the
      largest mean is 0 — below the metric's ``tolerance`` — every planner has the same value (0) and
      V = 1.0 for all: all equal, none divided by noise (a straight path's 1e-16 smoothness is 0).
    - ``"minmax"``: ``V = (x − min) / (max − min)``, and 0 for all planners when max − min is below the
      metric's tolerance.

    A mean below its metric's tolerance counts as 0 in both.

    Args:
        means: planner → metric → mean over the runs of that planner (every planner the same metrics).
        normalisation: ``"percent"`` or ``"minmax"``.
        tolerance: metric → numerical tolerance (:data:`hrieval.metrics.tolerance.ZERO_TOLERANCE`; a
            metric not listed: 0).

    Returns:
        planner → metric → V ∈ [0, 1].
    """
    _validate.choice("normalisation", normalisation, Normalisation)
    names = _metric_names(means)
    out: dict[str, dict[str, float]] = {planner: {} for planner in means}
    for metric in names:
        tol = float(tolerance.get(metric, 0.0))
        column = {planner: _value(planner, metric, row[metric]) for planner, row in means.items()}
        column = {planner: 0.0 if abs(x) < tol else x for planner, x in column.items()}
        hi = max(column.values())
        lo = min(column.values())
        if normalisation == "percent":
            if lo < 0.0:
                raise HrievalError(
                    f"{metric} has a negative mean ({lo}); 'percent' normalisation needs values >= 0, "
                    "use normalisation='minmax'"
                )
            for planner, x in column.items():
                out[planner][metric] = x / hi if hi > 0.0 else 1.0
        else:
            for planner, x in column.items():
                out[planner][metric] = (x - lo) / (hi - lo) if hi - lo > tol else 0.0
    return out


def tpix(
    values: Table, *, polarity: Mapping[str, int] = DEFAULT_POLARITY, normalisation: TpixInput = "percent"
) -> dict[str, float]:
    """TPIx of every planner (Eq. 5): ``(1/n) Σ_m ((1 − p_m) V_m + p_m (1 − V_m))``.

    n is the number of metrics in ``values``; every metric needs a polarity (0 or 1) in ``polarity``.

    Args:
        values: planner → metric → mean (or percentage value, with ``normalisation="none"``).
        polarity: metric → 1 if lower is better, 0 if higher is better. Defaults to the paper's four
            metrics; pass e.g. ``{**DEFAULT_POLARITY, "jerk": 1}`` to add one.
        normalisation: ``"percent"``, ``"minmax"``, or ``"none"`` (values are already V ∈ [0, 1]).

    Returns:
        planner → TPIx ∈ [0, 1], higher is better.
    """
    _validate.choice("normalisation", normalisation, TpixInput)
    names = _metric_names(values)
    for metric in names:
        if metric not in polarity:
            raise HrievalError(
                f"metric {metric!r} has no polarity; known metrics: {', '.join(sorted(polarity))} "
                "(pass polarity={..., name: 0 or 1} to add one)"
            )
        if polarity[metric] not in (0, 1):
            raise HrievalError(f"polarity of {metric!r} is {polarity[metric]!r}; expected 0 or 1")
    if normalisation == "none":
        v = {
            planner: {metric: _value(planner, metric, row[metric]) for metric in names}
            for planner, row in values.items()
        }
        for planner, row in v.items():
            for metric, x in row.items():
                if not 0.0 <= x <= 1.0:
                    raise HrievalError(
                        f"{metric} of planner {planner!r} is {x}; normalisation='none' expects percentage "
                        "values in [0, 1]"
                    )
    else:
        v = percentage_values(values, normalisation=normalisation)
    return {
        planner: sum((1 - polarity[m]) * row[m] + polarity[m] * (1.0 - row[m]) for m in names) / len(names)
        for planner, row in v.items()
    }


def tpix_with_separation(
    values: Table, *, polarity: Mapping[str, int] = SEPARATION_POLARITY, normalisation: TpixInput = "percent"
) -> dict[str, float]:
    """TPIx extended with the minimum person–robot separation (our extension, not the paper's Eq. 5).

    Same formula as :func:`tpix`, over the paper's four metrics plus ``"min_separation"`` (polarity 0,
    higher is better), so n = 5. Every planner must report ``min_separation``, in metres.
    """
    for planner, row in values.items():
        if "min_separation" not in row:
            raise HrievalError(
                f"planner {planner!r} has no 'min_separation'; tpix_with_separation needs it for every "
                f"planner (got metrics {sorted(row)})"
            )
    return tpix(values, polarity=polarity, normalisation=normalisation)
