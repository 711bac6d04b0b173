"""A worker process that can be watched, killed and replaced: the unit both executors run jobs in.

A :class:`Sandbox` is one ``python -m hrieval.campaign.worker`` child with pipes to it. A
:class:`JobExecution` drives one job through a sandbox and enforces the time budget: the worker reports
when the scene is ready and after every run, and a run that is silent for longer than
``time_limit + grace_s`` is a hang — the sandbox is killed (SIGKILL), the run is recorded as TIMEOUT, a new
sandbox is started and the job goes on with its next run. A worker that stops using CPU during a run for
:data:`IDLE_TIMEOUT_S` is deadlocked and handled the same way, without waiting for the time budget. A
worker that dies (segfault, abort, out of memory) has its run recorded as CRASH, with the exit signal and
the tail of its stderr, the same way.

Runs killed this way restart a multi-query planner's roadmap: the next run of the job builds a fresh one
(its record says ``roadmap = "fresh"``). A killed run's record keeps the time its run started (``started_at``)
and how long it ran until the kill (``wall_s``).

Before its first job a worker is warmed (:meth:`Sandbox.warm`, :mod:`hrieval.campaign.warmup`): the collision
kernels compiled or loaded from numba's cache and the sphere model fitted or loaded, with its own time budget
(:data:`WARM_TIMEOUT_S`), so no compilation lands inside a timed run or its watchdog. Every record also gets
the machine's 1-minute load average when it arrived (``extra["load_avg_1m"]``) and the usable cores
(``extra["cpus"]``): a run timed on an overloaded machine is visible as such.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from hrieval.campaign.jobs import Job
from hrieval.campaign.warmup import TASKS
from hrieval.campaign.worker import failure_record, read_frame, write_frame
from hrieval.errors import CampaignError
from hrieval.store.provenance import usable_cpus
from hrieval.store.records import Roadmap, RunRecord

#: Seconds a fresh worker may take to import hrieval and answer.
START_TIMEOUT_S = 120.0
#: Seconds a worker may take to build a scene (robot, spheres, distance grid, IK) before it is a hang.
SCENE_TIMEOUT_S = 600.0
#: Seconds a worker may take to compile the kernels and fit the spheres (a fresh install, a loaded machine).
WARM_TIMEOUT_S = 900.0
#: A run whose worker uses no CPU for this long is deadlocked (a planner thread and the Python GIL waiting
#: on each other): it is killed before its time budget runs out. Planners are CPU-bound, so a live run
#: never idles this long.
IDLE_TIMEOUT_S = 3.0
#: How often the watchdog looks at the workers' CPU time.
WATCH_INTERVAL_S = 0.5
TIMEOUT = 4
CRASH = 7

try:
    _CLOCK_TICKS = float(os.sysconf("SC_CLK_TCK"))
except (AttributeError, ValueError, OSError):
    _CLOCK_TICKS = 100.0


class Sandbox:
    """One worker process. Not thread-safe: one owner drives it."""

    def __init__(self, *, env: dict[str, str] | None = None) -> None:
        self._env = env
        self.proc: subprocess.Popen | None = None
        self._stderr: Any = None
        self.scenes: set[str] = set()
        """Scene keys this worker has built (its cache)."""
        self.pid: int | None = None
        self.warmed = False
        """The worker compiled / loaded every kernel (:meth:`warm`)."""
        self._exit_sent = False

    def start(self) -> None:
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 (lives as long as the worker)
        env = dict(os.environ if self._env is None else self._env)
        env.setdefault("NB_LEAK_CHECK", "0")
        # One BLAS thread per worker: the pool has a worker per core already (a second thread per worker only
        # spins against the other workers; the values are the same).
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        env.setdefault("OMP_NUM_THREADS", "1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "hrieval.campaign.worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            bufsize=0,
            env=env,
            close_fds=True,
        )
        self.pid = self.proc.pid
        self.scenes = set()
        self.warmed = False
        self._exit_sent = False

    def wait_hello(self, timeout: float = START_TIMEOUT_S) -> None:
        msg = self.recv(timeout)
        if msg is None or msg[0] != "hello":
            detail = self.describe_death()
            self.kill()
            raise CampaignError(f"a campaign worker did not start within {timeout:g} s ({detail})")

    def start_warm(self, scenario: Any, tasks: tuple[str, ...] | list[str] = TASKS) -> bool:
        """Ask the worker to do warm-up ``tasks`` (:mod:`hrieval.campaign.warmup`); False if it is gone."""
        return self.send(("warm", scenario, tuple(tasks)))

    def finish_warm(self, timeout: float | None = WARM_TIMEOUT_S) -> dict:
        """The reply to :meth:`start_warm` (per task: seconds, built); CampaignError if the worker failed."""
        msg: Any
        try:
            msg = self.recv(timeout)
        except (EOFError, OSError):
            msg = ("warm_error", f"worker died ({self.describe_death()})")
        if msg is None:
            self.kill()
            msg = ("warm_error", f"compiling the kernels took longer than {timeout:g} s")
        if msg[0] != "warm_ok":
            self.kill()
            raise CampaignError(f"a campaign worker could not compile its kernels: {msg[1]}")
        self.warmed = True
        return msg[1]

    def warm(self, scenario: Any, tasks: tuple[str, ...] | list[str] = TASKS) -> dict:
        """Warm-up ``tasks`` in the worker, blocking (outside any run's watchdog)."""
        if not self.start_warm(scenario, tasks):
            raise CampaignError(f"a campaign worker died before its warm-up ({self.describe_death()})")
        return self.finish_warm()

    @property
    def fileno(self) -> int:
        assert self.proc is not None and self.proc.stdout is not None
        return self.proc.stdout.fileno()

    def send(self, msg: Any) -> bool:
        """False if the worker is gone."""
        assert self.proc is not None and self.proc.stdin is not None
        try:
            write_frame(self.proc.stdin, msg)
            return True
        except (BrokenPipeError, OSError):
            return False

    def recv(self, timeout: float | None) -> Any | None:
        """The next message, None on timeout; raises EOFError if the worker died."""
        assert self.proc is not None and self.proc.stdout is not None
        if timeout is not None:
            ready, _, _ = select.select([self.fileno], [], [], max(0.0, timeout))
            if not ready:
                return None
        return read_frame(self.proc.stdout)

    def cpu_time(self) -> float | None:
        """User + system CPU seconds of the worker (all threads), or None where /proc is not available."""
        if self.pid is None:
            return None
        try:
            with open(f"/proc/{self.pid}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / _CLOCK_TICKS
        except (OSError, ValueError, IndexError):
            return None

    def kill(self) -> None:
        if self.proc is None:
            return
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=10)
        self._close_pipes()

    def request_exit(self) -> None:
        """Ask the worker to exit, without waiting (:meth:`close` waits): several workers exit at once."""
        if self.proc is not None and self.proc.poll() is None and not self._exit_sent:
            self._exit_sent = self.send(("exit",))

    def close(self) -> None:
        """Ask the worker to exit; kill it if it does not within a few seconds."""
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.request_exit()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.kill()
        self._close_pipes()

    def _close_pipes(self) -> None:
        assert self.proc is not None
        for stream in (self.proc.stdin, self.proc.stdout):
            try:
                if stream is not None:
                    stream.close()
            except OSError:
                pass
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    def describe_death(self) -> str:
        """Exit status and the last lines the worker wrote to stderr."""
        assert self.proc is not None
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=5)
        code = self.proc.returncode
        if code is None:
            what = "still running"
        elif code < 0:
            try:
                what = f"killed by {signal.Signals(-code).name}"
            except ValueError:
                what = f"killed by signal {-code}"
        else:
            what = f"exit code {code}"
        tail = self.stderr_tail()
        return f"{what}; stderr: {tail}" if tail else what

    def stderr_tail(self, n_bytes: int = 600) -> str:
        if self._stderr is None:
            return ""
        try:
            self._stderr.flush()
            size = self._stderr.seek(0, os.SEEK_END)
            self._stderr.seek(max(0, size - n_bytes))
            text = self._stderr.read().decode("utf-8", "replace")
        except (OSError, ValueError):
            return ""
        lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
        return " | ".join(lines[-4:])


class JobExecution:
    """One job through one sandbox, replacing the sandbox when a run hangs or kills it.

    Call :meth:`start`, then feed it messages (:meth:`on_message`) or tell it the deadline passed
    (:meth:`on_timeout`) or the worker died (:meth:`on_death`) until :attr:`finished`. Records are handed
    to ``emit`` as they arrive.
    """

    def __init__(
        self,
        job: Job,
        sandbox: Sandbox,
        emit: Callable[[RunRecord], None],
        *,
        grace_s: float,
        scene_key: str,
        make_sandbox: Callable[[], Sandbox],
    ) -> None:
        self.job = job
        self.sandbox = sandbox
        self.emit = emit
        self.grace_s = grace_s
        self.scene_key = scene_key
        self._make_sandbox = make_sandbox
        self.received = 0
        self.finished = False
        self.deadline = 0.0
        self._current = job
        self._ready = False
        self._run_started = time.time()
        self.idle_timeout_s = IDLE_TIMEOUT_S
        self._cpu: tuple[float | None, float] = (None, 0.0)  # (cpu seconds, monotonic time they last changed)
        self._run_started = time.time()
        """Wall-clock time (Unix seconds) the current run started: a killed run's ``started_at``."""
        self._cpus = usable_cpus()

    @property
    def run_budget_s(self) -> float:
        return self.job.time_limit + self.grace_s

    def start(self) -> None:
        self._send(self._current)

    def _send(self, job: Job) -> None:
        self._current = job
        self._ready = False
        cached = self.scene_key in self.sandbox.scenes
        self.deadline = time.monotonic() + (self.run_budget_s if cached else SCENE_TIMEOUT_S)
        if not self.sandbox.send(("job", job)):
            self.on_death()

    def on_message(self, msg: Any) -> None:
        kind = msg[0]
        if kind == "ready":
            self._ready = True
            self.sandbox.scenes.add(self.scene_key)
            self.deadline = time.monotonic() + self.run_budget_s
            self._cpu = (None, time.monotonic())
            self._run_started = time.time()
        elif kind == "record":
            self.received += 1
            self.deadline = time.monotonic() + self.run_budget_s
            self._cpu = (None, time.monotonic())
            self._run_started = time.time()
            self.emit(self._with_load(msg[2]))
        elif kind == "done":
            self.finished = True
        elif kind == "job_error":
            for spec in self._remaining():
                reason = f"worker could not run the job: {msg[2]}"
                self.emit(failure_record(spec, CRASH, reason, started_at=time.time()))
            self.finished = True

    def _with_load(self, record: RunRecord) -> RunRecord:
        """``record`` with the machine's 1-minute load average and usable cores in its ``extra``."""
        try:
            load = os.getloadavg()[0]
        except (AttributeError, OSError):
            return record
        return replace(record, extra={**record.extra, "load_avg_1m": round(load, 3), "cpus": self._cpus})

    def _remaining(self):
        return self.job.runs[self.received :]

    def watch(self) -> None:
        """Between messages: kill the worker if its run is past the deadline or deadlocked (no CPU time)."""
        if self.finished:
            return
        now = time.monotonic()
        if now >= self.deadline:
            self.on_timeout()
            return
        if not self._ready or self.idle_timeout_s is None:
            return
        cpu = self.sandbox.cpu_time()
        if cpu is None:
            return
        last, since = self._cpu
        if last is None or cpu - last > 0.01:
            self._cpu = (cpu, now)
        elif now - since >= self.idle_timeout_s:
            self.on_timeout(f"worker killed: it used no CPU for {now - since:.1f} s during the run (deadlocked)")

    def on_timeout(self, reason: str | None = None) -> None:
        """The current run (or scene build) exceeded its budget: kill, record TIMEOUT, go on."""
        self.sandbox.kill()
        remaining = self._remaining()
        if reason is None and not self._ready and self.received == 0:
            reason = f"worker killed: building the scene took longer than {SCENE_TIMEOUT_S:g} s"
        elif reason is None:
            reason = f"worker killed: the run took longer than time_limit + grace = {self.run_budget_s:g} s (hang)"
        self._fail_current(remaining, TIMEOUT, reason)

    def on_death(self) -> None:
        detail = self.sandbox.describe_death()
        self.sandbox.kill()
        self._fail_current(self._remaining(), CRASH, f"worker process died ({detail})")

    def _fail_current(self, remaining, status: int, reason: str) -> None:
        if not remaining:
            self.finished = True
            self.sandbox = self._replace_sandbox()
            return
        spec = remaining[0]
        roadmap: Roadmap | None = None
        if self.job.roadmap_job:
            roadmap = "reused" if spec.reuse_roadmap else "fresh"
        self.received += 1
        started = self._run_started
        record = failure_record(spec, status, reason, roadmap=roadmap, started_at=started, wall_s=time.time() - started)
        self.emit(self._with_load(record))
        self.sandbox = self._replace_sandbox()
        rest = remaining[1:]
        if not rest:
            self.finished = True
            return
        if self.job.roadmap_job:  # the roadmap died with the worker: the next run builds a new one
            rest = (replace(rest[0], reuse_roadmap=False), *rest[1:])
        self._send(replace(self.job, runs=tuple(rest)))

    def _replace_sandbox(self) -> Sandbox:
        return self._make_sandbox()

    def run_blocking(self) -> None:
        """Drive the job to the end in this thread (the Dask task does this)."""
        self.start()
        while not self.finished:
            try:
                msg = self.sandbox.recv(min(WATCH_INTERVAL_S, max(0.0, self.deadline - time.monotonic())))
            except (EOFError, OSError):
                self.on_death()
                continue
            if msg is None:
                self.watch()
            else:
                self.on_message(msg)


def new_sandbox(env: dict[str, str] | None = None, *, warm: Any = None) -> Sandbox:
    """A started worker; warmed (every :data:`~hrieval.campaign.warmup.TASKS`) for scenario ``warm`` if given."""
    s = Sandbox(env=env)
    s.start()
    s.wait_hello()
    if warm is not None:
        s.warm(warm)
    return s
