"""Robot description: a URDF loaded into a flat kinematic tree that batched kinematics can walk.

The default robot is the UR3 (CB series) of PyPI ``example-robot-data`` (``ur3_robot.urdf``, upstream
ros-industrial ``universal_robot``, BSD). Any other URDF can be given by path; ``package://`` mesh URIs are
resolved against the ``share`` folder of the cmeel prefix and against ``package_dirs``.

Frames: the model's root is the URDF root link (``world`` for the UR3 files, with ``base_link`` on it).
Units: metres, radians.

Parsing needs ``yourdfpy`` (which imports trimesh, networkx and much of SciPy: about 1 s of a one-off
``hrieval plan``), so a parsed model is pickled under ``$HRIEVAL_CACHE/robots`` (default
``~/.cache/hrieval``), keyed by the bytes of the URDF and SRDF files, the package folders, this module's
source and :data:`MODEL_CACHE_VERSION`. A cached model is the same object graph as a parsed one (same arrays bit for
bit), so kinematics give identical results; a changed file gives a new key, a missing mesh a re-parse.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import pickle
import site
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from hrieval.errors import RobotModelError

#: Robots the package knows by name; each maps to a URDF inside example-robot-data.
#: ``ur3`` is the joint-limited variant (every joint in [-pi, pi], as MoveIt's UR configs recommend);
#: ``ur3_full_range`` has the controller's ±2π on all joints but the elbow.
KNOWN_ROBOTS = {
    "ur3": "robots/ur_description/urdf/ur3_joint_limited_robot.urdf",
    "ur3_full_range": "robots/ur_description/urdf/ur3_robot.urdf",
    "ur5": "robots/ur_description/urdf/ur5_robot.urdf",
    "ur10": "robots/ur_description/urdf/ur10_robot.urdf",
}

#: Joint acceleration limits (rad/s^2) used where a URDF states none. UR's own controller caps joint
#: acceleration far higher; this is the conservative default of the ur_robot_driver MoveIt configs.
DEFAULT_ACCELERATION_LIMIT = np.pi

#: Bump when :class:`RobotModel` or the parsing below changes, so old cache files are not read.
MODEL_CACHE_VERSION = 1


def cache_dir() -> Path:
    """``$HRIEVAL_CACHE`` (default ``~/.cache/hrieval``): robot models, sphere fits, distance grids."""
    return Path(os.environ.get("HRIEVAL_CACHE", Path.home() / ".cache" / "hrieval"))


@dataclass(frozen=True)
class CollisionGeometry:
    """One collision element of a link."""

    kind: str
    """"mesh", "box", "cylinder" or "sphere"."""
    link_T_geom: np.ndarray
    """(4, 4) float64 pose of the geometry in its link's frame."""
    mesh_path: Path | None = None
    """Absolute path of the mesh file (kind == "mesh")."""
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Mesh scale factors."""
    size: tuple[float, ...] = ()
    """Box (x, y, z) size, cylinder (radius, length) or sphere (radius,), metres."""


@dataclass(frozen=True)
class RobotModel:
    """A robot as a kinematic tree of links in topological order (parents before children).

    ``link_parent[i]`` is the index of link ``i``'s parent (-1 for the root), ``parent_T_link[i]`` the fixed
    transform of its joint origin, and ``link_joint[i]`` the index in the joint vector ``q`` of the joint
    that moves it (-1 when the joint is fixed).
    """

    name: str
    urdf_path: Path
    joint_names: tuple[str, ...]
    """Actuated joints, in the order of the joint vector q."""
    lower: np.ndarray
    """(dof,) float64 lower position limits, rad (or m for prismatic joints)."""
    upper: np.ndarray
    """(dof,) float64 upper position limits."""
    velocity_limit: np.ndarray
    """(dof,) float64 velocity limits, rad/s."""
    acceleration_limit: np.ndarray
    """(dof,) float64 acceleration limits, rad/s^2 (URDF has none: DEFAULT_ACCELERATION_LIMIT)."""
    link_names: tuple[str, ...]
    link_parent: np.ndarray
    """(L,) int64 parent link index, -1 for the root."""
    parent_T_link: np.ndarray
    """(L, 4, 4) float64 fixed joint-origin transforms."""
    link_joint: np.ndarray
    """(L,) int64 index into q of the joint moving each link, -1 if fixed."""
    joint_axis: np.ndarray
    """(L, 3) float64 unit axis of each link's joint in the joint frame (zeros where fixed)."""
    joint_prismatic: np.ndarray
    """(L,) bool, True where the joint is prismatic."""
    collision: dict[str, tuple[CollisionGeometry, ...]] = field(default_factory=dict)
    """Collision geometry per link name (links without geometry are absent)."""
    disabled_pairs: frozenset[frozenset[str]] = frozenset()
    """Link pairs never checked for self-collision (adjacent links, SRDF ``disable_collisions``)."""
    fixed_joint_names: tuple[str, ...] = ()
    """URDF joints that do not move: fixed joints and actuated joints frozen by :mod:`hrieval.robot.srdf`."""
    frozen_positions: dict[str, float] = field(default_factory=dict)
    """Position of each actuated URDF joint frozen out of the joint vector (a gripper held open), rad or m."""
    tip_link: str = "tool0"
    """The link whose pose goals and TCP metrics refer to (SRDF end effector parent, or ``tool0``)."""
    group: str = ""
    """SRDF planning group the joint vector belongs to ("" for a URDF without SRDF)."""

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    def link_index(self, name: str) -> int:
        try:
            return self.link_names.index(name)
        except ValueError:
            raise RobotModelError(
                f"robot {self.name!r} has no link {name!r}; links: {', '.join(self.link_names)}"
            ) from None

    def within_bounds(self, q: np.ndarray) -> np.ndarray:
        """(N,) bool: each row of q (N, dof) lies within the position limits."""
        q = np.atleast_2d(q)
        inside: np.ndarray = np.all((q >= self.lower) & (q <= self.upper), axis=1)
        return inside

    def check_joint_array(self, q: np.ndarray) -> np.ndarray:
        """Return q as a (N, dof) float64 array, or raise saying which shape was given."""
        arr = np.asarray(q, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.dof:
            raise RobotModelError(
                f"joint array must have shape (N, {self.dof}) for robot {self.name!r} "
                f"(joints {', '.join(self.joint_names)}); got shape {np.shape(q)}"
            )
        return arr


def share_dir() -> Path:
    """The ``share`` folder of example-robot-data's cmeel prefix (where ``package://`` URIs point)."""
    for base in site.getsitepackages() + [site.getusersitepackages()]:
        candidate = Path(base) / "cmeel.prefix" / "share"
        if (candidate / "example-robot-data").is_dir():
            return candidate
    raise RobotModelError(
        "example-robot-data is not installed (needed for the default UR3 model): pip install example-robot-data"
    )


def resolve_robot_path(robot: str | Path) -> Path:
    """A known robot name (see KNOWN_ROBOTS) or a path to a URDF file."""
    if isinstance(robot, str) and robot.lower() in KNOWN_ROBOTS:
        return share_dir() / "example-robot-data" / KNOWN_ROBOTS[robot.lower()]
    path = Path(robot)
    if path.suffix.lower() != ".urdf" or not path.is_file():
        raise RobotModelError(
            f"robot {str(robot)!r} is neither a known robot name ({', '.join(sorted(KNOWN_ROBOTS))}) "
            f"nor an existing .urdf file"
        )
    return path


def _resolve_uri(uri: str, urdf_dir: Path, package_dirs: tuple[Path, ...]) -> Path:
    if uri.startswith("package://"):
        rel = uri[len("package://") :]
        for base in package_dirs:
            if (base / rel).exists():
                return base / rel
        raise RobotModelError(f"mesh {uri!r} not found under the package folders {', '.join(map(str, package_dirs))}")
    if uri.startswith("file://"):
        uri = uri[len("file://") :]
    path = Path(uri)
    return path if path.is_absolute() else urdf_dir / path


def _origin(matrix: np.ndarray | None) -> np.ndarray:
    return np.eye(4) if matrix is None else np.asarray(matrix, dtype=np.float64)


def _srdf_path(urdf_path: Path) -> Path | None:
    """The SRDF next to the URDF (../srdf/<name>.srdf or the UR3 gripper SRDF), if there is one."""
    stem = urdf_path.stem.replace("_robot", "").replace("_joint_limited", "")
    srdf_dir = urdf_path.parent.parent / "srdf"
    for candidate in (srdf_dir / f"{stem}.srdf", srdf_dir / f"{stem}_gripper.srdf"):
        if candidate.is_file():
            return candidate
    return None


def _srdf_disabled(urdf_path: Path) -> set[frozenset[str]]:
    """disable_collisions pairs of the SRDF next to the URDF (see :func:`_srdf_path`)."""
    import xml.etree.ElementTree as ET

    srdf = _srdf_path(urdf_path)
    if srdf is None:
        return set()
    root = ET.parse(srdf).getroot()
    pairs: set[frozenset[str]] = set()
    for el in root.iter("disable_collisions"):
        link1, link2 = el.get("link1"), el.get("link2")
        if link1 is not None and link2 is not None:  # a pair missing a link names no link pair to disable
            pairs.add(frozenset((link1, link2)))
    return pairs


def _model_cache_path(robot: str | Path, path: Path, dirs: tuple[Path, ...]) -> Path:
    h = hashlib.sha256()
    h.update(repr((MODEL_CACHE_VERSION, str(robot), str(path.resolve()), [str(d) for d in dirs])).encode())
    h.update(Path(__file__).read_bytes())  # a change of this module (the model's fields, the parsing) is a new key
    h.update(path.read_bytes())
    srdf = _srdf_path(path)
    if srdf is not None:
        h.update(str(srdf).encode() + srdf.read_bytes())
    return cache_dir() / "robots" / f"{path.stem}-{h.hexdigest()[:24]}.pkl"


def _read_cached(cache: Path) -> RobotModel | None:
    """The model pickled at ``cache``, or None when absent, unreadable or naming a mesh that is gone."""
    try:
        with cache.open("rb") as f:
            model = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, TypeError, ValueError):
        return None
    if not isinstance(model, RobotModel):
        return None
    meshes = (g.mesh_path for geoms in model.collision.values() for g in geoms if g.mesh_path is not None)
    return model if all(m.is_file() for m in meshes) else None


def _write_cached(cache: Path, model: RobotModel) -> None:
    """Store ``model`` at ``cache`` atomically; a cache that cannot be written is skipped silently."""
    with contextlib.suppress(OSError):
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_name(f"{cache.stem}.{os.getpid()}.tmp")
        with tmp.open("wb") as f:
            pickle.dump(model, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, cache)


@cache
def load_robot(robot: str | Path = "ur3", *, package_dirs: tuple[Path, ...] = (), use_cache: bool = True) -> RobotModel:
    """Load a robot by known name or URDF path into a :class:`RobotModel`.

    With ``use_cache`` the parsed model is read from / written to ``$HRIEVAL_CACHE/robots`` (see the module
    docstring); ``use_cache=False`` always parses the URDF.

    Raises :class:`RobotModelError` naming the file and the problem when the URDF does not parse, has an
    unsupported joint type, or references meshes that do not exist.
    """
    path = resolve_robot_path(robot)
    dirs = tuple(Path(p) for p in package_dirs)
    with contextlib.suppress(RobotModelError):
        dirs = dirs + (share_dir(),)
    if not use_cache:
        return _parse_robot(robot, path, dirs)
    cache = _model_cache_path(robot, path, dirs)
    model = _read_cached(cache)
    if model is None:
        model = _parse_robot(robot, path, dirs)
        _write_cached(cache, model)
    return model


def _parse_robot(robot: str | Path, path: Path, dirs: tuple[Path, ...]) -> RobotModel:
    """Parse the URDF at ``path`` (with yourdfpy) into a :class:`RobotModel`."""
    urdf = _load_urdf(path)
    joints = urdf.robot.joints
    order, child_of = _tree_order(path, urdf.robot.links, joints)
    actuated = _actuated_joints(path, joints, order)
    tree = _tree_arrays(order, child_of, {j.name: i for i, j in enumerate(actuated)})
    lower, upper, vel = _joint_limits(actuated)
    collision = _collision_geometry(path, urdf.robot.links, dirs)
    return RobotModel(
        name=urdf.robot.name if not isinstance(robot, str) or robot.lower() not in KNOWN_ROBOTS else robot.lower(),
        urdf_path=path,
        joint_names=tuple(j.name for j in actuated),
        lower=lower,
        upper=upper,
        velocity_limit=vel,
        acceleration_limit=np.full(len(actuated), DEFAULT_ACCELERATION_LIMIT),
        link_names=tuple(order),
        link_parent=tree.link_parent,
        parent_T_link=tree.parent_T_link,
        link_joint=tree.link_joint,
        joint_axis=tree.joint_axis,
        joint_prismatic=tree.joint_prismatic,
        collision=collision,
        disabled_pairs=frozenset(tree.adjacent | _srdf_disabled(path)),
        fixed_joint_names=tuple(j.name for j in joints if j.type == "fixed"),
    )


def _load_urdf(path: Path) -> Any:
    """The yourdfpy URDF at ``path`` (no meshes loaded), or a one-line error when it does not load or has no links."""
    import yourdfpy

    try:
        urdf = yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy/lxml raise many kinds
        raise RobotModelError(f"cannot load URDF {path}: {exc}") from exc
    if not urdf.robot.links:
        raise RobotModelError(f"URDF {path} defines no links")
    return urdf


def _tree_order(path: Path, links: list[Any], joints: list[Any]) -> tuple[list[str], dict[str, Any]]:
    """Link names depth first from the single root (parents before children), and the joint above each child link."""
    child_of = {j.child: j for j in joints}
    children: dict[str, list[Any]] = {}  # yourdfpy joints
    for j in joints:
        children.setdefault(j.parent, []).append(j)
    roots = [link.name for link in links if link.name not in child_of]
    if len(roots) != 1:
        raise RobotModelError(f"URDF {path} must have exactly one root link; found {roots}")

    order: list[str] = []
    stack = [roots[0]]
    while stack:
        name = stack.pop()
        order.append(name)
        stack.extend(j.child for j in reversed(children.get(name, [])))
    return order, child_of


_ACTUATED = ("revolute", "continuous", "prismatic")


def _actuated_joints(path: Path, joints: list[Any], order: list[str]) -> list[Any]:
    """The moving joints in the order of the joint vector; an error for unsupported joint types and mimic joints."""
    actuated = [j for j in joints if j.type in _ACTUATED]
    unsupported = [f"{j.name} ({j.type})" for j in joints if j.type not in (*_ACTUATED, "fixed")]
    if unsupported:
        raise RobotModelError(
            f"URDF {path}: unsupported joint types {', '.join(unsupported)}; supported: revolute, continuous, "
            "prismatic, fixed"
        )
    if any(j.mimic is not None for j in actuated):
        raise RobotModelError(f"URDF {path}: mimic joints are not supported")
    # Keep the joint vector in the URDF's order of actuated joints along the tree walk.
    actuated.sort(key=lambda j: order.index(j.child))
    return actuated


@dataclass(frozen=True)
class _TreeArrays:
    """Per-link arrays of :class:`RobotModel` (see its fields) and the adjacent link pairs."""

    link_parent: np.ndarray
    parent_T_link: np.ndarray
    link_joint: np.ndarray
    joint_axis: np.ndarray
    joint_prismatic: np.ndarray
    adjacent: set[frozenset[str]]


def _tree_arrays(order: list[str], child_of: dict[str, Any], jindex: dict[str, int]) -> _TreeArrays:
    """Parent index, joint origin, joint index, axis and kind of every link of ``order``."""
    L = len(order)
    tree = _TreeArrays(
        link_parent=np.full(L, -1, dtype=np.int64),
        parent_T_link=np.tile(np.eye(4), (L, 1, 1)),
        link_joint=np.full(L, -1, dtype=np.int64),
        joint_axis=np.zeros((L, 3)),
        joint_prismatic=np.zeros(L, dtype=bool),
        adjacent=set(),
    )
    for i, name in enumerate(order):
        j = child_of.get(name)
        if j is None:
            continue
        tree.link_parent[i] = order.index(j.parent)
        tree.parent_T_link[i] = _origin(j.origin)
        tree.adjacent.add(frozenset((j.parent, j.child)))
        if j.name in jindex:
            tree.link_joint[i] = jindex[j.name]
            axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
            tree.joint_axis[i] = axis / np.linalg.norm(axis)
            tree.joint_prismatic[i] = j.type == "prismatic"
    return tree


def _joint_limits(actuated: list[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower, upper and velocity limits of the actuated joints (±pi and pi rad/s where the URDF gives none)."""
    lower, upper, vel = [], [], []
    for j in actuated:
        lim = j.limit
        if j.type == "continuous" or lim is None or lim.lower is None or lim.upper is None:
            lo, hi = -np.pi, np.pi
        else:
            lo, hi = float(lim.lower), float(lim.upper)
        lower.append(lo)
        upper.append(hi)
        vel.append(float(lim.velocity) if lim is not None and lim.velocity else np.pi)
    return np.array(lower), np.array(upper), np.array(vel)


def _collision_geometry(
    path: Path, links: list[Any], dirs: tuple[Path, ...]
) -> dict[str, tuple[CollisionGeometry, ...]]:
    """Collision elements per link name (links without any are absent); an error for a mesh file that is missing."""
    collision: dict[str, tuple[CollisionGeometry, ...]] = {}
    for link in links:
        geoms = [geom for c in link.collisions if (geom := _geometry(path, link.name, c, dirs)) is not None]
        if geoms:
            collision[link.name] = tuple(geoms)
    return collision


def _geometry(path: Path, link: str, c: Any, dirs: tuple[Path, ...]) -> CollisionGeometry | None:
    """One yourdfpy collision element as a :class:`CollisionGeometry` (None for a kind without geometry)."""
    g = c.geometry
    T = _origin(c.origin)
    if g.mesh is not None:
        mesh_path = _resolve_uri(g.mesh.filename, path.parent, dirs)
        if not mesh_path.is_file():
            raise RobotModelError(f"URDF {path}: mesh {mesh_path} of link {link!r} does not exist")
        scale = g.mesh.scale if g.mesh.scale is not None else (1.0, 1.0, 1.0)
        scale = tuple(np.broadcast_to(np.asarray(scale, dtype=float), (3,)).tolist())
        return CollisionGeometry("mesh", T, mesh_path=mesh_path, scale=scale)
    if g.box is not None:
        return CollisionGeometry("box", T, size=tuple(map(float, g.box.size)))
    if g.cylinder is not None:
        return CollisionGeometry("cylinder", T, size=(float(g.cylinder.radius), float(g.cylinder.length)))
    if g.sphere is not None:
        return CollisionGeometry("sphere", T, size=(float(g.sphere.radius),))
    return None
