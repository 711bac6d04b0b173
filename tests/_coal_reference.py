"""Plain coal for the exact-clearance tests' reference computations: the robot's moving collision bodies read
straight from the URDF meshes with trimesh (not through hrieval's mesh cache), as coal geometries."""

from __future__ import annotations

import numpy as np


def bvh(coal, vertices: np.ndarray, faces: np.ndarray):
    """A coal BVH of a triangle mesh."""
    m = coal.BVHModelOBBRSS()
    m.beginModel(len(faces), len(vertices))
    m.addVertices(np.ascontiguousarray(vertices, dtype=np.float64))
    m.addTriangles(np.ascontiguousarray(faces, dtype=np.int64))
    m.endModel()
    return m


def moves(model, li: int) -> bool:
    """Whether some actuated joint lies between the root and link li."""
    while li >= 0:
        if model.link_joint[li] >= 0:
            return True
        li = int(model.link_parent[li])
    return False


def moving_bodies(coal, model, spheres, *, ignore) -> list[tuple[int, object, np.ndarray]]:
    """(link index, coal geometry, link_T_geom) of every collision body of a link that moves and is not in
    ``ignore``: URDF boxes as coal.Box, meshes as BVHs in the link frame (identity pose), attached boxes."""
    import trimesh

    bodies = []
    for link, geoms in model.collision.items():
        li = model.link_index(link)
        if link in ignore or not moves(model, li):
            continue
        for g in geoms:
            if g.kind == "box":
                bodies.append((li, coal.Box(*g.size), np.asarray(g.link_T_geom)))
                continue
            assert g.kind == "mesh"
            mesh = trimesh.load(g.mesh_path, force="mesh")
            mesh.apply_scale(g.scale[0])
            mesh.apply_transform(g.link_T_geom)
            bodies.append((li, bvh(coal, mesh.vertices, mesh.faces), np.eye(4)))
    for a in spheres.attached:
        bodies.append((model.link_index(a.link), coal.Box(*a.size), np.asarray(a.link_T_box)))
    return bodies
