"""Scenario files: a static evaluation campaign as data (YAML or TOML), validated before any run starts.

A scenario names the robot and what it carries, the planners with their parameters, the time limit, the
runs per planner and the campaign seed, and its experiments: a person posture and placement, and queries
whose start and goal are joint states or ``tool0`` poses. Queries given at the top level are shared by every
experiment that gives none (the paper: the same two manoeuvres in E1–E3, the person not moving).

The built-in scenarios live in ``hrieval/data/scenarios/`` (``paper_static.yaml`` is the paper's Section
5.1; ``docs/campaigns.md`` documents every field). A file is loaded by path, a built-in one by name::

    scenario = load_scenario("paper_static")
    scenario = load_scenario("my_scene.toml")

Every problem is reported with the file, the field (``experiments[1].queries[0].goal.position``) and what
is accepted, as a :class:`hrieval.errors.CampaignError`. Keys starting with ``x-`` are ignored (room for
YAML anchors).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import yaml

from hrieval.errors import CampaignError, HrievalError
from hrieval.planning.backend import PipelineConfig
from hrieval.planning.configs import PlannerConfig, WorkBudget, planner_config, resolve_planner
from hrieval.scene.person import POSTURES, Placement

FORMAT_VERSION = 1
SUFFIXES = (".yaml", ".yml", ".toml")


# -- the validated scenario ---------------------------------------------------------------------------
@dataclass(frozen=True)
class JointState:
    """A joint state, rad (one value per joint of the robot)."""

    joints: tuple[float, ...]


@dataclass(frozen=True)
class PoseSpec:
    """A pose of ``link`` in the world (robot base) frame: a PoseStamped goal, or a start solved by IK."""

    position: tuple[float, float, float]
    """Metres."""
    orientation_xyzw: tuple[float, float, float, float]
    """Unit quaternion (x, y, z, w)."""
    link: str = "tool0"
    position_tolerance: float = 1e-3
    """Metres (goals only)."""
    orientation_tolerance: float = 1e-2
    """Rad (goals only)."""


@dataclass(frozen=True)
class QuerySpec:
    """A start and a goal. A pose start becomes the valid IK solution closest to HOME, once per scene."""

    name: str
    start: JointState | PoseSpec
    goal: JointState | PoseSpec
    description: str = ""


@dataclass(frozen=True)
class PersonSpec:
    """The seated person: posture (Fig. 4) and where the person frame is in the world."""

    posture: str
    x: float = Placement.x
    y: float = Placement.y
    yaw: float = Placement.yaw
    floor_z: float = Placement.floor_z

    def placement(self) -> Placement:
        return Placement(x=self.x, y=self.y, floor_z=self.floor_z, yaw=self.yaw)


#: Obstacle kinds of a scenario file and the size fields each takes.
OBSTACLE_KINDS: dict[str, tuple[str, ...]] = {
    "box": ("size",),
    "cylinder": ("radius", "height"),
    "sphere": ("radius",),
    "mesh": ("file", "scale"),
}


@dataclass(frozen=True)
class ObstacleSpec:
    """A user obstacle in the world (robot base) frame: a box, a cylinder (along its local z), a sphere or a
    triangle mesh file (STL, OBJ, PLY, DAE: what trimesh reads), at ``position`` with ``orientation_xyzw``."""

    name: str
    kind: str
    """box, cylinder, sphere or mesh."""
    size: tuple[float, ...] = ()
    """box: edge lengths [x, y, z]; cylinder: [radius, height]; sphere: [radius]; mesh: [scale]; metres."""
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    file: str = ""
    """Mesh file (absolute; a relative path in the scenario file is relative to the scenario file)."""
    sha256: str = ""
    """Of the mesh file's bytes (its identity in the campaign hash)."""

    def shape(self):
        """The obstacle as a :mod:`hrieval.scene.shapes` shape in the world frame."""
        from hrieval.robot.ik import pose_matrix
        from hrieval.scene.shapes import Box, Cylinder, Mesh, Sphere

        T = pose_matrix(np.asarray(self.position, float), np.asarray(self.orientation_xyzw, float))
        R, t = T[:3, :3].copy(), T[:3, 3].copy()
        if self.kind == "box":
            return Box(self.name, t, np.asarray(self.size, float) / 2.0, R)
        if self.kind == "cylinder":
            return Cylinder(self.name, t, self.size[0], self.size[1], R)
        if self.kind == "sphere":
            return Sphere(self.name, t, self.size[0])
        vertices, faces = read_mesh(self.file)
        return Mesh(self.name, (vertices * self.size[0]) @ R.T + t, faces)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "type": self.kind, "size": list(self.size)}
        d |= {"position": list(self.position), "orientation_xyzw": list(self.orientation_xyzw)}
        return d | ({"file": Path(self.file).name, "sha256": self.sha256} if self.kind == "mesh" else {})


def read_mesh(file: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices and (F, 3) int64 faces of a mesh file; CampaignError naming it when unreadable."""
    import trimesh

    try:
        mesh = trimesh.load(str(file), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds for a bad file
        raise CampaignError(f"mesh {file}: cannot be read as a triangle mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise CampaignError(f"mesh {file}: has no triangles")
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


@dataclass(frozen=True)
class SceneFileSpec:
    """A MoveIt scene (``PlanningScene`` YAML or ``.scene`` text) whose objects join an experiment's world."""

    path: str
    """Where the file is read from (not part of the campaign's identity)."""
    sha256: str
    """Of the file's bytes: the scene's identity."""
    label: str = ""
    """How reports name it (``problems.tar.bz2:problems/box_ur5/scene0001.yaml``); default the path."""

    def load(self):
        """The parsed :class:`hrieval.scene.moveit.PlanningScene`."""
        from hrieval.scene.moveit import load_planning_scene, load_scene_text

        if self.path.lower().endswith(".scene"):
            return load_scene_text(self.path)
        return load_planning_scene(self.path)

    def to_dict(self) -> dict[str, Any]:
        return {"file": self.label or Path(self.path).name, "sha256": self.sha256}


@dataclass(frozen=True)
class ProblemRef:
    """Where an experiment of a problem set comes from (MotionBenchMaker: one scene + one request)."""

    set: str
    """The problem set's scenario (``table_pick``)."""
    index: int
    request: str
    """The request file (as :attr:`SceneFileSpec.label`)."""
    request_sha256: str


@dataclass(frozen=True)
class ExperimentSpec:
    name: str
    person: PersonSpec | None
    """None: no person in this scene."""
    queries: tuple[QuerySpec, ...]
    description: str = ""
    obstacles: tuple[ObstacleSpec, ...] = ()
    """The experiment's own obstacles (added to the scenario's shared ones)."""
    scene: SceneFileSpec | None = None
    problem: ProblemRef | None = None
    """Set for an experiment of a problem set: an invalid start or goal is a recorded run, not an error."""

    def to_dict(self) -> dict[str, Any]:
        d = {
            "name": self.name,
            "description": self.description,
            "person": dataclasses.asdict(self.person) if self.person is not None else None,
            "queries": [_query_dict(q) for q in self.queries],
        }
        if self.obstacles:  # absent when empty: the hashes of earlier scenarios are unchanged
            d["obstacles"] = [o.to_dict() for o in self.obstacles]
        if self.scene is not None:
            d["scene"] = self.scene.to_dict()
        if self.problem is not None:
            d["problem"] = dataclasses.asdict(self.problem)
        return d


@dataclass(frozen=True)
class AttachedSpec:
    """A box rigidly attached to a robot link (the phone at tool0 in the paper)."""

    name: str
    link: str
    size: tuple[float, float, float]
    """Edge lengths, metres."""
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Box centre in the link frame, metres."""
    orientation_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def box(self):
        from hrieval.robot.ik import pose_matrix
        from hrieval.robot.spheres import AttachedBox

        T = pose_matrix(np.asarray(self.position, float), np.asarray(self.orientation_xyzw, float))
        return AttachedBox(name=self.name, link=self.link, link_T_box=T, size=self.size)


@dataclass(frozen=True)
class PlannerSpec:
    """A planner of the campaign: its label in results and its resolved config."""

    label: str
    config: PlannerConfig


#: The paper's phone (OnePlus 6) on the flange, screen along tool0 +z.
PHONE = AttachedSpec("phone", "tool0", (0.156, 0.075, 0.008), (0.0, 0.0, 0.004))


@dataclass(frozen=True)
class Scenario:
    """A validated campaign definition."""

    name: str
    planners: tuple[PlannerSpec, ...]
    experiments: tuple[ExperimentSpec, ...]
    robot: str = "ur3"
    """A known robot name or an absolute URDF path."""
    attached: tuple[AttachedSpec, ...] = (PHONE,)
    time_limit: float = 5.0
    """Seconds per run (the planner's budget; the watchdog allows a grace period on top)."""
    runs: int = 50
    """Runs per (experiment, query, planner)."""
    seed: int = 0
    """Campaign seed; each run's seed is derived from it (see :func:`hrieval.campaign.jobs.run_seed`)."""
    resolution: float = 0.015
    """Distance grid cell, metres."""
    pipeline: PipelineConfig = PipelineConfig()
    budget: WorkBudget | None = None
    """Work budget per planner run (``budget: {states: N}``): repeatable plans under any load; None: time only."""
    description: str = ""
    source: str = ""
    """Where it was loaded from: a file path or ``builtin:<name>``."""
    srdf: str = ""
    """MoveIt SRDF of a URDF robot (absolute path): planning group, disabled pairs; "" for none."""
    self_spheres: str = ""
    """A spherized URDF whose spheres model self-collision (VAMP's); "": the fitted capsules."""
    spheres: str = ""
    """A spherized URDF whose spheres are the whole robot model, world and self (VAMP's: not conservative,
    like for like with VAMP's figures); "": spheres fitted to the collision meshes."""
    table: bool = True
    """The paper's table under the robot (E1-E3); ``table: false`` for a scene of its own."""
    obstacles: tuple[ObstacleSpec, ...] = ()
    """Obstacles shared by every experiment."""
    exact_primitives: bool = False
    """``exact_primitives: true``, in a custom world of boxes, cylinders, spheres (and the person's capsules)
    only: spheres the distance grid calls touching are measured exactly against the shapes
    (``CollisionChecker(exact_primitives=True)``), so states millimetres from an object (MotionBenchMaker's
    grasps) are valid as in the sphere model's exact geometry. Then the sphere model alone stands between a
    path and the meshes: with spheres that do not contain the meshes (VAMP's), solved paths can touch the
    meshes (the report's exact-free column says how many). Default: the grid alone, whose error bound keeps a
    margin of about 1.3 cm."""
    pair_tables: bool = False
    """``pair_tables: true``: the self pairs whose bodies one or two joints move against each other are decided by
    a table of their meshes' exact distance over those joints (:func:`hrieval.collision.pair_tables.
    with_pair_tables`), the other pairs by their capsules: a conservative self model where the fitted capsules
    are too loose (the Panda's wrist)."""

    @property
    def custom_world(self) -> bool:
        """True when a scene is more than the paper's table + person (built by :mod:`hrieval.campaign.scenes`)."""
        return bool(
            self.srdf
            or self.self_spheres
            or self.spheres
            or self.pair_tables
            or not self.table
            or self.obstacles
            or any(e.person is None or e.obstacles or e.scene is not None for e in self.experiments)
        )

    def to_dict(self) -> dict[str, Any]:
        """Canonical JSON-able form (what is stored and hashed; ``runs`` and ``source`` excluded)."""
        return {
            "format": FORMAT_VERSION,
            "name": self.name,
            "description": self.description,
            "robot": self.robot,
            "attached": [dataclasses.asdict(a) for a in self.attached],
            "time_limit": self.time_limit,
            "seed": self.seed,
            "resolution": self.resolution,
            "pipeline": dataclasses.asdict(self.pipeline),
            **({"budget": self.budget.to_dict()} if self.budget is not None else {}),  # absent: hashes unchanged
            **self.to_dict_world(),
            "planners": [{"label": p.label, **p.config.settings()} for p in self.planners],
            "experiments": [e.to_dict() for e in self.experiments],
        }

    def to_dict_world(self) -> dict[str, Any]:
        """The robot and world fields that differ from the paper's (absent otherwise: hashes unchanged)."""
        d: dict[str, Any] = {}
        if self.srdf:
            d["srdf"] = {"file": Path(self.srdf).name, "sha256": file_sha256(self.srdf)}
        for key in ("self_spheres", "spheres"):
            if getattr(self, key):
                d[key] = {"file": Path(getattr(self, key)).name, "sha256": file_sha256(getattr(self, key))}
        if not self.table:
            d["table"] = False
        if self.exact_primitives:  # absent by default: hashes unchanged
            d["exact_primitives"] = True
        if self.pair_tables:
            d["pair_tables"] = True
        if self.obstacles:
            d["obstacles"] = [o.to_dict() for o in self.obstacles]
        return d

    def experiment(self, name: str) -> ExperimentSpec:
        for e in self.experiments:
            if e.name == name:
                return e
        raise CampaignError(
            f"scenario {self.name} has no experiment {name!r}; experiments: {', '.join(self.experiment_names)}"
        )

    def planner(self, label: str) -> PlannerSpec:
        for p in self.planners:
            if p.label == label:
                return p
        raise CampaignError(
            f"scenario {self.name} has no planner {label!r}; planners: {', '.join(self.planner_labels)}"
        )

    @property
    def experiment_names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.experiments)

    @property
    def planner_labels(self) -> tuple[str, ...]:
        return tuple(p.label for p in self.planners)

    def select(self, *, experiments: Sequence[str] | None = None, planners: Sequence[str] | None = None) -> Scenario:
        """The scenario restricted to some experiments and planners (labels or planner names)."""
        exps = self.experiments
        if experiments:
            wanted = [_match(self.experiment_names, e, "experiment", self.name) for e in experiments]
            exps = tuple(e for e in self.experiments if e.name in wanted)
        plans = self.planners
        if planners:
            wanted = []
            for p in planners:
                if p in self.planner_labels:
                    wanted.append(p)
                    continue
                try:
                    ompl_name = resolve_planner(p)
                except HrievalError as exc:
                    raise CampaignError(str(exc)) from exc
                hits = [s.label for s in self.planners if s.config.planner == ompl_name]
                if not hits:
                    raise CampaignError(
                        f"scenario {self.name} has no planner {p!r}; planners: {', '.join(self.planner_labels)}"
                    )
                wanted += hits
            plans = tuple(s for s in self.planners if s.label in wanted)
        return dataclasses.replace(self, experiments=exps, planners=plans)


def _match(names: Sequence[str], name: str, kind: str, scenario: str) -> str:
    for n in names:
        if n.lower() == name.strip().lower():
            return n
    raise CampaignError(f"scenario {scenario} has no {kind} {name!r}; {kind}s: {', '.join(names)}")


def _state_dict(s: JointState | PoseSpec) -> dict[str, Any]:
    if isinstance(s, JointState):
        return {"joints": list(s.joints)}
    return dataclasses.asdict(s)


def _query_dict(q: QuerySpec) -> dict[str, Any]:
    return {"name": q.name, "description": q.description, "start": _state_dict(q.start), "goal": _state_dict(q.goal)}


def file_sha256(path: str | Path) -> str:
    """sha256 of a file's bytes (CampaignError naming the file when it cannot be read); kept per (path, size,
    mtime), since a scenario's identity is asked for once per job."""
    try:
        st = Path(path).stat()
        key = (str(path), st.st_size, st.st_mtime_ns)
        if key not in _SHA256:
            _SHA256[key] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as exc:
        raise CampaignError(f"cannot read {path}: {exc.strerror or exc}") from None
    return _SHA256[key]


_SHA256: dict[tuple[str, int, int], str] = {}


# -- loading ------------------------------------------------------------------------------------------
def scenario_dir() -> Path:
    return Path(str(resources.files("hrieval") / "data" / "scenarios"))


def scenario_names() -> tuple[str, ...]:
    """Names of the built-in scenarios."""
    return tuple(sorted(p.stem for p in scenario_dir().iterdir() if p.suffix in SUFFIXES))


def scenario_path(name_or_path: str | Path) -> Path:
    """The file of a built-in scenario name or a path."""
    p = Path(name_or_path)
    if p.suffix.lower() in SUFFIXES or p.exists():
        if not p.is_file():
            raise CampaignError(f"scenario file {p} does not exist")
        return p
    for suffix in SUFFIXES:
        candidate = scenario_dir() / f"{name_or_path}{suffix}"
        if candidate.is_file():
            return candidate
    raise CampaignError(
        f"no scenario {str(name_or_path)!r}: not a file and not a built-in scenario "
        f"({', '.join(scenario_names())}); scenario files end in .yaml, .yml or .toml"
    )


def load_scenario(name_or_path: str | Path | Scenario, *, check_reach: bool = True) -> Scenario:
    """Load and validate a scenario (a built-in name or a .yaml/.yml/.toml path); Scenario passes through.

    With ``check_reach`` every pose is solved by IK on the scenario's robot: a pose with no solution within
    the joint limits fails here, before any run (collisions of the start are checked when the scene is
    built, also before any run).
    """
    if isinstance(name_or_path, Scenario):
        return name_or_path
    path = scenario_path(name_or_path)
    builtin = path.parent.resolve() == scenario_dir().resolve()
    label = f"builtin:{path.stem}" if builtin else str(path)
    with _one_line_errors():
        data = _parse(path)
        scenario = _build(data, path, label)
        if check_reach:
            check_scenario_reach(scenario)
    return scenario


def loads_scenario(text: str, *, fmt: str = "yaml", filename: str = "<string>", check_reach: bool = True) -> Scenario:
    """A scenario from the text of a YAML or TOML file (``fmt`` "yaml" or "toml")."""
    with _one_line_errors():
        data = _parse_text(text, fmt, filename)
        scenario = _build(data, Path(filename), filename)
        if check_reach:
            check_scenario_reach(scenario)
    return scenario


@contextlib.contextmanager
def _one_line_errors() -> Iterator[None]:
    """A message quoting the file's own text (a key with a line break) stays one line: breaks shown as \\n."""
    try:
        yield
    except CampaignError as exc:
        text = str(exc)
        if "\n" not in text and "\r" not in text:
            raise
        raise CampaignError(text.replace("\r", "\\r").replace("\n", "\\n")) from exc


def _parse(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CampaignError(f"cannot read scenario file {path}: {exc}") from exc
    fmt = "toml" if path.suffix.lower() == ".toml" else "yaml"
    return _parse_text(text, fmt, str(path))


def _parse_text(text: str, fmt: str, filename: str) -> Any:
    if fmt == "toml":
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise CampaignError(f"{filename}: malformed TOML: {exc}") from exc
    if fmt != "yaml":
        raise CampaignError(f"scenario format {fmt!r} unknown; valid formats: toml, yaml")
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = " ".join(str(getattr(exc, "problem", None) or exc).split())  # one line (a ReaderError has two)
        raise CampaignError(f"{filename}: malformed YAML{where}: {problem}") from exc


class _Fields:
    """Reads a mapping, naming the file and the field in every error, and refusing unknown keys."""

    def __init__(self, file: str, where: str, data: Any, allowed: Sequence[str]) -> None:
        self.file = file
        self.where = where
        if not isinstance(data, Mapping):
            self.fail(f"expected a mapping with keys {', '.join(allowed)}; got {_kind(data)}")
        self.data = {k: v for k, v in data.items() if not (isinstance(k, str) and k.startswith("x-"))}
        unknown = sorted(str(k) for k in self.data if k not in allowed)
        if unknown:
            names = ", ".join(k if k.isprintable() else repr(k) for k in unknown)
            self.fail(f"unknown field(s) {names}; accepted fields: {', '.join(allowed)}")

    def at(self, key: str | int) -> str:
        if isinstance(key, int):
            return f"{self.where}[{key}]"
        return f"{self.where}.{key}" if self.where else key

    def fail(self, message: str, key: str | None = None) -> NoReturn:
        where = self.at(key) if key is not None else (self.where or "top level")
        raise CampaignError(f"{self.file}: {where}: {message}")

    def has(self, key: str) -> bool:
        return key in self.data and self.data[key] is not None

    def required(self, key: str, what: str) -> Any:
        if not self.has(key):
            self.fail(f"missing required field {key!r} ({what})")
        return self.data[key]

    def string(self, key: str, default: str | None = None, *, what: str = "a string") -> str:
        if not self.has(key):
            if default is None:
                self.fail(f"missing required field {key!r} ({what})")
            return default
        value = self.data[key]
        if not isinstance(value, str) or not value.strip():
            self.fail(f"expected {what}; got {value!r}", key)
        return value.strip()

    def number(self, key: str, default: float, *, positive: bool = False, minimum: float | None = None) -> float:
        if not self.has(key):
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            self.fail(f"expected a finite number; got {value!r}", key)
        if positive and value <= 0:
            self.fail(f"expected a number > 0; got {value!r}", key)
        if minimum is not None and value < minimum:
            self.fail(f"expected a number >= {minimum}; got {value!r}", key)
        return float(value)

    def integer(self, key: str, default: int, *, minimum: int | None = None) -> int:
        if not self.has(key):
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(f"expected an integer; got {value!r}", key)
        if minimum is not None and value < minimum:
            self.fail(f"expected an integer >= {minimum}; got {value!r}", key)
        return int(value)

    def vector(self, key: str, n: int | None, what: str) -> tuple[float, ...]:
        value = self.required(key, what)
        ok = isinstance(value, list | tuple) and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value
        )
        if not ok or (n is not None and len(value) != n):
            self.fail(f"expected {what}; got {value!r}", key)
        return tuple(float(v) for v in value)

    def sequence(self, key: str, what: str) -> list:
        value = self.required(key, what)
        if not isinstance(value, list) or not value:
            self.fail(f"expected a non-empty list ({what}); got {_kind(value)}", key)
        return value


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (empty)"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return f"{type(value).__name__} {value!r}"


_TOP = (
    "format",
    "name",
    "description",
    "robot",
    "attached",
    "time_limit",
    "runs",
    "seed",
    "resolution",
    "pipeline",
    "budget",
    "srdf",
    "self_spheres",
    "spheres",
    "table",
    "exact_primitives",
    "pair_tables",
    "obstacles",
    "planners",
    "queries",
    "experiments",
)


def _build(data: Any, path: Path, file: str) -> Scenario:
    if data is None:
        raise CampaignError(f"{file}: the scenario file is empty; accepted top-level fields: {', '.join(_TOP)}")
    top = _Fields(file, "", data, _TOP)
    fmt = top.integer("format", FORMAT_VERSION)
    if fmt != FORMAT_VERSION:
        top.fail(f"scenario format {fmt} is not supported; supported: {FORMAT_VERSION}", "format")
    name = top.string("name", path.stem if path.stem and not path.stem.startswith("<") else None, what="a name")
    robot = top.string("robot", "ur3", what="a robot name (ur3, ur3_full_range, ur5, ur10) or a URDF path")
    robot = _resolve_robot(robot, path, file)
    attached = _attached(top, file) if "attached" in top.data else (PHONE,)
    pipeline = _pipeline(top, file)
    planners = _planners(top, file)
    shared: tuple[QuerySpec, ...] | None = None
    if top.has("queries"):
        shared = _queries(top, "queries", file)
    experiments = _experiments(top, file, shared)
    world = _world_fields(top, path, file, robot)
    return Scenario(
        name=name,
        description=top.string("description", "", what="a string") if top.has("description") else "",
        robot=robot,
        attached=attached,
        time_limit=top.number("time_limit", 5.0, positive=True),
        runs=top.integer("runs", 50, minimum=1),
        seed=top.integer("seed", 0, minimum=0),
        resolution=top.number("resolution", 0.015, positive=True),
        pipeline=pipeline,
        budget=_budget(top, file),
        planners=planners,
        experiments=experiments,
        source=file,
        **world,
    )


def _world_fields(top: _Fields, path: Path, file: str, robot: str) -> dict[str, Any]:
    """``srdf``, ``self_spheres``, ``table`` and the shared ``obstacles`` of the top level."""
    out: dict[str, Any] = {}
    for key, suffix in (("srdf", ".srdf"), ("self_spheres", ".urdf"), ("spheres", ".urdf")):
        if top.has(key):
            out[key] = _file_field(top, key, path, (suffix,), "a file path (relative to the scenario file)")
    if "srdf" in out and robot in _known_robots():
        top.fail("an SRDF goes with a URDF robot (robot: path/to/robot.urdf), not a built-in one", "srdf")
    for key in ("table", "exact_primitives", "pair_tables"):
        if top.has(key):
            if not isinstance(top.data[key], bool):
                top.fail(f"expected true or false; got {top.data[key]!r}", key)
            out[key] = top.data[key]
    if top.has("obstacles"):
        out["obstacles"] = _obstacles(top, "obstacles", path)
    return out


def _known_robots() -> tuple[str, ...]:
    from hrieval.robot.model import KNOWN_ROBOTS

    return tuple(KNOWN_ROBOTS)


def _file_field(f: _Fields, key: str, path: Path, suffixes: tuple[str, ...], what: str) -> str:
    """An existing file named by field ``key`` (relative to the scenario file), as an absolute path."""
    value = f.string(key, what=what)
    p = Path(value)
    if not p.is_absolute():
        p = (path.parent / p).resolve()
    if suffixes and p.suffix.lower() not in suffixes:
        f.fail(f"expected a file ending in {' or '.join(suffixes)}; got {value!r}", key)
    if not p.is_file():
        f.fail(f"file {value!r} does not exist (relative paths are relative to the scenario file)", key)
    return str(p)


def _obstacles(f: _Fields, key: str, path: Path) -> tuple[ObstacleSpec, ...]:
    value = f.data[key]
    if value == []:
        return ()
    if not isinstance(value, list):
        f.fail(f"expected a list of obstacles, each {{name, type: {'|'.join(OBSTACLE_KINDS)}, ...}}", key)
    out: list[ObstacleSpec] = []
    for i, item in enumerate(value):
        o = _obstacle(_Fields(f.file, f"{f.at(key)}[{i}]", item, _OBSTACLE_FIELDS), path, i)
        if o.name in {x.name for x in out}:
            f.fail(f"obstacle name {o.name!r} is used twice", f"{key}[{i}].name")
        out.append(o)
    return tuple(out)


_OBSTACLE_FIELDS = ("name", "type", "size", "radius", "height", "file", "scale", "position", "orientation_xyzw")


def _obstacle(o: _Fields, path: Path, i: int) -> ObstacleSpec:
    kind = o.string("type", what=f"an obstacle type: {', '.join(OBSTACLE_KINDS)}")
    if kind not in OBSTACLE_KINDS:
        o.fail(f"unknown obstacle type {kind!r}; valid types: {', '.join(OBSTACLE_KINDS)}", "type")
    wrong = [k for k in o.data if k in ("size", "radius", "height", "file", "scale") and k not in OBSTACLE_KINDS[kind]]
    if wrong:
        o.fail(f"a {kind} takes {', '.join(OBSTACLE_KINDS[kind])}, not {', '.join(wrong)}")
    file, digest = "", ""
    if kind == "box":
        size = o.vector("size", 3, "3 edge lengths in metres, e.g. [0.4, 0.8, 0.02]")
        if min(size) <= 0:
            o.fail(f"edge lengths must be > 0; got {list(size)}", "size")
    elif kind == "mesh":
        file = _file_field(o, "file", path, (), "a mesh file (STL, OBJ, PLY, DAE), relative to the scenario file")
        digest = file_sha256(file)
        size = (o.number("scale", 1.0, positive=True),)
        read_mesh(file)  # a bad mesh fails here, before any run
    else:
        size = tuple(
            o.number(k, 0.0, positive=True) if o.has(k) else _missing_number(o, k) for k in OBSTACLE_KINDS[kind]
        )
    return ObstacleSpec(
        name=o.string("name", f"obstacle_{i}"),
        kind=kind,
        size=size,
        position=_three(o.vector("position", 3, "[x, y, z] in metres, world frame"))
        if o.has("position")
        else (0.0, 0.0, 0.0),
        orientation_xyzw=_quaternion(o, "orientation_xyzw") if o.has("orientation_xyzw") else (0.0, 0.0, 0.0, 1.0),
        file=file,
        sha256=digest,
    )


def _missing_number(f: _Fields, key: str) -> NoReturn:
    f.fail(f"missing required field {key!r} (a number > 0, metres)")


def _budget(top: _Fields, file: str) -> WorkBudget | None:
    if not top.has("budget"):
        return None
    f = _Fields(file, "budget", top.data["budget"], ("states",))
    if not f.has("states"):
        f.fail("expected {states: N}: N >= 1 states checked per planner run")
    return WorkBudget(states=f.integer("states", 1, minimum=1))


def _resolve_robot(robot: str, path: Path, file: str) -> str:
    from hrieval.robot.model import KNOWN_ROBOTS

    if robot.lower() in KNOWN_ROBOTS:
        return robot.lower()
    p = Path(robot)
    if not p.is_absolute():
        p = (path.parent / p).resolve()
    if p.suffix.lower() != ".urdf" or not p.is_file():
        raise CampaignError(
            f"{file}: robot: {robot!r} is neither a known robot ({', '.join(sorted(KNOWN_ROBOTS))}) nor an existing "
            ".urdf file (relative paths are relative to the scenario file)"
        )
    return str(p)


def _attached(top: _Fields, file: str) -> tuple[AttachedSpec, ...]:
    value = top.data["attached"]
    if value is None or value == []:
        return ()
    if not isinstance(value, list):
        top.fail(f"expected a list of attached boxes (or [] for none); got {_kind(value)}", "attached")
    out = []
    for i, item in enumerate(value):
        f = _Fields(file, f"attached[{i}]", item, ("name", "link", "size", "position", "orientation_xyzw"))
        size = f.vector("size", 3, "3 edge lengths in metres, e.g. [0.156, 0.075, 0.008]")
        if min(size) <= 0:
            f.fail(f"edge lengths must be > 0; got {list(size)}", "size")
        out.append(
            AttachedSpec(
                name=f.string("name", f"attached_{i}"),
                link=f.string("link", "tool0"),
                size=_three(size),
                position=_three(f.vector("position", 3, "[x, y, z] in metres"))
                if f.has("position")
                else (0.0, 0.0, 0.0),
                orientation_xyzw=_quaternion(f, "orientation_xyzw") if f.has("orientation_xyzw") else (0, 0, 0, 1.0),
            )
        )
    return tuple(out)


def _quaternion(f: _Fields, key: str) -> tuple[float, float, float, float]:
    q = f.vector(key, 4, "a unit quaternion [x, y, z, w]")
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > 1e-3:
        f.fail(f"expected a unit quaternion [x, y, z, w]; got {list(q)} of norm {norm:.4f}", key)
    x, y, z, w = (v / norm for v in q)
    return x, y, z, w


def _three(v: tuple[float, ...]) -> tuple[float, float, float]:
    """A vector that :meth:`_Fields.vector` checked to have 3 numbers, typed as such."""
    x, y, z = v
    return x, y, z


def _pipeline(top: _Fields, file: str) -> PipelineConfig:
    if not top.has("pipeline"):
        return PipelineConfig()
    fields = {fl.name: fl for fl in dataclasses.fields(PipelineConfig)}
    f = _Fields(file, "pipeline", top.data["pipeline"], tuple(fields))
    choices = {"distance": ("l2", "l1"), "smoothness": ("moveit", "ompl")}
    kwargs: dict[str, Any] = {}
    default = PipelineConfig()
    for key, value in f.data.items():
        current = getattr(default, key)
        if key in choices:
            if value not in choices[key]:
                f.fail(f"expected one of {', '.join(choices[key])}; got {value!r}", key)
            kwargs[key] = value
        elif isinstance(current, bool):
            if not isinstance(value, bool):
                f.fail(f"expected true or false; got {value!r}", key)
            kwargs[key] = value
        elif isinstance(current, int):
            kwargs[key] = f.integer(key, current, minimum=1)
        else:
            kwargs[key] = f.number(key, current, positive=True)
    return PipelineConfig(**kwargs)


def _planners(top: _Fields, file: str) -> tuple[PlannerSpec, ...]:
    from hrieval.campaign.sweep import expand_sweeps
    from hrieval.planning.configs import ALIASES, PLANNERS

    valid = ", ".join(list(PLANNERS) + list(ALIASES))
    out: list[PlannerSpec] = []
    items = top.sequence("planners", f"planner names or {{planner: NAME, ...parameters}}; {valid}")
    for where, item in expand_sweeps(items, file):  # a swept parameter -> one entry per value (campaign/sweep.py)
        name, label, params = _planner_item(item, f"{file}: {where}", valid)
        spec = _planner_spec(name, label, params, f"{file}: {where}")
        if spec.label in {p.label for p in out}:
            raise CampaignError(
                f"{file}: {where}: planner label {spec.label!r} is used twice; give each config its own 'label'"
            )
        out.append(spec)
    return tuple(out)


def _planner_item(item: Any, where: str, valid: str) -> tuple[str, str | None, dict[str, Any]]:
    """(planner name, label or None, parameters) of one ``planners`` entry: a name or a mapping."""
    if isinstance(item, str):
        return item, None, {}
    if not isinstance(item, Mapping):
        raise CampaignError(f"{where}: expected a planner name or a mapping; got {_kind(item)}")
    if "planner" not in item:
        raise CampaignError(f"{where}: missing required field 'planner' (one of {valid})")
    name, label = item["planner"], item.get("label")
    if label is not None and (not isinstance(label, str) or not label.strip()):
        raise CampaignError(f"{where}.label: expected a non-empty string; got {label!r}")
    if not isinstance(name, str):
        raise CampaignError(f"{where}: expected a planner name ({valid}); got {name!r}")
    return name, label, {k: v for k, v in item.items() if k not in ("planner", "label")}


def _planner_spec(name: str, label: str | None, params: dict[str, Any], where: str) -> PlannerSpec:
    """The resolved, type- and range-checked config of a planner entry, with its label (default its name)."""
    try:
        ompl_name = resolve_planner(name)
        params = {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}
        config = planner_config(ompl_name, **params)
        _check_config_types(config)
    except (HrievalError, TypeError) as exc:
        raise CampaignError(f"{where}: {exc}") from exc
    return PlannerSpec(label=(label or ompl_name).strip(), config=config)


#: The accepted range of each numeric planner parameter: (low, high, low inclusive, high inclusive), as OMPL
#: documents them (``range`` 0 is OMPL's default extension length).
_PARAMETER_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "range": (0.0, math.inf, True, False),
    "goal_bias": (0.0, 1.0, True, True),
    "border_fraction": (0.0, 1.0, False, True),
    "failed_expansion_score_factor": (0.0, 1.0, False, True),
    "min_valid_path_fraction": (0.0, 1.0, False, True),
    "max_nearest_neighbors": (1, math.inf, True, False),
    "stretch_factor": (1.0, math.inf, False, False),
    "sparse_delta_fraction": (0.0, 1.0, False, True),
    "dense_delta_fraction": (0.0, 1.0, False, True),
    "max_failures": (1, math.inf, True, False),
    "rewire_factor": (1.0, math.inf, True, False),
    "max_resample_attempts": (1, math.inf, True, False),
    "max_internal_vertices": (1, math.inf, True, False),
    "max_internal_samples": (1, math.inf, True, False),
    "samples_per_batch": (1, math.inf, True, False),
    "num_samples": (1, math.inf, True, False),
    "radius_multiplier": (0.0, math.inf, False, False),
}


def _interval(lo: float, hi: float, lo_in: bool, hi_in: bool) -> str:
    if math.isinf(hi):
        return f"{'>=' if lo_in else '>'} {lo:g}"
    return f"{'[' if lo_in else '('}{lo:g}, {hi:g}{']' if hi_in else ')'}"


def _check_range(config: PlannerConfig, name: str, value: Any) -> None:
    if name == "projection":
        if not value or len(set(value)) != len(value) or not all(isinstance(j, int) and 0 <= j < 6 for j in value):
            raise CampaignError(
                f"parameter projection of {config.planner}: expected distinct joint indices in 0..5; got {value!r}"
            )
        return
    bounds = _PARAMETER_RANGES.get(name)
    if bounds is None or isinstance(value, bool) or not isinstance(value, int | float):
        return
    lo, hi, lo_in, hi_in = bounds
    inside = math.isfinite(value) and (value >= lo if lo_in else value > lo) and (value <= hi if hi_in else value < hi)
    if not inside:
        raise CampaignError(
            f"parameter {name} of {config.planner}: expected a finite number {_interval(*bounds)}; got {value!r}"
        )


def _check_config_types(config: PlannerConfig) -> None:
    for fl in dataclasses.fields(config):
        value = getattr(config, fl.name)
        default = fl.default
        if default is dataclasses.MISSING:
            continue
        if isinstance(default, bool) != isinstance(value, bool) or (
            isinstance(default, int | float) and not isinstance(value, int | float)
        ):
            raise CampaignError(
                f"parameter {fl.name} of {config.planner}: expected {type(default).__name__}; got {value!r}"
            )
        if isinstance(default, str) and not isinstance(value, str):
            raise CampaignError(f"parameter {fl.name} of {config.planner}: expected a string; got {value!r}")
        if fl.name == "termination" and value not in ("first_solution", "time_limit"):
            raise CampaignError(
                f"parameter termination of {config.planner}: expected first_solution or time_limit; got {value!r}"
            )
        _check_range(config, fl.name, value)


def _state(f: _Fields, key: str, *, goal: bool) -> JointState | PoseSpec:
    value = f.required(key, "{joints: [...]} or {position: [x, y, z], orientation_xyzw: [x, y, z, w]}")
    where = f.at(key)
    if isinstance(value, Mapping) and "joints" in value:
        g = _Fields(f.file, where, value, ("joints",))
        return JointState(g.vector("joints", None, "a list of joint values in rad"))
    allowed = ("position", "orientation_xyzw", "link") + (
        ("position_tolerance", "orientation_tolerance") if goal else ()
    )
    g = _Fields(f.file, where, value, allowed + ("joints",))
    return PoseSpec(
        position=_three(g.vector("position", 3, "[x, y, z] in metres, world frame")),
        orientation_xyzw=_quaternion(g, "orientation_xyzw") if g.has("orientation_xyzw") else _missing(g),
        link=g.string("link", "tool0"),
        position_tolerance=g.number("position_tolerance", 1e-3, positive=True),
        orientation_tolerance=g.number("orientation_tolerance", 1e-2, positive=True),
    )


def _missing(g: _Fields) -> tuple[float, float, float, float]:
    g.fail("missing required field 'orientation_xyzw' (a unit quaternion [x, y, z, w])")


def _queries(f: _Fields, key: str, file: str) -> tuple[QuerySpec, ...]:
    out: list[QuerySpec] = []
    for i, item in enumerate(f.sequence(key, "queries, each {name, start, goal}")):
        q = _Fields(file, f"{f.at(key)}[{i}]", item, ("name", "description", "start", "goal"))
        name = q.string("name", what="a query name, e.g. M1")
        if name in {x.name for x in out}:
            q.fail(f"query name {name!r} is used twice", "name")
        if "/" in name:
            q.fail(f"query names may not contain '/'; got {name!r}", "name")
        out.append(
            QuerySpec(
                name=name,
                start=_state(q, "start", goal=False),
                goal=_state(q, "goal", goal=True),
                description=q.string("description", "") if q.has("description") else "",
            )
        )
    return tuple(out)


def _experiments(top: _Fields, file: str, shared: tuple[QuerySpec, ...] | None) -> tuple[ExperimentSpec, ...]:
    out: list[ExperimentSpec] = []
    path = Path(file)
    for i, item in enumerate(top.sequence("experiments", "experiments, each {name, person, queries}")):
        e = _Fields(file, f"experiments[{i}]", item, _EXPERIMENT_FIELDS)
        name = e.string("name", what="an experiment name, e.g. E1")
        if name in {x.name for x in out}:
            e.fail(f"experiment name {name!r} is used twice", "name")
        if any(c.isspace() for c in name):
            e.fail(f"experiment names may not contain spaces (OMPL logs keep only the last word); got {name!r}", "name")
        if e.has("queries"):
            queries = _queries(e, "queries", file)
        elif shared is not None:
            queries = shared
        else:
            e.fail("missing field 'queries' (and the scenario has no top-level 'queries' to share)")
        out.append(
            ExperimentSpec(
                name=name,
                person=_person(e, file),
                queries=queries,
                description=e.string("description", "") if e.has("description") else "",
                obstacles=_obstacles(e, "obstacles", path) if e.has("obstacles") else (),
                scene=_scene_file(e, path) if e.has("scene") else None,
            )
        )
    return tuple(out)


_EXPERIMENT_FIELDS = ("name", "description", "person", "queries", "obstacles", "scene")


def _person(e: _Fields, file: str) -> PersonSpec | None:
    """The experiment's person, or None for ``person: none`` (a scene without a person)."""
    raw = e.required("person", "{posture: E1|E2|E3, x, y, yaw, floor_z}, or none for a scene without a person")
    if isinstance(raw, str) and raw.strip().lower() == "none":
        return None
    p = _Fields(file, e.at("person"), raw, ("posture", "x", "y", "yaw", "floor_z"))
    posture = p.string("posture", what=f"a posture: {', '.join(POSTURES)}")
    if posture not in POSTURES:
        p.fail(f"unknown posture {posture!r}; valid postures: {', '.join(POSTURES)}", "posture")
    return PersonSpec(
        posture=posture,
        x=p.number("x", Placement.x),
        y=p.number("y", Placement.y),
        yaw=p.number("yaw", Placement.yaw),
        floor_z=p.number("floor_z", Placement.floor_z),
    )


def _scene_file(e: _Fields, path: Path) -> SceneFileSpec:
    """``scene``: a MoveIt PlanningScene YAML or ``.scene`` file, parsed now so a bad one fails before any run."""
    file = _file_field(e, "scene", path, (".yaml", ".yml", ".scene"), "a MoveIt scene file (.yaml or .scene)")
    spec = SceneFileSpec(file, file_sha256(file))
    try:
        spec.load()
    except HrievalError as exc:
        e.fail(str(exc), "scene")
    return spec


# -- reachability -------------------------------------------------------------------------------------
def scenario_model(scenario: Scenario):
    """The scenario's :class:`~hrieval.robot.model.RobotModel`: a known robot or URDF, with its SRDF's planning
    group, frozen joints and disabled pairs when ``srdf`` is given."""
    from hrieval.robot.model import load_robot

    if scenario.srdf:
        from hrieval.robot.srdf import load_robot_srdf

        return load_robot_srdf(scenario.robot, scenario.srdf)[0]
    return load_robot(scenario.robot)


def check_scenario_reach(scenario: Scenario) -> None:
    """Every pose has an IK solution within the joint limits; every joint state has the robot's dof and
    lies within its limits. Raises :class:`CampaignError` naming the experiment, query and field."""
    from hrieval.robot.ik import InverseKinematics, pose_matrix

    try:
        model = scenario_model(scenario)
    except HrievalError as exc:
        raise CampaignError(f"{scenario.source}: robot: {exc}") from exc
    for a in scenario.attached:
        try:
            model.link_index(a.link)
        except HrievalError as exc:
            raise CampaignError(f"{scenario.source}: attached {a.name}: {exc}") from exc
    solvers: dict[str, InverseKinematics] = {}
    seen: set[tuple] = set()
    for e in scenario.experiments:
        for q in e.queries:
            for part in ("start", "goal"):
                s = getattr(q, part)
                where = f"{scenario.source}: experiment {e.name}, query {q.name}, {part}"
                if (repr(s), part) in seen:
                    continue
                seen.add((repr(s), part))
                if isinstance(s, JointState):
                    if len(s.joints) != model.dof:
                        raise CampaignError(
                            f"{where}.joints: expected {model.dof} values ({', '.join(model.joint_names)}); "
                            f"got {len(s.joints)}"
                        )
                    qa = np.asarray(s.joints)[None]
                    if not model.within_bounds(qa)[0]:
                        j = int(np.flatnonzero((qa[0] < model.lower) | (qa[0] > model.upper))[0])
                        raise CampaignError(
                            f"{where}.joints: {model.joint_names[j]} = {qa[0, j]:.4f} is outside its limits "
                            f"[{model.lower[j]:.4f}, {model.upper[j]:.4f}]"
                        )
                    continue
                try:
                    ik = solvers.setdefault(s.link, InverseKinematics(model, link=s.link))
                except HrievalError as exc:
                    raise CampaignError(f"{where}.link: {exc}") from exc
                sol = ik.solve(pose_matrix(np.asarray(s.position), np.asarray(s.orientation_xyzw)))
                if len(sol.q) == 0:
                    raise CampaignError(
                        f"{where}.position: pose {list(s.position)} (orientation {list(s.orientation_xyzw)}) is out "
                        f"of reach of {s.link} on {scenario.robot}: no IK solution within the joint limits"
                    )


__all__ = [
    "FORMAT_VERSION",
    "PHONE",
    "AttachedSpec",
    "ExperimentSpec",
    "JointState",
    "PersonSpec",
    "PlannerSpec",
    "PoseSpec",
    "QuerySpec",
    "Scenario",
    "ObstacleSpec",
    "ProblemRef",
    "SceneFileSpec",
    "check_scenario_reach",
    "file_sha256",
    "load_scenario",
    "read_mesh",
    "scenario_model",
    "loads_scenario",
    "scenario_names",
    "scenario_path",
]
