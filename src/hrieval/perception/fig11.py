"""The paper's Fig. 11 for one frame: the depth image, the occupancy map it produced (a 3-D render) and the
map overlaid on the camera image, written as one PNG (matplotlib, Agg).

The synthetic Azure Kinect delivers depth only, so "the camera image" is the depth frame shaded as a
grey-level image (near = bright); the overlay draws the centres of the occupied cells projected through the
frame's pinhole (:class:`~hrieval.perception.camera.CameraModel`), coloured by height, over it. The same
function draws a live run's last frame (:meth:`hrieval.live.perception_scene.PerceptionScene.write_figure`)
and the last frame of ``hrieval sense --figure`` (:func:`sense_figure`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np

from hrieval.perception.camera import CameraModel
from hrieval.perception.frames import DEPTH_ENCODINGS, DepthFrame
from hrieval.perception.occupancy import OccupancyGrid


@dataclass(frozen=True)
class FrameFigure:
    path: Path
    occupied_cells: int
    """Occupied cells drawn in the map and the overlay."""
    projected: int
    """Of those, the ones in front of the camera and inside the image."""
    stamp_s: float


def depth_metres(frame: DepthFrame) -> np.ndarray:
    """(H, W) float64 depth in metres, NaN where there is no return."""
    _, scale = DEPTH_ENCODINGS[frame.encoding]
    d = np.asarray(frame.image, dtype=np.float64) * float(scale)
    d[~np.isfinite(d) | (d <= 0)] = np.nan
    return d


def project(camera: CameraModel, points_world: np.ndarray, world_T_cam: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) world points -> (N, 3) (u, v, z_cam) through the pinhole; z_cam ≤ 0 behind the camera."""
    T = camera.world_T_cam if world_T_cam is None else np.asarray(world_T_cam, dtype=np.float64)
    p = (np.asarray(points_world, dtype=np.float64) - T[:3, 3]) @ T[:3, :3]
    k = camera.intrinsics
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = k.fx * p[:, 0] / z + k.cx
        v = k.fy * p[:, 1] / z + k.cy
    return np.stack([u, v, z], axis=1)


def write_frame_figure(
    camera: CameraModel, frame: DepthFrame, occupancy: OccupancyGrid, path: str | Path, *, title: str = ""
) -> FrameFigure:
    """Write the three panels of Fig. 11 for ``frame`` and the map ``occupancy`` after it, to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path).with_suffix(".png")
    depth = depth_metres(frame)
    centres = occupancy.occupied_centres()
    uvz = project(camera, centres, frame.world_T_sensor)
    H, W = depth.shape
    vis = (uvz[:, 2] > 0) & (uvz[:, 0] >= 0) & (uvz[:, 0] < W) & (uvz[:, 1] >= 0) & (uvz[:, 1] < H)
    fig = plt.figure(figsize=(15, 4.6))
    ax1 = fig.add_subplot(1, 3, 1)
    im = ax1.imshow(depth, cmap="viridis")
    fig.colorbar(im, ax=ax1, fraction=0.046, pad=0.02, label="depth (m)")
    ax1.set_title("depth image")
    ax1.set_axis_off()
    ax2 = fig.add_subplot(1, 3, 2, projection="3d")
    if len(centres):
        ax2.scatter(centres[:, 0], centres[:, 1], centres[:, 2], c=centres[:, 2], cmap="plasma", s=4, marker="s",
                    depthshade=False)  # fmt: skip
    spec = occupancy.spec
    lo, hi = np.asarray(spec.origin), np.asarray(spec.upper)
    ax2.set_xlim(lo[0], hi[0])
    ax2.set_ylim(lo[1], hi[1])
    ax2.set_zlim(lo[2], hi[2])
    ax2.set_box_aspect(tuple(hi - lo))
    ax2.set_xlabel("x (m)")
    ax2.set_ylabel("y (m)")
    ax2.set_zlabel("z (m)")
    ax2.scatter([0.0], [0.0], [0.0], c="k", s=30, marker="^")  # the robot base
    ax2.set_title(f"occupancy map: {len(centres)} occupied cells ({spec.resolution * 100:.0f} cm)")
    ax3 = fig.add_subplot(1, 3, 3)
    finite = np.isfinite(depth)
    shade = np.zeros_like(depth)
    if finite.any():
        near, far = np.nanpercentile(depth, 1), np.nanpercentile(depth, 99)
        shade[finite] = 1.0 - np.clip((depth[finite] - near) / max(far - near, 1e-6), 0.0, 1.0)
    ax3.imshow(shade, cmap="gray", vmin=0.0, vmax=1.0)
    if vis.any():
        ax3.scatter(uvz[vis, 0], uvz[vis, 1], c=centres[vis, 2], cmap="plasma", s=3, alpha=0.8)
    ax3.set_xlim(0, W)
    ax3.set_ylim(H, 0)
    ax3.set_title(f"overlay on the camera image: {int(vis.sum())} cells")
    ax3.set_axis_off()
    fig.suptitle(title or f"frame at {float(frame.stamp_s):.2f} s (Fig. 11)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return FrameFigure(path, int(len(centres)), int(vis.sum()), float(frame.stamp_s))


def sense_figure(
    path: str | Path, *, experiment: str = "E2", input: str = "depth", frames: int = 15, seed: int = 0
) -> FrameFigure:
    """Fig. 11 of the synthetic scene of ``hrieval sense``: ``frames`` frames through the ``input``
    pipeline, then the figure of the last one."""
    from hrieval.errors import PerceptionError
    from hrieval.perception.pipeline import INPUTS, InputKind, PerceptionPipeline
    from hrieval.perception.sense import SenseScene

    if input not in INPUTS:
        raise PerceptionError(f"unknown input {input!r}; valid inputs: {', '.join(INPUTS)}")
    if frames < 1:
        raise PerceptionError(f"the figure needs at least 1 frame; got {frames}")
    scene = SenseScene(experiment, seed=seed)
    pipe = PerceptionPipeline(scene.checker, scene.camera, input=cast(InputKind, input))  # checked above
    last = None
    for k in range(frames):
        _, q, _, depth = scene.frame(k)
        if depth is None:
            continue
        pipe.update(scene.sensor.cloud_frame(depth) if input != "depth" else depth, q)
        last = depth
    if last is None:
        raise PerceptionError(f"no frame of the {frames} arrived (all dropped); give more --frames")
    return write_frame_figure(scene.camera, last, pipe.occupancy, path,
                              title=f"{scene.experiment.name}, {input}: frame {frames - 1} (Fig. 11)")  # fmt: skip
