"""A sphere model read from a spherized URDF (every collision element a ``<sphere>``, as VAMP and
MotionBenchMaker ship ``ur5_spherized.urdf`` / ``panda_spherized.urdf``), and a check that spheres cover the
real collision meshes.

The spherized file must describe the same links as the robot model (extra links are an error; links of the
model without spheres have no collision geometry in the sphere model). Self-collision uses the same spheres
as radius-r capsules of zero length, so self and world checks see one geometry.

:func:`mesh_coverage` samples each link's collision surface (meshes and primitives, in the link frame, so the
answer holds for every joint state) and reports how far the surface stands out of the union of that link's
spheres: 0 everywhere means the sphere model is conservative, a positive excess is where it is not.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrieval.errors import RobotModelError
from hrieval.robot.model import RobotModel, load_robot
from hrieval.robot.spheres import RobotSpheres, SphereSet, _merged, _self_pairs, geometry_mesh


def spheres_from_urdf(model: RobotModel, spherized: str | Path, *, package_dirs: tuple[Path, ...] = ()) -> RobotSpheres:
    """The sphere model of ``model`` from the ``<sphere>`` collision elements of the URDF ``spherized``."""
    path = Path(spherized)
    dirs = tuple(package_dirs) or (path.parent,)
    sph = load_robot(path, package_dirs=dirs)
    links, centres, radii, names = [], [], [], []
    for link, geoms in sph.collision.items():
        if link not in model.link_names:
            raise RobotModelError(f"spherized URDF {path}: link {link!r} is not a link of robot {model.name!r}")
        for g in geoms:
            if g.kind != "sphere":
                raise RobotModelError(
                    f"spherized URDF {path}: link {link!r} has a {g.kind} collision element; only <sphere> is accepted"
                )
            links.append(model.link_index(link))
            centres.append(np.asarray(g.link_T_geom)[:3, 3])
            radii.append(g.size[0])
            names.append(link)
    if not radii:
        raise RobotModelError(f"spherized URDF {path}: no <sphere> collision elements")
    fine = SphereSet(np.array(links, dtype=np.int64), np.array(centres), np.array(radii), tuple(names))
    body_names = tuple(dict.fromkeys(names))
    body_link = np.array([model.link_index(b) for b in body_names], dtype=np.int64)
    cap_body = np.array([body_names.index(b) for b in names], dtype=np.int64)
    return RobotSpheres(
        fine=fine,
        bodies=body_names,
        body_link=body_link,
        capsule_body=cap_body,
        capsule_a=fine.center.copy(),
        capsule_b=fine.center.copy(),
        capsule_radius=fine.radius.copy(),
        body_pairs=_self_pairs(model, body_names, body_link, ()),
        attached=(),
    )


@dataclass(frozen=True)
class Coverage:
    """How far each link's collision surface stands out of its spheres (link frame, any joint state)."""

    excess: dict[str, float]
    """Link -> largest distance of a surface sample outside the union of the link's spheres, metres (0: covered)."""
    covered_fraction: dict[str, float]
    """Link -> fraction of the surface samples inside the spheres."""

    @property
    def worst(self) -> tuple[str, float]:
        link = max(self.excess, key=lambda name: self.excess[name])
        return link, self.excess[link]


def mesh_coverage(model: RobotModel, spheres: RobotSpheres, *, samples: int = 20000, seed: int = 0) -> Coverage:
    """Sample ``samples`` points on each link's collision surface and measure them against its spheres."""
    import trimesh

    excess: dict[str, float] = {}
    frac: dict[str, float] = {}
    for link, geoms in model.collision.items():
        li = model.link_index(link)
        mesh = _merged([geometry_mesh(g) for g in geoms])
        pts, _ = trimesh.sample.sample_surface(mesh, samples, seed=seed)
        pts = np.vstack([pts, mesh.vertices])
        sel = spheres.fine.link == li
        if not sel.any():
            excess[link], frac[link] = float("inf"), 0.0
            continue
        d = np.linalg.norm(pts[:, None, :] - spheres.fine.center[sel][None], axis=2) - spheres.fine.radius[sel][None]
        out = d.min(axis=1)
        excess[link] = float(max(out.max(), 0.0))
        frac[link] = float((out <= 0.0).mean())
    return Coverage(excess, frac)


def with_self_model(world: RobotSpheres, self_model: RobotSpheres) -> RobotSpheres:
    """``world``'s spheres for contact with obstacles, ``self_model``'s bodies, capsules and pairs for
    self-collision (e.g. fitted, conservative spheres against the world and VAMP's spherized model between
    links, where fitted capsules are looser than the 1-2 cm gaps between a UR5's or Panda's links)."""
    return RobotSpheres(
        fine=world.fine,
        bodies=self_model.bodies,
        body_link=self_model.body_link,
        capsule_body=self_model.capsule_body,
        capsule_a=self_model.capsule_a,
        capsule_b=self_model.capsule_b,
        capsule_radius=self_model.capsule_radius,
        body_pairs=self_model.body_pairs,
        attached=world.attached,
    )
