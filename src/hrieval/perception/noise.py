"""Depth noise and no-returns of a time-of-flight camera, deterministic for (seed, frame index).

Model (per pixel, depth z in metres):

- range: surfaces nearer than the mode's minimum or farther than its maximum read as no return (0);
- random error: ``z' = z + N(0, sigma(z)^2)`` with ``sigma(z) = sigma0 + sigma2 * z^2`` — the quadratic
  growth of depth noise with distance reported for Kinect-type sensors (Nguyen, Izadi & Lovell 2012); the
  defaults give 2.0 mm at 1 m and 4.4 mm at 1.5 m, within the Azure Kinect's specified random error
  (≤ 17 mm) and close to the 1–3 mm measured by Tölgyessy et al. (2021) for NFOV;
- dropouts: each pixel is a no-return with probability ``dropout``, and pixels on depth edges (a jump
  larger than ``edge_jump_m`` to a 4-neighbour, the "flying pixels" the sensor invalidates) with
  probability ``edge_dropout``;
- quantisation happens in the encoding (16UC1 is whole millimetres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NoiseModel:
    """Depth-dependent noise and invalid pixels."""

    sigma0_m: float = 0.0005
    """Noise standard deviation at zero depth, metres."""
    sigma2_per_m: float = 0.0015
    """Quadratic growth of the standard deviation, 1/m (sigma = sigma0 + sigma2 z^2)."""
    dropout: float = 0.005
    """Probability that any pixel is a no-return."""
    edge_dropout: float = 0.5
    """Probability that a pixel on a depth edge is a no-return."""
    edge_jump_m: float = 0.05
    """Depth jump to a neighbour that makes a pixel an edge pixel, metres."""
    seed: int = 0

    def apply(self, depth_m: np.ndarray, frame_index: int, *, min_m: float, max_m: float) -> np.ndarray:
        """Noisy copy of a clean depth image (H, W) float32 (inf where nothing is hit); no-returns are 0."""
        rng = np.random.default_rng((self.seed, int(frame_index)))
        z = np.asarray(depth_m, dtype=np.float32)
        valid = np.isfinite(z) & (z >= min_m) & (z <= max_m)
        out = np.where(valid, z, np.float32(0.0))
        if self.sigma0_m > 0 or self.sigma2_per_m > 0:
            sigma = np.float32(self.sigma0_m) + np.float32(self.sigma2_per_m) * out * out
            out += rng.standard_normal(out.shape, dtype=np.float32) * sigma
        drop = ~valid
        if self.dropout > 0:
            drop |= rng.random(out.shape, dtype=np.float32) < self.dropout
        if self.edge_dropout > 0:
            edge = np.zeros(out.shape, dtype=bool)
            zz = np.where(valid, z, np.float32(1e6))
            dv = np.abs(np.diff(zz, axis=0)) > self.edge_jump_m
            dh = np.abs(np.diff(zz, axis=1)) > self.edge_jump_m
            edge[1:] |= dv
            edge[:-1] |= dv
            edge[:, 1:] |= dh
            edge[:, :-1] |= dh
            drop |= edge & (rng.random(out.shape, dtype=np.float32) < self.edge_dropout)
        out[drop] = 0.0
        return out


def clean(depth_m: np.ndarray, *, min_m: float, max_m: float) -> np.ndarray:
    """The noiseless sensor: only the range limits apply (no-returns are 0)."""
    z = np.asarray(depth_m, dtype=np.float32)
    return np.where(np.isfinite(z) & (z >= min_m) & (z <= max_m), z, np.float32(0.0))
