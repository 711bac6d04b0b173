"""The pieces PRM and SPARS share (hrieval.planning.roadmap): the nearest-neighbour query."""

from __future__ import annotations

import numpy as np

from hrieval.planning.roadmap import k_nearest


def test_k_nearest_is_the_k_nearest_rows_nearest_first():
    X = np.array([[3.0, 0.0], [0.9, 0.0], [0.0, 2.5], [2.0, 0.0], [0.0, 1.0], [5.0, 5.0]])
    idx, d = k_nearest(X, np.zeros(2), 4)
    assert idx == [1, 4, 3, 2]
    assert d == [0.9, 1.0, 2.0, 2.5]


def test_k_nearest_with_k_at_least_n_returns_every_row_sorted_ties_in_index_order():
    X = np.array([[2.0], [0.5], [1.0], [-1.0]])
    assert k_nearest(X, np.zeros(1), 4) == ([1, 2, 3, 0], [0.5, 1.0, 1.0, 2.0])
    assert k_nearest(X, np.zeros(1), 10)[0] == [1, 2, 3, 0]
