"""Compiled lower bounds for :mod:`hrieval.collision.clearance`: sphere centres against the world's shapes.

For states n, bodies b and shapes w: ``lb[n, b, w] = max(min_{s in b} (sd_w(c_ns) − r_s), sd_w(o_nb) − R_b)``,
the smaller of two lower bounds of the distance of body b to shape w — its covering spheres (centre c,
radius r) and its bounding sphere (centre o, radius R) — where ``sd_w`` is the shape's exact signed distance
(capsule: distance to the axis segment minus the radius; box: the box SDF). numba, compiled once (cached).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit
from numpy.typing import NDArray

from hrieval.scene.shapes import Box, Capsule, Shape, Sphere

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

CAPSULE, BOX = 0, 1


def shape_table(shapes: Sequence[Shape]) -> tuple[I64, F64]:
    """(W,) int64 kinds and (W, 16) float64 parameters of capsules / spheres / boxes for :func:`bounds`."""
    kind = np.zeros(len(shapes), dtype=np.int64)
    par = np.zeros((len(shapes), 16))
    for w, s in enumerate(shapes):
        if isinstance(s, Capsule):
            par[w, 0:3], par[w, 3:6], par[w, 6] = s.a, s.b, s.radius
        elif isinstance(s, Sphere):
            par[w, 0:3], par[w, 3:6], par[w, 6] = s.center, s.center, s.radius
        elif isinstance(s, Box):
            kind[w] = BOX
            par[w, 0:3], par[w, 3:6], par[w, 6:15] = s.center, s.half_extents, np.asarray(s.rotation).ravel()
        else:  # pragma: no cover - World holds only these
            raise TypeError(f"unsupported shape {type(s).__name__}")
    return kind, par


@njit(cache=True, inline="always")
def _sd(kind: int, par: F64, x: float, y: float, z: float) -> float:
    if kind == CAPSULE:
        abx, aby, abz = par[3] - par[0], par[4] - par[1], par[5] - par[2]
        apx, apy, apz = x - par[0], y - par[1], z - par[2]
        den = abx * abx + aby * aby + abz * abz
        t = 0.0 if den == 0.0 else min(1.0, max(0.0, (apx * abx + apy * aby + apz * abz) / den))
        dx, dy, dz = apx - t * abx, apy - t * aby, apz - t * abz
        d_capsule: float = math.sqrt(dx * dx + dy * dy + dz * dz) - par[6]
        return d_capsule
    # box: local = R^T (p - c)
    px, py, pz = x - par[0], y - par[1], z - par[2]
    lx = par[6] * px + par[9] * py + par[12] * pz
    ly = par[7] * px + par[10] * py + par[13] * pz
    lz = par[8] * px + par[11] * py + par[14] * pz
    qx, qy, qz = abs(lx) - par[3], abs(ly) - par[4], abs(lz) - par[5]
    ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
    return math.sqrt(ox * ox + oy * oy + oz * oz) + min(max(qx, max(qy, qz)), 0.0)


@njit(cache=True, nogil=True)
def bounds(  # pragma: no cover - compiled
    centres: F64, radius: F64, starts: I64, pieces: F64, piece_radius: F64, kind: I64, par: F64
) -> F64:
    """(N, B, W) lower bounds from sphere centres (N, S, 3) (sorted by body, body b's first at starts[b]),
    radii (S,), bounding-sphere centres (N, B, 3) and radii (B,), shape kinds (W,) and parameters (W, 16)."""
    n, s_count = centres.shape[0], centres.shape[1]
    b_count, w_count = pieces.shape[1], kind.shape[0]
    out = np.empty((n, b_count, w_count))
    for i in range(n):
        for b in range(b_count):
            lo = starts[b]
            hi = starts[b + 1] if b + 1 < b_count else s_count
            for w in range(w_count):
                best = np.inf
                for s in range(lo, hi):
                    d = _sd(kind[w], par[w], centres[i, s, 0], centres[i, s, 1], centres[i, s, 2]) - radius[s]
                    if d < best:
                        best = d
                o = _sd(kind[w], par[w], pieces[i, b, 0], pieces[i, b, 1], pieces[i, b, 2]) - piece_radius[b]
                out[i, b, w] = max(best, o)
    return out


@njit(cache=True, nogil=True)
def on_mesh(  # pragma: no cover - compiled
    points: F64,
    normal: F64,
    offset: F64,
    a: F64,
    e1: F64,
    e2: F64,
    gram: F64,
    slack: F64,
    x: F64,
    tol: float,
    start_vertex: int,
    start_facet: int,
) -> tuple[bool, int, int]:
    """Whether x (3,) is within ``tol`` of a hull vertex (P, 3) or inside a mesh-triangle facet (plane
    normal·p = offset, corner a, edges e1, e2; gram = (e1·e1, e1·e2, e2·e2)); tries the hints first.

    Returns (found, vertex, facet): the vertex / facet that matched (or the hints)."""
    tol2 = tol * tol
    for k in range(-1, points.shape[0]):
        i = start_vertex if k < 0 else k
        if k == start_vertex:
            continue
        dx, dy, dz = points[i, 0] - x[0], points[i, 1] - x[1], points[i, 2] - x[2]
        if dx * dx + dy * dy + dz * dz <= tol2:
            return True, i, start_facet
    for k in range(-1, normal.shape[0]):
        f = start_facet if k < 0 else k
        if f >= normal.shape[0] or (k >= 0 and k == start_facet):
            continue
        if abs(normal[f, 0] * x[0] + normal[f, 1] * x[1] + normal[f, 2] * x[2] - offset[f]) > tol:
            continue
        wx, wy, wz = x[0] - a[f, 0], x[1] - a[f, 1], x[2] - a[f, 2]
        w1 = wx * e1[f, 0] + wy * e1[f, 1] + wz * e1[f, 2]
        w2 = wx * e2[f, 0] + wy * e2[f, 1] + wz * e2[f, 2]
        d11, d12, d22 = gram[f, 0], gram[f, 1], gram[f, 2]
        det = d11 * d22 - d12 * d12
        u = (d22 * w1 - d12 * w2) / det
        v = (d11 * w2 - d12 * w1) / det
        s = slack[f]
        if u >= -s and v >= -s and u + v <= 1.0 + s:
            return True, start_vertex, f
    return False, start_vertex, start_facet
