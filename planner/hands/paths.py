"""Mesh files of a hand model, resolved inside the model's folder and never outside it.

A URDF collision mesh's ``filename`` and an MJCF mesh asset's ``file`` are resolved before any
parser opens them:

- ``package://pkg/rest`` is ``FOLDER/pkg/rest`` if that file exists, else ``FOLDER/rest``
  (the model's folder stands for every package: a lab's ``hand_description/urdf/hand.urdf``
  with ``package://hand_description/meshes/x.stl`` needs its meshes under ``urdf/``, or the
  URDF moved to the package's top folder);
- ``file://`` and absolute paths are taken as they are, relative ones from the model's folder
  (an MJCF's from its ``compiler meshdir`` or ``assetdir`` there);

where FOLDER is the folder of the model file. A path that resolves (symbolic links followed)
outside FOLDER, or to no file, is an :class:`~planner.errors.InputError` on field ``mesh``
naming the link and the file. The XML is rewritten with the resolved absolute paths, and its
visual elements dropped, so the parser opens nothing else.

A URDF ``<capsule radius length>`` (the extension several hand models use; urdfdom reads no
capsule) reaches the parser as a cylinder and :mod:`planner.hands.load` makes it a capsule
again.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from planner.errors import InputError


def _candidates(reference: str, folder: Path, base: Path) -> list[Path]:
    if reference.startswith("package://"):
        rest = reference[len("package://") :]
        tail = rest.split("/", 1)[1] if "/" in rest else rest
        return [folder / rest, folder / tail]
    if reference.startswith("file://"):
        reference = reference[len("file://") :]
    path = Path(reference)
    return [path if path.is_absolute() else base / path]


def resolve_mesh(reference: str, folder: Path, link: str, base: Path | None = None) -> Path:
    """The file ``reference`` names, inside ``folder`` (resolved), for ``link``.

    Parameters
    ----------
    reference
        The file name as written in the model.
    folder
        The model's folder, already resolved.
    link
        The link (or asset) it belongs to, for the error message.
    base
        The folder relative paths start from (``folder`` by default).
    """
    tried = []
    for candidate in _candidates(reference, folder, base or folder):
        resolved = candidate.resolve()
        if not resolved.is_relative_to(folder):
            raise InputError(
                "mesh",
                f"link {link!r}: mesh file {reference!r} resolves to {resolved}, outside the "
                f"model's folder {folder}",
            )
        if resolved.is_file():
            return resolved
        tried.append(str(resolved))
    raise InputError("mesh", f"link {link!r}: mesh file {reference!r} not found (tried {tried})")


def rewrite_urdf(root: ET.Element, folder: Path) -> dict[str, list[str]]:
    """Resolve every collision mesh of a URDF tree in place; drop its visual elements and the
    collision elements' names; hand each ``<capsule>`` (an extension urdfdom does not read) to
    the parser as a ``<cylinder>`` of the same radius and length.

    Returns
    -------
    dict
        Per link, the kinds of its collision geometries in file order (``"capsule"``, ...).
    """
    kinds: dict[str, list[str]] = {}
    for link in root.iter("link"):
        name = link.get("name", "?")
        for visual in link.findall("visual"):
            link.remove(visual)
        for collision in link.findall("collision"):
            collision.attrib.pop("name", None)
            element = collision.find("geometry")
            geometry = list(element) if element is not None else []
            kinds.setdefault(name, []).append(geometry[0].tag if geometry else "")
            for capsule in collision.iterfind("geometry/capsule"):
                capsule.tag = "cylinder"
        for mesh in link.iterfind("collision/geometry/mesh"):
            reference = mesh.get("filename")
            if not reference:
                raise InputError("mesh", f"link {name!r}: a collision mesh without a filename")
            mesh.set("filename", str(resolve_mesh(reference, folder, name)))
    return kinds


def rewrite_mjcf(root: ET.Element, folder: Path) -> dict[str, list[str]]:
    """Resolve every mesh asset of an MJCF tree in place (``compiler meshdir``/``assetdir``
    folded in); an ``<include>`` is refused (merge the files first)."""
    if root.find(".//include") is not None:
        raise InputError("path", "MJCF <include> is not supported: merge the files into one")
    base = folder
    for compiler in root.iter("compiler"):
        meshdir = compiler.attrib.pop("meshdir", None)
        assetdir = compiler.attrib.pop("assetdir", None)
        if meshdir or assetdir:
            base = folder / str(meshdir or assetdir)  # meshdir wins over assetdir
    users: dict[str, str] = {}
    for body in root.iter("body"):
        for geom in body.findall("geom"):
            if geom.get("mesh"):
                users.setdefault(geom.get("mesh", ""), body.get("name", "?"))
    for mesh in root.iter("mesh"):
        reference = mesh.get("file")
        if reference is None:
            continue
        asset = mesh.get("name") or Path(reference).stem
        link = users.get(asset, f"mesh asset {asset}")
        mesh.set("file", str(resolve_mesh(reference, folder, link, base)))
    return {}
