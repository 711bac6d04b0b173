"""Time-parameterising a joint path within the joint velocity and acceleration limits (PyPI ``toppra``).

The planner's path is a dense polyline of waypoints q_0 … q_{N−1} (N, dof). It becomes a geometric path
q(s), s ∈ [0, 1], by a C² cubic spline through the waypoints at their normalised chord-length parameters
(clamped ends: zero path velocity at both ends). TOPP-RA (Pham & Pham 2018, "A new approach to
time-optimal path parameterization based on reachability analysis", IEEE T-RO 34(3)) then finds the
time-optimal s(t) subject to

.. math::

    |\\dot q_j| = |q'_j(s)\\,\\dot s| \\le \\dot q_j^{max}, \\qquad
    |\\ddot q_j| = |q'_j(s)\\,\\ddot s + q''_j(s)\\,\\dot s^2| \\le \\ddot q_j^{max},

starting and ending at rest. The trajectory is sampled at the control period (the UR's RTDE servo rate,
125 Hz, by default). The spline passes through every waypoint but not exactly along the segments between
them (about 0.01 rad for RRTConnect paths of the UR3); the live loop therefore validates the *sampled*
states, not the polyline, before and while executing them.

Why toppra, not ruckig: measured on UR3 RRTConnect paths (``benchmarks/bench_live.py``), toppra follows the
planned path at 3–4 ms per path for a 3 s motion; ruckig (community edition, no intermediate waypoints
offline) either ignores the path (start → goal only) or stops at every waypoint, which made the same
motions 4–5× longer.

A protective stop (:meth:`TimedTrajectory.stop_from`) decelerates *along the same path* (an ISO 10218
category-2 stop that stays on the validated path), greedily: at each control step the most negative
feasible path acceleration under the same joint acceleration limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hrieval.errors import HrievalError, MissingDependencyError

#: UR CB3 RTDE servo rate: 125 Hz.
UR_CONTROL_PERIOD_S = 0.008


def _toppra():
    try:
        import toppra
        import toppra.algorithm
        import toppra.constraint
    except ImportError as exc:  # pragma: no cover - toppra is a core dependency, imported when first needed
        raise MissingDependencyError(
            "time-parameterising trajectories needs PyPI toppra, a dependency of hrieval: pip install toppra"
        ) from exc
    toppra.setup_logging("WARNING")
    return toppra


@dataclass(frozen=True)
class TimedTrajectory:
    """A joint trajectory sampled at a fixed control period, with the geometric path it follows."""

    time_s: np.ndarray
    """(M,) float64 sample times from the start of the motion, seconds (t_0 = 0, step = period)."""
    q: np.ndarray
    """(M, dof) float64 joint positions, rad."""
    qd: np.ndarray
    """(M, dof) float64 joint velocities, rad/s."""
    qdd: np.ndarray
    """(M, dof) float64 joint accelerations, rad/s²."""
    s: np.ndarray
    """(M,) float64 path parameter in [0, 1] of each sample."""
    sd: np.ndarray
    """(M,) float64 path speed ds/dt, 1/s."""
    period_s: float
    velocity_limit: np.ndarray = field(repr=False)
    """(dof,) float64 rad/s."""
    acceleration_limit: np.ndarray = field(repr=False)
    """(dof,) float64 rad/s²."""
    path: Any = field(repr=False, compare=False, default=None)
    """The spline q(s) (toppra ``SplineInterpolator``); ``path(s, k)`` is the k-th derivative."""
    compute_time_s: float = 0.0
    """Wall time of the parameterisation, seconds."""

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1]) if len(self.time_s) else 0.0

    def __len__(self) -> int:
        return len(self.time_s)

    def stop_from(self, index: int) -> TimedTrajectory:
        """The samples of a stop along the path that starts at sample ``index``, ending at rest.

        Greedy deceleration of the path speed: at every control step, the smallest s̈ with
        ``|q'_j s̈ + q''_j ṡ²| ≤ a_j`` for every joint, clipped to ≤ 0; the same limits as the motion.
        Sample 0 of the result is sample ``index`` of this trajectory.
        """
        if not 0 <= index < len(self):
            raise HrievalError(f"stop index {index} outside the trajectory's {len(self)} samples")
        if self.path is None:
            raise HrievalError("this trajectory keeps no path; it cannot stop along it")
        dt = self.period_s
        a_max = self.acceleration_limit
        s, sd = float(self.s[index]), float(self.sd[index])
        ss, sds = [s], [sd]
        for _ in range(100_000):
            if sd <= 1e-9 or s >= 1.0:
                break
            d1 = np.asarray(self.path(min(s, 1.0), 1), dtype=float)
            d2 = np.asarray(self.path(min(s, 1.0), 2), dtype=float)
            sdd = _most_negative_sdd(d1, d2, sd, a_max)
            sd_new = max(0.0, sd + sdd * dt)
            s = min(1.0, s + 0.5 * (sd + sd_new) * dt)
            sd = sd_new
            ss.append(s)
            sds.append(sd)
        s_arr = np.asarray(ss)
        sd_arr = np.asarray(sds)
        q = np.asarray(self.path(s_arr), dtype=float).reshape(len(s_arr), -1)
        qd = np.asarray(self.path(s_arr, 1), dtype=float).reshape(len(s_arr), -1) * sd_arr[:, None]
        qd[-1] = 0.0
        qdd = np.zeros_like(q)
        if len(s_arr) > 1:
            qdd[1:] = np.diff(qd, axis=0) / dt
        return TimedTrajectory(
            time_s=np.arange(len(s_arr)) * dt,
            q=q,
            qd=qd,
            qdd=qdd,
            s=s_arr,
            sd=sd_arr,
            period_s=dt,
            velocity_limit=self.velocity_limit,
            acceleration_limit=self.acceleration_limit,
            path=self.path,
        )


def _most_negative_sdd(d1: np.ndarray, d2: np.ndarray, sd: float, a_max: np.ndarray) -> float:
    """Smallest feasible s̈ (≤ 0) under |d1_j s̈ + d2_j ṡ²| ≤ a_j; −a/|d1| bound when infeasible."""
    lo, hi = -np.inf, np.inf
    c = d2 * sd * sd
    for j in range(len(d1)):
        if abs(d1[j]) < 1e-9:
            continue
        b1 = (-a_max[j] - c[j]) / d1[j]
        b2 = (a_max[j] - c[j]) / d1[j]
        lo = max(lo, min(b1, b2))
        hi = min(hi, max(b1, b2))
    if not np.isfinite(lo):
        return -sd / 1e-3  # no joint moves along the path here: stop within a millisecond
    return min(0.0, lo if lo <= hi else hi)


def parameterize(
    path: np.ndarray,
    *,
    velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray,
    period_s: float = UR_CONTROL_PERIOD_S,
    velocity_scale: float = 1.0,
    acceleration_scale: float = 1.0,
    gridpoints: int = 100,
) -> TimedTrajectory:
    """Time-optimal trajectory along ``path`` within the (scaled) limits, sampled every ``period_s``.

    Args:
        path: (N, dof) float64 joint waypoints, rad, N ≥ 1.
        velocity_limit: (dof,) float64 rad/s (the URDF's: ``RobotModel.velocity_limit``).
        acceleration_limit: (dof,) float64 rad/s².
        period_s: control period, seconds.
        velocity_scale / acceleration_scale: factors in (0, 1] on the limits (MoveIt's scaling factors).
        gridpoints: TOPP-RA discretisation of s (100 keeps it at a few ms; more is slower, not safer: the
            sampled states are what the loop validates).
    """
    import time

    t0 = time.perf_counter()
    q = np.asarray(path, dtype=np.float64)
    if q.ndim != 2 or len(q) == 0:
        raise HrievalError(f"path must be (N, dof) with N >= 1; got shape {q.shape}")
    vmax = np.asarray(velocity_limit, float) * velocity_scale
    amax = np.asarray(acceleration_limit, float) * acceleration_scale
    if vmax.shape != (q.shape[1],) or amax.shape != (q.shape[1],) or (vmax <= 0).any() or (amax <= 0).any():
        raise HrievalError(f"limits must be positive ({q.shape[1]},) arrays; got {vmax} and {amax}")
    if not (0 < velocity_scale <= 1 and 0 < acceleration_scale <= 1):
        raise HrievalError("velocity_scale and acceleration_scale must be in (0, 1]")
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    if float(seg.sum()) < 1e-6:
        # Start and goal coincide (a replan from a robot that stopped at its goal): nothing to move, and a
        # spline through sub-micro-radian segments has no feasible TOPP-RA parameterisation.
        return _at_rest(q[-1:], vmax, amax, period_s, time.perf_counter() - t0)
    keep = np.r_[True, seg > 1e-9]
    q = q[keep]
    if len(q) < 2:
        return _at_rest(q[:1], vmax, amax, period_s, time.perf_counter() - t0)
    chord = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))]
    ta = _toppra()
    spline = ta.SplineInterpolator(chord / chord[-1], q, bc_type="clamped")
    constraints = [
        ta.constraint.JointVelocityConstraint(np.stack([-vmax, vmax], axis=1)),
        ta.constraint.JointAccelerationConstraint(np.stack([-amax, amax], axis=1)),
    ]
    algorithm = ta.algorithm.TOPPRA(
        constraints, spline, gridpoints=np.linspace(0.0, 1.0, gridpoints), parametrizer="ParametrizeConstAccel"
    )
    traj = algorithm.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise HrievalError("TOPP-RA found no feasible parameterisation of the path (limits too tight?)")
    # s(t) of the constant-acceleration parametriser: s̈ is constant between gridpoints, so with
    # τ = t − t_i, s = s_i + ṡ_i τ + s̈_i τ²/2 and ṡ = ṡ_i + s̈_i τ.
    gs = np.asarray(algorithm.problem_data.gridpoints, dtype=float).ravel()
    sd_grid = np.asarray(algorithm.problem_data.sd_vec, dtype=float).ravel()
    ds = np.diff(gs)
    sdd_grid = (sd_grid[1:] ** 2 - sd_grid[:-1] ** 2) / (2.0 * ds)
    t_grid = np.r_[0.0, np.cumsum(2.0 * ds / np.maximum(sd_grid[1:] + sd_grid[:-1], 1e-12))]
    # Sampled limits hold only at the gridpoints; stretch time uniformly (q̇/k, q̈/k²) so that they
    # hold at every sample as well.
    duration = float(t_grid[-1])
    stretch = 1.0
    for _ in range(3):
        m = max(2, int(np.ceil(duration * stretch / period_s)) + 1)
        t = np.minimum(np.arange(m) * period_s / stretch, duration)
        i = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, len(ds) - 1)
        tau = t - t_grid[i]
        s = np.clip(gs[i] + sd_grid[i] * tau + 0.5 * sdd_grid[i] * tau * tau, 0.0, 1.0)
        sd = np.maximum(sd_grid[i] + sdd_grid[i] * tau, 0.0)
        sdd = sdd_grid[i]
        d1 = np.asarray(spline(s, 1), dtype=float)
        d2 = np.asarray(spline(s, 2), dtype=float)
        qd = d1 * sd[:, None]
        qdd = d1 * sdd[:, None] + d2 * (sd * sd)[:, None]
        ratio = max(float(np.max(np.abs(qd) / vmax)) / stretch, float(np.sqrt(np.max(np.abs(qdd) / amax))) / stretch)
        if ratio <= 1.0 + 1e-9:
            break
        stretch *= ratio * (1.0 + 1e-6)
    sd = sd / stretch
    qd = qd / stretch
    qdd = qdd / (stretch * stretch)
    qs = np.asarray(spline(s), dtype=float)
    qs[-1], qd[-1], sd[-1] = q[-1], 0.0, 0.0
    return TimedTrajectory(
        time_s=np.arange(m) * period_s,
        q=qs,
        qd=qd,
        qdd=qdd,
        s=s,
        sd=sd,
        period_s=period_s,
        velocity_limit=vmax,
        acceleration_limit=amax,
        path=spline,
        compute_time_s=time.perf_counter() - t0,
    )


def _at_rest(q: np.ndarray, vmax, amax, period_s: float, compute: float) -> TimedTrajectory:
    z = np.zeros_like(q)
    return TimedTrajectory(
        time_s=np.zeros(1),
        q=q.copy(),
        qd=z,
        qdd=z.copy(),
        s=np.ones(1),
        sd=np.zeros(1),
        period_s=period_s,
        velocity_limit=vmax,
        acceleration_limit=amax,
        path=None,
        compute_time_s=compute,
    )
