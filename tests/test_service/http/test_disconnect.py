"""service.http.disconnect at the ASGI level: a client that hangs up before its answer starts
cancels the request's work; one that hangs up after does not; the body is never read ahead."""

from __future__ import annotations

import asyncio
from typing import Any

from starlette.types import Message, Receive, Scope, Send

from service.http.disconnect import CancelOnDisconnect

SCOPE: Scope = {"type": "http", "method": "POST", "path": "/v1/plan", "headers": []}


class Client:
    """The server side of one connection: messages the app may receive, what it sent."""

    def __init__(self, *messages: Message) -> None:
        self.inbox: asyncio.Queue[Message] = asyncio.Queue()
        for m in messages:
            self.inbox.put_nowait(m)
        self.asked = 0
        self.sent: list[Message] = []

    async def receive(self) -> Message:
        self.asked += 1
        return await self.inbox.get()

    async def send(self, message: Message) -> None:
        self.sent.append(message)


def run(app: Any, client: Client, then: list[Message] | None = None) -> None:
    async def main() -> None:
        wrapped = CancelOnDisconnect(app)
        task = asyncio.ensure_future(wrapped(SCOPE, client.receive, client.send))
        await asyncio.sleep(0.01)
        for m in then or []:
            client.inbox.put_nowait(m)
        await asyncio.wait_for(task, 5)

    asyncio.run(main())


BODY = {"type": "http.request", "body": b"{}", "more_body": False}
GONE = {"type": "http.disconnect"}


def test_a_hang_up_while_waiting_cancels_the_work() -> None:
    state: dict[str, Any] = {}

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        await receive()
        try:
            await asyncio.sleep(60)  # waiting for a worker
            state["finished"] = True
        except asyncio.CancelledError:
            state["cancelled"] = True
            raise

    client = Client(BODY)
    run(app, client, then=[GONE])  # returns (no 60 s wait), and without raising
    assert state == {"cancelled": True}
    assert client.sent == []


def test_a_hang_up_after_the_answer_started_changes_nothing() -> None:
    state: dict[str, Any] = {}

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        await receive()
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await asyncio.sleep(0.05)  # the client goes meanwhile
        await send({"type": "http.response.body", "body": b"ok"})
        state["finished"] = True

    client = Client(BODY)
    run(app, client, then=[GONE])
    assert state == {"finished": True}
    assert [m["type"] for m in client.sent] == ["http.response.start", "http.response.body"]


def test_a_finished_request_is_not_cancelled_and_its_watcher_stops() -> None:
    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        await receive()
        await send({"type": "http.response.start", "status": 204, "headers": []})
        await send({"type": "http.response.body", "body": b""})

    client = Client(BODY)
    run(app, client)  # nobody ever disconnects: the watcher must not keep the call open
    assert [m["type"] for m in client.sent] == ["http.response.start", "http.response.body"]


def test_the_body_is_read_only_as_the_app_asks() -> None:
    """An oversized upload is stopped by the intake after its first chunk: this layer must not
    pull the rest of the body into memory ahead of the app."""
    seen: list[int] = []

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        first = await receive()
        assert first["more_body"]
        seen.append(client.asked)
        await asyncio.sleep(0.05)
        seen.append(client.asked)
        await send({"type": "http.response.start", "status": 413, "headers": []})
        await send({"type": "http.response.body", "body": b""})

    chunk = {"type": "http.request", "body": b"x" * 10, "more_body": True}
    client = Client(chunk, chunk, chunk, BODY)
    run(app, client)
    assert seen == [1, 1]


def test_the_app_reading_past_the_body_gets_the_disconnect() -> None:
    got: list[Message] = []

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        await receive()
        await send({"type": "http.response.start", "status": 200, "headers": []})
        got.append(await receive())  # e.g. Starlette's is_disconnected
        await send({"type": "http.response.body", "body": b""})

    client = Client(BODY)
    run(app, client, then=[GONE])
    assert got == [GONE]


def test_a_cancel_from_the_server_passes_through() -> None:
    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        await receive()
        await asyncio.sleep(60)

    async def main() -> bool:
        client = Client(BODY)
        task = asyncio.ensure_future(CancelOnDisconnect(app)(SCOPE, client.receive, client.send))
        await asyncio.sleep(0.01)
        task.cancel()  # server shutdown
        try:
            await task
        except asyncio.CancelledError:
            return True
        return False

    assert asyncio.run(main())


def test_the_app_runs_in_the_requests_own_task_which_goes_on_after_a_hang_up() -> None:
    """No task of its own per request (under a flood, each would cost two turns of the event
    loop): the app runs in the caller's task. A hang-up cancels the work in that task, and
    once this layer has answered for it the task is no longer being cancelled: what the server
    does after the app (its own bookkeeping, awaits included) runs."""
    tasks: list[asyncio.Task[Any] | None] = []

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        tasks.append(asyncio.current_task())
        await receive()
        await asyncio.sleep(60)  # waiting for a worker: the client hangs up

    async def main() -> tuple[asyncio.Task[Any] | None, int, bool]:
        client = Client(BODY)

        async def request() -> tuple[asyncio.Task[Any] | None, int, bool]:
            await CancelOnDisconnect(app)(SCOPE, client.receive, client.send)
            me = asyncio.current_task()
            assert me is not None
            await asyncio.sleep(0)  # the server's own await after the app: not cancelled
            return me, me.cancelling(), True

        task = asyncio.ensure_future(request())
        await asyncio.sleep(0.01)
        client.inbox.put_nowait(GONE)
        return await asyncio.wait_for(task, 5)

    me, cancelling, went_on = asyncio.run(main())
    assert tasks == [me] and cancelling == 0 and went_on
