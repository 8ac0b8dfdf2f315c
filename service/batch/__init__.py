"""Batch runs over datasets: ``grasp-planner batch MANIFEST --out DIR`` and :func:`run_batch`.

A manifest (JSON Lines, :mod:`service.batch.manifest`) lists jobs: ``plan`` jobs are
``POST /v1/plan`` bodies whose mesh may be a file or a glob of files. Each job's result is
written to ``DIR/<job hash>.json``, exactly the document the REST API answers (for a failed job,
its problem+json document), and ``DIR/results.parquet`` gets one row per job for analysis.

* Engines (:mod:`service.batch.engines`): a pool of planning processes on this machine (default,
  ``workers`` of them), or Ray tasks (``ray=True`` embedded, or the address of a cluster).
* Resumable: a job whose result file exists (same content hash of mesh and options) is not run
  again, unless that result is a failure that may pass on another try (a 5xx, an unknown or
  damaged stored mesh) or ``retry_failed`` is set.
* A failing job is recorded with its problem and the others go on; Ctrl-C (or SIGTERM, from
  the command) stops the run, leaves only whole files (results are written to a temporary
  name, then renamed), writes ``results.parquet`` for what is done and raises
  :class:`BatchInterrupted`.
* Progress (jobs done, rate, ETA) on stderr unless ``quiet``.

From a notebook::

    from service.batch import run_batch
    report = run_batch("dataset.jsonl", "results/", workers=2)        # or ray=True
    report.table().to_pandas()                                         # results.parquet

The rooms: :mod:`~service.batch.manifest` (the manifest's lines into jobs),
:mod:`~service.batch.worker` (one job in a worker process, and the batch's job table),
:mod:`~service.batch.engines` (the local pool, Ray), :mod:`~service.batch.report` (the files
a run writes, its results table and report), :mod:`~service.batch.run` (the run, the command
line). Plain Python: nothing here imports a web
framework.
"""

from service.batch.report import RESULTS, BatchReport, rest_bytes, write_atomic
from service.batch.run import (
    BatchInterrupted,
    cli,
    configure_parser,
    main,
    read_manifest,
    run_batch,
)

__all__ = [
    "RESULTS",
    "BatchInterrupted",
    "BatchReport",
    "cli",
    "configure_parser",
    "main",
    "read_manifest",
    "rest_bytes",
    "run_batch",
    "write_atomic",
]
