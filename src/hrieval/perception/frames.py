"""Sensor frames as they arrive (a depth image, a PointCloud2-like cloud), their checks and their conversion.

A :class:`DepthFrame` carries the image buffer in one of the encodings of ``sensor_msgs/Image`` that depth
cameras publish: ``16UC1`` (uint16 millimetres; the Azure Kinect driver's native one) or ``32FC1`` (float32
metres). A :class:`CloudFrame` carries a ``sensor_msgs/PointCloud2``-style buffer (float32 x, y, z fields at
any offsets and point step) or an already converted (N, 3) array. Both carry the sensor's pose
``world_T_sensor`` and a time stamp.

No-returns: a depth pixel that is 0, negative, NaN or ±inf, and a cloud point with a non-finite coordinate
or at the sensor origin, carry no measurement: they are neither obstacles nor free space. A frame of the
wrong shape, dtype or encoding is rejected with a :class:`~hrieval.errors.PerceptionError` that says what is
accepted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrieval.errors import PerceptionError

#: Depth encodings accepted, with the dtype and the factor to metres.
DEPTH_ENCODINGS: dict[str, tuple[np.dtype, float]] = {
    "16UC1": (np.dtype(np.uint16), 1e-3),
    "32FC1": (np.dtype(np.float32), 1.0),
}
#: PointCloud2 datatype code of FLOAT32 (sensor_msgs/PointField).
FLOAT32 = 7


def _accepted() -> str:
    return ", ".join(f"{k} ({v[0].name}, {'mm' if v[1] != 1.0 else 'm'})" for k, v in DEPTH_ENCODINGS.items())


@dataclass(frozen=True)
class DepthFrame:
    """One depth image."""

    image: np.ndarray
    """(H, W) uint16 (16UC1, mm) or float32 (32FC1, m) depth."""
    encoding: str
    """"16UC1" or "32FC1"."""
    stamp_s: float = 0.0
    """Acquisition time, seconds."""
    world_T_sensor: np.ndarray | None = None
    """(4, 4) float64 optical frame in the world; None: the pipeline's camera pose."""

    def validate(self, shape: tuple[int, int]) -> None:
        """Raise PerceptionError unless the image is (H, W) = ``shape`` with its encoding's dtype."""
        if self.encoding not in DEPTH_ENCODINGS:
            raise PerceptionError(f"depth encoding {self.encoding!r} is not supported; accepted: {_accepted()}")
        dtype = DEPTH_ENCODINGS[self.encoding][0]
        img = self.image
        if not isinstance(img, np.ndarray) or img.dtype != dtype:
            got = img.dtype if isinstance(img, np.ndarray) else type(img).__name__
            raise PerceptionError(
                f"depth image with encoding {self.encoding} must have dtype {dtype.name}; got {got} "
                f"(accepted: {_accepted()})"
            )
        if img.shape != tuple(shape):
            raise PerceptionError(
                f"depth image must have shape (rows, columns) = {tuple(shape)} for this camera; got {img.shape}"
            )


def depth_to_metres(frame: DepthFrame, out: np.ndarray | None = None) -> np.ndarray:
    """(H*W,) float32 depth in metres of a validated frame, with every no-return set to 0.

    The "type conversion" stage of the depth input: 16UC1 millimetres are scaled; in 32FC1, NaN, ±inf and
    negative values become 0.
    """
    dtype, scale = DEPTH_ENCODINGS[frame.encoding]
    flat = frame.image.reshape(-1)
    if out is None:
        out = np.empty(flat.shape, dtype=np.float32)
    if scale != 1.0:
        np.multiply(flat, np.float32(scale), out=out, casting="unsafe")
    else:
        np.copyto(out, flat)
        bad = ~np.isfinite(out)
        bad |= out < 0
        out[bad] = 0.0
    return out


@dataclass(frozen=True)
class CloudFrame:
    """One point cloud: a PointCloud2-style byte buffer, or an (N, 3) array of points."""

    data: np.ndarray
    """(height * width * point_step,) uint8 buffer, or (N, 3) float32/float64 points."""
    fields: tuple[tuple[str, int, int], ...] = (("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32))
    """(name, byte offset, PointField datatype) of the fields in the buffer."""
    point_step: int = 16
    """Bytes per point in the buffer."""
    height: int = 1
    width: int = 0
    is_bigendian: bool = False
    stamp_s: float = 0.0
    world_T_sensor: np.ndarray | None = None
    """(4, 4) float64 pose of the cloud's frame in the world; None: the pipeline's camera pose."""

    @classmethod
    def from_points(cls, points: np.ndarray, *, stamp_s: float = 0.0, world_T_sensor=None) -> CloudFrame:
        return cls(np.asarray(points), stamp_s=stamp_s, world_T_sensor=world_T_sensor)


def cloud_to_xyz(frame: CloudFrame) -> np.ndarray:
    """(N, 3) float32 x, y, z of a cloud (a strided view when x, y, z are the first three floats of each
    point, else a copy): the "type conversion" stage of the point-cloud input.

    Accepts a little-endian buffer with FLOAT32 fields x, y, z (any offsets, any point step) or an (N, 3)
    float array; anything else is rejected naming what is accepted.
    """
    data = frame.data
    if not isinstance(data, np.ndarray):
        raise PerceptionError(f"cloud data must be a numpy array; got {type(data).__name__}")
    if data.ndim == 2:
        return _xyz_of_points(data)
    (ox, oy, oz), n, step = _buffer_layout(frame, data)
    if (ox, oy, oz) == (0, 4, 8) and step % 4 == 0:
        # The common layout: a strided (N, 3) float32 view, no copy (the crop reads it in place).
        return data.view(np.float32).reshape(n, step // 4)[:, :3]
    dtype = np.dtype({"names": ["x", "y", "z"], "formats": ["<f4"] * 3, "offsets": [ox, oy, oz], "itemsize": step})
    rec = data.view(dtype)
    out = np.empty((n, 3), dtype=np.float32)
    out[:, 0], out[:, 1], out[:, 2] = rec["x"], rec["y"], rec["z"]
    return out


def _xyz_of_points(data: np.ndarray) -> np.ndarray:
    """An (N, 3) float point array as float32, or the error naming what is accepted."""
    if data.shape[1] != 3 or data.dtype not in (np.float32, np.float64):
        raise PerceptionError(
            f"cloud points must be an (N, 3) float32/float64 array or a PointCloud2 byte buffer; "
            f"got shape {data.shape} dtype {data.dtype}"
        )
    return data if data.dtype == np.float32 else data.astype(np.float32)


def _buffer_layout(frame: CloudFrame, data: np.ndarray) -> tuple[tuple[int, int, int], int, int]:
    """Byte offsets of x, y, z, the number of points and the point step of a PointCloud2 buffer, checked
    against its fields and size (an error naming what is accepted otherwise)."""
    if data.dtype != np.uint8 or data.ndim != 1:
        raise PerceptionError(
            f"cloud buffer must be a 1-D uint8 array (PointCloud2 data) or (N, 3) float points; "
            f"got shape {data.shape} dtype {data.dtype}"
        )
    if frame.is_bigendian:
        raise PerceptionError("big-endian PointCloud2 is not supported; accepted: little-endian FLOAT32 x, y, z")
    offsets = _xyz_offsets(frame)
    n = frame.height * frame.width
    step = frame.point_step
    if step < 12 or data.size != n * step or any(o + 4 > step for o in offsets):
        raise PerceptionError(
            f"PointCloud2 buffer of {data.size} bytes does not match height*width*point_step = "
            f"{frame.height}*{frame.width}*{step}, or a field lies outside the point"
        )
    return offsets, n, step


def _xyz_offsets(frame: CloudFrame) -> tuple[int, int, int]:
    """Byte offsets of the FLOAT32 fields x, y, z of a PointCloud2, or the error listing the fields it has."""
    by_name = {name: (offset, dt) for name, offset, dt in frame.fields}
    missing = [n for n in "xyz" if n not in by_name]
    if missing or any(by_name[n][1] != FLOAT32 for n in "xyz"):
        got = ", ".join(f"{n}:{d}" for n, _, d in frame.fields)
        raise PerceptionError(f"PointCloud2 needs FLOAT32 (datatype 7) fields x, y, z; got fields {got or 'none'}")
    return by_name["x"][0], by_name["y"][0], by_name["z"][0]


def cloud_from_depth(depth_m: np.ndarray, rays_cam: np.ndarray, *, point_step: int = 16) -> np.ndarray:
    """PointCloud2 buffer (uint8) of the organised cloud of a depth image: x, y, z float32 in the optical
    frame at offsets 0, 4, 8 with ``point_step`` bytes per point; no-returns are NaN (is_dense = False).

    depth_m: (H*W,) float32 with 0 for no-returns; rays_cam: (H*W, 3) optical-frame rays with z = 1.
    """
    n = depth_m.shape[0]
    buf = np.zeros((n, point_step // 4), dtype=np.float32)
    d = np.where(depth_m > 0, depth_m, np.float32(np.nan))
    buf[:, :3] = rays_cam * d[:, None]
    return buf.view(np.uint8).reshape(-1)
