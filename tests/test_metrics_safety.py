"""ISO/TS 15066 protective separation distance and the per-execution safety figures."""

from __future__ import annotations

import numpy as np
import pytest

from hrieval.errors import HrievalError
from hrieval.metrics import (
    DEFAULT_SSM,
    SafetyFigures,
    SSMParams,
    protective_distance,
    safety_figures,
    time_below,
)


def test_default_parameters_are_the_documented_ones():
    p = SSMParams()
    assert (p.human_speed_mps, p.reaction_time_s, p.stopping_time_s) == (1.6, 0.1, 0.3)
    assert (p.intrusion_m, p.human_uncertainty_m, p.robot_uncertainty_m) == (0.0, 0.02, 0.02)
    assert p.stopping == "constant_speed" and p == DEFAULT_SSM


def test_protective_distance_by_hand():
    # S_p = 1.6·(0.1 + 0.3) + v·0.1 + v·0.3 + 0 + 0.02 + 0.02 = 0.68 + 0.4 v
    v = np.array([0.0, 0.25, 1.0])
    np.testing.assert_allclose(protective_distance(v), [0.68, 0.78, 1.08], rtol=0, atol=1e-15)
    # constant deceleration: S_s = (v/2)·T_s → 0.68 + 0.25 v
    decel = SSMParams(stopping="constant_deceleration")
    np.testing.assert_allclose(protective_distance(v, params=decel), [0.68, 0.7425, 0.93], rtol=0, atol=1e-15)
    custom = SSMParams(
        human_speed_mps=2.0,
        reaction_time_s=0.05,
        stopping_time_s=0.2,
        intrusion_m=0.1,
        human_uncertainty_m=0.0,
        robot_uncertainty_m=0.01,
    )
    # 2.0·0.25 + 0.5·0.05 + 0.5·0.2 + 0.1 + 0 + 0.01 = 0.5 + 0.025 + 0.1 + 0.11 = 0.735
    assert float(protective_distance(0.5, params=custom)) == pytest.approx(0.735, abs=1e-15)
    grid = protective_distance(np.full((2, 3), 0.5))
    assert grid.shape == (2, 3) and np.all(grid == pytest.approx(0.88))


def test_protective_distance_rejects_bad_input():
    with pytest.raises(HrievalError, match="negative or non-finite"):
        protective_distance([0.1, -0.2])
    with pytest.raises(HrievalError, match=r"SSMParams.stopping_time_s is -0.1; expected a finite number >= 0"):
        SSMParams(stopping_time_s=-0.1)
    with pytest.raises(HrievalError, match="valid stopping models: constant_deceleration, constant_speed"):
        SSMParams(stopping="braking")


def test_time_below_scalar_and_per_sample_durations():
    sep = [1.0, 0.5, 0.4, 0.9, 0.3]
    assert time_below(sep, 0.6, 0.1) == pytest.approx(0.3, abs=1e-15)
    assert time_below(sep, [0.6, 0.6, 0.3, 0.6, 0.6], [0.1, 0.2, 0.4, 0.8, 1.6]) == pytest.approx(1.8)
    assert time_below(sep, 0.2, 0.1) == 0.0
    with pytest.raises(HrievalError, match=r"protective_m has shape \(2,\); expected \(5,\)"):
        time_below(sep, [0.6, 0.6], 0.1)
    with pytest.raises(HrievalError, match="negative durations"):
        time_below(sep, 0.6, -0.1)


def test_safety_figures_by_hand():
    # S_p at 0.2 m/s = 0.76 m; sample 2 is stationary (speed 0), so not a violation by default
    fig = safety_figures(
        separation_m=[1.0, 0.5, 0.5, 1.0, 0.3, 0.2],
        robot_speed_mps=[0.2, 0.2, 0.0, 0.2, 0.2, 0.5],
        time_s=[0.0, 0.1, 0.25, 0.3, 0.45, 0.5],
        replans=2,
    )
    assert fig == SafetyFigures(
        min_separation_m=0.2,
        protective_distance_max_m=pytest.approx(0.88, abs=1e-15),
        time_below_protective_s=pytest.approx(0.15 + 0.05, abs=1e-15),  # samples 1 and 4; the last lasts 0
        stops=2,  # violations begin at samples 1 and 4
        replans=2,
    )
    counting = safety_figures(
        separation_m=[1.0, 0.5, 0.5, 1.0, 0.3, 0.2],
        robot_speed_mps=[0.2, 0.2, 0.0, 0.2, 0.2, 0.5],
        time_s=[0.0, 0.1, 0.25, 0.3, 0.45, 0.5],
        ignore_stationary=False,
    )
    assert counting.time_below_protective_s == pytest.approx(0.15 + 0.05 + 0.05, abs=1e-15)
    assert (counting.stops, counting.replans) == (2, 0)  # samples 1–2 are one episode


def test_safety_figures_violation_at_the_first_sample_counts_as_a_stop():
    fig = safety_figures(separation_m=[0.1, 0.1, 2.0], robot_speed_mps=[0.3, 0.3, 0.3], time_s=[0.0, 1.0, 2.0])
    assert (fig.stops, fig.time_below_protective_s, fig.min_separation_m) == (1, 2.0, 0.1)
    safe = safety_figures(separation_m=[3.0, 2.0], robot_speed_mps=[1.0, 1.0], time_s=[0.0, 1.0])
    assert (safe.stops, safe.time_below_protective_s) == (0, 0.0)


def test_safety_figures_validation():
    with pytest.raises(HrievalError, match=r"robot_speed_mps has shape \(1,\); expected \(2,\)"):
        safety_figures(separation_m=[1.0, 1.0], robot_speed_mps=[0.1], time_s=[0.0, 1.0])
    with pytest.raises(HrievalError, match="not non-decreasing"):
        safety_figures(separation_m=[1.0, 1.0], robot_speed_mps=[0.1, 0.1], time_s=[1.0, 0.0])
    with pytest.raises(HrievalError, match="at least one sample"):
        safety_figures(separation_m=[], robot_speed_mps=[], time_s=[])
    with pytest.raises(HrievalError, match="replans"):
        safety_figures(separation_m=[1.0], robot_speed_mps=[0.1], time_s=[0.0], replans=-1)
