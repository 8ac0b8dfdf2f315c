#!/usr/bin/env python3
"""Remove from the image's virtualenv what the service never loads, and shrink what it loads.

    python docker/slim.py /opt/venv/lib/python3.11/site-packages   (docker/Dockerfile runs it)

Four steps, each printing what it took, in MB (docker/README.md has the measured table):

1. Pinocchio's C++ prefix. Pinocchio (``pin``, the ``hands`` extra: ``planner.load_hand``) comes
   as cmeel wheels that unpack a whole C++ prefix, ``cmeel.prefix/``: about 380 MB, of which the
   headers (boost's alone 185 MB), static libraries, CMake files, command-line tools and, since a
   wheel cannot hold a symbolic link, a full copy of each shared library under every one of its
   names. What stays is ``lib/python3.X`` (the modules and their extensions) and the shared
   libraries those extensions load, followed through ``ldd`` (every library the dynamic loader
   resolves inside the prefix, transitively); everything else in the prefix goes.
2. Parts no module of the service imports (``UNUSED``, each with its reason): test suites,
   scipy's subpackages that neither scipy's loaded parts, trimesh, nor the planner import, numpy's
   build helpers; and build-only files (typing stubs, Cython and C/C++ sources, C headers).
3. The symbol tables of every shared object (``strip --strip-unneeded``: what the dynamic loader
   needs stays). A library patched by auditwheel may no longer load once stripped (numpy's
   OpenBLAS: "ELF load command address/offset not page-aligned"), so each stripped file is then
   loaded (``ctypes.CDLL`` in a fresh interpreter) and put back as it was if that fails.
4. Identical copies: a file that is byte for byte another (the same libgfortran in numpy.libs and
   scipy.libs) becomes a relative symbolic link to the first one.

The Dockerfile then imports every module of the service and loads the demo hand, URDF and MJCF,
in the slimmed virtualenv, so a part this took away that is needed after all fails the build,
not a request; the container test (docker/smoke.sh) then runs every example request of the API.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

PREFIX = "cmeel.prefix"

#: site-packages paths (directories or files) the service never imports, and why. (numpy/f2py
#: stays: scipy's array_api_compat runs ``from numpy import *``, and numpy's ``__all__`` names it.)
#: (numba and llvmlite are uninstalled before it runs: the kernels were compiled ahead of
#: time, docker/aot.py.)
UNUSED: dict[str, str] = {
    "numpy/distutils": "numpy's build helpers (imported only by setup scripts)",
    "numpy/_pyinstaller": "PyInstaller hooks",
    "numpy/_core/include": "C headers (for compiling against numpy)",
    "numpy/_core/lib": "the static npymath library and pkg-config files (for compiling)",
    "scipy/stats": "imported only inside differential_evolution and shgo (not used)",
    "scipy/io": "file formats (never imported by the loaded parts)",
    "scipy/signal": "signal processing (never imported by the loaded parts)",
    "scipy/integrate": "quadrature (only scipy.special._precompute, a dev script, imports it)",
    "scipy/odr": "orthogonal distance regression (never imported)",
    "scipy/datasets": "downloadable data sets (never imported by the loaded parts)",
    "scipy/misc": "deprecated, empty",
    "scipy/differentiate": "numerical differentiation (never imported)",
    "scipy/fftpack": "legacy FFT (never imported; scipy.fft is kept)",
    "scipy/special/_precompute": "scripts that generated scipy.special's tables",
}
#: file name endings only a compiler or a type checker reads
BUILD_ONLY = (".pyi", ".pyx", ".pxd", ".pxi", ".c", ".cpp", ".h", ".hpp")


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


def slim_prefix(site_packages: Path) -> int:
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


def _size(path: Path) -> int:
    if path.is_symlink() or path.is_file():
        return path.lstat().st_size
    return sum(p.lstat().st_size for p in path.rglob("*") if p.is_symlink() or p.is_file())


def remove_unused(site_packages: Path) -> int:
    """Remove ``UNUSED`` and the ``BUILD_ONLY`` files (outside Pinocchio's prefix, which
    ``slim_prefix`` handles); the bytes removed. A listed path that is missing is an error: the
    list is kept in step with the pinned versions."""
    removed = 0
    for rel in UNUSED:
        path = site_packages / rel
        if not (path.exists() or path.is_symlink()):
            raise SystemExit(f"slim.py: {path} is not there: update UNUSED for the new versions")
        removed += _size(path)
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    for path in site_packages.rglob("*"):
        if path.name.endswith(BUILD_ONLY) and path.is_file() and PREFIX not in path.parts:
            removed += path.lstat().st_size
            path.unlink()
    return removed


def shared_objects(site_packages: Path) -> list[Path]:
    """Every shared object file (``*.so`` and ``*.so.N...``) under ``site_packages``, symbolic
    links left out."""
    return sorted(
        p
        for p in site_packages.rglob("*.so*")
        if p.is_file() and not p.is_symlink() and (p.suffix == ".so" or ".so." in p.name)
    )


def loads(path: Path) -> bool:
    """Whether the dynamic loader loads ``path`` (with everything it needs), in a fresh
    interpreter so that nothing loaded before counts."""
    probe = "import ctypes, sys; ctypes.CDLL(sys.argv[1])"
    run = subprocess.run([sys.executable, "-I", "-c", probe, str(path)], capture_output=True)
    return run.returncode == 0


def strip_all(site_packages: Path) -> tuple[int, list[Path]]:
    """``strip --strip-unneeded`` every shared object, keeping a stripped file only if it still
    loads; the bytes saved and the files left as they were (they do not load stripped, or did
    not load before either)."""
    saved = 0
    kept: list[Path] = []
    for path in shared_objects(site_packages):
        backup = path.with_name(path.name + ".slim-orig")
        shutil.copy2(path, backup)
        before = path.stat().st_size
        stripped = subprocess.run(["strip", "--strip-unneeded", str(path)], capture_output=True)
        if stripped.returncode == 0 and loads(path):
            saved += before - path.stat().st_size
            backup.unlink()
        else:
            os.replace(backup, path)
            kept.append(path)
    return saved, kept


def link_duplicates(site_packages: Path, min_bytes: int = 64 * 1024) -> int:
    """Replace each file of at least ``min_bytes`` that is byte for byte an earlier one (in path
    order) by a relative symbolic link to it; the bytes saved."""
    first: dict[tuple[int, str], Path] = {}
    saved = 0
    for path in sorted(site_packages.rglob("*")):
        if path.is_symlink() or not path.is_file() or path.stat().st_size < min_bytes:
            continue
        key = (path.stat().st_size, hashlib.sha256(path.read_bytes()).hexdigest())
        if key not in first:
            first[key] = path
            continue
        target = os.path.relpath(first[key], path.parent)
        saved += path.stat().st_size
        path.unlink()
        path.symlink_to(target)
    return saved


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    site_packages = Path(argv[0])
    mb = 1e6
    removed = slim_prefix(site_packages)
    print(f"slim.py: removed {removed / mb:.0f} MB of {PREFIX}", file=sys.stderr)
    removed = remove_unused(site_packages)
    print(f"slim.py: removed {removed / mb:.0f} MB never imported", file=sys.stderr)
    saved, kept = strip_all(site_packages)
    names = ", ".join(p.name for p in kept) or "none"
    print(f"slim.py: strip saved {saved / mb:.0f} MB; left unstripped: {names}", file=sys.stderr)
    saved = link_duplicates(site_packages)
    print(f"slim.py: {saved / mb:.1f} MB of identical copies linked", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
