#!/usr/bin/env python3
"""Remove from the image's virtualenv what the Pinocchio wheels carry for building, not running.

    python docker/slim.py /opt/venv/lib/python3.11/site-packages   (docker/Dockerfile runs it)

Pinocchio (``pin``, the ``hands`` extra: ``planner.load_hand``) comes as cmeel wheels that unpack
a whole C++ prefix, ``cmeel.prefix/``: about 380 MB, of which the headers (boost's alone 185 MB),
static libraries, CMake files, command-line tools and, since a wheel cannot hold a symbolic
link, a full copy of each shared library under every one of its names. The service only imports
the Python modules. What stays is ``lib/python3.X`` (the modules and their extensions) and the
shared libraries those extensions load, followed through ``ldd`` (every library the dynamic
loader resolves inside the prefix, transitively); everything else in the prefix goes.

The Dockerfile then imports pinocchio and loads the demo hand, URDF and MJCF, in the slimmed
virtualenv, so a library this took away that is needed after all fails the build, not a request.
Prints what it removed, in MB.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PREFIX = "cmeel.prefix"


def needed_libraries(prefix: Path) -> set[Path]:
    """The shared libraries inside ``prefix`` that its Python extensions load, transitively (as
    ``ldd`` resolves them, each by its resolved path)."""
    extensions = [p for p in (prefix / "lib").glob("python3*/**/*.so") if p.is_file()]
    if not extensions:
        raise SystemExit(f"slim.py: no Python extension under {prefix / 'lib'}; nothing to keep")
    keep: set[Path] = set()
    for extension in extensions:
        out = subprocess.run(["ldd", str(extension)], check=True, capture_output=True, text=True)
        for line in out.stdout.splitlines():
            if "not found" in line:
                raise SystemExit(f"slim.py: {extension.name} needs a missing library: {line}")
            parts = line.split("=>")
            if len(parts) == 2 and parts[1].split():
                path = Path(parts[1].split()[0]).resolve()
                if path.is_relative_to(prefix.resolve()):
                    keep.add(path)
    return keep


def slim(site_packages: Path) -> int:
    """Remove the build-only parts of ``site_packages/cmeel.prefix``; the bytes removed."""
    prefix = site_packages / PREFIX
    if not prefix.is_dir():
        print(f"slim.py: no {prefix}: nothing to do", file=sys.stderr)
        return 0
    keep = needed_libraries(prefix)
    python_dirs = {p.resolve() for p in (prefix / "lib").glob("python3*")}
    removed = 0
    for path in sorted(prefix.rglob("*"), key=lambda p: len(p.parts), reverse=True):
        resolved = path.resolve()
        if any(resolved.is_relative_to(d) for d in python_dirs) or resolved in keep:
            continue
        if path.is_symlink() or path.is_file():
            removed += path.lstat().st_size
            path.unlink()
        elif path.is_dir() and not any(path.iterdir()):
            path.rmdir()
    return removed


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    removed = slim(Path(argv[0]))
    print(f"slim.py: removed {removed / 1e6:.0f} MB of {PREFIX}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
