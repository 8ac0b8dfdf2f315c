"""A bounded pool of planning worker processes with per-request deadlines.

Why not ``concurrent.futures.ProcessPoolExecutor``: it can neither stop one task that runs past
its deadline nor survive a worker that dies (the whole pool breaks). Here each worker is a
process with a pipe; a request waits (bounded: ``queue_size`` waiting requests at most, beyond
that :class:`QueueFull` at once) for an idle worker, sends it the job and waits for the answer in
a helper thread until the deadline. Past the deadline the worker is killed and replaced
(:class:`DeadlineExceeded`); a worker that dies is replaced too (:class:`WorkerDied`). The
helper thread, not the request's coroutine, hands the worker back, so a client that disconnects
(its coroutine cancelled) leaks nothing.

Waiting requests are served fairly between clients: each job has an owner (:data:`JOB_OWNER`,
set per request by :mod:`service.http.access`: a token's name, or the client's address), and a freed
worker goes to the waiting job whose owner has the fewest jobs running; among equals, to the
owner served least recently (one with nothing waiting or running counts as never served), and
within an owner, first come first served. So one client that keeps many requests waiting
delays another client's request by at most the rest of one running job, not by its whole
queue, and clients that all keep requests waiting take turns. And when a job ends whose owner
fairness would serve before the jobs that wait (it has fewer jobs running than their owner),
its worker is kept for that owner for :data:`ANTICIPATE_S`: a client that sends its next
request at once (a robot's loop, one request at a time) finds its worker free instead of
waiting for the rest of another client's job; past that, the worker goes to the next job.

Workers start from a fork server that has imported the job table's module already, so a
replacement is ready in well under a second. Each worker may get an address-space limit, so one
hostile mesh fails alone (``MemoryError`` in that worker, reported as :class:`JobFailed` kind
``memory``). The pool knows nothing of the planner: a job table (``service.jobs:JOBS``) says
what runs, and its jobs report typed failures as :class:`JobFailed`.
"""

from __future__ import annotations

import asyncio
import importlib
import logging
import multiprocessing as mp
import os
import signal
import threading
import time
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from contextvars import ContextVar
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

logger = logging.getLogger(__name__)


#: niceness added to worker processes
_WORKER_NICENESS = 10

#: how long a freed worker is kept for the owner whose job just ended, when that owner would
#: be served before the jobs that wait (seconds)
ANTICIPATE_S = 0.05

#: who the jobs started in this context are for (None: nobody in particular); the pool shares
#: its workers fairly between owners
JOB_OWNER: ContextVar[str | None] = ContextVar("grasp_job_owner", default=None)


class PoolError(Exception):
    """Base of the pool's errors."""


class QueueFull(PoolError):
    """Too many requests are already waiting for a worker."""


class DeadlineExceeded(PoolError):
    """The request ran out of time (waiting or working); its worker was replaced."""


class WorkerDied(PoolError):
    """The worker running the job died; it was replaced."""


class PoolClosed(PoolError):
    """The pool is shutting down."""


@dataclass
class JobFailed(PoolError):
    """The job failed. ``kind``: what the job table says (``service.jobs``: ``input``,
    ``limit``, ``degenerate``, ``solver``), or the pool's own ``memory`` (the worker's
    address-space limit) and ``internal`` (any other exception); ``field`` names the input."""

    kind: str
    message: str
    field: str | None = None

    def __str__(self) -> str:
        return f"{self.kind}: {self.message}"


#: the start handshake's job, built in (every table answers it with the worker's pid)
_PING = "__ping__"
#: a table's optional start hook, called once in each worker before its first job
_START = "__start__"


def load_job_table(spec: str) -> Mapping[str, Callable[[Any], Any]]:
    """The job table named ``"module:attr"`` (imported in the worker: the fork server is shared
    by every pool of a process, so its preload may be another table's module)."""
    module, _, attr = spec.partition(":")
    table: Mapping[str, Callable[[Any], Any]] = getattr(importlib.import_module(module), attr)
    return table


def _worker_main(
    conn: Connection, memory_bytes: int, job_table: str, niceness: int = _WORKER_NICENESS
) -> None:
    """Serve jobs of ``job_table`` from ``conn`` until it closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when workers stop
    # Lower priority than the server process: its event loop (health checks, shedding, parsing
    # requests) must answer at once even when every worker keeps a core busy.
    try:
        if niceness:
            os.nice(niceness)
    except OSError:
        pass
    table = load_job_table(job_table)
    start = table.get(_START)
    if start is not None:
        start(None)  # the table's start hook, before the memory limit
    if memory_bytes > 0:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        name, payload = message
        try:
            if name == _PING:
                reply: tuple[str, Any] = ("ok", os.getpid())
            else:
                reply = ("ok", table[name](payload))
        except JobFailed as exc:
            reply = ("error", (exc.kind, exc.message, exc.field))
        except MemoryError:
            reply = ("error", ("memory", "the job ran out of its memory limit", None))
        except Exception as exc:  # a bug: report it, keep serving
            logger.exception("job %s failed", name)
            reply = ("error", ("internal", f"{type(exc).__name__}: {exc}", None))
        try:
            conn.send(reply)
        except (OSError, ValueError):
            return


@dataclass(eq=False)
class _Waiter:
    """A job waiting for a worker: its owner, and the future the worker is handed over in."""

    owner: str | None
    future: asyncio.Future[_Worker]


class _Worker:
    def __init__(
        self, ctx: Any, memory_bytes: int, job_table: str, niceness: int = _WORKER_NICENESS
    ) -> None:
        parent, child = ctx.Pipe(duplex=True)
        self.conn: Connection = parent
        # kill() may run in two threads at once (the pool's close() and a job's helper thread
        # that sees the worker die): the pipe is closed once, never a second time (a second
        # os.close of its number fails, or closes a file opened since under that number)
        self._closing = threading.Lock()
        self.process = ctx.Process(
            target=_worker_main, args=(child, memory_bytes, job_table, niceness), daemon=True
        )
        self.process.start()
        child.close()

    @property
    def pid(self) -> int | None:
        return self.process.pid

    def kill(self, close_pipe: bool = True) -> None:
        """Kill the process; close the pipe too unless a job's thread may be polling it (that
        thread sees the process die, and closes the pipe itself)."""
        try:
            self.process.kill()
        except (OSError, ValueError):
            pass
        self.process.join(timeout=5)
        if close_pipe:
            with self._closing:
                if not self.conn.closed:
                    self.conn.close()


class WorkerPool:
    """``size`` worker processes; at most ``queue_size`` requests wait for one.

    Use from one asyncio event loop: ``await pool.run(name, payload, timeout)``. The jobs are
    those of ``job_table`` (``"module:attr"``, a mapping from name to a function of one
    picklable payload); a job reports a typed failure by raising :class:`JobFailed`.
    ``preload``: the modules the fork server imports once (by default the table's module), so
    that a replacement worker starts with its heavy imports done.
    """

    def __init__(
        self,
        size: int,
        queue_size: int,
        memory_bytes: int = 0,
        job_table: str = "service.jobs:JOBS",
        preload: tuple[str, ...] | None = None,
        niceness: int = _WORKER_NICENESS,
        anticipate_s: float = ANTICIPATE_S,
    ) -> None:
        self.size = size
        self.anticipate_s = anticipate_s
        self.queue_size = queue_size
        self.memory_bytes = memory_bytes
        self.job_table = job_table
        self.niceness = niceness  # 0 for batch runs: no event loop to keep responsive
        method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        self._ctx = mp.get_context(method)
        if method == "forkserver":
            # Python 3.11's fork server ignores the parent's sys.path: preload modules that
            # import from site-packages (a test table's module would fail there, silently)
            modules = preload if preload is not None else (job_table.partition(":")[0],)
            self._ctx.set_forkserver_preload(list(modules))
        self._workers: list[_Worker] = []
        self._idle: asyncio.Queue[_Worker] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._threads = ThreadPoolExecutor(max_workers=size, thread_name_prefix="pool-io")
        self._waiting = 0
        self._busy = 0
        self._closed = False
        self._lock = threading.Lock()
        self.replaced = 0
        self.started = 0  # jobs sent to a worker
        self._waiters: list[_Waiter] = []  # oldest first
        self._running: dict[str | None, int] = {}  # jobs running (or handed a worker) by owner
        self._served: dict[str | None, int] = {}  # by owner, the number of the last job it started
        self._starts = 0
        self._held: tuple[_Worker, str | None, asyncio.TimerHandle] | None = None

    # -- life cycle ---------------------------------------------------------------------------

    async def start(self) -> None:
        """Start the workers and wait until each answers."""
        self._loop = asyncio.get_running_loop()
        self._idle = asyncio.Queue()
        # BLAS in workers: one thread each (the pool is the parallelism)
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        started = await self._loop.run_in_executor(None, self._start_all)
        for w in started:
            self._idle.put_nowait(w)

    def _start_all(self) -> list[_Worker]:
        workers = [
            _Worker(self._ctx, self.memory_bytes, self.job_table, self.niceness)
            for _ in range(self.size)
        ]
        for w in workers:
            w.conn.send((_PING, None))
        for w in workers:
            if not w.conn.poll(60):
                raise RuntimeError("a planning worker did not start within 60 s")
            w.conn.recv()
        with self._lock:
            self._workers = list(workers)
        return workers

    async def close(self) -> None:
        """Stop every worker (in-flight jobs are abandoned; drain requests first)."""
        self._closed = True
        idle: list[_Worker] = []
        while self._idle is not None and not self._idle.empty():
            idle.append(self._idle.get_nowait())
        if self._held is not None:
            self._held[2].cancel()
            idle.append(self._held[0])
            self._held = None
        for waiter in self._waiters:
            if not waiter.future.done():
                waiter.future.set_exception(PoolClosed("the planning pool is shutting down"))
        self._waiters.clear()
        with self._lock:
            workers, self._workers = list(self._workers), []
        for w in workers:
            try:
                w.conn.send(None)
            except (OSError, ValueError):
                pass
        for w in workers:
            w.process.join(timeout=2)
            # a busy worker's pipe is its job thread's: closed here, under that thread's poll,
            # its number could be taken by the next file opened and the poll never wake (a
            # Ctrl-C'd batch then waited at exit for the thread); the thread sees the process
            # die and closes the pipe itself
            w.kill(close_pipe=any(w is i for i in idle))
        self._threads.shutdown(wait=False, cancel_futures=True)

    # -- state --------------------------------------------------------------------------------

    @property
    def pids(self) -> list[int]:
        with self._lock:
            return [w.pid for w in self._workers if w.pid is not None]

    @property
    def busy(self) -> int:
        return self._busy

    @property
    def waiting(self) -> int:
        return self._waiting

    @property
    def saturated(self) -> bool:
        """No idle worker and the waiting queue is full: a new job would be refused."""
        idle = self._idle.qsize() if self._idle is not None else 0
        return idle == 0 and self._waiting >= self.queue_size

    # -- work ---------------------------------------------------------------------------------

    async def run(self, name: str, payload: Any, timeout: float) -> Any:
        """Run job ``name`` with ``payload`` in a worker within ``timeout`` seconds.

        Raises
        ------
        QueueFull, DeadlineExceeded, WorkerDied, JobFailed, PoolClosed
        """
        if self._closed or self._idle is None or self._loop is None:
            raise PoolClosed("the planning pool is not running")
        deadline = time.monotonic() + timeout
        if self._idle.empty() and self._waiting >= self.queue_size:
            raise QueueFull(f"{self._waiting} requests are already waiting for a worker")
        owner = JOB_OWNER.get()
        worker = await self._acquire(owner, timeout)
        self._busy += 1
        self.started += 1
        remaining = max(0.0, deadline - time.monotonic())
        future = self._loop.run_in_executor(
            self._threads, self._exchange, worker, name, payload, remaining, owner
        )
        status, value = await asyncio.shield(future)
        if status == "ok":
            return value
        if status == "error":
            kind, message, field = value
            raise JobFailed(kind, message, field)
        if status == "deadline":
            raise DeadlineExceeded(f"the job ran past the {timeout:g} s deadline")
        raise WorkerDied(str(value))

    async def _acquire(self, owner: str | None, timeout: float) -> _Worker:
        """An idle worker for a job of ``owner``: at once if one is idle and nobody waits,
        otherwise when :meth:`_dispatch` hands one over (fairly between owners)."""
        assert self._idle is not None and self._loop is not None
        if self._held is not None and self._held[1] == owner:  # kept for this owner
            worker, _, timer = self._held
            timer.cancel()
            self._held = None
            self._started(owner)
            return worker
        if not self._waiters and not self._idle.empty():
            self._started(owner)
            return self._idle.get_nowait()
        waiter = _Waiter(owner, self._loop.create_future())
        self._waiters.append(waiter)
        self._waiting += 1
        try:
            done, _ = await asyncio.wait({waiter.future}, timeout=timeout)
        except BaseException:  # cancelled (the client went away): hand on what it was given
            self._abandon(waiter)
            raise
        finally:
            self._waiting -= 1
        if not done:
            self._abandon(waiter)
            raise DeadlineExceeded(f"no worker became free within {timeout:g} s")
        return waiter.future.result()

    def _abandon(self, waiter: _Waiter) -> None:
        """``waiter`` stops waiting: off the list, or, if a worker reached it meanwhile, that
        worker goes to the next one."""
        if waiter in self._waiters:
            self._waiters.remove(waiter)
        future = waiter.future
        if not future.done():
            future.cancel()
        elif not future.cancelled() and future.exception() is None:
            self._finished(waiter.owner)
            self._dispatch(future.result())

    def _started(self, owner: str | None) -> None:
        self._running[owner] = self._running.get(owner, 0) + 1
        self._starts += 1
        self._served[owner] = self._starts

    def _finished(self, owner: str | None) -> None:
        left = self._running.get(owner, 0) - 1
        if left > 0:
            self._running[owner] = left
            return
        self._running.pop(owner, None)
        if not any(w.owner == owner for w in self._waiters):
            self._served.pop(owner, None)  # nothing left: forgotten (the table stays small)

    def _dispatch(self, worker: _Worker, after: tuple[str | None, ...] = ()) -> None:
        """Hand an idle ``worker`` to the waiting job whose owner has the fewest jobs running,
        then was served least recently, then waits longest; or keep it idle. ``after``: the
        owner whose job just ended on it, for whom it is kept a moment if that owner has fewer
        jobs running than the chosen one's (see the module's docstring); ``()`` when no job just
        ended on it."""
        assert self._idle is not None and self._loop is not None
        best: _Waiter | None = None
        best_key = (0, 0)
        for waiter in self._waiters:  # oldest first: ties keep the first
            if waiter.future.done():
                continue
            key = (self._running.get(waiter.owner, 0), self._served.get(waiter.owner, 0))
            if best is None or key < best_key:
                best, best_key = waiter, key
        if best is None:
            self._idle.put_nowait(worker)
            return
        if (
            after
            and self.anticipate_s > 0
            and self._held is None
            and self._running.get(best.owner, 0) > self._running.get(after[0], 0)
        ):
            timer = self._loop.call_later(self.anticipate_s, self._release_held)
            self._held = (worker, after[0], timer)
            return
        self._waiters.remove(best)
        self._started(best.owner)
        best.future.set_result(worker)

    def _release_held(self) -> None:
        """The owner a worker was kept for did not come back in time: the next job gets it."""
        if self._held is None:
            return
        worker = self._held[0]
        self._held = None
        if not self._closed:
            self._dispatch(worker)

    def _exchange(
        self, worker: _Worker, name: str, payload: Any, timeout: float, owner: str | None = None
    ) -> tuple[str, Any]:
        """In a helper thread: send, wait, hand the worker (or its replacement) back."""
        outcome: tuple[str, Any]
        healthy = True
        if not worker.process.is_alive():  # died while idle: the job has not started
            worker.kill()
            worker = self._replace(worker)
        try:
            try:
                worker.conn.send((name, payload))
            except (OSError, BrokenPipeError):  # died just now: never delivered, so retry once
                worker.kill()
                worker = self._replace(worker)
                worker.conn.send((name, payload))
            if worker.conn.poll(timeout):
                outcome = worker.conn.recv()
            else:
                outcome, healthy = ("deadline", None), False
        except (EOFError, OSError, BrokenPipeError) as exc:
            code = worker.process.exitcode
            outcome, healthy = ("died", f"the worker died ({exc!r}, exit code {code})"), False
        if not healthy:
            logger.warning("replacing worker %s: %s", worker.pid, outcome[0])
            worker.kill()
            worker = self._replace(worker)
        self._give_back(worker, owner)
        return outcome

    def _replace(self, old: _Worker) -> _Worker:
        if self._closed:  # shutting down: no new process (it would outlive the pool)
            return old
        new = _Worker(self._ctx, self.memory_bytes, self.job_table, self.niceness)
        with self._lock:  # close() sets _closed, then takes the workers under this lock
            if not self._closed:
                self._workers = [new if w is old else w for w in self._workers]
                self.replaced += 1
                return new
        # close() ran while the new process started: it did not see it, so it goes here (left
        # alive, it would take the job being retried and hold the exit of the process)
        new.kill()
        return old

    def _give_back(self, worker: _Worker, owner: str | None = None) -> None:
        def put() -> None:
            self._busy -= 1
            self._finished(owner)
            if self._closed:
                return
            self._dispatch(worker, after=(owner,))

        assert self._loop is not None
        try:
            self._loop.call_soon_threadsafe(put)
        except RuntimeError:  # the loop is closed
            pass
