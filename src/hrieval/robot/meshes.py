"""Collision geometry as triangle arrays, cached so that a warm process does not import trimesh.

The exact clearance (:mod:`hrieval.collision.clearance`) and the exact checker (:mod:`hrieval.collision.exact`)
need every link's collision mesh as vertices and triangles. trimesh makes them (it loads STL/DAE files and
builds boxes, cylinders and spheres) but importing it costs about a second of a one-off ``hrieval plan``
(it pulls in SciPy, networkx and shapely). The arrays are therefore stored under
``$HRIEVAL_CACHE/meshes`` (default ``~/.cache/hrieval``) as ``.npz`` files, keyed by everything they are
made from — the geometry's kind, pose, scale and size, the mesh file's bytes, this module and trimesh's
version — and a hit returns the very arrays trimesh gave (float64 bits included), without importing it.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hrieval.robot.model import CollisionGeometry, cache_dir

#: Bump when the arrays' meaning changes (it is part of every key).
MESH_CACHE_VERSION = 1


def geometry_arrays(geom: CollisionGeometry, *, use_cache: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices in the link frame and (F, 3) int64 triangles of a collision geometry (a mesh
    file, box, cylinder or sphere, as :mod:`hrieval.robot.spheres` builds it with trimesh)."""
    parts: list[str | bytes] = [
        geom.kind,
        np.asarray(geom.link_T_geom, dtype=np.float64).tobytes(),
        repr(tuple(float(s) for s in geom.scale)),
        repr(tuple(float(s) for s in geom.size)),
    ]
    if geom.mesh_path is not None:
        parts.append(Path(geom.mesh_path).read_bytes())

    def build() -> tuple[np.ndarray, np.ndarray]:
        from hrieval.robot.spheres import geometry_mesh

        mesh = geometry_mesh(geom)
        return np.asarray(mesh.vertices), np.asarray(mesh.faces)

    return _cached("geometry", parts, build, use_cache)


def box_arrays(
    extents: np.ndarray, world_T_box: np.ndarray, *, use_cache: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """(8, 3) float64 vertices and (12, 3) int64 triangles of a box of ``extents`` (3,) metres at pose
    ``world_T_box`` (4, 4) (``trimesh.creation.box``)."""
    extents = np.asarray(extents, dtype=np.float64)
    world_T_box = np.asarray(world_T_box, dtype=np.float64)

    def build() -> tuple[np.ndarray, np.ndarray]:
        import trimesh

        box = trimesh.creation.box(extents=extents, transform=world_T_box)
        return np.asarray(box.vertices), np.asarray(box.faces)

    return _cached("box", [extents.tobytes(), world_T_box.tobytes()], build, use_cache)


def _trimesh_version() -> str:
    try:
        return importlib.metadata.version("trimesh")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - trimesh is a core dependency
        return "none"


def _cached(
    kind: str, parts: list[str | bytes], build: Callable[[], tuple[np.ndarray, np.ndarray]], use_cache: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The arrays stored for (kind, parts), else ``build()``'s, then stored (atomically; a cache that cannot
    be written is skipped)."""
    h = hashlib.sha256()
    h.update(repr((MESH_CACHE_VERSION, kind, _trimesh_version())).encode())
    h.update(Path(__file__).read_bytes())
    for p in parts:
        h.update(p if isinstance(p, bytes) else str(p).encode())
        h.update(b"\0")
    path = cache_dir() / "meshes" / f"{kind}-{h.hexdigest()[:24]}.npz"
    if use_cache:
        with contextlib.suppress(OSError, ValueError, KeyError, EOFError):
            with np.load(path, allow_pickle=False) as data:
                vertices, faces = data["vertices"], data["faces"]
            if vertices.dtype == np.float64 and faces.dtype == np.int64:
                return vertices, faces
    vertices, faces = build()
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if use_cache:
        with contextlib.suppress(OSError):
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
            try:
                with os.fdopen(fd, "wb") as f:
                    np.savez(f, vertices=vertices, faces=faces)
                os.replace(tmp, path)
            finally:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
    return vertices, faces
