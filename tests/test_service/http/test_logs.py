"""Log output off the event loop (``service/http/logs.py``): a real server whose stdout and
stderr are a pipe nobody reads keeps answering, and the writer's queue, order, formatting and
drops, checked in this process with handlers the tests control."""

from __future__ import annotations

import fcntl
import http.client
import io
import logging
import os
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import pytest
from live_server import ROOT, free_port, http_status
from pool_jobs import environ
from uvicorn.logging import AccessFormatter

from service.http import logs
from service.http.connections import DropQueryString

#: Linux's fcntl commands for a pipe's capacity (not in Python's fcntl module before 3.10 on
#: every build); the pipe is made small so that a few dozen log lines fill it
F_SETPIPE_SZ, F_GETPIPE_SZ = 1031, 1032


def _get(port: int, path: str, timeout: float) -> int:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        conn.request("GET", path)
        response = conn.getresponse()
        response.read()
        return response.status
    finally:
        conn.close()


def _unread(fd: int) -> int:
    """Bytes waiting in the pipe whose read end is ``fd``."""
    buf = bytearray(4)
    fcntl.ioctl(fd, termios.FIONREAD, buf)
    return int.from_bytes(buf, sys.byteorder)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux pipe sizes")
@pytest.mark.parametrize("args", [[], ["--workers", "2"]], ids=["one-process", "workers"])
def test_a_stuck_log_pipe_does_not_stop_the_server(args: list[str], tmp_path: Path) -> None:
    """stdout and stderr are one 4 KiB pipe: drained until the server is ready, then never
        read. Health checks go on until the pipe is full and stays full (the server's log output
        is stuck), then 200 more: every one is answered (without the writer thread, the check
        whose access line did not fit waited forever: a TimeoutError here). Then the pipe is read
        again, and the server stops cleanly and wrote the access lines of the checks. With
    ``--workers 2`` each of uvicorn's processes has its own writer."""
    read_end, write_end = os.pipe()
    fcntl.fcntl(write_end, F_SETPIPE_SZ, 4096)
    capacity = fcntl.fcntl(write_end, F_GETPIPE_SZ)
    port = free_port()
    env = {
        **environ(),
        "GRASP_PRELOAD_DEMO": "false",
        "GRASP_STORE_DIR": str(tmp_path / "meshes"),
        "GRASP_POOL_SIZE": "1",
    }
    env.pop("GRASP_ALLOWED_HOSTS", None)
    cmd = [
        sys.executable,
        "-m",
        "service.cli",
        "serve",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        *args,
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=write_end, stderr=write_end)
    os.close(write_end)
    os.set_blocking(read_end, False)
    out = bytearray()

    def drain() -> None:
        while True:
            try:
                chunk = os.read(read_end, 1 << 16)
            except BlockingIOError:
                return
            if not chunk:
                return
            out.extend(chunk)

    try:
        deadline = time.monotonic() + 120
        while http_status(f"http://127.0.0.1:{port}/readyz", timeout=1.0) != 200:
            assert proc.poll() is None, bytes(out).decode(errors="replace")
            assert time.monotonic() < deadline, "the server was not ready in 120 s"
            drain()
            time.sleep(0.1)
        drain()
        checks, still = 0, 0
        # until the pipe is full (no access line fits any more) and its fill level has not
        # moved in 20 answered checks (a level that stands still short of full is only the
        # writer thread lagging behind on a loaded machine: it does not count)
        while still < 20:
            before = _unread(read_end)
            assert _get(port, "/healthz", timeout=60) == 200
            checks += 1
            now = _unread(read_end)
            still = still + 1 if now == before and now > capacity - 512 else 0
            assert checks < 2000, f"the pipe never filled ({now} of {capacity})"
        for _ in range(200):
            assert _get(port, "/healthz", timeout=60) == 200
        drain()
    finally:
        proc.terminate()
        code = None
        end = time.monotonic() + 60
        while code is None and time.monotonic() < end:
            drain()
            code = proc.poll()
            time.sleep(0.05)
        if code is None:
            proc.kill()
        drain()
        os.close(read_end)
    assert code == 0
    assert bytes(out).count(b'"GET /healthz HTTP/1.1" 200') >= checks


class _Gate(logging.Handler):
    """Writes formatted records to ``lines``; its first emit waits until ``go`` is set."""

    def __init__(self) -> None:
        super().__init__()
        self.lines: list[str] = []
        self.entered = threading.Event()
        self.go = threading.Event()

    def emit(self, record: logging.LogRecord) -> None:
        self.entered.set()
        assert self.go.wait(60)
        self.lines.append(self.format(record))


def _logger(name: str, handler: logging.Handler) -> logging.Logger:
    lg = logging.getLogger(name)
    lg.handlers = [handler]
    lg.propagate = False
    lg.setLevel(logging.INFO)
    return lg


def test_records_reach_their_handlers_in_order_and_the_loggers_get_theirs_back() -> None:
    stream = io.StringIO()
    target = logging.StreamHandler(stream)
    target.setFormatter(logging.Formatter("%(levelname)s %(message)s"))
    lg = _logger("grasp.test.logs.order", target)
    writer = logs.offload(["grasp.test.logs.order"])
    assert [type(h) for h in lg.handlers] == [logs._Handoff]
    again = logs.offload(["grasp.test.logs.order"])
    assert again._moved == []  # not wrapped twice
    again.close()
    for i in range(50):
        lg.info("line %d", i)
    lg.debug("below the logger's level")
    writer.close()
    assert lg.handlers == [target]
    assert stream.getvalue().splitlines() == [f"INFO line {i}" for i in range(50)]
    assert writer.dropped == 0


def test_a_handlers_level_still_applies() -> None:
    stream = io.StringIO()
    target = logging.StreamHandler(stream)
    target.setLevel(logging.WARNING)
    lg = _logger("grasp.test.logs.level", target)
    writer = logs.offload(["grasp.test.logs.level"])
    lg.info("not for this handler")
    lg.warning("for it")
    writer.close()
    assert stream.getvalue() == "for it\n"


def test_uvicorns_access_lines_are_formatted_by_the_writer() -> None:
    """The access formatter reads the record's five arguments and the query-string filter
    rewrites them; both run in the writer's thread on the record as it was logged."""
    stream = io.StringIO()
    target = logging.StreamHandler(stream)
    target.setFormatter(AccessFormatter('%(client_addr)s "%(request_line)s" %(status_code)s'))
    target.addFilter(DropQueryString())
    lg = _logger("grasp.test.logs.access", target)
    writer = logs.offload(["grasp.test.logs.access"])
    lg.info(
        '%s - "%s %s HTTP/%s" %d', "10.0.0.1:5", "GET", "/v1/meshes/demo?access_token=x", "1.1", 200
    )
    writer.close()
    assert stream.getvalue() == '10.0.0.1:5 "GET /v1/meshes/demo?... HTTP/1.1" 200 OK\n'


def test_a_stuck_handler_drops_and_counts_never_blocks_and_says_so() -> None:
    """The handler's first write waits at a gate the test holds; capacity 2: two records wait,
    the next three are dropped (each logging call returns at once), and once the gate opens
    the writer writes the waiting ones and one warning with the count."""
    gate = _Gate()
    gate.setFormatter(logging.Formatter("%(levelname)s %(message)s"))
    lg = _logger("grasp.test.logs.stuck", gate)
    writer = logs.offload(["grasp.test.logs.stuck"], capacity=2)
    lg.info("first")  # taken by the writer, which waits in emit
    assert gate.entered.wait(60)
    done = threading.Event()

    def flood() -> None:
        for i in range(5):
            lg.info("queued %d", i)
        done.set()

    threading.Thread(target=flood, daemon=True).start()
    assert done.wait(60), "a logging call blocked on the stuck handler"
    assert writer.dropped == 3
    gate.go.set()
    writer.close()
    assert gate.lines == [
        "INFO first",
        "INFO queued 0",
        "INFO queued 1",
        "WARNING 3 log records dropped: the log output did not keep up (2 records waited)",
    ]


def test_capacity_must_be_positive() -> None:
    with pytest.raises(ValueError, match="capacity: expected a positive number of records; got 0"):
        logs.LogWriter(0)
