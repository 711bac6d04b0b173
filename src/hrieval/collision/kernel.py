"""The compiled batched check: one call, N states -> valid (N,) and clearance (N,).

The same model as the NumPy reference in :mod:`hrieval.collision.checker` (that code path is kept and the
tests compare the two), compiled with numba so the per-call cost of the small batches that planners send
(one motion = 10–50 states) is microseconds instead of hundreds of NumPy operations. The arrays are laid out
by :mod:`hrieval.collision.layout` (a compact chain of moving frames with z joint axes, sphere centres in
grid units, capsules grouped by body):

1. joint limits;
2. forward kinematics of the compact chain (generic: any URDF's revolute/prismatic/fixed joints);
3. world: for every sphere, the signed distance grid at the nearest cell centre minus (radius + grid error
   bound + padding); a minimum <= 0 is a collision; the minimum over the spheres that count for clearance
   (``env_counts``) is the clearance lower bound; in a world of analytic shapes only (boxes, cylinders,
   spheres, capsules: ``prim_kind`` / ``prim_f``, ``CollisionChecker(exact_primitives=True)``), a sphere the
   grid calls touching (inside its error band) is measured against the shapes exactly instead
   (:func:`exact_world_distance`), so a state a few millimetres from an object is not called a collision;
   in a state check the spheres come in clusters (:func:`hrieval.collision.layout.world_clusters`): one
   look-up at a cluster's centre skips its spheres when none can touch (or, with the clearance asked for,
   lower the clearance found so far);
4. self: per body pair a bounding-sphere broad phase (each body's centre posed once per state), then, for
   the two bodies of a pair that passes, their capsule ends (posed once per state, when first needed), a
   bounding-sphere test per capsule pair and the exact segment–segment distance (Ericson 2005, §5.1.9),
   stopping at the first overlap; in a state check only the capsules that reach the other body's bounding
   sphere meet.

States stop at the first failing stage (a state in collision with the world is not tested for
self-collision; its clearance is 0 either way).

The entry points ``check_states`` and ``check_motion`` take the model as two flat buffers (:func:`pack`:
float64 and int64, with a table of offsets) and the distance grid: numba's dispatcher costs about 0.2 µs
per argument, so passing ~30 arrays cost more than checking a short motion.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

# The kernels' array types at their Python boundary (numba itself ignores the annotations).
F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


@njit(cache=True, fastmath=False, nogil=True)
def chain_fk(
    q: F64,
    parent: I64,
    R0: F64,
    t0: F64,
    joint: I64,
    prismatic: I64,
    origin: F64,
    inv_res: float,
    R: F64,
    p: F64,
    pg: F64,
) -> None:
    """Poses of the chain's frames for one state q (dof,) into R (K, 3, 3), p (K, 3), metres, and pg (K, 3),
    the translations in grid units plus 0.5 (so truncating a point's grid coordinate rounds it)."""
    K = parent.shape[0]
    for i in range(3):
        for j in range(3):
            R[0, i, j] = 1.0 if i == j else 0.0
        p[0, i] = 0.0
        pg[0, i] = (0.0 - origin[i]) * inv_res + 0.5
    for k in range(1, K):
        par = parent[k]
        jn = joint[k]
        pris = prismatic[k]
        if pris:
            c, s, d = 1.0, 0.0, q[jn]
        else:
            c, s, d = np.cos(q[jn]), np.sin(q[jn]), 0.0
        for i in range(3):
            r0, r1, r2 = R[par, i, 0], R[par, i, 1], R[par, i, 2]
            m0 = r0 * R0[k, 0, 0] + r1 * R0[k, 1, 0] + r2 * R0[k, 2, 0]
            m1 = r0 * R0[k, 0, 1] + r1 * R0[k, 1, 1] + r2 * R0[k, 2, 1]
            m2 = r0 * R0[k, 0, 2] + r1 * R0[k, 1, 2] + r2 * R0[k, 2, 2]
            # R_k = (R_par R0_k) Rz(q): the joint axis is the frame's z axis (layout.compact_chain).
            R[k, i, 0] = c * m0 + s * m1
            R[k, i, 1] = c * m1 - s * m0
            R[k, i, 2] = m2
            pk = p[par, i] + r0 * t0[k, 0] + r1 * t0[k, 1] + r2 * t0[k, 2] + m2 * d
            p[k, i] = pk
            pg[k, i] = (pk - origin[i]) * inv_res + 0.5


@njit(cache=True, inline="always")
def _world_point(R: F64, p: F64, link: int, c: F64, out: F64) -> None:
    for i in range(3):
        out[i] = p[link, i] + R[link, i, 0] * c[0] + R[link, i, 1] * c[1] + R[link, i, 2] * c[2]


@njit(cache=True, inline="always")
def _pose_capsules(
    R: F64,
    p: F64,
    first: int,
    end: int,
    cap_link: I64,
    cap_a: F64,
    cap_b: F64,
    ends_a: F64,
    ends_b: F64,
    mids: F64,
) -> None:
    """World end points and midpoints of capsules first..end-1 (one body's)."""
    for ci in range(first, end):
        _world_point(R, p, cap_link[ci], cap_a[ci], ends_a[ci])
        _world_point(R, p, cap_link[ci], cap_b[ci], ends_b[ci])
        for i in range(3):
            mids[ci, i] = 0.5 * (ends_a[ci, i] + ends_b[ci, i])


@njit(cache=True, inline="always")
def _work_buffers(K: int, C: int, B: int) -> tuple[F64, F64, F64, F64, F64, F64, F64, I64]:
    """Per-call scratch: frame poses R (K, 3, 3), p and pg (K, 3); capsule ends and midpoints (C, 3); body
    centres (B, 3); and, per body, the state whose capsule ends are posed (-1: none)."""
    return (
        np.empty((K, 3, 3)), np.empty((K, 3)), np.empty((K, 3)),
        np.empty((C, 3)), np.empty((C, 3)), np.empty((C, 3)),
        np.empty((B, 3)), np.full(B, -1, dtype=np.int64),
    )  # fmt: skip


@njit(cache=True, inline="always")
def _inverse_rates(reach: F64, dq: F64) -> F64:
    """(n,) 1 / (reach[i] @ dq) for reach (n, dof): the inverse of how fast item i can approach along a
    motion of |Δq| = dq; inf where it does not move."""
    out = np.empty(reach.shape[0])
    for i in range(reach.shape[0]):
        acc = 0.0
        for j in range(dq.shape[0]):
            acc += reach[i, j] * dq[j]
        out[i] = np.inf if acc <= 0.0 else 1.0 / acc
    return out


@njit(cache=True, inline="always")
def _sphere_value(R: F64, pg: F64, link: int, c: F64, grid: NDArray[np.float32], nx: int, ny: int, nz: int) -> float:
    """Grid value at the nearest cell centre of a sphere centre c (grid units, in frame ``link``)."""
    ix = int(pg[link, 0] + R[link, 0, 0] * c[0] + R[link, 0, 1] * c[1] + R[link, 0, 2] * c[2])
    iy = int(pg[link, 1] + R[link, 1, 0] * c[0] + R[link, 1, 1] * c[1] + R[link, 1, 2] * c[2])
    iz = int(pg[link, 2] + R[link, 2, 0] * c[0] + R[link, 2, 1] * c[1] + R[link, 2, 2] * c[2])
    ix = min(max(ix, 0), nx - 1)
    iy = min(max(iy, 0), ny - 1)
    iz = min(max(iz, 0), nz - 1)
    value: float = grid[(ix * ny + iy) * nz + iz]
    return value


@njit(cache=True, inline="always")
def _face_distance(f: float, o: int) -> float:
    """Distance along one axis from a point at ``f`` in [0, 1) inside its cell to the neighbour cell at offset
    ``o`` in {-1, 0, 1} (0 for the own column)."""
    return f if o < 0 else (1.0 - f if o > 0 else 0.0)


@njit(cache=True, inline="always")
def _free_radius(
    R: F64, pg: F64, link: int, c: F64, grid: NDArray[np.float32], nx: int, ny: int, nz: int, limit: float, cap: float
) -> float:
    """How far (grid units, at most ``cap`` < 1) the centre c (grid units, in frame ``link``) of a sphere may
    move while every nearest-cell lookup on the way reads more than ``limit``: the distance from the centre
    to the nearest cell of its 3 x 3 x 3 neighbourhood whose value is <= ``limit`` (a ball of radius < 1 cell
    around the centre lies in that neighbourhood). Indices are clamped as in :func:`_sphere_value`."""
    gx = pg[link, 0] + R[link, 0, 0] * c[0] + R[link, 0, 1] * c[1] + R[link, 0, 2] * c[2]
    gy = pg[link, 1] + R[link, 1, 0] * c[0] + R[link, 1, 1] * c[1] + R[link, 1, 2] * c[2]
    gz = pg[link, 2] + R[link, 2, 0] * c[0] + R[link, 2, 1] * c[1] + R[link, 2, 2] * c[2]
    ix, iy, iz = int(gx), int(gy), int(gz)
    fx, fy, fz = gx - ix, gy - iy, gz - iz  # position inside the own cell, [0, 1) per axis
    r2 = cap * cap
    for ox in range(-1, 2):
        ex = _face_distance(fx, ox)  # distance to the neighbour's face
        if ex * ex >= r2:
            continue
        jx = min(max(ix + ox, 0), nx - 1)
        for oy in range(-1, 2):
            ey = _face_distance(fy, oy)
            exy = ex * ex + ey * ey
            if exy >= r2:
                continue
            jy = min(max(iy + oy, 0), ny - 1)
            for oz in range(-1, 2):
                if ox == 0 and oy == 0 and oz == 0:
                    continue
                ez = _face_distance(fz, oz)
                e2 = exy + ez * ez
                if e2 >= r2:
                    continue
                jz = min(max(iz + oz, 0), nz - 1)
                if grid[(jx * ny + jy) * nz + jz] <= limit:
                    r2 = e2
    radius: float = np.sqrt(r2)
    return radius


#: A motion whose sphere centre comes this close (metres) to a grid cell that reads as contact is rejected
#: (conservative advancement towards a cell face would otherwise take ever smaller steps).
NEAR_CELL_M = 1e-4

#: Order of the float64 and int64 arrays in the packed buffers (``pack``); the kernel unpacks them in it.
F64_FIELDS = (
    "lower", "upper", "R0", "t0", "env_center", "env_margin", "origin", "inv_res",
    "cap_a", "cap_b", "cap_r", "cap_bound", "body_center", "body_radius", "env_reach", "pair_reach",
    "env_exact", "prim_f", "grp_center", "grp_bound", "tab_lower", "tab_step", "cpair_reach", "horizons",
)  # fmt: skip
I64_FIELDS = (
    "shape", "parent", "joint", "prismatic", "env_link", "env_counts", "cap_link", "body_link", "body_cap_start",
    "pair_body_a", "pair_body_b", "pair_start", "pair_cap_a", "pair_cap_b", "prim_kind", "env_grp", "grp_link",
    "tab_joint", "tab_count", "tab_periodic", "tab_start", "tab_bits",
)  # fmt: skip
#: Floats per analytic obstacle in ``prim_f``: centre (3), world_R_shape row-major (9), dimensions (4) — box:
#: half extents; cylinder: radius, half height; sphere: radius; capsule: the segment's other end (3), radius
#: (the centre is its first end).
PRIM_ROW = 16
PRIM_BOX, PRIM_CYLINDER, PRIM_SPHERE, PRIM_CAPSULE = 0, 1, 2, 3
_NF, _NI = len(F64_FIELDS), len(I64_FIELDS)


def pack(arrays: dict[str, Any]) -> tuple[F64, I64, I64]:
    """(f64, i64, meta): the kernel's arrays in two flat buffers, and meta = [dof, K, S, C, B, P, G, T] +
    offsets.

    Without the sphere clusters (``grp_link`` empty: a perceived field) every sphere is looked up.

    One call then passes 4 arrays instead of ~30: numba's dispatcher costs about 0.2 µs per argument, which
    was most of the cost of checking one motion.
    """
    f = [np.ascontiguousarray(arrays[k], dtype=np.float64).ravel() for k in F64_FIELDS]
    i = [np.ascontiguousarray(arrays[k]).astype(np.int64).ravel() for k in I64_FIELDS]
    sizes = [
        len(arrays["lower"]),
        len(arrays["parent"]),
        len(arrays["env_link"]),
        len(arrays["cap_link"]),
        len(arrays["body_link"]),
        len(arrays["pair_body_a"]),
        len(arrays["grp_link"]),
        len(arrays["tab_start"]) - 1,
    ]
    f_off = np.concatenate([[0], np.cumsum([len(a) for a in f])])
    i_off = np.concatenate([[0], np.cumsum([len(a) for a in i])])
    meta = np.concatenate([sizes, f_off, i_off]).astype(np.int64)
    return np.concatenate(f), np.concatenate(i), meta


def unpacked_fields(f64: F64, i64: I64, meta: I64) -> dict[str, np.ndarray]:
    """The arrays of :func:`pack`'s buffers by field name, flat (1-D), e.g. to pack them again for another
    version of the kernel in a benchmark."""
    fo = meta[8 : 8 + _NF + 1]
    io = meta[8 + _NF + 1 : 8 + _NF + 1 + _NI + 1]
    out = {k: f64[fo[n] : fo[n + 1]] for n, k in enumerate(F64_FIELDS)}
    return out | {k: i64[io[n] : io[n + 1]] for n, k in enumerate(I64_FIELDS)}


@njit(cache=True, inline="always")
def _unpack(f64: F64, i64: I64, meta: I64) -> tuple[Any, ...]:  # the 46 arrays and scalars below, in order
    dof, K, S, C, B, P, G, T = meta[0], meta[1], meta[2], meta[3], meta[4], meta[5], meta[6], meta[7]
    fo = meta[8 : 8 + _NF + 1]
    io = meta[8 + _NF + 1 : 8 + _NF + 1 + _NI + 1]
    lower = f64[fo[0] : fo[1]]
    upper = f64[fo[1] : fo[2]]
    R0 = f64[fo[2] : fo[3]].reshape((K, 3, 3))
    t0 = f64[fo[3] : fo[4]].reshape((K, 3))
    env_center = f64[fo[4] : fo[5]].reshape((S, 3))
    env_margin = f64[fo[5] : fo[6]]
    origin = f64[fo[6] : fo[7]]
    inv_res = f64[fo[7]]
    cap_a = f64[fo[8] : fo[9]].reshape((C, 3))
    cap_b = f64[fo[9] : fo[10]].reshape((C, 3))
    cap_r = f64[fo[10] : fo[11]]
    cap_bound = f64[fo[11] : fo[12]]
    body_center = f64[fo[12] : fo[13]].reshape((B, 3))
    body_radius = f64[fo[13] : fo[14]]
    env_reach = f64[fo[14] : fo[15]].reshape((S, dof))
    pair_reach = f64[fo[15] : fo[16]].reshape((P, dof))
    env_exact = f64[fo[16] : fo[17]]
    shape = i64[io[0] : io[1]]
    parent = i64[io[1] : io[2]]
    joint = i64[io[2] : io[3]]
    prismatic = i64[io[3] : io[4]]
    env_link = i64[io[4] : io[5]]
    env_counts = i64[io[5] : io[6]]
    cap_link = i64[io[6] : io[7]]
    body_link = i64[io[7] : io[8]]
    body_cap_start = i64[io[8] : io[9]]
    pair_body_a = i64[io[9] : io[10]]
    pair_body_b = i64[io[10] : io[11]]
    pair_start = i64[io[11] : io[12]]
    pair_cap_a = i64[io[12] : io[13]]
    pair_cap_b = i64[io[13] : io[14]]
    prim_kind = i64[io[14] : io[15]]
    prim_f = f64[fo[17] : fo[18]].reshape((prim_kind.shape[0], PRIM_ROW))
    grp_center = f64[fo[18] : fo[19]].reshape((G, 3))
    grp_bound = f64[fo[19] : fo[20]]
    env_grp = i64[io[15] : io[16]]
    grp_link = i64[io[16] : io[17]]
    tab_lower = f64[fo[20] : fo[21]].reshape((T, 2))
    tab_step = f64[fo[21] : fo[22]].reshape((T, 2))
    tab_joint = i64[io[17] : io[18]].reshape((T, 2))
    tab_count = i64[io[18] : io[19]].reshape((T, 2))
    tab_periodic = i64[io[19] : io[20]].reshape((T, 2))
    tab_start = i64[io[20] : io[21]]
    tab_bits = i64[io[21] : io[22]]
    cpair_reach = f64[fo[22] : fo[23]].reshape((pair_cap_a.shape[0], dof))
    horizons = f64[fo[23]] > 0.0
    return (
        lower, upper, parent, R0, t0, joint, prismatic,
        env_link, env_center, env_margin, env_counts, origin, inv_res, shape,
        cap_link, cap_a, cap_b, cap_r, cap_bound, body_link, body_center, body_radius, body_cap_start,
        pair_body_a, pair_body_b, pair_start, pair_cap_a, pair_cap_b, env_reach, pair_reach,
        env_exact, prim_kind, prim_f, env_grp, grp_link, grp_center, grp_bound, tab_lower, tab_step, tab_joint,
        tab_count, tab_periodic, tab_start, tab_bits, cpair_reach, horizons,
    )  # fmt: skip


@njit(cache=True, nogil=True)
def exact_world_distance(x: float, y: float, z: float, prim_kind: I64, prim_f: F64) -> float:
    """Exact signed distance (metres, negative inside) of the world point (x, y, z) to the analytic obstacles
    ``prim_kind`` (O,), ``prim_f`` (O, PRIM_ROW): the formulas of :mod:`hrieval.scene.shapes`; +inf for none.

    Not inlined: it runs only for the spheres the grid cannot tell (inside its error band)."""
    best = np.inf
    for o in range(prim_kind.shape[0]):
        r = prim_f[o]
        dx, dy, dz = x - r[0], y - r[1], z - r[2]
        k = prim_kind[o]
        if k == PRIM_SPHERE:
            d = math.sqrt(dx * dx + dy * dy + dz * dz) - r[12]
        elif k == PRIM_CAPSULE:
            ax, ay, az = r[12] - r[0], r[13] - r[1], r[14] - r[2]
            den = ax * ax + ay * ay + az * az
            u = 0.0 if den == 0.0 else min(max((dx * ax + dy * ay + dz * az) / den, 0.0), 1.0)
            ex, ey, ez = dx - u * ax, dy - u * ay, dz - u * az
            d = math.sqrt(ex * ex + ey * ey + ez * ez) - r[15]
        else:
            # local = (p - c) @ R
            lx = dx * r[3] + dy * r[6] + dz * r[9]
            ly = dx * r[4] + dy * r[7] + dz * r[10]
            lz = dx * r[5] + dy * r[8] + dz * r[11]
            if k == PRIM_BOX:
                qx, qy, qz = abs(lx) - r[12], abs(ly) - r[13], abs(lz) - r[14]
                mx, my, mz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
                d = math.sqrt(mx * mx + my * my + mz * mz) + min(max(qx, max(qy, qz)), 0.0)
            else:
                dr = math.sqrt(lx * lx + ly * ly) - r[12]
                dh = abs(lz) - r[13]
                mr, mh = max(dr, 0.0), max(dh, 0.0)
                d = math.sqrt(mr * mr + mh * mh) + min(max(dr, dh), 0.0)
        if d < best:
            best = d
    return best


@njit(cache=True, nogil=True)
def _exact_margin(
    R: F64, p: F64, link: int, c: F64, inv_res: float, exact_margin: float, prim_kind: I64, prim_f: F64
) -> float:
    """Exact world distance of a sphere (centre c in grid units in frame ``link``) minus radius and padding.

    Not inlined (it runs only inside the grid's error band): the kernels that call it compile faster."""
    cell = 1.0 / inv_res
    x = p[link, 0] + (R[link, 0, 0] * c[0] + R[link, 0, 1] * c[1] + R[link, 0, 2] * c[2]) * cell
    y = p[link, 1] + (R[link, 1, 0] * c[0] + R[link, 1, 1] * c[1] + R[link, 1, 2] * c[2]) * cell
    z = p[link, 2] + (R[link, 2, 0] * c[0] + R[link, 2, 1] * c[1] + R[link, 2, 2] * c[2]) * cell
    return exact_world_distance(x, y, z, prim_kind, prim_f) - exact_margin


@njit(cache=True, nogil=True)
def _segment_distance2(p1: F64, q1: F64, p2: F64, q2: F64) -> float:
    """Squared distance between segments p1-q1 and p2-q2 (Ericson, Real-Time Collision Detection, 5.1.9)."""
    d1x, d1y, d1z = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    d2x, d2y, d2z = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    rx, ry, rz = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-12
    if a <= eps and e <= eps:
        s = 0.0
        t = 0.0
    elif a <= eps:
        s = 0.0
        t = min(max(f / e, 0.0), 1.0)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= eps:
            t = 0.0
            s = min(max(-c / a, 0.0), 1.0)
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((b - c) / a, 0.0), 1.0)
    dx = rx + d1x * s - d2x * t
    dy = ry + d1y * s - d2y * t
    dz = rz + d1z * s - d2z * t
    d2: float = dx * dx + dy * dy + dz * dz
    return d2


@njit(cache=True, inline="always")
def _within(q: F64, lower: F64, upper: F64) -> bool:
    """q (dof,) within the joint limits."""
    for j in range(q.shape[0]):  # noqa: SIM110 - a loop: numba compiles no generator into all()
        if q[j] < lower[j] or q[j] > upper[j]:
            return False
    return True


@njit(cache=True, inline="always")
def _world_margins(
    n: int,
    want: bool,
    R: F64,
    p: F64,
    pg: F64,
    env_link: I64,
    env_center: F64,
    env_margin: F64,
    env_counts: I64,
    grid: NDArray[np.float32],
    nx: int,
    ny: int,
    nz: int,
    inv_res: float,
    env_exact: F64,
    prim_kind: I64,
    prim_f: F64,
    env_grp: I64,
    grp_link: I64,
    grp_center: F64,
    grp_bound: F64,
    stamp: I64,
    low: F64,
) -> tuple[float, float]:
    """(smallest world margin, smallest margin of the spheres that count for clearance) of the posed state
    ``n``, both up to the first sphere whose margin is <= 0 (the state is then in collision). With analytic
    obstacles (``prim_kind`` not empty), a sphere the grid calls touching is measured exactly.

    With sphere clusters (``grp_link`` not empty), a sphere is skipped when its cluster's lower bound
    (``low``: the grid value at the cluster centre minus its bound, looked up once per state, ``stamp``) shows
    it can neither touch the world nor, when the clearance is wanted (``want``), lower the clearance found so
    far: the same (validity, clearance) as looking every sphere up."""
    dmin = np.inf  # over all world spheres: validity
    cmin = np.inf  # over the spheres that count for clearance
    exact = prim_kind.shape[0] > 0
    cull = grp_link.shape[0] > 0
    for s in range(env_link.shape[0]):
        if cull:
            g = env_grp[s]
            if stamp[g] != n:
                stamp[g] = n
                low[g] = _sphere_value(R, pg, grp_link[g], grp_center[g], grid, nx, ny, nz) - grp_bound[g]
            lb = low[g]
            if lb > 0.0 and (not want or env_counts[s] == 0 or lb >= cmin):
                continue
        d = _sphere_value(R, pg, env_link[s], env_center[s], grid, nx, ny, nz) - env_margin[s]
        if d <= 0.0 and exact:
            d = _exact_margin(R, p, env_link[s], env_center[s], inv_res, env_exact[s], prim_kind, prim_f)
        if env_counts[s] and d < cmin:
            cmin = d
        if d < dmin:
            dmin = d
            if dmin <= 0.0:
                break
    return dmin, cmin


@njit(cache=True, inline="always")
def _pose_pair(
    n: int,
    ba: int,
    bb: int,
    posed: I64,
    R: F64,
    p: F64,
    body_cap_start: I64,
    cap_link: I64,
    cap_a: F64,
    cap_b: F64,
    ends_a: F64,
    ends_b: F64,
    mids: F64,
) -> None:
    """Pose the capsule ends of bodies ba and bb for state (or step) n, unless ``posed`` says they are."""
    for side in range(2):
        b = ba if side == 0 else bb
        if posed[b] != n:
            posed[b] = n
            _pose_capsules(R, p, body_cap_start[b], body_cap_start[b + 1], cap_link, cap_a, cap_b, ends_a, ends_b, mids)


@njit(cache=True, inline="always")
def _reaches(mids: F64, c: int, bc: F64, b: int, r: float) -> bool:
    """Capsule c's bounding sphere (midpoint ``mids[c]``) reaches within r of body b's centre ``bc[b]``, r its
    bound plus the body's radius (+ 1e-9 m for rounding): a capsule that does not cannot touch body b's
    capsules, which lie inside the body's bounding sphere."""
    dx, dy, dz = mids[c, 0] - bc[b, 0], mids[c, 1] - bc[b, 1], mids[c, 2] - bc[b, 2]
    rr = r + 1e-9
    near: bool = dx * dx + dy * dy + dz * dz < rr * rr
    return near


@njit(cache=True, inline="always")
def _table_coord(q: F64, k: int, axis: int, tab_joint: I64, tab_lower: F64, tab_step: F64) -> float:
    """Position of state q on axis ``axis`` of table k, in cells (unwrapped; 0.5 on an axis of no joint)."""
    j = tab_joint[k, axis]
    if j < 0:
        return 0.5
    coord: float = (q[j] - tab_lower[k, axis]) / tab_step[k, axis]
    return coord


@njit(cache=True, inline="always")
def _table_free(k: int, i: int, j: int, tab_count: I64, tab_periodic: I64, tab_start: I64, tab_bits: I64) -> bool:
    """Table k's cell (i, j) (unwrapped indices: a periodic axis modulo its cells, another clamped) is free."""
    n1, n2 = tab_count[k, 0], tab_count[k, 1]
    i = i % n1 if tab_periodic[k, 0] else min(max(i, 0), n1 - 1)
    j = j % n2 if tab_periodic[k, 1] else min(max(j, 0), n2 - 1)
    c = i * n2 + j
    word = tab_bits[tab_start[k] + (c >> 6)]
    free: bool = (word >> (c & 63)) & 1 == 1
    return free


# complexity: one grid traversal (Amanatides & Woo) per table, its stepping rule in one place.
@njit(cache=True)
def tables_free(
    qa: F64, qb: F64, tab_joint: I64, tab_lower: F64, tab_step: F64, tab_count: I64, tab_periodic: I64,
    tab_start: I64, tab_bits: I64,
) -> bool:  # fmt: skip
    """Every cell of every pair table that the straight motion qa -> qb crosses is free (qa == qb: the state).

    The cells are walked along the motion's projection on the table's two joints (Amanatides & Woo's grid
    traversal; a step onto the axis that reaches its last cell first when rounding leaves one behind), so every
    configuration of the motion lies in the closure of a visited cell."""
    for k in range(tab_joint.shape[0]):
        x0 = _table_coord(qa, k, 0, tab_joint, tab_lower, tab_step)
        y0 = _table_coord(qa, k, 1, tab_joint, tab_lower, tab_step)
        x1 = _table_coord(qb, k, 0, tab_joint, tab_lower, tab_step)
        y1 = _table_coord(qb, k, 1, tab_joint, tab_lower, tab_step)
        ix, iy = int(math.floor(x0)), int(math.floor(y0))
        ex, ey = int(math.floor(x1)), int(math.floor(y1))
        if not _table_free(k, ix, iy, tab_count, tab_periodic, tab_start, tab_bits):
            return False
        dx, dy = x1 - x0, y1 - y0
        sx, sy = (1 if dx > 0 else -1), (1 if dy > 0 else -1)
        tdx = abs(1.0 / dx) if dx != 0.0 else np.inf
        tdy = abs(1.0 / dy) if dy != 0.0 else np.inf
        tmx = ((ix + 1 - x0) if dx > 0 else (x0 - ix)) * tdx if dx != 0.0 else np.inf
        tmy = ((iy + 1 - y0) if dy > 0 else (y0 - iy)) * tdy if dy != 0.0 else np.inf
        for _ in range(abs(ex - ix) + abs(ey - iy)):
            if iy == ey or (ix != ex and tmx < tmy):
                ix += sx
                tmx += tdx
            else:
                iy += sy
                tmy += tdy
            if not _table_free(k, ix, iy, tab_count, tab_periodic, tab_start, tab_bits):
                return False
    return True


# complexity: the self-pair loop stays in the kernel: as inline helpers, its ~20 arrays cost 5-10 % of the CPU time.
@njit(cache=True, nogil=True)
def check_states(
    Q: F64,
    f64: F64,
    i64: I64,
    meta: I64,
    grid: NDArray[np.float32],
    valid: NDArray[np.bool_],
    clearance: F64,
) -> None:
    """Fill valid (N,) and clearance (N,) for joint states Q (N, dof); f64, i64, meta from :func:`pack`. An
    empty ``clearance`` (0,) asks for validity alone: the world spheres that cannot touch are then skipped
    whatever their clearance (a planner's check).

    Limits and world are ``inline="always"`` helpers (numba inlines them into this loop: no call per state); the
    self-collision loop stays here (see its comment)."""
    (
        lower, upper, parent, R0, t0, joint, prismatic,
        env_link, env_center, env_margin, env_counts, origin, inv_res, shape,
        cap_link, cap_a, cap_b, cap_r, cap_bound, body_link, body_center, body_radius, body_cap_start,
        pair_body_a, pair_body_b, pair_start, pair_cap_a, pair_cap_b, env_reach, pair_reach,
        env_exact, prim_kind, prim_f, env_grp, grp_link, grp_center, grp_bound, tab_lower, tab_step, tab_joint,
        tab_count, tab_periodic, tab_start, tab_bits, cpair_reach, horizons,
    ) = _unpack(f64, i64, meta)  # fmt: skip
    N = Q.shape[0]
    want = clearance.shape[0] > 0
    nx, ny, nz = shape[0], shape[1], shape[2]
    B = body_link.shape[0]
    R, p, pg, ends_a, ends_b, mids, bc, posed = _work_buffers(parent.shape[0], cap_link.shape[0], B)
    stamp = np.full(grp_link.shape[0], -1, dtype=np.int64)
    low = np.empty(grp_link.shape[0])
    near = np.empty(cap_link.shape[0], dtype=np.bool_)
    for n in range(N):
        valid[n] = False
        if want:
            clearance[n] = 0.0
        if not _within(Q[n], lower, upper):
            continue
        chain_fk(Q[n], parent, R0, t0, joint, prismatic, origin, inv_res, R, p, pg)
        dmin, cmin = _world_margins(
            n, want, R, p, pg, env_link, env_center, env_margin, env_counts, grid, nx, ny, nz, inv_res, env_exact,
            prim_kind, prim_f, env_grp, grp_link, grp_center, grp_bound, stamp, low,
        )  # fmt: skip
        if dmin <= 0.0:
            continue
        if tab_joint.shape[0] > 0 and not tables_free(
            Q[n], Q[n], tab_joint, tab_lower, tab_step, tab_count, tab_periodic, tab_start, tab_bits
        ):
            continue
        if pair_body_a.shape[0] > 0:
            # Self: in this loop, not in a helper taking its ~20 arrays (numba's reference counting of a
            # helper's array arguments cost 5-10 % here). Body centres first; a body's capsule ends only once a
            # pair of it needs them; of a pair's capsules (all of body a's against all of body b's), only those
            # that reach the other body's bounding sphere meet.
            for b in range(B):
                _world_point(R, p, body_link[b], body_center[b], bc[b])
            hit = False
            for k in range(pair_body_a.shape[0]):
                ba, bb = pair_body_a[k], pair_body_b[k]
                dx, dy, dz = bc[ba, 0] - bc[bb, 0], bc[ba, 1] - bc[bb, 1], bc[ba, 2] - bc[bb, 2]
                rr = body_radius[ba] + body_radius[bb]
                if dx * dx + dy * dy + dz * dz >= rr * rr:
                    continue
                _pose_pair(n, ba, bb, posed, R, p, body_cap_start, cap_link, cap_a, cap_b, ends_a, ends_b, mids)
                sb, eb = body_cap_start[bb], body_cap_start[bb + 1]
                any_b = False
                for cj in range(sb, eb):
                    near[cj] = _reaches(mids, cj, bc, ba, cap_bound[cj] + body_radius[ba])
                    any_b = any_b or near[cj]
                if not any_b:
                    continue
                for ci in range(body_cap_start[ba], body_cap_start[ba + 1]):
                    if not _reaches(mids, ci, bc, bb, cap_bound[ci] + body_radius[bb]):
                        continue
                    for cj in range(sb, eb):
                        if not near[cj]:
                            continue
                        dx = mids[ci, 0] - mids[cj, 0]
                        dy = mids[ci, 1] - mids[cj, 1]
                        dz = mids[ci, 2] - mids[cj, 2]
                        rb = cap_bound[ci] + cap_bound[cj]
                        if dx * dx + dy * dy + dz * dz >= rb * rb:
                            continue
                        rs = cap_r[ci] + cap_r[cj]
                        if _segment_distance2(ends_a[ci], ends_b[ci], ends_a[cj], ends_b[cj]) < rs * rs:
                            hit = True
                            break
                    if hit:
                        break
                if hit:
                    break
            if hit:
                continue
        valid[n] = True
        if want:
            clearance[n] = cmin


@njit(cache=True, inline="always")
def _world_step(
    t: float,
    nxt: float,
    min_margin: float,
    jump: float,
    near_cap: float,
    cell: float,
    R: F64,
    p: F64,
    pg: F64,
    env_link: I64,
    env_center: F64,
    env_margin: F64,
    inv_ls: F64,
    grid: NDArray[np.float32],
    nx: int,
    ny: int,
    nz: int,
    inv_res: float,
    env_exact: F64,
    prim_kind: I64,
    prim_f: F64,
    until: F64,
    every: bool,
) -> tuple[bool, float]:
    """(no contact, the step's end ``nxt`` shortened to what every world sphere certifies) at the posed state
    of parameter t (see :func:`check_motion`).

    Sphere s is certified free up to ``until[s]`` by an earlier state; it is looked up again (and its horizon
    renewed) only when that horizon would shorten the step, and whenever ``every`` is set: at the end state,
    and at every state while the field is not a distance function (a perceived one: ``horizons`` off in the
    packed arrays). A step is then the minimum of the renewed horizons, each a certificate from the state it
    was measured at."""
    exact = prim_kind.shape[0] > 0
    for s in range(env_link.shape[0]):
        if not every and until[s] >= nxt:
            continue
        d = _sphere_value(R, pg, env_link[s], env_center[s], grid, nx, ny, nz) - env_margin[s]
        if exact and (d <= min_margin or t + (d - jump - min_margin) * inv_ls[s] < nxt):
            # A sphere that may limit the step, against analytic obstacles: measured exactly; the exact
            # distance is 1-Lipschitz in the centre (no lookup error), so it certifies (de - min_margin) / L_s.
            de = _exact_margin(R, p, env_link[s], env_center[s], inv_res, env_exact[s], prim_kind, prim_f)
            if de - min_margin <= NEAR_CELL_M:
                return False, nxt
            ts = t + (de - min_margin) * inv_ls[s]
            until[s] = ts
            if ts < nxt:
                nxt = ts
            continue
        if d <= min_margin:
            return False, nxt
        # Every state in between keeps a margin > min_margin for (d - jump - min_margin) / L_s (the grid
        # is 1-Lipschitz up to the lookup error); within the band, for as far as the centre stays clear of
        # the cells that read min_margin or less (at most 0.9 cell). Only a sphere that may limit the step
        # looks around.
        ts = t + (d - jump - min_margin) * inv_ls[s]
        if ts < nxt and d - jump - min_margin < near_cap:
            r = _free_radius(R, pg, env_link[s], env_center[s], grid, nx, ny, nz, env_margin[s] + min_margin, 0.9)
            r = r * cell - 1e-9  # metres, minus the rounding of the states interpolated along the motion
            if r <= NEAR_CELL_M:
                return False, nxt
            ts = max(ts, t + r * inv_ls[s])
        until[s] = ts
        if ts < nxt:
            nxt = ts
    return True, nxt


@njit(cache=True, inline="always")
def _centre_pair(
    n: int, ba: int, bb: int, centred: I64, R: F64, p: F64, body_link: I64, body_center: F64, bc: F64
) -> None:
    """Pose the centres of bodies ba and bb for step n into bc, unless ``centred`` says they are."""
    for side in range(2):
        b = ba if side == 0 else bb
        if centred[b] != n:
            centred[b] = n
            _world_point(R, p, body_link[b], body_center[b], bc[b])


# complexity: the self-pair loop stays in the kernel: as inline helpers, its ~25 arrays cost 15-30 % of the CPU time.
@njit(cache=True, nogil=True)
def check_motion(
    qa: F64,
    qb: F64,
    min_margin: float,
    max_step: float,
    jump: float,
    f64: F64,
    i64: I64,
    meta: I64,
    grid: NDArray[np.float32],
) -> tuple[bool, int]:
    """Certified check of the straight joint motion qa -> qb (conservative advancement); returns (ok, states).

    Along the motion q(t) = qa + t (qb - qa), t in [0, 1], sphere s's centre moves at most
    ``L_s = env_reach[s] @ |qb - qa|``, the gap of body pair k's bounding spheres shrinks at most
    ``L_k = pair_reach[k] @ |qb - qa|`` and that of capsule pair m at most ``L_m = cpair_reach[m] @ |qb - qa|``
    (:func:`hrieval.collision.layout.motion_bounds`, from each point's distance to each joint's axis). A motion that
    passes guarantees that **every** state q(t) in between passes :func:`check_states` (not only the ones
    checked), with every world margin above ``min_margin``, which implies it is free in the sphere and
    capsule models against the exact world:

    - world, far from obstacles: from a state whose sphere margin (grid value - radius - grid error) is d,
      the grid value at the nearest cell centre is 1-Lipschitz in the centre's position up to the two
      lookups' error ``jump`` (2 · h·sqrt(3)/2), so the margin stays above ``min_margin`` for a further
      (d - jump - min_margin) / L_s;
    - world, near obstacles (within ``jump``, where that step vanishes): the centre may move by r, the
      distance to the nearest cell of its 3 x 3 x 3 neighbourhood whose margin is <= ``min_margin``
      (:func:`_free_radius`, at most 0.9 cell): every lookup on the way reads one of the cells within r.
      The sphere steps by the larger of the two;
    - self: from capsule pair gaps g_m (exact capsule distances), g_m / L_m (the gap stays positive).

    A piece of a passed motion passes again unless one of its ends has a self gap in (0, min_margin] or a
    centre within ``NEAR_CELL_M`` of a cell whose margin is <= ``min_margin`` (a step must not shrink to 0
    towards such a limit, so the limit a checked state must keep cannot be one the states in between keep).

    Margins and gaps at or below ``min_margin`` at a checked state, and a centre within ``NEAR_CELL_M``
    (0.1 mm) of a cell whose margin is at most ``min_margin``, count as contact, which bounds the number of
    steps; ``max_step`` caps a step (a fraction of the motion).

    Every world sphere and self pair keeps the horizon up to which it is certified free and is measured again
    only when that horizon would shorten the step: a world sphere by its grid look-up, a body pair (a capsule
    pair) by its bounding spheres when they allow that step, exactly otherwise. The end state qb is measured
    in full. With a perceived field (``horizons`` off), which is no distance function at the map's edge, every
    world sphere is looked up at every state, as a horizon from a wrong value would carry further.
    """
    (
        lower, upper, parent, R0, t0, joint, prismatic,
        env_link, env_center, env_margin, env_counts, origin, inv_res, shape,
        cap_link, cap_a, cap_b, cap_r, cap_bound, body_link, body_center, body_radius, body_cap_start,
        pair_body_a, pair_body_b, pair_start, pair_cap_a, pair_cap_b, env_reach, pair_reach,
        env_exact, prim_kind, prim_f, env_grp, grp_link, grp_center, grp_bound, tab_lower, tab_step, tab_joint,
        tab_count, tab_periodic, tab_start, tab_bits, cpair_reach, horizons,
    ) = _unpack(f64, i64, meta)  # fmt: skip
    if tab_joint.shape[0] > 0 and not tables_free(
        qa, qb, tab_joint, tab_lower, tab_step, tab_count, tab_periodic, tab_start, tab_bits
    ):
        return False, 0  # a near self pair's table has a cell on the way that is not free
    cell = 1.0 / inv_res  # metres
    near_cap = 0.9 * cell  # the longest centre motion the neighbourhood test certifies
    dof = qa.shape[0]
    dq = np.empty(dof)
    for j in range(dof):
        dq[j] = abs(qb[j] - qa[j])
    inv_ls = _inverse_rates(env_reach, dq)  # 1 / L_s
    inv_lk = _inverse_rates(pair_reach, dq)  # 1 / L_k
    nx, ny, nz = shape[0], shape[1], shape[2]
    B = body_link.shape[0]
    R, p, pg, ends_a, ends_b, mids, bc, posed = _work_buffers(parent.shape[0], cap_link.shape[0], B)
    centred = np.full(B, -1, dtype=np.int64)  # the step whose centre of body b is in bc
    # Horizons of the self pairs: pair i is certified free for every t' in [t_i, until_i]; it is measured
    # again only when its horizon would shorten the step the world spheres allow (body pairs by their
    # bounding spheres; capsule pairs of body pairs whose bounding spheres overlap).
    P = pair_body_a.shape[0]
    cap_until = np.zeros(pair_cap_a.shape[0])
    cap_il = np.full(pair_cap_a.shape[0], -1.0)  # 1 / L_m of capsule pair m, made when first needed
    env_until = np.zeros(env_link.shape[0])  # world sphere s is certified free up to env_until[s]
    pair_until = np.zeros(P)  # body pair k: its bounding spheres', or its capsule pairs' earliest
    q = np.empty(dof)
    t = 0.0
    states = 0
    while True:
        last = t >= 1.0  # the end state is measured in full
        for j in range(dof):
            q[j] = qa[j] + (qb[j] - qa[j]) * t
        if not _within(q, lower, upper):
            return False, states + 1
        chain_fk(q, parent, R0, t0, joint, prismatic, origin, inv_res, R, p, pg)
        states += 1
        ok, nxt = _world_step(
            t, t + max_step, min_margin, jump, near_cap, cell, R, p, pg, env_link, env_center, env_margin, inv_ls,
            grid, nx, ny, nz, inv_res, env_exact, prim_kind, prim_f, env_until, last or not horizons,
        )  # fmt: skip
        if not ok:
            return False, states
        # Self: in this loop, not in helpers taking its ~25 arrays (numba reference-counts an inline helper's
        # array arguments: a helper for the capsule-pair loop cost 15-30 % of this kernel's CPU time).
        for k in range(P):
            if last or pair_until[k] < nxt:
                ba, bb = pair_body_a[k], pair_body_b[k]
                _centre_pair(states, ba, bb, centred, R, p, body_link, body_center, bc)
                dx, dy, dz = bc[ba, 0] - bc[bb, 0], bc[ba, 1] - bc[bb, 1], bc[ba, 2] - bc[bb, 2]
                gap = np.sqrt(dx * dx + dy * dy + dz * dz) - body_radius[ba] - body_radius[bb]
                if gap > min_margin and (last or t + gap * inv_lk[k] >= nxt):
                    # the bounding spheres are apart, far enough for this step (at the end state: apart, which
                    # keeps every capsule of the pair apart, each inside its body's sphere)
                    pair_until[k] = t + gap * inv_lk[k]
                else:
                    _pose_pair(
                        states, ba, bb, posed, R, p, body_cap_start, cap_link, cap_a, cap_b, ends_a, ends_b, mids
                    )
                    earliest = np.inf
                    for m in range(pair_start[k], pair_start[k + 1]):
                        if last or cap_until[m] < nxt:
                            ca, cb = pair_cap_a[m], pair_cap_b[m]
                            il = cap_il[m]
                            if il < 0.0:
                                acc = 0.0
                                for j in range(dof):
                                    acc += cpair_reach[m, j] * dq[j]
                                il = np.inf if acc <= 0.0 else 1.0 / acc
                                cap_il[m] = il
                            if last and (cap_until[m] - 1.0) > min_margin * il:
                                continue  # an earlier state's gap, less what it can lose by t = 1, is enough
                            dx = mids[ca, 0] - mids[cb, 0]
                            dy = mids[ca, 1] - mids[cb, 1]
                            dz = mids[ca, 2] - mids[cb, 2]
                            g = np.sqrt(dx * dx + dy * dy + dz * dz) - cap_bound[ca] - cap_bound[cb]
                            if g > min_margin and (last or t + g * il >= nxt):
                                cap_until[m] = t + g * il
                                if cap_until[m] < earliest:
                                    earliest = cap_until[m]
                                continue
                            g2 = _segment_distance2(ends_a[ca], ends_b[ca], ends_a[cb], ends_b[cb])
                            g = np.sqrt(g2) - cap_r[ca] - cap_r[cb]
                            if g <= min_margin:
                                return False, states
                            cap_until[m] = t + g * il
                        if cap_until[m] < earliest:
                            earliest = cap_until[m]
                    pair_until[k] = earliest
            if pair_until[k] < nxt:
                nxt = pair_until[k]
        if last:
            return True, states
        t = min(1.0, nxt)


@njit(cache=True, nogil=True)
def check_segment(
    qa: F64,
    qb: F64,
    inv_resolution: float,
    Q: F64,
    valid: NDArray[np.bool_],
    clearance: F64,
    f64: F64,
    i64: I64,
    meta: I64,
    grid: NDArray[np.float32],
) -> tuple[bool, int]:
    """Discrete check of qa -> qb (dof,): states qa + (qb - qa) * k / n, k = 1..n, n = max(1, ceil(|qb - qa|
    * inv_resolution)), written to the buffer Q and checked by :func:`check_states` for validity alone (valid: a
    (>= n,) buffer; the clearance is not computed). Returns (every state valid, n); n = -needed rows when Q is too
    short (nothing checked)."""
    dof = qa.shape[0]
    s = 0.0
    for j in range(dof):
        d = qb[j] - qa[j]
        s += d * d
    n = max(1, int(math.ceil(math.sqrt(s) * inv_resolution)))
    if n > Q.shape[0]:
        return False, -n
    for k in range(1, n + 1):
        f = k / n
        for j in range(dof):
            Q[k - 1, j] = qa[j] + (qb[j] - qa[j]) * f
    check_states(Q[:n], f64, i64, meta, grid, valid[:n], clearance[:0])
    for k in range(n):
        if not valid[k]:
            return False, n
    return True, n
