"""The stop's fast path: the newest frame's hits on the rest of the trajectory.

The occupancy map is a filter: a cell the camera has seen free for a few frames (log-odds at the lower clamp)
turns occupied only after three hits (:attr:`hrieval.perception.occupancy.OccupancyParams.frames_to_occupy`),
i.e. two frame periods after the first frame that shows it (67 ms at 30 Hz, more when frames come slower).
Re-validating the rest of a move against the map therefore stops the robot that much after a hand appears
on its path. The node also looks at the frame itself: the cells a frame hit (their log-odds rose,
:attr:`hrieval.ros.sources.FrameScene.hits`) are tested against the robot's collision spheres at every
sample still to come (:class:`SweptPath`, built once per move), and when at least ``frame_hits`` of them lie
within a sphere's radius plus ``hit_margin_m`` (:class:`~hrieval.ros.config.StopRules`), the move stops along
its path at once (:meth:`hrieval.live.loop.LiveLoop.stop_along_path`). The map decides everything else (what
is planned around); this only stops sooner. Cells of the robot itself are not hits: the self filter removes
them where the robot is when the frame is taken.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from hrieval.robot.kinematics import Kinematics

_TOL_M = 0.005


class SweptPath:
    """The robot's collision spheres at every sample of a trajectory: which sample a point is in."""

    def __init__(self, model, spheres, q: np.ndarray, *, margin_m: float) -> None:
        """``q`` (N, dof) the trajectory's samples; ``spheres``: the robot's (:mod:`hrieval.robot.spheres`, fine
        set: links and attached bodies); a point is in sample k when it is within a sphere's radius plus
        ``margin_m`` of its centre there."""
        fine = spheres.fine
        link_of = np.asarray(fine.link, dtype=np.int64)
        centre = np.asarray(fine.center, dtype=np.float64)
        links = sorted({int(i) for i in link_of})
        kin = Kinematics(model, [model.link_names[i] for i in links])
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        R, p = kin.forward(q)
        n, s = len(q), len(link_of)
        centres = np.empty((n, s, 3))
        for link in links:
            sel = link_of == link
            # Column-major rotations (3, 3, N): R[k, i, n] is component i of column k at sample n.
            centres[:, sel, :] = np.einsum("sk,kin->nsi", centre[sel], R[link]) + p[link].T[:, None, :]
        # A sphere's centre is kept at a sample only when it has moved more than ``tol`` since the sample kept
        # last (the margin grows by tol): spheres that hardly move (the base, the shoulder) are not repeated
        # at every sample, which keeps the tree small and its queries near the arm fast.
        keep = np.zeros((n, s), dtype=bool)
        keep[0] = True
        last = centres[0].copy()
        for k in range(1, n):
            moved = np.linalg.norm(centres[k] - last, axis=1) > _TOL_M
            keep[k] = moved
            last[moved] = centres[k, moved]
        sample, sphere = np.nonzero(keep)
        order = np.lexsort((sample, sphere))  # by sphere, then sample
        sample, sphere = sample[order], sphere[order]
        until = np.empty_like(sample)  # the last sample a kept centre stands for (the next one kept, minus 1)
        until[:-1] = np.where(sphere[1:] == sphere[:-1], sample[1:] - 1, n - 1)
        until[-1:] = n - 1
        self.samples = n
        self.radius = np.asarray(fine.radius, dtype=np.float64) + float(margin_m) + _TOL_M
        """(S,) the spheres' radii plus the margin (and the sampling tolerance), metres."""
        self.sample = sample
        """(K,) the first sample a centre kept stands for."""
        self.until = until
        """(K,) its last."""
        self.sphere = sphere
        """(K,) its sphere."""
        self.centres = centres[sample, sphere]
        """(K, 3) the centres kept."""
        self._tree = cKDTree(self.centres)
        self._rmax = float(self.radius.max())

    def hits(self, points: np.ndarray, after: int) -> tuple[int, int | None]:
        """How many of ``points`` (M, 3) lie in a sample later than ``after``, and the first such sample.

        Every point within a sphere's radius plus the margin at such a sample is counted; a point up to
        twice the sampling tolerance (5 mm) farther may be too."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(pts) == 0 or after >= self.samples - 1:
            return 0, None
        pairs = cKDTree(pts).sparse_distance_matrix(self._tree, self._rmax, output_type="ndarray")
        if len(pairs) == 0:
            return 0, None
        j = pairs["j"]
        inside = (self.until[j] > after) & (pairs["v"] <= self.radius[self.sphere[j]])
        if not inside.any():
            return 0, None
        first = int(np.maximum(self.sample[j[inside]], after + 1).min())
        return int(np.unique(pairs["i"][inside]).size), first
