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
   (``env_counts``) is the clearance lower bound;
4. self: per body pair a bounding-sphere broad phase (each body's centre posed once per state), then, for
   the two bodies of a pair that passes, their capsule ends (posed once per state, when first needed), a
   bounding-sphere test per capsule pair and the exact segment–segment distance (Ericson 2005, §5.1.9),
   stopping at the first overlap.

States stop at the first failing stage (a state in collision with the world is not tested for
self-collision; its clearance is 0 either way).

Argument order of every entry point after its own leading arguments (``CollisionChecker`` builds it)::

    lower, upper, parent, R0, t0, joint, prismatic,
    env_link, env_center, env_margin, env_counts, grid, origin, inv_res, shape,
    cap_link, cap_a, cap_b, cap_r, cap_bound, body_link, body_center, body_radius, body_cap_start,
    pair_body_a, pair_body_b, pair_start, pair_cap_a, pair_cap_b
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Position of ``grid`` in the argument tuple (``CollisionChecker.set_dynamic_field`` replaces it).
GRID_ARG = 11


@njit(cache=True, fastmath=False, nogil=True)
def _fk(q, parent, R0, t0, joint, prismatic, origin, inv_res, R, p, pg):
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
def _world_point(R, p, link, c, out):
    for i in range(3):
        out[i] = p[link, i] + R[link, i, 0] * c[0] + R[link, i, 1] * c[1] + R[link, i, 2] * c[2]


@njit(cache=True, inline="always")
def _sphere_value(R, pg, link, c, grid, nx, ny, nz):
    """Grid value at the nearest cell centre of a sphere centre c (grid units, in frame ``link``)."""
    ix = int(pg[link, 0] + R[link, 0, 0] * c[0] + R[link, 0, 1] * c[1] + R[link, 0, 2] * c[2])
    iy = int(pg[link, 1] + R[link, 1, 0] * c[0] + R[link, 1, 1] * c[1] + R[link, 1, 2] * c[2])
    iz = int(pg[link, 2] + R[link, 2, 0] * c[0] + R[link, 2, 1] * c[1] + R[link, 2, 2] * c[2])
    ix = min(max(ix, 0), nx - 1)
    iy = min(max(iy, 0), ny - 1)
    iz = min(max(iz, 0), nz - 1)
    return grid[(ix * ny + iy) * nz + iz]


@njit(cache=True, nogil=True)
def _segment_distance2(p1, q1, p2, q2) -> float:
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
    return dx * dx + dy * dy + dz * dz


@njit(cache=True, nogil=True)
def check_states(
    Q, lower, upper,
    parent, R0, t0, joint, prismatic,
    env_link, env_center, env_margin, env_counts,
    grid, origin, inv_res, shape,
    cap_link, cap_a, cap_b, cap_r, cap_bound,
    body_link, body_center, body_radius, body_cap_start,
    pair_body_a, pair_body_b, pair_start, pair_cap_a, pair_cap_b,
    valid, clearance,
):  # fmt: skip
    """Fill valid (N,) and clearance (N,) for joint states Q (N, dof). Arrays as built by CollisionChecker."""
    N, dof = Q.shape
    K = parent.shape[0]
    R = np.empty((K, 3, 3))
    p = np.empty((K, 3))
    pg = np.empty((K, 3))
    nx, ny, nz = shape[0], shape[1], shape[2]
    C = cap_link.shape[0]
    B = body_link.shape[0]
    ends_a = np.empty((C, 3))
    ends_b = np.empty((C, 3))
    mids = np.empty((C, 3))
    bc = np.empty((B, 3))
    posed = np.full(B, -1, dtype=np.int64)  # the state whose capsule ends of body b are in ends_a/b
    for n in range(N):
        valid[n] = False
        clearance[n] = 0.0
        inside = True
        for j in range(dof):
            if Q[n, j] < lower[j] or Q[n, j] > upper[j]:
                inside = False
                break
        if not inside:
            continue
        _fk(Q[n], parent, R0, t0, joint, prismatic, origin, inv_res, R, p, pg)
        dmin = np.inf  # over all world spheres: validity
        cmin = np.inf  # over the spheres that count for clearance
        for s in range(env_link.shape[0]):
            d = _sphere_value(R, pg, env_link[s], env_center[s], grid, nx, ny, nz) - env_margin[s]
            if env_counts[s] and d < cmin:
                cmin = d
            if d < dmin:
                dmin = d
                if dmin <= 0.0:
                    break
        if dmin <= 0.0:
            continue
        if pair_body_a.shape[0] > 0:
            # Self: inline here and in check_motion (a call per state with these ~20 arrays costs more
            # than the test). Body centres first; a body's capsule ends only once a pair of it needs them.
            for b in range(B):
                _world_point(R, p, body_link[b], body_center[b], bc[b])
            hit = False
            for k in range(pair_body_a.shape[0]):
                ba, bb = pair_body_a[k], pair_body_b[k]
                dx, dy, dz = bc[ba, 0] - bc[bb, 0], bc[ba, 1] - bc[bb, 1], bc[ba, 2] - bc[bb, 2]
                rr = body_radius[ba] + body_radius[bb]
                if dx * dx + dy * dy + dz * dz >= rr * rr:
                    continue
                for b in (ba, bb):
                    if posed[b] != n:
                        posed[b] = n
                        for ci in range(body_cap_start[b], body_cap_start[b + 1]):
                            _world_point(R, p, cap_link[ci], cap_a[ci], ends_a[ci])
                            _world_point(R, p, cap_link[ci], cap_b[ci], ends_b[ci])
                            for i in range(3):
                                mids[ci, i] = 0.5 * (ends_a[ci, i] + ends_b[ci, i])
                for m in range(pair_start[k], pair_start[k + 1]):
                    ca, cb = pair_cap_a[m], pair_cap_b[m]
                    dx = mids[ca, 0] - mids[cb, 0]
                    dy = mids[ca, 1] - mids[cb, 1]
                    dz = mids[ca, 2] - mids[cb, 2]
                    rb = cap_bound[ca] + cap_bound[cb]
                    if dx * dx + dy * dy + dz * dz >= rb * rb:
                        continue
                    rs = cap_r[ca] + cap_r[cb]
                    if _segment_distance2(ends_a[ca], ends_b[ca], ends_a[cb], ends_b[cb]) < rs * rs:
                        hit = True
                        break
                if hit:
                    break
            if hit:
                continue
        valid[n] = True
        clearance[n] = cmin


@njit(cache=True, nogil=True)
def check_motion(
    qa, qb, reach, min_margin, max_step,
    lower, upper,
    parent, R0, t0, joint, prismatic,
    env_link, env_center, env_margin, env_counts,
    grid, origin, inv_res, shape,
    cap_link, cap_a, cap_b, cap_r, cap_bound,
    body_link, body_center, body_radius, body_cap_start,
    pair_body_a, pair_body_b, pair_start, pair_cap_a, pair_cap_b,
):  # fmt: skip
    """Certified check of the straight joint motion qa -> qb (conservative advancement); returns (ok, states).

    A joint step dq moves every point of the robot by at most ``sum_j |dq_j| * reach[j]`` (reach[j] bounds
    the distance of anything joint j moves from joint j's origin). From a state whose world margin is c_w,
    the motion is therefore free of the world for a further ``c_w / L`` of the segment
    (L = sum_j |qb_j - qa_j| * reach[j]). World margins below ``min_margin`` count as contact, which bounds
    the number of steps. Self-collision is checked at every visited state; ``max_step`` caps a step (a
    fraction of the segment) so the states are never sparser than the discrete check's.

    The world margin of a state is a lower bound of the true gap (the spheres contain the links; the grid
    term is a lower bound of a centre's distance).
    """
    dof = qa.shape[0]
    L = 0.0
    for j in range(dof):
        L += abs(qb[j] - qa[j]) * reach[j]
    K = parent.shape[0]
    R = np.empty((K, 3, 3))
    p = np.empty((K, 3))
    pg = np.empty((K, 3))
    nx, ny, nz = shape[0], shape[1], shape[2]
    C = cap_link.shape[0]
    B = body_link.shape[0]
    ends_a = np.empty((C, 3))
    ends_b = np.empty((C, 3))
    mids = np.empty((C, 3))
    bc = np.empty((B, 3))
    posed = np.full(B, -1, dtype=np.int64)  # the state whose capsule ends of body b are in ends_a/b
    q = np.empty(dof)
    t = 0.0
    states = 0
    while True:
        for j in range(dof):
            q[j] = qa[j] + (qb[j] - qa[j]) * t
        for j in range(dof):
            if q[j] < lower[j] or q[j] > upper[j]:
                return False, states + 1
        _fk(q, parent, R0, t0, joint, prismatic, origin, inv_res, R, p, pg)
        cw = np.inf  # world margin over all spheres
        for s in range(env_link.shape[0]):
            d = _sphere_value(R, pg, env_link[s], env_center[s], grid, nx, ny, nz) - env_margin[s]
            if d < cw:
                cw = d
                if cw <= min_margin:
                    break
        states += 1
        if cw <= min_margin:
            return False, states
        if pair_body_a.shape[0] > 0:
            # Self: inline here and in check_motion (a call per state with these ~20 arrays costs more
            # than the test). Body centres first; a body's capsule ends only once a pair of it needs them.
            for b in range(B):
                _world_point(R, p, body_link[b], body_center[b], bc[b])
            hit = False
            for k in range(pair_body_a.shape[0]):
                ba, bb = pair_body_a[k], pair_body_b[k]
                dx, dy, dz = bc[ba, 0] - bc[bb, 0], bc[ba, 1] - bc[bb, 1], bc[ba, 2] - bc[bb, 2]
                rr = body_radius[ba] + body_radius[bb]
                if dx * dx + dy * dy + dz * dz >= rr * rr:
                    continue
                for b in (ba, bb):
                    if posed[b] != states:
                        posed[b] = states
                        for ci in range(body_cap_start[b], body_cap_start[b + 1]):
                            _world_point(R, p, cap_link[ci], cap_a[ci], ends_a[ci])
                            _world_point(R, p, cap_link[ci], cap_b[ci], ends_b[ci])
                            for i in range(3):
                                mids[ci, i] = 0.5 * (ends_a[ci, i] + ends_b[ci, i])
                for m in range(pair_start[k], pair_start[k + 1]):
                    ca, cb = pair_cap_a[m], pair_cap_b[m]
                    dx = mids[ca, 0] - mids[cb, 0]
                    dy = mids[ca, 1] - mids[cb, 1]
                    dz = mids[ca, 2] - mids[cb, 2]
                    rb = cap_bound[ca] + cap_bound[cb]
                    if dx * dx + dy * dy + dz * dz >= rb * rb:
                        continue
                    rs = cap_r[ca] + cap_r[cb]
                    if _segment_distance2(ends_a[ca], ends_b[ca], ends_a[cb], ends_b[cb]) < rs * rs:
                        hit = True
                        break
                if hit:
                    break
            if hit:
                return False, states
        if t >= 1.0:
            return True, states
        step = max_step if L <= 0.0 else min(max_step, cw / L)
        t = min(1.0, t + step)
