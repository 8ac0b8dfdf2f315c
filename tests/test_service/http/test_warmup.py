"""service.runtime.warmup's seeding of numba's cache (the container's kernels compiled at build
time)."""

from __future__ import annotations

from pathlib import Path

from service.runtime.warmup import seed_numba_cache


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_seed_copies_missing_files_and_keeps_existing_ones(tmp_path: Path) -> None:
    seed, cache = tmp_path / "seed", tmp_path / "cache"
    (seed / "opt" / "venv" / "planner").mkdir(parents=True)
    (seed / "opt" / "venv" / "planner" / "k.nbi").write_bytes(b"index")
    (seed / "opt" / "venv" / "planner" / "k.1.nbc").write_bytes(b"code")
    (seed / "top.nbi").write_bytes(b"seeded")
    cache.mkdir()
    (cache / "top.nbi").write_bytes(b"newer")  # written by a run since: not overwritten
    assert seed_numba_cache(str(seed), str(cache)) == 2
    assert _tree(cache) == {
        "opt/venv/planner/k.nbi": b"index",
        "opt/venv/planner/k.1.nbc": b"code",
        "top.nbi": b"newer",
    }
    assert seed_numba_cache(str(seed), str(cache)) == 0  # nothing left to copy


def test_seed_without_a_seed_or_a_cache_does_nothing(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    assert seed_numba_cache(None, str(cache)) == 0
    assert seed_numba_cache(str(tmp_path / "absent"), str(cache)) == 0
    assert seed_numba_cache(str(tmp_path), None) == 0
    assert not cache.exists()


def test_seed_into_an_unwritable_cache_is_not_an_error(tmp_path: Path) -> None:
    seed = tmp_path / "seed"
    seed.mkdir()
    (seed / "k.nbi").write_bytes(b"index")
    blocker = tmp_path / "file"
    blocker.write_bytes(b"")  # a file where the cache directory should be
    assert seed_numba_cache(str(seed), str(blocker / "cache")) == 0
