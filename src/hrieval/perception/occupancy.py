"""Probabilistic occupancy grid bounded to the robot's workspace, updated like OctoMap (Hornung et al. 2013).

Each cell holds the log-odds ``L = log(p / (1 - p))`` of being occupied, 0 (p = 0.5) while unobserved. A
frame's observation of a cell is one hit or one miss (a hit wins when both happen in the same frame):

    L <- clamp(L + l_hit, l_min, l_max)   or   L <- clamp(L + l_miss, l_min, l_max)

with OctoMap's defaults ``p_hit = 0.7``, ``p_miss = 0.4``, clamping at ``p = 0.1192`` and ``0.971``; a
cell is occupied when ``L > logit(0.5) = 0`` (OctoMap: ``>=``, the same except for the measure-zero L = 0
of a known cell). Clamping bounds how long the map remembers: an occupied cell that is seen free in every
frame is free again after ``ceil((l_max - l_occ) / |l_miss|)`` frames (9 with the defaults), which is how
cells a person vacates become free (:attr:`OccupancyParams.frames_to_free`).

Two rules for what the camera cannot see (OctoMap has neither):

- **Own volume.** A cell whose centre lies inside the robot's (or the phone's) collision spheres at the
  frame's joint state is set free (``L = l_min``) every frame: the robot is there, so nothing else can be
  (the self filter's mask 2). This is what lets the robot move off a spot the person's hand was seen at.
- **Decay of unobserved cells**, as the spatio-temporal voxel layer (Macenski et al. 2020) does it: a cell
  that a frame neither hits nor sees through, and that leans occupied (``L > 0``), loses
  ``l_max * dt / decay_s`` of log-odds, ``dt`` the time between the frame's stamp and the previous one, down
  to 0 (unknown, not occupied). A saturated cell that no frame observes is forgotten after ``decay_s``
  seconds (2 s by default), a weaker one sooner. Without it a cell the camera can never see again — behind
  the phone or the arm, or where pixels return nothing (out of range, a dark surface) — stays occupied
  forever and blocks every plan through it. The price: an obstacle hidden from the camera for longer than
  ``decay_s`` is forgotten too, so keep it longer than the occlusions you expect of a still person (the
  live loop also checks the tracked hand before it moves). ``decay_s = None`` turns decay off. Cells seen
  (hit or miss) are never decayed, so decay does not change how fast a vacated cell in view becomes free.

Storage: flat float32 log-odds and a uint8 occupied mask over a :class:`~hrieval.scene.field.GridSpec`
(C order), so the compiled update — hits, misses, the robot's own volume and decay — is one branch-free
pass over the workspace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrieval.errors import PerceptionError
from hrieval.perception import kernels
from hrieval.scene.field import GridSpec


def logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@dataclass(frozen=True)
class OccupancyParams:
    """Sensor model of the occupancy update (OctoMap's defaults)."""

    prob_hit: float = 0.7
    """Probability of occupancy after one hit."""
    prob_miss: float = 0.4
    """Probability of occupancy after one miss."""
    clamp_min: float = 0.1192
    """Lower clamping probability."""
    clamp_max: float = 0.971
    """Upper clamping probability."""
    threshold: float = 0.5
    """Occupied above this probability."""
    decay_s: float | None = 2.0
    """Seconds after which a saturated occupied cell that no frame observes is back to unknown (linear decay
    of its log-odds, frame stamps as the clock); None: never (OctoMap)."""

    def __post_init__(self) -> None:
        ok = 0 < self.clamp_min < self.prob_miss < self.threshold < self.prob_hit < self.clamp_max < 1
        if not ok:
            raise PerceptionError(
                "occupancy parameters must satisfy 0 < clamp_min < prob_miss < threshold < prob_hit < clamp_max "
                f"< 1; got {self}"
            )
        if self.decay_s is not None and not (math.isfinite(self.decay_s) and self.decay_s > 0):
            raise PerceptionError(
                f"decay_s must be a positive number of seconds or None (no decay); got {self.decay_s}"
            )

    @property
    def log_odds(self) -> tuple[float, float, float, float, float]:
        """(l_hit, l_miss, l_min, l_max, l_occ)."""
        return (
            logit(self.prob_hit),
            logit(self.prob_miss),
            logit(self.clamp_min),
            logit(self.clamp_max),
            logit(self.threshold),
        )

    @property
    def frames_to_free(self) -> int:
        """Frames of misses that turn a saturated occupied cell free."""
        _, l_miss, _, l_max, l_occ = self.log_odds
        return math.ceil((l_max - l_occ) / -l_miss + 1e-9)


class OccupancyGrid:
    """Log-odds occupancy over ``spec`` with the per-frame flag and self-filter buffers of its updates."""

    def __init__(self, spec: GridSpec, params: OccupancyParams = OccupancyParams()) -> None:
        self.spec = spec
        self.params = params
        n = int(np.prod(spec.shape))
        self.log_odds = np.zeros(n, dtype=np.float32)
        self.occupied_flat = np.zeros(n, dtype=np.uint8)
        self.flags = np.zeros(n, dtype=np.uint8)
        """Per-frame observations (0 none, 1 miss, 2 hit); consumed by :meth:`apply`."""
        self.mask = np.zeros(n, dtype=np.uint8)
        """Per-frame self-filter mask (0 none, 1 padded robot, 2 robot's own volume)."""
        self._lo = tuple(np.float32(v) for v in params.log_odds)

    def decay_per(self, dt_s: float) -> float:
        """Log-odds an unobserved occupied cell loses in ``dt_s`` seconds (0 without decay)."""
        if self.params.decay_s is None or not dt_s > 0:
            return 0.0
        return float(self._lo[3]) * float(dt_s) / self.params.decay_s

    def apply(self, dt_s: float = 0.0) -> tuple[int, int, int]:
        """Integrate the frame's flags, ``dt_s`` seconds after the previous frame (decay; 0: none).

        Returns (cells observed, cells whose occupied state changed, cells decayed).
        """
        l_hit, l_miss, l_min, l_max, l_occ = self._lo
        updated, changed, decayed = kernels.logodds_update(
            self.log_odds,
            self.flags,
            self.mask,
            l_hit,
            l_miss,
            l_min,
            l_max,
            l_occ,
            np.float32(self.decay_per(dt_s)),
            self.occupied_flat,
        )
        return int(updated), int(changed), int(decayed)

    def occupied(self) -> np.ndarray:
        """(nx, ny, nz) bool occupied cells."""
        return self.occupied_flat.reshape(self.spec.shape).astype(bool)

    def known(self) -> np.ndarray:
        """(nx, ny, nz) bool cells observed at least once."""
        return (self.log_odds != 0).reshape(self.spec.shape)

    def occupied_centres(self) -> np.ndarray:
        """(M, 3) float64 world centres of the occupied cells."""
        idx = np.argwhere(self.occupied())
        return np.asarray(self.spec.origin) + idx * self.spec.resolution

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """(M, 3) int64 cell indices of world points (M, 3) (may lie outside the grid)."""
        return np.floor((np.asarray(points) - np.asarray(self.spec.origin)) / self.spec.resolution + 0.5).astype(
            np.int64
        )

    def clear(self) -> None:
        self.log_odds[:] = 0
        self.occupied_flat[:] = 0
        self.flags[:] = 0
