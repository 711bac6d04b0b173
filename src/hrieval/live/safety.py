"""Person–robot separation along an executed trajectory, and the per-plan safety figures (docs/metrics.md §5).

Two separations per executed control sample:

- **ground truth** (simulation only): the exact distance between the robot's collision spheres (links and
  phone, :mod:`hrieval.robot.spheres`, which contain the geometry) and the person's capsules,
  ``min_{s, c} ( |x_s − seg_c| − r_c − r_s )``. The sphere model never reports more than the true
  separation of the geometry it covers by more than its bulge (≤ 1.5 cm), and never less than 0 for a
  state in contact.
- **measured**: what the robot knows, read from the dynamic distance field of the newest scene update
  (the occupancy map's distance transform, or the ground-truth field) at the sphere centres,
  ``min_s ( field(x_s) − r_s )``; the field's nearest-cell lookup makes it an estimate within h·√3/2.

From these and the TCP speed, :func:`plan_safety` gives :class:`~hrieval.metrics.SafetyFigures` through
:func:`hrieval.metrics.safety_figures`: the ISO/TS 15066 protective separation distance
S_p = v_h (T_r + T_s) + v_r T_r + v_s T_s + C + Z_d + Z_r with the parameters documented on
:class:`~hrieval.metrics.SSMParams` (v_h 1.6 m/s, T_r 0.1 s, T_s 0.3 s, C 0, Z_d = Z_r = 0.02 m by
default), the time the separation was below it while moving, the protective stops an SSM controller would
have made, and the loop's own stops and replans — and, from the ground truth, whether the robot touched the
person (``collisions``: samples at separation ≤ 0) and how deep the sphere model overlapped the person's
capsules (``penetration_max_m``). A person who moves into the robot later than the stopping distance
allows makes contact however the loop reacts; those figures report it rather than hide it.
"""

from __future__ import annotations

import numpy as np

from hrieval.metrics import DEFAULT_SSM, SafetyFigures, SSMParams, safety_figures
from hrieval.metrics.safety import PlanSafety
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.model import RobotModel
from hrieval.robot.spheres import RobotSpheres
from hrieval.scene.field import DistanceGrid
from hrieval.scene.shapes import Capsule, Sphere


class SeparationMonitor:
    """Sphere centres of the robot at a joint state, and their distances to the person."""

    def __init__(self, model: RobotModel, spheres: RobotSpheres) -> None:
        self.model = model
        fine = spheres.fine
        self._links = sorted({int(i) for i in fine.link})
        self._kin = Kinematics(model, [model.link_names[i] for i in self._links] + ["tool0"])
        self._tool0 = model.link_index("tool0")
        self._sphere_link = fine.link.astype(np.int64)
        self._centre = fine.center.astype(np.float64)
        self._radius = fine.radius.astype(np.float64)
        self.radius = self._radius
        """(S,) float64 sphere radii, metres."""
        self.body = np.asarray(fine.body)
        """(S,) body name of each sphere (link names, "phone")."""

    def centres(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(S, 3) world sphere centres and (3,) tool0 position at joint state q (dof,)."""
        R, p = self._kin.forward(np.asarray(q, dtype=np.float64).reshape(1, -1))
        out = np.empty((len(self._radius), 3))
        for link in self._links:
            sel = self._sphere_link == link
            # Column-major rotation (3, 3, 1): R[k, i, 0] is component i of column k, so x = Σ_k c_k col_k.
            out[sel] = self._centre[sel] @ R[link][:, :, 0] + p[link][:, 0]
        return out, p[self._tool0][:, 0].copy()

    def true_separation(self, centres: np.ndarray, shapes: tuple[Capsule | Sphere, ...]) -> float:
        """Ground-truth distance (m) from the spheres at ``centres`` (S, 3) to the person's shapes; inf if none."""
        if not shapes:
            return float("inf")
        best = np.inf
        for shape in shapes:
            if isinstance(shape, Capsule):
                ab = shape.b - shape.a
                den = float(ab @ ab)
                ap = centres - shape.a
                t = np.zeros(len(centres)) if den == 0.0 else np.clip(ap @ ab / den, 0.0, 1.0)
                d = np.linalg.norm(ap - t[:, None] * ab, axis=1)
            else:
                d = np.linalg.norm(centres - shape.center, axis=1)
            best = min(best, float(np.min(d - shape.radius - self._radius)))
        return best

    def measured_separation(self, centres: np.ndarray, field: DistanceGrid | None) -> float:
        """Separation (m) read from a dynamic field at the sphere centres; inf when nothing is perceived."""
        if field is None:
            return float("inf")
        return float(np.min(field.lookup(centres) - self._radius))


def plan_safety(
    *,
    time_s: np.ndarray,
    tcp_m: np.ndarray,
    separation_true_m: np.ndarray,
    separation_measured_m: np.ndarray,
    stops: int = 0,
    replans: int = 0,
    params: SSMParams = DEFAULT_SSM,
) -> PlanSafety:
    """Safety figures from the samples of one execution.

    Args:
        time_s: (M,) float64 sample times, seconds, non-decreasing.
        tcp_m: (M, 3) float64 tool0 positions, metres; the TCP speed is their finite difference.
        separation_true_m: (M,) float64 ground-truth separation (inf where unknown).
        separation_measured_m: (M,) float64 separation from the perceived field (inf where none).
        stops / replans: the loop's own counts for this execution.
        params: ISO/TS 15066 SSM parameters.
    """
    t = np.asarray(time_s, dtype=np.float64)
    n = len(t)
    if n == 0:
        return PlanSafety(None, None, float("inf"), float("inf"), stops, replans, 0)
    tcp = np.asarray(tcp_m, dtype=np.float64).reshape(n, 3)
    speed = np.zeros(n)
    if n > 1:
        dt = np.diff(t)
        v = np.linalg.norm(np.diff(tcp, axis=0), axis=1) / np.where(dt > 0, dt, np.inf)
        speed[:-1] = v  # sample i moves towards sample i+1 at that speed
    sep_t = np.asarray(separation_true_m, dtype=np.float64)
    sep_m = np.asarray(separation_measured_m, dtype=np.float64)

    def figures(sep: np.ndarray) -> SafetyFigures | None:
        if not np.isfinite(sep).all():
            return None
        return safety_figures(separation_m=sep, robot_speed_mps=speed, time_s=t, params=params, replans=replans)

    return PlanSafety(
        figures=figures(sep_t),
        measured=figures(sep_m),
        min_separation_true_m=float(sep_t.min()),
        min_separation_measured_m=float(sep_m.min()),
        stops=int(stops),
        replans=int(replans),
        collisions=int(np.count_nonzero(sep_t <= 0.0)),
        penetration_max_m=float(max(0.0, -sep_t.min())) if np.isfinite(sep_t.min()) else 0.0,
    )


__all__ = ["PlanSafety", "SeparationMonitor", "plan_safety"]
