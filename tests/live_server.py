"""A real ``grasp-planner serve`` (uvicorn) on a free loopback port, for the HTTP-level tests.

A plain helper module (not a conftest): ``tests/test_service/http/test_server.py`` and
``tests/test_service/http/test_schema.py`` import it. :func:`shared_server` hands every caller
of one pytest session the same server (it is started on first use and stopped when the last
user releases it); :func:`start_server` starts a private one (for tests that stop it, e.g. the
SIGTERM drain test). Both run the test job table
(``tests/pool_jobs.py``: the service's jobs, and plans that wait at a gate the test closes), so
a test can keep a plan running for as long as it needs.
"""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pool_jobs import environ

#: the repository root (``python -m service.cli`` runs from here)
ROOT = Path(__file__).resolve().parents[1]
READY_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 30.0


def free_port() -> int:
    """A TCP port that was free on 127.0.0.1 a moment ago (bind to port 0, read, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def http_status(url: str, timeout: float = 2.0) -> int | None:
    """The status code of ``GET url``, or None when the connection fails (refused, reset)."""
    try:
        with urllib.request.urlopen(url, timeout=timeout) as response:
            return int(response.status)
    except urllib.error.HTTPError as exc:
        return int(exc.code)
    except (urllib.error.URLError, ConnectionError, TimeoutError, OSError):
        return None


@dataclass
class LiveServer:
    """A running ``python -m service.cli serve`` process."""

    proc: subprocess.Popen[bytes]
    port: int
    log_dir: Path
    _files: list[object] = field(default_factory=list, repr=False)

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def stdout_path(self) -> Path:
        return self.log_dir / "stdout.log"

    @property
    def stderr_path(self) -> Path:
        return self.log_dir / "stderr.log"

    def stderr(self, tail: int = 8000) -> str:
        """The last ``tail`` characters of the server's stderr (uvicorn and app logs)."""
        try:
            text = self.stderr_path.read_text(errors="replace")
        except OSError:
            return "<no stderr>"
        return text[-tail:]

    def terminate(self) -> None:
        """Send SIGTERM (a graceful drain), if the process still runs."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> int:
        """SIGTERM, wait up to ``timeout`` seconds, SIGKILL if needed; the exit code."""
        self.terminate()
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait(timeout=10)
        for f in self._files:
            with contextlib.suppress(OSError):
                f.close()  # type: ignore[attr-defined]
        return code


def start_server(
    env: Mapping[str, str] | None = None,
    log_dir: Path | None = None,
    ready_timeout: float = READY_TIMEOUT_S,
    args: Sequence[str] = (),
) -> LiveServer:
    """Start ``python -m service.cli serve [args]`` on a free port and wait until ``/readyz`` is
    200.

    ``env`` adds to (or overrides) ``os.environ`` and the test job table's settings
    (:func:`pool_jobs.environ`); ``GRASP_POOL_SIZE`` defaults to 2 and ``GRASP_STORE_DIR``
    (the durable mesh store) to ``meshes`` in ``log_dir``. Output goes
    to ``stdout.log`` and ``stderr.log`` in ``log_dir`` (a fresh temporary directory unless
    given), so a chatty server can never block on a full pipe. On a start-up timeout or an early
    exit the process is stopped and ``RuntimeError`` carries its stderr.
    """
    port = free_port()
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="grasp-server-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    full_env = environ()
    full_env.pop("GRASP_ALLOWED_HOSTS", None)  # conftest's TestClient name: a real default here
    full_env.setdefault("GRASP_POOL_SIZE", "2")
    full_env.setdefault("GRASP_STORE_DIR", str(log_dir / "meshes"))
    full_env["PYTHONUNBUFFERED"] = "1"
    full_env.update(env or {})
    out = (log_dir / "stdout.log").open("wb")
    err = (log_dir / "stderr.log").open("wb")
    cmd = [sys.executable, "-m", "service.cli", "serve", "--host", "127.0.0.1", "--port", str(port)]
    cmd += list(args)
    proc = subprocess.Popen(cmd, cwd=ROOT, env=full_env, stdout=out, stderr=err)
    server = LiveServer(proc=proc, port=port, log_dir=log_dir, _files=[out, err])
    deadline = time.monotonic() + ready_timeout
    while True:
        if proc.poll() is not None:
            server.stop()
            raise RuntimeError(
                f"the server exited with code {proc.returncode} before it was ready; "
                f"stderr:\n{server.stderr()}"
            )
        if http_status(server.base_url + "/readyz", timeout=1.0) == 200:
            return server
        if time.monotonic() > deadline:
            server.stop()
            raise RuntimeError(
                f"the server was not ready within {ready_timeout:g} s; stderr:\n{server.stderr()}"
            )
        time.sleep(0.1)


_lock = threading.Lock()
_shared: LiveServer | None = None
_users = 0


@contextlib.contextmanager
def shared_server(log_dir: Path | None = None) -> Iterator[LiveServer]:
    """The session's shared server (started on first use, stopped with its last user).

    Use it from a session-scoped fixture in each test module: the fixtures of several modules
    then share one process, which is stopped at the end of the session. ``log_dir`` is used
    when this call starts the server.
    """
    global _shared, _users
    with _lock:
        if _shared is None or _shared.proc.poll() is not None:
            _shared = start_server(log_dir=log_dir)
        _users += 1
        server = _shared
    try:
        yield server
    finally:
        with _lock:
            _users -= 1
            if _users == 0 and _shared is not None:
                _shared.stop()
                _shared = None
