#!/usr/bin/env python3
"""What each installed distribution takes on disk in a virtualenv (the table of docker/README.md).

    podman run --rm --entrypoint python -v ./docker:/d:ro IMAGE /d/sizes.py /opt/venv

Sums the sizes of the files each distribution's RECORD lists that are still there (a symbolic
link counts as its own few bytes), then what no RECORD lists (the compiled kernel cache, the
interpreter links); one line a distribution, largest first, in MB of 10^6 bytes.
"""

from __future__ import annotations

import sys
from pathlib import Path


def sizes(venv: Path) -> dict[str, int]:
    site = next(venv.glob("lib/python3*/site-packages"))
    owned: set[Path] = set()
    out: dict[str, int] = {}
    for record in sorted(site.glob("*.dist-info/RECORD")):
        name = record.parent.name.split("-")[0]
        total = 0
        for line in record.read_text().splitlines():
            rel = line.rsplit(",", 2)[0]
            path = (site / rel).resolve(strict=False) if ".." in rel else site / rel
            if path in owned or not (path.is_symlink() or path.exists()):
                continue
            owned.add(path)
            total += path.lstat().st_size
        out[name] = total
    rest = sum(
        p.lstat().st_size
        for p in venv.rglob("*")
        if (p.is_symlink() or p.is_file()) and p not in owned
    )
    out["(no RECORD: kernel cache, bin/, ...)"] = rest
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    table = sizes(Path(argv[0]))
    for name, size in sorted(table.items(), key=lambda kv: -kv[1]):
        print(f"{size / 1e6:8.1f}  {name}")
    print(f"{sum(table.values()) / 1e6:8.1f}  total")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
