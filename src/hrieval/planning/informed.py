r"""Direct informed sampling for the path-length objective in a box of joint space (AORRTC's sampler).

Gammell, Srinivasa & Barfoot, "Informed RRT*", IROS 2014, and "Informed sampling for asymptotically optimal
path planning", IEEE T-RO 34(4) 2018. A state can lie on a path of length at most :math:`c` from a start
:math:`x_s` to a goal :math:`x_g` only inside the prolate hyperspheroid (PHS)

.. math:: X_{\hat f} = \{x : \lVert x - x_s\rVert + \lVert x - x_g\rVert \le c\},

with transverse diameter :math:`c`, conjugate diameters :math:`\sqrt{c^2 - c_{min}^2}`,
:math:`c_{min} = \lVert x_g - x_s\rVert`, and measure
:math:`\zeta_n \tfrac{c}{2} (\tfrac{\sqrt{c^2 - c_{min}^2}}{2})^{n-1}` (:math:`\zeta_n` the unit n-ball's).
A uniform sample of it is :math:`x = C L y + (x_s + x_g)/2` with :math:`y` uniform in the unit ball,
:math:`L` the diagonal of the semi-axes and :math:`C` a map of the first axis onto
:math:`(x_g - x_s)/c_{min}` (a Householder reflection here: the PHS is symmetric, so any orthogonal map
with that first column gives the same distribution).

Several start/goal pairs (all the IK solutions of a pose goal) give a union of PHSs, sampled as OMPL's
``PathLengthDirectInfSampler`` does: pick a PHS with probability proportional to its measure, sample it,
reject samples outside the joint bounds, and keep a sample that lies in :math:`k` of the PHSs with
probability :math:`1/k` (so the union is uniform). When the PHSs together measure more than the box,
uniform samples of the box are kept if they lie in any PHS instead. Both give up after ``max_tries``
attempts (OMPL: 100, the number AORRTC passes), and an infinite :math:`c` means uniform in the box.
"""

from __future__ import annotations

import math

import numpy as np

from hrieval.errors import PlanningError


class PathLengthInformedSampler:
    """Uniform samples of {x in the bounds : |x - s| + |x - g| <= c for some start s and goal g}."""

    def __init__(
        self,
        starts: np.ndarray,
        goals: np.ndarray,
        low: np.ndarray,
        high: np.ndarray,
        rng: np.random.Generator,
        *,
        max_tries: int = 100,
    ) -> None:
        """``starts`` (S, n) and ``goals`` (G, n) float64 states; ``low``/``high`` (n,) the box."""
        starts = np.atleast_2d(np.asarray(starts, dtype=np.float64))
        goals = np.atleast_2d(np.asarray(goals, dtype=np.float64))
        self._low = np.asarray(low, dtype=np.float64)
        self._high = np.asarray(high, dtype=np.float64)
        n = self._low.shape[0]
        if starts.shape[1] != n or goals.shape[1] != n or self._high.shape != (n,):
            raise PlanningError(
                f"informed sampler: starts {starts.shape}, goals {goals.shape} and bounds {self._low.shape} / "
                f"{self._high.shape} must all have {n} columns"
            )
        if max_tries < 1:
            raise PlanningError(f"informed sampler: max_tries must be >= 1, got {max_tries}")
        self._n = n
        self._rng = rng
        self._max_tries = int(max_tries)
        pairs = [(s, g) for s in starts for g in goals]
        self._s = np.array([p[0] for p in pairs])
        self._g = np.array([p[1] for p in pairs])
        self._centre = (self._s + self._g) / 2.0
        self._c_min = np.linalg.norm(self._g - self._s, axis=1)
        self._rotation = np.array([_first_axis_map(g - s) for s, g in pairs])
        self._ball = math.pi ** (n / 2) / math.gamma(n / 2 + 1)
        self._box = float(np.prod(self._high - self._low))

    def in_union(self, x: np.ndarray, c: float) -> int:
        """How many of the PHSs of diameter ``c`` contain ``x`` (n,)."""
        f = np.linalg.norm(self._s - x, axis=1) + np.linalg.norm(self._g - x, axis=1)
        return int(np.count_nonzero(f <= c))

    def measures(self, c: float) -> np.ndarray:
        """(S·G,) measure of each PHS of transverse diameter ``c`` (0 when c <= c_min)."""
        conj = np.sqrt(np.maximum(c * c - self._c_min**2, 0.0)) / 2.0
        return np.where(c > self._c_min, self._ball * (c / 2.0) * conj ** (self._n - 1), 0.0)

    def sample(self, c: float) -> np.ndarray | None:
        """A uniform sample of the informed set for paths shorter than ``c``, or None after max_tries misses."""
        rng = self._rng
        if not math.isfinite(c):
            return rng.uniform(self._low, self._high)
        measure = self.measures(c)
        total = float(measure.sum())
        if total <= 0.0:
            return None
        if total >= self._box:  # the box is the smaller set: reject box samples outside every PHS
            for _ in range(self._max_tries):
                x = rng.uniform(self._low, self._high)
                if self.in_union(x, c):
                    return x
            return None
        p = measure / total
        for _ in range(self._max_tries):
            i = int(rng.choice(len(p), p=p))
            y = rng.standard_normal(self._n)
            y *= rng.random() ** (1.0 / self._n) / np.linalg.norm(y)
            semi = np.full(self._n, math.sqrt(max(c * c - self._c_min[i] ** 2, 0.0)) / 2.0)
            semi[0] = c / 2.0
            xi: np.ndarray = self._centre[i] + self._rotation[i] @ (semi * y)
            if np.any(xi < self._low) or np.any(xi > self._high):
                continue
            k = max(1, self.in_union(xi, c))
            if k == 1 or rng.random() * k < 1.0:
                return xi
        return None


def _first_axis_map(axis: np.ndarray) -> np.ndarray:
    """(n, n) orthogonal matrix whose first column is ``axis`` normalised (identity for a zero axis)."""
    n = axis.shape[0]
    norm = float(np.linalg.norm(axis))
    if norm == 0.0:
        return np.eye(n)
    v = -axis / norm
    v[0] += 1.0  # v = e1 - a1; H = I - 2 v v^T / v^T v maps e1 onto a1
    vv = float(v @ v)
    if vv < 1e-24:
        return np.eye(n)
    householder: np.ndarray = np.eye(n) - 2.0 * np.outer(v, v) / vv
    return householder
