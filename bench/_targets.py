"""The benchmarks' verdict block: each target as a PASS or FAIL line (benches run as scripts, so
``bench/`` is on ``sys.path`` and this imports as ``_targets``)."""

from __future__ import annotations

from collections.abc import Iterable


def print_targets(checks: Iterable[tuple[str, bool]]) -> None:
    """Print ``targets:`` and one ``PASS``/``FAIL`` line per (label, met) check."""
    print("\ntargets:")
    for label, ok in checks:
        print(f"  {'PASS' if ok else 'FAIL'}  {label}")
