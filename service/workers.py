"""A bounded pool of planning worker processes with per-request deadlines.

Why not ``concurrent.futures.ProcessPoolExecutor``: it can neither stop one task that runs past
its deadline nor survive a worker that dies (the whole pool breaks). Here each worker is a
process with a pipe; a request waits (bounded: ``queue_size`` waiting requests at most, beyond
that :class:`QueueFull` at once) for an idle worker, sends it the job and waits for the answer in
a helper thread until the deadline. Past the deadline the worker is killed and replaced
(:class:`DeadlineExceeded`); a worker that dies is replaced too (:class:`WorkerDied`). The
helper thread, not the request's coroutine, hands the worker back, so a client that disconnects
(its coroutine cancelled) leaks nothing.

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
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

logger = logging.getLogger(__name__)


#: niceness added to worker processes
_WORKER_NICENESS = 10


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


def _job_table(spec: str) -> Mapping[str, Callable[[Any], Any]]:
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
    table = _job_table(job_table)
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


class _Worker:
    def __init__(
        self, ctx: Any, memory_bytes: int, job_table: str, niceness: int = _WORKER_NICENESS
    ) -> None:
        parent, child = ctx.Pipe(duplex=True)
        self.conn: Connection = parent
        self.process = ctx.Process(
            target=_worker_main, args=(child, memory_bytes, job_table, niceness), daemon=True
        )
        self.process.start()
        child.close()

    @property
    def pid(self) -> int | None:
        return self.process.pid

    def kill(self) -> None:
        try:
            self.process.kill()
        except (OSError, ValueError):
            pass
        self.process.join(timeout=5)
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
    ) -> None:
        self.size = size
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
        with self._lock:
            workers, self._workers = list(self._workers), []
        for w in workers:
            try:
                w.conn.send(None)
            except (OSError, ValueError):
                pass
        for w in workers:
            w.process.join(timeout=2)
            if w.process.is_alive():
                w.kill()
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
        self._waiting += 1
        try:
            worker = await asyncio.wait_for(self._idle.get(), timeout=timeout)
        except TimeoutError:
            raise DeadlineExceeded(f"no worker became free within {timeout:g} s") from None
        finally:
            self._waiting -= 1
        self._busy += 1
        remaining = max(0.0, deadline - time.monotonic())
        future = self._loop.run_in_executor(
            self._threads, self._exchange, worker, name, payload, remaining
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

    def _exchange(
        self, worker: _Worker, name: str, payload: Any, timeout: float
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
        self._give_back(worker)
        return outcome

    def _replace(self, old: _Worker) -> _Worker:
        if self._closed:  # shutting down: no new process (it would outlive the pool)
            return old
        new = _Worker(self._ctx, self.memory_bytes, self.job_table, self.niceness)
        with self._lock:
            self._workers = [new if w is old else w for w in self._workers]
            self.replaced += 1
        return new

    def _give_back(self, worker: _Worker) -> None:
        def put() -> None:
            self._busy -= 1
            if self._closed:
                return
            assert self._idle is not None
            self._idle.put_nowait(worker)

        assert self._loop is not None
        try:
            self._loop.call_soon_threadsafe(put)
        except RuntimeError:  # the loop is closed
            pass
