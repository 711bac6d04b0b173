"""Perception benchmark: synthetic rendering rate, per-stage update times of both inputs, and the OctoMap
library itself (PyPI pyoctomap, ``insertPointCloud`` with ray casting) on the same frames.

    python benchmarks/bench_perception.py [--experiment E2] [--frames 90] [--octomap-frames 15]

One core: BLAS/OpenMP pools are pinned to one thread before numpy loads, and the kernels are numba
without ``parallel``. Runtime about a minute. Prints medians and p95 per stage, the speed ratios against
OctoMap and the agreement of occupied cells (IoU) at the same resolution and cell boundaries (OctoMap's
keys put faces on multiples of the resolution; its input is shifted so its faces coincide with the map's).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from hrieval.perception.frames import cloud_to_xyz  # noqa: E402
from hrieval.perception.pipeline import PerceptionPipeline  # noqa: E402
from hrieval.perception.sense import SenseScene  # noqa: E402


def med_p95(v) -> str:
    v = np.asarray(v) * 1e3
    return f"{np.median(v):8.2f} {np.percentile(v, 95):8.2f}"


def make_frames(scene: SenseScene, n: int):
    frames, t_render, t_sensor = [], [], []
    for k in range(n):
        t = k / scene.camera.fps
        q = scene.q(t)
        shapes = scene.motion.shapes(t, phone=scene.phone_position)
        t0 = time.perf_counter()
        scene.renderer.render(q, shapes)
        t1 = time.perf_counter()
        depth = scene.sensor.depth_frame(k, q, shapes)  # renders again, plus noise and encoding
        t2 = time.perf_counter()
        t_render.append(t1 - t0)
        t_sensor.append(t2 - t1)
        frames.append((q, shapes, depth, scene.sensor.cloud_frame(depth)))
    return frames, t_render, t_sensor


def open3d_render(scene: SenseScene, frames, n: int):
    """Open3D RaycastingScene, rebuilt per frame (robot meshes + person capsules + table, floor, wall)."""
    try:
        import open3d as o3d
    except Exception as exc:  # ImportError, or a missing libusb
        return None, f"open3d unavailable ({type(exc).__name__}: {exc})"
    import trimesh

    from hrieval.perception.render import link_meshes
    from hrieval.robot.kinematics import Kinematics
    from hrieval.scene.shapes import Capsule

    r = scene.renderer
    links, verts, faces = link_meshes(scene.model)
    kin = Kinematics(scene.model, links)
    cam = scene.camera
    rays = np.concatenate([np.broadcast_to(cam.eye, (cam.shape[0] * cam.shape[1], 3)), cam.world_rays()], axis=1)
    rays_t = o3d.core.Tensor(rays.astype(np.float32))
    static = [trimesh.creation.box(extents=2 * b.half_extents, transform=_T(b.center)) for b in _static_boxes(r)]
    times, max_err = [], 0.0
    for q, shapes, _, _ in frames[:n]:
        t0 = time.perf_counter()
        poses = kin.poses(q[None], links)[0]
        parts = [
            trimesh.Trimesh(v @ poses[i, :3, :3].T + poses[i, :3, 3], f, process=False)
            for i, (v, f) in enumerate(zip(verts, faces, strict=True))
        ]
        for s in shapes:
            if isinstance(s, Capsule):
                L = float(np.linalg.norm(s.b - s.a))
                m = trimesh.creation.capsule(height=max(L, 1e-6), radius=s.radius, count=[12, 12])
                m.apply_transform(_align(s.a, s.b))
            else:
                m = trimesh.creation.icosphere(2, s.radius)
                m.apply_translation(s.center)
            parts.append(m)
        mesh = trimesh.util.concatenate(parts + static)
        sc = o3d.t.geometry.RaycastingScene()
        sc.add_triangles(
            o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.faces.astype(np.uint32))
        )
        z = sc.cast_rays(rays_t)["t_hit"].numpy().reshape(cam.shape)  # rays have camera z = 1: t is depth
        times.append(time.perf_counter() - t0)
        ours = r.render(q, shapes)
        both = np.isfinite(z) & np.isfinite(ours)
        max_err = max(max_err, float(np.median(np.abs(z[both] - ours[both]))))
    return times, f"median |depth difference| to ours {max_err * 1e3:.2f} mm (phone box not drawn by Open3D)"


def _static_boxes(r):
    from hrieval.scene.shapes import Box
    from hrieval.scene.world import Table

    return [Table().shape(), Box("floor", np.array([0.5, 0.0, -0.76]), np.array([4.0, 4.0, 0.01])),
            Box("wall", np.array([0.5, 1.6, 0.5]), np.array([4.0, 0.01, 2.0]))]  # fmt: skip


def _T(c):
    T = np.eye(4)
    T[:3, 3] = c
    return T


def _align(a, b):
    """Transform taking trimesh's z-axis capsule (centred) onto segment a-b."""
    z = b - a
    n = np.linalg.norm(z)
    z = z / n if n > 1e-9 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = (a + b) / 2
    return T


def run_pipeline(scene: SenseScene, kind: str, frames):
    pipe = PerceptionPipeline(scene.checker, scene.camera, input=kind)
    for q, _, depth, cloud in frames:
        pipe.update(depth if kind == "depth" else cloud, q)
    return pipe


def octomap_cells(tree, pipe, shift: np.ndarray) -> set[int]:
    """Occupied OctoMap leaves inside the map's crop box, as flat indices of the map's cells."""
    spec = pipe.spec
    h = spec.resolution
    o = np.asarray(spec.origin)
    nx, ny, nz = spec.shape
    out: set[int] = set()
    lo, hi = pipe.crop_lo - shift, pipe.crop_hi - shift
    for leaf in tree.begin_leafs_bbx(lo, hi):
        c = np.asarray(leaf.getCoordinate(), dtype=float)
        node = tree.search(c)
        if node is None or not tree.isNodeOccupied(node):
            continue
        size = leaf.getSize()
        m = max(1, int(round(size / h)))
        offs = (np.arange(m) - (m - 1) / 2) * h
        for dx in offs:
            for dy in offs:
                for dz in offs:
                    p = c + np.array([dx, dy, dz]) + shift
                    i, j, k = np.floor((p - o) / h + 0.5).astype(int)
                    if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
                        out.add(int((i * ny + j) * nz + k))
    return out


def iou(a: set[int], b: set[int]) -> float:
    return len(a & b) / max(1, len(a | b))


def compare_octomap(scene: SenseScene, frames, n: int):
    try:
        import pyoctomap
    except ImportError as exc:
        print(f"\npyoctomap unavailable ({exc}); skipping the OctoMap comparison")
        return
    res = 0.02
    ours = {k: PerceptionPipeline(scene.checker, scene.camera, input=k) for k in ("depth", "pointcloud")}
    spec = ours["pointcloud"].spec
    face = np.asarray(spec.origin) - res / 2
    shift = face - np.floor(face / res) * res  # OctoMap faces at multiples of res; ours at multiples + shift
    trees = {"full cloud": pyoctomap.OcTree(res), "crop-box points only": pyoctomap.OcTree(res)}
    t_oct = {k: [] for k in trees}
    t_ours = {k: [] for k in ours}
    ious = {(k, t): [] for k in ours for t in trees}
    eye = scene.camera.eye
    for idx, (q, _, depth, cloud) in enumerate(frames[:n]):
        for k, pipe in ours.items():
            st = pipe.update(depth if k == "depth" else cloud, q)
            t_ours[k].append(st.total_s)
        pipe = ours["pointcloud"]
        # OctoMap gets the same points: world frame, self-filtered with our mask of this frame.
        xyz = cloud_to_xyz(cloud).astype(np.float64)
        ok = np.isfinite(xyz).all(axis=1)
        T = scene.camera.world_T_cam
        pts = xyz[ok] @ T[:3, :3].T + T[:3, 3]
        cells = pipe.occupancy.cell_of(pts)
        inside = np.all((cells >= 0) & (cells < np.asarray(spec.shape)), axis=1)
        flat = np.zeros(len(pts), dtype=np.int64)
        nx, ny, nz = spec.shape
        flat[inside] = (cells[inside, 0] * ny + cells[inside, 1]) * nz + cells[inside, 2]
        masked = np.zeros(len(pts), dtype=bool)
        masked[inside] = pipe.occupancy.mask[flat[inside]] != 0
        pts = pts[~masked]
        in_crop = np.all((pts >= pipe.crop_lo) & (pts <= pipe.crop_hi), axis=1)
        for name, tree in trees.items():
            p = pts if name == "full cloud" else pts[in_crop]
            t0 = time.perf_counter()
            tree.insertPointCloud(p - shift, eye - shift, max_range=-1, lazy_eval=False, discretize=True)
            t_oct[name].append(time.perf_counter() - t0)
        if idx % 5 == 4 or idx == n - 1:
            for name, tree in trees.items():
                oc = octomap_cells(tree, pipe, shift)
                for k, pp in ours.items():
                    ious[(k, name)].append(iou(oc, set(np.flatnonzero(pp.occupancy.occupied_flat).tolist())))
    print(f"\nOctoMap (pyoctomap {getattr(pyoctomap, '__version__', '?')}, insertPointCloud, discretize=True, 2 cm), "
          f"{n} frames; ours = full update (all stages incl. distance field + checker)")  # fmt: skip
    print(f"{'':34s} {'median ms':>10s} {'p95 ms':>8s}")
    skip = 3 if n > 6 else 0  # ours: compilation and the ray cache's build on frame 2 are one-offs
    t_ours = {k: t[skip:] for k, t in t_ours.items()}
    for name, t in t_oct.items():
        print(f"  OctoMap insert, {name:18s} {med_p95(t)}")
    for k, t in t_ours.items():
        print(f"  ours full update, {k:16s} {med_p95(t)}   (frames {skip + 1}-{n})")
    print("speed ratio (OctoMap insert / our full update, medians) and IoU of occupied cells in the crop box")
    for k in ours:
        for name in trees:
            r = np.median(t_oct[name]) / np.median(t_ours[k])
            v = ious[(k, name)]
            print(
                f"  ours {k:10s} vs OctoMap {name:20s}: {r:7.1f}x   "
                f"IoU last {v[-1]:.3f}  min {min(v):.3f}  mean {np.mean(v):.3f}"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiment", default="E2")
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--octomap-frames", type=int, default=15)
    ap.add_argument("--open3d-frames", type=int, default=10)
    args = ap.parse_args()
    t_start = time.perf_counter()
    scene = SenseScene(args.experiment, seed=0)
    warm = 3
    frames, t_render, t_sensor = make_frames(scene, args.frames + warm)
    cam = scene.camera
    print(f"experiment {args.experiment}, {cam.mode} {cam.shape[1]}x{cam.shape[0]}, {args.frames} frames "
          f"(+{warm} warm-up), robot meshes {scene.renderer.triangle_count} triangles")  # fmt: skip
    print(f"\nsynthetic rendering {'median ms':>10s} {'p95 ms':>8s}  fps (median)")
    print(f"  rasteriser (ours)  {med_p95(t_render[warm:])}  {1 / np.median(t_render[warm:]):6.0f}")
    print(f"  + noise + encoding {med_p95(t_sensor[warm:])}  {1 / np.median(t_sensor[warm:]):6.0f}")
    o3d_t, note = open3d_render(scene, frames[warm:], args.open3d_frames)
    if o3d_t:
        print(f"  Open3D raycasting  {med_p95(o3d_t)}  {1 / np.median(o3d_t):6.0f}   ({note})")
    else:
        print(f"  Open3D: {note}")
    for kind in ("depth", "pointcloud"):
        pipe = run_pipeline(scene, kind, frames)
        print(
            f"\n{kind} input: grid {pipe.spec.shape} at {pipe.spec.resolution * 100:.0f} cm, "
            f"aligned with the checker: {pipe.link.aligned}"
        )
        print(f"  {'stage':12s} {'median ms':>10s} {'p95 ms':>8s}")
        for s in pipe.log.summary(skip=warm):
            print(f"  {s.stage:12s} {s.median_ms:10.2f} {s.p95_ms:8.2f}")
        total = [f.total_s for f in pipe.log.processed[warm:]]
        print(f"  update rate {1 / np.median(total):.0f} Hz (paper: 0.4-1.96 Hz)")
        scene.checker.set_dynamic_field(None)
    compare_octomap(scene, frames[warm:], args.octomap_frames)
    print(f"\nbenchmark wall time {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
