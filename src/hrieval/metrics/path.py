"""Per-plan path metrics: joint-space length, smoothness, clearance, Cartesian ``tool0`` length (docs/metrics.md).

The formulas are those of MoveIt's ``BenchmarkExecutor`` and OMPL's ``PathGeometric`` (see
docs/metrics.md §2); the paper (Hernández et al. 2024, §3.4) reports them under
the names length, smoothness and clearance.

Shapes: a path ``q`` is an (N, dof) float64 array of N waypoints in radians; a ``tool0`` path is (N, 3)
in metres. Every function is vectorised over waypoints (no Python loop), and :func:`evaluate_path`
validates its inputs once and then runs the unchecked kernels, so one call on a 100-waypoint 6-DoF path
costs tens of microseconds.

Joint-space distance ``d`` is L2 (OMPL's ``RealVectorStateSpace``) or L1 (MoveIt's
``RobotState::distance``, all distance factors 1). Joints are treated as bounded revolute joints: no
wrap-around is applied (the UR3's joints are revolute with ±2π limits, not continuous).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrieval.errors import HrievalError
from hrieval.metrics import _validate
from hrieval.metrics.tolerance import SMOOTHNESS_TOLERANCE, snap

Distance = Literal["l2", "l1"]
"""Joint-space metric: ``"l2"`` = √Σ Δq_j² (OMPL), ``"l1"`` = Σ |Δq_j| (MoveIt)."""

SmoothnessVariant = Literal["moveit", "ompl"]
"""``"moveit"``: Σ (2(π − θ))² / N; ``"ompl"``: Σ (2(π − θ)/(a + b))² (see :func:`smoothness`)."""


# --- unchecked kernels (inputs already validated) ---------------------------------------------------


def _norms(diff: NDArray, distance: Distance) -> NDArray:
    """Row norms of an (M, dof) array: (M,). ``einsum`` avoids ``np.linalg.norm``'s per-call overhead."""
    if distance == "l2":
        return np.sqrt(np.einsum("ij,ij->i", diff, diff))
    return np.abs(diff).sum(axis=1)


def _length_smoothness(q: NDArray, distance: Distance, variant: SmoothnessVariant) -> tuple[float, float]:
    """(length, smoothness) of an (N, dof) path; see :func:`path_length` and :func:`smoothness`.

    Both come from one pass: the segment lengths a, b are shared, and for L2 the squared norms are used
    as they are (a², b², c² need no square root), which is what makes :func:`evaluate_path` cheap.
    """
    n = q.shape[0]
    d = q[1:] - q[:-1]
    if distance == "l2":
        sq = np.einsum("ij,ij->i", d, d)
        seg = np.sqrt(sq)
        length = float(np.add.reduce(seg))
        if n <= 2:
            return length, 0.0
        e = q[2:] - q[:-2]  # from the states themselves, as OMPL computes c = d(s_{k-2}, s_k)
        num = sq[:-1] + sq[1:] - np.einsum("ij,ij->i", e, e)
    else:
        seg = np.abs(d).sum(axis=1)
        length = float(np.add.reduce(seg))
        if n <= 2:
            return length, 0.0
        c = np.abs(q[2:] - q[:-2]).sum(axis=1)
        a2 = seg * seg
        num = a2[:-1] + a2[1:] - c * c
    a = seg[:-1]
    b = seg[1:]
    # A zero-length segment gives 0/0 = NaN (a = 0 implies c = b exactly), an underflowing 2ab gives ±inf;
    # both fail the open-interval test below and the term is skipped, exactly what OMPL's and MoveIt's
    # C++ loops do with the same IEEE arithmetic. errstate only silences the warnings (and lets a turn
    # over segments of ~1e-154 overflow to inf, as it would in C++).
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        cos = num / (2.0 * a * b)
        keep = np.abs(cos) < 1.0  # −1 < cos θ < 1; False for NaN and ±inf
        turn = np.pi - np.arccos(cos[keep])  # π − θ; the factor 2 is applied to the sum (×4 on squares)
        if variant == "ompl":
            turn = turn / (a + b)[keep]
            return length, snap(4.0 * float(np.dot(turn, turn)), SMOOTHNESS_TOLERANCE)
        return length, snap(4.0 * float(np.dot(turn, turn)) / n, SMOOTHNESS_TOLERANCE)


def _tcp_length(tcp_xyz: NDArray) -> float:
    diff = tcp_xyz[1:] - tcp_xyz[:-1]
    return float(np.add.reduce(np.sqrt(np.einsum("ij,ij->i", diff, diff))))


# --- public functions ---------------------------------------------------------------------------------


def pairwise_distance(q_a: ArrayLike, q_b: ArrayLike, *, distance: Distance = "l2") -> NDArray:
    """Joint-space distance between matching rows of two (N, dof) arrays.

    ``d_L2(a, b) = √Σ_j (a_j − b_j)²`` (OMPL ``RealVectorStateSpace::distance``);
    ``d_L1(a, b) = Σ_j |a_j − b_j|`` (MoveIt ``RobotState::distance``).

    Args:
        q_a: (N, dof) float64, radians.
        q_b: (N, dof) float64, radians, same shape as ``q_a``.
        distance: ``"l2"`` or ``"l1"``.

    Returns:
        (N,) float64 distances.
    """
    _validate.choice("distance", distance, Distance)
    a = _validate.float_2d("q_a", q_a)
    b = _validate.float_2d("q_b", q_b)
    if a.shape != b.shape:
        raise HrievalError(f"q_b has shape {b.shape}; expected the shape of q_a, {a.shape}")
    return _norms(a - b, distance)


def path_length(q: ArrayLike, *, distance: Distance = "l2") -> float:
    """Joint-space length ``L = Σ_{k=1}^{N-1} d(q_{k-1}, q_k)`` (docs/metrics.md §1; paper §3.4).

    Args:
        q: (N, dof) float64 waypoints, radians. N = 0 or 1 gives 0.
        distance: ``"l2"`` (OMPL ``PathGeometric::length``) or ``"l1"`` (MoveIt ``path_*_length``).

    Returns:
        The length, in radians of joint motion.
    """
    _validate.choice("distance", distance, Distance)
    arr = _validate.float_2d("q", q)
    return float(_norms(arr[1:] - arr[:-1], distance).sum())


def smoothness(q: ArrayLike, *, variant: SmoothnessVariant = "moveit", distance: Distance = "l2") -> float:
    """Path smoothness from the turning angle at every interior waypoint (docs/metrics.md §1; paper Eq. 3, corrected).

    For k = 2..N-1, with ``a = d(q_{k-2}, q_{k-1})``, ``b = d(q_{k-1}, q_k)``, ``c = d(q_{k-2}, q_k)``, the
    law of cosines gives ``cos θ_k = (a² + b² − c²) / (2ab)`` (the paper prints the denominator without
    the ``2ab``; docs/metrics.md §1). θ_k is the angle at q_{k-1}; π − θ_k is the turn. A term counts only
    when −1 < cos θ_k < 1 (a straight continuation has cos θ = −1 and adds nothing).

    - ``"moveit"`` (MoveIt ``BenchmarkExecutor``, the paper's code):
      ``S = (1/N) Σ_k (2(π − θ_k))²``, and 0 when N ≤ 2.
    - ``"ompl"`` (OMPL ``PathGeometric::smoothness``): ``S = Σ_k (2(π − θ_k) / (a + b))²``, not divided.

    Zero-length segments (a = 0 or b = 0, e.g. a duplicated waypoint) make cos θ = 0/0; the term is
    skipped, as the NaN fails both comparisons in OMPL's and MoveIt's C++ code too.

    With ``distance="l1"``, c = a + b whenever no joint reverses direction across the two segments, so
    such turns score 0: MoveIt's logged smoothness registers only joint-direction reversals.

    Densifying a path (inserting waypoints on its segments) keeps the L2 turning angles, so with L2 the
    MoveIt *sum* Σ (2(π − θ))² is unchanged — but the result is divided by N, so it drops by the factor
    N_old / N_new. The OMPL variant divides each turn by the lengths a + b of the two segments next to it;
    shortening those segments raises it (it estimates curvature, turn per path length). With L1 the
    law-of-cosines "angle" is not scale-invariant, so neither variant keeps its sum. Only a straight
    line stays at exactly 0 under every variant and distance: a value below
    :data:`hrieval.metrics.tolerance.SMOOTHNESS_TOLERANCE` (1e-9; a straight line's rounding gives 1e-16) is
    returned as 0.

    Args:
        q: (N, dof) float64 waypoints, radians.
        variant: ``"moveit"`` or ``"ompl"``.
        distance: ``"l2"`` or ``"l1"``.

    Returns:
        The smoothness; 0 is a straight line, larger is jerkier.
    """
    _validate.choice("smoothness variant", variant, SmoothnessVariant)
    _validate.choice("distance", distance, Distance)
    arr = _validate.float_2d("q", q)
    return _length_smoothness(arr, distance, variant)[1]


def tcp_length(tcp_xyz: ArrayLike) -> float:
    """Cartesian length of a ``tool0`` path, ``Σ_k ‖p_k − p_{k-1}‖₂``, in metres (docs/metrics.md §1).

    This is what the paper reports in cm in §5.1 — a joint-space length has no such unit.

    Args:
        tcp_xyz: (N, 3) float64 positions of ``tool0`` in the base frame, metres.
    """
    return _tcp_length(_validate.float_2d("tcp_xyz", tcp_xyz, cols=3))


@dataclass(frozen=True, slots=True)
class PathMetrics:
    """The per-path figures of docs/metrics.md §1 and MoveIt's ``path_*`` properties, for one path."""

    length: float
    """Joint-space length Σ d(q_{k-1}, q_k) in the metric named by ``distance`` (rad)."""
    smoothness: float
    """Smoothness in the variant named by ``smoothness_variant``, computed with ``distance``."""
    clearance_mean: float
    """(1/N) Σ max(0, c_i): mean distance to the nearest obstacle over waypoints, 0 in collision (m)."""
    clearance_min: float
    """min_i max(0, c_i): the closest approach along the path (m) — the safety figure."""
    tcp_length_m: float
    """Cartesian length of the ``tool0`` path (m)."""
    correct: bool
    """Every waypoint is collision-free and within joint bounds (MoveIt ``path_*_correct``)."""
    waypoints: int
    """N, the number of waypoints."""
    distance: Distance
    """The joint-space metric used for ``length`` and ``smoothness``."""
    smoothness_variant: SmoothnessVariant
    """The smoothness formula used."""


def evaluate_path(
    q: ArrayLike,
    *,
    clearance: ArrayLike,
    tcp_xyz: ArrayLike,
    valid: ArrayLike,
    within_bounds: ArrayLike,
    distance: Distance = "l2",
    smoothness_variant: SmoothnessVariant = "moveit",
) -> PathMetrics:
    """All path metrics of one (interpolated) path in one call; inputs are validated once.

    ``clearance_mean = (1/N) Σ_i max(0, c_i)`` (a waypoint in collision, c_i ≤ 0, contributes 0 but still
    counts in N, as in MoveIt); ``clearance_min = min_i max(0, c_i)``;
    ``correct = all(valid & within_bounds)``.

    Args:
        q: (N, dof) float64 waypoints, radians, N ≥ 1.
        clearance: (N,) float64 per-waypoint distance to the nearest obstacle, metres, from the collision
            checker; values ≤ 0 mean in collision (signed penetration depth is accepted).
        tcp_xyz: (N, 3) float64 ``tool0`` positions, metres.
        valid: (N,) bool, waypoint collision-free.
        within_bounds: (N,) bool, waypoint within joint limits.
        distance: joint-space metric for length and smoothness.
        smoothness_variant: ``"moveit"`` or ``"ompl"``.
    """
    _validate.choice("distance", distance, Distance)
    _validate.choice("smoothness variant", smoothness_variant, SmoothnessVariant)
    # Shapes are checked up front; finiteness is checked on the results instead of with isfinite passes:
    # a NaN or inf anywhere in q (N ≥ 2), tcp_xyz (N ≥ 2) or clearance makes the length, the TCP length
    # or the clearance sum non-finite, so one scalar test per array suffices.
    arr = _validate.float_2d("q", q, check_finite=False)
    n = arr.shape[0]
    if n == 0:
        raise HrievalError("q has shape (0, dof); expected a path of at least one waypoint, (N ≥ 1, dof)")
    cl = _validate.float_1d("clearance", clearance, n=n, check_finite=False)
    tcp = _validate.float_2d("tcp_xyz", tcp_xyz, cols=3, check_finite=False)
    if tcp.shape[0] != n:
        raise HrievalError(f"tcp_xyz has shape {tcp.shape}; expected ({n}, 3), one row per waypoint of q")
    ok = _validate.bool_1d("valid", valid, n=n) & _validate.bool_1d("within_bounds", within_bounds, n=n)

    length, smooth = _length_smoothness(arr, distance, smoothness_variant)
    tcp_len = _tcp_length(tcp)
    if n == 1:
        _validate.finite("q", arr)
        _validate.finite("tcp_xyz", tcp)
    elif not math.isfinite(length):
        _validate.finite("q", arr)
    elif not math.isfinite(tcp_len):
        _validate.finite("tcp_xyz", tcp)
    # max(0, NaN) is NaN, so NaN and +inf survive the clamp and show in the sum; −inf is a collision (0).
    cl_sum = float(np.add.reduce(np.maximum(cl, 0.0)))
    if not math.isfinite(cl_sum):
        _validate.finite("clearance", cl)
    return PathMetrics(
        length=length,
        smoothness=smooth,
        clearance_mean=cl_sum / n,
        clearance_min=max(0.0, float(np.minimum.reduce(cl))),
        tcp_length_m=tcp_len,
        correct=bool(np.logical_and.reduce(ok)),
        waypoints=n,
        distance=distance,
        smoothness_variant=smoothness_variant,
    )
