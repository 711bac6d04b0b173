"""Summary statistics and planner comparisons that hold up in a results table (docs/metrics.md §4).

- :func:`summarize`: n, mean, std, median, 95 % t-interval of the mean, quartiles, range.
- :func:`success_rate`: a proportion with its Wilson score interval (sound at 0 % and 100 %, unlike the
  normal-approximation interval).
- :func:`compare`: two planners, Mann–Whitney U (two-sided) and Cliff's delta with its magnitude.
- :func:`kruskal`: more than two planners, Kruskal–Wallis H.
- :func:`bootstrap_mean_interval`: a percentile-bootstrap interval of the mean, within the data's range
  (what the HTML report shows: a time's interval never goes below 0).

Planner metrics (time, length, ...) are skewed and heavy-tailed, hence the rank-based tests. NaN entries
(e.g. the length of an unsolved run) are dropped and counted in ``n_missing``; ±inf is refused.

``scipy.stats`` (≈ 1 s to import) is imported inside the functions that need it, so that importing
:mod:`hrieval.metrics` on the planning path costs nothing of it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrieval.errors import HrievalError

Magnitude = Literal["negligible", "small", "medium", "large"]
"""Cliff's delta magnitude (Romano et al. 2006): |δ| < 0.147, < 0.33, < 0.474, ≥ 0.474."""

_MAGNITUDE_THRESHOLDS = ((0.147, "negligible"), (0.33, "small"), (0.474, "medium"))


def _sps():
    """``scipy.stats``, imported on first use (see the module docstring)."""
    from scipy import stats

    return stats


def _sample(name: str, values: ArrayLike) -> tuple[NDArray, int]:
    """(finite values, number of NaNs dropped) of a 1-D sample; inf is refused."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1:
        raise HrievalError(f"{name} has shape {arr.shape}; expected (N,) float64")
    nan = np.isnan(arr)
    if np.isinf(arr).any():
        raise HrievalError(f"{name} of shape {arr.shape} contains inf; expected finite values (NaN = missing)")
    return arr[~nan], int(nan.sum())


@dataclass(frozen=True, slots=True)
class Summary:
    """Descriptive statistics of one sample (NaNs dropped). With n = 0 every statistic is NaN."""

    n: int
    """Number of values used (NaNs excluded)."""
    n_missing: int
    """Number of NaN values dropped."""
    mean: float
    """Arithmetic mean."""
    std: float
    """Sample standard deviation (ddof = 1); NaN when n < 2."""
    median: float
    """50th percentile."""
    ci_low: float
    """Lower bound of the two-sided t-interval of the mean, mean − t_{1−α/2, n−1} · std / √n; NaN if n < 2."""
    ci_high: float
    """Upper bound of that interval."""
    p25: float
    """25th percentile (linear interpolation, NumPy's default)."""
    p75: float
    """75th percentile."""
    min: float
    """Smallest value."""
    max: float
    """Largest value."""
    confidence: float
    """Confidence level of the interval, e.g. 0.95."""


def summarize(values: ArrayLike, *, confidence: float = 0.95) -> Summary:
    """Summary of a 1-D sample; NaNs are dropped and counted, an empty sample gives NaN statistics.

    The interval is the Student-t interval of the mean, ``x̄ ± t_{(1+confidence)/2, n−1} · s / √n``;
    it is (x̄, x̄) when all values are equal and NaN when n < 2.

    Args:
        values: (N,) float64, e.g. the planning times of one planner's runs.
        confidence: level of the interval, in (0, 1).
    """
    if not 0.0 < confidence < 1.0:
        raise HrievalError(f"confidence is {confidence}; expected a level in (0, 1), e.g. 0.95")
    x, missing = _sample("values", values)
    n = int(x.size)
    nan = math.nan
    if n == 0:
        return Summary(0, missing, nan, nan, nan, nan, nan, nan, nan, nan, nan, confidence)
    mean = float(x.mean())
    p25, median, p75 = (float(v) for v in np.percentile(x, [25.0, 50.0, 75.0]))
    if n >= 2:
        std = float(x.std(ddof=1))
        half = float(_sps().t.ppf(0.5 + confidence / 2.0, n - 1)) * std / math.sqrt(n)
        lo, hi = mean - half, mean + half
    else:
        std = lo = hi = nan
    return Summary(n, missing, mean, std, median, lo, hi, p25, p75, float(x.min()), float(x.max()), confidence)


@dataclass(frozen=True, slots=True)
class SuccessRate:
    """A success proportion with its Wilson score interval; unpacks as ``rate, low, high``."""

    rate: float
    """successes / n; NaN when n = 0."""
    low: float
    """Lower Wilson bound; NaN when n = 0."""
    high: float
    """Upper Wilson bound; NaN when n = 0."""
    successes: int
    """Number of successes."""
    n: int
    """Number of trials."""
    confidence: float
    """Confidence level of the interval."""

    def __iter__(self) -> Iterator[float]:
        return iter((self.rate, self.low, self.high))


def success_rate(successes: int, n: int, *, confidence: float = 0.95) -> SuccessRate:
    """Success rate p̂ = k/n with the Wilson score interval (Wilson 1927).

    .. math::

        \\frac{\\hat p + z^2/(2n)}{1 + z^2/n} \\pm \\frac{z}{1 + z^2/n}
        \\sqrt{\\frac{\\hat p(1-\\hat p)}{n} + \\frac{z^2}{4n^2}},
        \\qquad z = \\Phi^{-1}\\big(\\tfrac{1+c}{2}\\big)

    The bounds are exactly 0 for k = 0 and 1 for k = n. n = 0 gives NaN rate and bounds.
    """
    if not 0.0 < confidence < 1.0:
        raise HrievalError(f"confidence is {confidence}; expected a level in (0, 1), e.g. 0.95")
    if int(n) != n or int(successes) != successes or n < 0 or not 0 <= successes <= n:
        raise HrievalError(f"got {successes} successes of n = {n}; expected integers with 0 <= successes <= n")
    k, n = int(successes), int(n)
    if n == 0:
        return SuccessRate(math.nan, math.nan, math.nan, 0, 0, confidence)
    p = k / n
    z = float(_sps().norm.ppf(0.5 + confidence / 2.0))
    z2n = z * z / n
    centre = (p + z2n / 2.0) / (1.0 + z2n)
    half = z / (1.0 + z2n) * math.sqrt(p * (1.0 - p) / n + z2n / (4.0 * n))
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return SuccessRate(p, low, high, k, n, confidence)


def cliffs_delta(a: ArrayLike, b: ArrayLike) -> float:
    """Cliff's delta ``δ = (#{a_i > b_j} − #{a_i < b_j}) / (n_a n_b)`` ∈ [−1, 1] (Cliff 1993).

    δ > 0: values of ``a`` tend to be larger than those of ``b``. O((n_a + n_b) log n_b) via sorting.
    NaNs are dropped; both samples must keep at least one value.
    """
    x, _ = _sample("a", a)
    y, _ = _sample("b", b)
    if x.size == 0 or y.size == 0:
        raise HrievalError(f"samples have {x.size} and {y.size} values (NaN excluded); expected >= 1 each")
    return _cliffs_delta(x, y)


def _cliffs_delta(x: NDArray, y: NDArray) -> float:
    ys = np.sort(y)
    below = np.searchsorted(ys, x, side="left")  # #{b_j < a_i}
    above = ys.size - np.searchsorted(ys, x, side="right")  # #{b_j > a_i}
    return float(int(below.sum()) - int(above.sum())) / (x.size * ys.size)


def magnitude(delta: float) -> Magnitude:
    """Magnitude label of Cliff's delta, thresholds 0.147 / 0.33 / 0.474 (Romano et al. 2006)."""
    d = abs(delta)
    for threshold, label in _MAGNITUDE_THRESHOLDS:
        if d < threshold:
            return label  # type: ignore[return-value]
    return "large"


@dataclass(frozen=True, slots=True)
class Comparison:
    """Two samples compared: Mann–Whitney U test and Cliff's delta (NaNs dropped)."""

    n_a: int
    """Values of ``a`` used."""
    n_b: int
    """Values of ``b`` used."""
    u_statistic: float
    """Mann–Whitney U of ``a`` (SciPy's convention: #{a_i > b_j} + ½ #{a_i = b_j})."""
    p_value: float
    """Two-sided p-value of H0 "a and b come from the same distribution"; 1 when all values are equal."""
    cliffs_delta: float
    """Cliff's delta of ``a`` over ``b``; δ = 2U/(n_a n_b) − 1."""
    magnitude: Magnitude
    """Label of |δ|: negligible, small, medium, large."""


def compare(a: ArrayLike, b: ArrayLike) -> Comparison:
    """Compare two planners' values of one metric: Mann–Whitney U (two-sided) + Cliff's delta.

    Args:
        a: (N_a,) float64 values of the first planner.
        b: (N_b,) float64 values of the second planner.
    """
    x, _ = _sample("a", a)
    y, _ = _sample("b", b)
    if x.size == 0 or y.size == 0:
        raise HrievalError(f"samples have {x.size} and {y.size} values (NaN excluded); expected >= 1 each")
    res = _sps().mannwhitneyu(x, y, alternative="two-sided")
    delta = _cliffs_delta(x, y)
    return Comparison(int(x.size), int(y.size), float(res.statistic), float(res.pvalue), delta, magnitude(delta))


@dataclass(frozen=True, slots=True)
class KruskalResult:
    """Kruskal–Wallis H test over several planners (NaNs dropped)."""

    statistic: float
    """H, tie-corrected; 0 when all values are equal."""
    p_value: float
    """p-value of H0 "all groups come from the same distribution"; 1 when all values are equal."""
    sizes: Mapping[str, int]
    """Values used per group."""


def kruskal(groups: Mapping[str, ArrayLike]) -> KruskalResult:
    """Kruskal–Wallis H test of ≥ 2 groups (planner name → values), e.g. all planners of an experiment.

    When every value of every group is equal the tie correction is 0/0; we report H = 0, p = 1 (no
    difference can be detected) rather than SciPy's NaN with a warning.
    """
    if len(groups) < 2:
        raise HrievalError(f"got {len(groups)} group(s); expected >= 2 groups, name -> values")
    samples = {name: _sample(f"groups[{name!r}]", values)[0] for name, values in groups.items()}
    empty = sorted(name for name, x in samples.items() if x.size == 0)
    if empty:
        raise HrievalError(f"groups {empty} have no values (NaN excluded); expected >= 1 value each")
    sizes = MappingProxyType({name: int(x.size) for name, x in samples.items()})
    pooled = np.concatenate(list(samples.values()))
    if np.all(pooled == pooled[0]):
        return KruskalResult(0.0, 1.0, sizes)
    res = _sps().kruskal(*samples.values())
    return KruskalResult(float(res.statistic), float(res.pvalue), sizes)


def bootstrap_mean_interval(
    values: ArrayLike, *, confidence: float = 0.95, resamples: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """Percentile-bootstrap interval (low, high) of the mean of ``values`` (NaNs dropped); NaN, NaN if n < 2.

    Every resampled mean lies between the sample's minimum and maximum, so the interval of a non-negative
    quantity (a time, a length, a clearance) never goes below 0 — unlike the t-interval of :func:`summarize`,
    which is symmetric about the mean and does for skewed times. ``seed`` makes it reproducible
    (``scipy.stats.bootstrap``, ``method="percentile"``).

    Args:
        values: (N,) float64 sample.
        confidence: level of the interval, in (0, 1).
        resamples: bootstrap resamples.
        seed: seed of the resampling.
    """
    if not 0.0 < confidence < 1.0:
        raise HrievalError(f"confidence is {confidence}; expected a level in (0, 1), e.g. 0.95")
    x, _ = _sample("values", values)
    if x.size < 2:
        return math.nan, math.nan
    if np.all(x == x[0]):
        return float(x[0]), float(x[0])
    res = _sps().bootstrap(
        (x,),
        np.mean,
        n_resamples=resamples,
        confidence_level=confidence,
        method="percentile",
        random_state=np.random.default_rng(seed),
        vectorized=True,
    )
    ci = res.confidence_interval
    return float(ci.low), float(ci.high)
