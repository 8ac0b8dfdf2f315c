"""Log output off the event loop.

uvicorn writes an access line per request, and the service its own records, from the event
loop's thread, straight to stdout and stderr. Those are often pipes (a container's log driver,
``grasp-planner serve | tee``, a terminal paused with Ctrl-S): when the reader falls behind, the
pipe fills and a write blocks, and with it the event loop: no health check, no shed 503, no
answer of any kind until the reader catches up (with a 4 KiB pipe nobody read, the 69th
``GET /healthz`` of a server without this module waited forever; ``tests/test_logs.py``).

:func:`offload` replaces each handler of the service's loggers by a :class:`_Handoff` that only
puts the record in one bounded queue, never waiting; a writer thread (:class:`LogWriter`) takes
them out and hands each to the handler it was meant for (its filters, formatter and stream,
unchanged). When the queue is full (``capacity`` records wait: the output is stuck or far
behind), new records are dropped and counted, and once the writer has written what waited it
writes one warning that says how many were dropped. The loop's cost per record is one
``put_nowait``.

A record is formatted in the writer's thread, not where it was made (uvicorn's access
formatter reads the record's ``args``, which the standard library's ``QueueHandler`` would
have merged into the message): the records' arguments are the plain values logging calls pass
(strings, numbers, addresses).
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Iterable

logger = logging.getLogger(__name__)

#: the loggers whose handlers :func:`offload` moves to the writer thread ("" is the root)
LOGGERS = ("", "uvicorn", "uvicorn.error", "uvicorn.access")

#: records that may wait for the writer; past that, new records are dropped and counted
CAPACITY = 10_000

#: how long :meth:`LogWriter.close` waits for the writer to write what waits (seconds)
CLOSE_TIMEOUT_S = 5.0


class _Handoff(logging.Handler):
    """Stands in for ``target`` on its logger: hands each record to ``writer`` (never blocks)."""

    def __init__(self, target: logging.Handler, writer: LogWriter) -> None:
        super().__init__(target.level)
        self.target = target
        self.writer = writer

    def handle(self, record: logging.LogRecord) -> bool:  # no lock: put_nowait is thread safe
        self.writer.put(self.target, record)
        return True

    def emit(self, record: logging.LogRecord) -> None:  # (handle() does not call it)
        self.writer.put(self.target, record)


class LogWriter:
    """The writer thread and its bounded queue (``capacity`` records); :func:`offload` makes
    one. ``dropped``: records dropped so far because the queue was full."""

    def __init__(self, capacity: int = CAPACITY) -> None:
        if capacity < 1:
            raise ValueError(f"capacity: expected a positive number of records; got {capacity}")
        self._queue: queue.Queue[tuple[logging.Handler, logging.LogRecord] | None] = queue.Queue(
            capacity
        )
        self._lock = threading.Lock()
        self.dropped = 0
        self._reported = 0
        self._moved: list[tuple[logging.Logger, list[logging.Handler]]] = []
        self._thread = threading.Thread(target=self._run, name="log-writer", daemon=True)
        self._thread.start()

    def put(self, target: logging.Handler, record: logging.LogRecord) -> None:
        """Queue ``record`` for ``target``; drop (and count) it if ``capacity`` records wait."""
        try:
            self._queue.put_nowait((target, record))
        except queue.Full:
            with self._lock:
                self.dropped += 1

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            target, record = item
            target.handle(record)  # its filters, its lock, its emit (and handleError)
            if self._queue.empty():
                self._report()

    def _report(self) -> None:
        """One warning for the records dropped since the last one (to the first handler that
        was moved from the root logger, or else the first moved; written here, at once)."""
        with self._lock:
            lost, self._reported = self.dropped - self._reported, self.dropped
        if not lost or not self._moved:
            return
        handlers = next((hs for lg, hs in self._moved if lg is logging.root and hs), None)
        handlers = handlers or next((hs for _, hs in self._moved if hs), [])
        record = logger.makeRecord(
            logger.name,
            logging.WARNING,
            __file__,
            0,
            "%d log records dropped: the log output did not keep up (%d records waited)",
            (lost, self._queue.maxsize),
            None,
        )
        if handlers:
            handlers[0].handle(record)

    def close(self) -> None:
        """Write what waits (for at most :data:`CLOSE_TIMEOUT_S`), stop the thread and give the
        loggers their own handlers back."""
        for lg, handlers in self._moved:
            lg.handlers = list(handlers)
        try:
            self._queue.put(None, timeout=CLOSE_TIMEOUT_S)
        except queue.Full:
            return  # the output is stuck: the daemon thread is left to it
        self._thread.join(CLOSE_TIMEOUT_S)
        self._report()
        self._moved = []

    def _move(self, lg: logging.Logger) -> None:
        handlers = list(lg.handlers)
        if not handlers or any(isinstance(h, _Handoff) for h in handlers):
            return
        self._moved.append((lg, handlers))
        lg.handlers = [_Handoff(h, self) for h in handlers]


def offload(loggers: Iterable[str] = LOGGERS, capacity: int = CAPACITY) -> LogWriter:
    """Move every handler of ``loggers`` (names; "" is the root) to a new writer thread (see
    the module's docstring); call ``close()`` on the result at exit. A logger without handlers,
    or one moved already, is left as it is."""
    writer = LogWriter(capacity)
    for name in loggers:
        writer._move(logging.getLogger(name or None))
    return writer
