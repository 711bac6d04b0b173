"""Synthetic depth of the scene as the camera sees it: table and floor, the person, the robot and the phone.

The robot is drawn with its real collision meshes (the UR3's STL files, about 39 k triangles) posed at the
joint state of the frame, by z-buffer rasterisation (depth interpolated as 1/z, exact for planar
triangles, sampled at pixel centres like a ray cast). Person capsules and spheres and every box (the
phone, the table) are ray cast exactly. Table and floor do not move: their depth is computed once per
camera pose.

Why not Open3D's ``RaycastingScene``: the robot moves, so its BVH has to be rebuilt every frame; with the
whole scene that took 54–122 ms per 640×576 frame here against 3.6–5 ms for this rasteriser on one core,
with the same depths (``benchmarks/bench_perception.py`` measures both).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from hrieval.errors import PerceptionError
from hrieval.perception import kernels
from hrieval.perception.camera import CameraModel
from hrieval.robot.kinematics import Kinematics
from hrieval.robot.model import RobotModel
from hrieval.robot.spheres import AttachedBox
from hrieval.scene.shapes import Box, Capsule, Shape, Sphere

if TYPE_CHECKING:
    import trimesh

NEAR_M = 0.05
"""Nothing nearer than this to the optical centre is drawn, metres."""


def link_meshes(model: RobotModel) -> tuple[list[str], list[np.ndarray], list[np.ndarray]]:
    """Collision meshes per link, vertices in the link frame: (links, vertices (n, 3), faces (t, 3))."""
    import trimesh

    links, verts, faces = [], [], []
    for link, geoms in model.collision.items():
        vs, fs, base = [], [], 0
        for g in geoms:
            if g.kind == "mesh":
                mesh = cast("trimesh.Trimesh", trimesh.load(g.mesh_path, force="mesh"))  # force="mesh": a Trimesh
                mesh.apply_transform(np.diag([*g.scale, 1.0]))
            elif g.kind == "box":
                mesh = trimesh.creation.box(extents=g.size)
            elif g.kind == "cylinder":
                mesh = trimesh.creation.cylinder(radius=g.size[0], height=g.size[1], sections=24)
            else:
                mesh = trimesh.creation.icosphere(subdivisions=2, radius=g.size[0])
            mesh.apply_transform(g.link_T_geom)
            vs.append(np.asarray(mesh.vertices, dtype=np.float64))
            fs.append(np.asarray(mesh.faces, dtype=np.int64) + base)
            base += len(mesh.vertices)
        links.append(link)
        verts.append(np.concatenate(vs))
        faces.append(np.concatenate(fs))
    return links, verts, faces


def _split_shapes(shapes: tuple[Shape, ...]) -> tuple[list[Capsule | Sphere], list[Box]]:
    round_: list[Capsule | Sphere] = []
    boxes: list[Box] = []
    for s in shapes:
        if isinstance(s, Box):
            boxes.append(s)
        elif isinstance(s, Capsule | Sphere):
            round_.append(s)
        else:  # a cylinder was drawn as a sphere of its radius, a mesh raised AttributeError
            raise PerceptionError(
                f"cannot render shape {s.name!r} ({type(s).__name__}); accepted: capsules, spheres, boxes"
            )
    return round_, boxes


class SceneRenderer:
    """Depth images of a scene from one camera: static shapes, moving shapes, and a robot at joint state q."""

    def __init__(
        self,
        camera: CameraModel,
        *,
        model: RobotModel | None = None,
        attached: tuple[AttachedBox, ...] = (),
        static_shapes: tuple[Shape, ...] = (),
    ) -> None:
        self.camera = camera
        self.model = model
        self.attached = attached
        intr = camera.intrinsics
        self._k = (float(intr.fx), float(intr.fy), float(intr.cx), float(intr.cy))
        cam_T_world = np.linalg.inv(camera.world_T_cam)
        self._cam_T_world = cam_T_world
        self._static = np.full(camera.shape, np.inf, dtype=np.float32)
        self._draw_shapes(static_shapes, self._static)
        if model is not None:
            links, verts, faces = link_meshes(model)
            self._links = links
            self._verts = verts
            offsets = np.cumsum([0] + [len(v) for v in verts])
            self._faces = np.concatenate([f + o for f, o in zip(faces, offsets[:-1], strict=True)]).astype(np.int32)
            self._offsets = offsets
            self._V = np.empty((offsets[-1], 3), dtype=np.float64)
            pose_links = sorted(set(links) | {a.link for a in attached})
            self._pose_links = pose_links
            self._kin = Kinematics(model, pose_links)

    @property
    def triangle_count(self) -> int:
        return 0 if self.model is None else len(self._faces)

    def _draw_shapes(self, shapes: tuple[Shape, ...], zbuf: np.ndarray) -> None:
        fx, fy, cx, cy = self._k
        R, t = self._cam_T_world[:3, :3], self._cam_T_world[:3, 3]
        round_, boxes = _split_shapes(shapes)
        if round_:
            A = np.array([s.a if isinstance(s, Capsule) else s.center for s in round_]) @ R.T + t
            B = np.array([s.b if isinstance(s, Capsule) else s.center for s in round_]) @ R.T + t
            r = np.array([s.radius for s in round_], dtype=np.float64)
            kernels.raster_capsules(A, B, r, fx, fy, cx, cy, NEAR_M, zbuf)
        if boxes:
            self._draw_boxes(
                np.array([b.center for b in boxes]),
                np.array([b.rotation for b in boxes]),
                np.array([b.half_extents for b in boxes], dtype=np.float64),
                zbuf,
            )

    def _draw_boxes(self, centres_w: np.ndarray, world_R_box: np.ndarray, half: np.ndarray, zbuf: np.ndarray) -> None:
        fx, fy, cx, cy = self._k
        R, t = self._cam_T_world[:3, :3], self._cam_T_world[:3, 3]
        C = centres_w @ R.T + t
        box_R_cam = np.ascontiguousarray(np.transpose(np.einsum("ij,bjk->bik", R, world_R_box), (0, 2, 1)))
        kernels.raster_boxes(C, box_R_cam, half, fx, fy, cx, cy, NEAR_M, zbuf)

    def render(self, q: np.ndarray | None = None, shapes: tuple[Shape, ...] = ()) -> np.ndarray:
        """(H, W) float32 depth, metres, +inf where nothing is hit: the static scene, ``shapes`` (the person,
        any moving obstacle) and, when the renderer has a robot, the robot and attached boxes at q (dof,)."""
        zbuf = self._static.copy()
        self._draw_shapes(shapes, zbuf)
        if self.model is not None and q is not None:
            self._draw_robot(np.asarray(q, dtype=np.float64).reshape(1, -1), zbuf)
        return zbuf

    def _draw_robot(self, q: np.ndarray, zbuf: np.ndarray) -> None:
        poses = self._kin.poses(q, self._pose_links)[0]
        world_T = {name: poses[k] for k, name in enumerate(self._pose_links)}
        by_link = {name: self._cam_T_world @ T for name, T in world_T.items()}
        for i, link in enumerate(self._links):
            T = by_link[link]
            np.matmul(self._verts[i], T[:3, :3].T, out=self._V[self._offsets[i] : self._offsets[i + 1]])
            self._V[self._offsets[i] : self._offsets[i + 1]] += T[:3, 3]
        fx, fy, cx, cy = self._k
        kernels.raster_triangles(self._V, self._faces, fx, fy, cx, cy, NEAR_M, zbuf)
        if self.attached:
            boxes = [world_T[a.link] @ a.link_T_box for a in self.attached]
            self._draw_boxes(
                np.array([T[:3, 3] for T in boxes]),
                np.array([T[:3, :3] for T in boxes]),
                np.array([np.asarray(a.size) / 2.0 for a in self.attached]),
                zbuf,
            )
