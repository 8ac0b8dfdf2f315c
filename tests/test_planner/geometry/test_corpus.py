"""A sample of real robot and object meshes (``pybullet_data``, installed by the dev extra's
``pybullet``): no file crashes the loader or a plan, and a real service answers every upload
with 201 or 422, 201 exactly when the library loads the file. ``bench/corpus.py`` runs the same
on every file."""

from __future__ import annotations

import json
import random
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from planner import plan
from planner.errors import InputError, PlannerError
from planner.geometry.mesh import MeshInfo, load_mesh

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))

from live_server import LiveServer, shared_server  # noqa: E402

from bench.corpus import (  # noqa: E402
    corpus_files,
    package_dir,
    plan_problem,
    sample_files,
    upload,
)

#: files in the test sample (the benchmark takes all of them)
SAMPLE = 40
#: loaded sample files planned on
PLANS = 6


def _corpus_root() -> Path:
    root = package_dir()
    if root is None:
        pytest.fail("pybullet_data is missing: the dev extra installs it (pip install -e '.[dev]')")
    return root


@pytest.fixture(scope="module")
def sample() -> list[Path]:
    files = corpus_files(_corpus_root())
    assert len(files) > 1000, f"expected the >1000 meshes of pybullet_data; found {len(files)}"
    return sample_files(files, SAMPLE, seed=0)


@pytest.fixture(scope="module")
def loaded(sample: list[Path]) -> dict[Path, MeshInfo | InputError]:
    """Each sample file's MeshInfo or typed error; anything else fails here."""
    out: dict[Path, MeshInfo | InputError] = {}
    for path in sample:
        try:
            out[path] = load_mesh(path)
        except InputError as exc:
            out[path] = exc
    return out


def test_sample_covers_the_tricky_files(sample: list[Path]) -> None:
    """The shapes that broke or could break the loader are in the sample, not left to luck."""
    text = {p: p.read_bytes()[:200_000] for p in sample}
    assert any(b"mtllib" in t and t.count(b"\no ") > 1 for t in text.values())
    assert any(p.suffix.lower() == ".stl" for p in sample)
    assert sum(p.suffix.lower() == ".obj" for p in sample) >= 10


def test_no_file_of_the_sample_crashes_the_loader(loaded: dict[Path, object]) -> None:
    ok = [p for p, r in loaded.items() if isinstance(r, MeshInfo)]
    assert len(ok) >= 0.8 * len(loaded), {p.name: str(r) for p, r in loaded.items()}
    for result in loaded.values():
        if isinstance(result, MeshInfo):
            assert len(result.mesh.faces) >= 4 and result.torque_scale > 0


def test_plans_on_the_sample_do_not_crash(loaded: dict[Path, object]) -> None:
    meshes = sorted(p for p, r in loaded.items() if isinstance(r, MeshInfo))
    for k, path in enumerate(random.Random(0).sample(meshes, PLANS)):
        info = loaded[path]
        assert isinstance(info, MeshInfo)
        try:
            result = plan(info, **plan_problem(info, k))
        except PlannerError:
            continue  # typed: a refusal with a reason, not a crash
        json.dumps(result.to_dict(), allow_nan=False)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with shared_server(log_dir=tmp_path_factory.mktemp("corpus-server")) as s:
        yield s


def test_service_answers_every_upload_with_201_or_422(
    server: LiveServer, loaded: dict[Path, object]
) -> None:
    for path, result in loaded.items():
        status, body = upload(server.port, path)
        expected = 201 if isinstance(result, MeshInfo) else 422
        assert status == expected, (path, status, body)
        if status == 201:
            assert isinstance(result, MeshInfo)
            assert body["faces"] == len(result.mesh.faces)
            assert body["warnings"] == list(result.warnings)
        else:
            assert body["field"].startswith("mesh") and body["detail"], body
