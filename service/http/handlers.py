"""Errors as RFC 9457 problem+json answers: :func:`install` registers the handlers that turn a
:class:`service.problems.ProblemError`, a request validation error, an HTTP error of the
framework, an exception of :data:`service.problems.EXCEPTION_PROBLEMS` or any other exception
(a logged 500) into the problem's response; :func:`response` is that response, for middleware
that refuses a request itself.
"""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect

from service.http.disconnect import CLIENT_CLOSED
from service.http.metrics import METHODS
from service.problems import (
    EXCEPTION_PROBLEMS,
    PROBLEM,
    ProblemError,
    problem_of,
    validation_problem,
)

logger = logging.getLogger(__name__)


def response(problem: ProblemError) -> JSONResponse:
    """The problem+json answer of ``problem`` (also an ASGI app: middleware can ``await`` it)."""
    return JSONResponse(
        problem.document(), status_code=problem.status, media_type=PROBLEM, headers=problem.headers
    )


async def _problem(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, ProblemError)
    return response(exc)


async def _validation(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    for e in exc.errors():
        if e.get("type") == "json_invalid":  # not a value problem: the body is unreadable
            ctx = e.get("ctx") or {}
            loc = tuple(e.get("loc", ()))
            where = f" at character {loc[1]}" if len(loc) == 2 else ""
            return response(
                ProblemError(
                    400,
                    "Malformed body",
                    f"body: not valid JSON ({ctx.get('error', 'JSON decode error')}{where})",
                    field="body",
                    kind="malformed-body",
                )
            )
    return response(validation_problem(exc.errors()))


async def _http_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, StarletteHTTPException)
    if isinstance(exc.__cause__, ProblemError):  # raised by a middleware while FastAPI read
        return response(exc.__cause__)  # the body (it wraps anything but an HTTPException)
    if isinstance(exc.__cause__, ClientDisconnect):  # FastAPI's 400 for a JSON body cut short
        return await _client_closed(request, exc.__cause__)
    # the pool's own answer while a worker decoded a large body (service.http.bodies): a
    # deadline is a 504, a full queue a 503, not a body that "cannot be read"
    pooled = None if exc.__cause__ is None else problem_of(exc.__cause__)
    if pooled is not None:
        return response(pooled)
    headers = getattr(exc, "headers", None)
    if exc.status_code == 400:  # the framework could not read the body (JSON or multipart)
        cause = exc.__cause__
        why = f"{type(cause).__name__}: {cause}" if cause is not None else str(exc.detail)
        return response(
            ProblemError(
                400,
                "Malformed body",
                f"body: cannot be read ({why})",
                field="body",
                kind="malformed-body",
                headers=headers,
            )
        )
    if exc.status_code == 404:
        return response(
            ProblemError(404, "Not found", str(exc.detail), kind="not-found", headers=headers)
        )
    if exc.status_code == 405:
        return response(
            ProblemError(
                405,
                "Method not allowed",
                str(exc.detail),
                kind="method-not-allowed",
                headers=headers,
            )
        )
    return response(
        ProblemError(exc.status_code, "Error", str(exc.detail), kind="http-error", headers=headers)
    )


async def _client_closed(request: Request, exc: Exception) -> Response:
    """A client that hung up before its body was complete: one log line, status 499
    (:data:`service.http.disconnect.CLIENT_CLOSED`; not a 500 with a traceback: nothing failed but
    the client's connection). The answer goes nowhere; the request counter records it."""
    logger.info(
        "%s %s: the client closed the connection before its body was complete (status %d)",
        request.method if request.method in METHODS else "other",
        request.url.path,
        CLIENT_CLOSED,
    )
    return Response(status_code=CLIENT_CLOSED)


async def _mapped(request: Request, exc: Exception) -> JSONResponse:
    found = problem_of(exc)
    assert found is not None  # registered only for the types of EXCEPTION_PROBLEMS
    return response(found)


async def _crashed(request: Request, exc: Exception) -> JSONResponse:
    logger.exception("unhandled error on %s", request.url.path)
    return response(
        ProblemError(
            500, "Internal error", f"{type(exc).__name__}: the service failed", kind="internal"
        )
    )


def install(app: FastAPI) -> None:
    """Answer every error of ``app`` as problem+json: request validation, HTTP errors (and
    :class:`ProblemError`), the exceptions of :data:`EXCEPTION_PROBLEMS`, and any other
    exception as a logged 500; a client that hung up mid-body is a 499 (one log line)."""
    app.add_exception_handler(ProblemError, _problem)
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(ClientDisconnect, _client_closed)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    for cls, _ in EXCEPTION_PROBLEMS:
        app.add_exception_handler(cls, _mapped)
    app.add_exception_handler(Exception, _crashed)
