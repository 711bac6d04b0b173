"""The compiled batched check: one call, N states -> valid (N,) and clearance (N,).

The same model as the NumPy reference in :mod:`hrieval.collision.checker` (that code path is kept and the
tests compare the two), compiled with numba so the per-call cost of the small batches that planners send
(one motion = 10–50 states) is microseconds instead of hundreds of NumPy operations:

1. joint limits;
2. forward kinematics of the kinematic tree (generic: any URDF's revolute/prismatic/fixed joints);
3. world: for every sphere, the signed distance grid at the nearest cell centre minus (radius + grid error
   bound + padding); a minimum <= 0 is a collision; the minimum over the spheres that count for clearance
   (``env_counts``) is the clearance lower bound;
4. self: the capsules' world end points once per state; per body pair a bounding-sphere broad phase, then
   per capsule pair a bounding-sphere test and the exact segment–segment distance (Ericson 2005,
   §5.1.9), stopping at the first overlap.

States stop at the first failing stage (a state in collision with the world is not tested for
self-collision; its clearance is 0 either way).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False, nogil=True)
def _fk(q, parent, R0, t0, joint, axis, prismatic, R, p):
    """Poses of all links for one state q (dof,) into R (L, 3, 3), p (L, 3); link 0 is the root."""
    L = parent.shape[0]
    for i in range(3):
        for j in range(3):
            R[0, i, j] = 1.0 if i == j else 0.0
        p[0, i] = 0.0
    for k in range(1, L):
        par = parent[k]
        # origin: R_k = R_par @ R0_k ; p_k = p_par + R_par @ t0_k
        for i in range(3):
            acc = p[par, i]
            for m in range(3):
                acc += R[par, i, m] * t0[k, m]
            p[k, i] = acc
            for j in range(3):
                acc = 0.0
                for m in range(3):
                    acc += R[par, i, m] * R0[k, m, j]
                R[k, i, j] = acc
        jn = joint[k]
        if jn < 0:
            continue
        ax, ay, az = axis[k, 0], axis[k, 1], axis[k, 2]
        if prismatic[k]:
            d = q[jn]
            for i in range(3):
                p[k, i] += (R[k, i, 0] * ax + R[k, i, 1] * ay + R[k, i, 2] * az) * d
            continue
        c = np.cos(q[jn])
        s = np.sin(q[jn])
        v = 1.0 - c
        # Rodrigues: Rot = c I + s [a]x + v a a^T
        r00 = c + v * ax * ax
        r01 = v * ax * ay - s * az
        r02 = v * ax * az + s * ay
        r10 = v * ay * ax + s * az
        r11 = c + v * ay * ay
        r12 = v * ay * az - s * ax
        r20 = v * az * ax - s * ay
        r21 = v * az * ay + s * ax
        r22 = c + v * az * az
        for i in range(3):
            a0, a1, a2 = R[k, i, 0], R[k, i, 1], R[k, i, 2]
            R[k, i, 0] = a0 * r00 + a1 * r10 + a2 * r20
            R[k, i, 1] = a0 * r01 + a1 * r11 + a2 * r21
            R[k, i, 2] = a0 * r02 + a1 * r12 + a2 * r22


@njit(cache=True, inline="always")
def _world_point(R, p, link, c, out):
    for i in range(3):
        out[i] = p[link, i] + R[link, i, 0] * c[0] + R[link, i, 1] * c[1] + R[link, i, 2] * c[2]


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
    parent, R0, t0, joint, axis, prismatic,
    env_link, env_center, env_margin, env_counts,
    grid, origin, inv_res, shape,
    cap_link, cap_a, cap_b, cap_r,
    body_link, body_center, body_radius,
    pair_body_a, pair_body_b, pair_start, pair_cap_a, pair_cap_b,
    valid, clearance,
):  # fmt: skip
    """Fill valid (N,) and clearance (N,) for joint states Q (N, dof). Arrays as built by CollisionChecker."""
    N, dof = Q.shape
    L = parent.shape[0]
    R = np.empty((L, 3, 3))
    p = np.empty((L, 3))
    w = np.empty(3)
    wa = np.empty(3)
    wb = np.empty(3)
    nx, ny, nz = shape[0], shape[1], shape[2]
    C = cap_link.shape[0]
    ends_a = np.empty((C, 3))
    ends_b = np.empty((C, 3))
    mids = np.empty((C, 3))
    cap_bound = np.empty(C)  # bounding sphere of each capsule: half its length + its radius
    for ci in range(C):
        hx, hy, hz = cap_b[ci, 0] - cap_a[ci, 0], cap_b[ci, 1] - cap_a[ci, 1], cap_b[ci, 2] - cap_a[ci, 2]
        cap_bound[ci] = 0.5 * np.sqrt(hx * hx + hy * hy + hz * hz) + cap_r[ci]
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
        _fk(Q[n], parent, R0, t0, joint, axis, prismatic, R, p)
        dmin = np.inf  # over all world spheres: validity
        cmin = np.inf  # over the spheres that count for clearance
        for s in range(env_link.shape[0]):
            _world_point(R, p, env_link[s], env_center[s], w)
            ix = int((w[0] - origin[0]) * inv_res + 0.5)
            iy = int((w[1] - origin[1]) * inv_res + 0.5)
            iz = int((w[2] - origin[2]) * inv_res + 0.5)
            ix = min(max(ix, 0), nx - 1)
            iy = min(max(iy, 0), ny - 1)
            iz = min(max(iz, 0), nz - 1)
            d = grid[(ix * ny + iy) * nz + iz] - env_margin[s]
            if env_counts[s] and d < cmin:
                cmin = d
            if d < dmin:
                dmin = d
                if dmin <= 0.0:
                    break
        if dmin <= 0.0:
            continue
        hit = False
        if pair_body_a.shape[0] > 0:
            for ci in range(C):
                _world_point(R, p, cap_link[ci], cap_a[ci], ends_a[ci])
                _world_point(R, p, cap_link[ci], cap_b[ci], ends_b[ci])
                for i in range(3):
                    mids[ci, i] = 0.5 * (ends_a[ci, i] + ends_b[ci, i])
        for k in range(pair_body_a.shape[0]):
            ba, bb = pair_body_a[k], pair_body_b[k]
            _world_point(R, p, body_link[ba], body_center[ba], wa)
            _world_point(R, p, body_link[bb], body_center[bb], wb)
            dx, dy, dz = wa[0] - wb[0], wa[1] - wb[1], wa[2] - wb[2]
            rr = body_radius[ba] + body_radius[bb]
            if dx * dx + dy * dy + dz * dz >= rr * rr:
                continue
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
def _state_margins(
    q, lower, upper,
    parent, R0, t0, joint, axis, prismatic,
    env_link, env_center, env_margin,
    grid, origin, inv_res, shape,
    cap_link, cap_a, cap_b, cap_r,
    body_link, body_center, body_radius,
    pair_body_a, pair_body_b, pair_start, pair_cap_a, pair_cap_b,
    R, p, ends_a, ends_b,
):  # fmt: skip
    """(world margin over all spheres, self margin over tested pairs) of one state; <= 0 means invalid.

    Both are lower bounds of the true gaps (spheres contain the links; the grid term is a lower bound; capsule
    pairs are exact segment distances minus radii; far body pairs contribute their bounding-sphere gap).
    """
    dof = q.shape[0]
    for j in range(dof):
        if q[j] < lower[j] or q[j] > upper[j]:
            return -1.0, -1.0
    _fk(q, parent, R0, t0, joint, axis, prismatic, R, p)
    nx, ny, nz = shape[0], shape[1], shape[2]
    w = np.empty(3)
    dmin = np.inf
    for s in range(env_link.shape[0]):
        _world_point(R, p, env_link[s], env_center[s], w)
        ix = min(max(int((w[0] - origin[0]) * inv_res + 0.5), 0), nx - 1)
        iy = min(max(int((w[1] - origin[1]) * inv_res + 0.5), 0), ny - 1)
        iz = min(max(int((w[2] - origin[2]) * inv_res + 0.5), 0), nz - 1)
        d = grid[(ix * ny + iy) * nz + iz] - env_margin[s]
        if d < dmin:
            dmin = d
            if dmin <= 0.0:
                return dmin, 0.0
    for ci in range(cap_link.shape[0]):
        _world_point(R, p, cap_link[ci], cap_a[ci], ends_a[ci])
        _world_point(R, p, cap_link[ci], cap_b[ci], ends_b[ci])
    smin = np.inf
    wa = np.empty(3)
    wb = np.empty(3)
    for k in range(pair_body_a.shape[0]):
        ba, bb = pair_body_a[k], pair_body_b[k]
        _world_point(R, p, body_link[ba], body_center[ba], wa)
        _world_point(R, p, body_link[bb], body_center[bb], wb)
        dx, dy, dz = wa[0] - wb[0], wa[1] - wb[1], wa[2] - wb[2]
        gap = np.sqrt(dx * dx + dy * dy + dz * dz) - body_radius[ba] - body_radius[bb]
        if gap >= smin:
            continue
        if gap > 0.0:
            smin = gap  # the bodies' bounding spheres are apart: their gap bounds the capsule gaps from below
            continue
        for m in range(pair_start[k], pair_start[k + 1]):
            ca, cb = pair_cap_a[m], pair_cap_b[m]
            g = np.sqrt(_segment_distance2(ends_a[ca], ends_b[ca], ends_a[cb], ends_b[cb])) - cap_r[ca] - cap_r[cb]
            if g < smin:
                smin = g
                if smin <= 0.0:
                    return dmin, smin
    return dmin, smin


@njit(cache=True, nogil=True)
def check_motion(
    qa, qb, reach, min_margin, max_step,
    lower, upper,
    parent, R0, t0, joint, axis, prismatic,
    env_link, env_center, env_margin, env_counts,
    grid, origin, inv_res, shape,
    cap_link, cap_a, cap_b, cap_r,
    body_link, body_center, body_radius,
    pair_body_a, pair_body_b, pair_start, pair_cap_a, pair_cap_b,
):  # fmt: skip
    """Certified check of the straight joint motion qa -> qb (conservative advancement); returns (ok, states).

    A joint step dq moves every point of the robot by at most ``sum_j |dq_j| * reach[j]`` (reach[j] bounds
    the distance of anything joint j moves from joint j's origin). From a state whose world margin is c_w,
    the motion is therefore free of the world for a further ``c_w / L`` of the segment
    (L = sum_j |qb_j - qa_j| * reach[j]). World margins below ``min_margin`` count as contact, which bounds
    the number of steps. Self-collision is checked at every visited state; ``max_step`` caps a step (a
    fraction of the segment) so the states are never sparser than the discrete check's.
    """
    dof = qa.shape[0]
    L = 0.0
    for j in range(dof):
        L += abs(qb[j] - qa[j]) * reach[j]
    Lk = parent.shape[0]
    R = np.empty((Lk, 3, 3))
    p = np.empty((Lk, 3))
    C = cap_link.shape[0]
    ends_a = np.empty((C, 3))
    ends_b = np.empty((C, 3))
    q = np.empty(dof)
    t = 0.0
    states = 0
    while True:
        for j in range(dof):
            q[j] = qa[j] + (qb[j] - qa[j]) * t
        cw, cs = _state_margins(
            q,
            lower,
            upper,
            parent,
            R0,
            t0,
            joint,
            axis,
            prismatic,
            env_link,
            env_center,
            env_margin,
            grid,
            origin,
            inv_res,
            shape,
            cap_link,
            cap_a,
            cap_b,
            cap_r,
            body_link,
            body_center,
            body_radius,
            pair_body_a,
            pair_body_b,
            pair_start,
            pair_cap_a,
            pair_cap_b,
            R,
            p,
            ends_a,
            ends_b,
        )
        states += 1
        if cw <= min_margin or cs <= 0.0:
            return False, states
        c = cw
        if t >= 1.0:
            return True, states
        step = max_step if L <= 0.0 else min(max_step, c / L)
        t = min(1.0, t + step)
