"""MoveIt planning scenes and motion plan requests: ``moveit_msgs/PlanningScene`` YAML, the ``.scene`` text
format that RViz's Motion Planning panel exports, and ``moveit_msgs/MotionPlanRequest`` YAML.

Frames: every pose is taken in the planning frame = the robot model's root link (``world`` / ``offset_link``
in the MotionBenchMaker files), unless its ``header.frame_id`` names a frame of ``fixed_frame_transforms``.
An object's primitive poses are composed with the object's ``pose`` when it has one (MoveIt >= 1.1 semantics).
Quaternions are (x, y, z, w). Dimensions follow ``shape_msgs/SolidPrimitive``: box [x, y, z], cylinder
[height, radius], sphere [radius].

Errors name the file and the field (``world.collision_objects[3].primitives[0].dimensions``) and are
:class:`~hrieval.errors.SceneError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hrieval.errors import SceneError
from hrieval.scene.shapes import Box, Cylinder, Mesh, Shape, Sphere
from hrieval.scene.world import World


@dataclass(frozen=True)
class CollisionObject:
    """One world object: its id and its shapes in the planning frame."""

    id: str
    shapes: tuple[Shape, ...]


@dataclass(frozen=True)
class PlanningScene:
    """The parts of a MoveIt planning scene hrieval uses."""

    path: Path
    name: str
    objects: tuple[CollisionObject, ...]
    joint_state: dict[str, float] = field(default_factory=dict)
    """``robot_state.joint_state`` name -> position."""
    allowed: frozenset[frozenset[str]] = frozenset()
    """Pairs the allowed collision matrix allows to touch (entries that are ``true``)."""
    frame_transforms: dict[str, np.ndarray] = field(default_factory=dict)
    """``fixed_frame_transforms``: child frame id -> (4, 4) planning_frame_T_child."""

    def world(self, *, extra: tuple[Shape, ...] = (), robot_links: tuple[str, ...] = ()) -> World:
        """The scene's obstacles (plus ``extra``, e.g. a person's capsules) as a :class:`World`.

        An object the allowed collision matrix allows against every link in ``robot_links`` is left out (it can
        never make a state invalid); one allowed against only some links cannot be expressed by the checker's
        single distance field and is an error.
        """
        shapes: list[Shape] = []
        for obj in self.objects:
            if robot_links:
                allowed = [link for link in robot_links if frozenset((obj.id, link)) in self.allowed]
                if len(allowed) == len(robot_links):
                    continue
                if allowed:
                    raise SceneError(
                        f"scene {self.path}: allowed_collision_matrix allows object {obj.id!r} against some links "
                        f"only ({', '.join(allowed)}); accepted: an object allowed against all links or none"
                    )
            shapes.extend(obj.shapes)
        return World(
            shapes=(*shapes, *extra),
            description={"scene": str(self.path), "name": self.name, "objects": [o.id for o in self.objects]},
        )


@dataclass(frozen=True)
class PoseTarget:
    """A pose goal: ``link`` within ``position_tolerance`` (m) of ``position`` and ``orientation_tolerance``
    (rad, largest of the three axis tolerances) of ``orientation_xyzw``."""

    link: str
    position: np.ndarray
    orientation_xyzw: np.ndarray
    position_tolerance: float
    orientation_tolerance: float


@dataclass(frozen=True)
class MotionRequest:
    """The parts of a ``moveit_msgs/MotionPlanRequest`` hrieval uses."""

    path: Path
    group: str
    start: dict[str, float]
    """``start_state.joint_state`` name -> position (gripper joints included)."""
    joint_goal: dict[str, float] | None
    """Joint name -> position of ``goal_constraints[0].joint_constraints`` (None for a pose goal)."""
    joint_tolerance: float
    """Largest tolerance (above and below) of the joint constraints, rad."""
    pose_goal: PoseTarget | None
    planner_id: str
    allowed_planning_time: float
    """Seconds."""

    def vector(self, names: tuple[str, ...], values: dict[str, float], what: str) -> np.ndarray:
        """(len(names),) float64 positions of ``names`` from ``values``; SceneError naming the missing joints."""
        missing = [n for n in names if n not in values]
        if missing:
            raise SceneError(f"request {self.path}: {what} lacks joints {', '.join(missing)}")
        return np.array([float(values[n]) for n in names])


# -- helpers -------------------------------------------------------------------------------------------


def _parse_yaml(text: str, path: Path, kind: str) -> dict[str, Any]:
    import yaml

    try:
        data = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as exc:
        raise SceneError(f"{kind} {path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise SceneError(f"{kind} {path}: expected a mapping at the top level, got {type(data).__name__}")
    return data


def _read(path: Path, kind: str) -> str:
    if not path.is_file():
        raise SceneError(f"{kind} {path} does not exist")
    return path.read_text()


class _Ctx:
    def __init__(self, path: Path, kind: str) -> None:
        self.path, self.kind = path, kind

    def fail(self, where: str, what: str) -> SceneError:
        return SceneError(f"{self.kind} {self.path}: {where}: {what}")

    def numbers(self, value: Any, where: str, n: int | None = None) -> np.ndarray:
        try:
            arr = np.asarray(value, dtype=np.float64).ravel()
        except (TypeError, ValueError):
            raise self.fail(where, f"expected numbers, got {value!r}") from None
        if n is not None and len(arr) != n:
            raise self.fail(where, f"expected {n} numbers, got {len(arr)}")
        if not np.all(np.isfinite(arr)):
            raise self.fail(where, "numbers must be finite")
        return arr

    def mapping(self, value: Any, where: str) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a mapping, got {type(value).__name__}")
        return value

    def sequence(self, value: Any, where: str) -> list[Any]:
        if value is None:
            return []
        if not isinstance(value, list):
            raise self.fail(where, f"expected a list, got {type(value).__name__}")
        return value

    def pose(self, value: Any, where: str) -> np.ndarray:
        """(4, 4) from a geometry_msgs/Pose (position + orientation, or translation + rotation)."""
        m = self.mapping(value, where)
        pos = m.get("position", m.get("translation", [0.0, 0.0, 0.0]))
        quat = m.get("orientation", m.get("rotation", [0.0, 0.0, 0.0, 1.0]))
        p = self.numbers(_xyz(pos), f"{where}.position", 3)
        q = self.numbers(_xyzw(quat), f"{where}.orientation", 4)
        norm = float(np.linalg.norm(q))
        if norm < 1e-9:
            raise self.fail(f"{where}.orientation", "quaternion has zero length")
        T = np.eye(4)
        T[:3, :3] = _quat_matrix(q / norm)
        T[:3, 3] = p
        return T


def _xyz(v: Any) -> Any:
    return [v.get("x", 0.0), v.get("y", 0.0), v.get("z", 0.0)] if isinstance(v, dict) else v


def _xyzw(v: Any) -> Any:
    return [v.get("x", 0.0), v.get("y", 0.0), v.get("z", 0.0), v.get("w", 1.0)] if isinstance(v, dict) else v


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def primitive_shape(kind: str, dims: np.ndarray, T: np.ndarray, name: str, ctx: _Ctx, where: str) -> Shape:
    """A MoveIt SolidPrimitive (``kind``, ``dims`` in shape_msgs order) at pose T (4, 4)."""
    need = {"box": 3, "cylinder": 2, "sphere": 1}
    if kind not in need:
        raise ctx.fail(f"{where}.type", f"unsupported primitive {kind!r}; accepted: box, cylinder, sphere")
    if len(dims) != need[kind]:
        raise ctx.fail(f"{where}.dimensions", f"a {kind} takes {need[kind]} dimensions, got {len(dims)}")
    if np.any(dims <= 0):
        raise ctx.fail(f"{where}.dimensions", f"dimensions must be positive, got {dims.tolist()}")
    if kind == "box":
        return Box(name, T[:3, 3].copy(), dims / 2.0, T[:3, :3].copy())
    if kind == "cylinder":
        return Cylinder(name, T[:3, 3].copy(), float(dims[1]), float(dims[0]), T[:3, :3].copy())
    return Sphere(name, T[:3, 3].copy(), float(dims[0]))


def _frame(ctx: _Ctx, header: Any, frames: dict[str, np.ndarray], where: str) -> np.ndarray:
    frame = str(ctx.mapping(header, f"{where}.header").get("frame_id", "") or "").lstrip("/")
    if frame in frames:
        return frames[frame]
    if frame not in ("", *_ROOT_NAMES):
        raise ctx.fail(
            f"{where}.header.frame_id",
            f"unknown frame {frame!r}; accepted: '', 'world', or a child_frame_id of fixed_frame_transforms "
            f"({', '.join(sorted(frames)) or 'none'})",
        )
    return np.eye(4)


_ROOT_NAMES = ("world", "map", "base", "offset_link", "panda_link0")


def _collision_object(ctx: _Ctx, raw: Any, frames: dict[str, np.ndarray], where: str) -> CollisionObject:
    obj = ctx.mapping(raw, where)
    oid = obj.get("id")
    if not isinstance(oid, str) or not oid:
        raise ctx.fail(f"{where}.id", "each collision object needs a non-empty string id")
    op = obj.get("operation", 0)
    if op not in (0, "add", "ADD", b"\x00"):
        raise ctx.fail(f"{where}.operation", f"only ADD (0) is accepted, got {op!r}")
    base = _frame(ctx, obj.get("header"), frames, where)
    if "pose" in obj and obj["pose"] is not None:
        base = base @ ctx.pose(obj["pose"], f"{where}.pose")
    shapes = _object_primitives(ctx, obj, base, oid, where) + _object_meshes(ctx, obj, base, oid, where)
    if obj.get("planes"):
        raise ctx.fail(f"{where}.planes", "plane obstacles are not supported; accepted: primitives, meshes")
    return CollisionObject(oid, tuple(shapes))


def _object_primitives(ctx: _Ctx, obj: dict[str, Any], base: np.ndarray, oid: str, where: str) -> list[Shape]:
    """The SolidPrimitives of a collision object, each at ``base`` @ its primitive pose."""
    prims = ctx.sequence(obj.get("primitives"), f"{where}.primitives")
    poses = ctx.sequence(obj.get("primitive_poses"), f"{where}.primitive_poses")
    if len(prims) != len(poses):
        raise ctx.fail(f"{where}.primitive_poses", f"{len(poses)} poses for {len(prims)} primitives")
    shapes: list[Shape] = []
    for k, (prim, pose) in enumerate(zip(prims, poses, strict=True)):
        w = f"{where}.primitives[{k}]"
        p = ctx.mapping(prim, w)
        kind = p.get("type")
        kind = {1: "box", 2: "sphere", 3: "cylinder"}.get(kind, kind) if isinstance(kind, int) else kind
        dims = ctx.numbers(p.get("dimensions", []), f"{w}.dimensions")
        T = base @ ctx.pose(pose, f"{where}.primitive_poses[{k}]")
        shapes.append(primitive_shape(str(kind).lower(), dims, T, f"{oid}/{k}", ctx, w))
    return shapes


def _object_meshes(ctx: _Ctx, obj: dict[str, Any], base: np.ndarray, oid: str, where: str) -> list[Shape]:
    """The meshes of a collision object, their vertices moved to ``base`` @ their mesh pose."""
    meshes = ctx.sequence(obj.get("meshes"), f"{where}.meshes")
    mposes = ctx.sequence(obj.get("mesh_poses"), f"{where}.mesh_poses")
    if len(meshes) != len(mposes):
        raise ctx.fail(f"{where}.mesh_poses", f"{len(mposes)} poses for {len(meshes)} meshes")
    shapes: list[Shape] = []
    for k, (mesh, pose) in enumerate(zip(meshes, mposes, strict=True)):
        w = f"{where}.meshes[{k}]"
        m = ctx.mapping(mesh, w)
        verts = np.array([ctx.numbers(_xyz(v), f"{w}.vertices", 3) for v in ctx.sequence(m.get("vertices"), w)])
        tris = [t.get("vertex_indices") if isinstance(t, dict) else t for t in ctx.sequence(m.get("triangles"), w)]
        faces = np.array([ctx.numbers(t, f"{w}.triangles", 3) for t in tris], dtype=np.int64).reshape(-1, 3)
        if len(verts) == 0 or len(faces) == 0 or faces.min() < 0 or faces.max() >= len(verts):
            raise ctx.fail(w, "a mesh needs vertices and triangles whose indices lie in range")
        T = base @ ctx.pose(pose, f"{where}.mesh_poses[{k}]")
        shapes.append(Mesh(f"{oid}/m{k}", verts @ T[:3, :3].T + T[:3, 3], faces))
    return shapes


def _joint_state(ctx: _Ctx, raw: Any, where: str) -> dict[str, float]:
    js = ctx.mapping(ctx.mapping(raw, where).get("joint_state"), f"{where}.joint_state")
    names = ctx.sequence(js.get("name"), f"{where}.joint_state.name")
    pos = ctx.numbers(js.get("position", []), f"{where}.joint_state.position")
    if len(names) != len(pos):
        raise ctx.fail(f"{where}.joint_state", f"{len(names)} names for {len(pos)} positions")
    return {str(n): float(v) for n, v in zip(names, pos, strict=True)}


def load_planning_scene(path: str | Path) -> PlanningScene:
    """Parse a ``moveit_msgs/PlanningScene`` YAML file (see the module docstring for frames and units)."""
    return parse_planning_scene(_read(Path(path), "scene"), source=path)


def parse_planning_scene(text: str, *, source: str | Path = "<text>") -> PlanningScene:
    """Parse ``moveit_msgs/PlanningScene`` YAML text; ``source`` names it in errors."""
    path = Path(source)
    ctx = _Ctx(path, "scene")
    data = _parse_yaml(text, path, "scene")
    frames = _frame_transforms(ctx, data.get("fixed_frame_transforms"))
    allowed = _allowed_pairs(ctx, data.get("allowed_collision_matrix"))
    objects = _collision_objects(ctx, data.get("world"), frames)
    state = _joint_state(ctx, data.get("robot_state"), "robot_state") if data.get("robot_state") else {}
    return PlanningScene(path, str(data.get("name", "") or ""), objects, state, frozenset(allowed), frames)


def _frame_transforms(ctx: _Ctx, raw: Any) -> dict[str, np.ndarray]:
    """``fixed_frame_transforms``: child frame id -> (4, 4) planning_frame_T_child."""
    frames: dict[str, np.ndarray] = {}
    for k, tf in enumerate(ctx.sequence(raw, "fixed_frame_transforms")):
        w = f"fixed_frame_transforms[{k}]"
        tf = ctx.mapping(tf, w)
        child = str(tf.get("child_frame_id", "")).lstrip("/")
        if not child:
            raise ctx.fail(f"{w}.child_frame_id", "missing")
        frames[child] = ctx.pose(tf.get("transform"), f"{w}.transform")
    return frames


def _allowed_pairs(ctx: _Ctx, raw: Any) -> set[frozenset[str]]:
    """The pairs an ``allowed_collision_matrix`` allows to touch (its ``true`` entries off the diagonal)."""
    acm = ctx.mapping(raw, "allowed_collision_matrix")
    names = [str(n) for n in ctx.sequence(acm.get("entry_names"), "allowed_collision_matrix.entry_names")]
    rows = ctx.sequence(acm.get("entry_values"), "allowed_collision_matrix.entry_values")
    if len(rows) != len(names):
        raise ctx.fail("allowed_collision_matrix.entry_values", f"{len(rows)} rows for {len(names)} entry_names")
    allowed: set[frozenset[str]] = set()
    for i, row in enumerate(rows):
        row = ctx.sequence(row, f"allowed_collision_matrix.entry_values[{i}]")
        if len(row) != len(names) or not all(isinstance(v, bool) for v in row):
            raise ctx.fail(
                f"allowed_collision_matrix.entry_values[{i}]", f"expected {len(names)} true/false values, got {row!r}"
            )
        allowed.update(frozenset((names[i], names[j])) for j, v in enumerate(row) if v and j != i)
    return allowed


def _collision_objects(ctx: _Ctx, raw: Any, frames: dict[str, np.ndarray]) -> tuple[CollisionObject, ...]:
    """``world.collision_objects``, whose ids must differ."""
    world = ctx.mapping(raw, "world")
    objects = tuple(
        _collision_object(ctx, o, frames, f"world.collision_objects[{k}]")
        for k, o in enumerate(ctx.sequence(world.get("collision_objects"), "world.collision_objects"))
    )
    ids = [o.id for o in objects]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ctx.fail("world.collision_objects", f"duplicate ids {dup}")
    return objects


def load_scene_text(path: str | Path) -> PlanningScene:
    """Parse MoveIt's ``.scene`` text (RViz Motion Planning panel > Scene Objects > Export).

    The first line is the scene name; a trailing ``+`` marks the format of MoveIt >= 1.1 (each object has
    its own pose and a subframe list). Each object is ``* id``, [pose], the shape count, then per shape the
    type (box / sphere / cylinder / mesh), its dimensions (box x y z; sphere r; cylinder radius length; mesh
    vertex and triangle counts, vertices, triangles), its pose (x y z, then qx qy qz qw) and a colour
    (r g b a); ``.`` ends the file.
    """
    path = Path(path)
    ctx = _Ctx(path, "scene")
    if not path.is_file():
        raise SceneError(f"scene {path} does not exist")
    lines = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
    if not lines:
        raise ctx.fail("line 1", "empty file; expected the scene name")
    new_format = lines[0].endswith("+")
    reader = _SceneLines(ctx, lines)
    objects = []
    while reader.more():
        objects.append(_text_object(reader, new_format))
    return PlanningScene(path, lines[0].rstrip("+"), tuple(objects))


class _SceneLines:
    """The non-empty lines of a ``.scene`` file after its name, read one after the other; errors name the line."""

    def __init__(self, ctx: _Ctx, lines: list[str]) -> None:
        self.ctx, self.lines, self.pos = ctx, lines, 1

    def more(self) -> bool:
        """Whether an object follows (the file goes on and is not at its closing ``.``)."""
        return self.pos < len(self.lines) and self.lines[self.pos] != "."

    def take(self, what: str) -> str:
        if self.pos >= len(self.lines):
            raise self.ctx.fail(f"line {self.pos + 1}", f"file ends where {what} was expected")
        self.pos += 1
        return self.lines[self.pos - 1]

    def nums(self, what: str, n: int) -> np.ndarray:
        line = self.pos + 1
        return self.ctx.numbers(self.take(what).split(), f"line {line} ({what})", n)

    def pose(self, what: str) -> np.ndarray:
        p = self.nums(f"{what} position", 3)
        q = self.nums(f"{what} orientation", 4)
        return self.ctx.pose({"position": p.tolist(), "orientation": q.tolist()}, what)


def _text_object(r: _SceneLines, new_format: bool) -> CollisionObject:
    """One ``* id`` object of a ``.scene`` file: [pose], shapes with their colours, [subframes]."""
    header = r.take("'* object id'")
    if not header.startswith("*"):
        raise r.ctx.fail(f"line {r.pos}", f"expected '* <object id>', got {header!r}")
    oid = header[1:].strip()
    base = r.pose(f"object {oid!r} pose") if new_format else np.eye(4)
    count = int(r.nums(f"object {oid!r} shape count", 1)[0])
    shapes: list[Shape] = []
    for k in range(count):
        shapes.append(_text_shape(r, oid, k, base))
        r.nums(f"object {oid!r} shape {k} colour", 4)
    if new_format:
        for _ in range(int(r.nums(f"object {oid!r} subframe count", 1)[0])):
            r.take("subframe name")
            r.pose("subframe")
    return CollisionObject(oid, tuple(shapes))


def _text_shape(r: _SceneLines, oid: str, k: int, base: np.ndarray) -> Shape:
    """Shape ``k`` of object ``oid`` of a ``.scene`` file: type, dimensions (or mesh), pose (before ``base``)."""
    kind = r.take(f"object {oid!r} shape {k} type").lower()
    if kind == "mesh":
        nv, nt = (int(x) for x in r.nums(f"object {oid!r} mesh counts", 2))
        verts = np.array([r.nums(f"object {oid!r} mesh vertex", 3) for _ in range(nv)])
        faces = np.array([r.nums(f"object {oid!r} mesh triangle", 3) for _ in range(nt)], dtype=np.int64)
        T = base @ r.pose(f"object {oid!r} shape {k}")
        return Mesh(f"{oid}/{k}", verts @ T[:3, :3].T + T[:3, 3], faces)
    n = {"box": 3, "sphere": 1, "cylinder": 2}.get(kind)
    if n is None:
        raise r.ctx.fail(f"line {r.pos}", f"unsupported shape {kind!r}; accepted: box, sphere, cylinder, mesh")
    dims = r.nums(f"object {oid!r} {kind} dimensions", n)
    if kind == "cylinder":  # text order is radius, length; SolidPrimitive's is height, radius
        dims = dims[::-1].copy()
    T = base @ r.pose(f"object {oid!r} shape {k}")
    return primitive_shape(kind, dims, T, f"{oid}/{k}", r.ctx, f"line {r.pos}")


def load_motion_request(path: str | Path) -> MotionRequest:
    """Parse a ``moveit_msgs/MotionPlanRequest`` YAML file (first goal constraint set only)."""
    return parse_motion_request(_read(Path(path), "request"), source=path)


def parse_motion_request(text: str, *, source: str | Path = "<text>") -> MotionRequest:
    """Parse ``moveit_msgs/MotionPlanRequest`` YAML text; ``source`` names it in errors."""
    path = Path(source)
    ctx = _Ctx(path, "request")
    data = _parse_yaml(text, path, "request")
    group = data.get("group_name")
    if not isinstance(group, str) or not group:
        raise ctx.fail("group_name", "missing; it names the SRDF planning group")
    start = _joint_state(ctx, data.get("start_state"), "start_state")
    goals = ctx.sequence(data.get("goal_constraints"), "goal_constraints")
    if not goals:
        raise ctx.fail(
            "goal_constraints", "no goal; accepted: joint_constraints, or position + orientation constraints"
        )
    g = ctx.mapping(goals[0], "goal_constraints[0]")
    joint_goal: dict[str, float] | None = None
    tol, pose_goal = 0.0, None
    jcs = ctx.sequence(g.get("joint_constraints"), "goal_constraints[0].joint_constraints")
    if jcs:
        joint_goal, tol = _joint_goal(ctx, jcs)
    else:
        pose_goal = _pose_goal(ctx, g)
    apt = float(ctx.numbers(data.get("allowed_planning_time", 5.0), "allowed_planning_time", 1)[0])
    if apt <= 0:
        raise ctx.fail("allowed_planning_time", f"must be positive, got {apt}")
    return MotionRequest(path, group, start, joint_goal, tol, pose_goal, str(data.get("planner_id", "") or ""), apt)


def _joint_goal(ctx: _Ctx, jcs: list[Any]) -> tuple[dict[str, float], float]:
    """Joint name -> position of the joint constraints, and their largest tolerance (0 if none is given)."""
    joint_goal: dict[str, float] = {}
    tol = 0.0
    for k, jc in enumerate(jcs):
        w = f"goal_constraints[0].joint_constraints[{k}]"
        jc = ctx.mapping(jc, w)
        name = jc.get("joint_name")
        if not isinstance(name, str):
            raise ctx.fail(f"{w}.joint_name", "missing")
        joint_goal[name] = float(ctx.numbers(jc.get("position"), f"{w}.position", 1)[0])
        for side in ("tolerance_above", "tolerance_below"):
            if side in jc:
                tol = max(tol, float(ctx.numbers(jc[side], f"{w}.{side}", 1)[0]))
    return joint_goal, tol


def _pose_goal(ctx: _Ctx, g: dict[str, Any]) -> PoseTarget:
    """The pose goal of the first position and orientation constraints of a goal constraint set."""
    pcs = ctx.sequence(g.get("position_constraints"), "goal_constraints[0].position_constraints")
    ocs = ctx.sequence(g.get("orientation_constraints"), "goal_constraints[0].orientation_constraints")
    if not pcs or not ocs:
        raise ctx.fail(
            "goal_constraints[0]", "accepted: joint_constraints, or one position and one orientation constraint"
        )
    pc = ctx.mapping(pcs[0], "goal_constraints[0].position_constraints[0]")
    oc = ctx.mapping(ocs[0], "goal_constraints[0].orientation_constraints[0]")
    link = pc.get("link_name") or oc.get("link_name")
    if not isinstance(link, str) or not link:
        raise ctx.fail("goal_constraints[0].position_constraints[0].link_name", "missing")
    region = ctx.mapping(pc.get("constraint_region"), "goal_constraints[0].position_constraints[0].constraint_region")
    cposes = ctx.sequence(region.get("primitive_poses"), "constraint_region.primitive_poses")
    prims = ctx.sequence(region.get("primitives"), "constraint_region.primitives")
    if not cposes:
        raise ctx.fail("goal_constraints[0].position_constraints[0].constraint_region.primitive_poses", "missing")
    T = ctx.pose(cposes[0], "constraint_region.primitive_poses[0]")
    offset = ctx.numbers(_xyz(pc.get("target_point_offset", [0, 0, 0])), "target_point_offset", 3)
    ptol = 1e-3
    if prims:
        dims = ctx.numbers(ctx.mapping(prims[0], "constraint_region.primitives[0]").get("dimensions", []), "dims")
        ptol = float(dims.min()) if ctx.mapping(prims[0], "p").get("type") == "sphere" else float(dims.min()) / 2
    q = ctx.numbers(_xyzw(oc.get("orientation", [0, 0, 0, 1])), "orientation_constraints[0].orientation", 4)
    otol = max(float(oc.get(f"absolute_{a}_axis_tolerance", 1e-2) or 0.0) for a in ("x", "y", "z"))
    if np.any(offset != 0):
        raise ctx.fail("target_point_offset", "a non-zero offset is not supported; accepted: [0, 0, 0]")
    return PoseTarget(link, T[:3, 3].copy(), q / np.linalg.norm(q), ptol, otol)
