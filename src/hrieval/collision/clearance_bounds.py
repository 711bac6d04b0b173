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

from hrieval.robot.kinematics import Kinematics, StepTable
from hrieval.scene.shapes import Box, Capsule, Shape, Sphere

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
Bool = NDArray[np.bool_]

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


def step_poses(kin: Kinematics, steps: StepTable | None, q: np.ndarray, wanted: np.ndarray) -> tuple[F64, F64]:
    """World poses of the links ``wanted`` (L,) of ``kin`` at states q (N, dof): rotations (L, N, 3, 3),
    positions (L, N, 3). One compiled call (:func:`link_poses`) on ``steps``, ``kin``'s
    :meth:`~hrieval.robot.kinematics.Kinematics.step_table`, with the same bits as
    :meth:`~hrieval.robot.kinematics.Kinematics.forward`; that NumPy pass for a chain it does not cover (None)."""
    if steps is None:
        R, p = kin.forward(q)
        return np.stack([np.transpose(R[i], (2, 1, 0)) for i in wanted]), np.stack([p[i].T for i in wanted])
    qT = np.ascontiguousarray(q.T, dtype=np.float64)
    cos = np.array([np.cos(qT[j]) for j in range(len(qT))])  # row by row, as Kinematics.forward
    sin = np.array([np.sin(qT[j]) for j in range(len(qT))])
    t = steps
    return link_poses(
        cos, sin, t.index, t.parent, t.joint, t.code, t.axis_sign, t.has_perm, t.perm, t.sign, t.trans,
        t.trans_mask, t.root, t.links, wanted,
    )  # fmt: skip


@njit(cache=True, nogil=True)
def link_poses(  # pragma: no cover - compiled
    cos: F64,
    sin: F64,
    index: I64,
    parent: I64,
    joint: I64,
    code: I64,
    axis_sign: F64,
    has_perm: Bool,
    perm: I64,
    sign: F64,
    trans: F64,
    trans_mask: Bool,
    root: int,
    links: int,
    wanted: I64,
) -> tuple[F64, F64]:
    """World poses of the links ``wanted`` (L,) at N states: rotations (L, N, 3, 3), positions (L, N, 3).

    The forward pass of :meth:`hrieval.robot.kinematics.Kinematics.forward`, step for step and with the same
    float64 operations in the same order (so the same bits), from its :meth:`~hrieval.robot.kinematics.
    Kinematics.step_table` and the joints' cosines and sines (dof, N) computed by NumPy as it does."""
    n = cos.shape[1]
    rc = np.zeros((links, 3, 3, n))  # column-major, as Kinematics: rc[link, k, i, s] = R_s[i, k]
    pc = np.zeros((links, 3, n))
    for k in range(3):
        rc[root, k, k, :] = 1.0
    for st in range(index.shape[0]):
        li, pa = index[st], parent[st]
        _translate(pc, rc, li, pa, trans_mask[st], trans[st])
        if joint[st] >= 0:  # R_parent · P · Rot(±e_code, q), as _rotate_permuted
            j = joint[st]
            _rotate_joint(rc, li, pa, code[st], has_perm[st], perm[st], sign[st], axis_sign[st], cos[j], sin[j])
        elif has_perm[st]:
            for m in range(3):
                for i in range(3):
                    for s in range(n):
                        rc[li, m, i, s] = rc[pa, perm[st, m], i, s] * sign[st, m]
        else:
            rc[li] = rc[pa]
    return _gather(rc, pc, wanted)


@njit(cache=True, inline="always")
def _translate(pc: F64, rc: F64, li: int, pa: int, mask: Bool, trans: F64) -> None:  # pragma: no cover - compiled
    """p_link = p_parent + R_parent · t at every state, over t's non-zero components in order (as
    :meth:`~hrieval.robot.kinematics.Kinematics.forward` adds them)."""
    for i in range(3):
        for s in range(pc.shape[2]):
            v = pc[pa, i, s]
            for k in range(3):
                if mask[k]:
                    v = v + rc[pa, k, i, s] * trans[k]
            pc[li, i, s] = v


@njit(cache=True, inline="always")
def _rotate_joint(  # pragma: no cover - compiled
    rc: F64, li: int, pa: int, c: int, has_perm: bool, perm: I64, sign: F64, axis_sign: float, cos: F64, sin: F64
) -> None:
    """R_link = R_parent · P · Rot(±e_c, q) at every state (cos, sin (N,) of q; P the origin's signed
    permutation, or the identity), with the float64 operations of ``kinematics._rotate_permuted``."""
    a, b = (1, 2) if c == 0 else ((2, 0) if c == 1 else (0, 1))
    if has_perm:
        pa_, pb_, pc_ = perm[a], perm[b], perm[c]
        sa, sb, sc = sign[a], sign[b], sign[c]
    else:
        pa_, pb_, pc_ = a, b, c
        sa, sb, sc = 1.0, 1.0, 1.0
    sb = sb * axis_sign
    sa_s = sa * axis_sign
    sb_b = sb * axis_sign
    for i in range(3):
        for s in range(rc.shape[3]):
            ca, cb, ck = rc[pa, pa_, i, s], rc[pa, pb_, i, s], rc[pa, pc_, i, s]
            oa = ca * cos[s]
            if sa != 1.0:
                oa = oa * sa
            tmp = cb * sin[s]
            oa = oa + tmp if sb == 1.0 else oa - tmp
            ob = cb * cos[s]
            if sb_b != 1.0:
                ob = ob * sb_b
            tmp = ca * sin[s]
            ob = ob - tmp if sa_s == 1.0 else ob + tmp
            rc[li, a, i, s] = oa
            rc[li, b, i, s] = ob
            rc[li, c, i, s] = ck if sc == 1.0 else -ck


@njit(cache=True, inline="always")
def _gather(rc: F64, pc: F64, wanted: I64) -> tuple[F64, F64]:  # pragma: no cover - compiled
    """The poses of the links ``wanted`` (L,) from the column-major pass: rotations (L, N, 3, 3), positions
    (L, N, 3)."""
    n = pc.shape[2]
    rot = np.empty((wanted.shape[0], n, 3, 3))
    pos = np.empty((wanted.shape[0], n, 3))
    for w in range(wanted.shape[0]):
        li = wanted[w]
        for s in range(n):
            for i in range(3):
                for k in range(3):
                    rot[w, s, i, k] = rc[li, k, i, s]
                pos[w, s, i] = pc[li, i, s]
    return rot, pos


@njit(cache=True, nogil=True)
def segment_states(path: F64, m: I64) -> F64:  # pragma: no cover - compiled
    """(M, dof) states strictly inside the segments of path (N, dof): segment k's ``path[k] + (i / m[k]) ·
    (path[k + 1] − path[k])`` for i = 1 … m[k] − 1 (the float64 operations of the NumPy expression)."""
    total = 0
    for k in range(m.shape[0]):
        total += max(m[k] - 1, 0)
    out = np.empty((total, path.shape[1]))
    r = 0
    for k in range(m.shape[0]):
        for i in range(1, m[k]):
            f = i / m[k]
            for j in range(path.shape[1]):
                out[r, j] = path[k, j] + f * (path[k + 1, j] - path[k, j])
            r += 1
    return out


@njit(cache=True, inline="always")
def _place(rot: F64, pos: F64, n: int, slot: I64, local: F64, out: F64) -> None:  # pragma: no cover - compiled
    """out[j] = R_n · local[j] + p_n of link slot[j] at state n."""
    for j in range(slot.shape[0]):
        lnk = slot[j]
        vx, vy, vz = local[j, 0], local[j, 1], local[j, 2]
        for r in range(3):
            out[j, r] = rot[lnk, n, r, 0] * vx + rot[lnk, n, r, 1] * vy + rot[lnk, n, r, 2] * vz + pos[lnk, n, r]


@njit(cache=True, inline="always")
def _place_range(  # pragma: no cover - compiled
    rot: F64, pos: F64, n: int, slot: I64, local: F64, j0: int, j1: int, out: F64
) -> None:
    """out[j] = R_n · local[j] + p_n of link slot[j] at state n, for j in j0 … j1."""
    for j in range(j0, j1):
        lnk = slot[j]
        vx, vy, vz = local[j, 0], local[j, 1], local[j, 2]
        for r in range(3):
            out[j, r] = rot[lnk, n, r, 0] * vx + rot[lnk, n, r, 1] * vy + rot[lnk, n, r, 2] * vz + pos[lnk, n, r]


#: Added to an upper bound and required of a separation bound (m): coal's GJK tolerance and the 1e-9 m width
#: of a capsule axis's mesh form.
UPPER_SLACK_M = 1e-5


@njit(cache=True, inline="always")
def _axis(  # pragma: no cover - compiled
    kind: int, par: F64, ox: float, oy: float, oz: float
) -> tuple[float, float, float, float]:
    """A separating-axis candidate between a shape and a body with centre o (world frame): the unit axis n
    from the shape towards o — from o's closest point on a capsule's axis, or a box's face normal on o's side
    — and the shape's reach along it, ``max_{x in shape} n·x``. (0, 0, 0, inf) if o is on the capsule axis."""
    if kind == CAPSULE:
        abx, aby, abz = par[3] - par[0], par[4] - par[1], par[5] - par[2]
        den = abx * abx + aby * aby + abz * abz
        apx, apy, apz = ox - par[0], oy - par[1], oz - par[2]
        t = 0.0 if den == 0.0 else min(1.0, max(0.0, (apx * abx + apy * aby + apz * abz) / den))
        nx, ny, nz = apx - t * abx, apy - t * aby, apz - t * abz
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if norm == 0.0:
            return 0.0, 0.0, 0.0, np.inf
        nx, ny, nz = nx / norm, ny / norm, nz / norm
        reach = max(nx * par[0] + ny * par[1] + nz * par[2], nx * par[3] + ny * par[4] + nz * par[5]) + par[6]
        return nx, ny, nz, reach
    px, py, pz = ox - par[0], oy - par[1], oz - par[2]
    best, k, sign = -np.inf, 0, 1.0
    for j in range(3):
        loc = par[6 + j] * px + par[9 + j] * py + par[12 + j] * pz
        if abs(loc) / par[3 + j] > best:
            best, k, sign = abs(loc) / par[3 + j], j, 1.0 if loc >= 0.0 else -1.0
    nx, ny, nz = sign * par[6 + k], sign * par[9 + k], sign * par[12 + k]
    return nx, ny, nz, nx * par[0] + ny * par[1] + nz * par[2] + par[3 + k]


@njit(cache=True, inline="always")
def _box_gap(  # pragma: no cover - compiled
    rot: F64, pos: F64, lnk: int, n: int, box: F64, nx: float, ny: float, nz: float, reach: float
) -> float:
    """Gap along the axis n between a body's enclosing box (box (15,): centre, half extents, axes as the
    columns of a row-major 3×3, link frame) at state n and a shape reaching ``reach`` along n."""
    R = rot[lnk, n]
    low: float = nx * pos[lnk, n, 0] + ny * pos[lnk, n, 1] + nz * pos[lnk, n, 2]
    for i in range(3):  # n·(R c)
        low += (nx * R[0, i] + ny * R[1, i] + nz * R[2, i]) * box[i]
    for k in range(3):  # − Σ_k |n·(R a_k)| e_k
        ax, ay, az = box[6 + k], box[9 + k], box[12 + k]
        wx = R[0, 0] * ax + R[0, 1] * ay + R[0, 2] * az
        wy = R[1, 0] * ax + R[1, 1] * ay + R[1, 2] * az
        wz = R[2, 0] * ax + R[2, 1] * ay + R[2, 2] * az
        low -= abs(nx * wx + ny * wy + nz * wz) * box[3 + k]
    return low - reach


@njit(cache=True, inline="always")
def _hull_gap(  # pragma: no cover - compiled
    rot: F64, pos: F64, lnk: int, n: int, points: F64, p0: int, p1: int, nx: float, ny: float, nz: float, reach: float
) -> float:
    """Gap along the axis n between the convex hull of points[p0:p1] (link frame) at state n and a shape
    reaching ``reach`` along n: ``min_v n·(R v + p) − reach``."""
    R = rot[lnk, n]
    mx = R[0, 0] * nx + R[1, 0] * ny + R[2, 0] * nz  # Rᵀ n
    my = R[0, 1] * nx + R[1, 1] * ny + R[2, 1] * nz
    mz = R[0, 2] * nx + R[1, 2] * ny + R[2, 2] * nz
    low = np.inf
    for i in range(p0, p1):
        v = mx * points[i, 0] + my * points[i, 1] + mz * points[i, 2]
        if v < low:
            low = v
    gap: float = low + nx * pos[lnk, n, 0] + ny * pos[lnk, n, 1] + nz * pos[lnk, n, 2] - reach
    return gap


@njit(cache=True, inline="always")
def _cutoffs(  # pragma: no cover - compiled
    kind: I64, par: F64, pieces: F64, piece_radius: F64, shape_cat: I64, caps: F64, outer: F64
) -> tuple[float, float]:
    """One state's bounding-sphere term of every (body, shape) pair into outer (B, W), and the cutoff of
    each category: the smaller of its cap and the upper bound ``min (sd(o_b) + R_b) + UPPER_SLACK_M``."""
    up0, up1 = np.inf, np.inf
    for b in range(pieces.shape[0]):
        for w in range(kind.shape[0]):
            sd = _sd(kind[w], par[w], pieces[b, 0], pieces[b, 1], pieces[b, 2])
            outer[b, w] = sd - piece_radius[b]
            up = (abs(sd) if kind[w] == BOX else sd) + piece_radius[b] + UPPER_SLACK_M
            if shape_cat[w] == 0:
                up0 = min(up0, up)
            else:
                up1 = min(up1, up)
    return min(caps[0], up0), min(caps[1], up1)


@njit(cache=True, inline="always")
def _covering_bound(  # pragma: no cover - compiled
    kind: int, par: F64, centres: F64, radius: F64, s0: int, s1: int
) -> float:
    """``min_s (sd(c_s) − r_s)`` over the covering spheres s0 … s1 − 1 (placed in centres) of a body."""
    best = np.inf
    for s in range(s0, s1):
        d = _sd(kind, par, centres[s, 0], centres[s, 1], centres[s, 2]) - radius[s]
        if d < best:
            best = d
    return best


@njit(cache=True, inline="always")
def _sort_into(  # pragma: no cover - compiled
    tmp_lb: F64, tmp_key: I64, m: int, lbs: F64, keys: I64, at: int
) -> None:
    """The m pairs (bounds tmp_lb, keys tmp_key) into lbs / keys from ``at`` on, ascending by bound (insertion
    sort, stable: m is a few dozen at most)."""
    for j in range(m):
        v, key, t = tmp_lb[j], tmp_key[j], at + j
        while t > at and lbs[t - 1] > v:
            lbs[t], keys[t] = lbs[t - 1], keys[t - 1]
            t -= 1
        lbs[t], keys[t] = v, key


# complexity: the per-pair filter chain of the hot loop over states × bodies × shapes (bounding sphere, box
# gap, covering spheres, hull gap: each cheaper test before a costlier one) stays in one loop body
@njit(cache=True, nogil=True)
def candidates(  # pragma: no cover - compiled
    rot: F64,
    pos: F64,
    lo: int,
    hi: int,
    sphere_slot: I64,
    sphere_local: F64,
    radius: F64,
    starts: I64,
    body_slot: I64,
    body_local: F64,
    piece_radius: F64,
    boxes: F64,
    points: F64,
    point_start: I64,
    kind: I64,
    par: F64,
    shape_cat: I64,
    caps: F64,
) -> tuple[I64, F64, I64, F64]:
    """Per state and category, the (body, shape) pairs that can attain the category's distance, sorted by
    their lower bound.

    Inputs: link poses, rotations (L, N, 3, 3) and positions (L, N, 3) (:func:`link_poses`), of which states
    lo … hi are used; covering
    spheres (S,) sorted by body (body b's first at starts[b]): their link slot, centre in the link frame
    (S, 3) and radius; bounding spheres (B,): link slot, centre (B, 3), radius; the bodies' hull vertices
    points[point_start[b]:point_start[b + 1]] (link frame); shape kinds (W,), parameters (W, 16),
    categories (W,) in {0, 1}, and a cutoff per category (2,) (+inf: none).

    A pair's lower bound is ``max(min_s (sd(c_s) − r_s), sd(o_b) − R_b)``;
    the covering-sphere term is only computed where the bounding-sphere term is below the cutoff. The cutoff
    of a state's category is the smaller of ``caps`` and an upper bound of the category's distance,
    ``min (sd(o_b) + R_b)`` (for a box ``|sd(o_b)| + R_b``: the mesh-form distance is to its surface) plus
    :data:`UPPER_SLACK_M` — every point of body b lies within R_b of o_b. Pairs whose bound reaches the cutoff
    cannot lower the category's distance below it and are left out. Where the cutoff is a finite cap, a
    pair's bound below it is raised to the hull's separation along one axis (:func:`_separation`; the pair is
    left out if that reaches the cap by :data:`UPPER_SLACK_M`): most segment samples then need no coal query.

    Returns keys (K,) int64 ``b * W + w``, their bounds (K + 1,) ascending within each state and category
    and then +inf,
    offsets (N, 3) (state i's category-c pairs are ``offsets[i, c]:offsets[i, c + 1]``) and the smallest
    bound per state and category (N, 2) (+inf: no pair below the cutoff)."""
    n, s_count = hi - lo, sphere_slot.shape[0]
    b_count, w_count = body_slot.shape[0], kind.shape[0]
    centres = np.empty((s_count, 3))
    pieces = np.empty((b_count, 3))
    keys = np.empty(n * b_count * w_count, dtype=np.int64)
    lbs = np.empty(n * b_count * w_count + 1)
    offsets = np.zeros((n, 3), dtype=np.int64)
    cat_min = np.full((n, 2), np.inf)
    outer = np.empty((b_count, w_count))
    tmp_lb = np.empty(b_count * w_count)
    tmp_key = np.empty(b_count * w_count, dtype=np.int64)
    at = 0
    placed = np.zeros(b_count, dtype=np.bool_)
    for i in range(n):
        _place(rot, pos, lo + i, body_slot, body_local, pieces)
        placed[:] = False  # a body's covering spheres are placed when one of its pairs needs them
        cut0, cut1 = _cutoffs(kind, par, pieces, piece_radius, shape_cat, caps, outer)
        for c in range(2):
            cut = cut0 if c == 0 else cut1
            offsets[i, c] = at
            m = 0
            for b in range(b_count):
                s0 = starts[b]
                s1 = starts[b + 1] if b + 1 < b_count else s_count
                for w in range(w_count):
                    if shape_cat[w] != c or outer[b, w] >= cut:
                        continue
                    nx, ny, nz, reach = _axis(kind[w], par[w], pieces[b, 0], pieces[b, 1], pieces[b, 2])
                    gap = _box_gap(rot, pos, body_slot[b], lo + i, boxes[b], nx, ny, nz, reach)
                    if gap >= cut:
                        continue
                    if not placed[b]:
                        _place_range(rot, pos, lo + i, sphere_slot, sphere_local, s0, s1, centres)
                        placed[b] = True
                    lb = max(_covering_bound(kind[w], par[w], centres, radius, s0, s1), outer[b, w], gap)
                    if lb < cut and cut == caps[c]:
                        p0, p1 = point_start[b], point_start[b + 1]
                        sep = _hull_gap(rot, pos, body_slot[b], lo + i, points, p0, p1, nx, ny, nz, reach)
                        if sep >= cut + UPPER_SLACK_M:
                            continue
                        lb = max(lb, sep)
                    if lb < cut:
                        tmp_lb[m] = lb
                        tmp_key[m] = b * w_count + w
                        m += 1
            _sort_into(tmp_lb, tmp_key, m, lbs, keys, at)
            if m:
                cat_min[i, c] = lbs[at]
            at += m
        offsets[i, 2] = at
    lbs[at] = np.inf
    return keys[:at], lbs[: at + 1], offsets, cat_min


@njit(cache=True, nogil=True)
def on_mesh(  # pragma: no cover - compiled
    points: F64,
    facets: F64,
    start: I64,
    item: I64,
    xw: F64,
    body_slot: I64,
    rot: F64,
    pos: F64,
    tol: float,
    hints: I64,
) -> Bool:
    """Whether each point xw[k] (K, 3) (world frame) on the convex hull of body b = item[k, 0] at state
    item[k, 2] lies on the body's mesh: within ``tol`` of a hull vertex (every hull vertex is a mesh vertex)
    or inside a hull facet that is a mesh triangle. The body's frame is its link's, slot body_slot[b] of the
    link poses rot (L, N, 3, 3), pos (L, N, 3).

    Body b's hull vertices are points[start[b, 0]:start[b + 1, 0]] (body frame) and its mesh-triangle facets
    facets[start[b, 1]:start[b + 1, 1]], rows (normal (3), offset, corner a (3), edges e1 (3), e2 (3),
    gram = (e1·e1, e1·e2, e2·e2), slack) with the facet's plane normal·p = offset. hints (B, W, 2): the vertex
    and facet that matched last for (body, shape item[k, 1]) are tried first (along a path the closest
    feature rarely changes) and updated. Returns (K,) bool."""
    out = np.zeros(xw.shape[0], dtype=np.bool_)
    x = np.empty(3)
    for q in range(xw.shape[0]):
        b, w, n = item[q, 0], item[q, 1], item[q, 2]
        R, p = rot[body_slot[b], n], pos[body_slot[b], n]
        for k in range(3):  # x = Rᵀ (xw − p)
            x[k] = (xw[q, 0] - p[0]) * R[0, k] + (xw[q, 1] - p[1]) * R[1, k] + (xw[q, 2] - p[2]) * R[2, k]
        p0, p1, f0, f1 = start[b, 0], start[b + 1, 0], start[b, 1], start[b + 1, 1]
        v = _near_vertex(points, x, p0, p1, hints[b, w, 0], tol * tol)
        if v >= 0:
            hints[b, w, 0] = v
            out[q] = True
            continue
        f = _in_facet(facets, x, f0, f1, hints[b, w, 1], tol)
        if f >= 0:
            hints[b, w, 1] = f
            out[q] = True
    return out


@njit(cache=True, inline="always")
def _near_vertex(  # pragma: no cover - compiled
    points: F64, x: F64, p0: int, p1: int, hint: int, tol2: float
) -> int:
    """The first of the hull vertices p0 … p1 − 1 (the hint first) within sqrt(tol2) of x, else -1."""
    for k in range(-1, p1 - p0):
        i = hint if k < 0 else p0 + k
        if i < p0 or i >= p1 or (k >= 0 and i == hint):
            continue
        dx, dy, dz = points[i, 0] - x[0], points[i, 1] - x[1], points[i, 2] - x[2]
        if dx * dx + dy * dy + dz * dz <= tol2:
            return i
    return -1


@njit(cache=True, inline="always")
def _in_facet(facets: F64, x: F64, f0: int, f1: int, hint: int, tol: float) -> int:  # pragma: no cover - compiled
    """The first of the mesh-triangle facets f0 … f1 − 1 (the hint first) that x lies in (within ``tol`` of its
    plane, barycentric coordinates within the facet's slack), else -1."""
    for k in range(-1, f1 - f0):
        f = hint if k < 0 else f0 + k
        if f < f0 or f >= f1 or (k >= 0 and f == hint):
            continue
        row = facets[f]
        if abs(row[0] * x[0] + row[1] * x[1] + row[2] * x[2] - row[3]) > tol:
            continue
        wx, wy, wz = x[0] - row[4], x[1] - row[5], x[2] - row[6]
        w1 = wx * row[7] + wy * row[8] + wz * row[9]
        w2 = wx * row[10] + wy * row[11] + wz * row[12]
        d11, d12, d22 = row[13], row[14], row[15]
        det = d11 * d22 - d12 * d12
        u = (d22 * w1 - d12 * w2) / det
        v = (d11 * w2 - d12 * w1) / det
        sl = row[16]
        if u >= -sl and v >= -sl and u + v <= 1.0 + sl:
            return f
    return -1
