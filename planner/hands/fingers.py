"""The fingers of a hand, found in its kinematic tree, and their fingertip spheres.

The rules (docs/library/hands.md):

- **A finger** is a chain of movable joints from the palm to a leaf: walking up from each leaf
  joint (a joint without child joints), its joints are those met before a joint (or the root)
  that carries more than one leaf. A hand needs at least two fingers; joints shared by several
  fingers (a wrist) belong to none.
- **The palm** is the last link shared by every finger's path from the root.
- **The name** is the longest common prefix of the finger's joint names with trailing digits
  and separators (``_ - . :`` and spaces) removed, then a trailing joint marker (``joint``,
  ``jnt`` or ``j`` after a separator, a capital ``J`` after a capital) and separators again,
  when the finger has two or more joints and that name is non-empty and unique among the
  fingers (``th_0 .. th_3`` and ``th_j0 .. th_j3`` give ``th``, ``rh_THJ1 .. rh_THJ5``
  ``rh_TH``); otherwise the name of its tip link.
- **The fingertip** sphere, unless given: on the finger's tip link (the link carried by its last
  joint that has collision shapes, the deepest such one), from each shape: a sphere is itself; a
  capsule or cylinder gives the sphere of its radius centred on its far end (the end of its axis
  farther from the link's origin); a box (and a mesh, through the box bounding its vertices in
  its own frame) gives the sphere of radius the smaller of its two short half sides, inscribed
  at its far end along its long side. Of several shapes, the one whose sphere centre is farthest
  from the link's origin.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import numpy as np

from planner._types import FloatArray
from planner.errors import InputError
from planner.hands.model import Finger, Fingertip, Joint, Link
from planner.hands.shapes import Shape

_SEPARATORS = "_-.: 0123456789"
#: a joint marker at the end of a prefix: ``joint``, ``jnt`` or ``j`` after a separator (or
#: alone), or a capital ``J`` after a capital (``THJ``)
_MARKER = re.compile(r"(?:(?:^|(?<=[_\-.: ]))(?i:joint|jnt|j)|(?<=[A-Z])J)$")


def _finger_name(prefix: str) -> str:
    """A prefix without trailing digits, separators and joint marker (``th_j`` gives ``th``)."""
    bare = prefix.rstrip(_SEPARATORS)
    return _MARKER.sub("", bare).rstrip(_SEPARATORS)


def _chains(joints: Sequence[Joint]) -> list[list[int]]:
    """Each finger's joint indices from the palm out, in the order of their first joint."""
    children: dict[int, list[int]] = {i: [] for i in range(-1, len(joints))}
    for i, joint in enumerate(joints):
        children[joint.parent].append(i)
    leaves_below = [0] * len(joints)
    for i in reversed(range(len(joints))):
        leaves_below[i] = sum(leaves_below[c] for c in children[i]) or 1
    chains = []
    for leaf in (i for i in range(len(joints)) if not children[i]):
        chain = [leaf]
        while joints[chain[-1]].parent >= 0 and leaves_below[joints[chain[-1]].parent] == 1:
            chain.append(joints[chain[-1]].parent)
        chains.append(chain[::-1])
    return sorted(chains)


def _common_prefix(names: list[str]) -> str:
    """The longest string every one of ``names`` starts with (characters, not path parts)."""
    first, last = min(names), max(names)
    n = 0
    while n < min(len(first), len(last)) and first[n] == last[n]:
        n += 1
    return first[:n]


def _names(chains: list[list[int]], joints: Sequence[Joint], tips: list[str]) -> list[str]:
    prefixes = []
    for chain in chains:
        names = [joints[i].name for i in chain]
        prefixes.append(_finger_name(_common_prefix(names)) if len(names) > 1 else "")
    return [
        p if p and prefixes.count(p) == 1 and p not in tips else tip
        for p, tip in zip(prefixes, tips, strict=True)
    ]


def _far_sphere(shape: Shape) -> tuple[FloatArray, float]:
    """The fingertip sphere a shape gives (centre in the link's frame, radius)."""
    rot, trans = shape.pose[:3, :3], shape.pose[:3, 3]
    if shape.kind == "sphere":
        return trans.copy(), shape.size[0]
    if shape.kind in ("capsule", "cylinder"):
        radius, length = shape.size
        ends = [rot @ [0.0, 0.0, s * length / 2.0] + trans for s in (1.0, -1.0)]
        return max(ends, key=lambda e: float(np.linalg.norm(e))), radius
    if shape.kind == "box":
        centre, half = np.zeros(3), np.array(shape.size)
    else:
        assert shape.vertices is not None
        low, high = shape.vertices.min(axis=0), shape.vertices.max(axis=0)
        centre, half = (low + high) / 2.0, np.maximum((high - low) / 2.0, 1e-9)
    long = int(np.argmax(half))
    radius = float(min(half[a] for a in range(3) if a != long))
    ends = []
    for s in (1.0, -1.0):
        local = centre.copy()
        local[long] += s * max(half[long] - radius, 0.0)
        ends.append(rot @ local + trans)
    return max(ends, key=lambda e: float(np.linalg.norm(e))), radius


def derived_fingertip(links: Sequence[Link], joint: int) -> Fingertip | None:
    """The fingertip sphere of the chain ending at ``joint`` by the rule above, or ``None``
    when no link it carries has collision shapes."""
    carried = [link for link in links if link.joint == joint and link.shapes]
    if not carried:
        return None
    tip = carried[-1]  # links come parents first: the deepest one
    centre, radius = max(
        (_far_sphere(s) for s in tip.shapes), key=lambda cr: float(np.linalg.norm(cr[0]))
    )
    return Fingertip(tip.name, (float(centre[0]), float(centre[1]), float(centre[2])), radius)


def _given_tip(
    name: str, spec: object, links: Sequence[Link], chain: list[int], default: str
) -> Fingertip:
    """A fingertip from ``fingertips[name]`` = ``{"link"?, "offset", "radius"}``."""
    field = f"fingertips.{name}"
    if not isinstance(spec, Mapping) or not {"offset", "radius"} <= set(spec):
        raise InputError(field, f"expected {{'link', 'offset', 'radius'}}; got {spec!r}")
    if set(spec) - {"link", "offset", "radius"}:
        raise InputError(field, f"unknown keys {sorted(set(spec) - {'link', 'offset', 'radius'})}")
    link_name = spec.get("link", default)
    found = [link for link in links if link.name == link_name]
    if not found:
        raise InputError(f"{field}.link", f"no link {link_name!r} in the hand")
    if found[0].joint not in chain:
        raise InputError(f"{field}.link", f"link {link_name!r} is not moved by finger {name!r}")
    try:
        offset = np.asarray(spec["offset"], dtype=float)
        radius = float(spec["radius"])
    except (TypeError, ValueError) as exc:
        raise InputError(field, f"offset and radius must be numbers; got {spec!r}") from exc
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise InputError(f"{field}.offset", f"expected 3 finite numbers; got {spec['offset']!r}")
    if not (np.isfinite(radius) and radius > 0):
        raise InputError(f"{field}.radius", f"expected a positive number; got {spec['radius']!r}")
    return Fingertip(str(link_name), (float(offset[0]), float(offset[1]), float(offset[2])), radius)


def _palm(links: Sequence[Link], chains: list[list[int]]) -> str:
    """The last link on every finger's path from the root."""
    by_name = {link.name: link for link in links}
    paths = []
    for chain in chains:
        # the link the first joint hangs from: the parent of a link it carries directly
        carried = next(link for link in links if link.joint == chain[0])
        path: list[str] = []
        node = carried.parent
        while node is not None:
            path.append(node)
            node = by_name[node].parent
        paths.append(path[::-1])
    common = paths[0]
    for path in paths[1:]:
        n = 0
        while n < min(len(common), len(path)) and common[n] == path[n]:
            n += 1
        common = common[:n]
    return common[-1] if common else links[0].name


def find_fingers(
    joints: Sequence[Joint],
    links: Sequence[Link],
    fingertips: Mapping[str, object] | None = None,
) -> tuple[tuple[Finger, ...], str]:
    """The hand's fingers and its palm by the rules above.

    Parameters
    ----------
    joints, links
        The hand's movable joints (parents first) and links (parents first).
    fingertips
        ``{finger name: {"link": name (default: the tip link), "offset": (3,) metres in that
        link's frame, "radius": metres}}`` replacing the derived spheres.

    Returns
    -------
    fingers, palm
    """
    chains = _chains(joints)
    if len(chains) < 2:
        raise InputError(
            "path",
            f"the model has no fingers: a hand needs at least two chains of movable joints "
            f"branching from a palm; found {len(chains)}",
        )
    derived = [derived_fingertip(links, chain[-1]) for chain in chains]
    tip_links = [
        d.link if d else next(link.name for link in links if link.joint == chain[-1])
        for d, chain in zip(derived, chains, strict=True)
    ]
    names = _names(chains, joints, tip_links)
    given = dict(fingertips or {})
    unknown = sorted(set(given) - set(names))
    if unknown:
        raise InputError("fingertips", f"no finger {unknown[0]!r}; the fingers are {names}")
    fingers = []
    for name, chain, tip, tip_link in zip(names, chains, derived, tip_links, strict=True):
        if name in given:
            tip = _given_tip(name, given[name], links, chain, tip_link)
        elif tip is None:
            raise InputError(
                "fingertips",
                f"finger {name!r}: its tip link {tip_link!r} has no collision geometry; give "
                f"its fingertip sphere in fingertips",
            )
        fingers.append(Finger(name, tuple(joints[i].name for i in chain), tip))
    return tuple(fingers), _palm(links, chains)
