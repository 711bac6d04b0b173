"""The data layout of the compiled checker: a compact kinematic chain and everything expressed on it.

The kernel (:mod:`hrieval.collision.kernel`) spends its time on forward kinematics and on moving points
(sphere centres, capsule ends) into the world. Both get cheaper when the model is laid out for it once, at
construction:

* **Only moving links are posed.** Fixed joints are folded into the next moving joint's origin, and every
  sphere, capsule and body centre is expressed in the frame of its nearest moving ancestor (or the root).
  The UR3 with the phone has 11 links; the chain has 7 frames (the root and the six joints).
* **Every joint axis is the local z axis.** Each moving frame k is replaced by frame k · A_k, where A_k is a
  fixed rotation with A_k e_z = axis_k. A revolute joint is then R_k = (R_parent · R0_k) · Rz(q): two
  columns of four products each instead of a general rotation (Rodrigues) and a 3×3 product.
* **Sphere centres are stored in grid units** (scaled by 1/h); each frame's translation is converted to
  grid units once per state, so a centre's cell index is one 3×3 product and a truncation.
* **Spheres are ordered for the early exit**: most states that touch the world are rejected by the first
  few spheres when the spheres most often in contact come first. The order is the greedy one over a fixed
  sample of random states (the sphere that rejects most of the remaining states, repeatedly); it changes
  the speed only, never a result.
* **Capsules are grouped by body**, so a body's capsule ends are computed only when a body pair passes the
  bounding-sphere test, and a capsule only meets the other body's capsules when it reaches that body's
  bounding sphere.
* **Spheres are clustered** (:func:`world_clusters`): a few neighbouring spheres of one frame share a centre
  and a bound, so one grid look-up at the cluster's centre shows that none of them can touch the world (or
  lower the clearance found so far) and their own look-ups are skipped in a state check. The
  bound holds because the grid's values are a distance function sampled at cell centres (1-Lipschitz
  between cells); a perceived field, which is not (it jumps to "far" outside the map), is checked sphere by
  sphere.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hrieval.collision.kernel import PRIM_BOX, PRIM_CAPSULE, PRIM_CYLINDER, PRIM_ROW, PRIM_SPHERE
from hrieval.robot.model import RobotModel
from hrieval.robot.spheres import RobotSpheres
from hrieval.scene.shapes import Box, Capsule, Cylinder, Sphere


def _z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation A with A e_z = axis (unit); the identity for the z axis itself."""
    a = np.asarray(axis, dtype=float)
    if np.allclose(a, (0.0, 0.0, 1.0)):
        return np.eye(3)
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, a)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(a, x), a], axis=1)


@dataclass(frozen=True)
class Chain:
    """The moving frames of a model: compact index 0 is the root, then one frame per moving joint."""

    parent: np.ndarray  # (K,) int64 compact parent (-1 for the root)
    R0: np.ndarray  # (K, 3, 3) fixed rotation from the parent's (canonical) frame to the joint frame
    t0: np.ndarray  # (K, 3) fixed translation of the joint origin in the parent's frame
    joint: np.ndarray  # (K,) int64 index into q (-1 for the root)
    prismatic: np.ndarray  # (K,) bool
    anchor: np.ndarray  # (L,) int64 compact frame each model link is rigidly attached to
    anchor_T_link: np.ndarray  # (L, 4, 4) pose of each model link in its anchor's (canonical) frame

    def to_anchor(self, link: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(M, 3) points given in model-link frames ``link`` (M,), expressed in their anchors' frames."""
        T = self.anchor_T_link[np.asarray(link, dtype=np.int64)]
        anchored: np.ndarray = np.einsum("mij,mj->mi", T[:, :3, :3], points) + T[:, :3, 3]
        return anchored


def compact_chain(model: RobotModel) -> Chain:
    L = len(model.link_names)
    moving = [i for i in range(L) if model.link_joint[i] >= 0]
    compact = {0: 0} | {li: k + 1 for k, li in enumerate(moving)}
    A = {0: np.eye(3)} | {li: _z_to(model.joint_axis[li]) for li in moving}
    anchor = np.zeros(L, dtype=np.int64)
    anchor_T_link = np.tile(np.eye(4), (L, 1, 1))
    K = len(moving) + 1
    parent = np.full(K, -1, dtype=np.int64)
    R0 = np.tile(np.eye(3), (K, 1, 1))
    t0 = np.zeros((K, 3))
    joint = np.full(K, -1, dtype=np.int64)
    prismatic = np.zeros(K, dtype=bool)
    for i in range(1, L):  # parents come before children in the model's link order
        par = int(model.link_parent[i])
        a = int(anchor[par])
        T = anchor_T_link[par] @ model.parent_T_link[i]  # the joint origin of link i, in the anchor frame
        if model.link_joint[i] < 0:
            anchor[i] = a
            anchor_T_link[i] = T
            continue
        k = compact[i]
        parent[k] = a
        R0[k] = T[:3, :3] @ A[i]  # the anchor frame is already canonical; the new frame is made so
        t0[k] = T[:3, 3]
        joint[k] = int(model.link_joint[i])
        prismatic[k] = bool(model.joint_prismatic[i])
        anchor[i] = k
        anchor_T_link[i] = np.eye(4)
        anchor_T_link[i][:3, :3] = A[i].T  # a point p in link i's frame is A_i^T p in the canonical frame
    return Chain(parent, R0, t0, joint, prismatic, anchor, anchor_T_link)


def greedy_order(hit: np.ndarray) -> np.ndarray:
    """Order of the columns of ``hit`` (N states, S spheres; True = in contact) for the earliest rejection."""
    N, S = hit.shape
    left = np.ones(N, dtype=bool)
    order: list[int] = []
    remaining = list(range(S))
    while remaining:
        counts = hit[left][:, remaining].sum(axis=0)
        best = remaining[int(np.argmax(counts))] if counts.size and counts.max() > 0 else remaining[0]
        order.append(best)
        remaining.remove(best)
        left &= ~hit[:, best]
    return np.asarray(order, dtype=np.int64)


@dataclass(frozen=True)
class WorldClusters:
    """Neighbouring world spheres of one frame, for the kernel's cluster test (:func:`world_clusters`)."""

    sphere_cluster: np.ndarray  # (S,) int64 cluster of each sphere (kernel order)
    link: np.ndarray  # (G,) int64 compact frame of each cluster
    center: np.ndarray  # (G, 3) centre in grid units in that frame (as the spheres' centres)
    bound: np.ndarray  # (G,) metres: a sphere's margin >= the grid value at the centre's cell - bound


#: Spheres per cluster at most: small clusters bound tightly, large ones save look-ups (measured: 4).
CLUSTER_SIZE = 4


def _split(points: np.ndarray, idx: np.ndarray, size: int) -> list[np.ndarray]:
    """Halve ``idx`` at the median of its points' widest axis until every part has at most ``size``."""
    if len(idx) <= size:
        return [idx]
    pts = points[idx]
    axis = int(np.argmax(pts.max(axis=0) - pts.min(axis=0)))
    order = idx[np.argsort(pts[:, axis], kind="stable")]
    half = len(order) // 2
    return _split(points, order[:half], size) + _split(points, order[half:], size)


def world_clusters(
    env_link: np.ndarray,
    env_center: np.ndarray,
    env_margin: np.ndarray,
    resolution: float,
    *,
    size: int = CLUSTER_SIZE,
) -> WorldClusters:
    """Clusters of the kernel's world spheres (``env_link`` compact frames, ``env_center`` grid units,
    ``env_margin`` metres: radius + grid error + padding), at most ``size`` per frame's cluster.

    A cluster's ``bound`` is ``max_s(|c_s - c| h + margin_s) + h sqrt(3) + 1e-6``. The grid value at the
    nearest cell of a sphere centre c_s is at least the value at the nearest cell of the cluster centre c
    minus the distance of the two cells (the grid samples a distance function), and those cells lie within
    ``|c_s - c| h + h sqrt(3)`` of each other (each within h sqrt(3)/2 of its point; clamping to the grid
    only brings them closer); the last term covers float32 values and the rounding of posed points. So
    every sphere's margin is at least the centre's value minus ``bound``."""
    S = len(env_link)
    cluster = np.zeros(S, dtype=np.int64)
    links: list[int] = []
    bounds: list[float] = []
    centres: list[np.ndarray] = []
    for link in dict.fromkeys(int(x) for x in env_link):  # frames in order of first appearance
        members = np.flatnonzero(env_link == link)
        for part in _split(env_center, members, size):
            pts = env_center[part]
            c = (pts.min(axis=0) + pts.max(axis=0)) / 2.0
            cluster[part] = len(links)
            links.append(link)
            centres.append(c)
            far = np.linalg.norm(pts - c, axis=1) * resolution + env_margin[part]
            bounds.append(float(far.max()) + resolution * float(np.sqrt(3.0)) + 1e-6)
    return WorldClusters(
        cluster,
        np.asarray(links, dtype=np.int64),
        np.asarray(centres, dtype=np.float64).reshape(-1, 3),
        np.asarray(bounds, dtype=np.float64),
    )


@dataclass(frozen=True)
class SelfLayout:
    """Self-collision data on the chain: capsules grouped by body, body pairs, and capsule pairs per pair."""

    cap_link: np.ndarray  # (C,) compact frame of each capsule
    cap_a: np.ndarray  # (C, 3) end points in that frame, metres
    cap_b: np.ndarray
    cap_r: np.ndarray  # (C,) radii
    cap_bound: np.ndarray  # (C,) radius of each capsule's bounding sphere about its midpoint
    body_link: np.ndarray  # (B,) compact frame of each body
    body_center: np.ndarray  # (B, 3) centre of each body's bounding sphere, in that frame
    body_radius: np.ndarray  # (B,)
    body_cap_start: np.ndarray  # (B+1,) capsules of body b are cap_*[start[b]:start[b+1]]
    pair_body_a: np.ndarray  # (P,)
    pair_body_b: np.ndarray
    pair_start: np.ndarray  # (P+1,) capsule pairs of body pair k are pair_cap_*[start[k]:start[k+1]]
    pair_cap_a: np.ndarray  # (M,) capsule indices (into cap_*)
    pair_cap_b: np.ndarray


def self_layout(chain: Chain, spheres: RobotSpheres) -> SelfLayout:
    sp = spheres
    order = np.argsort(sp.capsule_body, kind="stable")  # capsules grouped by body
    new_index = np.empty(len(order), dtype=np.int64)
    new_index[order] = np.arange(len(order))
    cap_model_link = sp.body_link[sp.capsule_body[order]]
    cap_a = chain.to_anchor(cap_model_link, sp.capsule_a[order]) if len(order) else np.zeros((0, 3))
    cap_b = chain.to_anchor(cap_model_link, sp.capsule_b[order]) if len(order) else np.zeros((0, 3))
    cap_r = sp.capsule_radius[order].astype(np.float64)
    cap_bound = 0.5 * np.linalg.norm(cap_b - cap_a, axis=1) + cap_r
    B = len(sp.bodies)
    counts = np.bincount(sp.capsule_body, minlength=B)
    body_cap_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    body_center = np.zeros((B, 3))
    body_radius = np.zeros(B)
    for b in range(B):
        s, e = body_cap_start[b], body_cap_start[b + 1]
        if s == e:
            continue
        pts = np.vstack([cap_a[s:e], cap_b[s:e]])
        c = (pts.min(axis=0) + pts.max(axis=0)) / 2
        body_center[b] = c
        reach = np.maximum(np.linalg.norm(cap_a[s:e] - c, axis=1), np.linalg.norm(cap_b[s:e] - c, axis=1))
        body_radius[b] = float(np.max(reach + cap_r[s:e]))
    pair_start, pca, pcb = [0], [], []
    for a, b in sp.body_pairs:
        for i in range(body_cap_start[a], body_cap_start[a + 1]):
            for j in range(body_cap_start[b], body_cap_start[b + 1]):
                pca.append(i)
                pcb.append(j)
        pair_start.append(len(pca))
    i64 = np.int64
    pairs = np.asarray(sp.body_pairs, dtype=i64).reshape(-1, 2)
    return SelfLayout(
        chain.anchor[sp.body_link[sp.capsule_body[order]]].astype(i64),
        np.ascontiguousarray(cap_a),
        np.ascontiguousarray(cap_b),
        cap_r,
        cap_bound,
        chain.anchor[sp.body_link].astype(i64),
        body_center,
        body_radius,
        body_cap_start,
        np.ascontiguousarray(pairs[:, 0]),
        np.ascontiguousarray(pairs[:, 1]),
        np.asarray(pair_start, dtype=i64),
        np.asarray(pca, dtype=i64),
        np.asarray(pcb, dtype=i64),
    )


def _chain_links(model: RobotModel, link: int) -> list[int]:
    chain = []
    i = int(link)
    while i >= 0:
        chain.append(i)
        i = int(model.link_parent[i])
    return chain[::-1]  # root ... link


def point_reach(model: RobotModel, link: int, radius_m: float) -> np.ndarray:
    """(dof,) per joint j, a bound of how far any point within ``radius_m`` of ``link``'s origin moves per
    unit of joint j: its distance bound from joint j's axis (revolute, the chain length from the joint's
    origin, with the farthest slide of every prismatic joint in between), 1 (prismatic), or 0 (joint j is not
    on the link's chain).

    A motion Δq then moves such a point by at most ``sum_j |Δq_j| * reach_j``: the point's velocity is a sum
    of one term per joint, each at most |q̇_j| times its distance from that joint's axis.
    """
    out = np.zeros(model.dof)
    chain = _chain_links(model, link)
    for k, li in enumerate(chain):
        j = int(model.link_joint[li])
        if j < 0:
            continue
        if model.joint_prismatic[li]:
            out[j] = 1.0
            continue
        lengths = (
            float(np.linalg.norm(model.parent_T_link[x][:3, 3]))
            + (_slide(model.lower, model.upper, int(model.link_joint[x])) if model.joint_prismatic[x] else 0.0)
            for x in chain[k + 1 :]
        )
        out[j] = sum(lengths) + radius_m
    return out


def _slide(lower: np.ndarray, upper: np.ndarray, j: int) -> float:
    """How far prismatic joint j moves its link from its origin."""
    return max(abs(float(lower[j])), abs(float(upper[j])))


@dataclass(frozen=True)
class MotionBounds:
    """Per joint, how fast the world gap of each sphere and the gap of each self pair can shrink."""

    env_reach: np.ndarray  # (S, dof): a sphere centre moves at most env_reach[s] @ |Δq|
    pair_reach: np.ndarray  # (P, dof): the gap of body pair k's bounding spheres shrinks at most pair_reach[k] @ |Δq|
    cpair_reach: np.ndarray  # (M, dof): the gap of capsule pair m shrinks at most cpair_reach[m] @ |Δq|


#: Samples of the one joint between a point's frame and an axis in :func:`axis_reach`'s exact case.
AXIS_SAMPLES = 2048


def _frames_down(chain: Chain, frame: int) -> list[int]:
    """The compact frames from the root down to ``frame``."""
    path = [int(frame)]
    while chain.parent[path[0]] >= 0:
        path.insert(0, int(chain.parent[path[0]]))
    return path


def _travel(chain: Chain, lower: np.ndarray, upper: np.ndarray, f: int) -> float:
    """How far prismatic frame f slides from its origin (0 for a revolute one)."""
    return _slide(lower, upper, int(chain.joint[f])) if chain.prismatic[f] else 0.0


def _origin_reach(chain: Chain, lower: np.ndarray, upper: np.ndarray, path: list[int], p: np.ndarray) -> np.ndarray:
    """(M,) a bound of |p| in frame path[0] over every value of the joints of path[1:], for points p (M, 3) given
    in path[-1].

    Exact for the last joint (a revolute joint carries p on a circle about its axis; the farthest point of a
    circle from the origin is closed-form; a prismatic one is farthest at an end of its range); the frames
    above it add their origins' distances (triangle inequality)."""
    if len(path) == 1:
        out: np.ndarray = np.linalg.norm(p, axis=1)
        return out
    a = path[-1]
    n = chain.R0[a][:, 2]
    if chain.prismatic[a]:
        j = int(chain.joint[a])
        side = chain.t0[a] + p[:, :2] @ chain.R0[a][:, :2].T
        lo_end, hi_end = (np.linalg.norm(side + np.outer(p[:, 2] + d, n), axis=1) for d in (lower[j], upper[j]))
        r: np.ndarray = np.maximum(lo_end, hi_end)
    else:
        c = chain.t0[a] + np.outer(p[:, 2], n)
        c_par = c @ n
        r = np.hypot(c_par, np.linalg.norm(c - np.outer(c_par, n), axis=1) + np.hypot(p[:, 0], p[:, 1]))
    for f in path[1:-1]:
        r = r + (float(np.linalg.norm(chain.t0[f])) + _travel(chain, lower, upper, f))
    return r


_ANGLES = np.linspace(0.0, 2.0 * np.pi, AXIS_SAMPLES, endpoint=False)
_COS, _SIN = np.cos(_ANGLES), np.sin(_ANGLES)


def point_axis_reach(chain: Chain, lower: np.ndarray, upper: np.ndarray, frame: int, points: np.ndarray) -> np.ndarray:
    """(M, dof): :func:`axis_reach` of each of ``points`` (M, 3) alone."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.zeros((len(pts), len(lower)))
    path = _frames_down(chain, frame)
    radial = np.hypot(pts[:, 0], pts[:, 1])
    for i, k in enumerate(path):
        j = int(chain.joint[k])
        if j < 0:
            continue
        if chain.prismatic[k]:
            out[:, j] = 1.0
            continue
        rest = path[i + 1 :]
        if not rest:
            out[:, j] = radial
            continue
        c1 = rest[0]
        d = float(np.hypot(chain.t0[c1][0], chain.t0[c1][1])) + _travel(chain, lower, upper, c1)
        bound = d + _origin_reach(chain, lower, upper, rest, pts)
        if len(rest) == 1 and not chain.prismatic[c1]:
            # the point turned by the joint between, in frame k: t0 + R0 (c px - s py, s px + c py, pz), x and y
            u = _COS[None, :] * pts[:, :1] - _SIN[None, :] * pts[:, 1:2]  # (M, samples)
            v = _SIN[None, :] * pts[:, :1] + _COS[None, :] * pts[:, 1:2]
            R0, t0 = chain.R0[c1], chain.t0[c1]
            x = t0[0] + R0[0, 0] * u + R0[0, 1] * v + R0[0, 2] * pts[:, 2:3]
            y = t0[1] + R0[1, 0] * u + R0[1, 1] * v + R0[1, 2] * pts[:, 2:3]
            sampled = np.hypot(x, y).max(axis=1) + radial * np.pi / AXIS_SAMPLES
            bound = np.minimum(bound, sampled)
        out[:, j] = bound
    return out


def axis_reach(chain: Chain, lower: np.ndarray, upper: np.ndarray, frame: int, points: np.ndarray) -> np.ndarray:
    """(dof,) per joint j, a bound of the distance from joint j's axis of every point of ``points`` (M, 3),
    given in compact ``frame``, over every value of the joints between j and the frame (1 for a prismatic
    joint, 0 for a joint not on the frame's chain): how far those points move per unit of joint j.

    Tighter than :func:`point_reach` (the chain length from the joint's origin plus the point's radius), which
    counts the distance from the joint's origin rather than from its axis and adds every link's offset:

    - the frame's own joint: the distance from its axis, exact (the joint turns the point about it);
    - one joint in between: the circle that joint carries the point on, sampled at ``AXIS_SAMPLES`` angles
      plus the largest error of the sampling (the circle's radius times half a sample's angle);
    - more: the distance of the next frame's origin from the axis plus the points' distance from that origin
      (:func:`_origin_reach`).

    A motion Δq then moves each point by at most ``sum_j |Δq_j| * reach_j``: the point's velocity is a sum of
    one term per joint, each |q̇_j| times its distance from that joint's axis.
    """
    out: np.ndarray = point_axis_reach(chain, lower, upper, frame, points).max(axis=0)
    return out


def _frame_joints(chain: Chain, frame: int, dof: int) -> np.ndarray:
    """(dof,) bool: the joints on ``frame``'s chain."""
    out = np.zeros(dof, dtype=bool)
    for f in _frames_down(chain, frame):
        if chain.joint[f] >= 0:
            out[int(chain.joint[f])] = True
    return out


def motion_bounds(
    chain: Chain, model: RobotModel, layout: SelfLayout, env_link: np.ndarray, env_center: np.ndarray
) -> MotionBounds:
    """Bounds for the certified motion check (:func:`axis_reach`); ``env_link``/``env_center``: the kernel's
    spheres (compact frames, centres in those frames in metres), in the kernel's order.

    A self pair's gap changes only by the joints that move one body and not the other (the joints they share
    move both rigidly), so its rate is the sum of each side's reach over the joints of its own branch: of the
    bodies' bounding-sphere centres for a body pair (the spheres move rigidly with them), of the two
    capsules' end points for a capsule pair (a capsule's axis points lie between its ends, and the distance
    from an axis is convex).
    """
    dof = model.dof

    def rows(frames: np.ndarray, points: np.ndarray) -> np.ndarray:  # point_axis_reach, one call per frame
        out = np.zeros((len(frames), dof))
        for f in np.unique(frames):
            sel = np.flatnonzero(frames == f)
            out[sel] = point_axis_reach(chain, model.lower, model.upper, int(f), points[sel])
        return out

    env = rows(env_link, env_center)
    cap = np.zeros((len(layout.cap_link), dof))
    used = np.unique(np.concatenate([layout.pair_cap_a, layout.pair_cap_b]))
    ends = rows(np.tile(layout.cap_link[used], 2), np.vstack([layout.cap_a[used], layout.cap_b[used]]))
    cap[used] = np.maximum(ends[: len(used)], ends[len(used) :])
    centre = np.zeros((len(layout.body_link), dof))
    bodies = np.unique(np.concatenate([layout.pair_body_a, layout.pair_body_b]))
    centre[bodies] = rows(layout.body_link[bodies], layout.body_center[bodies])
    P, M = len(layout.pair_body_a), len(layout.pair_cap_a)
    pair, cpair = np.zeros((P, dof)), np.zeros((M, dof))
    for k in range(P):
        a, b = int(layout.pair_body_a[k]), int(layout.pair_body_b[k])
        on_a = _frame_joints(chain, int(layout.body_link[a]), dof)
        on_b = _frame_joints(chain, int(layout.body_link[b]), dof)
        own_a, own_b = on_a & ~on_b, on_b & ~on_a
        pair[k] = centre[a] * own_a + centre[b] * own_b
        for m in range(int(layout.pair_start[k]), int(layout.pair_start[k + 1])):
            cpair[m] = cap[layout.pair_cap_a[m]] * own_a + cap[layout.pair_cap_b[m]] * own_b
    return MotionBounds(np.ascontiguousarray(env), np.ascontiguousarray(pair), np.ascontiguousarray(cpair))


def primitive_table(shapes: tuple[Any, ...]) -> tuple[np.ndarray, np.ndarray] | None:
    """(kinds (O,) int64, rows (O, PRIM_ROW) float64) of a world's analytic obstacles for the kernel's exact
    world distance (:func:`hrieval.collision.kernel.exact_world_distance`); None when the world is empty or
    has a shape without a closed-form distance (a mesh)."""
    if not shapes:
        return None
    kinds, rows = [], []
    dims: tuple[float, ...]
    for s in shapes:
        row = np.zeros(PRIM_ROW)
        if isinstance(s, Box):
            kind, centre, rot, dims = PRIM_BOX, s.center, s.rotation, tuple(map(float, s.half_extents))
        elif isinstance(s, Cylinder):
            kind, centre, rot, dims = PRIM_CYLINDER, s.center, s.rotation, (s.radius, s.height / 2.0)
        elif isinstance(s, Sphere):
            kind, centre, rot, dims = PRIM_SPHERE, s.center, np.eye(3), (s.radius,)
        elif isinstance(s, Capsule):
            kind, centre, rot, dims = PRIM_CAPSULE, s.a, np.eye(3), (*map(float, s.b), s.radius)
        else:
            return None
        row[:3] = np.asarray(centre, dtype=float)
        row[3:12] = np.asarray(rot, dtype=float).reshape(9)
        row[12 : 12 + len(dims)] = np.asarray(dims, dtype=float)
        kinds.append(kind)
        rows.append(row)
    return np.array(kinds, dtype=np.int64), np.array(rows)
