"""Data derived from a mesh, built once for as long as the mesh object lives.

Keyed by the mesh object (weakly) and checked against its content hash, so a mesh edited in
place gets fresh data. Used for what costs more than the request that needs it: the fcl BVH of
:mod:`planner.geometry.collision` and the face bounds of
:func:`planner.geometry.contacts.snap_contacts`.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable
from typing import Any, TypeVar

import trimesh

T = TypeVar("T")

_CACHE: weakref.WeakKeyDictionary[trimesh.Trimesh, tuple[int, dict[str, Any]]] = (
    weakref.WeakKeyDictionary()
)
_LOCK = threading.Lock()


def derived(mesh: trimesh.Trimesh, name: str, build: Callable[[trimesh.Trimesh], T]) -> T:
    """``build(mesh)``, computed once per mesh content and ``name``."""
    key = hash(mesh)
    with _LOCK:
        hit = _CACHE.get(mesh)
        if hit is not None and hit[0] == key and name in hit[1]:
            value: T = hit[1][name]
            return value
    value = build(mesh)
    with _LOCK:
        hit = _CACHE.get(mesh)
        if hit is None or hit[0] != key:
            hit = (key, {})
            _CACHE[mesh] = hit
        hit[1][name] = value
    return value
