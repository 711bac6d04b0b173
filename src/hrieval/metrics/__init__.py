"""Metrics stage of hrieval: per-path metrics, TPIx, statistics and human–robot safety figures.

Pure NumPy/SciPy; the caller supplies per-waypoint clearance and validity from the collision checker (and the
exact distances from :mod:`hrieval.collision.clearance`).
"""

from hrieval.metrics.clearance import CLEARANCE_METRICS, ClearanceMetrics, clearance_metrics
from hrieval.metrics.path import (
    Distance,
    PathMetrics,
    SmoothnessVariant,
    evaluate_path,
    pairwise_distance,
    path_length,
    smoothness,
    tcp_length,
)
from hrieval.metrics.safety import (
    DEFAULT_SSM,
    SafetyFigures,
    SSMParams,
    Stopping,
    protective_distance,
    safety_figures,
    time_below,
)
from hrieval.metrics.stats import (
    Comparison,
    KruskalResult,
    Magnitude,
    SuccessRate,
    Summary,
    cliffs_delta,
    compare,
    kruskal,
    magnitude,
    success_rate,
    summarize,
)
from hrieval.metrics.tolerance import SMOOTHNESS_TOLERANCE, ZERO_TOLERANCE
from hrieval.metrics.tpix import (
    DEFAULT_POLARITY,
    SEPARATION_POLARITY,
    Normalisation,
    TpixInput,
    percentage_values,
    tpix,
    tpix_with_separation,
)

__all__ = [
    "CLEARANCE_METRICS",
    "SMOOTHNESS_TOLERANCE",
    "ZERO_TOLERANCE",
    "ClearanceMetrics",
    "clearance_metrics",
    "DEFAULT_POLARITY",
    "DEFAULT_SSM",
    "SEPARATION_POLARITY",
    "Comparison",
    "Distance",
    "KruskalResult",
    "Magnitude",
    "Normalisation",
    "PathMetrics",
    "SSMParams",
    "SafetyFigures",
    "SmoothnessVariant",
    "Stopping",
    "SuccessRate",
    "Summary",
    "TpixInput",
    "cliffs_delta",
    "compare",
    "evaluate_path",
    "kruskal",
    "magnitude",
    "pairwise_distance",
    "path_length",
    "percentage_values",
    "protective_distance",
    "safety_figures",
    "smoothness",
    "success_rate",
    "summarize",
    "tcp_length",
    "time_below",
    "tpix",
    "tpix_with_separation",
]
