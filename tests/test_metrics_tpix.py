"""TPIx (Eq. 5) on the paper's Table 1, normalisations, polarity handling, range property."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrieval.errors import HrievalError
from hrieval.metrics import (
    DEFAULT_POLARITY,
    SEPARATION_POLARITY,
    percentage_values,
    tpix,
    tpix_with_separation,
)

# Table 1 percentage columns: time, length, clearance, smoothness
TABLE1 = {
    "KPIECE": {"time": 1.00, "length": 1.00, "clearance": 1.00, "smoothness": 1.00},
    "PRM": {"time": 0.04, "length": 0.09, "clearance": 0.84, "smoothness": 0.00},
    "RRT": {"time": 0.10, "length": 0.12, "clearance": 0.87, "smoothness": 0.09},
    "SPARS": {"time": 0.17, "length": 0.16, "clearance": 0.86, "smoothness": 0.24},
}
EQ5_OF_TABLE1 = {"PRM": 0.9275, "RRT": 0.89, "SPARS": 0.8225, "KPIECE": 0.25}


@pytest.mark.parametrize("normalisation", ["none", "percent"])
def test_table1_percentages_give_eq5_values(normalisation):
    # the KPIECE row is the column maximum, so "percent" leaves the already-normalised values unchanged
    result = tpix(TABLE1, normalisation=normalisation)
    assert set(result) == set(EQ5_OF_TABLE1)
    for planner, expected in EQ5_OF_TABLE1.items():
        assert result[planner] == pytest.approx(expected, abs=1e-12)


def test_table1_printed_tpix_column_is_not_reproduced():
    """Table 1 prints 0.94/0.91/0.86/0.40; its own columns give 0.9275/0.89/0.8225/0.25 (documented)."""
    result = tpix(TABLE1, normalisation="none")
    assert abs(result["KPIECE"] - 0.40) > 0.1
    assert [p for p, _ in sorted(result.items(), key=lambda kv: -kv[1])] == ["PRM", "RRT", "SPARS", "KPIECE"]


def test_percent_normalisation_divides_by_the_largest_mean():
    means = {
        "A": {"time": 0.02, "length": 10.0, "clearance": 0.10, "smoothness": 0.5},
        "B": {"time": 0.08, "length": 40.0, "clearance": 0.05, "smoothness": 0.0},
    }
    v = percentage_values(means)
    assert v == {
        "A": {"time": 0.25, "length": 0.25, "clearance": 1.0, "smoothness": 1.0},
        "B": {"time": 1.0, "length": 1.0, "clearance": 0.5, "smoothness": 0.0},
    }
    result = tpix(means)
    assert result["A"] == pytest.approx((0.75 + 0.75 + 1.0 + 0.0) / 4, abs=1e-15)
    assert result["B"] == pytest.approx((0.0 + 0.0 + 0.5 + 1.0) / 4, abs=1e-15)


def test_minmax_normalisation():
    means = {
        "A": {"time": 1.0, "clearance": 0.2},
        "B": {"time": 3.0, "clearance": 0.2},
        "C": {"time": 2.0, "clearance": 0.2},
    }
    v = percentage_values(means, normalisation="minmax")
    assert {p: v[p]["time"] for p in v} == {"A": 0.0, "B": 1.0, "C": 0.5}
    assert {p: v[p]["clearance"] for p in v} == {"A": 0.0, "B": 0.0, "C": 0.0}  # max == min
    assert tpix(means, normalisation="minmax") == {"A": 0.5, "B": 0.0, "C": 0.25}


def test_percent_with_all_zero_metric_and_negative_values():
    v = percentage_values({"A": {"smoothness": 0.0}, "B": {"smoothness": 0.0}})
    assert v == {"A": {"smoothness": 1.0}, "B": {"smoothness": 1.0}}  # all equal (docs/metrics.md)
    with pytest.raises(HrievalError, match="negative mean.*use normalisation='minmax'"):
        percentage_values({"A": {"time": -1.0}, "B": {"time": 1.0}})


def test_polarity_errors_and_extra_metrics():
    means = {"A": {"time": 1.0, "jerk": 2.0}, "B": {"time": 2.0, "jerk": 1.0}}
    with pytest.raises(HrievalError, match="metric 'jerk' has no polarity; known metrics: clearance, length"):
        tpix(means)
    result = tpix(means, polarity={**DEFAULT_POLARITY, "jerk": 1})
    assert result == {"A": pytest.approx((0.5 + 0.0) / 2), "B": pytest.approx((0.0 + 0.5) / 2)}
    with pytest.raises(HrievalError, match="expected 0 or 1"):
        tpix(means, polarity={"time": 1, "jerk": 0.5})


def test_ragged_empty_and_out_of_range_inputs():
    with pytest.raises(HrievalError, match="planner 'B' has metrics"):
        tpix({"A": {"time": 1.0, "length": 1.0}, "B": {"time": 1.0}})
    with pytest.raises(HrievalError, match="no planners"):
        tpix({})
    with pytest.raises(HrievalError, match=r"expects percentage values in \[0, 1\]"):
        tpix({"A": {"time": 1.5}}, normalisation="none")
    with pytest.raises(HrievalError, match="unknown normalisation 'zscore'"):
        tpix(TABLE1, normalisation="zscore")
    with pytest.raises(HrievalError, match="expected a finite number"):
        tpix({"A": {"time": float("nan")}, "B": {"time": 1.0}})


def test_tpix_with_separation_adds_a_higher_is_better_metric():
    assert SEPARATION_POLARITY["min_separation"] == 0
    separation = {"KPIECE": 0.2, "PRM": 0.4, "RRT": 0.3, "SPARS": 0.1}
    rows = {p: {**row, "min_separation": separation[p]} for p, row in TABLE1.items()}
    result = tpix_with_separation(rows)
    # percent: separation V = sep / 0.4, polarity 0 → contributes V; n = 5
    for planner, sep in separation.items():
        four = EQ5_OF_TABLE1[planner] * 4
        assert result[planner] == pytest.approx((four + sep / 0.4) / 5, abs=1e-12)
    # the paper's TPIx is unchanged by the extension
    assert tpix(TABLE1)["PRM"] == pytest.approx(0.9275, abs=1e-12)
    with pytest.raises(HrievalError, match="planner 'KPIECE' has no 'min_separation'"):
        tpix_with_separation(TABLE1)


metric_values = st.floats(min_value=0.0, max_value=1e6, allow_nan=False, allow_infinity=False)
planner_rows = st.fixed_dictionaries(
    {"time": metric_values, "length": metric_values, "clearance": metric_values, "smoothness": metric_values}
)


@settings(max_examples=200, deadline=None)
@given(
    table=st.dictionaries(st.sampled_from(["RRT", "PRM", "KPIECE", "SPARS", "EST"]), planner_rows, min_size=1),
    normalisation=st.sampled_from(["percent", "minmax"]),
)
def test_tpix_is_in_unit_interval(table, normalisation):
    result = tpix(table, normalisation=normalisation)
    assert set(result) == set(table)
    for value in result.values():
        assert 0.0 <= value <= 1.0


def test_sub_tolerance_means_are_zero_and_an_all_zero_column_is_all_equal():
    """E1's straight paths: smoothness means of 1e-16 must not become 0.33 / 1.00 (noise over noise)."""
    means = {
        "A": {"time": 1.0, "length": 2.0, "clearance": 0.1, "smoothness": 3e-16},
        "B": {"time": 2.0, "length": 2.0, "clearance": 0.2, "smoothness": 1e-16},
    }
    v = percentage_values(means)
    assert v["A"]["smoothness"] == v["B"]["smoothness"] == 1.0
    assert v["A"]["time"] == 0.5 and v["B"]["clearance"] == 1.0
    # TPIx then ranks on the other metrics only: the smoothness term is the same for both
    index = tpix(means)
    assert index["A"] - index["B"] == pytest.approx(((1 - 0.5) - (1 - 1.0) + 0.5 - 1.0) / 4)
    # a real smoothness difference is still a difference
    means["A"]["smoothness"] = 0.2
    assert percentage_values(means)["B"]["smoothness"] == 0.0  # 1e-16 is 0, A has 0.2
