"""Schema fuzzing of the live service with schemathesis, at benchmark size.

Runs the suite's property test
(``tests/test_service/http/test_schema.py::test_api_conforms_to_its_schema``: a real uvicorn,
every operation, generated valid and invalid requests, valid meshes mixed in by hooks;
checks: no 5xx, status codes, content types and bodies conform to the OpenAPI document) with
``--examples`` examples per operation instead of the suite's 40, then prints the generated cases
per operation and status and PASS/FAIL against the targets: every operation of the OpenAPI
document fuzzed (the list comes from the app, so a new route is covered or the run says which
is not), at least 1,000 cases, zero 5xx and zero schema violations (pytest exits 0 only when
every check passed).

Run: ``python bench/fuzz.py [--examples 200]``
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from _targets import print_targets

ROOT = Path(__file__).resolve().parent.parent


def documented_operations() -> list[str]:
    """Every operation of the service's OpenAPI document, labelled as schemathesis labels them
    (``GET /v1/meshes``, ``POST /v1/grasps``): what the run must have covered."""
    from service.http.app import create_app

    quiet = logging.getLogger("service")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # building the app warns that access is open: not news here
    try:
        paths = create_app().openapi()["paths"]
    finally:
        quiet.setLevel(level)
    methods = ("get", "put", "post", "delete", "patch")
    return sorted(f"{m.upper()} {p}" for p, item in paths.items() for m in item if m in methods)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=200, help="examples per operation")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "outcomes.json"
        env = {
            **os.environ,
            "GRASP_FUZZ_EXAMPLES": str(args.examples),
            "GRASP_FUZZ_REPORT": str(report),
        }
        t0 = time.perf_counter()
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "pytest",
                "-q",
                "-p",
                "no:cacheprovider",
                "tests/test_service/http/test_schema.py::test_api_conforms_to_its_schema",
                "tests/test_service/http/test_schema.py::test_generated_requests_reached_the_planner",
            ],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
        )
        seconds = time.perf_counter() - t0
        rows = json.loads(report.read_text()) if report.exists() else []
    per_op: dict[str, dict[int, int]] = defaultdict(dict)
    for label, status, n in rows:
        per_op[label][int(status)] = int(n)
    total = sum(n for _, _, n in rows)
    five = sum(n for _, status, n in rows if int(status) >= 500)
    # a case that failed a check stops the run before it is counted: look at the failure too
    five += proc.stdout.count("ServerError")
    print(
        f"\nbench/fuzz.py: schemathesis, {args.examples} examples per operation against a live "
        f"uvicorn, {seconds:.0f} s\n"
    )
    print("| operation | cases | statuses |")
    print("|---|---|---|")
    for label in sorted(per_op):
        counts = per_op[label]
        statuses = ", ".join(f"{s}: {n}" for s, n in sorted(counts.items()))
        print(f"| {label} | {sum(counts.values())} | {statuses} |")
    print(f"\ntotal {total} cases, {five} with a 5xx; pytest exit code {proc.returncode}")
    if proc.returncode != 0:
        print(proc.stdout[-4000:])
    missing = [op for op in documented_operations() if op not in per_op]
    if missing:
        print(f"operations of the OpenAPI document that got no case: {', '.join(missing)}")
    checks = [
        (f"every operation of the OpenAPI document fuzzed ({len(per_op)})", not missing),
        ("at least 1,000 generated cases", total >= 1000),
        ("zero 5xx", five == 0),
        ("zero schema violations (every check passed)", proc.returncode == 0),
    ]
    print_targets(checks)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
