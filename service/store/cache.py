"""The mesh cache of the service: cleaned meshes by content id, bounded in bytes (LRU)."""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np


def mesh_id(vertices: np.ndarray, faces: np.ndarray) -> str:
    """Content id of a cleaned mesh: the same mesh (same cleaned arrays) gets the same id,
    whatever the file format it came in."""
    h = hashlib.sha256()
    v = np.ascontiguousarray(vertices, dtype="<f8")
    f = np.ascontiguousarray(faces, dtype="<i8")
    h.update(np.array(v.shape + f.shape, dtype="<i8").tobytes())
    h.update(v.tobytes())
    h.update(f.tobytes())
    return h.hexdigest()[:32]


@dataclass(frozen=True)
class StoredMesh:
    """A cleaned mesh as the workers need it (:func:`service.jobs.info_from_payload`)."""

    id: str
    payload: dict[str, Any]
    nbytes: int

    def summary(self) -> dict[str, Any]:
        p = self.payload
        return {
            "id": self.id,
            "vertices": len(p["vertices"]),
            "faces": len(p["faces"]),
            "watertight": bool(p["watertight"]),
            "volume": None if p["volume"] is None else float(p["volume"]),
            "center_of_mass": [float(x) for x in p["center_of_mass"]],
            "extents": [float(x) for x in p["extents"]],
            "warnings": list(p["warnings"]),
        }


def stored(payload: dict[str, Any], mesh_key: str | None = None) -> StoredMesh:
    key = mesh_key or mesh_id(payload["vertices"], payload["faces"])
    nbytes = int(payload["vertices"].nbytes + payload["faces"].nbytes) + 1024
    return StoredMesh(id=key, payload=payload, nbytes=nbytes)


class MeshCache:
    """LRU by bytes. Pinned entries (the demo mesh) are never evicted and not counted."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._items: OrderedDict[str, StoredMesh] = OrderedDict()
        self._pinned: dict[str, StoredMesh] = {}
        self._bytes = 0
        self._lock = threading.Lock()
        self.evictions = 0

    @property
    def nbytes(self) -> int:
        return self._bytes

    def __len__(self) -> int:
        return len(self._items) + len(self._pinned)

    @property
    def pinned(self) -> dict[str, StoredMesh]:
        """The pinned (built-in) meshes by id."""
        with self._lock:
            return dict(self._pinned)

    def items(self) -> list[StoredMesh]:
        """The cached (not pinned) meshes, least recently used first."""
        with self._lock:
            return list(self._items.values())

    def pin(self, mesh: StoredMesh) -> None:
        with self._lock:
            self._pinned[mesh.id] = mesh

    def get(self, key: str) -> StoredMesh | None:
        with self._lock:
            if key in self._pinned:
                return self._pinned[key]
            mesh = self._items.get(key)
            if mesh is not None:
                self._items.move_to_end(key)
            return mesh

    def put(self, mesh: StoredMesh) -> bool:
        """Store ``mesh`` (once per id). Returns False when it alone exceeds the bound."""
        with self._lock:
            if mesh.id in self._pinned:
                return True
            if mesh.id in self._items:
                self._items.move_to_end(mesh.id)
                return True
            if mesh.nbytes > self.max_bytes:
                return False
            self._items[mesh.id] = mesh
            self._bytes += mesh.nbytes
            while self._bytes > self.max_bytes and self._items:
                _, old = self._items.popitem(last=False)
                self._bytes -= old.nbytes
                self.evictions += 1
            return True

    def delete(self, key: str) -> bool:
        with self._lock:
            mesh = self._items.pop(key, None)
            if mesh is None:
                return False
            self._bytes -= mesh.nbytes
            return True
