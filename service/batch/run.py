"""The run of a batch: the manifest read into jobs, the jobs not done yet handed to an engine,
each result written as it comes, the table of results (:func:`run_batch`), and the command
line (``grasp-planner batch``, ``python -m service.batch``).
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from types import FrameType
from typing import IO, Any

from planner import InputError
from service.batch.engines import LocalEngine, RayEngine, payload_of
from service.batch.manifest import Job, JobType, Manifest, job_types, manifest_lines
from service.batch.report import (
    RESULTS,
    TMP_PREFIX,
    BatchReport,
    Progress,
    is_problem,
    previous_rows,
    rest_bytes,
    result_row,
    write_atomic,
    write_results,
)
from service.batch.worker import Outcome
from service.settings import Settings
from service.store.durable import default_store_dir

#: the command line's description (the first line of :mod:`service.batch`'s docstring)
_DESCRIPTION = (
    "Batch runs over datasets: ``grasp-planner batch MANIFEST --out DIR`` and :func:`run_batch`."
)
#: problem types a later run may get past (the store's state, a dying worker, a deadline)
_RETRYABLE = ("unknown-mesh", "mesh-damaged", "store-unavailable")


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped the run; ``report`` says what was done (and written)."""

    def __init__(self, report: BatchReport) -> None:
        super().__init__("batch interrupted")
        self.report = report


def _previous(path: Path) -> dict[str, Any] | None:
    """A result file from an earlier run, if whole (a torn file, from a power cut, is run
    again)."""
    try:
        doc = json.loads(path.read_bytes())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _retryable(doc: Mapping[str, Any]) -> bool:
    kind = str(doc.get("type", "")).rsplit("/", 1)[-1]
    return int(doc.get("status", 0)) >= 500 or kind in _RETRYABLE


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """One run per result directory at a time."""
    with (out / ".lock").open("w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(
                "out", f"another batch run is writing to {out}; wait for it or use another --out"
            ) from None
        yield


def _clean(out: Path) -> None:
    """Remove temporary files a killed run left."""
    for p in out.glob(f"{TMP_PREFIX}*"):
        with contextlib.suppress(OSError):
            p.unlink()


# -------------------------------------------------------------------------------- progress


def read_manifest(
    manifest: str | os.PathLike[str] | Iterable[Mapping[str, Any]],
    base_dir: str | os.PathLike[str] | None = None,
    settings: Settings | None = None,
) -> list[Job]:
    """The jobs of ``manifest``: a JSON Lines file, or entries (dicts, a first one may be
    ``{"defaults": ...}``) whose relative paths are relative to ``base_dir`` (default: the
    file's directory, or the working directory)."""
    return _reader(manifest, base_dir, settings).jobs


def _reader(
    manifest: str | os.PathLike[str] | Iterable[Mapping[str, Any]],
    base_dir: str | os.PathLike[str] | None,
    settings: Settings | None,
) -> Manifest:
    """The manifest read (its jobs and its warnings); see :func:`read_manifest`."""
    cfg = settings or Settings()
    store_dir = cfg.store_dir
    if store_dir is None:  # as `serve` does: the user's data directory, if there is one
        store_dir = str(default_store_dir()) if default_store_dir().is_dir() else None
    if isinstance(manifest, str | os.PathLike):
        path = Path(manifest)
        # line by line, each bounded as a REST body: a huge line is a failed job, never in memory
        limit = cfg.max_body_bytes
        try:
            with path.open("rb") as f:
                reader = Manifest(
                    Path(base_dir or path.resolve().parent), cfg.max_mesh_faces, store_dir
                )
                reader.read_lines(manifest_lines(f, limit), limit)
                return reader
        except OSError as exc:
            raise InputError("manifest", f"cannot read {str(path)!r}: {exc}") from None
    reader = Manifest(Path(base_dir or Path.cwd()), cfg.max_mesh_faces, store_dir)
    for number, entry in enumerate(manifest, start=1):
        reader.add(dict(entry), number, first=number == 1)
    return reader


def _jobs_and_warnings(
    manifest: str | os.PathLike[str] | Iterable[Mapping[str, Any]],
    base_dir: str | os.PathLike[str] | None,
    settings: Settings,
    stream: IO[str] | None,
) -> tuple[list[Job], tuple[str, ...]]:
    """The jobs of ``manifest`` and what the run says once about it (printed on ``stream``)."""
    reader = _reader(manifest, base_dir, settings)
    for w in reader.warnings:
        if stream is not None:
            print(f"[batch] warning: {w}", file=stream, flush=True)
    return reader.jobs, tuple(reader.warnings)


def _sort_out(
    jobs: list[Job],
    out_dir: Path,
    old_rows: dict[str, dict[str, Any]],
    types: dict[str, JobType],
    cfg: Settings,
    retry_failed: bool,
) -> tuple[dict[str, dict[str, Any]], list[tuple[Job, dict[str, Any]]], dict[str, Job], int, int]:
    """Which jobs run: (rows of the jobs already done or failed before running, the jobs to run
    with their worker payloads, every distinct job by hash, skipped count, failed count)."""
    rows: dict[str, dict[str, Any]] = {}
    todo: list[tuple[Job, dict[str, Any]]] = []
    seen: dict[str, Job] = {}
    skipped = failed = 0
    for job in jobs:
        if job.hash in seen:  # the same job twice: one run, one row
            continue
        seen[job.hash] = job
        path = out_dir / f"{job.hash}.json"
        doc = _previous(path)
        if doc is not None and not (is_problem(doc) and (retry_failed or _retryable(doc))):
            rows[job.hash] = result_row(job, doc, True, None, None, old_rows.get(job.hash))
            skipped += 1
            failed += int(is_problem(doc))
            continue
        if job.problem is not None:  # fails before running: recorded at once
            write_atomic(path, rest_bytes(job.problem))
            rows[job.hash] = result_row(job, job.problem, False, None, 0.0, None)
            rows[job.hash]["finished_at"] = time.time()
            failed += 1
            continue
        settings_for_job = {
            "max_faces": cfg.max_mesh_faces,
            "threads": 1,
            "job_table": cfg.job_table,
        }
        todo.append((job, payload_of(job, types[job.kind].worker_job, settings_for_job)))
    return rows, todo, seen, skipped, failed


def _require_pyarrow() -> None:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        raise ImportError(
            "grasp-planner batch writes results.parquet with pyarrow, which this installation "
            "lacks (the service image leaves it out): pip install pyarrow"
        ) from None


def _engine(
    ray: bool | str, workers: int | None, cfg: Settings, deadline_s: float
) -> LocalEngine | RayEngine:
    """Ray (a cluster address, or here) or the local pool (default: one worker per CPU)."""
    if ray:
        address = ray if isinstance(ray, str) else None
        return RayEngine(workers, address, deadline_s)
    count = workers or os.cpu_count() or 1
    return LocalEngine(count, cfg.worker_memory_bytes, deadline_s, cfg.job_table)


def _by_mesh(todo: list[tuple[Job, dict[str, Any]]]) -> None:
    """All jobs of a mesh one after the other (in place): each worker keeps the last few
    meshes."""
    first_seen: dict[str, int] = {}
    for job, _ in todo:
        first_seen.setdefault(job.mesh_key, job.index)
    todo.sort(key=lambda item: (first_seen[item[0].mesh_key], item[0].index))


def run_batch(
    manifest: str | os.PathLike[str] | Iterable[Mapping[str, Any]],
    out: str | os.PathLike[str],
    *,
    workers: int | None = None,
    ray: bool | str = False,
    deadline_s: float = 600.0,
    retry_failed: bool = False,
    quiet: bool = True,
    base_dir: str | os.PathLike[str] | None = None,
    progress_stream: IO[str] | None = None,
    settings: Settings | None = None,
) -> BatchReport:
    """Run every job of ``manifest``, writing results to directory ``out``.

    Parameters
    ----------
    manifest
        A JSON Lines file, or its entries as dicts (see :mod:`service.batch.manifest`).
    out
        The result directory (created): ``<job hash>.json`` per job and ``results.parquet``.
    workers
        Processes (local) or CPUs of an embedded Ray; default: every CPU of this machine (local)
        or of the cluster (Ray).
    ray
        False: the local process pool. True: Ray, ``ray.init()`` here (or the Ray this process
        has initialised already). A string: the address of a Ray cluster (``"auto"``,
        ``"ray://head:10001"``).
    deadline_s
        Per job (seconds): a job past it is stopped and recorded as a 504 problem.
    retry_failed
        Run failed jobs of an earlier run again (by default only those that may pass on
        another try are: a 5xx problem, an unknown or damaged stored mesh).
    quiet
        No progress on stderr (``progress_stream`` overrides where it goes).
    base_dir
        What relative mesh paths are relative to (default: the manifest's directory).
    settings
        Limits shared with the service (``GRASP_MAX_MESH_FACES``,
        ``GRASP_WORKER_MEMORY_BYTES``, ``GRASP_STORE_DIR`` for meshes given by id) and what
        the workers run (``GRASP_JOB_TABLE``); default from the environment.

    Raises
    ------
    InputError
        The manifest cannot be read, or ``out`` is in use by another run.
    ImportError
        ``ray`` without Ray installed, or no pyarrow (for ``results.parquet``).
    BatchInterrupted
        Ctrl-C (a ``KeyboardInterrupt``): finished results and ``results.parquet`` are written.
    """
    _require_pyarrow()
    cfg = settings or Settings()
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    stream = progress_stream if progress_stream is not None else (None if quiet else sys.stderr)
    jobs, warnings = _jobs_and_warnings(manifest, base_dir, cfg, stream)
    types = {name: t for name, t in job_types().items() if isinstance(t, JobType)}
    engine = _engine(ray, workers, cfg, deadline_s)

    with _locked(out_dir):
        _clean(out_dir)
        old_rows = previous_rows(out_dir / RESULTS)
        rows, todo, seen, skipped, failed = _sort_out(
            jobs, out_dir, old_rows, types, cfg, retry_failed
        )
        _by_mesh(todo)

        progress = Progress(len(seen), skipped, stream, len(rows) - skipped, failed)
        ran = 0
        started = time.perf_counter()

        def done(job: Job, outcome: Outcome) -> None:
            nonlocal ran, failed
            doc = outcome["doc"]
            if outcome["status"] == "ok":
                response = types[job.kind].response
                doc = response.model_validate(doc).model_dump(mode="json", by_alias=True)
            write_atomic(out_dir / f"{job.hash}.json", rest_bytes(doc))
            rows[job.hash] = result_row(job, doc, False, outcome, outcome.get("wall_ms"), None)
            rows[job.hash]["finished_at"] = time.time()
            ran += 1
            failed += int(outcome["status"] != "ok")
            progress.update(outcome["status"] != "ok")

        interrupted = False
        try:
            if todo:
                engine.run(todo, done)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            progress.draw(final=True)
            seconds = time.perf_counter() - started
            # one row per manifest job (a job listed twice ran once: both rows name its file)
            table = [
                {**rows[j.hash], "line": j.line, "mesh": j.label} for j in jobs if j.hash in rows
            ]
            write_results(out_dir / RESULTS, table)
        report = BatchReport(
            out=out_dir,
            results=out_dir / RESULTS,
            engine=engine.name,
            workers=engine.workers_used,
            total=len(seen),
            ran=ran,
            skipped=skipped,
            failed=failed,
            seconds=seconds,
            interrupted=interrupted,
            warnings=warnings,
        )
    if interrupted:
        raise BatchInterrupted(report)
    return report


# --------------------------------------------------------------------------------------- CLI


def configure_parser(p: argparse.ArgumentParser) -> None:
    """The options of ``grasp-planner batch``."""
    p.add_argument("manifest", help="JSON Lines file: one job a line (see docs/batch.md)")
    p.add_argument("--out", required=True, metavar="DIR", help="result directory (created)")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="planning processes (default: every CPU); with --ray, the CPUs of an embedded Ray",
    )
    p.add_argument(
        "--ray",
        nargs="?",
        const=True,
        default=False,
        metavar="ADDRESS",
        help="run the jobs as Ray tasks: a Ray started here, or the cluster at ADDRESS "
        "('auto', 'ray://head:10001'); needs grasp-planner[ray]",
    )
    p.add_argument(
        "--deadline", type=float, default=600.0, help="seconds per job (600); then a 504 problem"
    )
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="run failed jobs of an earlier run again (by default only 5xx and unknown meshes)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=cli)


@contextlib.contextmanager
def _sigterm_as_ctrl_c() -> Iterator[list[int]]:
    """SIGTERM (a scheduler's time limit, ``kill``, ``docker stop``) stops the run the way Ctrl-C
    does: results so far and ``results.parquet`` written, only whole files left. Yields a list
    that holds the signal once it came.

    The handler hands the signal to the current SIGINT handler: inside the local engine's event
    loop that is asyncio's, which cancels the run's task at the next turn of the loop (not in
    the middle of a result being recorded); elsewhere Python's, which raises
    ``KeyboardInterrupt``. Where SIGINT is ignored (a background job of a shell without job
    control) it raises ``KeyboardInterrupt`` itself."""
    came: list[int] = []

    def terminate(signum: int, frame: FrameType | None) -> None:
        came.append(signum)
        handler = signal.getsignal(signal.SIGINT)
        if callable(handler):
            handler(signal.SIGINT, frame)  # (asyncio's returns; Python's raises)
            return
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():
        yield came  # (signals reach the main thread only)
        return
    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        yield came
    finally:
        signal.signal(signal.SIGTERM, previous)


def cli(args: argparse.Namespace) -> int:
    """``grasp-planner batch``: 0 when every job succeeded, 1 when some failed (their problems
    are in their result files and in results.parquet), 130 after Ctrl-C (SIGINT), 143 after
    SIGTERM."""
    if args.workers is not None and args.workers < 1:
        raise InputError("workers", f"expected a positive number; got {args.workers}")
    if not args.deadline > 0:
        raise InputError("deadline", f"expected seconds > 0; got {args.deadline}")
    try:
        with _sigterm_as_ctrl_c() as terminated:
            report = run_batch(
                args.manifest,
                args.out,
                workers=args.workers,
                ray=args.ray,
                deadline_s=args.deadline,
                retry_failed=args.retry_failed,
                quiet=args.quiet,
            )
    except BatchInterrupted as exc:
        how = "stopped by SIGTERM" if terminated else "interrupted"
        print(
            f"[batch] {how}: {exc.report.summary()}; run the same command again to go on",
            file=sys.stderr,
        )
        return 128 + signal.SIGTERM if terminated else 130
    except ImportError as exc:
        print(f"grasp-planner: error: {exc}", file=sys.stderr)
        return 2
    if not args.quiet:
        print(f"[batch] {report.summary()}", file=sys.stderr)
    return 1 if report.failed else 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m service.batch MANIFEST --out DIR ...`` (the same as ``grasp-planner batch``)."""
    parser = argparse.ArgumentParser(prog="grasp-planner batch", description=_DESCRIPTION)
    configure_parser(parser)
    args = parser.parse_args(argv)
    try:
        return cli(args)
    except InputError as exc:
        print(f"grasp-planner: error: {exc}", file=sys.stderr)
        return 2
