"""Where a campaign's jobs run: a local pool of worker processes (default) or a Dask cluster.

Both run every job in a :class:`~hrieval.campaign.sandbox.Sandbox` worker process through the same
:class:`~hrieval.campaign.sandbox.JobExecution`, so the same jobs give the same records (timings apart)
on either, and a run that hangs or kills its worker is recorded (TIMEOUT / CRASH) on either.

- :class:`LocalExecutor`: ``workers`` sandboxes driven from the calling thread with ``select``; a job goes
  to an idle worker that already built its scene when there is one.
- :class:`DaskExecutor`: each job is a Dask task; the task drives a sandbox that lives as long as the Dask
  worker process (one per worker thread). ``dask[distributed]`` is optional (``pip install hrieval[dask]``);
  every Dask worker needs hrieval installed.

Timing fairness: parallel runs share the machine's memory bandwidth, caches and turbo budget, so a
planner's time in a parallel campaign is somewhat longer than alone; with more workers than cores the
runs also share cores and planning times inflate by the oversubscription factor. The default is one
worker per usable core (:func:`hrieval.store.provenance.usable_cpus`); use ``workers=1`` for the timings
closest to an idle machine. Every session stores its executor and worker count.
"""

from __future__ import annotations

import contextlib
import select
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from typing import Any, Protocol

from hrieval.campaign.jobs import Job
from hrieval.campaign.sandbox import WARM_TIMEOUT_S, WATCH_INTERVAL_S, JobExecution, Sandbox, new_sandbox
from hrieval.campaign.scenario import Scenario
from hrieval.campaign.warmup import COST_S, TASKS, costs, kernels_cached, share
from hrieval.campaign.worker import scene_key
from hrieval.errors import CampaignError, MissingDependencyError
from hrieval.store.records import RunRecord

Emit = Callable[[RunRecord], None]
#: The ``on_slow`` callback of :meth:`Executor.warm` (the CLI prints "compiling kernels") is called at once when
#: numba's cache has no index of the kernels (:func:`~hrieval.campaign.warmup.kernels_cached`), else when the
#: warm-up is still running after this many seconds (a cache numba finds stale for another reason; loading the
#: cached kernels takes about a second on an idle machine).
WARM_NOTICE_S = 30.0
_LOOKAHEAD = 256
"""Pending jobs a worker looks through for one whose scene it built."""


class Executor(Protocol):
    name: str
    workers: int

    def start(self) -> None:
        """Start the workers without waiting for them (they import meanwhile); the other calls wait as needed."""
        ...

    def warm(self, scenario: Scenario, *, on_slow: Callable[[], None] | None = None) -> None:
        """Compile the kernels and fit the spheres in every worker before any run (:mod:`~hrieval.campaign.warmup`);
        ``on_slow()`` once if it compiles (see :data:`WARM_NOTICE_S`)."""
        ...

    def scenes(self, scenario: Scenario, experiments: Sequence[str]) -> dict[str, list[dict]]:
        """Build every experiment's scene on the workers; its resolved queries, or CampaignError."""
        ...

    def run(self, jobs: Iterable[Job], emit: Emit, *, grace_s: float) -> None:
        """Run every job, handing each record to ``emit`` (in the calling thread) as it arrives.

        ``jobs`` may be a lazy iterator (:func:`hrieval.campaign.jobs.iter_jobs`): it is drawn from as
        workers free up, never materialised whole."""
        ...

    def close(self) -> None: ...


def _scene_errors(errors: dict[str, str]) -> CampaignError:
    lines = "; ".join(f"{name}: {msg}" for name, msg in errors.items())
    return CampaignError(f"the scene of {len(errors)} experiment(s) cannot be built, no run was started: {lines}")


class _JobQueue:
    """The jobs drawn ahead of the workers from a (lazy) job iterator, at most ``window`` at a time."""

    def __init__(self, jobs: Iterable[Job], *, window: int) -> None:
        self._source = iter(jobs)
        self._window = window
        self.pending: deque[Job] = deque()
        self._keys: dict[tuple[str, str], str] = {}

    def refill(self) -> None:
        while len(self.pending) < self._window:
            job = next(self._source, None)
            if job is None:
                return
            self.pending.append(job)

    def key_of(self, job: Job) -> str:
        """The job's :func:`~hrieval.campaign.worker.scene_key` (computed once per experiment)."""
        k = (job.scenario.name, job.experiment)
        if k not in self._keys:
            self._keys[k] = scene_key(job.scenario, job.experiment)
        return self._keys[k]

    def pick(self, sandbox: Sandbox) -> Job:
        """The next job for ``sandbox``: the first among the next ``_LOOKAHEAD + 2`` whose scene it has built,
        else the first pending one."""
        for idx, job in enumerate(self.pending):  # prefer a job whose scene this worker has built
            if self.key_of(job) in sandbox.scenes:
                del self.pending[idx]
                return job
            if idx > _LOOKAHEAD:
                break
        return self.pending.popleft()


class LocalExecutor:
    """A pool of ``workers`` sandbox processes on this machine."""

    name = "local"

    def __init__(self, workers: int, *, env: dict[str, str] | None = None) -> None:
        if workers < 1:
            raise CampaignError(f"workers must be at least 1; got {workers}")
        self.workers = workers
        self._env = env
        self._pool: list[Sandbox] = []
        self._starting: list[Sandbox] = []
        """Started by :meth:`start`, not yet answered."""
        self._warm_for: Scenario | None = None

    def _make(self) -> Sandbox:
        """A replacement worker (after a kill), warmed like the pool was (the caches make that quick)."""
        return new_sandbox(self._env, warm=self._warm_for)

    def start(self) -> None:
        if self._pool or self._starting:
            return
        pool = [Sandbox(env=self._env) for _ in range(self.workers)]
        for s in pool:  # start them all, then wait: imports overlap
            s.start()
        self._starting = pool

    def _ensure_pool(self) -> None:
        if self._pool:
            return
        self.start()
        pool, self._starting = self._starting, []
        try:
            for s in pool:
                s.wait_hello()
        except BaseException:
            for s in pool:
                s.kill()
            raise
        self._pool = pool

    def warm(self, scenario: Scenario, *, on_slow: Callable[[], None] | None = None) -> None:
        """Two passes: the tasks shared out over the workers (what is not cached is built once, in parallel),
        then every worker loads every task from the caches; only the second when everything is cached."""
        t0 = time.monotonic()
        noticed = not kernels_cached()
        if noticed and on_slow is not None:
            on_slow()  # before waiting for the workers to start: the step shows at once
        cost = costs(scenario)
        self._ensure_pool()
        self._warm_for = scenario
        n = len(self._pool)
        everything = [list(TASKS)] * n
        stored = not noticed and cost["spheres"] < COST_S["spheres"]  # nothing to build: every worker loads all
        passes = [everything] if stored or n == 1 else [share(n, cost=cost), everything]
        try:
            for tasks in passes:
                waiting = self._start_warm_pass(scenario, tasks)
                noticed = self._wait_warm_pass(waiting, t0=t0, noticed=noticed, on_slow=on_slow)
        except BaseException:
            for sandbox in self._pool:
                sandbox.kill()
            self._pool = []
            raise
        for sandbox in self._pool:
            sandbox.warmed = True

    def _start_warm_pass(self, scenario: Scenario, tasks: Sequence[list[str]]) -> dict[int, Sandbox]:
        """Hand every worker its tasks of one warm-up pass (``tasks[i]`` for worker i; none: it sits this one
        out); the started workers by file descriptor."""
        waiting = {}
        for sandbox, mine in zip(self._pool, tasks, strict=True):
            if mine and not sandbox.start_warm(scenario, mine):
                raise CampaignError(f"a campaign worker died before its warm-up ({sandbox.describe_death()})")
            if mine:
                waiting[sandbox.fileno] = sandbox
        return waiting

    @staticmethod
    def _wait_warm_pass(
        waiting: dict[int, Sandbox], *, t0: float, noticed: bool, on_slow: Callable[[], None] | None
    ) -> bool:
        """Wait for the workers of one pass (the warm-up timeout counted from ``t0``), calling ``on_slow`` once
        when it passes :data:`WARM_NOTICE_S` unless ``noticed`` already; whether it has been noticed now."""
        while waiting:
            elapsed = time.monotonic() - t0
            if elapsed > WARM_TIMEOUT_S:
                raise CampaignError(f"compiling the kernels took longer than {WARM_TIMEOUT_S:g} s")
            wait = 5.0 if noticed else max(0.0, WARM_NOTICE_S - elapsed)
            ready, _, _ = select.select(list(waiting), [], [], wait)
            for fd in ready:
                waiting.pop(fd).finish_warm(0.0)
            if waiting and not noticed and time.monotonic() - t0 >= WARM_NOTICE_S:
                noticed = True
                if on_slow is not None:
                    on_slow()
        return noticed

    def _ensure_warm(self, scenario: Scenario) -> None:
        self._ensure_pool()
        if not all(s.warmed for s in self._pool):  # a caller that skipped warm(): still no compiling in a run
            self.warm(scenario)

    def scenes(self, scenario: Scenario, experiments: Sequence[str]) -> dict[str, list[dict]]:
        self._ensure_warm(scenario)
        todo = deque(experiments)
        busy: dict[int, tuple[Sandbox, str]] = {}
        msg: Any
        idle = list(range(len(self._pool)))
        out: dict[str, list[dict]] = {}
        errors: dict[str, str] = {}
        while todo or busy:
            while todo and idle:
                i = idle.pop()
                name = todo.popleft()
                sandbox = self._pool[i]
                if not sandbox.send(("scene", scenario, name)):
                    errors[name] = f"worker died ({sandbox.describe_death()})"
                    self._pool[i] = self._make()
                    idle.append(i)
                    continue
                busy[i] = (sandbox, name)
            fds = {sandbox.fileno: i for i, (sandbox, _) in busy.items()}
            ready, _, _ = select.select(list(fds), [], [], 600.0)
            if not ready:
                for i, (sandbox, name) in busy.items():
                    errors[name] = "building the scene took longer than 600 s"
                    sandbox.kill()
                    self._pool[i] = self._make()
                    idle.append(i)
                busy.clear()
                continue
            for fd in ready:
                i = fds[fd]
                sandbox, name = busy.pop(i)
                try:
                    msg = sandbox.recv(None)
                except (EOFError, OSError):
                    errors[name] = f"worker died building the scene ({sandbox.describe_death()})"
                    sandbox.kill()
                    self._pool[i] = self._make()
                    idle.append(i)
                    continue
                if msg[0] == "scene_ok":
                    out[name] = msg[2]
                    sandbox.scenes.add(scene_key(scenario, name))
                else:
                    errors[name] = msg[2]
                idle.append(i)
        if errors:
            raise _scene_errors(errors)
        return out

    def run(self, jobs: Iterable[Job], emit: Emit, *, grace_s: float) -> None:
        self._ensure_pool()
        queue = _JobQueue(jobs, window=_LOOKAHEAD + 2 * len(self._pool))  # jobs drawn ahead of the workers
        queue.refill()
        if queue.pending:
            self._ensure_warm(queue.pending[0].scenario)
        active: dict[int, JobExecution] = {}
        try:
            while queue.pending or active:
                queue.refill()
                self._hand_out(queue, active, emit, grace_s=grace_s)
                for i in [i for i, ex in active.items() if ex.finished]:
                    self._pool[i] = active.pop(i).sandbox
                if not active:
                    continue
                self._serve(active)
                for i in list(active):
                    ex = active[i]
                    self._pool[i] = ex.sandbox
                    if ex.finished:
                        del active[i]
        except BaseException:
            for sandbox in self._pool:  # an interrupted campaign leaves no worker behind
                sandbox.kill()
            self._pool = []
            raise

    def _hand_out(self, queue: _JobQueue, active: dict[int, JobExecution], emit: Emit, *, grace_s: float) -> None:
        """Start a pending job on every idle worker (``active``: the running ones by worker index)."""
        for i, sandbox in enumerate(self._pool):
            if i not in active and queue.pending:
                job = queue.pick(sandbox)
                ex = JobExecution(
                    job, sandbox, emit, grace_s=grace_s, scene_key=queue.key_of(job), make_sandbox=self._make
                )
                active[i] = ex
                ex.start()
                self._pool[i] = ex.sandbox

    @staticmethod
    def _serve(active: dict[int, JobExecution]) -> None:
        """Wait for the running jobs' workers until the first message or deadline (at most
        :data:`WATCH_INTERVAL_S`); hand each its message or death, watch the others' clocks."""
        now = time.monotonic()
        timeout = min(WATCH_INTERVAL_S, max(0.0, min(ex.deadline for ex in active.values()) - now))
        fds = {ex.sandbox.fileno: i for i, ex in active.items()}
        ready, _, _ = select.select(list(fds), [], [], timeout)
        handled = {fds[fd] for fd in ready}
        for i in handled:
            ex = active[i]
            try:
                msg = ex.sandbox.recv(None)
            except (EOFError, OSError):
                ex.on_death()
            else:
                ex.on_message(msg)
        for i, ex in active.items():
            if i not in handled:
                ex.watch()

    def close(self) -> None:
        for sandbox in self._starting:  # still importing: nothing of theirs to wait for
            sandbox.kill()
        self._starting = []
        for sandbox in self._pool:  # all asked first: they exit in parallel
            sandbox.request_exit()
        for sandbox in self._pool:
            sandbox.close()
        self._pool = []


# -- Dask --------------------------------------------------------------------------------------------
_LOCAL = threading.local()


def _dask_sandbox(scenario: Scenario) -> Sandbox:
    """This Dask worker thread's sandbox, started and warmed (kernels compiled) for ``scenario`` if new."""
    sandbox = getattr(_LOCAL, "sandbox", None)
    if sandbox is None or sandbox.proc is None or sandbox.proc.poll() is not None:
        sandbox = new_sandbox(warm=scenario)
        _LOCAL.sandbox = sandbox
    elif not sandbox.warmed:
        sandbox.warm(scenario)
    return sandbox


def _dask_warm(scenario: Scenario) -> bool:
    """Dask task: start and warm this Dask worker's sandbox."""
    return _dask_sandbox(scenario).warmed


def _dask_scene(scenario: Scenario, experiment: str) -> tuple[str, Any]:
    """Dask task: build a scene in this Dask worker's sandbox."""
    sandbox = _dask_sandbox(scenario)
    if not sandbox.send(("scene", scenario, experiment)):
        return "scene_error", f"worker died ({sandbox.describe_death()})"
    try:
        msg = sandbox.recv(600.0)
    except (EOFError, OSError):
        detail = sandbox.describe_death()
        sandbox.kill()
        _LOCAL.sandbox = None
        return "scene_error", f"worker died building the scene ({detail})"
    if msg is None:
        sandbox.kill()
        _LOCAL.sandbox = None
        return "scene_error", "building the scene took longer than 600 s"
    if msg[0] == "scene_ok":
        sandbox.scenes.add(scene_key(scenario, experiment))
    return msg[0], msg[2]


def _dask_job(job: Job, grace_s: float) -> list[RunRecord]:
    """Dask task: run one job in this Dask worker's sandbox; the records in run order."""
    records: list[RunRecord] = []

    def make() -> Sandbox:
        s = new_sandbox(warm=job.scenario)
        _LOCAL.sandbox = s
        return s

    ex = JobExecution(
        job,
        _dask_sandbox(job.scenario),
        records.append,
        grace_s=grace_s,
        scene_key=scene_key(job.scenario, job.experiment),
        make_sandbox=make,
    )
    ex.run_blocking()
    _LOCAL.sandbox = ex.sandbox
    return records


def _import_distributed():
    try:
        import distributed
    except ImportError as exc:
        raise MissingDependencyError(
            "the Dask executor needs dask.distributed: pip install 'hrieval[dask]' (or pip install 'dask[distributed]')"
        ) from exc
    return distributed


class DaskExecutor:
    """Jobs as Dask tasks on a scheduler (``tcp://host:port``), or on a LocalCluster of ``workers`` processes."""

    name = "dask"

    def __init__(self, scheduler: str | None = None, *, workers: int = 1) -> None:
        distributed = _import_distributed()
        self._cluster = None
        try:
            if scheduler is None:
                self._cluster = distributed.LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    silence_logs=50,
                )
                self.client = distributed.Client(self._cluster)
            else:
                self.client = distributed.Client(scheduler, timeout="30s")
        except (OSError, TimeoutError) as exc:
            if self._cluster is not None:
                self._cluster.close()
            raise CampaignError(
                f"cannot connect to the Dask scheduler {scheduler or '(local cluster)'}: {exc}"
            ) from exc
        self.scheduler = scheduler or self.client.scheduler.address
        threads = self.client.nthreads()
        self.workers = max(1, sum(threads.values()))
        self._distributed = distributed

    def start(self) -> None:
        """The cluster's workers are running already."""

    def warm(self, scenario: Scenario, *, on_slow: Callable[[], None] | None = None) -> None:
        """One warm-up task per worker thread (a worker a task misses warms before its first scene or job)."""
        futures = [self.client.submit(_dask_warm, scenario, pure=False) for _ in range(self.workers)]
        with contextlib.suppress(TimeoutError):
            self._distributed.wait(futures, timeout=WARM_NOTICE_S)
        if not all(f.done() for f in futures) and on_slow is not None:
            on_slow()  # the workers' caches are theirs (other machines): only the timer says they compile
        for fut in futures:
            try:
                fut.result()
            except Exception as exc:
                raise CampaignError(f"a Dask worker could not compile its kernels: {exc}") from exc

    def scenes(self, scenario: Scenario, experiments: Sequence[str]) -> dict[str, list[dict]]:
        futures = {name: self.client.submit(_dask_scene, scenario, name, pure=False) for name in experiments}
        out: dict[str, list[dict]] = {}
        errors: dict[str, str] = {}
        for name, fut in futures.items():
            try:
                kind, value = fut.result()
            except Exception as exc:
                kind, value = "scene_error", f"Dask task failed: {exc}"
            if kind == "scene_ok":
                out[name] = value
            else:
                errors[name] = value
        if errors:
            raise _scene_errors(errors)
        return out

    def run(self, jobs: Iterable[Job], emit: Emit, *, grace_s: float) -> None:
        source = iter(jobs)
        by_key: dict[str, Job] = {}
        window = _LOOKAHEAD + 4 * self.workers  # tasks submitted ahead (a bounded window, for any job count)

        def submit() -> Any:
            job = next(source, None)
            if job is None:
                return None
            fut = self.client.submit(_dask_job, job, grace_s, pure=False)
            by_key[fut.key] = job
            return fut

        first = [f for f in (submit() for _ in range(window)) if f is not None]
        queue = self._distributed.as_completed(first)
        try:
            for fut in queue:
                job = by_key.pop(fut.key)
                try:
                    records = fut.result()
                except Exception as exc:  # the Dask worker itself was lost too often
                    from hrieval.campaign.worker import failure_record

                    records = [failure_record(spec, 7, f"Dask task failed: {exc}") for spec in job.runs]
                for rec in records:
                    emit(rec)
                nxt = submit()
                if nxt is not None:
                    queue.add(nxt)
        except BaseException:
            self.client.cancel(list(queue.futures))
            raise

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(
    kind: str, *, workers: int, scheduler: str | None = None, env: dict[str, str] | None = None
) -> Executor:
    if kind == "local":
        if scheduler is not None:
            raise CampaignError("a scheduler address needs executor='dask'")
        return LocalExecutor(workers, env=env)
    if kind == "dask":
        return DaskExecutor(scheduler, workers=workers)
    raise CampaignError(f"unknown executor {kind!r}; valid executors: dask, local")
