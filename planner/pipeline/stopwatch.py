"""Milliseconds per stage of a pipeline call (:func:`planner.plan`, :func:`planner.synthesize`),
reported to the caller's ``progress`` as each stage ends."""

from __future__ import annotations

import time
from collections.abc import Callable

#: ``progress(stage, elapsed_ms)``, called as each stage ends
Progress = Callable[[str, float], None]


class Stopwatch:
    """Milliseconds per stage (reported to ``progress`` as each ends) and in total, read from
    ``clock`` (seconds; a test passes a fake one)."""

    def __init__(
        self, progress: Progress | None, clock: Callable[[], float] = time.perf_counter
    ) -> None:
        self.progress = progress
        self.clock = clock
        self.times: dict[str, float] = {}
        self.t0 = self.last = clock()

    def stage(self, name: str) -> None:
        now = self.clock()
        self.times[name] = (now - self.last) * 1e3
        self.last = now
        if self.progress is not None:
            self.progress(name, self.times[name])

    def finish(self) -> None:
        self.times["total"] = (self.clock() - self.t0) * 1e3
