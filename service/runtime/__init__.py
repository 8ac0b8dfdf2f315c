"""The worker runtime: a bounded pool of worker processes with per-job deadlines
(:mod:`~service.runtime.workers`), the job-table mechanism it runs (``"module:attr"``, loaded in
the worker), and a job's failure carried back across it (:mod:`~service.runtime.failures`).

Plain Python: nothing here imports a web framework or the service's request models; the HTTP
layer and the batch runner call it, never the reverse.
"""
