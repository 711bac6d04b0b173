"""Summary statistics, Wilson intervals, Mann–Whitney + Cliff's delta, Kruskal–Wallis."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps

from hrieval.errors import HrievalError
from hrieval.metrics import cliffs_delta, compare, kruskal, magnitude, success_rate, summarize


def test_summarize_against_numpy_and_scipy():
    rng = np.random.default_rng(11)
    x = rng.lognormal(mean=-3.0, sigma=0.8, size=50)  # planning-time-like, skewed
    s = summarize(x)
    assert (s.n, s.n_missing, s.confidence) == (50, 0, 0.95)
    assert s.mean == pytest.approx(np.mean(x), rel=1e-15)
    assert s.std == pytest.approx(np.std(x, ddof=1), rel=1e-15)
    assert s.median == pytest.approx(np.median(x), rel=1e-15)
    assert (s.p25, s.p75) == pytest.approx(tuple(np.percentile(x, [25, 75])), rel=1e-15)
    assert (s.min, s.max) == (x.min(), x.max())
    lo, hi = sps.t.interval(0.95, 49, loc=np.mean(x), scale=sps.sem(x))
    assert (s.ci_low, s.ci_high) == pytest.approx((lo, hi), rel=1e-12)


def test_summarize_known_small_sample():
    s = summarize([1.0, 2.0, 3.0, 4.0])
    assert (s.mean, s.median, s.p25, s.p75) == (2.5, 2.5, 1.75, 3.25)
    assert s.std == pytest.approx(math.sqrt(5.0 / 3.0), rel=1e-15)
    half = 3.182446305284263 * math.sqrt(5.0 / 3.0) / 2.0  # t_{0.975, 3} = 3.18245
    assert (s.ci_low, s.ci_high) == pytest.approx((2.5 - half, 2.5 + half), rel=1e-12)
    s90 = summarize([1.0, 2.0, 3.0, 4.0], confidence=0.90)
    assert s90.ci_high - s90.ci_low < s.ci_high - s.ci_low


def test_summarize_nan_empty_single_and_constant():
    s = summarize([1.0, float("nan"), 3.0])
    assert (s.n, s.n_missing, s.mean, s.min, s.max) == (2, 1, 2.0, 1.0, 3.0)
    empty = summarize([])
    assert (empty.n, empty.n_missing) == (0, 0) and math.isnan(empty.mean) and math.isnan(empty.ci_low)
    all_nan = summarize([float("nan")] * 3)
    assert (all_nan.n, all_nan.n_missing) == (0, 3) and math.isnan(all_nan.median)
    one = summarize([4.2])
    assert (one.n, one.mean, one.median, one.min) == (1, 4.2, 4.2, 4.2)
    assert math.isnan(one.std) and math.isnan(one.ci_low) and math.isnan(one.ci_high)
    const = summarize([0.5] * 5)
    assert (const.std, const.ci_low, const.ci_high) == (0.0, 0.5, 0.5)
    with pytest.raises(HrievalError, match="contains inf"):
        summarize([1.0, float("inf")])
    with pytest.raises(HrievalError, match=r"has shape \(2, 2\); expected \(N,\)"):
        summarize(np.zeros((2, 2)))


# Wilson 95 % bounds, z = 1.959964: closed forms for k = 0 and k = n are z²/(n + z²) and n/(n + z²)
Z2 = 1.959963984540054**2


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        (0, 10, 0.0, Z2 / (10 + Z2)),  # 0.27753
        (5, 10, 0.2365930905, 0.7634069095),
        (10, 10, 10 / (10 + Z2), 1.0),  # 0.72247
        (1, 20, 0.0088814, 0.2361311),
        (45, 50, 0.78640, 0.95652),  # by hand: centre 0.87146, half-width 0.08506
    ],
)
def test_wilson_interval_known_values(k, n, low, high):
    r = success_rate(k, n)
    tol = 5e-5 if n == 50 else 1e-7
    assert r.rate == k / n
    assert r.low == pytest.approx(low, abs=tol)
    assert r.high == pytest.approx(high, abs=tol)
    ref = sps.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert (r.low, r.high) == pytest.approx((ref.low, ref.high), abs=1e-12)
    rate, lo, hi = r  # unpacks as a (rate, low, high) triple
    assert (rate, lo, hi) == (r.rate, r.low, r.high)


def test_success_rate_edges():
    r0 = success_rate(0, 0)
    assert math.isnan(r0.rate) and math.isnan(r0.low) and math.isnan(r0.high)
    assert success_rate(0, 10).low == 0.0 and success_rate(10, 10).high == 1.0
    with pytest.raises(HrievalError, match="0 <= successes <= n"):
        success_rate(11, 10)
    with pytest.raises(HrievalError, match="0 <= successes <= n"):
        success_rate(2.5, 10)
    wider = success_rate(5, 10, confidence=0.99)
    assert wider.low < success_rate(5, 10).low


def test_cliffs_delta_known_arrays():
    assert cliffs_delta([1, 2, 3], [4, 5, 6]) == -1.0
    assert cliffs_delta([4, 5, 6], [1, 2, 3]) == 1.0
    assert cliffs_delta([1, 2, 3], [1, 2, 3]) == 0.0
    # pairs a > b: (3,2) → 1; a < b: (1,2),(1,4),(2,4),(3,4) → 4; ties (2,2) → 0; δ = (1 − 4)/6
    assert cliffs_delta([1, 2, 3], [2, 4]) == pytest.approx(-0.5, abs=1e-15)
    # brute force on random data
    rng = np.random.default_rng(5)
    a, b = rng.integers(0, 6, 17), rng.integers(0, 6, 11)
    brute = (np.sign(a[:, None] - b[None, :])).sum() / (a.size * b.size)
    assert cliffs_delta(a, b) == pytest.approx(brute, abs=1e-15)


@pytest.mark.parametrize(
    ("delta", "label"),
    [(0.0, "negligible"), (0.146, "negligible"), (-0.147, "small"), (0.329, "small"), (0.33, "medium")]
    + [(-0.473, "medium"), (0.474, "large"), (-1.0, "large")],
)
def test_magnitude_thresholds(delta, label):
    assert magnitude(delta) == label


def test_compare_against_scipy_and_identity_of_u_and_delta():
    rng = np.random.default_rng(9)
    a = rng.normal(0.0, 1.0, 40)
    b = rng.normal(0.8, 1.0, 35)
    c = compare(a, b)
    ref = sps.mannwhitneyu(a, b, alternative="two-sided")
    assert (c.n_a, c.n_b) == (40, 35)
    assert c.u_statistic == ref.statistic and c.p_value == pytest.approx(ref.pvalue, rel=1e-12)
    assert c.cliffs_delta == pytest.approx(2 * c.u_statistic / (40 * 35) - 1, abs=1e-12)
    assert c.cliffs_delta < 0 and c.magnitude in ("medium", "large")
    assert c.p_value < 0.01


def test_compare_known_small_case_and_nan_dropping():
    c = compare([1.0, 2.0, 3.0, float("nan")], [4.0, 5.0, 6.0])
    assert (c.n_a, c.cliffs_delta, c.magnitude, c.u_statistic) == (3, -1.0, "large", 0.0)
    assert c.p_value == pytest.approx(0.1, abs=1e-12)  # exact: 2 · 1 / C(6, 3) = 0.1
    same = compare([1.0, 1.0, 1.0], [1.0, 1.0])
    assert (same.cliffs_delta, same.magnitude, same.p_value) == (0.0, "negligible", 1.0)
    with pytest.raises(HrievalError, match="expected >= 1 each"):
        compare([float("nan")], [1.0])


def test_kruskal_against_scipy_and_degenerate_cases():
    groups = {"RRT": [1.0, 2.0, 3.0, 4.0], "PRM": [5.0, 6.0, 7.0], "KPIECE": [2.5, 8.0, 9.0, 10.0]}
    r = kruskal(groups)
    ref = sps.kruskal(*groups.values())
    assert r.statistic == pytest.approx(ref.statistic, rel=1e-12) and r.p_value == pytest.approx(ref.pvalue)
    assert dict(r.sizes) == {"RRT": 4, "PRM": 3, "KPIECE": 4}
    flat = kruskal({"a": [1.0, 1.0], "b": [1.0], "c": [1.0, float("nan")]})
    assert (flat.statistic, flat.p_value) == (0.0, 1.0)
    with pytest.raises(HrievalError, match="expected >= 2 groups"):
        kruskal({"a": [1.0]})
    with pytest.raises(HrievalError, match=r"groups \['b'\] have no values"):
        kruskal({"a": [1.0], "b": []})


@settings(max_examples=100, deadline=None)
@given(
    a=st.lists(st.integers(-20, 20), min_size=1, max_size=25),
    b=st.lists(st.integers(-20, 20), min_size=1, max_size=25),
)
def test_cliffs_delta_is_antisymmetric_and_bounded(a, b):
    d = cliffs_delta(a, b)
    assert -1.0 <= d <= 1.0
    assert cliffs_delta(b, a) == pytest.approx(-d, abs=1e-15)
