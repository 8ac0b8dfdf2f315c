"""``grasp-planner serve``: uvicorn with a graceful drain.

On SIGTERM or SIGINT the app's readiness turns 503 first (``/readyz``: load balancers stop
sending), then uvicorn stops accepting connections and waits for in-flight requests before the
planning workers are stopped.

Every server process writes its logs from a thread of its own (:mod:`service.http.logs`): a
log reader that falls behind (a full pipe, a paused terminal) never blocks the event loop.
"""

from __future__ import annotations

import atexit
import logging
import os
import sys
from typing import Any

import uvicorn

from service.http import connections, logs
from service.http.access import AccessConfigError, settings_tokens
from service.http.app import create_app
from service.settings import Settings
from service.store.durable import MeshStore, StoreUnavailable, default_store_dir

#: seconds uvicorn's supervisor waits for a worker process's answer to its health ping before
#: it kills the process (``timeout_worker_healthcheck``; uvicorn's default is 5 s)
WORKER_HEALTHCHECK_S = 30


def worker_app() -> Any:
    """The app of one process of ``--workers N`` (uvicorn imports this factory in each, after
    configuring its logging): :func:`create_app` with its logs written off the event loop."""
    atexit.register(logs.offload().close)
    return create_app()


class DrainingServer(uvicorn.Server):
    """uvicorn.Server that marks the app as draining before it shuts down."""

    def __init__(self, config: uvicorn.Config, app: Any) -> None:
        super().__init__(config)
        self._app = app

    def handle_exit(self, sig: int, frame: Any) -> None:
        self._app.state.draining = True
        super().handle_exit(sig, frame)
        # uvicorn re-raises the captured signal after its graceful shutdown, so the process
        # would die of it (exit status -15); a drained stop is a clean exit
        self._captured_signals.clear()


def serve(host: str | None = None, port: int | None = None, workers: int | None = None) -> int:
    overrides: dict[str, Any] = {}
    if host is not None:
        overrides["host"] = host
    if port is not None:
        overrides["port"] = port
    if workers is not None:
        overrides["workers"] = workers
    settings = Settings(**overrides)
    try:
        settings_tokens(settings)  # before any process starts: a clear message, not a traceback
    except AccessConfigError as exc:
        print(f"grasp-planner: error: {exc}", file=sys.stderr, flush=True)
        return 2
    if settings.store_dir is None:  # unset: the user's data directory (empty: no store)
        settings = settings.model_copy(update={"store_dir": str(default_store_dir())})
    if settings.workers > 1 and not settings.store_dir:
        print(
            f"grasp-planner: error: --workers {settings.workers} needs the durable mesh store: "
            "each worker process has its own memory, so a mesh uploaded to one would be unknown "
            "to the others. Set GRASP_STORE_DIR to a directory (it is empty, which turns the "
            "store off), or run one worker.",
            file=sys.stderr,
        )
        return 2
    try:  # the parser and the loop: one that is asked for but not installed stops the start
        parser = connections.parser_name(settings.http_parser)
        loop = connections.loop_name(settings.event_loop)
    except connections.ServerOptionError as exc:
        print(f"grasp-planner: error: {exc}", file=sys.stderr)
        return 2
    if settings.store_dir:
        try:  # before any worker starts: a store that cannot be written stops the start
            MeshStore(settings.store_dir, settings.store_bytes)
        except StoreUnavailable as exc:
            print(f"grasp-planner: error: {exc}", file=sys.stderr)
            return 2
    # uvicorn's worker processes read their settings from the environment
    os.environ["GRASP_STORE_DIR"] = settings.store_dir or ""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    url = f"http://{settings.host}:{settings.port}"
    print(f"grasp-planner: docs at {url}/docs, demo mesh id 'demo'", file=sys.stderr, flush=True)
    store = f"meshes stored in {settings.store_dir}" if settings.store_dir else "no mesh store"
    print(f"grasp-planner: {store} (GRASP_STORE_DIR)", file=sys.stderr, flush=True)
    print(f"grasp-planner: HTTP parser {parser}, event loop {loop}", file=sys.stderr, flush=True)
    if settings.workers > 1:
        # several processes: uvicorn imports the factory in each (settings from GRASP_*)
        # (and the header timeout from GRASP_HEADER_TIMEOUT_S: service.http.protocols)
        uvicorn.run(
            "service.server:worker_app",
            factory=True,
            host=settings.host,
            port=settings.port,
            workers=settings.workers,
            # uvicorn kills a process that does not answer its ping within this (5 s by
            # default): a process still importing the planner on a loaded machine missed it and
            # was killed and restarted over and over (seen in a full test run)
            timeout_worker_healthcheck=WORKER_HEALTHCHECK_S,
            timeout_graceful_shutdown=int(settings.deadline_s) + 5,
            http=connections.PROTOCOLS[parser],
            loop=loop,
            log_config=connections.log_config(),
            **connections.proxy_options(settings),
        )
        return 0
    _serve_one(settings, parser, loop)
    return 0


def _serve_one(settings: Settings, parser: str, loop: str) -> None:
    """One server process: the app, uvicorn with the header timeout, the drain on SIGTERM,
    the logs written off the event loop."""
    app = create_app(settings)
    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        timeout_graceful_shutdown=int(settings.deadline_s) + 5,
        log_level="info",
        http=connections.timed_protocol(settings.header_timeout_s, parser),
        loop=loop,
        log_config=connections.log_config(),
        **connections.proxy_options(settings),
    )
    writer = logs.offload()  # (after uvicorn.Config: it configures the loggers)
    try:
        DrainingServer(config, app).run()
    finally:
        writer.close()
