"""Collision spheres fitted to each link's collision geometry, so that the geometry lies inside their union.

Fitting (conservative by construction): the surface is subdivided until no triangle edge is longer than
``e``; every surface point then lies within ``e / sqrt(3)`` of a vertex of its triangle (the circumradius
bound of a triangle whose longest edge is ``e``). The vertices are clustered with k-means; each cluster's
sphere has radius ``max |v - c| + e / sqrt(3)``. K grows until every radius is at most the link's target
radius, ``max(min_radius, smallest extent / 2 + bulge)``: a sphere may stand out of a link's thickness by
at most ``bulge`` (1.5 cm by default), which bounds how much the sphere model under-reports clearance.

Covering the surface is enough for contact with anything that is not wholly inside the link: an obstacle
that contains a whole link also contains its surface spheres' centres, which the signed distance field
reports as negative.

Self-collision uses a few capsules per body (link or attached body) fitted to the same subdivided surface:
the vertices are split by k-means into K groups (K grows until every capsule meets the same target radius
as the spheres, so the T-shaped UR links get a tube and their joint housings); each group's capsule has the
principal axis of its vertices, radius ``R = max distance to the segment + e / sqrt(3)``, and segment ends
pulled in as far as every vertex allows, so the whole surface lies inside the union. Body pairs that are adjacent,
rigidly joined or disabled in the SRDF are never tested.

Fits are cached under ``$HRIEVAL_CACHE`` (default ``~/.cache/hrieval``) keyed by the geometry files and the
parameters, since k-means over ~10^5 vertices takes a fraction of a second per link.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from hrieval.errors import RobotModelError
from hrieval.robot.model import CollisionGeometry, RobotModel, cache_dir

if TYPE_CHECKING:
    import trimesh

SPHERES_VERSION = 4
#: Sphere models fitted ahead (the built-in scenarios' robot and phone), read when the cache has none: a fresh
#: install does not fit them (seconds of CPU). Same file name as in the cache; a change of the fit, its
#: parameters or the meshes changes the name, and tests/test_robot_cache.py says to refit them.
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "data" / "spheres"


@dataclass(frozen=True)
class AttachedBox:
    """A box rigidly attached to a robot link (the phone at ``tool0`` in the paper's setup)."""

    name: str
    """Name used for the attached body in results and messages."""
    link: str
    """Link it is attached to."""
    link_T_box: np.ndarray
    """(4, 4) float64 pose of the box centre in the link frame."""
    size: tuple[float, float, float]
    """Box edge lengths (x, y, z), metres."""


def phone_at_tool0(size: tuple[float, float, float] = (0.156, 0.075, 0.008), *, link: str = "tool0") -> AttachedBox:
    """The paper's OnePlus 6 (about 0.156 × 0.075 × 0.008 m), back on the flange, screen along tool0 +z."""
    T = np.eye(4)
    T[2, 3] = size[2] / 2.0
    return AttachedBox(name="phone", link=link, link_T_box=T, size=size)


@dataclass(frozen=True)
class SphereSet:
    """Spheres in link frames; the robot pose places them in the world."""

    link: np.ndarray
    """(S,) int64 index of each sphere's link in RobotModel.link_names."""
    center: np.ndarray
    """(S, 3) float64 centres in their link frame, metres."""
    radius: np.ndarray
    """(S,) float64 radii, metres."""
    body: tuple[str, ...]
    """(S,) name of the body each sphere covers: the link name, or the attached body's name."""

    def __len__(self) -> int:
        return len(self.radius)


@dataclass(frozen=True)
class PairTable:
    """Where a self pair is free, over the one or two joints that move its bodies against each other.

    Cell (i, j) covers ``lower + [i, i + 1) * step`` on each axis (an axis of ``joints[k] = -1`` has one cell);
    a periodic axis (a revolute joint with a range of 2 pi or more) covers [0, 2 pi) and is read modulo 2 pi.
    ``free[i, j]``: the two bodies' meshes are apart at every configuration in the cell (their exact distance
    at the cell centre exceeds how far they can approach within the cell, plus a margin:
    :func:`hrieval.collision.pair_tables.pair_tables`)."""

    body_a: int
    """Index into :attr:`RobotSpheres.bodies`."""
    body_b: int
    joints: tuple[int, int]
    lower: tuple[float, float]
    step: tuple[float, float]
    count: tuple[int, int]
    periodic: tuple[bool, bool]
    free: np.ndarray
    """(count[0], count[1]) bool."""


@dataclass(frozen=True)
class RobotSpheres:
    """The sphere model of a robot with its attached bodies, and the body pairs tested for self-collision."""

    fine: SphereSet
    bodies: tuple[str, ...]
    """Body names (links with geometry, then attached bodies)."""
    body_link: np.ndarray
    """(B,) int64 link index of each body."""
    capsule_body: np.ndarray
    """(C,) int64 body index of each self-collision capsule."""
    capsule_a: np.ndarray
    """(C, 3) float64 first end of each capsule segment, in its body's link frame."""
    capsule_b: np.ndarray
    """(C, 3) float64 second end of each capsule segment."""
    capsule_radius: np.ndarray
    """(C,) float64 capsule radii (a body's capsules together contain its surface)."""
    body_pairs: np.ndarray
    """(P, 2) int64 indices into ``bodies`` of the pairs tested for self-collision."""
    attached: tuple[AttachedBox, ...]
    pair_tables: tuple[PairTable, ...] = ()
    """Pairs of ``body_pairs`` decided by a table of their meshes' distance instead of their capsules
    (:func:`hrieval.collision.pair_tables.with_pair_tables`)."""


def geometry_mesh(geom: CollisionGeometry) -> trimesh.Trimesh:
    import trimesh

    mesh: trimesh.Trimesh
    if geom.kind == "mesh":
        mesh = cast("trimesh.Trimesh", trimesh.load(geom.mesh_path, force="mesh"))  # force="mesh": one Trimesh
        mesh.apply_scale(geom.scale) if len(set(geom.scale)) == 1 else mesh.apply_transform(np.diag([*geom.scale, 1]))
    elif geom.kind == "box":
        mesh = trimesh.creation.box(extents=geom.size)
    elif geom.kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=geom.size[0], height=geom.size[1], sections=32)
        # A faceted cylinder lies inside the true one; grow it so the true surface is inside the facets.
        mesh.apply_scale(1.0 / np.cos(np.pi / 32))
    elif geom.kind == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=geom.size[0] / np.cos(np.pi / 20))
    else:  # pragma: no cover - RobotModel only produces the kinds above
        raise RobotModelError(f"unsupported collision geometry kind {geom.kind!r}")
    mesh.apply_transform(geom.link_T_geom)
    return mesh


def _merged(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """The meshes as one (trimesh's concatenate of Trimesh objects is a Trimesh)."""
    import trimesh

    return cast("trimesh.Trimesh", trimesh.util.concatenate(meshes))


def _body_meshes(model: RobotModel, attached: tuple[AttachedBox, ...]) -> list[tuple[str, int, trimesh.Trimesh]]:
    """(name, link index, trimesh) of every body: each link's collision geometry merged, then the boxes."""
    import trimesh

    bodies: list[tuple[str, int, trimesh.Trimesh]] = []
    for link, geoms in model.collision.items():
        meshes = [geometry_mesh(g) for g in geoms]
        bodies.append((link, model.link_index(link), _merged(meshes)))
    for a in attached:
        box = trimesh.creation.box(extents=a.size)
        box.apply_transform(a.link_T_box)
        bodies.append((a.name, model.link_index(a.link), box))
    return bodies


def fit_spheres(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    max_edge: float = 0.005,
    spacing: float = 0.045,
    min_radius: float = 0.025,
    bulge: float = 0.015,
    refine: bool = True,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Spheres (centres (K, 3), radii (K,)) whose union contains the triangle surface (vertices, faces)."""
    import trimesh
    from scipy.cluster.vq import kmeans2

    v, _ = trimesh.remesh.subdivide_to_size(vertices, faces, max_edge=max_edge, max_iter=20)
    v = np.unique(np.round(v, 9), axis=0)
    slack = max_edge / np.sqrt(3.0)
    extent = v.max(axis=0) - v.min(axis=0)
    target = max(min_radius, 0.5 * float(extent.min()) + bulge)
    k = max(1, int(np.ceil(float(extent.max()) / spacing)))
    rng = np.random.default_rng(seed)
    while True:
        k_eff = min(k, len(v))
        if k_eff == 1:
            centers = v.mean(axis=0, keepdims=True)
            label = np.zeros(len(v), dtype=int)
        else:
            centers, label = kmeans2(v, k_eff, minit="++", seed=rng, iter=30)
        used = np.unique(label)
        centers = centers[used]
        label = np.searchsorted(used, label)
        d = np.linalg.norm(v - centers[label], axis=1)
        radii = np.zeros(len(centers))
        np.maximum.at(radii, label, d)
        radii += slack
        if not refine or radii.max() <= target or k >= 64:
            return centers, radii
        k += 1


def _cache_key(model: RobotModel, attached: tuple[AttachedBox, ...], params: dict[str, Any]) -> str:
    h = hashlib.sha256()
    h.update(json.dumps({"v": SPHERES_VERSION, **params}, sort_keys=True).encode())
    for link, geoms in sorted(model.collision.items()):
        h.update(link.encode())
        for g in geoms:
            h.update(g.kind.encode() + np.asarray(g.link_T_geom).tobytes() + repr((g.scale, g.size)).encode())
            if g.mesh_path is not None:
                h.update(g.mesh_path.read_bytes())
    for a in attached:
        h.update(repr((a.name, a.link, a.size)).encode() + np.asarray(a.link_T_box).tobytes())
    return h.hexdigest()[:24]


#: robot_spheres' default fit parameters, as its cache key names them.
_DEFAULT_FIT = {"fine": 0.045, "edge": 0.005, "rmin": 0.025, "bulge": 0.015}


def _cache_path(model: RobotModel, attached: tuple[AttachedBox, ...], params: dict[str, Any]) -> Path:
    return cache_dir() / "spheres" / f"{model.name}-{_cache_key(model, attached, params)}.npz"


def _stored(path: Path) -> Path | None:
    """The cached fit, else the shipped one (:data:`SHIPPED_DIR`), else None."""
    for candidate in (path, SHIPPED_DIR / path.name):
        if candidate.is_file():
            return candidate
    return None


def sphere_model_stored(model: RobotModel, *, attached: tuple[AttachedBox, ...] = ()) -> bool:
    """Whether :func:`robot_spheres` with its default fit parameters reads a stored fit (the cache or the
    shipped models) instead of fitting (seconds)."""
    return _stored(_cache_path(model, attached, _DEFAULT_FIT)) is not None


def robot_spheres(
    model: RobotModel,
    *,
    attached: tuple[AttachedBox, ...] = (),
    fine_spacing: float = _DEFAULT_FIT["fine"],
    max_edge: float = _DEFAULT_FIT["edge"],
    min_radius: float = _DEFAULT_FIT["rmin"],
    bulge: float = _DEFAULT_FIT["bulge"],
    use_cache: bool = True,
) -> RobotSpheres:
    """Fit (or load from the cache) the sphere model of ``model`` with ``attached`` bodies.

    Meshes are loaded (with trimesh) only to fit; a cache hit reads the fit alone.
    """
    params = {
        "fine": fine_spacing,
        "edge": max_edge,
        "rmin": min_radius,
        "bulge": bulge,
    }
    path = _cache_path(model, attached, params)
    body_names = (*model.collision, *(a.name for a in attached))
    body_link = np.array(
        [model.link_index(link) for link in model.collision] + [model.link_index(a.link) for a in attached],
        dtype=np.int64,
    )
    if not body_names:
        raise RobotModelError(f"robot {model.name!r} has no collision geometry to fit spheres to")

    source = _stored(path)
    if use_cache and source is not None:
        fine, (cap_body, cap_a, cap_b, cap_r) = _load_fit(source)
    else:
        fine, (cap_body, cap_a, cap_b, cap_r) = _fit(
            _body_meshes(model, attached),
            fine_spacing=fine_spacing,
            max_edge=max_edge,
            min_radius=min_radius,
            bulge=bulge,
        )
        if use_cache:
            _store_fit(path, fine, (cap_body, cap_a, cap_b, cap_r))

    return RobotSpheres(
        fine=fine,
        bodies=body_names,
        body_link=body_link,
        capsule_body=np.asarray(cap_body),
        capsule_a=np.asarray(cap_a),
        capsule_b=np.asarray(cap_b),
        capsule_radius=np.asarray(cap_r),
        body_pairs=_self_pairs(model, body_names, body_link, attached),
        attached=attached,
    )


#: A fit's capsules: body index (C,), end points a and b (C, 3), radii (C,).
_Capsules = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _load_fit(source: Path) -> tuple[SphereSet, _Capsules]:
    """The spheres and capsules of a stored fit (:func:`_store_fit`)."""
    data = np.load(source, allow_pickle=False)
    fine = SphereSet(
        link=data["link"], center=data["center"], radius=data["radius"], body=tuple(str(b) for b in data["body"])
    )
    return fine, (data["cap_body"], data["cap_a"], data["cap_b"], data["cap_r"])


def _fit(
    bodies: list[tuple[str, int, trimesh.Trimesh]],
    *,
    fine_spacing: float,
    max_edge: float,
    min_radius: float,
    bulge: float,
) -> tuple[SphereSet, _Capsules]:
    """Fit the capsules and the fine spheres of every body (name, link index, mesh)."""
    caps = [
        (k, c)
        for k, (_, _, mesh) in enumerate(bodies)
        for c in fit_capsules(
            np.asarray(mesh.vertices), np.asarray(mesh.faces), max_edge=max_edge, min_radius=min_radius, bulge=bulge
        )
    ]
    cap_body = np.array([k for k, _ in caps], dtype=np.int64)
    cap_a = np.array([c[0] for _, c in caps])
    cap_b = np.array([c[1] for _, c in caps])
    cap_r = np.array([c[2] for _, c in caps])
    links, centers, radii, names = [], [], [], []
    for name, li, mesh in bodies:
        c, r = fit_spheres(
            np.asarray(mesh.vertices),
            np.asarray(mesh.faces),
            max_edge=max_edge,
            spacing=fine_spacing,
            min_radius=min_radius,
            bulge=bulge,
        )
        links += [li] * len(r)
        centers.append(c)
        radii.append(r)
        names += [name] * len(r)
    fine = SphereSet(
        link=np.array(links, dtype=np.int64),
        center=np.vstack(centers),
        radius=np.concatenate(radii),
        body=tuple(names),
    )
    return fine, (cap_body, cap_a, cap_b, cap_r)


def _store_fit(path: Path, fine: SphereSet, caps: _Capsules) -> None:
    """Store a fit at ``path`` (atomically: written next to it, then renamed)."""
    cap_body, cap_a, cap_b, cap_r = caps
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez(
        tmp,
        link=fine.link,
        center=fine.center,
        radius=fine.radius,
        body=np.asarray(fine.body),
        cap_body=cap_body,
        cap_a=cap_a,
        cap_b=cap_b,
        cap_r=cap_r,
    )
    os.replace(tmp, path)


def _capsule_of_points(v: np.ndarray, slack: float) -> tuple[np.ndarray, np.ndarray, float]:
    mean = v.mean(axis=0)
    if len(v) < 3:
        return mean, mean.copy(), float(np.linalg.norm(v - mean, axis=1).max()) + slack
    _, _, vt = np.linalg.svd(v - mean, full_matrices=False)
    axis = vt[0]
    t = (v - mean) @ axis
    rho = np.linalg.norm((v - mean) - t[:, None] * axis, axis=1)
    R = float(rho.max())
    reach = np.sqrt(np.maximum(R * R - rho * rho, 0.0))
    t0 = float((t - reach).max())  # every vertex must have a segment point within its reach
    t1 = float((t + reach).min())
    t0, t1 = min(t0, t1), max(t0, t1)
    a, b = mean + t0 * axis, mean + t1 * axis
    ab = b - a
    u = np.clip(((v - a) @ ab) / max(float(ab @ ab), 1e-18), 0.0, 1.0)
    dist = np.linalg.norm(v - (a + u[:, None] * ab), axis=1)  # exact containment radius for these ends
    return a, b, float(dist.max()) + slack


def fit_capsules(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    max_edge: float = 0.005,
    min_radius: float = 0.025,
    bulge: float = 0.015,
    kmax: int = 6,
    seed: int = 0,
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Capsules (a (3,), b (3,), radius) whose union contains the triangle surface (vertices, faces)."""
    import trimesh
    from scipy.cluster.vq import kmeans2

    v, _ = trimesh.remesh.subdivide_to_size(vertices, faces, max_edge=max_edge, max_iter=20)
    v = np.unique(np.round(v, 9), axis=0)
    slack = max_edge / np.sqrt(3.0)
    extent = v.max(axis=0) - v.min(axis=0)
    target = max(min_radius, 0.5 * float(extent.min()) + bulge)
    rng = np.random.default_rng(seed)
    best: tuple[float, list[tuple[np.ndarray, np.ndarray, float]]] | None = None
    for k in range(1, kmax + 1):
        if k == 1:
            label = np.zeros(len(v), dtype=int)
        else:
            _, label = kmeans2(v, k, minit="++", seed=rng, iter=30)
        caps = [_capsule_of_points(v[label == g], slack) for g in np.unique(label)]
        worst = max(c[2] for c in caps)
        if best is None or worst < best[0]:
            best = (worst, caps)
        if worst <= target:
            break
    assert best is not None  # kmax >= 1 runs the loop at least once
    return best[1]


def _self_pairs(
    model: RobotModel, bodies: tuple[str, ...], body_link: np.ndarray, attached: tuple[AttachedBox, ...]
) -> np.ndarray:
    """Body pairs that can collide: not adjacent, not disabled, not on the same rigid group of links.

    An attached body is treated as part of its link for adjacency: it is not checked against its own
    link, that link's parent and children, or links rigidly fixed to its link.
    """
    parent = model.link_parent
    names = model.link_names

    def rigid_group(i: int) -> set[int]:
        # Links connected to i through fixed joints only.
        group = {i}
        changed = True
        while changed:
            changed = False
            for j in range(len(names)):
                if j in group:
                    continue
                p = int(parent[j])
                if (
                    (p in group and model.link_joint[j] < 0)
                    or (j == p)
                    or any(int(parent[g]) == j and model.link_joint[g] < 0 for g in group)
                ):
                    group.add(j)
                    changed = True
        return group

    def neighbours(i: int) -> set[int]:
        out = set()
        for g in rigid_group(i):
            out.add(g)
            if parent[g] >= 0:
                out |= rigid_group(int(parent[g]))
            for j in range(len(names)):
                if parent[j] == g:
                    out |= rigid_group(j)
        return out

    attached_names = {a.name for a in attached}
    static = _static_links(model)
    pairs = []
    for a in range(len(bodies)):
        for b in range(a + 1, len(bodies)):
            la, lb = int(body_link[a]), int(body_link[b])
            if la in static and lb in static:
                continue
            if frozenset((names[la], names[lb])) in model.disabled_pairs and not (
                bodies[a] in attached_names or bodies[b] in attached_names
            ):
                continue
            if lb in neighbours(la):
                continue
            pairs.append((a, b))
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def _static_links(model: RobotModel) -> set[int]:
    """Links whose pose does not depend on q (no actuated joint between them and the root)."""
    static = set()
    for i in range(len(model.link_names)):
        j, moving = i, False
        while j >= 0:
            if model.link_joint[j] >= 0:
                moving = True
                break
            j = int(model.link_parent[j])
        if not moving:
            static.add(i)
    return static


def static_links(model: RobotModel) -> set[int]:
    """Public form of :func:`_static_links`: indices of links that never move."""
    return _static_links(model)
