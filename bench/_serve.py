"""``grasp-planner serve`` with the benchmarks' diagnostics (nothing of it is in the service).

Run as ``python bench/_serve.py serve``: the service's CLI, after these patches of uvicorn's
httptools protocol (the default parser; the h11 fallback is not patched):

* ``GRASP_TRACE_OUT`` (a file; ``bench/load.py --trace``): for each request that carries an
  ``x-probe`` header (the overload probe numbers its requests there), the protocol and its
  request cycle note with ``time.monotonic()`` (CLOCK_MONOTONIC, the same clock in every
  process of the machine) when its connection was accepted (``made``: ``connection_made``),
  when its first bytes were read (``data``: ``data_received``), when its headers were parsed
  (``headers``: ``on_headers_complete``), when its ASGI task started (``task``: ``run_asgi``;
  none for a refusal the protocol answers itself) and when the last byte of its answer was
  handed to the transport (``written``). At exit the notes go to that file as JSON
  (``{probe: {event: seconds}}``). The patches cost every request a header scan, so a traced
  server's CPU figures are not the service's.
* ``GRASP_BENCH_ASGI_SHED=1`` (``bench/protocols.py``'s "ASGI shed" server, ``bench/load.py
  --asgi-shed``): the protocol does not answer the overload's 503 itself; every request gets
  its ASGI task and the refusal is the ASGI layer's (``Shed``), as before session 15.
"""

from __future__ import annotations

import atexit
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from uvicorn.protocols.http import httptools_impl  # noqa: E402

from service.http import protocols_httptools  # noqa: E402

#: probe number -> {event: time.monotonic()}
NOTES: dict[str, dict[str, float]] = {}


def _probe(headers: Any) -> str | None:
    for name, value in headers or ():
        if name == b"x-probe":
            return str(value.decode("latin-1"))
    return None


def _note(probe: str | None, event: str) -> None:
    if probe is not None:
        NOTES.setdefault(probe, {}).setdefault(event, time.monotonic())


def _trace_protocol(cls: type[Any]) -> None:
    made, received = cls.connection_made, cls.data_received
    complete = cls.on_headers_complete
    refuse = getattr(cls, "_refuse", None)  # (a tree before session 15 has no such method)

    def connection_made(self: Any, transport: Any) -> None:
        self._trace = {"made": time.monotonic()}
        made(self, transport)

    def data_received(self: Any, data: bytes) -> None:
        self._trace.setdefault("data", time.monotonic())
        received(self, data)

    def on_headers_complete(self: Any) -> None:
        now = time.monotonic()
        probe = _probe(self.headers)
        if probe is not None:
            NOTES.setdefault(probe, {}).update(self._trace, headers=now)
        complete(self)

    def traced_refuse(self: Any, cycle: Any, refusal: Any) -> None:
        refuse(self, cycle, refusal)
        _note(_probe(cycle.scope.get("headers")), "written")

    cls.connection_made = connection_made
    cls.data_received = data_received
    cls.on_headers_complete = on_headers_complete
    if refuse is not None:
        cls._refuse = traced_refuse


def _trace_cycle(cls: type[Any]) -> None:
    run, send = cls.run_asgi, cls.send

    async def run_asgi(self: Any, app: Any) -> None:
        _note(_probe(self.scope.get("headers")), "task")
        await run(self, app)

    async def traced_send(self: Any, message: Any) -> None:
        await send(self, message)
        if message.get("type") == "http.response.body" and not message.get("more_body"):
            _note(_probe(self.scope.get("headers")), "written")

    cls.run_asgi = run_asgi
    cls.send = traced_send


def install() -> None:
    """The patches the environment asks for (see the module)."""
    protocol = protocols_httptools.TimedHttpToolsProtocol
    if os.environ.get("GRASP_BENCH_ASGI_SHED") == "1":
        protocol._start_asgi_task = httptools_impl.HttpToolsProtocol._start_asgi_task  # type: ignore[method-assign]
    out = os.environ.get("GRASP_TRACE_OUT")
    if out:
        _trace_protocol(protocol)
        _trace_cycle(httptools_impl.RequestResponseCycle)
        atexit.register(lambda: Path(out).write_text(json.dumps(NOTES)))


if __name__ == "__main__":
    install()
    from service.cli import main

    raise SystemExit(main(sys.argv[1:]))
