"""Small hand models for the hand tests, written as URDF text, and the bridge to Pinocchio's
own configuration vector (the independent computation the tests compare with).

A plain helper module (like ``doc_pages``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner import Hand


def pin_configuration(model: object, hand: Hand, q: np.ndarray) -> np.ndarray:
    """Pinocchio's ``q`` for our configuration ``q`` (dof,): joint ``i`` is Pinocchio's joint
    ``i + 1``, matched by name; a continuous joint is ``(cos, sin)``."""
    out = np.zeros(model.nq)  # type: ignore[attr-defined]
    for value, joint in zip(q, hand.joints, strict=True):
        jid = model.getJointId(joint.name)  # type: ignore[attr-defined]
        jm = model.joints[jid]  # type: ignore[attr-defined]
        if jm.nq == 2:
            out[jm.idx_q : jm.idx_q + 2] = np.cos(value), np.sin(value)
        else:
            out[jm.idx_q] = value
    return out


def random_configurations(hand: Hand, k: int, seed: int) -> np.ndarray:
    """(k, dof) configurations uniform within the limits."""
    return np.random.default_rng(seed).uniform(hand.lower, hand.upper, (k, hand.dof))


def _link(name: str, geometry: str = "") -> str:
    body = f"<collision><geometry>{geometry}</geometry></collision>" if geometry else ""
    return f'<link name="{name}">{body}</link>'


def _joint(name: str, parent: str, child: str, kind: str = "revolute", extra: str = "") -> str:
    limit = '<limit lower="-1" upper="1.2" effort="2" velocity="1"/>' if kind != "fixed" else ""
    if kind == "continuous":
        limit = ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0.01 0.02 0.03" rpy="0.1 0.2 0.3"/>{extra}{limit}</joint>'
    )


def two_finger_urdf(
    *,
    tip: str = '<sphere radius="0.01"/>',
    middle_kind: str = "revolute",
    names: tuple[str, str] = ("a", "b"),
    mesh: str = "",
) -> str:
    """A palm and two fingers of three joints (``{name}_j0 .. _j2``, unaligned axes), the
    second finger's middle joint of kind ``middle_kind``, each tip link with ``tip``; a fixed
    sensor link on the palm; ``mesh`` as the palm's second collision geometry."""
    parts = ['<robot name="two">', _link("palm", '<box size="0.02 0.05 0.06"/>')]
    if mesh:
        parts[-1] = (
            '<link name="palm"><collision><geometry><box size="0.02 0.05 0.06"/></geometry>'
            f"</collision><collision><geometry>{mesh}</geometry></collision></link>"
        )
    parts += [_link("sensor"), _joint("sensor_mount", "palm", "sensor", "fixed")]
    for n, finger in enumerate(names):
        parent = "palm"
        for j in range(3):
            child = f"{finger}_l{j}"
            kind = middle_kind if (n == 1 and j == 1) else "revolute"
            axis = '<axis xyz="0.3 -0.5 0.8"/>' if j != 1 else '<axis xyz="0 1 0"/>'
            geometry = tip if j == 2 else '<capsule radius="0.008" length="0.03"/>'
            parts += [_link(child, geometry), _joint(f"{finger}_j{j}", parent, child, kind, axis)]
            parent = child
    parts.append("</robot>")
    return "\n".join(parts)


def write(folder: Path, text: str, name: str = "hand.urdf") -> Path:
    path = folder / name
    path.write_text(text)
    return path
