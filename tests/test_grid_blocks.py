"""The block-culled grid sampling (scene.field.grid_from_sdfs) gives the grid of sampling every shape everywhere."""

from __future__ import annotations

import numpy as np
import pytest

from hrieval.scene.field import GridSpec, grid_from_sdf, grid_from_sdfs
from hrieval.scene.shapes import Box, Capsule, Cylinder, Sphere, signed_distance
from hrieval.scene.world import experiment_world


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


def _shapes(rng: np.random.Generator, n: int) -> list:
    out = []
    for i in range(n):
        c = rng.uniform(-0.4, 0.4, 3)
        kind = i % 4
        if kind == 0:
            out.append(Capsule(f"c{i}", c, c + rng.normal(0, 0.2, 3), float(rng.uniform(0.01, 0.1))))
        elif kind == 1:
            out.append(Box(f"b{i}", c, rng.uniform(0.02, 0.2, 3), _rotation(rng)))
        elif kind == 2:
            out.append(Sphere(f"s{i}", c, float(rng.uniform(0.01, 0.15))))
        else:
            out.append(
                Cylinder(f"y{i}", c, float(rng.uniform(0.02, 0.1)), float(rng.uniform(0.05, 0.3)), _rotation(rng))
            )
    return out


@pytest.mark.parametrize("seed", range(6))
def test_block_sampling_equals_sampling_every_shape_everywhere(seed):
    rng = np.random.default_rng(seed)
    shapes = _shapes(rng, 3 + seed)
    spec = GridSpec((-0.5, -0.45, -0.3), (23 + seed, 18, 31 - seed), 0.0375)  # not multiples of the block
    full = grid_from_sdf(spec, lambda p: signed_distance(tuple(shapes), p))
    for block in (1, 3, 4, 8):
        fast = grid_from_sdfs(spec, [s.signed_distance for s in shapes], lipschitz=[True] * len(shapes), block=block)
        assert fast.values.dtype == np.float32 and fast.values.shape == spec.shape
        assert np.array_equal(fast.values, full.values), block


def test_a_field_that_is_not_a_distance_is_sampled_everywhere():
    """A field steeper than a distance (here 3 x a sphere's) may be the nearest far from where its centre value
    says: flagged non-Lipschitz it is sampled in every block and the grid is still exact."""
    rng = np.random.default_rng(7)
    shapes = _shapes(rng, 5)
    steep = Sphere("steep", np.array([0.3, -0.2, 0.1]), 0.05)
    sdfs = [s.signed_distance for s in shapes] + [lambda p: 3.0 * steep.signed_distance(p) - 0.2]
    spec = GridSpec((-0.5, -0.5, -0.5), (26, 26, 26), 0.04)
    full = grid_from_sdf(spec, lambda p: np.minimum.reduce([f(p) for f in sdfs]))
    fast = grid_from_sdfs(spec, sdfs, lipschitz=[True] * len(shapes) + [False])
    assert np.array_equal(fast.values, full.values)


def test_the_paper_scene_grid_is_unchanged():
    """E3 (table + seated person) at a coarse resolution: the same float32 values as the full sampling."""
    world = experiment_world("E3")
    spec = GridSpec((-0.7, -0.7, -0.3), (45, 45, 40), 0.03)
    full = grid_from_sdf(spec, world.signed_distance)
    fast = grid_from_sdfs(spec, [s.signed_distance for s in world.shapes], lipschitz=[True] * len(world.shapes))
    assert np.array_equal(fast.values, full.values)


def test_no_shapes_is_free_everywhere():
    spec = GridSpec((0.0, 0.0, 0.0), (3, 4, 5), 0.1)
    assert np.isposinf(grid_from_sdfs(spec, [], lipschitz=[]).values).all()
