"""Compiled loops of the perception stage (numba, single-threaded); the only perception module that imports numba
(a core dependency, also compiled in :mod:`hrieval.collision.kernel`, ``collision.clearance_bounds`` and
``live.scene``).

Every kernel works on flat C-order grids: cell (i, j, k) of a grid of shape (nx, ny, nz) with its centre at
``origin + (i, j, k) * h`` is element ``(i * ny + j) * nz + k``; a point ``p`` belongs to the cell
``floor((p - origin) / h + 1/2)``. Flags of a frame's update are ``0`` (no observation), ``1`` (miss: a ray
passed through) and ``2`` (hit: an end point fell in the cell); a hit wins over a miss in the same frame, as
in OctoMap's ``computeUpdate`` (free cells that also hold an end point are dropped from the free set).

Kernels are compiled on first use and cached on disk (``cache=True``), so a new process pays about 0.5 s once.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True)

#: A scalar argument of the kernels (the callers pass Python floats or NumPy float32 / float64).
Real = float | np.floating[Any]


# -- Euclidean distance transform ---------------------------------------------------------------------------
_INF = 1 << 40


@nb.njit(cache=True, nogil=True, inline="always")
def _lower_envelope(f, n, out, v, zn, zd):
    """1-D squared distance transform of integer samples f (Felzenszwalb & Huttenlocher 2012, Alg. 1):
    ``out[q] = min_p (q - p)^2 + f[p]``; samples ``>= _INF`` are absent. The breakpoints of the envelope are
    kept as exact fractions zn/zd (zd > 0), so every comparison is an integer one."""
    k = -1
    for q in range(n):
        fq = f[q]
        if fq >= _INF:
            continue
        while k > 0:
            vk = v[k]
            sn = (fq + q * q) - (f[vk] + vk * vk)
            sd = 2 * (q - vk)
            if sn * zd[k] <= zn[k] * sd:  # the new parabola hides parabola k entirely
                k -= 1
            else:
                break
        k += 1
        v[k] = q
        if k > 0:
            vk = v[k - 1]
            zn[k] = (fq + q * q) - (f[vk] + vk * vk)
            zd[k] = 2 * (q - vk)
    if k < 0:
        for q in range(n):
            out[q] = _INF
        return
    j = 0
    for q in range(n):
        while j < k and zn[j + 1] < q * zd[j + 1]:
            j += 1
        vj = v[j]
        out[q] = (q - vj) * (q - vj) + f[vj]


@_jit
def signed_distance(occ: np.ndarray, res: Real, far: Real, out: np.ndarray) -> int:
    """Signed distance (metres) of every cell centre to the occupied cells of ``occ`` (nx, ny, nz) uint8.

    Exact squared EDT in cell units (integers) by three separable passes — z by two sweeps, then y and x
    by lower envelopes — then ``out = h * sqrt(d2) - h/2`` (a table lookup; ``-h/2`` in occupied cells,
    where d2 = 0), capped at ``far``; ``far`` everywhere when nothing is occupied. Writes ``out``
    (nx, ny, nz) float32; returns the number of occupied cells.
    """
    nx, ny, nz = occ.shape
    d = np.empty((nx, ny, nz), np.int64)
    count = _edt_z(occ, d)
    if count == 0:
        _fill(out, far)
        return 0
    n = max(nx, ny, nz)
    f = np.empty(n, np.int64)
    o = np.empty(n, np.int64)
    v = np.empty(n, np.int64)
    zn = np.empty(n + 1, np.int64)
    zd = np.empty(n + 1, np.int64)
    _edt_y(d, f, o, v, zn, zd)
    table = _distance_table(nx * nx + ny * ny + nz * nz, res, far)
    _edt_x(d, table, far, out, f, o, v, zn, zd)
    return count


@nb.njit(cache=True, nogil=True, inline="always")
def _edt_z(occ, d):
    """First EDT pass: squared distance along z to the nearest occupied cell of the same (i, j) column
    (``_INF`` if none), by a forward and a backward sweep; returns the number of occupied cells."""
    nx, ny, nz = occ.shape
    count = 0
    for i in range(nx):
        for j in range(ny):
            last = -1
            for k in range(nz):
                if occ[i, j, k]:
                    last = k
                    d[i, j, k] = 0
                    count += 1
                elif last >= 0:
                    d[i, j, k] = (k - last) * (k - last)
                else:
                    d[i, j, k] = _INF
            last = -1
            for k in range(nz - 1, -1, -1):
                if occ[i, j, k]:
                    last = k
                elif last >= 0:
                    t = (last - k) * (last - k)
                    if t < d[i, j, k]:
                        d[i, j, k] = t
    return count


@nb.njit(cache=True, nogil=True, inline="always")
def _fill(out, value):
    """Every element of the 3-D array ``out`` set to ``value``."""
    nx, ny, nz = out.shape
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                out[i, j, k] = value


@nb.njit(cache=True, nogil=True, inline="always")
def _edt_y(d, f, o, v, zn, zd):
    """Second EDT pass, in place: lower envelopes along y of every (i, k) row that has a finite sample."""
    nx, ny, nz = d.shape
    for i in range(nx):
        for k in range(nz):
            finite = False
            for j in range(ny):
                f[j] = d[i, j, k]
                finite |= f[j] < _INF
            if finite:
                _lower_envelope(f, ny, o, v, zn, zd)
                for j in range(ny):
                    d[i, j, k] = o[j]


@nb.njit(cache=True, nogil=True, inline="always")
def _distance_table(top, res, far):
    """(top + 1,) float32 metres of a squared cell distance m: ``min(far, res * sqrt(m) - res / 2)``."""
    table = np.empty(top + 1, np.float32)
    for m in range(top + 1):
        table[m] = min(far, res * math.sqrt(m) - 0.5 * res)
    return table


@nb.njit(cache=True, nogil=True, inline="always")
def _edt_x(d, table, far, out, f, o, v, zn, zd):
    """Last EDT pass: lower envelopes along x, written to ``out`` as metres through ``table`` (``far`` for
    rows without a finite sample and beyond the table)."""
    nx, ny, nz = d.shape
    top = table.shape[0] - 1
    for j in range(ny):
        for k in range(nz):
            finite = False
            for i in range(nx):
                f[i] = d[i, j, k]
                finite |= f[i] < _INF
            if finite:
                _lower_envelope(f, nx, o, v, zn, zd)
                for i in range(nx):
                    out[i, j, k] = table[o[i]] if o[i] <= top else far
            else:
                for i in range(nx):
                    out[i, j, k] = far


# -- self filter --------------------------------------------------------------------------------------------
@_jit
def sphere_mask(
    centres: np.ndarray,
    radii: np.ndarray,
    pad: Real,
    origin: np.ndarray,
    res: Real,
    shape: np.ndarray,
    mask: np.ndarray,
) -> int:
    """Mark the cells near spheres (S, 3) / (S,) in the flat uint8 ``mask``: 1 = within ``r + pad`` of a
    centre plus the cell's half diagonal (any point of the padded sphere lies in a marked cell), 2 = cell
    centre inside the unpadded sphere (the robot's own volume, cleared as free)."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    half_diag = 0.8660254037844386 * res
    for s in range(centres.shape[0]):
        r_out = radii[s] + pad + half_diag
        r_in = radii[s]
        lo = np.empty(3, np.int64)
        hi = np.empty(3, np.int64)
        for a in range(3):
            lo[a] = max(0, int(math.ceil((centres[s, a] - r_out - origin[a]) / res)))
            hi[a] = min(shape[a] - 1, int(math.floor((centres[s, a] + r_out - origin[a]) / res)))
        for i in range(lo[0], hi[0] + 1):
            dx = origin[0] + i * res - centres[s, 0]
            for j in range(lo[1], hi[1] + 1):
                dy = origin[1] + j * res - centres[s, 1]
                base = (i * ny + j) * nz
                for k in range(lo[2], hi[2] + 1):
                    dz = origin[2] + k * res - centres[s, 2]
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 <= r_in * r_in:
                        mask[base + k] = 2
                    elif d2 <= r_out * r_out and mask[base + k] == 0:
                        mask[base + k] = 1
    return nx * ny * nz


# -- depth-image input --------------------------------------------------------------------------------------
@_jit
def depth_hits(
    depth: np.ndarray,
    dirs: np.ndarray,
    eye: np.ndarray,
    tmin: np.ndarray,
    tmax: np.ndarray,
    origin: np.ndarray,
    res: Real,
    shape: np.ndarray,
    crop_lo: np.ndarray,
    crop_hi: np.ndarray,
    mask: np.ndarray,
    flags: np.ndarray,
) -> tuple[int, int]:
    """Back-project depth pixels (P,) through their world ray directions (P, 3) (camera z = 1) and flag
    the cells of the points inside the crop box as hits, except cells of the self filter.

    A pixel is used only when ``tmin[p] <= depth[p] <= tmax[p]`` (its ray's depth interval inside the crop
    box); NaN, inf, zero and negative depths fail that test, so no-returns never become obstacles.
    Returns (points in the crop box, points removed by the self filter).
    """
    inside = 0
    removed = 0
    for p in range(depth.shape[0]):
        d = depth[p]
        if not (d >= tmin[p] and d <= tmax[p]):
            continue
        x = eye[0] + d * dirs[p, 0]
        y = eye[1] + d * dirs[p, 1]
        zz = eye[2] + d * dirs[p, 2]
        if x < crop_lo[0] or x > crop_hi[0] or y < crop_lo[1] or y > crop_hi[1] or zz < crop_lo[2] or zz > crop_hi[2]:
            continue
        c = _cell_of(x, y, zz, origin, res, shape)
        if c < 0:
            continue
        inside += 1
        if mask[c] != 0:
            removed += 1
            continue
        flags[c] = 2
    return inside, removed


@nb.njit(cache=True, nogil=True, inline="always")
def _cell_of(x, y, z, origin, res, shape):
    """Flat index of the cell holding the point (x, y, z), -1 outside the grid."""
    ny, nz = shape[1], shape[2]
    i = int(math.floor((x - origin[0]) / res + 0.5))
    j = int(math.floor((y - origin[1]) / res + 0.5))
    k = int(math.floor((z - origin[2]) / res + 0.5))
    if (i < 0) | (j < 0) | (k < 0) | (i >= shape[0]) | (j >= ny) | (k >= nz):  # no short circuit: faster
        return -1
    return (i * ny + j) * nz + k


@_jit
def depth_free(
    cells: np.ndarray, pix: np.ndarray, zc: np.ndarray, depth: np.ndarray, margin: Real, flags: np.ndarray
) -> int:
    """Free-space from the depth image: cell ``cells[n]`` (its centre at camera depth ``zc[n]``, seen by
    pixel ``pix[n]``) is a miss when that pixel returned a surface farther than ``zc + margin``.

    Pixels without a return (0, NaN, inf, negative) say nothing: the cells they see stay unobserved.
    Returns the number of cells marked.
    """
    marked = 0
    for n in range(cells.shape[0]):
        d = depth[pix[n]]
        if d > 0.0 and d < 1e30 and zc[n] < d - margin:
            c = cells[n]
            if flags[c] == 0:
                flags[c] = 1
                marked += 1
    return marked


# -- point-cloud input --------------------------------------------------------------------------------------
@nb.njit(cache=True, nogil=True, inline="always")
def _no_return(a, b, c):
    """Whether a sensor-frame point carries no measurement: a non-finite coordinate, or the origin (zero depth)."""
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        return True
    return a == 0.0 and b == 0.0 and c == 0.0


@nb.njit(cache=True, nogil=True, inline="always")
def _to_world(R, t, a, b, c):
    """The sensor-frame point (a, b, c) in the world, ``R @ p + t``."""
    x = R[0, 0] * a + R[0, 1] * b + R[0, 2] * c + t[0]
    y = R[1, 0] * a + R[1, 1] * b + R[1, 2] * c + t[1]
    z = R[2, 0] * a + R[2, 1] * b + R[2, 2] * c + t[2]
    return x, y, z


@nb.njit(cache=True, nogil=True, inline="always")
def _in_box(x, y, z, lo, hi):
    """Whether (x, y, z) lies in the closed box [lo, hi] (False for NaN). All six comparisons, no short
    circuit: written with ``and``, this helper made the crop loops 1.3-1.7 times slower."""
    return (lo[0] <= x) & (x <= hi[0]) & (lo[1] <= y) & (y <= hi[1]) & (lo[2] <= z) & (z <= hi[2])


@_jit
def cloud_crop(
    points: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    crop_lo: np.ndarray,
    crop_hi: np.ndarray,
    origin: np.ndarray,
    res: Real,
    shape: np.ndarray,
    scratch: np.ndarray,
    inside: np.ndarray,
    ends: np.ndarray,
    end_excl: np.ndarray,
) -> tuple[int, int, int]:
    """Crop box and ray ends in one pass over the points (N, 3) float32 of the sensor frame.

    Each point goes to the world (``R @ p + t``); points inside the crop box are written to ``inside``.
    Every other valid point still shows that the space in front of it is empty, and is reduced to one ray
    end per cell: a point inside the grid ends at its own cell (not cleared: it holds a surface that is not
    inserted); a point beyond the grid ends at the last cell its ray crosses (cleared). Non-finite points
    and points at the origin (zero depth) are no-returns. ``scratch`` (flat int32 of -1; cells >= 0 are
    skipped, e.g. hit cells) deduplicates and is left as found. Returns (n_inside, n_ends, n_outside).
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    lo, hi = _box(origin, res, shape)
    ex, ey, ez = t[0], t[1], t[2]
    inv_res = 1.0 / res
    n_in = 0
    n_out = 0
    m = 0
    touched = np.empty(points.shape[0], np.int64)
    for p in range(points.shape[0]):
        a = points[p, 0]
        b = points[p, 1]
        c = points[p, 2]
        if _no_return(a, b, c):
            continue
        x, y, z = _to_world(R, t, a, b, c)
        if _in_box(x, y, z, crop_lo, crop_hi):
            inside[n_in, 0] = x
            inside[n_in, 1] = y
            inside[n_in, 2] = z
            n_in += 1
            continue
        n_out += 1
        dx = x - ex
        dy = y - ey
        dz = z - ez
        t0, t1 = _clip(ex, ey, ez, dx, dy, dz, lo, hi)
        if t0 > t1:
            continue
        excl = t1 >= 1.0
        tt = 1.0 if excl else t1 - 1e-6
        i = _cell(ex + tt * dx, origin[0], inv_res, nx)
        j = _cell(ey + tt * dy, origin[1], inv_res, ny)
        k = _cell(ez + tt * dz, origin[2], inv_res, nz)
        cc = (i * ny + j) * nz + k
        if scratch[cc] != -1:
            continue
        scratch[cc] = m
        touched[m] = cc
        ends[m, 0] = origin[0] + i * res
        ends[m, 1] = origin[1] + j * res
        ends[m, 2] = origin[2] + k * res
        end_excl[m] = excl
        m += 1
    for s in range(m):
        scratch[touched[s]] = -1
    return n_in, m, n_out


@_jit
def voxel_centroids(
    points: np.ndarray,
    n: int,
    origin: np.ndarray,
    res: Real,
    shape: np.ndarray,
    scratch: np.ndarray,
    cells: np.ndarray,
    centroids: np.ndarray,
) -> int:
    """PCL VoxelGrid: the centroid of the points (n of (N, 3)) in each occupied cell. ``scratch`` is a flat
    int32 grid of -1 (left as found). Writes ``cells[m]``, ``centroids[m]``; returns m."""
    ny, nz = shape[1], shape[2]
    counts = np.zeros(n, np.int64)
    m = 0
    for p in range(n):
        i = int(math.floor((points[p, 0] - origin[0]) / res + 0.5))
        j = int(math.floor((points[p, 1] - origin[1]) / res + 0.5))
        k = int(math.floor((points[p, 2] - origin[2]) / res + 0.5))
        if i < 0 or j < 0 or k < 0 or i >= shape[0] or j >= ny or k >= nz:
            continue
        c = (i * ny + j) * nz + k
        s = scratch[c]
        if s < 0:
            s = m
            scratch[c] = m
            cells[m] = c
            centroids[m, 0] = 0.0
            centroids[m, 1] = 0.0
            centroids[m, 2] = 0.0
            m += 1
        centroids[s, 0] += points[p, 0]
        centroids[s, 1] += points[p, 1]
        centroids[s, 2] += points[p, 2]
        counts[s] += 1
    for s in range(m):
        centroids[s, 0] /= counts[s]
        centroids[s, 1] /= counts[s]
        centroids[s, 2] /= counts[s]
        scratch[cells[s]] = -1
    return m


@nb.njit(cache=True, nogil=True, inline="always")
def _slab(o, d, lo, hi, t0, t1):
    """Narrow [t0, t1] to the parameters where o + t d lies in [lo, hi] along one axis."""
    if d > 1e-12:
        inv = 1.0 / d
        ta = (lo - o) * inv
        tb = (hi - o) * inv
    elif d < -1e-12:
        inv = 1.0 / d
        ta = (hi - o) * inv
        tb = (lo - o) * inv
    else:
        if o < lo or o > hi:
            return 1.0, 0.0
        return t0, t1
    return max(t0, ta), min(t1, tb)


@nb.njit(cache=True, nogil=True, inline="always")
def _clip(ox, oy, oz, dx, dy, dz, lo, hi):
    """Parameters [t0, t1] of the segment o + t d, t in [0, 1], inside the box [lo, hi]; t0 > t1 if none."""
    t0, t1 = _slab(ox, dx, lo[0], hi[0], 0.0, 1.0)
    if t0 > t1:
        return t0, t1
    t0, t1 = _slab(oy, dy, lo[1], hi[1], t0, t1)
    if t0 > t1:
        return t0, t1
    return _slab(oz, dz, lo[2], hi[2], t0, t1)


@nb.njit(cache=True, nogil=True, inline="always")
def _cell(x, o, inv_res, n):
    """Index of the cell containing coordinate x (grid origin o, 1 / resolution), clamped to [0, n)."""
    i = int(math.floor((x - o) * inv_res + 0.5))
    return min(max(i, 0), n - 1)


# complexity: the per-axis set-up (three times the same step / first crossing / increment ternaries) stays inline:
# as a helper it measured 3-5 % slower per ray in trace_free (14k rays a frame); the walk's step is _dda_step.
@nb.njit(cache=True, nogil=True, inline="always")
def _dda_ray(ex, ey, ez, px, py, pz, include_end, origin, inv_res, res, nx, ny, nz, lo, hi, buf):
    """Flat indices of the cells on the segment from (ex, ey, ez) to (px, py, pz) inside the grid, in order
    (3-D DDA, Amanatides & Woo 1987), the end cell only if ``include_end``; written to ``buf``, count
    returned."""
    dx = px - ex
    dy = py - ey
    dz = pz - ez
    t0, t1 = _clip(ex, ey, ez, dx, dy, dz, lo, hi)
    if t0 > t1:
        return 0
    i = _cell(ex + t0 * dx, origin[0], inv_res, nx)
    j = _cell(ey + t0 * dy, origin[1], inv_res, ny)
    k = _cell(ez + t0 * dz, origin[2], inv_res, nz)
    end = (_cell(px, origin[0], inv_res, nx) * ny + _cell(py, origin[1], inv_res, ny)) * nz + _cell(
        pz, origin[2], inv_res, nz
    )
    # Per axis: step, parameter of the next face crossing, parameter increment per cell.
    si = 1 if dx > 0 else (-1 if dx < 0 else 0)
    sj = 1 if dy > 0 else (-1 if dy < 0 else 0)
    sk = 1 if dz > 0 else (-1 if dz < 0 else 0)
    txm = (origin[0] + (i + 0.5 * si) * res - ex) / dx if si != 0 else 1e30
    tym = (origin[1] + (j + 0.5 * sj) * res - ey) / dy if sj != 0 else 1e30
    tzm = (origin[2] + (k + 0.5 * sk) * res - ez) / dz if sk != 0 else 1e30
    txd = res / abs(dx) if si != 0 else 1e30
    tyd = res / abs(dy) if sj != 0 else 1e30
    tzd = res / abs(dz) if sk != 0 else 1e30
    sx = ny * nz
    c = (i * ny + j) * nz + k
    n = 0
    for _ in range(nx + ny + nz + 3):
        if c == end:
            if include_end:
                buf[n] = c
                n += 1
            break
        buf[n] = c
        n += 1
        if txm <= tym and txm <= tzm:
            i, txm = _dda_step(i, si, nx, txm, txd, t1)
            if i < 0:
                break
            c += si * sx
        elif tym <= tzm:
            j, tym = _dda_step(j, sj, ny, tym, tyd, t1)
            if j < 0:
                break
            c += sj * nz
        else:
            k, tzm = _dda_step(k, sk, nz, tzm, tzd, t1)
            if k < 0:
                break
            c += sk
    return n


@nb.njit(cache=True, nogil=True, inline="always")
def _dda_step(i, s, n, tm, td, t1):
    """One DDA step along an axis: the next cell index and face-crossing parameter, or index -1 when the
    crossing lies beyond the segment's end ``t1`` or the step leaves the grid of ``n`` cells."""
    if tm > t1:
        return -1, tm
    i += s
    if i < 0 or i >= n:
        return -1, tm
    return i, tm + td


@nb.njit(cache=True, nogil=True, inline="always")
def _box(origin, res, shape):
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        lo[a] = origin[a] - 0.5 * res
        hi[a] = origin[a] + (shape[a] - 0.5) * res
    return lo, hi


@_jit
def trace_free(
    eye: np.ndarray,
    ends: np.ndarray,
    end_excl: np.ndarray,
    m: int,
    origin: np.ndarray,
    res: Real,
    shape: np.ndarray,
    flags: np.ndarray,
) -> int:
    """Mark as misses the cells on the rays from ``eye`` to ``ends[:m]`` inside the grid (as OctoMap's
    ``computeRayKeys``); the end cell itself only where ``end_excl`` is False. A flag already set (a hit)
    is kept. Returns the number of cell visits."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    lo, hi = _box(origin, res, shape)
    inv_res = 1.0 / res
    buf = np.empty(nx + ny + nz + 4, np.int64)
    visits = 0
    for r in range(m):
        n = _dda_ray(
            eye[0], eye[1], eye[2], ends[r, 0], ends[r, 1], ends[r, 2], not end_excl[r],
            origin, inv_res, res, nx, ny, nz, lo, hi, buf,
        )  # fmt: skip
        for q in range(n):
            c = buf[q]
            if flags[c] == 0:
                flags[c] = 1
        visits += n
    return visits


@_jit
def trace_lists(
    eye: np.ndarray,
    cells: np.ndarray,
    origin: np.ndarray,
    res: Real,
    shape: np.ndarray,
    offsets: np.ndarray,
    data: np.ndarray,
) -> int:
    """The cells on the ray from ``eye`` to the centre of each cell in ``cells`` (K,), end included, as
    CSR: ray r's cells are ``data[offsets[r]:offsets[r + 1]]``. With ``data`` of size 0 only the offsets
    are computed (then allocate ``offsets[-1]`` and call again). Returns the total."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    lo, hi = _box(origin, res, shape)
    inv_res = 1.0 / res
    buf = np.empty(nx + ny + nz + 4, np.int64)
    fill = data.shape[0] > 0
    offsets[0] = 0
    for r in range(cells.shape[0]):
        c = cells[r]
        px = origin[0] + (c // (ny * nz)) * res
        py = origin[1] + ((c // nz) % ny) * res
        pz = origin[2] + (c % nz) * res
        n = _dda_ray(eye[0], eye[1], eye[2], px, py, pz, True, origin, inv_res, res, nx, ny, nz, lo, hi, buf)
        if fill:
            for q in range(n):
                data[offsets[r] + q] = buf[q]
        offsets[r + 1] = offsets[r] + n
    return offsets[cells.shape[0]]


@_jit
def cloud_crop_cached(
    points: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    crop_lo: np.ndarray,
    crop_hi: np.ndarray,
    inside: np.ndarray,
    tab_cell: np.ndarray,
    tab_cexit: np.ndarray,
    u0: Real,
    v0: Real,
    inv_bin: Real,
    scratch: np.ndarray,
    ends: np.ndarray,
) -> tuple[int, int, int]:
    """:func:`cloud_crop` for a sensor whose pose has a ray-end table: a point's ray end is looked up by
    its direction in the sensor frame, bin ``((a/c - u0), (b/c - v0)) * inv_bin`` of ``tab_cell`` (the map
    cell where the bin's central ray leaves the map, -1 if it misses) and ``tab_cexit`` (the sensor-frame
    depth c at which it leaves). Points nearer than that exit have no ray end (they lie before the map).
    Writes the unique ray-end cells to ``ends``; returns (n_inside, n_ends, n_outside)."""
    nv, nu = tab_cell.shape
    n_in = 0
    n_out = 0
    m = 0
    last_u = -1
    last_v = -1
    last_e = -1
    last_c = 0.0
    last_added = -1
    for p in range(points.shape[0]):
        a = points[p, 0]
        b = points[p, 1]
        c = points[p, 2]
        if _no_return(a, b, c):
            continue
        x, y, z = _to_world(R, t, a, b, c)
        if _in_box(x, y, z, crop_lo, crop_hi):
            inside[n_in, 0] = x
            inside[n_in, 1] = y
            inside[n_in, 2] = z
            n_in += 1
            continue
        n_out += 1
        iu, iv = _table_bin(a, b, c, u0, v0, inv_bin, nu, nv)
        if iu < 0:
            continue
        if iu != last_u or iv != last_v:  # neighbouring points often share a bin: skip the table reads
            last_u = iu
            last_v = iv
            last_e = tab_cell[iv, iu]
            last_c = tab_cexit[iv, iu]
        if last_e < 0 or c <= last_c or last_e == last_added:
            continue
        e = last_e
        if scratch[e] != -1:
            continue
        scratch[e] = m
        ends[m] = e
        last_added = e
        m += 1
    for r in range(m):
        scratch[ends[r]] = -1
    return n_in, m, n_out


@nb.njit(cache=True, nogil=True, inline="always")
def _table_bin(a, b, c, u0, v0, inv_bin, nu, nv):
    """(column, row) of the ray-end table bin of the sensor-frame direction (a, b, c); (-1, -1) for a point
    not in front of the sensor or a direction outside the table."""
    if c <= 1e-9:
        return -1, -1
    inv = 1.0 / c
    fu = (a * inv - u0) * inv_bin
    fv = (b * inv - v0) * inv_bin
    if fu < 0.0 or fv < 0.0 or fu >= nu or fv >= nv:
        return -1, -1
    return int(fu), int(fv)


@_jit
def mark_rays(
    ends: np.ndarray,
    m: int,
    list_of: np.ndarray,
    active: np.ndarray,
    inv_offsets: np.ndarray,
    inv_rays: np.ndarray,
    flags: np.ndarray,
) -> int:
    """Flag as misses the cells crossed by the precomputed rays of the ray-end cells ``ends[:m]``.

    Cell-centric, so every cell is written at most once however many rays cross it: the rays of the
    frame are switched on in ``active`` (one byte per ray), then each cell with rays
    (``inv_rays[inv_offsets[c]:inv_offsets[c + 1]]``) is a miss if any of them is on. A flag already set
    (a hit) is kept. Returns the number of cells marked."""
    for r in range(active.shape[0]):
        active[r] = 0
    for r in range(m):
        k = list_of[ends[r]]
        if k >= 0:
            active[k] = 1
    marked = 0
    for c in range(flags.shape[0]):
        if flags[c] != 0:
            continue
        for idx in range(inv_offsets[c], inv_offsets[c + 1]):
            if active[inv_rays[idx]]:
                flags[c] = 1
                marked += 1
                break
    return marked


@_jit
def mark_hits(cells: np.ndarray, keep: np.ndarray, flags: np.ndarray) -> None:
    """Flag cells[n] as hits where keep[n]."""
    for n in range(cells.shape[0]):
        if keep[n]:
            flags[cells[n]] = 2


# -- occupancy update ---------------------------------------------------------------------------------------
@_jit
def logodds_update(
    L: np.ndarray,
    flags: np.ndarray,
    mask: np.ndarray,
    l_hit: Real,
    l_miss: Real,
    l_min: Real,
    l_max: Real,
    l_occ: Real,
    decay: Real,
    occ: np.ndarray,
) -> tuple[int, int, int]:
    """Apply one frame's flags to the log-odds L (flat float32) with clamping [l_min, l_max], OctoMap style:
    hit ``+l_hit``, miss ``+l_miss`` (negative). Cells of the robot's own volume (mask 2) are set free
    (``l_min``): the robot is there, so nothing else can be. Cells the frame did not observe that lean
    occupied (L > 0) decay towards unknown, ``L <- max(L - decay, 0)`` (``decay`` >= 0, log-odds; 0: none).
    Refreshes ``occ`` (L > l_occ) where L changed and resets the flags.

    Written without branches (every cell computes every case and keeps one): the loop vectorises, so it
    costs what the hit/miss update alone did with branches (about 0.2 ms for 280k cells).
    Returns (cells observed, cells whose state changed, cells decayed).
    """
    updated = 0
    changed = 0
    decayed = 0
    zero = L.dtype.type(0.0)
    decays = bool(decay > 0.0)
    for c in range(L.shape[0]):
        f = flags[c]
        own = mask[c] == 2
        seen = f != 0
        lc = L[c]
        v = min(max(lc + (l_hit if f == 2 else l_miss), l_min), l_max)
        w = lc - decay
        w = w if w >= 1e-4 else zero  # float32 steps of a decay that adds up to L land within rounding of 0
        dec = decays and not seen and not own and lc > zero
        v = l_min if own else (v if seen else (w if dec else lc))
        L[c] = v
        flags[c] = 0
        touched = seen or own or dec
        o = (1 if v > l_occ else 0) if touched else occ[c]
        changed += o != occ[c]
        occ[c] = o
        updated += seen or own
        decayed += dec
    return updated, changed, decayed


# -- synthetic rendering ------------------------------------------------------------------------------------
@_jit
def raster_triangles(
    V: np.ndarray, F: np.ndarray, fx: float, fy: float, cx: float, cy: float, near: float, zbuf: np.ndarray
) -> None:
    """Z-buffer rasterisation of triangles (vertices V (n, 3) in the camera frame, z forward) at pixel centres
    (u, v) = (column, row), OpenCV convention; depth is interpolated as 1/z, exact for planar triangles.
    Triangles with a vertex nearer than ``near`` are skipped."""
    H, W = zbuf.shape
    for f in range(F.shape[0]):
        a = F[f, 0]
        b = F[f, 1]
        c = F[f, 2]
        z0 = V[a, 2]
        z1 = V[b, 2]
        z2 = V[c, 2]
        if z0 < near or z1 < near or z2 < near:
            continue
        u0 = fx * V[a, 0] / z0 + cx
        v0 = fy * V[a, 1] / z0 + cy
        u1 = fx * V[b, 0] / z1 + cx
        v1 = fy * V[b, 1] / z1 + cy
        u2 = fx * V[c, 0] / z2 + cx
        v2 = fy * V[c, 1] / z2 + cy
        area = (u1 - u0) * (v2 - v0) - (v1 - v0) * (u2 - u0)
        if abs(area) < 1e-12:
            continue
        xmin = max(0, int(math.ceil(min(u0, u1, u2))))
        xmax = min(W - 1, int(math.floor(max(u0, u1, u2))))
        ymin = max(0, int(math.ceil(min(v0, v1, v2))))
        ymax = min(H - 1, int(math.floor(max(v0, v1, v2))))
        if xmin > xmax or ymin > ymax:
            continue
        inv = 1.0 / area
        iz0 = 1.0 / z0
        iz1 = 1.0 / z1
        iz2 = 1.0 / z2
        for y in range(ymin, ymax + 1):
            for x in range(xmin, xmax + 1):
                w0 = ((u1 - x) * (v2 - y) - (v1 - y) * (u2 - x)) * inv
                w1 = ((u2 - x) * (v0 - y) - (v2 - y) * (u0 - x)) * inv
                w2 = 1.0 - w0 - w1
                if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                    continue
                z = 1.0 / (w0 * iz0 + w1 * iz1 + w2 * iz2)
                if z < zbuf[y, x]:
                    zbuf[y, x] = z


@_jit
def _screen_box(lo, hi, fx, fy, cx, cy, near, W, H):
    """Pixel rectangle covering the projection of the camera-frame box [lo, hi]; the whole image if the box
    reaches behind ``near``."""
    if lo[2] < near:
        if hi[2] < near:
            return 1, 0, 1, 0
        return 0, W - 1, 0, H - 1
    umin = 1e30
    umax = -1e30
    vmin = 1e30
    vmax = -1e30
    for ix in range(2):
        x = lo[0] if ix == 0 else hi[0]
        for iy in range(2):
            y = lo[1] if iy == 0 else hi[1]
            for iz in range(2):
                z = lo[2] if iz == 0 else hi[2]
                u = fx * x / z + cx
                v = fy * y / z + cy
                umin = min(umin, u)
                umax = max(umax, u)
                vmin = min(vmin, v)
                vmax = max(vmax, v)
    return (
        max(0, int(math.floor(umin))),
        min(W - 1, int(math.ceil(umax))),
        max(0, int(math.floor(vmin))),
        min(H - 1, int(math.ceil(vmax))),
    )


@_jit
def raster_capsules(
    A: np.ndarray,
    B: np.ndarray,
    radius: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    near: float,
    zbuf: np.ndarray,
) -> None:
    """Exact ray casting of capsules (segment A[s]–B[s], camera frame; a sphere when A == B) into the depth
    buffer, within each capsule's screen rectangle (ray–capsule intersection after Quilez)."""
    H, W = zbuf.shape
    lo = np.empty(3)
    hi = np.empty(3)
    for s in range(A.shape[0]):
        r = radius[s]
        for a in range(3):
            lo[a] = min(A[s, a], B[s, a]) - r
            hi[a] = max(A[s, a], B[s, a]) + r
        x0, x1, y0, y1 = _screen_box(lo, hi, fx, fy, cx, cy, near, W, H)
        bax = B[s, 0] - A[s, 0]
        bay = B[s, 1] - A[s, 1]
        baz = B[s, 2] - A[s, 2]
        baba = bax * bax + bay * bay + baz * baz
        oax = -A[s, 0]
        oay = -A[s, 1]
        oaz = -A[s, 2]
        obx = -B[s, 0]
        oby = -B[s, 1]
        obz = -B[s, 2]
        baoa = bax * oax + bay * oay + baz * oaz
        oaoa = oax * oax + oay * oay + oaz * oaz
        for y in range(y0, y1 + 1):
            ry = (y - cy) / fy
            for x in range(x0, x1 + 1):
                rx = (x - cx) / fx
                norm = math.sqrt(rx * rx + ry * ry + 1.0)
                dx = rx / norm
                dy = ry / norm
                dz = 1.0 / norm
                t = _ray_capsule(dx, dy, dz, bax, bay, baz, baba, oax, oay, oaz, obx, oby, obz, baoa, oaoa, r)
                if t > 0.0:
                    z = t * dz
                    if z >= near and z < zbuf[y, x]:
                        zbuf[y, x] = z


@nb.njit(cache=True, nogil=True, inline="always")
def _ray_capsule(dx, dy, dz, bax, bay, baz, baba, oax, oay, oaz, obx, oby, obz, baoa, oaoa, r):
    """Parameter of the first hit of the unit ray d from the camera centre on the capsule of radius r whose
    axis runs from A to B (given as ba = B - A, oa = -A, ob = -B and the products baba, baoa, oaoa), -1 if
    none (Quilez's capsule intersection; a sphere when baba is 0)."""
    if not baba > 1e-18:
        return _ray_sphere(dx, dy, dz, oax, oay, oaz, oaoa, r)
    bard = bax * dx + bay * dy + baz * dz
    rdoa = dx * oax + dy * oay + dz * oaz
    qa = baba - bard * bard
    qb = baba * rdoa - baoa * bard
    qc = baba * oaoa - baoa * baoa - r * r * baba
    h = qb * qb - qa * qc
    if not h >= 0.0:
        return -1.0
    if qa > 1e-18:
        tc = (-qb - math.sqrt(h)) / qa
        yy = baoa + tc * bard
        if 0.0 < yy < baba:
            return tc
        if yy <= 0.0:
            return _ray_sphere(dx, dy, dz, oax, oay, oaz, oax * oax + oay * oay + oaz * oaz, r)
        return _ray_sphere(dx, dy, dz, obx, oby, obz, obx * obx + oby * oby + obz * obz, r)
    # Ray parallel to the axis: the nearer cap decides.
    ta = _ray_sphere(dx, dy, dz, oax, oay, oaz, oax * oax + oay * oay + oaz * oaz, r)
    tb = _ray_sphere(dx, dy, dz, obx, oby, obz, obx * obx + oby * oby + obz * obz, r)
    t = ta if ta > 0.0 else -1.0
    if tb > 0.0 and (t < 0.0 or tb < t):
        t = tb
    return t


@nb.njit(cache=True, nogil=True, inline="always")
def _ray_sphere(dx, dy, dz, ocx, ocy, ocz, ococ, r):
    """Parameter of the nearer intersection of the unit ray d from the camera centre with the sphere of
    radius r centred at -oc (``ococ`` = oc . oc), -1 if the ray misses it."""
    b2 = dx * ocx + dy * ocy + dz * ocz
    c2 = ococ - r * r
    h2 = b2 * b2 - c2
    if h2 > 0.0:
        return -b2 - math.sqrt(h2)
    return -1.0


@_jit
def raster_boxes(
    C: np.ndarray,
    Rt: np.ndarray,
    half: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    near: float,
    zbuf: np.ndarray,
) -> None:
    """Exact ray casting of oriented boxes (centre C[b] in the camera frame, Rt[b] = box_R_cam, half extents
    half[b]) into the depth buffer by the slab method, within each box's screen rectangle."""
    H, W = zbuf.shape
    lo = np.empty(3)
    hi = np.empty(3)
    o = np.empty(3)
    d = np.empty(3)
    for b in range(C.shape[0]):
        for a in range(3):
            ext = abs(Rt[b, 0, a]) * half[b, 0] + abs(Rt[b, 1, a]) * half[b, 1] + abs(Rt[b, 2, a]) * half[b, 2]
            lo[a] = C[b, a] - ext
            hi[a] = C[b, a] + ext
        x0, x1, y0, y1 = _screen_box(lo, hi, fx, fy, cx, cy, near, W, H)
        for a in range(3):
            o[a] = -(Rt[b, a, 0] * C[b, 0] + Rt[b, a, 1] * C[b, 1] + Rt[b, a, 2] * C[b, 2])
        hb = half[b]
        for y in range(y0, y1 + 1):
            ry = (y - cy) / fy
            for x in range(x0, x1 + 1):
                rx = (x - cx) / fx
                for a in range(3):
                    d[a] = Rt[b, a, 0] * rx + Rt[b, a, 1] * ry + Rt[b, a, 2]
                hit, z = _ray_box(o, d, hb)
                if hit and z >= near and z < zbuf[y, x]:
                    zbuf[y, x] = z


@nb.njit(cache=True, nogil=True, inline="always")
def _ray_box(o, d, half):
    """(hit, depth) of the ray o + t d (box frame; camera z of d = 1, so t is the depth) on the box of half
    extents ``half`` centred at the origin, by the slab method: the entry, or the exit when the camera is
    inside."""
    tn = -1e30
    tf = 1e30
    for a in range(3):
        if abs(d[a]) < 1e-15:
            if abs(o[a]) > half[a]:
                return False, 0.0
            continue
        t1 = (-half[a] - o[a]) / d[a]
        t2 = (half[a] - o[a]) / d[a]
        if t1 > t2:
            t1, t2 = t2, t1
        tn = max(tn, t1)
        tf = min(tf, t2)
    if tn > tf or tf <= 0.0:
        return False, 0.0
    return True, tn if tn > 0.0 else tf
