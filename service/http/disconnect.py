"""A client that hangs up before its answer starts cancels its request's work.

uvicorn tells an application that the client went away only when the application asks for the
next message of the request, and a route that waits for a planning worker never asks: without
this layer, eight clients that send a plan and hang up hold the pool for all eight plans, and
the requests behind them wait (or, with a full queue, get 503) for answers nobody will read.

:class:`CancelOnDisconnect` passes the request's messages through as the application asks for
them (the body is never read ahead, so the intake's size limit still stops an oversized upload
early). Once the body is complete it listens for ``http.disconnect``; if that comes before the
response has started, it cancels the request's task (the application runs in it: no task of
its own). A request still waiting for a worker
leaves the queue (:meth:`service.runtime.workers.WorkerPool.run` hands on a worker that reached it
meanwhile); a job already in a worker runs to its end, and the pool's helper thread hands the
worker back. The request counter records such a request with status 499 (nginx's "client
closed request").
"""

from __future__ import annotations

import asyncio
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: the status the request counter records for a request whose client hung up first
CLIENT_CLOSED = 499


class CancelOnDisconnect:
    """Pure ASGI middleware: cancel an HTTP request whose client disconnects before the
    response starts (see the module docstring)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        # The app runs in the request's own task, which the watcher cancels: a task of its own
        # would cost two turns of the event loop per request (its start, and waking this one),
        # and under a flood each turn serves every connection that is ready.
        task = asyncio.current_task()
        cycle = _Cycle(receive, send)
        cycle.task = task
        try:
            await self.app(scope, cycle.receive, cycle.send)
        except asyncio.CancelledError:
            if not cycle.cancelled:  # not ours: the server's (shutdown); pass it on
                raise
            assert task is not None
            task.uncancel()  # ours, answered here: the request's task goes on to its end
        finally:
            cycle.stop()


class _Cycle:
    """One request's messages: passed through while the body is read, then watched."""

    def __init__(self, receive: Receive, send: Send) -> None:
        self._receive = receive
        self._send = send
        self.task: asyncio.Future[Any] | None = None
        self.cancelled = False  # True once this layer cancelled the task
        self._started = False  # the response has started
        self._watch: asyncio.Task[Message] | None = None

    async def receive(self) -> Message:
        if self._watch is not None:  # the body is complete: the next message is the watcher's
            return await asyncio.shield(self._watch)
        message = await self._receive()
        if message["type"] == "http.request" and not message.get("more_body", False):
            self._watch = asyncio.ensure_future(self._watch_for_disconnect())
        return message

    async def send(self, message: Message) -> None:
        if message["type"] == "http.response.start":
            self._started = True
        await self._send(message)

    async def _watch_for_disconnect(self) -> Message:
        message = await self._receive()
        if (
            message["type"] == "http.disconnect"
            and not self._started
            and self.task is not None
            and not self.task.done()
        ):
            self.cancelled = True
            self.task.cancel()
        return message

    def stop(self) -> None:
        if self._watch is not None and not self._watch.done():
            self._watch.cancel()
