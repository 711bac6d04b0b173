"""MotionBenchMaker-style problem sets: folders (or a ``.tar.bz2``) of ``sceneNNNN.yaml`` + ``requestNNNN.yaml``
pairs, one folder per scenario (``problems/<scenario>_<robot>/``), run with a planner on a URDF + SRDF robot.

Every problem yields a :class:`ProblemOutcome`; a problem whose start or goal is invalid in our model is
counted as such with the reason (which body collides), never dropped. Solved paths are re-checked densely
against the exact geometry (coal on the collision meshes and the scene's primitives) when ``exact_check``.
"""

from __future__ import annotations

import hashlib
import os
import re
import tarfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hrieval.campaign.scenario import JointState, PoseSpec, Scenario
from hrieval.collision.checker import CollisionChecker
from hrieval.errors import CampaignError, HrievalError
from hrieval.planning.backend import PipelineConfig, PlanningContext
from hrieval.planning.result import JointGoal, PlanStatus, PoseGoal, Query
from hrieval.robot.model import RobotModel
from hrieval.robot.spheres import RobotSpheres
from hrieval.scene.moveit import MotionRequest, PlanningScene, parse_motion_request, parse_planning_scene

_PAIR = re.compile(r"(?:^|/)(?P<dir>[^/]+)/(?P<kind>scene|request)(?P<num>\d+)\.yaml$")


@dataclass(frozen=True)
class Problem:
    scenario: str
    """The folder name without the robot suffix (``table_pick`` for ``table_pick_ur5``)."""
    index: int
    scene: PlanningScene
    request: MotionRequest

    @property
    def name(self) -> str:
        return f"{self.scenario}/{self.index:04d}"


def _scenario_name(folder: str) -> str:
    head, _, tail = folder.rpartition("_")
    return head if head and tail in ("ur5", "panda", "fetch", "baxter") else folder


#: (folder, number) -> kind ("scene" / "request") -> (label, text): the files of a problem set.
_Texts = dict[tuple[str, int], dict[str, tuple[str, str]]]


def _folder_texts(source: Path) -> _Texts:
    texts: _Texts = {}
    for p in sorted(source.rglob("*.yaml")):
        m = _PAIR.search(p.as_posix())
        if m:
            texts.setdefault((m["dir"], int(m["num"])), {})[m["kind"]] = (str(p), p.read_text())
    return texts


def _tar_texts(source: Path) -> _Texts:
    texts: _Texts = {}
    try:
        with tarfile.open(source) as tar:
            for member in tar.getmembers():
                m = _PAIR.search(member.name)
                if m and member.isfile() and (data := tar.extractfile(member)) is not None:
                    label = f"{source.name}:{member.name}"
                    texts.setdefault((m["dir"], int(m["num"])), {})[m["kind"]] = (label, data.read().decode())
    except (tarfile.TarError, EOFError, OSError) as exc:
        raise CampaignError(f"problems {source}: not a readable tar archive ({exc})") from None
    return texts


def problem_texts(source: str | Path) -> _Texts:
    """Every scene/request file of a folder or tarball, by (folder, number); CampaignError when there is none."""
    source = Path(source)
    if source.is_dir():
        texts = _folder_texts(source)
    elif source.is_file() and source.name.endswith((".tar.bz2", ".tar.gz", ".tar", ".tgz")):
        texts = _tar_texts(source)
    else:
        raise CampaignError(f"problems {source}: expected a folder or a .tar.bz2 of sceneNNNN.yaml + requestNNNN.yaml")
    if not texts:
        raise CampaignError(f"problems {source}: no sceneNNNN.yaml / requestNNNN.yaml pairs found")
    return texts


def _selected(
    source: Path, texts: _Texts, scenario: str | None, limit: int | None
) -> Iterator[tuple[str, int, dict[str, tuple[str, str]]]]:
    """(scenario, number, pair) of the selected problems, by scenario then number; ``limit`` per scenario."""
    scenarios = sorted({_scenario_name(d) for d, _ in texts})
    if scenario is not None and scenario not in scenarios:
        raise CampaignError(f"problems {source}: no scenario {scenario!r}; scenarios: {', '.join(scenarios)}")
    if limit is not None and limit < 1:
        raise CampaignError(f"problems {source}: the limit per scenario must be at least 1; got {limit}")
    counts: dict[str, int] = {}
    for (folder, num), pair in sorted(texts.items()):
        name = _scenario_name(folder)
        if scenario is not None and name != scenario:
            continue
        if set(pair) != {"scene", "request"}:
            missing = ({"scene", "request"} - set(pair)).pop()
            raise CampaignError(f"problems {source}: {folder}/{missing}{num:04d}.yaml is missing")
        if limit is not None and counts.get(name, 0) >= limit:
            continue
        counts[name] = counts.get(name, 0) + 1
        yield name, num, pair


def iter_problems(source: str | Path, *, scenario: str | None = None, limit: int | None = None) -> Iterator[Problem]:
    """Problems of a folder or tarball, by scenario then index; ``limit`` per scenario."""
    for name, num, pair in _selected(Path(source), problem_texts(source), scenario, limit):
        scene = parse_planning_scene(pair["scene"][1], source=pair["scene"][0])
        request = parse_motion_request(pair["request"][1], source=pair["request"][0])
        yield Problem(name, num, scene, request)


def problem_set_scenario(
    source: str | Path,
    *,
    robot: str | Path,
    srdf: str | Path,
    self_spheres: str | Path | None = None,
    spheres: str | Path | None = None,
    planners: Sequence[str] = ("RRTConnect",),
    time_limit: float = 1.0,
    runs: int = 1,
    seed: int = 0,
    resolution: float = 0.015,
    name: str | None = None,
    exact_primitives: bool = False,
    pair_tables: bool = False,
) -> Scenario:
    """A problem set as a campaign scenario: one experiment per problem (``box_0001``), its scene file as the
    world (no table, no person), one query ``q`` with the request's start and goal (joints in the robot's
    joint order, or a pose). The experiments keep the identity of their scene and request (sha256 of each file), so a
    campaign stores them as it stores E1–E3 and a resumed one finds them again. Every problem of the set is
    in it (the campaign's identity); :func:`select_problems` names the experiments of a part of it.
    ``exact_primitives``, ``pair_tables``: :attr:`~hrieval.campaign.scenario.Scenario.exact_primitives`,
    :attr:`~hrieval.campaign.scenario.Scenario.pair_tables`.

    Scene texts of a tarball are written once to ``$HRIEVAL_CACHE/problems/<sha256>.yaml`` (content-addressed),
    where the workers read them. Raises :class:`CampaignError` (naming the file and field) for a bad set, robot,
    planner or a request this robot cannot take (another group, missing joints, a pose goal of a link it does not
    have). A pose goal is stored as one (:class:`~hrieval.campaign.scenario.PoseSpec`) and solved by IK in each run.
    """
    from hrieval.campaign.scenario import (
        ExperimentSpec,
        PlannerSpec,
        ProblemRef,
        QuerySpec,
        SceneFileSpec,
        file_sha256,
    )
    from hrieval.planning.configs import planner_config, resolve_planner
    from hrieval.robot.srdf import load_robot_srdf

    src = Path(source)
    robot_path, srdf_path = _existing(robot, "robot URDF"), _existing(srdf, "SRDF")
    self_path = _existing(self_spheres, "spherized URDF") if self_spheres is not None else ""
    spheres_path = _existing(spheres, "spherized URDF") if spheres is not None else ""
    try:
        model, _ = load_robot_srdf(robot_path, srdf_path)
        specs = tuple(PlannerSpec(p, planner_config(resolve_planner(p))) for p in dict.fromkeys(planners))
    except HrievalError as exc:
        raise CampaignError(str(exc)) from exc
    experiments = []
    for set_name, num, pair in _selected(src, problem_texts(src), None, None):
        (scene_label, scene_text), (request_label, request_text) = pair["scene"], pair["request"]
        try:
            request = parse_motion_request(request_text, source=request_label)
            parse_planning_scene(scene_text, source=scene_label)  # a bad scene fails here, before any run
            start, goal = _problem_query(request, model)
        except HrievalError as exc:
            raise CampaignError(str(exc)) from exc
        scene_file = _cached_text(scene_text, scene_label) if not Path(scene_label).is_file() else Path(scene_label)
        experiments.append(
            ExperimentSpec(
                name=f"{set_name}_{num:04d}",
                person=None,
                queries=(QuerySpec("q", JointState(tuple(map(float, start))), goal),),
                scene=SceneFileSpec(str(scene_file), _text_sha256(scene_text), scene_label),
                problem=ProblemRef(set_name, num, request_label, _text_sha256(request_text)),
            )
        )
    file_sha256(robot_path)  # readable (its bytes are part of the scenario's identity through the robot cache)
    return Scenario(
        name=name or f"problems-{model.name}",
        planners=specs,
        experiments=tuple(experiments),
        robot=str(robot_path),
        attached=(),
        time_limit=float(time_limit),
        runs=int(runs),
        seed=int(seed),
        resolution=float(resolution),
        exact_primitives=bool(exact_primitives),
        pair_tables=bool(pair_tables),
        description=f"problem set {src}",
        source=str(src),
        srdf=str(srdf_path),
        self_spheres=str(self_path),
        spheres=str(spheres_path),
        table=False,
    )


def select_problems(scenario: Scenario, *, set_name: str | None = None, limit: int | None = None) -> list[str]:
    """Names of the experiments of a problem-set scenario: those of ``set_name`` (a problem set's scenario,
    ``table_pick``) and the first ``limit`` of each set, by index."""
    sets = sorted({e.problem.set for e in scenario.experiments if e.problem is not None})
    if not sets:
        raise CampaignError(f"scenario {scenario.name} is not a problem set")
    if set_name is not None and set_name not in sets:
        raise CampaignError(f"problems {scenario.source}: no scenario {set_name!r}; scenarios: {', '.join(sets)}")
    if limit is not None and limit < 1:
        raise CampaignError(f"problems {scenario.source}: the limit per scenario must be at least 1; got {limit}")
    counts: dict[str, int] = {}
    out = []
    for e in scenario.experiments:
        if e.problem is None or set_name not in (None, e.problem.set):
            continue
        counts[e.problem.set] = counts.get(e.problem.set, 0) + 1
        if limit is None or counts[e.problem.set] <= limit:
            out.append(e.name)
    return out


def _existing(path: str | Path, what: str) -> Path:
    p = Path(path).resolve()
    if not p.is_file():
        raise CampaignError(f"{what} {path} does not exist")
    return p


def _text_sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _cached_text(text: str, label: str) -> Path:
    """``text`` written (once) to the content-addressed cache of problem files."""
    from hrieval.robot.model import cache_dir

    path = cache_dir() / "problems" / f"{_text_sha256(text)}.yaml"
    if not path.is_file():
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp")
            tmp.write_text(text)
            os.replace(tmp, path)
        except OSError as exc:
            raise CampaignError(f"cannot write {label} to the cache {path.parent}: {exc}") from None
    return path


def _problem_query(request: MotionRequest, model: RobotModel) -> tuple[np.ndarray, JointState | PoseSpec]:
    """Start (the model's joint order) and goal of a request as a campaign stores them: a joint goal in the
    model's joint order, or a pose goal of one of the model's links with the request's tolerances (solved by
    IK in each run: no valid solution is the run's INVALID_GOAL, counted and listed like an invalid start)."""
    if model.group and request.group != model.group:
        raise CampaignError(
            f"request {request.path}: group_name {request.group!r} is not the robot's group {model.group!r}"
        )
    start = request.vector(model.joint_names, request.start, "start_state")
    if request.joint_goal is not None:
        goal = request.vector(model.joint_names, request.joint_goal, "goal_constraints[0].joint_constraints")
        return start, JointState(tuple(map(float, goal)))
    pg = request.pose_goal
    assert pg is not None  # parse_motion_request gives a request a joint goal or a pose goal
    if pg.link not in model.link_names:
        raise CampaignError(
            f"request {request.path}: goal_constraints[0].position_constraints[0].link_name: {pg.link!r} is not a "
            f"link of {model.name}"
        )
    x, y, z = (float(v) for v in pg.position)
    qx, qy, qz, qw = (float(v) for v in pg.orientation_xyzw)
    return start, PoseSpec(
        (x, y, z),
        (qx, qy, qz, qw),
        link=pg.link,
        position_tolerance=float(pg.position_tolerance),
        orientation_tolerance=float(pg.orientation_tolerance),
    )


def problem_query(problem: Problem, model: RobotModel) -> Query:
    """The planning query of a problem: start and goal in the model's joint order (pose goals through IK)."""
    req = problem.request
    if model.group and req.group != model.group:
        raise CampaignError(f"request {req.path}: group_name {req.group!r} is not the robot's group {model.group!r}")
    start = req.vector(model.joint_names, req.start, "start_state")
    goal: JointGoal | PoseGoal
    if req.joint_goal is not None:
        goal = JointGoal(req.vector(model.joint_names, req.joint_goal, "goal_constraints[0].joint_constraints"))
    else:
        pg = req.pose_goal
        assert pg is not None  # parse_motion_request gives a request a joint goal or a pose goal
        goal = PoseGoal(
            pg.position, pg.orientation_xyzw, link=pg.link, position_tolerance=pg.position_tolerance,
            orientation_tolerance=pg.orientation_tolerance,
        )  # fmt: skip
    return Query(start=start, goal=goal, name=problem.name)


@dataclass(frozen=True)
class ProblemOutcome:
    problem: str
    scenario: str
    valid: bool
    """Start and goal collision-free in our model."""
    reason: str
    """Why not valid / not solved ("" when solved)."""
    solved: bool
    status: str
    plan_time_s: float
    simplify_time_s: float
    path: np.ndarray = field(repr=False)
    """(N, dof) float64 final path ((0, dof) when unsolved)."""
    exact_free: bool | None = None
    """Solved path free against coal on the meshes at every checked state (None: not checked)."""


def run_problem(
    problem: Problem,
    model: RobotModel,
    spheres: RobotSpheres,
    *,
    planner: str = "RRTConnect",
    time_limit: float = 1.0,
    seed: int = 0,
    resolution: float = 0.015,
    pipeline: PipelineConfig = PipelineConfig(),
    exact_check: bool = False,
    exact_states: int = 200,
) -> ProblemOutcome:
    """Plan one problem; invalid start/goal states are outcomes with their reason, not errors."""
    world = problem.scene.world(robot_links=model.link_names)
    checker = CollisionChecker(model, spheres, world, resolution=resolution)
    context = PlanningContext(checker, pipeline=pipeline)
    query = problem_query(problem, model)
    res = context.plan(query, planner, time_limit=time_limit, seed=seed)
    valid = res.status not in (PlanStatus.INVALID_START, PlanStatus.INVALID_GOAL)
    exact = None
    if res.solved and exact_check:
        exact = exact_path_free(model, spheres, world, res.path, states=exact_states)
    return ProblemOutcome(
        problem=problem.name,
        scenario=problem.scenario,
        valid=valid,
        reason=res.reason,
        solved=res.solved,
        status=res.status.name,
        plan_time_s=res.times.plan,
        simplify_time_s=res.times.simplify,
        path=res.path,
        exact_free=exact,
    )


def exact_path_free(model: RobotModel, spheres: RobotSpheres, world, path: np.ndarray, *, states: int = 200) -> bool:
    """The path (N, dof), resampled to ``states`` states along its length, has no exact (coal) contact."""
    from hrieval.collision.exact import ExactChecker

    return _dense_free(ExactChecker(model, spheres, world), path, states)


def exact_notes(
    exact: Any, query: Query, status: PlanStatus, path: np.ndarray, *, states: int = 200
) -> dict[str, float | bool]:
    """What the exact geometry (coal on the collision meshes and the scene's primitives, ``exact`` a
    :class:`~hrieval.collision.exact.ExactChecker` of the scene) says about a problem's run, for its record's
    extra: for an invalid start or goal, that state's distance to the world (``exact_start_m`` /
    ``exact_goal_m``, m; > 0: valid in the exact geometry, invalid only in our conservative model); for a
    solved run, ``exact_free``: no contact at ``states`` states along the path (:func:`exact_path_free`)."""
    if status == PlanStatus.EXACT and len(path):
        return {"exact_free": _dense_free(exact, path, states)}
    if status == PlanStatus.INVALID_START:
        key, q = "exact_start_m", query.start
    elif status == PlanStatus.INVALID_GOAL and isinstance(query.goal, JointGoal):
        key, q = "exact_goal_m", query.goal.q
    else:
        return {}
    result = exact.check(np.asarray(q, dtype=np.float64)[None])
    return {key: float(result.distance[0]), f"{key[:-2]}self_contact": bool(result.self_collision[0])}


def _dense_free(exact: Any, path: np.ndarray, states: int) -> bool:
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], max(states, len(path)))
    dense = np.stack([np.interp(t, s, path[:, j]) for j in range(path.shape[1])], axis=1)
    return not bool(exact.contact(dense).contact.any())


def summarise(outcomes: list[ProblemOutcome]) -> dict[str, dict[str, float]]:
    """Per scenario (and "all"): total, valid, solved, exact_free, plan-time median (s)."""
    out: dict[str, dict[str, float]] = {}
    for key in sorted({o.scenario for o in outcomes}) + ["all"]:
        sel = [o for o in outcomes if key in ("all", o.scenario)]
        times = [o.plan_time_s for o in sel if o.solved]
        out[key] = {
            "total": len(sel),
            "valid": sum(o.valid for o in sel),
            "solved": sum(o.solved for o in sel),
            "exact_free": sum(bool(o.exact_free) for o in sel),
            "plan_median_s": float(np.median(times)) if times else float("nan"),
        }
    return out


def load_problem_robot(
    urdf: str | Path, srdf: str | Path, *, spherized: str | Path | None = None, pair_tables: bool = False
) -> tuple[RobotModel, RobotSpheres]:
    """The robot of a problem set: spheres fitted to the collision meshes (conservative) against the world;
    for self-collision the spheres of ``spherized`` when given (VAMP's model), else the fitted capsules; with
    ``pair_tables``, the near self pairs decided by their tables (:func:`hrieval.collision.pair_tables.
    with_pair_tables`). The same robot a campaign of the set loads (:func:`hrieval.campaign.scenes.scenario_robot`,
    kept per process)."""
    from hrieval.campaign.scenes import _robot

    model, spheres = _robot(str(urdf), str(srdf), "", "" if spherized is None else str(spherized), (), pair_tables)
    return model, spheres


__all__ = [
    "HrievalError",
    "load_problem_robot",
    "Problem",
    "ProblemOutcome",
    "exact_notes",
    "iter_problems",
    "problem_query",
    "problem_set_scenario",
    "problem_texts",
    "select_problems",
    "run_problem",
    "summarise",
]
