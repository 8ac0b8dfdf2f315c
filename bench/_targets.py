"""The benchmarks' verdict block: each target as a PASS or FAIL line (benches run as scripts, so
``bench/`` is on ``sys.path`` and this imports as ``_targets``)."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any


def print_targets(checks: Iterable[tuple[str, bool]]) -> None:
    """Print ``targets:`` and one ``PASS``/``FAIL`` line per (label, met) check."""
    print("\ntargets:")
    for label, ok in checks:
        print(f"  {'PASS' if ok else 'FAIL'}  {label}")


def write_json(path: str, script: str, argv: list[str], doc: dict[str, Any]) -> None:
    """Write a benchmark's table as JSON (``--json PATH``), with the command that made it and
    the machine's load, for the documentation's figures (``docs/plots.py``)."""
    out = {
        "command": " ".join(["python", f"bench/{script}", *argv]),
        "cpus": os.cpu_count(),
        "load_average_end": [round(x, 2) for x in os.getloadavg()],
        **doc,
    }
    Path(path).write_text(json.dumps(out, indent=1, allow_nan=False) + "\n")
    print(f"\nwrote {path}", file=sys.stderr)
