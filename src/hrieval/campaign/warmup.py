"""Work a campaign worker does once, before its first timed run: compile the kernels, fit the spheres.

The collision kernels (:mod:`hrieval.collision.kernel`) and the exact clearance's bounds
(:mod:`hrieval.collision.clearance_bounds`) are numba functions compiled on their first call and cached on
disk (``NUMBA_CACHE_DIR``, default next to the source); the robot's sphere model is fitted once and cached
under ``HRIEVAL_CACHE``. On a fresh install both happened inside the first runs: compiling ``check_motion``
in the middle of a planner's ``solve()`` took 4–10 s, which OMPL's wall-clock termination counted as
planning (APPROXIMATE runs, T = 9.7 s against a 5 s limit) and the watchdog took for a hang; compiling the
clearance bounds after the first plan still took a loaded machine past the watchdog (TIMEOUT).

:func:`warm` does the named :data:`TASKS` in this process: the kernels are compiled for the exact argument
types the library passes them (:func:`kernel_signatures`, one specialisation each; ``Dispatcher.compile``:
nothing is run), or loaded from the cache when a process compiled them already. The executors do it in every
worker before any run and outside the run watchdog; with several workers the first pass shares the tasks
out (:func:`share`: on two workers one compiles the exact clearance's kernels and loads, or fits, the spheres while
the other compiles ``check_states`` and ``check_motion``), then every worker loads all of them from the caches.
The clearance task also loads (on an empty cache: makes with trimesh, and stores) the robot's mesh arrays, so a
worker's scenes are built without importing trimesh.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hrieval.errors import CampaignError

#: What :func:`warm` can do, most expensive first: compile (or load) the kernels of the collision checker
#: (:mod:`hrieval.collision.kernel`) and of the exact clearance (:mod:`hrieval.collision.clearance_bounds`), fit
#: (or load) the sphere model.
TASKS: tuple[str, ...] = ("clearance", "check_motion", "check_states", "spheres")
#: Rough CPU seconds of each task when nothing is cached (2-core Xeon): how :func:`share` balances the workers.
#: The clearance kernels (link poses, segment samples, candidate pairs, witness test) took 14.2 s CPU to compile
#: on an empty cache at load 9, numba's start-up included; check_states 4.9 s and check_motion 6.0 s after them.
COST_S: dict[str, float] = {"clearance": 12.0, "check_motion": 9.0, "check_states": 6.5, "spheres": 4.0}
#: The kernels each compiling task compiles: (module, function) of a numba dispatcher.
KERNELS: dict[str, tuple[tuple[str, str], ...]] = {
    "check_states": (("hrieval.collision.kernel", "check_states"),),
    "check_motion": (("hrieval.collision.kernel", "check_motion"),),
    "clearance": tuple(
        ("hrieval.collision.clearance_bounds", name)
        for name in ("link_poses", "segment_states", "candidates", "on_mesh")
    ),
}


def kernel_signatures() -> dict[str, tuple]:
    """The numba signatures of the kernels (by function name) as the library calls them: one specialisation each.

    ``check_states`` / ``check_motion`` as :class:`~hrieval.collision.checker.CollisionChecker` passes them,
    ``link_poses`` / ``segment_states`` / ``candidates`` / ``on_mesh`` as
    :class:`~hrieval.collision.clearance.ExactClearance` does (every array C-contiguous)."""
    from numba import types

    f64_1d = types.Array(types.float64, 1, "C")
    f64_2d = types.Array(types.float64, 2, "C")
    f64_3d = types.Array(types.float64, 3, "C")
    f64_4d = types.Array(types.float64, 4, "C")
    i64_1d = types.Array(types.int64, 1, "C")
    i64_2d = types.Array(types.int64, 2, "C")
    i64_3d = types.Array(types.int64, 3, "C")
    b_1d = types.Array(types.boolean, 1, "C")
    b_2d = types.Array(types.boolean, 2, "C")
    grid = types.Array(types.float32, 1, "C")  # DistanceGrid.values (float32), raveled
    model = (f64_1d, i64_1d, i64_1d)  # kernel.pack: f64, i64, meta
    return {
        # check_states(Q (N, dof), f64, i64, meta, grid, valid (N,) out, clearance (N,) out)
        "check_states": (f64_2d, *model, grid, b_1d, f64_1d),
        # check_motion(qa, qb, min_margin, max_step, jump, f64, i64, meta, grid)
        "check_motion": (f64_1d, f64_1d, types.float64, types.float64, types.float64, *model, grid),
        # link_poses(cos, sin (dof, N), index, parent, joint, code, axis_sign, has_perm, perm, sign, trans,
        #            trans_mask (Kinematics.step_table), root, links, wanted (L,))
        "link_poses": (f64_2d, f64_2d, i64_1d, i64_1d, i64_1d, i64_1d, f64_1d, b_1d, i64_2d, f64_2d, f64_2d, b_2d)
        + (types.int64, types.int64, i64_1d),
        # segment_states(path (N, dof), m (N - 1,))
        "segment_states": (f64_2d, i64_1d),
        # candidates(rot (L, N, 3, 3), pos (L, N, 3), lo, hi, sphere_slot, sphere_local, radius, starts, body_slot,
        #            body_local, piece_radius, boxes, points, point_start, kind, par, shape_cat, caps)
        "candidates": (f64_4d, f64_3d, types.int64, types.int64, i64_1d, f64_2d, f64_1d, i64_1d, i64_1d, f64_2d)
        + (f64_1d, f64_2d, f64_2d, i64_1d, i64_1d, f64_2d, i64_1d, f64_1d),
        # on_mesh(points, facets, start (B + 1, 2), item (K, 3), xw (K, 3), body_slot, rot, pos, tol, hints (B, W, 2))
        "on_mesh": (f64_2d, f64_2d, i64_2d, i64_2d, f64_2d, i64_1d, f64_4d, f64_3d, types.float64, i64_3d),
    }


def _dispatchers(task: str) -> list[Any]:
    import importlib

    return [getattr(importlib.import_module(module), name) for module, name in KERNELS.get(task, ())]


def _compile(task: str) -> bool:
    """Compile (or load from numba's cache) the kernels of ``task``; True if one was compiled here."""
    signatures = kernel_signatures()
    built = False
    for dispatcher in _dispatchers(task):
        misses = sum(dispatcher.stats.cache_misses.values())
        dispatcher.compile(signatures[dispatcher.py_func.__name__])
        built |= sum(dispatcher.stats.cache_misses.values()) > misses
    return built


def _spheres(scenario: Any) -> bool:
    """Fit (or load) the scenario robot's sphere model, as a scene build would; True if it was fitted here."""
    from hrieval.robot.model import cache_dir, load_robot
    from hrieval.robot.spheres import robot_spheres

    folder = cache_dir() / "spheres"
    before = set(folder.glob("*.npz")) if folder.is_dir() else set()
    if getattr(scenario, "custom_world", False):
        from hrieval.campaign.scenes import scenario_robot

        scenario_robot(scenario)
    else:
        robot_spheres(load_robot(scenario.robot), attached=tuple(a.box() for a in scenario.attached))
    return bool(set(folder.glob("*.npz")) - before) if folder.is_dir() else False


def _meshes(scenario: Any) -> None:
    """Load (or, on an empty cache, make with trimesh and store) the triangle arrays of the scenario robot's
    collision meshes that the exact clearance is built from (:mod:`hrieval.robot.meshes`): a worker then
    builds its scenes without importing trimesh (~1 s), which it imports only where the cache has none."""
    from hrieval.campaign.scenario import scenario_model
    from hrieval.robot.meshes import geometry_arrays

    for geoms in scenario_model(scenario).collision.values():  # with its SRDF: meshes found beside the URDF
        for g in geoms:
            geometry_arrays(g)


def _cache_folder(dispatcher: Any) -> Path:
    """Where numba caches ``dispatcher``: ``NUMBA_CACHE_DIR`` as it is now (numba itself read it at import), laid
    out as numba's ``_UserProvidedCacheLocator`` does (``<folder>_<sha1 of the source folder>``), else the
    dispatcher's own cache path (``__pycache__`` next to the source)."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        src = os.path.dirname(os.path.abspath(dispatcher.py_func.__code__.co_filename))
        return Path(env) / f"{os.path.basename(src)}_{hashlib.sha1(src.encode()).hexdigest()}"
    return Path(dispatcher.stats.cache_path)


def kernels_cached() -> bool:
    """True when numba's cache holds an index of every kernel of :data:`KERNELS`, newer than its source: a
    warm-up then loads them (about a second) instead of compiling them (tens of seconds)."""
    for task in TASKS:
        for dispatcher in _dispatchers(task):
            source_mtime = Path(dispatcher.py_func.__code__.co_filename).stat().st_mtime
            name, line = dispatcher.py_func.__name__, dispatcher.py_func.__code__.co_firstlineno
            index = list(_cache_folder(dispatcher).glob(f"*.{name}-{line}.py*.nbi"))
            if not any(f.stat().st_mtime >= source_mtime for f in index):
                return False
    return True


def warm(scenario: Any, tasks: Sequence[str] = TASKS) -> dict[str, dict[str, float | bool]]:
    """Do ``tasks`` (names of :data:`TASKS`) in this process; per task its seconds and whether it compiled/fitted.

    ``scenario`` is a :class:`hrieval.campaign.scenario.Scenario` (its robot and attached bodies: the spheres).
    """
    bad = [t for t in tasks if t not in TASKS]
    if bad:
        raise CampaignError(f"unknown warm-up task(s) {', '.join(bad)}; valid: {', '.join(TASKS)}")
    out: dict[str, dict[str, float | bool]] = {}
    for task in tasks:
        t0 = time.perf_counter()
        built = _spheres(scenario) if task == "spheres" else _compile(task)
        if task == "clearance":
            _meshes(scenario)
        out[task] = {"seconds": time.perf_counter() - t0, "built": built}
    return out


def costs(scenario: Any) -> dict[str, float]:
    """:data:`COST_S` for ``scenario``: loading a stored sphere model (the cache, or the fits shipped for the
    built-in scenarios) costs next to nothing."""
    from hrieval.campaign.scenario import scenario_model
    from hrieval.robot.spheres import sphere_model_stored

    stored = sphere_model_stored(scenario_model(scenario), attached=tuple(a.box() for a in scenario.attached))
    return {**COST_S, "spheres": 0.1} if stored else dict(COST_S)


def share(workers: int, tasks: Sequence[str] = TASKS, cost: dict[str, float] | None = None) -> list[list[str]]:
    """``tasks`` shared out over ``workers`` (longest first to the least loaded, by ``cost``, default
    :data:`COST_S`): the first warm-up pass. Each worker does its own cheapest first: the kernels share
    compiled callees (``chain_fk``, ``_segment_distance2``), which the worker with the longest kernel compiles
    early on and a worker that comes to its kernel later then loads from numba's cache (about 1 s of CPU)."""
    if workers < 1:
        raise CampaignError(f"workers must be at least 1; got {workers}")
    cost = COST_S if cost is None else cost
    load = [0.0] * workers
    out: list[list[str]] = [[] for _ in range(workers)]
    for task in sorted(tasks, key=lambda t: -cost.get(t, 1.0)):
        i = min(range(workers), key=lambda k: load[k])
        out[i].append(task)
        load[i] += cost.get(task, 1.0)
    return [sorted(mine, key=lambda t: cost.get(t, 1.0)) for mine in out]
