"""The server's CPU time per request under a flood, for each HTTP parser and event loop.

Under the load benchmark's overload level the server's event loop is the bottleneck: every
503 and every health check waits for its turn on the loop, and on a shared machine for the
loop's turn on a core. So this measures what a latency on a loaded machine cannot: the CPU
time the server process spends per request (``utime + stime`` of ``/proc/PID/stat``, all its
threads, not its planning workers), which does not depend on how many other processes share
the cores.

For each configuration (``GRASP_HTTP_PARSER`` h11 or httptools, ``GRASP_EVENT_LOOP`` asyncio
or uvloop; and httptools + uvloop once more with the overload's 503 answered by the ASGI layer
instead of the protocol, ``ASGI shed``: the service before session 15, through
``_serve.py``) a real ``grasp-planner serve`` starts on 127.0.0.1 with one planning worker and no
queue, whose only worker is held by one plan (``_held_jobs.py``: the plan waits while a file
exists), so the pool is saturated. Then, per round and configuration in turn (side by side),
a client process floods it from ``--connections`` keep-alive connections, each with its own
``X-Forwarded-For`` (the per-client cap does not refuse them first), with ``--requests``:

* ``shed 503``: ``POST /v1/plan`` with the demo plan's body, each answered 503 ``overloaded``;
* ``healthz``: ``GET /healthz``.

It prints per configuration the median over rounds of the server's CPU milliseconds per
request, the ratio to h11 on asyncio (the service before), and the client's wall-clock median
and p99 (noisy on a loaded machine; the CPU column is the figure). Beside them, ``in-process
app``: the same two requests sent to the ASGI app directly (no server, no sockets), CPU per
request by ``time.process_time``: what the app's middleware and routes cost, the rest being
the protocol's and the loop's. And ``in-process protocol + app``: a shed plan's bytes fed to
the httptools protocol in front of the app on asyncio's loop (no sockets, no kernel), with the
503 written by the protocol and, alternating, from the ASGI layer (:func:`in_protocol`).

With ``--baseline TREE`` (a checkout of the service, e.g. ``git worktree add`` of main) a sixth
server, httptools + uvloop run from that tree, is flooded beside the others: before and after
a change in one run.

Run: ``python bench/protocols.py [--requests 3000] [--connections 32] [--rounds 3]
[--baseline TREE]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))

from _held_jobs import HOLD_ENV  # noqa: E402  (bench/ is sys.path[0])
from _targets import print_targets, write_json  # noqa: E402

from service.models import DEMO_PLAN  # noqa: E402

#: (parser, loop, shed): ``protocol``, the service's (httptools answers the overload's 503
#: itself, before any ASGI task); ``asgi``, the ASGI layer's 503 for every request (the
#: service before session 15; ``_serve.py``'s ``GRASP_BENCH_ASGI_SHED``)
CONFIGS = [
    ("h11", "asyncio", "protocol"),
    ("h11", "uvloop", "protocol"),
    ("httptools", "asyncio", "protocol"),
    ("httptools", "uvloop", "asgi"),
    ("httptools", "uvloop", "protocol"),
]
ASGI_SHED = "httptools + uvloop, ASGI shed"
PLAN_BODY = json.dumps(DEMO_PLAN).encode()
TICK = os.sysconf("SC_CLK_TCK")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _pythonpath() -> str:
    """bench/ (the held job table) and the repository first on the workers' import path."""
    return os.pathsep.join([str(BENCH), str(ROOT), os.environ.get("PYTHONPATH", "")])


def cpu_seconds(pid: int) -> float:
    """utime + stime of process ``pid`` (all its threads), seconds."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


class HeldServer:
    """``grasp-planner serve`` with one planning worker, no queue, and that worker held by a
    plan until :meth:`stop` (so every further plan is shed)."""

    def __init__(
        self, parser: str, loop: str, shed: str = "protocol", tree: Path | None = None
    ) -> None:
        self.name = f"{parser} + {loop}" + (", ASGI shed" if shed == "asgi" else "")
        if tree is not None:  # the service of another checkout (--baseline)
            self.name += f", {tree.name}"
        root = tree or ROOT
        self.port = _free_port()
        self.hold = Path(tempfile.mkdtemp(prefix="grasp-bench-")) / "hold"  # made after warm-up
        env = {
            **os.environ,
            "GRASP_HOST": "127.0.0.1",
            "GRASP_PORT": str(self.port),
            "GRASP_HTTP_PARSER": parser,
            "GRASP_EVENT_LOOP": loop,
            "GRASP_POOL_SIZE": "1",
            "GRASP_QUEUE_SIZE": "0",
            "GRASP_DEADLINE_S": "3600",
            "GRASP_TRUSTED_PROXIES": "127.0.0.1",
            "GRASP_STORE_DIR": "",
            "GRASP_JOB_TABLE": "_held_jobs:JOBS",
            "PYTHONPATH": os.pathsep.join(
                [str(BENCH), str(root), os.environ.get("PYTHONPATH", "")]
            ),
            HOLD_ENV: str(self.hold),
        }
        suffix = f"-{tree.name}" if tree is not None else ""
        self.log = open(BENCH / f".protocols-{parser}-{loop}-{shed}{suffix}.log", "w")
        cmd = [sys.executable, "-m", "service.cli", "serve"]
        if shed == "asgi":
            env["GRASP_BENCH_ASGI_SHED"] = "1"
            cmd = [sys.executable, str(BENCH / "_serve.py"), "serve"]
        self.proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=self.log, stderr=self.log)
        self._wait("/readyz", lambda status, _: status == 200)
        self.hold.touch()
        self.holder = threading.Thread(target=self._post_plan, daemon=True)
        self.holder.start()
        self._wait("/metrics", lambda _, text: "grasp_pool_busy 1.0" in text)

    def _get(self, path: str) -> tuple[int, str]:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{self.port}{path}", timeout=30) as r:
                return r.status, r.read().decode()
        except urllib.error.HTTPError as exc:
            return exc.code, ""

    def _wait(self, path: str, done: Any) -> None:
        end = time.monotonic() + 120
        while time.monotonic() < end:
            try:
                if done(*self._get(path)):
                    return
            except OSError:
                pass
            time.sleep(0.1)
        self.stop()
        raise RuntimeError(f"{self.name}: {path} not as expected; see {self.log.name}")

    def _post_plan(self) -> None:
        url = f"http://127.0.0.1:{self.port}/v1/plan"
        request = urllib.request.Request(url, PLAN_BODY, {"content-type": "application/json"})
        try:
            urllib.request.urlopen(request, timeout=3600).read()
        except OSError:
            pass  # the server stopped first

    def stop(self) -> None:
        self.hold.unlink(missing_ok=True)
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()


def _request(kind: str, k: int) -> bytes:
    head = f"Host: 127.0.0.1\r\nX-Forwarded-For: 10.1.{k // 250}.{k % 250 + 1}\r\n"
    if kind == "healthz":
        return f"GET /healthz HTTP/1.1\r\n{head}\r\n".encode()
    return (
        f"POST /v1/plan HTTP/1.1\r\n{head}Content-Type: application/json\r\n"
        f"Content-Length: {len(PLAN_BODY)}\r\n\r\n"
    ).encode() + PLAN_BODY


async def _connection(
    port: int, kind: str, k: int, todo: list[int], out: dict[str, Any], expected: int
) -> None:
    """One keep-alive client: requests while ``todo`` has some left (raw HTTP/1.1; a closed
    connection is opened again)."""
    message = _request(kind, k)
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    while todo[0] > 0:
        todo[0] -= 1
        t = time.perf_counter()
        writer.write(message)
        head = await reader.readuntil(b"\r\n\r\n")
        status = int(head.split(b" ", 2)[1])
        lines = head.lower().split(b"\r\n")
        length = next(int(x.split(b":")[1]) for x in lines if x.startswith(b"content-length:"))
        await reader.readexactly(length)
        out["latencies"].append(time.perf_counter() - t)
        if status != expected:
            out["unexpected"][status] = out["unexpected"].get(status, 0) + 1
        if b"connection: close" in lines:
            writer.close()
            out["reconnects"] += 1
            reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.close()


async def _flood(port: int, kind: str, requests: int, connections: int) -> dict[str, Any]:
    out: dict[str, Any] = {"latencies": [], "unexpected": {}, "reconnects": 0}
    todo = [requests]
    expected = 200 if kind == "healthz" else 503
    await asyncio.gather(
        *(_connection(port, kind, k, todo, out, expected) for k in range(connections))
    )
    return out


def _client_main(port: int, kind: str, requests: int, connections: int) -> int:
    """The flood, in a process of its own (its CPU is not the server's)."""
    out = asyncio.run(_flood(port, kind, requests, connections))
    print(json.dumps(out))
    return 0


def measure(server: HeldServer, kind: str, requests: int, connections: int) -> dict[str, Any]:
    """One flood: the server's CPU ms per request, the client's latencies."""
    cmd = [sys.executable, __file__, "--client", str(server.port), kind, str(requests)]
    cmd += [str(connections)]
    before = cpu_seconds(server.proc.pid)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    cpu = cpu_seconds(server.proc.pid) - before
    out = json.loads(done.stdout)
    lat = sorted(out["latencies"])
    return {
        "cpu_ms": 1000 * cpu / requests,
        "p50_ms": 1000 * lat[len(lat) // 2],
        "p99_ms": 1000 * lat[int(0.99 * (len(lat) - 1))],
        "per_s": requests / wall,
        "unexpected": out["unexpected"],
        "reconnects": out["reconnects"],
    }


def in_process(requests: int) -> dict[str, float]:
    """CPU ms per request of the ASGI app alone (no server): a shed plan and a health check,
    with the pool saturated (its check replaced by a constant) and no sockets."""
    from service.http.app import create_app
    from service.settings import Settings

    settings = Settings(pool_size=1, preload_demo=False, trusted_proxies="127.0.0.1")
    app = create_app(settings)
    app.state.pool.__class__ = type(
        "Saturated", (type(app.state.pool),), {"saturated": property(lambda self: True)}
    )
    out = {}
    for kind, method, path, body in (
        ("shed 503", "POST", "/v1/plan", PLAN_BODY),
        ("healthz", "GET", "/healthz", b""),
    ):
        scope = {
            "type": "http",
            "asgi": {"version": "3.0", "spec_version": "2.3"},
            "http_version": "1.1",
            "method": method,
            "scheme": "http",
            "path": path,
            "raw_path": path.encode(),
            "root_path": "",
            "query_string": b"",
            "server": ("127.0.0.1", 8000),
            "client": ("127.0.0.1", 50000),
            "headers": [
                (b"host", b"127.0.0.1"),
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
            ],
        }
        out[kind] = asyncio.run(_app_loop(app, scope, body, requests))
    return out


async def _app_loop(app: Any, scope: dict[str, Any], body: bytes, requests: int) -> float:
    statuses: list[int] = []

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": body, "more_body": False}

    async def send(message: dict[str, Any]) -> None:
        if message["type"] == "http.response.start":
            statuses.append(message["status"])

    for _ in range(50):  # warm-up
        await app({**scope, "state": {}}, receive, send)
    t0 = time.process_time()
    for _ in range(requests):
        await app({**scope, "state": {}}, receive, send)
    cpu = time.process_time() - t0
    assert set(statuses) <= {200, 503}, statuses
    return 1000 * cpu / requests


class _NullTransport(asyncio.Transport):
    """A connection that takes every answer and drops it (:func:`in_protocol`)."""

    def write(self, data: Any) -> None:
        pass

    def is_closing(self) -> bool:
        return False

    def close(self) -> None:
        pass

    def get_extra_info(self, name: str, default: Any = None) -> Any:
        return {"peername": ("127.0.0.1", 50000), "sockname": ("127.0.0.1", 8000)}.get(
            name, default
        )

    def pause_reading(self) -> None:
        pass

    def resume_reading(self) -> None:
        pass


def in_protocol(requests: int, rounds: int) -> dict[str, float]:
    """CPU ms per shed plan of the httptools protocol and the app together, no sockets: the
    request's bytes fed to the protocol on one keep-alive connection, each answer awaited
    (its ASGI task run by the loop, if it has one). ``protocol``: the service's, the 503
    written by the protocol; ``ASGI shed``: uvicorn's task for every request, the 503 from the
    app's outermost layer (as before session 15). Median of ``rounds``, the two alternating."""
    from uvicorn.config import Config
    from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol
    from uvicorn.server import ServerState

    from service.http.app import create_app
    from service.http.protocols_httptools import TimedHttpToolsProtocol
    from service.settings import Settings

    app = create_app(Settings(pool_size=1, preload_demo=False, trusted_proxies="127.0.0.1"))
    app.state.pool.__class__ = type(
        "Saturated", (type(app.state.pool),), {"saturated": property(lambda self: True)}
    )
    asgi = type("AsgiShed", (TimedHttpToolsProtocol,), {})
    asgi._start_asgi_task = HttpToolsProtocol._start_asgi_task  # type: ignore[method-assign]
    request = _request("shed 503", 0)

    async def flood(cls: type[TimedHttpToolsProtocol]) -> float:
        config = Config(app=app, http="httptools", lifespan="off", log_level="warning")
        config.forwarded_allow_ips = "127.0.0.1"
        state = ServerState()
        p = cls(config=config, server_state=state, app_state={})
        p.header_timeout_s = 3600.0
        p.connection_made(_NullTransport())
        t0 = 0.0
        for i in range(requests + 50):  # 50 of warm-up
            if i == 50:
                t0 = time.process_time()
            p.data_received(request)
            while state.tasks:
                await asyncio.sleep(0)
        cpu = time.process_time() - t0
        p.connection_lost(None)
        return 1000 * cpu / requests

    out: dict[str, list[float]] = {"protocol": [], "ASGI shed": []}
    for _ in range(rounds):
        out["ASGI shed"].append(asyncio.run(flood(asgi)))
        out["protocol"].append(asyncio.run(flood(TimedHttpToolsProtocol)))
    return {name: statistics.median(v) for name, v in out.items()}


Results = dict[str, dict[str, list[dict[str, Any]]]]


def _print_table(results: Results, app: dict[str, float]) -> None:
    print(
        "| server | request | CPU ms / request (median) | x of h11 + asyncio | client p50 ms |"
        " client p99 ms | requests/s | unexpected | reconnects |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    base = {kind: _median(results["h11 + asyncio"][kind], "cpu_ms") for kind in KINDS}
    for name, kinds in results.items():
        for kind in KINDS:
            runs = kinds[kind]
            cpu = _median(runs, "cpu_ms")
            unexpected: dict[str, int] = {}
            for r in runs:
                for status, n in r["unexpected"].items():
                    unexpected[status] = unexpected.get(status, 0) + n
            print(
                f"| {name} | {kind} | {cpu:.3f} | {cpu / base[kind]:.2f} |"
                f" {_median(runs, 'p50_ms'):.1f} | {_median(runs, 'p99_ms'):.1f} |"
                f" {_median(runs, 'per_s'):.0f} | {unexpected or 0} |"
                f" {sum(r['reconnects'] for r in runs)} |"
            )
    for kind, ms in app.items():
        print(f"| in-process app | {kind} | {ms:.3f} | | | | | | |")


KINDS = ("shed 503", "healthz")


def _median(runs: list[dict[str, Any]], key: str) -> float:
    return float(statistics.median(r[key] for r in runs))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--requests", type=int, default=3000, help="per flood")
    p.add_argument("--connections", type=int, default=32, help="keep-alive client connections")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--json", default=None, help="also write the figures as JSON here")
    p.add_argument(
        "--baseline",
        type=Path,
        default=None,
        help="a checkout of the service (e.g. main's): its httptools + uvloop server beside",
    )
    args = p.parse_args(argv)
    print(f"load average at the start: {os.getloadavg()}", file=sys.stderr)
    servers = [HeldServer(*config) for config in CONFIGS]
    if args.baseline is not None:
        servers.append(HeldServer("httptools", "uvloop", tree=args.baseline.resolve()))
    results: Results = {s.name: {kind: [] for kind in KINDS} for s in servers}
    try:
        for _ in range(args.rounds):
            for kind in KINDS:
                for s in servers:
                    results[s.name][kind].append(measure(s, kind, args.requests, args.connections))
    finally:
        for s in servers:
            s.stop()
    app = in_process(args.requests)
    proto = in_protocol(args.requests, 5)
    print(f"load average at the end: {os.getloadavg()}", file=sys.stderr)
    _print_table(results, app)
    fast = {kind: _median(results["httptools + uvloop"][kind], "cpu_ms") for kind in KINDS}
    slow = {kind: _median(results["h11 + asyncio"][kind], "cpu_ms") for kind in KINDS}
    print(
        f"| in-process protocol + app (asyncio), 503 in the protocol | shed 503 | "
        f"{proto['protocol']:.3f} | | | | | | |\n"
        f"| in-process protocol + app (asyncio), ASGI shed | shed 503 | {proto['ASGI shed']:.3f}"
        " | | | | | | |"
    )
    before = {kind: _median(results[ASGI_SHED][kind], "cpu_ms") for kind in KINDS}
    print(
        "\nhttptools + uvloop, the 503 in the protocol / in the ASGI layer: "
        + ", ".join(f"{kind} {fast[kind] / before[kind]:.2f}x" for kind in KINDS)
    )
    clean = all(not r["unexpected"] for k in results.values() for rs in k.values() for r in rs)
    print_targets(
        [
            ("every flood answered as expected (503 shed, 200 healthz)", clean),
            (
                "shed 503: the protocol's refusal under the ASGI layer's CPU (httptools + uvloop)",
                fast["shed 503"] < before["shed 503"],
            ),
            *(
                (
                    f"{kind}: httptools + uvloop under half the CPU of h11 + asyncio",
                    fast[kind] < slow[kind] / 2,
                )
                for kind in KINDS
            ),
        ]
    )
    if args.json:
        write_json(
            args.json,
            "protocols.py",
            argv or sys.argv[1:],
            {"servers": results, "app": app, "in_protocol": proto},
        )
    return 0 if clean else 1


if __name__ == "__main__":
    if len(sys.argv) == 6 and sys.argv[1] == "--client":
        port, kind, requests, connections = sys.argv[2:]
        sys.exit(_client_main(int(port), kind, int(requests), int(connections)))
    sys.exit(main())
