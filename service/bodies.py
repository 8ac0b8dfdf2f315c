"""JSON request bodies parsed and validated in a worker thread, not on the event loop.

FastAPI reads a JSON body with ``json.loads`` and validates it against the route's model on
the event loop: while a 16 MiB body of a million inline vertices is decoded and checked
(seconds), the loop answers nothing, ``/healthz`` included. A router made with
``APIRouter(route_class=ThreadedBodyRoute)`` hands each of its routes a request whose
``json()`` does both in a thread (:func:`asyncio.to_thread`) and returns the validated model;
FastAPI's own validation then receives an instance of the model and accepts it as it is.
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

from service.problems import validation_problem


def parse_and_validate(body: bytes, field: Any) -> Any:
    """``body`` decoded (``json.JSONDecodeError`` as FastAPI expects it) and validated by
    ``field`` (FastAPI's model field of the route's body): the model, or the 422 problem."""
    value = json.loads(body)
    validated, errors = field.validate(value, {}, loc=("body",))
    if errors:
        raise validation_problem(errors)
    return validated


class _ThreadedJSONRequest(Request):
    def __init__(self, scope: Scope, receive: Receive, field: Any) -> None:
        super().__init__(scope, receive)
        self._body_field = field

    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            body = await self.body()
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
