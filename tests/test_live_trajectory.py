"""Time parameterisation (toppra) within the UR3's limits, and the stop along the path."""

import numpy as np
import pytest

from hrieval.live.loop import subdivide
from hrieval.live.trajectory import parameterize
from hrieval.robot.model import load_robot


@pytest.fixture(scope="module")
def limits():
    m = load_robot("ur3")
    return m.velocity_limit, m.acceleration_limit


def _path(seed=0, n=25):
    rng = np.random.default_rng(seed)
    knots = rng.uniform(-1.5, 1.5, size=(4, 6))
    t = np.linspace(0, 1, n)
    return np.stack([np.interp(t, np.linspace(0, 1, 4), knots[:, j]) for j in range(6)], axis=1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_samples_respect_the_limits_and_the_end_points(limits, seed):
    vmax, amax = limits
    path = _path(seed)
    tr = parameterize(path, velocity_limit=vmax, acceleration_limit=amax, period_s=0.008)
    assert np.all(np.abs(tr.qd) <= vmax * (1 + 1e-6))
    assert np.all(np.abs(tr.qdd) <= amax * (1 + 1e-6))
    np.testing.assert_allclose(tr.q[0], path[0], atol=1e-9)
    np.testing.assert_allclose(tr.q[-1], path[-1], atol=1e-9)
    assert np.allclose(tr.qd[0], 0, atol=1e-6) and np.allclose(tr.qd[-1], 0)
    np.testing.assert_allclose(np.diff(tr.time_s), 0.008)
    # The joint velocities integrate to the positions (the samples are one consistent trajectory).
    dq = np.diff(tr.q, axis=0)
    np.testing.assert_allclose(dq, 0.5 * (tr.qd[1:] + tr.qd[:-1]) * 0.008, atol=2e-3)
    # q(s) of each sample is the spline at its path parameter.
    np.testing.assert_allclose(tr.path(tr.s), tr.q, atol=1e-6)


def test_scaling_slows_the_motion(limits):
    vmax, amax = limits
    path = _path(3)
    fast = parameterize(path, velocity_limit=vmax, acceleration_limit=amax)
    slow = parameterize(path, velocity_limit=vmax, acceleration_limit=amax, velocity_scale=0.5, acceleration_scale=0.5)
    assert slow.duration_s > fast.duration_s


def test_a_single_state_is_a_trajectory_at_rest(limits):
    vmax, amax = limits
    tr = parameterize(np.zeros((3, 6)), velocity_limit=vmax, acceleration_limit=amax)
    assert len(tr) == 1 and tr.duration_s == 0.0


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9])
def test_stop_along_the_path(limits, fraction):
    vmax, amax = limits
    tr = parameterize(_path(4), velocity_limit=vmax, acceleration_limit=amax)
    k = int(fraction * (len(tr) - 1))
    stop = tr.stop_from(k)
    np.testing.assert_allclose(stop.q[0], tr.q[k], atol=1e-6)
    np.testing.assert_allclose(stop.qd[0], tr.qd[k], atol=1e-6)
    assert np.allclose(stop.qd[-1], 0.0)
    assert np.all(np.diff(stop.sd) <= 1e-12)  # the path speed only decreases
    assert np.all(np.diff(stop.s) >= -1e-12)  # and the robot stays on the path, moving forward
    np.testing.assert_allclose(stop.path(stop.s), stop.q, atol=1e-9)
    acc = np.abs(np.diff(stop.qd, axis=0)) / stop.period_s
    assert np.all(acc <= amax * 1.05)  # discretised at the control period
    # A category-2 stop from full speed takes about v / a.
    assert stop.duration_s <= 1.0


def test_subdivide_keeps_the_polyline():
    path = _path(5, n=6)
    dense = subdivide(path, 4)
    assert len(dense) == 4 * 5 + 1
    np.testing.assert_allclose(dense[::4], path)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    np.testing.assert_allclose(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum(), seg)
