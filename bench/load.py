"""Load test of the REST service against a real uvicorn on 127.0.0.1.

Starts ``grasp-planner serve`` on a free port (settings from the environment, defaults
otherwise), then for each concurrency level sends a fixed number of demo plan requests
(torus1225, exact, finger collisions and a table, top 20), with one upload of a distinct mesh
per 20 plans, from that many client threads (keep-alive connections). A separate process asks
``/healthz`` every 50 ms throughout (its own process, so that the time it measures is the
service's, not a wait for its interpreter's lock behind the client threads: in the same process
as the 64 threads of the overload level, a health check's time included theirs). Finally an
overload level (concurrency 64 by default) checks that the service sheds with 503 quickly
instead of queueing without bound; beside it the overload probe (its own process, like the
watcher, at the server's priority) sends the demo plan every 25 ms on a new connection, and
the 503 target is on its 503s: the flood's 64 threads run at ``--client-nice`` in one
interpreter beside the planning workers, so their own times include their wait for a core and
for their interpreter's lock (both columns are printed).

Each client thread is its own client for the per-client cap (``GRASP_CLIENT_CONCURRENCY``): it
sends its own ``X-Forwarded-For`` address, which uvicorn believes because the server is started
with ``GRASP_TRUSTED_PROXIES=127.0.0.1`` (the benchmark plays a reverse proxy on loopback).

Prints per level: requests, throughput, p50/p95/p99 latency of the plans, errors (non-2xx), 5xx,
503s and their p99, the health-check p99 and max, and the server's RSS (main process plus
workers) before and after. Then PASS/FAIL against the targets: zero errors and zero 5xx at
every level; p99 under 200 ms at concurrency 4; RSS growth under 10% over the run (at least
2,000 requests); at overload, 503s answered quickly (the probe's p99 under 100 ms) and every
health check under 100 ms.

Then the fair-sharing scenario: a polite client (one request at a time) plans alone, then
again while a flooding client keeps 16 requests going from another process and sends each
refused one again at once (it ignores ``Retry-After``), in turns (``--rounds``). Three servers
side by side: open and without a cap, where both clients come from one address and so are one
client to the pool (first come, first served: the service before fair sharing); with two
tokens (``GRASP_API_TOKENS``) and no cap (``GRASP_CLIENT_CONCURRENCY=0``: the pool's fair
sharing alone); with two tokens and the default cap of 4. Targets for the last: the polite
client's p99 within 2x of its p99 alone, and not one 503 (nor any other error) for it.

Diagnostics (``bench/_serve.py`` runs the server): ``--trace`` notes, inside the server, when
each of the probe's requests was accepted, read, parsed, given an ASGI task and answered, and
prints for each of its 503s where its time went beside the probe's own marks (connected, sent,
answer read; one clock, ``time.monotonic``); ``--asgi-shed`` answers the overload's 503s in
the ASGI layer instead of the HTTP protocol (the service before session 15), for comparison.

Run: ``python bench/load.py [--requests 700] [--levels 1,4,16] [--overload 64]
[--polite-requests 300] [--only levels|fairness] [--trace] [--asgi-shed]`` (bounded: each
level stops after its request count or ``--max-seconds``).
"""

from __future__ import annotations

import argparse
import gc
import http.client
import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _targets import print_targets, write_json  # noqa: E402  (bench/ is sys.path[0])

from planner.geometry.objects import box602  # noqa: E402
from service.models import PlanRequest  # noqa: E402

PLAN = {**PlanRequest.model_config["json_schema_extra"]["examples"][0], "top_k": 20}  # type: ignore[index]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rss_bytes(pid: int) -> int:
    """RSS of ``pid`` and all its descendants (Linux /proc)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1]) * 1024
        except OSError:
            pass
        todo.extend(children.get(p, []))
    return total


@dataclass
class Level:
    name: str
    concurrency: int
    latencies: list[float] = field(default_factory=list)
    shed: list[float] = field(default_factory=list)
    statuses: dict[int, int] = field(default_factory=dict)
    uploads: int = 0
    seconds: float = 0.0
    rss_before: int = 0
    rss_after: int = 0
    health: list[float] = field(default_factory=list)
    probe_shed: list[float] = field(default_factory=list)
    probe_statuses: dict[int, int] = field(default_factory=dict)
    #: the probe's 503s: probe number -> {event: time.monotonic()} (its side; see --trace)
    probe_marks: dict[str, dict[str, float]] = field(default_factory=dict)


class Server:
    """``grasp-planner serve`` on ``port``; with ``trace`` (a file) or ``asgi_shed``, the
    diagnostic server of ``_serve.py``: it writes its notes of the probe's requests to
    ``trace`` at exit; with ``asgi_shed`` the overload's 503s are the ASGI layer's, as before
    session 15 (not the protocol's)."""

    def __init__(
        self,
        port: int,
        env: dict[str, str] | None = None,
        log: str = "server",
        trace: Path | None = None,
        asgi_shed: bool = False,
    ) -> None:
        env = {
            **os.environ,
            "GRASP_PORT": str(port),
            "GRASP_HOST": "127.0.0.1",
            "GRASP_TRUSTED_PROXIES": "127.0.0.1",  # the clients' X-Forwarded-For (see above)
            **(env or {}),
        }
        command = [sys.executable, "-m", "service.cli", "serve"]
        if trace is not None:
            env["GRASP_TRACE_OUT"] = str(trace)
        if asgi_shed:
            env["GRASP_BENCH_ASGI_SHED"] = "1"
        if trace is not None or asgi_shed:
            command = [sys.executable, str(ROOT / "bench" / "_serve.py"), "serve"]
        # uploads go to a durable store, as with `serve`'s default, but not the user's own
        env.setdefault("GRASP_STORE_DIR", tempfile.mkdtemp(prefix="grasp-load-store-"))
        self.port = port
        self.log = open(ROOT / "bench" / f".load-{log}.log", "w")
        self.proc = subprocess.Popen(
            command,
            cwd=ROOT,
            env=env,
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        end = time.monotonic() + 90
        while time.monotonic() < end:
            try:
                if self.get("/readyz")[0] == 200:
                    return
            except OSError:
                pass
            time.sleep(0.2)
        self.stop()
        raise RuntimeError("the server did not become ready; see bench/.load-server.log")

    def connection(self) -> http.client.HTTPConnection:
        return http.client.HTTPConnection("127.0.0.1", self.port, timeout=120)

    def get(self, path: str) -> tuple[int, bytes]:
        c = self.connection()
        try:
            c.request("GET", path)
            r = c.getresponse()
            return r.status, r.read()
        finally:
            c.close()

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()


def _mesh(i: int) -> bytes:
    return bytes(box602(0.05 + 1e-4 * i).export(file_type="stl"))


def _lower_priority(niceness: int) -> None:
    """This thread's niceness raised by ``niceness`` (Linux schedules threads, and takes a
    thread id here; elsewhere nothing happens)."""
    if niceness and sys.platform.startswith("linux"):
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + niceness)


def run_level(
    server: Server,
    level: Level,
    requests: int,
    max_seconds: float,
    seq: list[int],
    niceness: int = 0,
) -> None:
    """``level.concurrency`` client threads send ``requests`` requests; with ``niceness``
    each thread runs that much nicer than the server (see ``--client-nice``)."""
    body = json.dumps(PLAN).encode()
    counter = iter(range(requests))
    lock = threading.Lock()
    stop_at = time.monotonic() + max_seconds

    def client(k: int) -> None:
        _lower_priority(niceness)
        conn = server.connection()
        address = {"x-forwarded-for": f"10.0.{k // 250}.{k % 250 + 1}"}  # one client per thread
        while time.monotonic() < stop_at:
            with lock:
                i = next(counter, None)
            if i is None:
                break
            upload = i % 20 == 19
            t = time.perf_counter()
            try:
                if upload:
                    with lock:
                        seq[0] += 1
                        n = seq[0]
                    conn.request(
                        "POST", "/v1/meshes", _mesh(n), {"content-type": "model/stl", **address}
                    )
                else:
                    conn.request(
                        "POST", "/v1/plan", body, {"content-type": "application/json", **address}
                    )
                r = conn.getresponse()
                r.read()
                status = r.status
            except (OSError, http.client.HTTPException):
                status = 599
                conn.close()
                conn = server.connection()
            dt = time.perf_counter() - t
            with lock:
                level.statuses[status] = level.statuses.get(status, 0) + 1
                if upload:
                    level.uploads += 1
                elif status == 200:
                    level.latencies.append(dt)
                elif status == 503:
                    level.shed.append(dt)
        conn.close()

    level.rss_before = _rss_bytes(server.proc.pid)
    t0 = time.perf_counter()
    threads = [threading.Thread(target=client, args=(k,)) for k in range(level.concurrency)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    level.seconds = time.perf_counter() - t0
    level.rss_after = _rss_bytes(server.proc.pid)


def _pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    return float(np.percentile(np.asarray(values) * 1e3, q))


def _ms(x: float) -> float | None:
    """A time in ms for JSON: None for "not measured" (NaN), rounded to 0.1 ms."""
    return None if x != x else round(x, 1)


def _level_doc(lv: Level) -> dict[str, Any]:
    """One level's row as JSON, with its plans' latencies (ms, sorted) for the curves."""
    return {
        "level": lv.name,
        "concurrency": lv.concurrency,
        "requests": sum(lv.statuses.values()),
        "plans_per_s": len(lv.latencies) / lv.seconds,
        "p50_ms": _ms(_pct(lv.latencies, 50)),
        "p95_ms": _ms(_pct(lv.latencies, 95)),
        "p99_ms": _ms(_pct(lv.latencies, 99)),
        "statuses": {str(k): v for k, v in sorted(lv.statuses.items())},
        "shed_p99_ms": _ms(_pct(lv.shed, 99)),
        "probe_shed_p99_ms": _ms(_pct(lv.probe_shed, 99)),
        "probe_statuses": {str(k): v for k, v in sorted(lv.probe_statuses.items())},
        "health_p99_ms": _ms(_pct(lv.health, 99)),
        "health_max_ms": _ms(max(lv.health, default=0) * 1e3),
        "rss_before_mb": lv.rss_before / 2**20,
        "rss_after_mb": lv.rss_after / 2**20,
        "latencies_ms": sorted(round(x * 1e3, 1) for x in lv.latencies),
    }


def run_levels(
    args: argparse.Namespace, doc: dict[str, Any] | None = None
) -> list[tuple[str, bool]]:
    """The concurrency levels and the overload level (one client per thread); the checks;
    with ``doc``, the table goes into ``doc["levels"]`` too."""

    trace = Path(tempfile.mkdtemp(prefix="grasp-load-trace-")) / "notes.json"
    server = Server(_free_port(), trace=trace if args.trace else None, asgi_shed=args.asgi_shed)
    levels = [Level(f"c={c}", c) for c in (int(x) for x in args.levels.split(","))]
    if args.overload:
        levels.append(Level(f"overload c={args.overload}", args.overload))
    seq = [0]
    windows: list[tuple[float, float]] = []  # each level's (start, end), time.monotonic()
    watcher: subprocess.Popen[str] | None = None
    try:
        # warm-up: every worker has the demo mesh and its BVH
        for _ in range(6):
            run_level(server, Level("warm-up", 2), 2, 60, seq)
        rss_start = _rss_bytes(server.proc.pid)
        watcher = subprocess.Popen(
            [sys.executable, __file__, "--watch", str(server.port)],
            stdout=subprocess.PIPE,
            text=True,
        )
        time.sleep(1.0)  # the watcher's interpreter has started
        for level in levels:
            n = args.overload_requests if level.name.startswith("overload") else args.requests
            start = [time.monotonic()]

            def go(level: Level = level, n: int = n, start: list[float] = start) -> None:
                start[0] = time.monotonic()  # (after the probe's start: see _probed)
                run_level(server, level, n, args.max_seconds, seq, args.client_nice)

            if level.name.startswith("overload"):
                _probed(server, level, go)
            else:
                go()
            windows.append((start[0], time.monotonic()))
        rss_end = _rss_bytes(server.proc.pid)
    finally:
        checks_seen: list[list[float]] = []
        if watcher is not None:
            watcher.send_signal(signal.SIGTERM)
            out, _ = watcher.communicate(timeout=60)
            checks_seen = json.loads(out.strip().splitlines()[-1])
        server.stop()
    # (start, seconds, status) of every check; a level's are those that started in it
    health = [seconds for _, seconds, _ in checks_seen]
    health_errors = [sum(1 for *_, status in checks_seen if status != 200)]
    for level, (start, end) in zip(levels, windows, strict=True):
        level.health = [sec for t, sec, _ in checks_seen if start <= t < end]

    print(
        f"\nbench/load.py: demo plan (torus1225, exact, finger + table, top 20), one distinct mesh "
        f"upload per 20 requests, server: grasp-planner serve (GRASP_POOL_SIZE="
        f"{os.environ.get('GRASP_POOL_SIZE', '2')}, GRASP_QUEUE_SIZE="
        f"{os.environ.get('GRASP_QUEUE_SIZE', '16')}), {os.cpu_count()} cores, load average "
        f"{os.getloadavg()[0]:.1f} at the end\n"
    )
    print(
        "| level | requests | plans/s | p50 ms | p95 ms | p99 ms | errors | 5xx | 503 | 503 p99 ms "
        "| probe 503s | probe 503 p99 ms | health p99 ms | health max ms | RSS before MB "
        "| RSS after MB |"
    )
    print("|" + "---|" * 16)
    total = 0
    for lv in levels:
        n = sum(lv.statuses.values())
        total += n
        errors = sum(v for k, v in lv.statuses.items() if not 200 <= k < 300)
        five = sum(v for k, v in lv.statuses.items() if k >= 500)
        print(
            f"| {lv.name} | {n} | {len(lv.latencies) / lv.seconds:.1f} "
            f"| {_pct(lv.latencies, 50):.0f} | {_pct(lv.latencies, 95):.0f} "
            f"| {_pct(lv.latencies, 99):.0f} | {errors} | {five} | "
            f"{lv.statuses.get(503, 0)} | {_pct(lv.shed, 99):.0f} | {len(lv.probe_shed)} | "
            f"{_pct(lv.probe_shed, 99):.0f} | {_pct(lv.health, 99):.0f} | "
            f"{max(lv.health, default=0) * 1e3:.0f} | {lv.rss_before / 2**20:.0f} | "
            f"{lv.rss_after / 2**20:.0f} |"
        )
    growth = (rss_end - rss_start) / rss_start
    if doc is not None:
        doc["levels"] = [_level_doc(lv) for lv in levels]
        doc["pool_size"] = int(os.environ.get("GRASP_POOL_SIZE", "2"))
    print(
        f"\nRSS (server + workers) {rss_start / 2**20:.0f} MB -> {rss_end / 2**20:.0f} MB over "
        f"{total} requests ({growth:+.1%}); health checks: {len(health)}, failed {health_errors[0]}"
    )
    if args.trace:
        for lv in levels:
            if lv.probe_marks:
                _print_split(lv, json.loads(trace.read_text()))
    normal = [lv for lv in levels if not lv.name.startswith("overload")]
    checks = []
    for lv in normal:
        bad = sum(v for k, v in lv.statuses.items() if not 200 <= k < 300)
        checks.append((f"{lv.name}: zero errors and zero 5xx", bad == 0))
    c4 = [lv for lv in normal if lv.concurrency == 4]
    if c4:
        checks.append(("c=4: p99 < 200 ms", _pct(c4[0].latencies, 99) < 200))
    checks.append(
        (f"RSS growth < 10% over {total} requests (>= 2000)", total >= 2000 and growth < 0.10)
    )
    over = [lv for lv in levels if lv.name.startswith("overload")]
    if over:
        lv = over[0]
        others = {k: v for k, v in lv.statuses.items() if k not in (200, 201, 503)}
        checks.append((f"{lv.name}: sheds with 503", lv.statuses.get(503, 0) > 0 and not others))
        probe = _pct(lv.probe_shed, 99)
        checks.append(
            (
                f"{lv.name}: 503 p99 < 100 ms (the probe's {len(lv.probe_shed)} 503s; the flood "
                f"clients' own: {_pct(lv.shed, 99):.0f} ms)",
                probe < 100,
            )
        )
    checks.append(
        ("health checks all 200 and max < 100 ms", health_errors[0] == 0 and max(health) < 0.1)
    )
    return checks


#: the legs of a probe's refusal: (name, from, to), the probe's marks and the server's notes
LEGS = (
    ("connect", "start", "connected"),
    ("to accept", "start", "made"),
    ("accept to read", "made", "data"),
    ("read to headers", "data", "headers"),
    ("headers to task", "headers", "task"),
    ("task to written", "task", "written"),
    ("written to read", "written", "head"),
    ("total", "start", "end"),
)


def _print_split(level: Level, notes: dict[str, dict[str, float]]) -> None:
    """Where each of the probe's 503s spent its time (ms), from the probe's marks and the
    traced server's notes (one clock: time.monotonic), slowest first; medians last."""
    rows = []
    for seq, marks in level.probe_marks.items():
        events = {**marks, **notes.get(seq, {})}
        rows.append(
            [
                (events[b] - events[a]) * 1e3 if a in events and b in events else float("nan")
                for _, a, b in LEGS
            ]
        )
    rows.sort(key=lambda r: -r[-1])
    print(f"\n{level.name}: where the probe's 503s spent their time (ms; --trace)\n")
    print("| " + " | ".join(name for name, *_ in LEGS) + " |")
    print("|" + "---|" * len(LEGS))
    for r in rows:
        print("| " + " | ".join(f"{x:.1f}" for x in r) + " |")
    table = np.asarray(rows)
    medians = [np.median(c[~np.isnan(c)]) if (~np.isnan(c)).any() else np.nan for c in table.T]
    print("| " + " | ".join(f"**{x:.1f}**" for x in medians) + " | (medians)")


def _watch_main(port: int, probe: bool = False) -> int:
    """The health watcher (its own process): ``GET /healthz`` every 50 ms on a new connection
    until SIGTERM; prints ``[start (time.monotonic()), seconds, status]`` of each as JSON.
    With ``probe`` (the overload probe): prints ``ready``, waits for a line on stdin, then sends
    the demo plan (``POST /v1/plan``) every 25 ms instead, each on a new connection, as a
    client on another machine would."""
    # a flag, not a threading.Event: the handler runs in this thread, and Event.set() there
    # deadlocks if the signal lands while stop.wait() holds the Event's (non-reentrant) lock
    stopped = [False]
    signal.signal(signal.SIGTERM, lambda *_: stopped.__setitem__(0, True))
    # no cycle collector here: its full collections (19-38 ms, logged by a gc.callbacks probe
    # in this process as ``checks`` grew) fell inside timed checks; this loop makes no cycles
    gc.disable()
    method, path, body, headers, pause = "GET", "/healthz", None, {}, 0.05
    if probe:
        method, path, body, pause = "POST", "/v1/plan", json.dumps(PLAN).encode(), 0.025
        headers = {"content-type": "application/json", "x-forwarded-for": "10.1.0.1"}
        print("ready", flush=True)
        sys.stdin.readline()
    checks: list[tuple[float, ...]] = []
    while not stopped[0]:
        start, t = time.monotonic(), time.perf_counter()
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
        marks = [start] * 3  # time.monotonic() connected, sent, answer's head read
        try:
            conn.connect()
            marks[0] = time.monotonic()
            numbered = {**headers, "x-probe": str(len(checks))} if probe else headers
            conn.request(method, path, body, numbered)
            marks[1] = time.monotonic()
            r = conn.getresponse()
            marks[2] = time.monotonic()
            r.read()
            status = r.status
        except (OSError, http.client.HTTPException):
            status = 599
        finally:
            conn.close()
        checks.append((start, time.perf_counter() - t, status, *(marks if probe else ())))
        if not stopped[0]:
            time.sleep(pause)
    print(json.dumps(checks), flush=True)
    return 0


def _probed(server: Server, level: Level, run: Any) -> None:
    """``run()`` (the overload level) with the overload probe beside it (its own process, at
    the server's priority: :func:`_watch_main`); its 503s' times go to ``level.probe_shed``,
    its other answers' statuses to ``level.probe_statuses``."""
    prober = subprocess.Popen(
        [sys.executable, __file__, "--probe", str(server.port)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert prober.stdin is not None and prober.stdout is not None
    try:
        assert prober.stdout.readline().strip() == "ready"  # started and imported
        prober.stdin.write("go\n")
        prober.stdin.flush()
        run()
    finally:
        prober.send_signal(signal.SIGTERM)
        out, _ = prober.communicate(timeout=180)
    for seq, (start, seconds, status, *marks) in enumerate(
        json.loads(out.strip().splitlines()[-1])
    ):
        level.probe_statuses[status] = level.probe_statuses.get(status, 0) + 1
        if status == 503:
            level.probe_shed.append(seconds)
            level.probe_marks[str(seq)] = {
                "start": start,
                **dict(zip(("connected", "sent", "head"), marks, strict=True)),
                "end": start + seconds,
            }


# ------------------------------------------------------------------------------ fair sharing


def _flood_main(port: int, token: str, threads: int) -> int:
    """The flooding client (its own process, so that its threads do not share the polite
    client's interpreter): ``threads`` keep-alive connections each send the demo plan in a
    loop, a refused one again at once, until SIGTERM; prints its counts as JSON."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    body = json.dumps(PLAN).encode()
    headers = {"content-type": "application/json"}
    if token:
        headers["authorization"] = f"Bearer {token}"
    statuses: dict[int, int] = {}
    lock = threading.Lock()

    def client() -> None:
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
        while not stop.is_set():
            try:
                conn.request("POST", "/v1/plan", body, headers)
                r = conn.getresponse()
                r.read()
                status = r.status
            except (OSError, http.client.HTTPException):
                status = 599
                conn.close()
                conn = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
            with lock:
                statuses[status] = statuses.get(status, 0) + 1
        conn.close()

    pool = [threading.Thread(target=client) for _ in range(threads)]
    t0 = time.perf_counter()
    for th in pool:
        th.start()
    for th in pool:
        th.join()
    seconds = time.perf_counter() - t0
    print(json.dumps({"statuses": statuses, "seconds": seconds}), flush=True)
    return 0


@dataclass
class Fair:
    name: str
    solo: list[float] = field(default_factory=list)
    solo_statuses: dict[int, int] = field(default_factory=dict)
    shared: list[float] = field(default_factory=list)
    shared_statuses: dict[int, int] = field(default_factory=dict)
    flood: dict[int, int] = field(default_factory=dict)
    flood_seconds: float = 0.0
    #: the machine's 1-minute load average, sampled every phase (other work on it shows here)
    load: list[float] = field(default_factory=list)


def _polite(
    server: Server,
    token: str,
    n: int,
    into: list[float],
    statuses: dict[int, int],
    max_seconds: float = float("inf"),
) -> None:
    """``n`` demo plans one after the other on one keep-alive connection (fewer if
    ``max_seconds`` run out first)."""
    body = json.dumps(PLAN).encode()
    headers = {"content-type": "application/json"}
    if token:
        headers["authorization"] = f"Bearer {token}"
    conn = server.connection()
    stop_at = time.monotonic() + max_seconds
    for _ in range(n):
        if time.monotonic() > stop_at:
            break
        t = time.perf_counter()
        try:
            conn.request("POST", "/v1/plan", body, headers)
            r = conn.getresponse()
            r.read()
            status = r.status
        except (OSError, http.client.HTTPException):
            status = 599
            conn.close()
            conn = server.connection()
        statuses[status] = statuses.get(status, 0) + 1
        if status == 200:
            into.append(time.perf_counter() - t)
    conn.close()


def run_fairness(args: argparse.Namespace) -> list[tuple[str, bool]]:
    """The polite client alone and beside the flooding one, for each server setting."""
    polite_token, flood_token = secrets.token_urlsafe(24), secrets.token_urlsafe(24)
    tokens = f"{polite_token} ro polite, {flood_token} ro flooder"
    setups = [
        # (name, server environment, tokens the clients send)
        (
            "no tokens, no cap: one client to the pool (as before)",
            {"GRASP_CLIENT_CONCURRENCY": "0"},
            ("", ""),
        ),
        (
            "tokens, no cap (GRASP_CLIENT_CONCURRENCY=0)",
            {"GRASP_API_TOKENS": tokens, "GRASP_CLIENT_CONCURRENCY": "0"},
            (polite_token, flood_token),
        ),
        ("tokens, cap 4 (the default)", {"GRASP_API_TOKENS": tokens}, (polite_token, flood_token)),
    ]
    rows = []
    for i, (name, env, (polite, flood)) in enumerate(setups):
        row = Fair(name)
        server = Server(_free_port(), env, log=f"fair-{i}")
        try:
            _polite(server, polite, 10, [], {})  # warm-up
            n = args.polite_requests // args.rounds
            for _ in range(args.rounds):  # alone and beside the flood in turns: the same drift
                _polite(server, polite, n, row.solo, row.solo_statuses)
                row.load.append(os.getloadavg()[0])
                flooder = subprocess.Popen(
                    [
                        sys.executable,
                        __file__,
                        "--flood",
                        str(server.port),
                        flood or "-",
                        str(args.flood_threads),
                    ],
                    stdout=subprocess.PIPE,
                    text=True,
                )
                time.sleep(3.0)  # every flooding thread has its requests going
                _polite(server, polite, n, row.shared, row.shared_statuses, args.phase_seconds)
                row.load.append(os.getloadavg()[0])
                flooder.send_signal(signal.SIGTERM)
                out, _ = flooder.communicate(timeout=180)
                report = json.loads(out.strip().splitlines()[-1])
                for k, v in report["statuses"].items():
                    row.flood[int(k)] = row.flood.get(int(k), 0) + v
                row.flood_seconds += report["seconds"]
        finally:
            server.stop()
        rows.append(row)

    print(
        f"\nbench/load.py fair sharing: the demo plan; a polite client (1 at a time, "
        f"{args.polite_requests} plans each way, in {args.rounds} rounds) alone and beside a "
        "flooding client ("
        f"{args.flood_threads} at a time from another process, refused requests sent again at "
        f"once); GRASP_POOL_SIZE={os.environ.get('GRASP_POOL_SIZE', '2')}, GRASP_QUEUE_SIZE="
        f"{os.environ.get('GRASP_QUEUE_SIZE', '16')}, {os.cpu_count()} cores\n"
    )
    print(
        "| server | polite plans alone | alone p50 ms | alone p99 ms | plans beside the flood "
        "| beside p50 ms | beside p99 ms | p99 ratio | polite errors | polite 503 "
        "| flood plans/s | flood 429 | flood 503 | load avg |"
    )
    print("|" + "---|" * 14)
    checks = []
    for row in rows:
        solo99, shared99 = _pct(row.solo, 99), _pct(row.shared, 99)
        errors = sum(v for k, v in row.shared_statuses.items() if k != 200)
        errors += sum(v for k, v in row.solo_statuses.items() if k != 200)
        five03 = row.shared_statuses.get(503, 0)
        rate = row.flood.get(200, 0) / row.flood_seconds if row.flood_seconds else float("nan")
        print(
            f"| {row.name} | {len(row.solo)} | {_pct(row.solo, 50):.0f} | {solo99:.0f} | "
            f"{len(row.shared)} | {_pct(row.shared, 50):.0f} | {shared99:.0f} | "
            f"{shared99 / solo99:.2f} | {errors} | "
            f"{five03} | {rate:.1f} | {row.flood.get(429, 0)} | {row.flood.get(503, 0)} | "
            f"{min(row.load):.1f}-{max(row.load):.1f} |"
        )
    capped = rows[-1]
    ratio = _pct(capped.shared, 99) / _pct(capped.solo, 99)
    bad = sum(v for k, v in capped.shared_statuses.items() if k != 200)
    checks.append((f"{capped.name}: polite p99 within 2x of alone ({ratio:.2f}x)", ratio <= 2.0))
    checks.append((f"{capped.name}: the polite client never got a 503 nor another error", bad == 0))
    checks.append((f"{capped.name}: the flood was capped (429s)", capped.flood.get(429, 0) > 0))
    return checks


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=700, help="requests per level")
    parser.add_argument("--levels", default="1,4,16")
    parser.add_argument("--overload", type=int, default=64)
    parser.add_argument("--overload-requests", type=int, default=640)
    parser.add_argument("--max-seconds", type=float, default=300.0, help="per level")
    parser.add_argument("--polite-requests", type=int, default=300, help="alone, and beside")
    parser.add_argument("--rounds", type=int, default=3, help="turns of alone and beside")
    parser.add_argument(
        "--phase-seconds", type=float, default=60.0, help="bound of each polite phase beside"
    )
    parser.add_argument("--flood-threads", type=int, default=16)
    parser.add_argument(
        "--client-nice",
        type=int,
        default=10,
        help="niceness the levels' client threads add to their own (0: the server's priority)",
    )
    parser.add_argument(
        "--trace",
        action="store_true",
        help="time the probe's 503s inside the server too (bench/_serve.py) and print "
        "where they spent their time",
    )
    parser.add_argument(
        "--asgi-shed",
        action="store_true",
        help="the overload's 503s from the ASGI layer, not the protocol (bench/_serve.py: the "
        "service before session 15), for comparison",
    )
    parser.add_argument("--only", choices=["levels", "fairness"], default=None)
    parser.add_argument(
        "--json", metavar="PATH", help="also write the levels' table (and latencies) as JSON"
    )
    parser.add_argument(
        "--flood", nargs=3, metavar=("PORT", "TOKEN", "THREADS"), help=argparse.SUPPRESS
    )
    parser.add_argument("--watch", type=int, metavar="PORT", help=argparse.SUPPRESS)
    parser.add_argument("--probe", type=int, metavar="PORT", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.watch:
        return _watch_main(args.watch)
    if args.probe:
        return _watch_main(args.probe, probe=True)
    if args.flood:
        port, token, threads = args.flood
        return _flood_main(int(port), "" if token == "-" else token, int(threads))
    checks: list[tuple[str, bool]] = []
    doc: dict[str, Any] = {}
    if args.only in (None, "levels"):
        checks += run_levels(args, doc)
    if args.only in (None, "fairness"):
        checks += run_fairness(args)
    print_targets(checks)
    if args.json:
        doc["targets"] = [{"target": label, "met": ok} for label, ok in checks]
        write_json(args.json, "load.py", sys.argv[1:] if argv is None else argv, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
