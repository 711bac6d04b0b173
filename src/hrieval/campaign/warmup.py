"""Work a campaign worker does once, before its first timed run: compile the kernels, fit the spheres.

The collision kernels (:mod:`hrieval.collision.kernel`) are numba functions compiled on their first call and
cached on disk (``NUMBA_CACHE_DIR``, default next to the source); the robot's sphere model is fitted once and
cached under ``HRIEVAL_CACHE``. On a fresh install both happened inside the first runs: compiling
``check_motion`` in the middle of a planner's ``solve()`` took 4–10 s, which OMPL's wall-clock termination
counted as planning (APPROXIMATE runs, T = 9.7 s against a 5 s limit) and the watchdog took for a hang.

:func:`warm` does the named :data:`TASKS` in this process: the kernels are compiled for the exact argument
types :class:`hrieval.collision.checker.CollisionChecker` passes them (``Dispatcher.compile(signature)``:
nothing is run), or loaded from the cache when a process compiled them already. The executors do it in every
worker before any run and outside the run watchdog; with several workers the first pass shares the tasks
out (one compiles ``check_states`` while another compiles ``check_motion`` and fits the spheres), then every
worker loads all of them from the caches.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hrieval.errors import CampaignError

#: What :func:`warm` can do, most expensive first (seconds on a fresh install, 2-core Xeon, idle machine).
TASKS: tuple[str, ...] = ("check_states", "exact_clearance", "check_motion", "spheres")
#: Rough cost of each task when nothing is cached, seconds: how :func:`share` balances the workers.
COST_S: dict[str, float] = {"check_states": 10.0, "exact_clearance": 9.0, "check_motion": 4.0, "spheres": 4.5}


def kernel_signatures() -> dict[str, tuple]:
    """The numba signatures of the kernels as :class:`~hrieval.collision.checker.CollisionChecker` calls them."""
    from numba import types

    f64_1d = types.Array(types.float64, 1, "C")
    f64_2d = types.Array(types.float64, 2, "C")
    i64_1d = types.Array(types.int64, 1, "C")
    grid = types.Array(types.float32, 1, "C")  # DistanceGrid.values (float32), raveled
    model = (f64_1d, i64_1d, i64_1d)  # kernel.pack: f64, i64, meta
    return {
        # check_states(Q (N, dof), f64, i64, meta, grid, valid (N,) out, clearance (N,) out)
        "check_states": (f64_2d, *model, grid, types.Array(types.boolean, 1, "C"), f64_1d),
        # check_motion(qa, qb, min_margin, max_step, jump, f64, i64, meta, grid)
        "check_motion": (f64_1d, f64_1d, types.float64, types.float64, types.float64, *model, grid),
    }


def _compile(name: str) -> bool:
    """Compile (or load from numba's cache) kernel ``name``; True if it was compiled here."""
    from hrieval.collision import kernel

    dispatcher = getattr(kernel, name)
    misses = sum(dispatcher.stats.cache_misses.values())
    dispatcher.compile(kernel_signatures()[name])
    return sum(dispatcher.stats.cache_misses.values()) > misses


def _spheres(scenario: Any) -> bool:
    """Fit (or load) the scenario robot's sphere model, as a scene build would; True if it was fitted here."""
    from hrieval.robot.model import load_robot
    from hrieval.robot.spheres import cache_dir, robot_spheres

    folder = cache_dir() / "spheres"
    before = set(folder.glob("*.npz")) if folder.is_dir() else set()
    robot_spheres(load_robot(scenario.robot), attached=tuple(a.box() for a in scenario.attached))
    return bool(set(folder.glob("*.npz")) - before) if folder.is_dir() else False


def _exact_clearance(scenario: Any) -> bool:
    """Compile (or load) the exact clearance's kernels (:mod:`hrieval.collision.clearance_bounds`) by measuring
    a short path of the scenario's robot in the E1 scene, as a run's metrics do; True if one was compiled here.
    (They are computed after a run's T, but inside its watchdog: compiling them took ~10 s on a fresh install.)"""
    import numpy as np

    from hrieval.collision import clearance_bounds
    from hrieval.collision.clearance import ExactClearance
    from hrieval.robot.model import load_robot
    from hrieval.robot.spheres import robot_spheres
    from hrieval.scene.world import experiment_world

    kernels = [getattr(clearance_bounds, n) for n in ("candidates", "on_mesh", "link_poses", "segment_states")]
    misses = sum(sum(k.stats.cache_misses.values()) for k in kernels)
    model = load_robot(scenario.robot)
    spheres = robot_spheres(model, attached=tuple(a.box() for a in scenario.attached))
    mid = (np.clip(model.lower, -np.pi, np.pi) + np.clip(model.upper, -np.pi, np.pi)) / 2
    path = np.clip(np.stack([mid, mid + 0.3]), model.lower, model.upper)
    ExactClearance(model, spheres, experiment_world("E1")).path(path, resolution_rad=0.05)
    return sum(sum(k.stats.cache_misses.values()) for k in kernels) > misses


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
    """True when numba's cache holds an index of every kernel of :data:`TASKS`, newer than the kernels' source:
    a warm-up then loads them (about a second) instead of compiling them (tens of seconds)."""
    from hrieval.collision import kernel

    source_mtime = Path(kernel.__file__).stat().st_mtime
    for name in TASKS:
        dispatcher = getattr(kernel, name, None)
        if dispatcher is None or not hasattr(dispatcher, "stats"):
            continue  # not a kernel (the spheres)
        line = dispatcher.py_func.__code__.co_firstlineno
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
        if task == "spheres":
            built = _spheres(scenario)
        elif task == "exact_clearance":
            built = _exact_clearance(scenario)
        else:
            built = _compile(task)
        out[task] = {"seconds": time.perf_counter() - t0, "built": built}
    return out


def share(workers: int, tasks: Sequence[str] = TASKS) -> list[list[str]]:
    """``tasks`` shared out over ``workers`` (longest first to the least loaded): the first warm-up pass."""
    if workers < 1:
        raise CampaignError(f"workers must be at least 1; got {workers}")
    load = [0.0] * workers
    out: list[list[str]] = [[] for _ in range(workers)]
    for task in sorted(tasks, key=lambda t: -COST_S.get(t, 1.0)):
        i = min(range(workers), key=lambda k: load[k])
        out[i].append(task)
        load[i] += COST_S.get(task, 1.0)
    return out
