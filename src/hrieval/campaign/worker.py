"""What a campaign worker does: build (and keep) the scene of an experiment, run jobs, return records.

:func:`execute_job` is the pure part: the same job gives the same records (timings apart) in any process.
:func:`main` is the worker *process* (``python -m hrieval.campaign.worker``) that both executors drive
through :class:`hrieval.campaign.sandbox.Sandbox`: it reads pickled requests on stdin and writes pickled
replies on a private copy of stdout; anything native code prints to stdout goes to stderr instead, so it
cannot corrupt the stream.

Building a scene (robot, spheres, distance grid, IK of the starts) takes seconds, so a worker keeps the
last few it built (:data:`MAX_SCENES`); the distance grids are also cached on disk (``~/.cache/hrieval``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import pickle
import signal
import socket
import struct
import sys
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any

import numpy as np

from hrieval.campaign.jobs import Job, RunSpec
from hrieval.campaign.scenario import ExperimentSpec, JointState, PoseSpec, QuerySpec, Scenario
from hrieval.errors import CampaignError, HrievalError, PlanningError
from hrieval.store.provenance import config_hash
from hrieval.store.records import Roadmap, RunRecord

MAX_SCENES = 4
#: Test hook: ``kind:planner:run[:query]`` items, comma-separated; kind is ``crash`` (the worker process
#: is killed), ``hang`` (sleeps: a deadlock), ``spin`` (busy loop forever) or ``raise`` (the plan
#: raises). Only read by worker processes.
FAULT_ENV = "HRIEVAL_TEST_FAULT"


@dataclass
class Scene:
    """An experiment's planning setup and its queries, resolved once per worker."""

    setup: Any
    """:class:`hrieval.planning.experiment.ExperimentSetup`."""
    queries: dict[str, Any]
    """Query name -> :class:`hrieval.planning.result.Query`."""
    resolved: list[dict[str, Any]]
    """JSON-able description of each query with its start as a joint state (what the store keeps)."""
    exact: Any = None
    """:class:`hrieval.collision.clearance.ExactClearance` of the scene (coal), built with the scene (outside the
    runs' watchdog and timing; its kernels are compiled by the warm-up, :mod:`hrieval.campaign.warmup`)."""
    coal_checker: Any = None
    """:class:`hrieval.collision.exact.ExactChecker` of the scene: the exact re-checks of a problem set's runs."""
    recheck: bool = False
    """Runs are re-checked with :attr:`coal_checker` (a problem set's, or a world with a cylinder or mesh, which
    :class:`~hrieval.collision.clearance.ExactClearance` does not measure) and store the planner's clearance
    bound only, instead of the exact clearances."""

    def clearance(self, path: np.ndarray) -> tuple[Any, float]:
        """The labelled clearances (:class:`hrieval.metrics.ClearanceMetrics`) of a final path, and the
        seconds they took (the exact distances on the meshes, the bound from the planner's checker)."""
        setup = self.setup
        exact = self.exact_clearance()
        t0 = time.perf_counter()
        context = setup.context
        resolution = context.pipeline.longest_valid_segment_fraction * context.extent
        metrics = exact.metrics(path, bound=setup.checker.check(path).clearance, resolution_rad=resolution)
        return metrics, time.perf_counter() - t0

    def exact_checker(self) -> Any:
        """The scene's :class:`~hrieval.collision.exact.ExactChecker` (coal contact and distance), built once."""
        from hrieval.collision.exact import ExactChecker

        if self.coal_checker is None:
            setup = self.setup
            self.coal_checker = ExactChecker(setup.model, setup.spheres, setup.world)
        return self.coal_checker

    def exact_clearance(self) -> Any:
        """The scene's :class:`~hrieval.collision.clearance.ExactClearance` (its coal objects), built once."""
        from hrieval.collision.clearance import ExactClearance

        if self.exact is None:
            setup = self.setup
            self.exact = ExactClearance(
                setup.model, setup.spheres, setup.world, clearance_ignore=setup.checker.clearance_ignore
            )
        return self.exact


_SCENES: OrderedDict[str, Scene] = OrderedDict()


def scene_key(scenario: Scenario, experiment: str) -> str:
    """Hash of everything that shapes the scene of ``experiment`` (not the planners, runs or time limit)."""
    d = scenario.to_dict()
    e = next(x for x in d["experiments"] if x["name"] == experiment)
    world = {k: d[k] for k in ("srdf", "self_spheres", "table", "obstacles") if k in d}  # absent: key unchanged
    return config_hash({k: d[k] for k in ("robot", "attached", "resolution", "pipeline")} | world | {"experiment": e})


def scene(scenario: Scenario, experiment: str) -> Scene:
    """The scene of ``experiment``, from this process's cache or built now."""
    key = scene_key(scenario, experiment)
    if key in _SCENES:
        _SCENES.move_to_end(key)
        return _SCENES[key]
    built = build_scene(scenario, scenario.experiment(experiment))
    _SCENES[key] = built
    while len(_SCENES) > MAX_SCENES:
        _SCENES.popitem(last=False)
    return built


def build_scene(scenario: Scenario, spec: ExperimentSpec) -> Scene:
    """Robot + attached bodies, the person in the spec's posture and placement, the checker, the queries.

    A pose start is resolved as :func:`hrieval.planning.experiment.manoeuvre_query` does: the valid IK
    solution closest to HOME. Raises :class:`CampaignError` when a start has no valid solution.
    """
    from hrieval.planning.experiment import setup_experiment
    from hrieval.planning.result import JointGoal, PoseGoal, Query
    from hrieval.scene.experiments import Experiment, home

    if scenario.custom_world or spec.person is None:
        from hrieval.campaign.scenes import custom_setup

        setup = custom_setup(scenario, spec)
    else:
        exp = Experiment(
            spec.name, spec.person.posture, (), placement=spec.person.placement(), description=spec.description
        )
        try:
            setup = setup_experiment(
                exp,
                robot=scenario.robot,
                attached=tuple(a.box() for a in scenario.attached),
                resolution=scenario.resolution,
                pipeline=scenario.pipeline,
            )
        except HrievalError as exc:
            raise CampaignError(f"{scenario.source}: experiment {spec.name}: cannot build the scene: {exc}") from exc
    context = setup.context
    queries: dict[str, Query] = {}
    resolved: list[dict[str, Any]] = []
    for q in spec.queries:
        start = _start_state(scenario, spec, q, setup, home())
        goal: JointGoal | PoseGoal
        if isinstance(q.goal, JointState):
            goal = JointGoal(np.asarray(q.goal.joints, dtype=np.float64))
        else:
            g: PoseSpec = q.goal
            goal = PoseGoal(
                position=np.asarray(g.position, dtype=np.float64),
                orientation_xyzw=np.asarray(g.orientation_xyzw, dtype=np.float64),
                link=g.link,
                position_tolerance=g.position_tolerance,
                orientation_tolerance=g.orientation_tolerance,
            )
            if spec.problem is None and len(context.goal_states(goal, start)) == 0:
                raise CampaignError(
                    f"{scenario.source}: experiment {spec.name}, query {q.name}, goal: every IK solution of the goal "
                    f"pose {list(g.position)} is in collision or outside the joint limits"
                )
        queries[q.name] = Query(start=start, goal=goal, name=f"{spec.name}/{q.name}")
        resolved.append(
            {
                "name": q.name,
                "description": q.description,
                "start_joints": start.tolist(),
                "start": _spec_dict(q.start),
                "goal": _spec_dict(q.goal),
            }
        )
    from hrieval.collision.clearance import exact_clearance_supports

    recheck = spec.problem is not None or not exact_clearance_supports(setup.world)
    built = Scene(setup=setup, queries=queries, resolved=resolved, recheck=recheck)
    if not recheck:
        built.exact_clearance()  # with the scene: outside the runs' watchdog and timing
    else:  # re-checked with coal's contact and distance instead (exact_notes)
        built.exact_checker()
    return built


def problem_resolved(spec: ExperimentSpec) -> list[dict[str, Any]] | None:
    """The resolved queries (as :func:`build_scene` gives them) of a problem set's experiment whose starts are
    joint states, without building its scene (an invalid start is one of its runs, not an error); None for
    any other experiment."""
    if spec.problem is None or not all(isinstance(q.start, JointState) for q in spec.queries):
        return None
    return [
        {
            "name": q.name,
            "description": q.description,
            "start_joints": list(_spec_dict(q.start)["joints"]),
            "start": _spec_dict(q.start),
            "goal": _spec_dict(q.goal),
        }
        for q in spec.queries
    ]


def _spec_dict(s: JointState | PoseSpec) -> dict[str, Any]:
    if isinstance(s, JointState):
        return {"joints": list(s.joints)}
    return {
        "position": list(s.position),
        "orientation_xyzw": list(s.orientation_xyzw),
        "link": s.link,
        "position_tolerance": s.position_tolerance,
        "orientation_tolerance": s.orientation_tolerance,
    }


def _start_state(scenario, spec, q: QuerySpec, setup, home) -> np.ndarray:
    where = f"{scenario.source}: experiment {spec.name}, query {q.name}, start"
    context = setup.context
    if isinstance(q.start, JointState):
        start = np.asarray(q.start.joints, dtype=np.float64)
        why = context.diagnose(start) if spec.problem is None else ""  # a problem's invalid start is a run
        if why:
            raise CampaignError(f"{where}: joint state invalid: {why}")
        return start
    s: PoseSpec = q.start
    try:
        return context.start_state(np.asarray(s.position), np.asarray(s.orientation_xyzw), link=s.link, reference=home)
    except PlanningError as exc:
        raise CampaignError(f"{where}: {exc}") from exc


# -- running ------------------------------------------------------------------------------------------
def worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _jsonable(value: Any, depth: int = 0) -> Any:
    """``value`` as JSON: non-finite floats as None, containers up to 3 levels deep, anything else its repr."""
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, np.generic):
        return _jsonable(value.item(), depth)
    container = _jsonable_container(value, depth) if depth < 3 else None
    return repr(value)[:200] if container is None else container


def _jsonable_container(value: Any, depth: int) -> dict | list | None:
    """A dict, a list or tuple of at most 64 items, or a dataclass, with its items made :func:`_jsonable`;
    None for anything else."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v, depth + 1) for k, v in value.items()}
    if isinstance(value, list | tuple) and len(value) <= 64:
        return [_jsonable(v, depth + 1) for v in value]
    if hasattr(value, "__dataclass_fields__"):
        return {k: _jsonable(getattr(value, k), depth + 1) for k in value.__dataclass_fields__}
    return None


def failure_record(spec: RunSpec, status: int, reason: str, *, roadmap: Roadmap | None = None, **kw: Any) -> RunRecord:
    """A record for a run that produced no plan result (worker crash, timeout, exception)."""
    from hrieval.planning.result import PlanStatus

    return RunRecord(
        key=spec.key,
        seed=spec.seed,
        status=int(status),
        status_name=PlanStatus(status).name,
        reason=reason,
        roadmap=roadmap,
        **kw,
    )


def record_from_result(
    spec: RunSpec,
    result: Any,
    *,
    roadmap: Roadmap | None,
    started_at: float,
    wall_s: float,
    clearance: Any = None,
    clearance_s: float = 0.0,
) -> RunRecord:
    """A :class:`RunRecord` from a :class:`hrieval.planning.result.PlanResult`.

    ``clearance`` (:class:`hrieval.metrics.ClearanceMetrics`) gives the exact clearances; their cost
    ``clearance_s`` is kept in ``extra["exact_clearance_s"]``, not in pt: T stays the plan pipeline's time
    (what the planners are compared on). Without it the record's clearance is the planner's bound, stored
    under the bound's names only (``clearance`` / ``clearance_min`` stay NaN).
    """
    m = result.metrics
    t = result.times
    path = np.asarray(result.path, dtype=np.float64)
    tcp = np.asarray(result.tcp_path, dtype=np.float64)
    common = dict(
        key=spec.key,
        seed=spec.seed,
        status=int(result.status),
        status_name=result.status.name,
        reason=result.reason,
        time_plan_s=float(t.plan),
        time_interpolate_s=float(t.interpolate),
        time_simplify_s=float(t.simplify),
        time_process_s=float(t.process),
        joint_path=path,
        tcp_path=tcp,
        roadmap=roadmap,
        extra=_jsonable({**result.extra, **({"exact_clearance_s": float(clearance_s)} if clearance else {})}),
        worker=worker_id(),
        started_at=started_at,
        wall_s=wall_s,
    )
    if m is None:
        return RunRecord(**common)
    if clearance is None:
        mean, low = math.nan, math.nan
        parts = {"clearance_bound": float(m.clearance_mean), "clearance_bound_min": float(m.clearance_min)}
    else:
        named = clearance.named()
        mean, low = named.pop("clearance"), named.pop("clearance_min")
        parts = named
    return RunRecord(
        **common,
        length=float(m.length),
        smoothness=float(m.smoothness),
        clearance_mean=mean,
        clearance_min=low,
        clearance_parts=parts,
        tcp_length_m=float(m.tcp_length_m),
        correct=bool(m.correct),
        waypoints=int(m.waypoints),
    )


def execute_job(job: Job, emit: Callable[[RunRecord], None], *, on_ready: Callable[[], None] | None = None) -> None:
    """Run every run of ``job`` in order and ``emit`` one record per run.

    An exception inside a plan is recorded as a CRASH of that run (with the exception), not raised; a
    scene that cannot be built raises :class:`CampaignError`.
    """
    from hrieval.planning.result import PlanStatus

    sc = scene(job.scenario, job.experiment)
    if on_ready is not None:
        on_ready()
    faults = _faults()
    context = sc.setup.context
    recheck = sc.recheck
    for spec in job.runs:
        roadmap: Roadmap | None = ("reused" if spec.reuse_roadmap else "fresh") if job.roadmap_job else None
        _maybe_fault(faults, spec)
        started = time.time()
        t0 = time.perf_counter()
        try:
            result = context.plan(
                sc.queries[spec.key.query],
                job.config,
                time_limit=job.time_limit,
                seed=spec.seed,
                reuse_roadmap=spec.reuse_roadmap,
                budget=job.scenario.budget,
            )
        except Exception as exc:  # a failing plan is a recorded run; the campaign goes on
            tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
            emit(
                failure_record(
                    spec,
                    PlanStatus.CRASH,
                    f"plan raised {tb}",
                    roadmap=roadmap,
                    worker=worker_id(),
                    started_at=started,
                    wall_s=time.perf_counter() - t0,
                )
            )
            continue
        clearance, clearance_s = (None, 0.0)
        if result.metrics is not None and len(result.path) and not recheck:
            clearance, clearance_s = sc.clearance(result.path)
        if recheck:  # re-checked in the exact geometry (outside the plan's timing): exact_notes
            from hrieval.campaign.problems import exact_notes

            note = exact_notes(sc.exact_checker(), sc.queries[spec.key.query], result.status, result.path)
            result = dataclasses.replace(result, extra={**result.extra, **note}) if note else result
        emit(
            record_from_result(
                spec,
                result,
                roadmap=roadmap,
                started_at=started,
                wall_s=time.perf_counter() - t0,
                clearance=clearance,
                clearance_s=clearance_s,
            )
        )


def _faults() -> list[tuple[str, str, int, str | None]]:
    text = os.environ.get(FAULT_ENV, "")
    out = []
    for item in filter(None, (s.strip() for s in text.split(","))):
        parts = item.split(":")
        out.append((parts[0], parts[1], int(parts[2]), parts[3] if len(parts) > 3 else None))
    return out


def _maybe_fault(faults, spec: RunSpec) -> None:
    for kind, planner, run, query in faults:
        if planner == spec.key.planner and run == spec.key.run and query in (None, spec.key.query):
            if kind == "crash":
                os.kill(os.getpid(), signal.SIGKILL)
            elif kind == "hang":
                time.sleep(3600)
            elif kind == "spin":
                while True:
                    pass
            elif kind == "raise":
                raise RuntimeError(f"injected fault for {spec.key}")


# -- the worker process -------------------------------------------------------------------------------
_HEADER = struct.Struct("<Q")


def write_frame(stream: IO[bytes], obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def read_frame(stream: IO[bytes]) -> Any:
    head = _read_exact(stream, _HEADER.size)
    if head is None:
        raise EOFError
    (n,) = _HEADER.unpack(head)
    body = _read_exact(stream, n)
    if body is None:
        raise EOFError
    return pickle.loads(body)


def _read_exact(stream: IO[bytes], n: int) -> bytes | None:
    chunks = []
    while n:
        chunk = stream.read(n)
        if not chunk:
            return None
        chunks.append(chunk)
        n -= len(chunk)
    return b"".join(chunks)


def main() -> None:
    """The worker process: requests on stdin, replies on a private duplicate of stdout."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it stops the workers
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # native code printing to stdout lands on stderr, not in the reply stream
    sys.stdout = sys.stderr
    inp = sys.stdin.buffer
    write_frame(out, ("hello", worker_id()))
    while True:
        try:
            msg = read_frame(inp)
        except (EOFError, OSError):
            return  # the parent went away
        kind = msg[0]
        if kind == "exit":
            # Without the interpreter's teardown (OMPL, numba and coal objects: a second or more on a loaded
            # machine, which the campaign waited for): everything this worker owes is written already.
            out.flush()
            sys.stderr.flush()
            os._exit(0)
        if kind == "warm":  # compile the kernels / fit the spheres before any timed run (campaign.warmup)
            _, scenario, tasks = msg
            try:
                from hrieval.campaign.warmup import warm

                write_frame(out, ("warm_ok", warm(scenario, tasks)))
            except Exception as exc:
                write_frame(out, ("warm_error", _message(exc)))
            continue
        if kind == "scene":
            _, scenario, experiment = msg
            try:
                write_frame(out, ("scene_ok", experiment, scene(scenario, experiment).resolved))
            except Exception as exc:
                write_frame(out, ("scene_error", experiment, _message(exc)))
            continue
        if kind == "job":
            job: Job = msg[1]
            jid = job.id

            def emit(rec: RunRecord, jid: int = jid) -> None:
                write_frame(out, ("record", jid, rec))

            def ready(jid: int = jid) -> None:
                write_frame(out, ("ready", jid))

            try:
                execute_job(job, emit, on_ready=ready)
                write_frame(out, ("done", job.id))
            except Exception as exc:
                write_frame(out, ("job_error", job.id, _message(exc)))


def _message(exc: BaseException) -> str:
    if isinstance(exc, HrievalError):
        return str(exc)
    return "".join(traceback.format_exception_only(type(exc), exc)).strip()


if __name__ == "__main__":
    main()
