"""The box the perception maps cover: the robot's reach plus a margin, and the crop box of the inputs.

Reach: the bounding box of the robot's spheres (every link and the phone, with their radii) over 4096
random joint states within the limits (seeded, so always the same box), widened by 3 cm for the extremes a
sample misses, then by ``margin_m`` so that obstacles just beyond the reach still count for clearance.
Clearances larger than about ``margin_m`` may ignore obstacles outside the map.

When the map's resolution equals the checker's, the map is a sub-grid of ``checker.spec`` (same cell
centres), so its distance field is copied into the checker's grid without resampling.

The map starts above the table top plus ``crop_above_table_m``: the table is a known static obstacle,
already in the checker's field, and its surface points would only add a quantised copy of it; below the
map the checker link extends the field downwards (:mod:`hrieval.perception.distance`). The crop box of the
inputs is the map's box, so a cell is either wholly inside it or wholly outside.
"""

from __future__ import annotations

import math

import numpy as np

from hrieval.collision.checker import CollisionChecker
from hrieval.scene.field import GridSpec

REACH_SAMPLES = 4096
REACH_SLACK_M = 0.03


_REACH: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}


def reach_box(checker: CollisionChecker, *, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) world box containing the robot's spheres (all links and attached bodies) in every sampled
    joint state (memoised per robot sphere model)."""
    key = (id(checker.spheres), seed)
    if key not in _REACH:
        _REACH[key] = _sample_reach(checker, seed)
    lo, hi = _REACH[key]
    return lo.copy(), hi.copy()


def _sample_reach(checker: CollisionChecker, seed: int) -> tuple[np.ndarray, np.ndarray]:
    from hrieval.perception.selffilter import SelfFilter

    model = checker.model
    rng = np.random.default_rng(seed)
    q = rng.uniform(model.lower, model.upper, size=(REACH_SAMPLES, model.dof))
    sf = SelfFilter(model, checker.spheres, padding_m=0.0)
    c = sf.centres_batch(q)  # (N, S, 3)
    r = sf.radii[None, :, None]
    lo = (c - r).min(axis=(0, 1)) - REACH_SLACK_M
    hi = (c + r).max(axis=(0, 1)) + REACH_SLACK_M
    return lo, hi


def workspace_spec(
    checker: CollisionChecker,
    *,
    resolution: float = 0.02,
    margin_m: float = 0.10,
    table_top_z: float = 0.0,
    crop_above_table_m: float = 0.02,
) -> GridSpec:
    """Grid of the perception maps: the reach box plus ``margin_m``, from the first cell boundary at or above
    ``table_top_z + crop_above_table_m`` up; a sub-grid of ``checker.spec`` when the resolutions match."""
    lo, hi = reach_box(checker)
    lo, hi = lo - margin_m, hi + margin_m
    z_min = table_top_z + crop_above_table_m
    cs = checker.spec
    h = float(resolution)
    if math.isclose(cs.resolution, h, rel_tol=0, abs_tol=1e-12):
        o = np.asarray(cs.origin)
        shape = np.asarray(cs.shape)
    else:
        o = np.floor(lo / h) * h + h / 2  # cell faces on multiples of h (OctoMap's keys)
        shape = np.full(3, 1 << 20)
    i0 = np.floor((lo - o) / h).astype(int)
    i1 = np.ceil((hi - o) / h).astype(int)
    i0[2] = max(i0[2], math.ceil((z_min - (o[2] - h / 2)) / h - 1e-9))  # first cell wholly above z_min
    i0 = np.clip(i0, 0, shape - 1)
    i1 = np.clip(i1, 0, shape - 1)
    origin = o + i0 * h
    nx, ny, nz = (int(v) for v in i1 - i0 + 1)
    return GridSpec(tuple(origin.tolist()), (nx, ny, nz), h)


def crop_box(spec: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the inputs' crop box: the grid's outer cell faces (every cell wholly inside)."""
    h = spec.resolution
    return np.asarray(spec.origin) - h / 2, np.asarray(spec.upper) + h / 2
