"""The depth camera: Azure Kinect depth modes, pinhole intrinsics and the camera's pose in the world.

Frames and conventions (as ROS ``sensor_msgs/CameraInfo`` and OpenCV): the optical frame has z forward,
x right, y down; pixel (row v, column u) looks along ``((u - cx) / fx, (v - cy) / fy, 1)`` in that frame, with
pixel centres at integer coordinates. ``world_T_cam`` (4, 4) maps optical-frame points to the world (the
robot's ``base_link`` frame). Depth is the z coordinate in the optical frame (not the ray length), metres.

Azure Kinect depth modes (Microsoft, "Azure Kinect DK hardware specifications"):

=================  ==========  ==========  =====  ================
mode               resolution  FoV (°)     fps    operating range
=================  ==========  ==========  =====  ================
NFOV_UNBINNED      640×576     75 × 65     30     0.50–3.86 m
NFOV_2X2BINNED     320×288     75 × 65     30     0.50–5.46 m
WFOV_2X2BINNED     512×512     120 × 120   30     0.25–2.88 m
WFOV_UNBINNED      1024×1024   120 × 120   15     0.25–2.21 m
=================  ==========  ==========  =====  ================

Intrinsics of a mode are the ideal pinhole of its nominal field of view, ``fx = (W/2) / tan(hfov/2)``,
``fy = (H/2) / tan(vfov/2)``, principal point at the image centre; recorded data bring their own
(``CameraModel.from_camera_info``). The WFOV modes' 120° are a fisheye in the real device; an ideal
pinhole of that field of view is used here.

Default pose (:func:`default_world_T_cam`): the camera stands to the robot's right (world -y), 1.45 m from
the robot–person axis and 1.05 m above the table top, looking at (0.35, 0, 0.15) — the middle of the space
between the robot base and the seated person — so the robot's whole reach above the table, the person's
arms and hands and the phone are in view, 1.2–2.2 m away (inside the NFOV range).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from hrieval.errors import PerceptionError, unknown_name

DepthModeName = Literal["NFOV_UNBINNED", "NFOV_2X2BINNED", "WFOV_2X2BINNED", "WFOV_UNBINNED"]


@dataclass(frozen=True)
class DepthMode:
    """One Azure Kinect depth mode."""

    name: str
    width: int
    """Image columns, pixels."""
    height: int
    """Image rows, pixels."""
    hfov_deg: float
    """Nominal horizontal field of view, degrees."""
    vfov_deg: float
    """Nominal vertical field of view, degrees."""
    fps: float
    """Frame rate, frames per second."""
    min_depth_m: float
    """Nearest depth the sensor reports, metres."""
    max_depth_m: float
    """Farthest depth the sensor reports, metres (farther surfaces read as 0, no return)."""


AZURE_KINECT_MODES: dict[str, DepthMode] = {
    m.name: m
    for m in (
        DepthMode("NFOV_UNBINNED", 640, 576, 75.0, 65.0, 30.0, 0.50, 3.86),
        DepthMode("NFOV_2X2BINNED", 320, 288, 75.0, 65.0, 30.0, 0.50, 5.46),
        DepthMode("WFOV_2X2BINNED", 512, 512, 120.0, 120.0, 30.0, 0.25, 2.88),
        DepthMode("WFOV_UNBINNED", 1024, 1024, 120.0, 120.0, 15.0, 0.25, 2.21),
    )
}


def depth_mode(name: str) -> DepthMode:
    key = name.strip().upper()
    if key not in AZURE_KINECT_MODES:
        raise PerceptionError(unknown_name("depth mode", name, AZURE_KINECT_MODES))
    return AZURE_KINECT_MODES[key]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth image (no distortion)."""

    width: int
    height: int
    fx: float
    """Focal length along image columns, pixels."""
    fy: float
    cx: float
    """Principal point column, pixels (pixel centres at integers)."""
    cy: float

    def __post_init__(self) -> None:
        ok_size = all(isinstance(v, (int, np.integer)) and v > 0 for v in (self.width, self.height))
        vals = (self.fx, self.fy, self.cx, self.cy)
        ok_k = all(isinstance(v, (int, float, np.number)) and np.isfinite(v) for v in vals)
        if not ok_size or not ok_k or not (self.fx > 0 and self.fy > 0):
            raise PerceptionError(
                f"camera intrinsics {self.width}x{self.height} px, fx={self.fx}, fy={self.fy}, cx={self.cx}, "
                f"cy={self.cy} are not usable; accepted: width and height > 0 pixels, finite fx > 0, fy > 0, cx, cy "
                "(a CameraInfo K of zeros or NaN, as an uncalibrated driver publishes, carries no camera)"
            )

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float, vfov_deg: float) -> Intrinsics:
        fx = (width / 2.0) / np.tan(np.radians(hfov_deg) / 2.0)
        fy = (height / 2.0) / np.tan(np.radians(vfov_deg) / 2.0)
        return cls(width, height, float(fx), float(fy), (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def pixel_rays(self) -> np.ndarray:
        """(H*W, 3) float64 optical-frame directions with z = 1, row-major over (row, column)."""
        u = (np.arange(self.width) - self.cx) / self.fx
        v = (np.arange(self.height) - self.cy) / self.fy
        out = np.empty((self.height, self.width, 3))
        out[:, :, 0] = u[None, :]
        out[:, :, 1] = v[:, None]
        out[:, :, 2] = 1.0
        return out.reshape(-1, 3)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """(4, 4) world_T_cam of an optical frame at ``eye`` looking at ``target`` (z forward, y down in the image)."""
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise PerceptionError(f"look_at: the view direction {z.tolist()} is parallel to up {list(up)}")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


#: Where the default camera stands and what it looks at (world frame, metres); see the module docstring.
DEFAULT_EYE = (0.35, -1.45, 1.05)
DEFAULT_TARGET = (0.35, 0.0, 0.15)


def default_world_T_cam() -> np.ndarray:
    return look_at(np.array(DEFAULT_EYE), np.array(DEFAULT_TARGET))


def check_pose(world_T_cam: np.ndarray) -> np.ndarray:
    try:
        T = np.asarray(world_T_cam, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PerceptionError(f"world_T_cam must be a (4, 4) homogeneous transform of numbers; {exc}") from None
    if T.shape != (4, 4) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise PerceptionError(f"world_T_cam must be a (4, 4) homogeneous transform; got shape {T.shape}")
    if not np.isfinite(T).all():
        raise PerceptionError("world_T_cam must be finite; got NaN or inf in the pose")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise PerceptionError("world_T_cam's rotation part is not a rotation matrix")
    return T


@dataclass(frozen=True)
class CameraModel:
    """A depth camera: intrinsics, pose in the world and the depth range it reports."""

    intrinsics: Intrinsics
    world_T_cam: np.ndarray = field(default_factory=default_world_T_cam)
    """(4, 4) float64 pose of the optical frame in the world."""
    min_depth_m: float = 0.5
    max_depth_m: float = 3.86
    fps: float = 30.0
    mode: str = "NFOV_UNBINNED"
    """Depth mode name, or "custom" for intrinsics read from a recording."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "world_T_cam", check_pose(self.world_T_cam))
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise PerceptionError(f"camera frame rate must be a finite number > 0 frames/s; got {self.fps}")
        if not (np.isfinite(self.max_depth_m) and 0 < self.min_depth_m < self.max_depth_m):
            raise PerceptionError(
                f"camera depth range must satisfy 0 < min < max; got {self.min_depth_m}, {self.max_depth_m}"
            )

    @classmethod
    def azure_kinect(cls, mode: str = "NFOV_UNBINNED", *, world_T_cam: np.ndarray | None = None) -> CameraModel:
        m = depth_mode(mode)
        return cls(
            Intrinsics.from_fov(m.width, m.height, m.hfov_deg, m.vfov_deg),
            default_world_T_cam() if world_T_cam is None else world_T_cam,
            m.min_depth_m,
            m.max_depth_m,
            m.fps,
            m.name,
        )

    @classmethod
    def from_camera_info(
        cls, K: np.ndarray, width: int, height: int, world_T_cam: np.ndarray, *, max_depth_m: float = 3.86
    ) -> CameraModel:
        """A camera from a CameraInfo's K (3x3 or 9 values) and image size (distortion is ignored).

        Raises PerceptionError for a K that is not 9 finite numbers with fx, fy > 0 (zeros: uncalibrated)."""
        try:
            K = np.asarray(K, dtype=float).reshape(3, 3)
        except (TypeError, ValueError):
            raise PerceptionError(
                f"camera matrix K must be 9 numbers (3x3, row-major); got {np.size(K)} values"
            ) from None
        intr = Intrinsics(int(width), int(height), K[0, 0], K[1, 1], K[0, 2], K[1, 2])
        return cls(intr, world_T_cam, 0.25, max_depth_m, 30.0, "custom")

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of a depth image."""
        return (self.intrinsics.height, self.intrinsics.width)

    @property
    def eye(self) -> np.ndarray:
        """(3,) world position of the optical centre."""
        return self.world_T_cam[:3, 3].copy()

    def world_rays(self) -> np.ndarray:
        """(H*W, 3) float64 world directions of the pixels, scaled so that depth d gives eye + d * ray."""
        return self.intrinsics.pixel_rays() @ self.world_T_cam[:3, :3].T

    def to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """(M, 3) optical-frame coordinates of world points (M, 3)."""
        R, t = self.world_T_cam[:3, :3], self.world_T_cam[:3, 3]
        return (np.asarray(points_world) - t) @ R

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest pixel (row, column) int64 and depth (metres) of world points (M, 3); rows/columns are -1
        for points behind the camera or outside the image."""
        pc = self.to_camera(points_world)
        z = pc[:, 2]
        intr = self.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.rint(intr.fx * pc[:, 0] / z + intr.cx)
            v = np.rint(intr.fy * pc[:, 1] / z + intr.cy)
        ok = (z > 1e-6) & (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height)
        rows = np.where(ok, v, -1).astype(np.int64)
        cols = np.where(ok, u, -1).astype(np.int64)
        return rows, cols, z

    def depth_interval(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per pixel (H*W,), the interval [tmin, tmax] of depths at which its ray is inside the world box
        [lo, hi] and the sensor's range (tmin > tmax where it never is)."""
        rays = self.world_rays()
        eye = self.eye
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (np.asarray(lo) - eye) / rays
            t2 = (np.asarray(hi) - eye) / rays
        tn = np.nanmax(np.minimum(t1, t2), axis=1)
        tf = np.nanmin(np.maximum(t1, t2), axis=1)
        tn = np.maximum(tn, self.min_depth_m)
        tf = np.minimum(tf, self.max_depth_m)
        return tn.astype(np.float32), tf.astype(np.float32)
