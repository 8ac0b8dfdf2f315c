"""What a batch run leaves: each job's document written whole (:func:`write_atomic`, as the
REST API's bytes: :func:`rest_bytes`), the table of results (``results.parquet``: one row per
job, :func:`row`, :func:`write_table`), the progress line on stderr (:class:`Progress`) and the
:class:`BatchReport` that :func:`service.batch.run_batch` returns.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from service.batch.manifest import Job
from service.batch.worker import Outcome

#: the table of results in the output directory
RESULTS = "results.parquet"
#: the prefix of a file being written (a run removes those a killed run left)
TMP_PREFIX = ".tmp-"


@dataclass(frozen=True)
class BatchReport:
    """What a batch run did.

    ``total`` jobs in the manifest; ``ran`` of them run now, ``skipped`` finished before (their
    result file was there), ``failed`` recorded with a problem (now or before); ``seconds`` of
    wall time and ``jobs_per_s`` for the jobs run now; ``out`` the result directory and
    ``results`` its Parquet file; ``warnings`` what the run says once (defaults that no job
    of the manifest takes, :attr:`service.batch.manifest.Manifest.warnings`).
    """

    out: Path
    results: Path
    engine: str
    workers: int
    total: int
    ran: int
    skipped: int
    failed: int
    seconds: float
    interrupted: bool = False
    warnings: tuple[str, ...] = ()

    @property
    def jobs_per_s(self) -> float:
        return self.ran / self.seconds if self.seconds > 0 else 0.0

    def table(self) -> Any:
        """``results.parquet`` as a ``pyarrow.Table``."""
        import pyarrow.parquet as pq

        return pq.read_table(self.results)

    def summary(self) -> str:
        done = f"{self.ran} run, {self.skipped} done before, {self.failed} failed"
        rate = f"{self.jobs_per_s:.2f} jobs/s" if self.ran else "nothing to run"
        return (
            f"{self.total} jobs: {done}; {self.seconds:.1f} s, {rate} ({self.engine}, "
            f"{self.workers} workers); results in {self.out}/ ({RESULTS})"
        )


def is_problem(doc: Mapping[str, Any]) -> bool:
    """Whether ``doc`` is a problem+json document (a failed job's)."""
    return isinstance(doc.get("type"), str) and isinstance(doc.get("status"), int)


# ------------------------------------------------------------------------------------ files


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary name and a rename: a reader, a crash or
    Ctrl-C sees the old file or the new one, never half of one."""
    tmp = path.with_name(
        f"{TMP_PREFIX}{path.stem}-{os.getpid()}-{secrets.token_hex(4)}{path.suffix}"
    )
    try:
        with tmp.open("wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def rest_bytes(doc: Mapping[str, Any]) -> bytes:
    """JSON bytes as the REST API sends them (Starlette's ``JSONResponse.render``)."""
    return json.dumps(
        doc, ensure_ascii=False, allow_nan=False, indent=None, separators=(",", ":")
    ).encode("utf-8")


class Progress:
    """Jobs done, rate and ETA on ``stream``: a bar redrawn in place on a terminal, a line every
    few seconds otherwise."""

    def __init__(
        self, total: int, skipped: int, stream: IO[str] | None, recorded: int = 0, failed: int = 0
    ) -> None:
        self.total = total
        self.skipped = skipped  # finished by an earlier run
        self.recorded = recorded  # failed before running (bad lines): finished, not timed
        self.done = 0
        self.failed = failed
        self.stream = stream
        self.tty = bool(stream is not None and stream.isatty())
        self.start = time.perf_counter()
        self._last = 0.0

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        self.draw()

    def draw(self, final: bool = False) -> None:
        if self.stream is None:
            return
        now = time.perf_counter()
        if not final and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        finished = self.skipped + self.recorded + self.done
        elapsed = now - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - finished) / rate if rate > 0 else math.inf
        if finished == self.total:
            eta = 0.0
        width = 24
        filled = int(width * finished / max(1, self.total))
        bar = "#" * filled + "." * (width - filled)
        eta_text = "--:--" if not math.isfinite(eta) else _clock(eta)
        line = (
            f"[batch] [{bar}] {finished}/{self.total} jobs"
            f"{f' ({self.skipped} done before)' if self.skipped else ''}, {self.failed} failed, "
            f"{rate:.2f} jobs/s, elapsed {_clock(elapsed)}, ETA {eta_text}"
        )
        if self.tty:
            self.stream.write("\r" + line + ("\n" if final else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def _clock(seconds: float) -> str:
    s = int(seconds)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


# ---------------------------------------------------------------------------------- results


def _summary_of(doc: Mapping[str, Any]) -> dict[str, Any]:
    """The counts of a REST document (a plan's; a synthesis's has ``grasps`` too)."""
    grasps = doc.get("grasps")
    grasps = grasps if isinstance(grasps, list) else []
    eps = [g["epsilon"] for g in grasps if isinstance(g, dict) and g.get("epsilon") is not None]
    margins = [g["margin"] for g in grasps if isinstance(g, dict) and g.get("margin") is not None]
    timings = doc.get("timings_ms") if isinstance(doc.get("timings_ms"), dict) else {}
    assert isinstance(timings, dict)
    return {
        "candidates_tested": doc.get("candidates_tested"),
        "feasible_count": doc.get("feasible_count"),
        "collision_free_count": doc.get("collision_free_count"),
        "grasps": len(grasps),
        "best_epsilon": max(eps) if eps else None,
        "best_margin": max(margins) if margins else None,
        "planner_ms": timings.get("total"),
        "warnings": len(doc.get("warnings") or []),
    }


def result_row(
    job: Job,
    doc: Mapping[str, Any],
    previous: bool,
    out: Outcome | None,
    wall_ms: float | None,
    old: Mapping[str, Any] | None,
) -> dict[str, Any]:
    problem = is_problem(doc)
    request = job.request or {}
    row: dict[str, Any] = {
        "job_hash": job.hash,
        "line": job.line,
        "job": job.kind,
        "mesh": job.label,
        "mesh_key": job.mesh_key,
        "status": "failed" if problem else "ok",
        "http_status": int(doc["status"]) if problem else 200,
        "problem_type": doc.get("type") if problem else None,
        "problem_field": doc.get("field") if problem else None,
        "problem_detail": doc.get("detail") if problem else None,
        "from_previous_run": previous,
        "friction": request.get("friction"),
        "cone_edges": request.get("cone_edges"),
        "method": request.get("method"),
        "top_k": request.get("top_k"),
        "options": job.options,
        **_summary_of({} if problem else doc),
        "mesh_ms": None if out is None else out.get("mesh_ms"),
        "job_ms": None if out is None else out.get("job_ms"),
        "wall_ms": wall_ms,
        "worker": None if out is None else out.get("worker"),
        "result_file": f"{job.hash}.json",
        "finished_at": None,
    }
    if previous and old:  # keep what the earlier run measured
        for key in ("mesh_ms", "job_ms", "wall_ms", "worker", "finished_at"):
            row[key] = old.get(key)
    return row


def _schema() -> Any:
    import pyarrow as pa

    s, i, f, b = pa.string(), pa.int64(), pa.float64(), pa.bool_()
    return pa.schema(
        [
            ("job_hash", s),
            ("line", i),
            ("job", s),
            ("mesh", s),
            ("mesh_key", s),
            ("status", s),
            ("http_status", i),
            ("problem_type", s),
            ("problem_field", s),
            ("problem_detail", s),
            ("from_previous_run", b),
            ("friction", f),
            ("cone_edges", i),
            ("method", s),
            ("top_k", i),
            ("options", s),
            ("candidates_tested", i),
            ("feasible_count", i),
            ("collision_free_count", i),
            ("grasps", i),
            ("best_epsilon", f),
            ("best_margin", f),
            ("planner_ms", f),
            ("warnings", i),
            ("mesh_ms", f),
            ("job_ms", f),
            ("wall_ms", f),
            ("worker", s),
            ("result_file", s),
            ("finished_at", f),
        ]
    )


def previous_rows(path: Path) -> dict[str, dict[str, Any]]:
    try:
        import pyarrow.parquet as pq

        return {r["job_hash"]: r for r in pq.read_table(path).to_pylist()}
    except Exception:  # no file, or one from another version: the measurements are lost only
        return {}


def write_results(path: Path, rows: list[dict[str, Any]]) -> None:
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = sorted(rows, key=lambda r: (r["line"], r["mesh"], r["job_hash"]))
    sink = io.BytesIO()
    pq.write_table(pa.Table.from_pylist(rows, schema=_schema()), sink)
    write_atomic(path, sink.getvalue())


# ------------------------------------------------------------------------------------ driver
