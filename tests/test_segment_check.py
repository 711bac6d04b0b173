"""The discrete motion check in one compiled call checks exactly the states the NumPy formula did."""

from __future__ import annotations

import math

import numpy as np


def _reference(checker, a, b, inv_resolution):
    delta = b - a
    n = max(1, math.ceil(math.sqrt(float(delta @ delta)) * inv_resolution))
    states = a + delta * (np.arange(1, n + 1) / n)[:, None]
    return bool(checker.check(states).valid.all()), n


def test_segment_valid_matches_the_interpolated_states(setups):
    checker = setups("E2").checker
    m = checker.model
    rng = np.random.default_rng(7)
    inv_resolution = 1.0 / 0.05
    outcomes = set()
    # Steps off the resolution's multiples: at |b - a| = 0.3 exactly, ceil(0.3 * 20) is 6 or 7 by the last bit of
    # the dot product, which NumPy's BLAS and the kernel may round differently on another CPU.
    for step in (0.01, 0.313, 1.017, 25.0):  # 25 rad: more states than the 256-row buffer, which grows
        for _ in range(60):
            a = rng.uniform(m.lower, m.upper)
            d = rng.normal(size=m.dof)
            b = np.clip(a + step * d / np.linalg.norm(d), m.lower, m.upper)
            got = checker.segment_valid(a, b, inv_resolution)
            assert got == _reference(checker, a, b, inv_resolution)
            outcomes.add(got[0])
    assert outcomes == {True, False}  # both free and blocked motions were exercised
