#!/usr/bin/env python3
"""Import every module of planner/ and service/, as the image's virtualenv has them.

    python -I docker/imports.py      (docker/Dockerfile runs it after docker/slim.py)

docker/slim.py removes parts of installed packages (scipy's unused subpackages, test suites...).
A removed part that some module imports when it is loaded fails here, at build time, not in a
request: a ModuleNotFoundError for a module of an installed package is an error. A module that
needs a package the image does not install at all (the cvxpy reference backend of
planner.forces, the httpx client of service.client: docker/lock.py) is listed and passed over,
and the ``__main__`` of a command is not run. Exit status 1 on the first error.
"""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
import sys


def installed(name: str) -> bool:
    """Whether the top-level package of module ``name`` is installed."""
    return importlib.util.find_spec(name.partition(".")[0]) is not None


def main() -> int:
    done: list[str] = []
    passed: list[str] = []
    for top in ("planner", "service"):
        package = importlib.import_module(top)
        for info in pkgutil.walk_packages(package.__path__, top + "."):
            if info.name.endswith(".__main__"):
                continue
            try:
                importlib.import_module(info.name)
            except ModuleNotFoundError as err:
                if err.name is None or installed(err.name):
                    print(f"imports.py: {info.name}: {err}", file=sys.stderr)
                    return 1
                passed.append(f"{info.name} (needs {err.name})")
                continue
            done.append(info.name)
    print(
        f"imports.py: imported {len(done)} modules of planner and service; not installed for "
        f"{len(passed)}: {', '.join(passed) or 'none'}",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
