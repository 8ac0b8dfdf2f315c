"""JSON request bodies parsed and validated in a worker thread, not on the event loop.

FastAPI reads a JSON body with ``json.loads`` and validates it against the route's model on
the event loop: while a 16 MiB body of a million inline vertices is decoded and checked
(seconds), the loop answers nothing, ``/healthz`` included. A router made with
``APIRouter(route_class=ThreadedBodyRoute)`` hands each of its routes a request whose
``json()`` does both elsewhere and returns the validated model; FastAPI's own validation then
receives an instance of the model and accepts it as it is. A body up to
:data:`WORKER_BODY_BYTES` is decoded in a thread (:func:`asyncio.to_thread`); a larger one in
a planning worker (:func:`service.jobs.decode_body`): ``json.loads`` and pydantic hold the GIL
while they run, so a thread would still stop the loop for as long, and the worker also keeps a
hostile body's memory out of the server (its address-space limit). Its inline mesh arrays come
back as numpy arrays.
The answers are the same as before: undecodable JSON is FastAPI's ``json_invalid`` (400
``malformed-body``), a schema violation the 422 ``validation`` problem of
:func:`service.problems.validation_problem`. The body's size is bounded before (the intake's
``GRASP_MAX_JSON_BYTES``), and so are the inline arrays (the schema of
:class:`service.models.MeshArrays`).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import Request, Response
from fastapi.routing import APIRoute
from starlette.types import Receive, Scope

from service.http.deps import Runner
from service.jobs import BODY_MODELS
from service.problems import validation_problem

#: JSON bodies larger than this are decoded in a planning worker, smaller ones in a thread
WORKER_BODY_BYTES = 256 * 1024


def parse_and_validate(body: bytes, field: Any) -> Any:
    """``body`` decoded (``json.JSONDecodeError`` as FastAPI expects it) and validated by
    ``field`` (FastAPI's model field of the route's body): the model, or the 422 problem."""
    value = json.loads(body)
    validated, errors = field.validate(value, {}, loc=("body",))
    if errors:
        raise validation_problem(errors)
    return validated


async def decode_in_worker(request: Request, body: bytes, model: str) -> Any:
    """``body`` decoded and validated by a planning worker (:func:`service.jobs.decode_body`,
    under the request deadline, the worker's memory limit and the pool's fair sharing): the
    model, or FastAPI's JSON error, or the 422 problem."""
    state = request.app.state
    run = Runner(state.pool, state.metrics, state.settings.deadline_s)
    out = await run("decode_body", {"body": body, "model": model})
    if "json_error" in out:
        error = json.JSONDecodeError(out["json_error"]["msg"], "", 0)
        error.pos = int(out["json_error"]["pos"])  # (FastAPI reads msg and pos)
        raise error
    if "errors" in out:
        raise validation_problem([{**e, "loc": ("body", *e["loc"])} for e in out["errors"]])
    return out["request"]


class _ThreadedJSONRequest(Request):
    def __init__(self, scope: Scope, receive: Receive, field: Any) -> None:
        super().__init__(scope, receive)
        self._body_field = field

    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            body = await self.body()
            model = getattr(self._body_field.field_info.annotation, "__name__", "")
            if len(body) > WORKER_BODY_BYTES and model in BODY_MODELS:
                self._json = await decode_in_worker(self, body, model)
            else:
                self._json = await asyncio.to_thread(parse_and_validate, body, self._body_field)
        return self._json


class ThreadedBodyRoute(APIRoute):
    """An APIRoute whose JSON body is decoded and validated in a thread (see the module)."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        field = self.body_field
        if field is None:
            return handler

        async def threaded(request: Request) -> Response:
            return await handler(_ThreadedJSONRequest(request.scope, request.receive, field))

        return threaded
