"""Tables of where a near self pair is free: the meshes' exact distance over the joints that move them.

A robot's fitted capsules are conservative but too loose for the few body pairs that sit a centimetre apart
by design (a UR5's ``base_link``/``upper_arm_link`` and ``forearm_link``/``wrist_2_link``, a Panda's
``panda_link5``/``panda_link7``: the capsules call every state self-colliding, docs/robots.md). When the
bodies of such a pair are moved against each other by one or two joints only, their distance is a function
of those joints alone, and can be tabulated once per robot:

- the joints' ranges are cut into cells of about ``step`` (a revolute joint with a range of 2 pi or more is
  periodic and covers [0, 2 pi) once);
- at each cell centre, coal gives the exact distance d of the two bodies' collision meshes;
- within a cell a body's point moves against the other body by at most ``sum_j reach_j * step_j / 2``, with
  ``reach_j`` the point's distance bound from joint j's axis (:func:`hrieval.collision.layout.point_reach`,
  over the mesh's farthest vertex), so the cell is **free** when ``d > that + margin``: the meshes are apart
  at every configuration in it (a cell that is not free counts as a self-collision).

The checker then decides such a pair by one look-up per state and, in a certified motion, by walking the
motion's cells along the two joints (every cell the straight motion crosses must be free). Tables are
cached under ``$HRIEVAL_CACHE/pair_tables``, keyed by the meshes, the chain and the parameters.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Collection
from dataclasses import replace
from pathlib import Path

import numpy as np

from hrieval.collision.clearance_geometry import bvh_mesh
from hrieval.collision.exact import _coal, _transform
from hrieval.collision.layout import point_reach
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.meshes import geometry_arrays
from hrieval.robot.model import RobotModel, cache_dir
from hrieval.robot.spheres import PairTable, RobotSpheres

TABLES_VERSION = 2
#: Cell edge (rad) of the tables: a UR5 wrist pair's 1.4 cm gap survives the ~4 mm a cell of 0.05 rad allows.
STEP_RAD = 0.05
#: Distance the meshes must keep beyond the cell's motion bound (the certified check's contact margin).
MARGIN_M = 0.002


def _joints(model: RobotModel, link: int) -> list[int]:
    out = []
    i = int(link)
    while i >= 0:
        if model.link_joint[i] >= 0:
            out.append(int(model.link_joint[i]))
        i = int(model.link_parent[i])
    return out


def near_pairs(model: RobotModel, spheres: RobotSpheres, *, joints: int = 2) -> list[tuple[int, int, list[int]]]:
    """(body a, body b, the joints that move one against the other) of the self pairs of ``spheres`` whose
    bodies are links with collision meshes moved against each other by at most ``joints`` joints."""
    out = []
    attached = {a.name for a in spheres.attached}
    for a, b in np.asarray(spheres.body_pairs).reshape(-1, 2):
        if spheres.bodies[a] in attached or spheres.bodies[b] in attached:
            continue
        ja = set(_joints(model, int(spheres.body_link[a])))
        jb = set(_joints(model, int(spheres.body_link[b])))
        between = sorted(ja ^ jb)
        if 0 < len(between) <= joints:
            out.append((int(a), int(b), between))
    return out


def _axis(model: RobotModel, j: int, step: float) -> tuple[float, float, int, bool]:
    """(lower, cell width, cells, periodic) of joint j's axis."""
    lo, hi = float(model.lower[j]), float(model.upper[j])
    revolute = not bool(model.joint_prismatic[np.flatnonzero(model.link_joint == j)[0]])
    if revolute and hi - lo >= 2.0 * math.pi - 1e-9:
        n = max(1, math.ceil(2.0 * math.pi / step))
        return 0.0, 2.0 * math.pi / n, n, True
    n = max(1, math.ceil((hi - lo) / step))
    return lo, (hi - lo) / n, n, False


def _mesh_radius(model: RobotModel, link_name: str) -> float:
    return max(float(np.linalg.norm(geometry_arrays(g)[0], axis=1).max()) for g in model.collision[link_name])


def _table(model: RobotModel, spheres: RobotSpheres, pair: tuple[int, int, list[int]], step: float) -> PairTable:
    """The table of one near pair: coal's mesh distance at every cell centre against the cell's motion bound."""
    coal = _coal()
    shape = _table_shape(model, pair, step)
    a, b, _ = pair
    names = (spheres.bodies[a], spheres.bodies[b])
    la, lb = (int(spheres.body_link[x]) for x in (a, b))
    # how fast the gap can close per unit of each joint: body a's reach on a's own joints, b's on b's
    jb = set(_joints(model, lb))
    reach_a = point_reach(model, la, _mesh_radius(model, names[0]))
    reach_b = point_reach(model, lb, _mesh_radius(model, names[1]))
    motion = sum(
        (reach_b[j] if j in jb else reach_a[j]) * shape.step[k] / 2.0 for k, j in enumerate(shape.joints) if j >= 0
    )
    n1, n2 = shape.count
    i1, i2 = np.meshgrid(np.arange(n1), np.arange(n2), indexing="ij")
    q = np.zeros((n1 * n2, model.dof))
    for k, idx in enumerate((i1.ravel(), i2.ravel())):
        if shape.joints[k] >= 0:
            q[:, shape.joints[k]] = shape.lower[k] + (idx + 0.5) * shape.step[k]
    links = [model.link_names[la], model.link_names[lb]]
    poses = Kinematics(model, links).poses(q, links)
    ga = [bvh_mesh(coal, *geometry_arrays(g)) for g in model.collision[names[0]]]
    gb = [bvh_mesh(coal, *geometry_arrays(g)) for g in model.collision[names[1]]]
    request = coal.DistanceRequest()
    gap = np.empty(n1 * n2)
    for n in range(n1 * n2):
        ta, tb = _transform(coal, poses[n, 0]), _transform(coal, poses[n, 1])
        gap[n] = min(coal.distance(x, ta, y, tb, request, coal.DistanceResult()) for x in ga for y in gb)
    free = gap > motion + MARGIN_M
    todo = np.flatnonzero(~free & (gap > MARGIN_M))  # cells the pointwise bound may still free
    pointwise = _pointwise_bound(model, spheres, pair, shape, poses[todo], gap[todo]) if len(todo) else None
    if pointwise is not None:
        free[todo] = pointwise > MARGIN_M
    return replace(shape, free=free.reshape(n1, n2))


#: Longest edge of the surface points of the moving body in the pointwise bound (metres).
POINT_EDGE_M = 0.02


def _pointwise_bound(
    model: RobotModel,
    spheres: RobotSpheres,
    pair: tuple[int, int, list[int]],
    shape: PairTable,
    poses: np.ndarray,
    gap: np.ndarray,
) -> np.ndarray | None:
    """(cells,) a lower bound of the pair's distance over each cell, point by point, when one body (``fixed``)
    does not move against the common frame (the other, ``moving``, carries every joint in between); else None.

    A point p of the moving body moves within a cell by at most ``sum_j (L_j + |p|) step_j / 2`` (its distance
    from joint j's axis is at most its distance from the joint's origin, the chain's length L_j to the body's
    frame plus |p|), and at the cell centre lies at least ``max(gap, distance to the fixed body's bounding
    sphere)`` from the fixed body. Points of the surface are within e / sqrt(3) of a vertex of the surface
    subdivided to edges of at most e (:data:`POINT_EDGE_M`). So far parts of a long link, which move fast,
    bound nothing when they are far: only the points near the other body do."""
    import trimesh

    a, b, _ = pair
    la, lb = int(spheres.body_link[a]), int(spheres.body_link[b])
    own_a = set(_joints(model, la)) - set(_joints(model, lb))
    own_b = set(_joints(model, lb)) - set(_joints(model, la))
    if own_a and own_b:
        return None
    moving, fixed, col = (b, a, 1) if not own_a else (a, b, 0)
    lm = int(spheres.body_link[moving])
    verts = []
    for g in model.collision[spheres.bodies[moving]]:
        v, f = geometry_arrays(g)
        verts.append(trimesh.remesh.subdivide_to_size(v, f, max_edge=POINT_EDGE_M, max_iter=20)[0])
    pts = np.unique(np.round(np.vstack(verts), 9), axis=0)
    slack = POINT_EDGE_M / np.sqrt(3.0)
    norm = np.linalg.norm(pts, axis=1) + slack
    chain = point_reach(model, lm, 0.0)
    speed = np.zeros(len(pts))
    for k, j in enumerate(shape.joints):
        if j >= 0:
            speed += (chain[j] + norm) * shape.step[k] / 2.0
    fv = np.vstack([geometry_arrays(g)[0] for g in model.collision[spheres.bodies[fixed]]])
    centre = (fv.min(axis=0) + fv.max(axis=0)) / 2.0
    radius = float(np.linalg.norm(fv - centre, axis=1).max())
    out = np.empty(len(gap))
    chunk = max(1, 4_000_000 // max(1, len(pts)))
    for s in range(0, len(gap), chunk):
        Tm, Tf = poses[s : s + chunk, col], poses[s : s + chunk, 1 - col]
        world = np.einsum("nij,pj->npi", Tm[:, :3, :3], pts) + Tm[:, None, :3, 3]
        c = np.einsum("nij,j->ni", Tf[:, :3, :3], centre) + Tf[:, :3, 3]
        ball = np.linalg.norm(world - c[:, None, :], axis=2) - radius - slack
        out[s : s + chunk] = (np.maximum(gap[s : s + chunk, None], ball) - speed[None, :]).min(axis=1)
    return out


def _cache_path(model: RobotModel, spheres: RobotSpheres, pair: tuple[int, int, list[int]], step: float) -> Path:
    a, b, joints = pair
    key = (TABLES_VERSION, step, MARGIN_M, POINT_EDGE_M, joints, spheres.bodies[a], spheres.bodies[b])
    h = hashlib.sha256(repr(key).encode())
    for x in (a, b):
        for g in model.collision[spheres.bodies[x]]:
            for arr in geometry_arrays(g):
                h.update(np.ascontiguousarray(arr).tobytes())
    for arr in (model.parent_T_link, model.link_parent, model.link_joint, model.joint_axis, model.lower, model.upper):
        h.update(np.ascontiguousarray(arr).tobytes())
    return cache_dir() / "pair_tables" / f"{h.hexdigest()[:24]}.npy"


def pair_tables(
    model: RobotModel,
    spheres: RobotSpheres,
    *,
    step: float = STEP_RAD,
    use_cache: bool = True,
    only: Collection[tuple[str, str]] | None = None,
) -> tuple[PairTable, ...]:
    """The tables of the near pairs of ``spheres`` (:func:`near_pairs`; ``only`` those of these body names):
    read from the cache or computed (coal, about 0.2 ms per cell, and the pointwise bound where the cell's
    motion bound leaves it blocked: from seconds (Panda) to a minute (UR5's base and upper arm) per pair)."""
    out = []
    for pair in near_pairs(model, spheres):
        if only is not None and (spheres.bodies[pair[0]], spheres.bodies[pair[1]]) not in only:
            continue
        path = _cache_path(model, spheres, pair, step)
        if use_cache and path.is_file():
            out.append(replace(_table_shape(model, pair, step), free=np.load(path, allow_pickle=False)))
            continue
        table = _table(model, spheres, pair, step)
        if use_cache:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npy")
            np.save(tmp, table.free)
            os.replace(tmp, path)
        out.append(table)
    return tuple(out)


def _table_shape(model: RobotModel, pair: tuple[int, int, list[int]], step: float) -> PairTable:
    """A table's cells without their values (for one read from the cache)."""
    a, b, joints = pair
    axes = [_axis(model, j, step) for j in joints] + [(0.0, 1.0, 1, False)] * (2 - len(joints))
    js = (joints + [-1])[:2]
    return PairTable(
        a,
        b,
        (js[0], js[1]),
        (axes[0][0], axes[1][0]),
        (axes[0][1], axes[1][1]),
        (axes[0][2], axes[1][2]),
        (axes[0][3], axes[1][3]),
        np.zeros((axes[0][2], axes[1][2]), dtype=bool),
    )


def with_pair_tables(
    model: RobotModel, spheres: RobotSpheres, *, step: float = STEP_RAD, use_cache: bool = True
) -> RobotSpheres:
    """``spheres`` whose near self pairs are decided by their tables (:func:`pair_tables`); the other pairs
    keep their capsules. ``body_pairs`` is unchanged (the exact checker still tests every pair)."""
    return replace(spheres, pair_tables=pair_tables(model, spheres, step=step, use_cache=use_cache))


__all__ = ["MARGIN_M", "STEP_RAD", "near_pairs", "pair_tables", "with_pair_tables"]
