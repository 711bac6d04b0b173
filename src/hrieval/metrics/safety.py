"""Human–robot safety figures: ISO/TS 15066 speed-and-separation monitoring (SSM) margin (docs/metrics.md §5).

ISO/TS 15066:2016 §5.5.4 gives the protective separation distance at time t0,

.. math::

    S_p(t_0) = S_h + S_r + S_s + C + Z_d + Z_r,

with S_h the distance the person covers while the robot reacts and stops, S_r the distance the robot
covers during its reaction time, S_s the robot's stopping distance, C the intrusion distance, and Z_d,
Z_r the position uncertainties of the person (sensing) and the robot. The standard defines S_h, S_r,
S_s as integrals of the speeds over the reaction and stopping times; with constant speeds (its own
simplification, the usual one in practice) they become:

.. math::

    S_h = v_h (T_r + T_s),\\qquad S_r = v_r T_r,\\qquad S_s = v_s T_s .

Here v_r is the robot's TCP speed towards the person, taken conservatively as the full TCP speed, and
the speed during stopping v_s is set by :attr:`SSMParams.stopping`: ``"constant_speed"`` (v_s = v_r,
the upper bound the constant-speed simplification gives) or ``"constant_deceleration"`` (v_s = v_r / 2,
a linear ramp to standstill).

The separation actually kept along an executed path is compared with S_p: whenever it is smaller, an
SSM controller would have triggered a protective stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrieval.errors import HrievalError
from hrieval.metrics import _validate

Stopping = Literal["constant_speed", "constant_deceleration"]
"""Speed during the stopping time: v_s = v_r, or v_s = v_r / 2 (uniform deceleration to rest)."""


@dataclass(frozen=True, slots=True)
class SSMParams:
    """Parameters of the ISO/TS 15066 protective separation distance. Defaults are assumptions; measure
    the stopping time of your own robot (ISO 10218-1 Annex B) before using these figures for a safety case.
    """

    human_speed_mps: float = 1.6
    """v_h: speed of the person towards the robot, m/s. 1.6 m/s is ISO 13855's walking speed (K = 1600
    mm/s), which ISO/TS 15066 §5.5.4 refers to when no other value is justified."""
    reaction_time_s: float = 0.1
    """T_r: robot system reaction time (sensing + processing + command), s. Assumption: one 30 fps camera
    frame (33 ms) plus perception and control latency, rounded up."""
    stopping_time_s: float = 0.3
    """T_s: robot stopping time, s. Assumption for a UR3 at moderate speed and light payload; the real
    value depends on speed, payload and pose (see the robot's stopping-time data)."""
    intrusion_m: float = 0.0
    """C: intrusion distance, m, i.e. how far a body part can reach towards the hazard before being
    detected (ISO 13855, from the sensor's detection capability). 0 because separation is measured to
    the person's tracked body model / point cloud itself, not to a detection plane."""
    human_uncertainty_m: float = 0.02
    """Z_d: position uncertainty of the person from the sensing device, m. Assumption of the order of the
    Azure Kinect depth error (systematic < 11 mm + 0.1 % of distance, random σ ≤ 17 mm, per its spec)."""
    robot_uncertainty_m: float = 0.02
    """Z_r: position uncertainty of the robot, m. Assumption covering calibration and the collision
    model's approximation; the arm's repeatability itself is sub-millimetre."""
    stopping: Stopping = "constant_speed"
    """How S_s = v_s T_s is taken: v_s = v_r (``"constant_speed"``) or v_r / 2
    (``"constant_deceleration"``)."""

    def __post_init__(self) -> None:
        for name in (
            "human_speed_mps",
            "reaction_time_s",
            "stopping_time_s",
            "intrusion_m",
            "human_uncertainty_m",
            "robot_uncertainty_m",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise HrievalError(f"SSMParams.{name} is {value!r}; expected a finite number >= 0")
        _validate.choice("stopping model", self.stopping, Stopping)


DEFAULT_SSM = SSMParams()
"""The defaults documented on :class:`SSMParams`."""


def protective_distance(robot_speed_mps: ArrayLike, *, params: SSMParams = DEFAULT_SSM) -> NDArray[np.float64]:
    """Protective separation distance S_p = v_h (T_r + T_s) + v_r T_r + v_s T_s + C + Z_d + Z_r, metres.

    Args:
        robot_speed_mps: robot TCP speed(s) v_r ≥ 0, m/s; any shape (a scalar gives a 0-d array).
        params: the SSM parameters.

    Returns:
        S_p with the shape of ``robot_speed_mps``, float64, metres.
    """
    v_r = np.asarray(robot_speed_mps, dtype=np.float64)
    if not np.isfinite(v_r).all() or (v_r < 0.0).any():
        raise HrievalError(f"robot_speed_mps of shape {v_r.shape} has negative or non-finite values; expected >= 0")
    p = params
    v_s_factor = 1.0 if p.stopping == "constant_speed" else 0.5
    constant = (
        p.human_speed_mps * (p.reaction_time_s + p.stopping_time_s)
        + p.intrusion_m
        + p.human_uncertainty_m
        + p.robot_uncertainty_m
    )
    return constant + v_r * (p.reaction_time_s + v_s_factor * p.stopping_time_s)


def _durations(time_s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sample-and-hold durations: sample i lasts t_{i+1} − t_i; the last sample lasts 0. (N,)."""
    dt = np.empty_like(time_s)
    dt[:-1] = np.diff(time_s)
    dt[-1:] = 0.0
    if (dt < 0.0).any():
        raise HrievalError("time_s is not non-decreasing; expected sample timestamps in order, seconds")
    return dt


def _per_sample(name: str, value: ArrayLike | float, n: int) -> NDArray[np.float64]:
    """A scalar broadcast to (n,), or an (n,) array; finite float64 either way."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.broadcast_to(arr, (n,))
    return _validate.float_1d(name, arr, n=n)


def time_below(separation_m: ArrayLike, protective_m: ArrayLike | float, dt_s: ArrayLike | float) -> float:
    """Total time the separation was below the protective distance, seconds.

    ``Σ_i dt_i · [separation_i < protective_i]``, sample-and-hold: each sample's state lasts its dt.

    Args:
        separation_m: (N,) float64 person–robot distance per sample, metres.
        protective_m: (N,) float64 S_p per sample, or one value for all samples, metres.
        dt_s: duration of each sample, seconds: one value (fixed rate) or (N,) float64, ≥ 0.
    """
    sep = _validate.float_1d("separation_m", separation_m)
    n = sep.shape[0]
    prot = _per_sample("protective_m", protective_m, n)
    dt = _per_sample("dt_s", dt_s, n)
    if (dt < 0.0).any():
        raise HrievalError("dt_s has negative durations; expected sample durations >= 0, seconds")
    return float(dt[sep < prot].sum())


@dataclass(frozen=True, slots=True)
class SafetyFigures:
    """Safety figures of one executed path (docs/metrics.md §5)."""

    min_separation_m: float
    """Smallest person–robot distance over the samples, metres."""
    protective_distance_max_m: float
    """Largest ISO/TS 15066 protective separation distance S_p over the samples, metres."""
    time_below_protective_s: float
    """Time the separation was below S_p while the robot moved (sample-and-hold), seconds."""
    stops: int
    """Protective stops an SSM controller would have triggered: the number of times a violation
    (separation < S_p while the robot moves) began, counting one already under way at the first sample."""
    replans: int
    """Replans during the execution, as counted by the caller (not derivable from the samples)."""


def safety_figures(
    *,
    separation_m: ArrayLike,
    robot_speed_mps: ArrayLike,
    time_s: ArrayLike,
    params: SSMParams = DEFAULT_SSM,
    replans: int = 0,
    stationary_speed_mps: float = 1e-3,
    ignore_stationary: bool = True,
) -> SafetyFigures:
    """Safety figures from samples along an executed path.

    A sample is a violation when ``separation < S_p(v_r)``. SSM lets a person touch a robot that has
    stopped (ISO/TS 15066 §5.5.4: the protective stop is what the margin is for), so by default samples
    with TCP speed ≤ ``stationary_speed_mps`` are not violations — in the paper's reaching task the
    person touches the phone the stationary robot holds. ``ignore_stationary=False`` counts them too.
    ``min_separation_m`` and ``protective_distance_max_m`` always use every sample.

    Args:
        separation_m: (N,) float64 person–robot distance per sample, metres, N ≥ 1.
        robot_speed_mps: (N,) float64 TCP speed per sample, m/s.
        time_s: (N,) float64 sample timestamps, non-decreasing, seconds.
        params: SSM parameters for S_p.
        replans: number of replans the live loop made during this execution.
        stationary_speed_mps: TCP speed at or below which the robot counts as stopped, m/s.
        ignore_stationary: do not count samples with the robot stopped as violations.
    """
    sep = _validate.float_1d("separation_m", separation_m)
    n = sep.shape[0]
    if n == 0:
        raise HrievalError("separation_m has shape (0,); expected at least one sample, (N >= 1,)")
    speed = _validate.float_1d("robot_speed_mps", robot_speed_mps, n=n)
    t = _validate.float_1d("time_s", time_s, n=n)
    if int(replans) != replans or replans < 0:
        raise HrievalError(f"replans is {replans!r}; expected an integer >= 0")
    s_p = protective_distance(speed, params=params)
    below = sep < s_p
    if ignore_stationary:
        below &= speed > stationary_speed_mps
    entries = int(below[0]) + int(np.count_nonzero(below[1:] & ~below[:-1]))
    return SafetyFigures(
        min_separation_m=float(sep.min()),
        protective_distance_max_m=float(s_p.max()),
        time_below_protective_s=float(_durations(t)[below].sum()),
        stops=entries,
        replans=int(replans),
    )


@dataclass(frozen=True)
class PlanSafety:
    """Safety of one executed plan."""

    figures: SafetyFigures | None
    """From the ground-truth separation (None when the plan was not executed or no person was simulated)."""
    measured: SafetyFigures | None
    """The same from the measured separation."""
    min_separation_true_m: float
    min_separation_measured_m: float
    stops: int
    """Stops the loop made during this plan's execution (the person stepped into the trajectory)."""
    replans: int
    collisions: int
    """Executed samples with a ground-truth separation ≤ 0 (should be 0)."""
    penetration_max_m: float = 0.0
    """Largest ground-truth overlap of the robot's spheres with the person over the execution,
    max(0, −min separation), metres; > 0 means the robot touched the person (contact)."""

    @property
    def contact(self) -> bool:
        """The ground-truth separation reached 0 at some executed sample (robot and person touched)."""
        return self.collisions > 0
