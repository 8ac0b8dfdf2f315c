"""Find the demo hand's pose on the demo object (run once; its output is committed as
``planner.hands.demo.DEMO_HAND_WRIST`` / ``DEMO_HAND_JOINTS``).

Three fingertips on the demo contacts (``DEMO_CONTACT_VERTICES`` of ``torus1225``): wrist poses
are sampled around the contacts (seeded), each assignment of three fingers to the three
contacts is solved with the planner's own IK (``planner.solve_ik``) for all the wrist samples at
once, and of the poses where all three fingertips reach, the one with the largest clearance of
every other part of the hand (palm, links, the fourth finger) from the torus (its exact signed
distance) and the table below it, and between the fingers, is printed.

    python bench/demo_hand_pose.py [--samples N]
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from planner import DEMO_CONTACT_VERTICES, Hand, demo_hand, forward_kinematics, solve_ik, torus1225

MAJOR, MINOR = 0.05, 0.02
TABLE = -MINOR  # the table touches the torus's lowest point


def torus_distance(points: np.ndarray) -> np.ndarray:
    """Signed distance (metres) of points (..., 3) from the torus's surface."""
    ring = np.hypot(points[..., 0], points[..., 1]) - MAJOR
    return np.hypot(ring, points[..., 2]) - MINOR


def torus_normals(index: np.ndarray) -> np.ndarray:
    """Exact outward normals at the 35 x 35 grid's vertices."""
    u = 2 * np.pi * (index // 35) / 35
    v = 2 * np.pi * (index % 35) / 35
    return np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)], -1)


def random_rotations(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return quat, rotation_matrices(quat)


def rotation_matrices(quat: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations of unit quaternions (n, 4) w x y z."""
    w, x, y, z = quat.T
    rot = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        1,
    )
    return rot


def _samples(hand: Hand, link_index: int, skip_tip: bool) -> tuple[np.ndarray, np.ndarray]:
    """Points (p, 3) in a link's frame and their radii (p,) covering its shapes (without the
    fingertip sphere with ``skip_tip``: it touches)."""
    pts, radii = [], []
    tips = [f.tip for f in hand.fingers if f.tip.link == hand.links[link_index].name]
    for shape in hand.links[link_index].shapes:
        at_tip = tips and np.allclose(shape.pose[:3, 3], tips[0].offset)
        if skip_tip and shape.kind == "sphere" and at_tip:
            continue
        if shape.kind == "box":
            axes = [np.linspace(-h, h, 5) for h in shape.size]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
            local, r = grid, np.zeros(len(grid))
        elif shape.kind == "sphere":
            local, r = np.zeros((1, 3)), np.full(1, shape.size[0])
        else:
            rad, length = shape.size
            z = np.linspace(-length / 2, length / 2, 7)
            local = np.stack([np.zeros(7), np.zeros(7), z], -1)
            r = np.full(7, rad)
        pts.append(local @ shape.pose[:3, :3].T + shape.pose[:3, 3])
        radii.append(r)
    return np.concatenate(pts), np.concatenate(radii)


def margins(
    hand: Hand, q: np.ndarray, rot: np.ndarray, pos: np.ndarray, touching: tuple[str, ...]
) -> np.ndarray:
    """The smallest clearance (metres) of the hand's non-touching parts for each pose."""
    poses = forward_kinematics(hand, q)  # (k, L, 4, 4) root frame
    finger_of = {}
    for f in hand.fingers:
        for link in hand.links:
            if link.joint >= 0 and hand.joints[link.joint].name in f.joints:
                finger_of[link.name] = f.name
    worst = np.full(len(q), np.inf)
    by_finger: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for li, link in enumerate(hand.links):
        if not link.shapes:
            continue
        finger = finger_of.get(link.name)
        touches = finger in touching and link.name == hand.finger(finger).tip.link
        local, r = _samples(hand, li, touches)
        world = np.einsum("kab,pb->kpa", poses[:, li, :3, :3], local) + poses[:, li, None, :3, 3]
        obj = np.einsum("kab,kpb->kpa", rot, world) + pos[:, None, :]
        clear = torus_distance(obj) - r
        worst = np.minimum(worst, clear.min(axis=1))
        worst = np.minimum(worst, (obj[..., 2] - r - TABLE).min(axis=1))
        if finger:
            by_finger.setdefault(finger, []).append((obj, r))
    for a, b in itertools.combinations(sorted(by_finger), 2):
        pa = np.concatenate([o for o, _ in by_finger[a]], 1)
        ra = np.concatenate([r for _, r in by_finger[a]])
        pb = np.concatenate([o for o, _ in by_finger[b]], 1)
        rb = np.concatenate([r for _, r in by_finger[b]])
        gap = np.linalg.norm(pa[:, :, None] - pb[:, None], axis=-1) - ra[:, None] - rb[None]
        worst = np.minimum(worst, gap.min(axis=(1, 2)))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--samples", type=int, default=20000)
    args = parser.parse_args()
    hand = demo_hand()
    mesh = torus1225()
    index = np.array(DEMO_CONTACT_VERTICES)
    radius = hand.fingers[0].tip.radius
    centres = np.asarray(mesh.vertices)[index] + radius * torus_normals(index)
    rng = np.random.default_rng(0)
    quat, rot = random_rotations(rng, args.samples)
    gather = np.array([0.07, 0.0, 0.12])  # where the fingertips meet, in the palm's frame
    pos = centres.mean(0) - rot @ gather + rng.normal(0.0, 0.02, (args.samples, 3))
    best: tuple[float, tuple | None] = (-np.inf, None)
    for chosen in itertools.permutations(hand.finger_names, 3):
        q = np.repeat(hand.neutral()[None], args.samples, 0)
        ok = np.ones(args.samples, dtype=bool)
        for finger, centre in zip(chosen, centres, strict=True):
            local = np.einsum("kba,kb->ka", rot, centre - pos)  # into each root frame
            res = solve_ik(hand, finger, local)
            cols = [hand.joint_index(j) for j in hand.finger(finger).joints]
            q[:, cols] = res.q[:, cols]
            ok &= res.converged
        where = np.flatnonzero(ok)
        if len(where) == 0:
            print(f"{chosen}: no pose reaches all three")
            continue
        m = margins(hand, q[where], rot[where], pos[where], chosen)
        k = int(np.argmax(m))
        print(f"{chosen}: {len(where)} poses reach, best clearance {m[k] * 1000:.2f} mm")
        if m[k] > best[0]:
            best = (float(m[k]), (chosen, quat[where[k]], pos[where[k]], q[where[k]]))
    assert best[1] is not None, "no pose found"
    chosen, qw, p, q = best[1]
    # the fingertips onto the contacts to 0.1 micrometre (the search used IK_TOLERANCE)
    p, qw = np.round(p, 6), np.round(qw, 6)  # the constants as printed
    qw = qw / np.linalg.norm(qw)
    wrist = (tuple(float(x) for x in p), tuple(float(x) for x in qw))
    for finger, centre in zip(chosen, centres, strict=True):
        res = solve_ik(hand, finger, [centre], base=q, wrist=wrist, tolerance=1e-7)
        assert res.converged[0], finger
        cols = [hand.joint_index(j) for j in hand.finger(finger).joints]
        q[cols] = res.q[0, cols]
    refined = margins(hand, q[None], rotation_matrices(qw[None]), p[None], chosen)
    best = (float(refined[0]), best[1])
    print(f"\nplaced fingers (contacts {DEMO_CONTACT_VERTICES}): {chosen}")
    print(f"DEMO_HAND_WRIST = ({tuple(round(float(x), 6) for x in p)},")
    print(f"    {tuple(round(float(x), 6) for x in qw)})")
    joints = {n: round(float(v), 9) for n, v in zip(hand.joint_names, q, strict=True)}
    print(f"DEMO_HAND_JOINTS = {joints}")
    print(f"clearance {best[0] * 1000:.2f} mm")


if __name__ == "__main__":
    main()
