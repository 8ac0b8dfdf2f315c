"""Whole-hand collision checks (planner.hands.check_hand): configurations checked per second.

A 20-link hand of primitives, built here with its own small forward kinematics (not the
library's loader): a wrist (a 4 cm cylinder), a palm (box), four fingers of four links each (a
capsule per phalanx, the last with a touching fingertip sphere) and a two-link thumb (capsules).
k configurations: the wrist on a random direction around the object (above the table), 3 to
8 cm outside its bounding sphere, the palm facing it, the fingers pointing up rather than down,
every finger joint flexed at random in [0, 1.1] rad; a table plane under the object; adjacent
links skipped. For box602 and torus1225 (planner.geometry.objects), k = 100 and 1,000, with
and without the bounding-sphere prefilter: the median time over ``--repeats`` runs,
configurations per second, and the share of free configurations (the same with and without
the prefilter: checked).

``--broadphase``: the object part alone (which shapes cross the object's surface, k = 1,000,
no fingertips) by python-fcl's DynamicAABBTreeCollisionManager over the hand's shapes against
the object's BVH, per configuration (transforms set, ``update()``, ``collide`` with contacts
to learn which shapes), against a bounding sphere per shape tested against the object's
bounding box in numpy and one ``fcl.collide`` per near shape (check_hand's way); the same hits
from both are checked.

Run: ``python bench/hand_collision.py [--repeats 5] [--seed 0] [--broadphase]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("BENCH_BLAS_THREADS", "1")

import fcl
import numpy as np

from planner.geometry.collision import Plane, mesh_collision_object
from planner.geometry.objects import box602, torus1225
from planner.hands import HandCollisionOptions, Shape, adjacent_pairs, check_hand

PHALANX = (0.045, 0.03, 0.025, 0.02)  # lengths, metres
RADIUS = 0.009


def _rx(angle: np.ndarray) -> np.ndarray:
    """(k, 4, 4) rotations about x."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((*angle.shape, 4, 4))
    out[..., 0, 0] = 1.0
    out[..., 1, 1], out[..., 1, 2], out[..., 2, 1], out[..., 2, 2] = c, -s, s, c
    out[..., 3, 3] = 1.0
    return out


def _shift(x: float, y: float, z: float) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def hand() -> tuple[list[tuple[int, Shape]], list[int], dict[int, tuple[tuple, float]]]:
    """Shapes (link, Shape), parents and touching fingertips of the 20-link hand. Link frames:
    a finger link's z runs along the phalanx from its joint."""
    shapes = [
        (0, Shape("cylinder", (0.035, 0.04), _shift(0.0, 0.0, -0.02))),
        (1, Shape("box", (0.045, 0.012, 0.05), _shift(0.0, 0.0, 0.05))),
    ]
    parents = [-1, 0]
    touching = {}
    for _ in range(4):
        for j, length in enumerate(PHALANX):
            link = len(parents)
            parents.append(1 if j == 0 else link - 1)
            shapes.append((link, Shape("capsule", (RADIUS, length), _shift(0, 0, length / 2))))
            if j == 3:
                touching[link] = ((0.0, 0.0, length), RADIUS)
    for j in range(2):
        link = len(parents)
        parents.append(1 if j == 0 else link - 1)
        shapes.append((link, Shape("capsule", (0.011, 0.04), _shift(0, 0, 0.02))))
    return shapes, parents, touching


def poses(rng: np.random.Generator, k: int, reach: float) -> np.ndarray:
    """(k, 20, 4, 4) link poses in the object frame (the object centred at the origin)."""
    direction = rng.normal(size=(k, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    direction[:, 2] = np.abs(direction[:, 2])  # from above the table
    wrist = np.zeros((k, 4, 4))
    # the palm's z (the fingers' direction) across, its -y (the palm's face) towards the object
    y = direction
    helper = np.where(np.abs(y[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    z = np.cross(helper, y)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    z *= np.where(z[:, 2:] < 0.0, -1.0, 1.0)  # the fingers point up rather than down
    x = np.cross(y, z)
    wrist[:, :3, 0], wrist[:, :3, 1], wrist[:, :3, 2] = x, y, z
    wrist[:, :3, 3] = direction * (reach + rng.uniform(0.03, 0.08, (k, 1))) - 0.05 * z
    wrist[:, 3, 3] = 1.0
    out = np.empty((k, 20, 4, 4))
    out[:, 0] = wrist
    out[:, 1] = wrist  # the palm is fixed to the forearm
    link = 2
    for finger in range(4):
        parent = wrist @ _shift(-0.0345 + 0.023 * finger, 0.0, 0.1)
        for length in PHALANX:
            out[:, link] = parent @ _rx(rng.uniform(0.0, 1.1, k))
            parent = out[:, link] @ _shift(0.0, 0.0, length)
            link += 1
    parent = wrist @ _shift(0.065, 0.0, 0.03)  # beside the palm
    for _ in range(2):
        out[:, link] = parent @ _rx(rng.uniform(0.0, 0.8, k))
        parent = out[:, link] @ _shift(0.0, 0.0, 0.04)
        link += 1
    return out


def _geometry(shape: Shape):  # type: ignore[no-untyped-def]
    size = shape.size
    if shape.kind == "box":
        return fcl.Box(*(2 * x for x in size))
    if shape.kind == "sphere":
        return fcl.Sphere(size[0])
    return {"cylinder": fcl.Cylinder, "capsule": fcl.Capsule}[shape.kind](*size)


def _radius(shape: Shape) -> float:
    size = shape.size
    if shape.kind == "box":
        return float(np.linalg.norm(size))
    if shape.kind == "cylinder":
        return float(np.hypot(size[0], size[1] / 2))
    return float(size[0] + (size[1] / 2 if shape.kind == "capsule" else 0.0))


def _by_manager(world: np.ndarray, target, geometries: list) -> np.ndarray:  # type: ignore[no-untyped-def]
    """(k, S) shapes crossing the object: fcl's broad-phase manager per configuration."""
    which = {id(g): n for n, g in enumerate(geometries)}
    objects = [fcl.CollisionObject(g, fcl.Transform()) for g in geometries]
    tree = fcl.DynamicAABBTreeCollisionManager()
    tree.registerObjects(objects)
    tree.setup()
    hits = np.zeros(world.shape[:2], dtype=bool)
    request = fcl.CollisionRequest(num_max_contacts=100, enable_contact=True)
    for i in range(len(world)):
        for n, obj in enumerate(objects):
            obj.setTransform(fcl.Transform(world[i, n, :3, :3], world[i, n, :3, 3]))
        tree.update()
        data = fcl.CollisionData(request=request)
        tree.collide(target, data, fcl.defaultCollisionCallback)
        for contact in data.result.contacts:
            for g in (contact.o1, contact.o2):
                if id(g) in which:
                    hits[i, which[id(g)]] = True
    return hits


def _by_prefilter(world, target, geometries, radius, bounds):  # type: ignore[no-untyped-def]
    """(k, S) shapes crossing the object: bounding spheres against its bounding box, then one
    fcl collide per near shape."""
    lo, hi = bounds
    centres = world[..., :3, 3]
    gap = np.linalg.norm(np.maximum(np.maximum(lo - centres, centres - hi), 0), axis=-1)
    hits = np.zeros(world.shape[:2], dtype=bool)
    request = fcl.CollisionRequest()
    for n, g in enumerate(geometries):
        obj = fcl.CollisionObject(g, fcl.Transform())
        for i in np.flatnonzero(gap[:, n] <= radius[n]):
            obj.setTransform(fcl.Transform(world[i, n, :3, :3], world[i, n, :3, 3]))
            hits[i, n] = fcl.collide(obj, target, request) > 0
    return hits


def broadphase(repeats: int, seed: int) -> None:
    """The object part by fcl's broad-phase manager against the numpy prefilter."""
    shapes, _, _ = hand()
    geometries = [_geometry(s) for _, s in shapes]
    radius = np.array([_radius(s) for _, s in shapes])
    k = 1000
    print(f"{'object':<10} {'k':>5} {'method':>10} {'median s':>9} {'hit configs':>11}")
    for name, mesh in (("box602", box602()), ("torus1225", torus1225())):
        bounds = np.asarray(mesh.bounds)
        links = poses(np.random.default_rng(seed), k, float(np.linalg.norm(np.ptp(bounds, 0)) / 2))
        world = np.stack([links[:, link] @ s.pose for link, s in shapes], axis=1)  # (k, S, 4, 4)
        target = mesh_collision_object(mesh)
        answers = []
        for label in ("manager", "prefilter"):
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                if label == "manager":
                    answers.append(_by_manager(world, target, geometries))
                else:
                    answers.append(_by_prefilter(world, target, geometries, radius, bounds))
                times.append(time.perf_counter() - start)
            median = statistics.median(times)
            print(f"{name:<10} {k:>5} {label:>10} {median:>9.3f} {answers[-1].any(1).sum():>11}")
        assert np.array_equal(answers[0], answers[-1]), "the two ways found different hits"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--broadphase", action="store_true")
    args = parser.parse_args()
    if args.broadphase:
        broadphase(args.repeats, args.seed)
        return
    shapes, parents, touching = hand()
    skip = adjacent_pairs(parents)
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    print(f"{'object':<10} {'k':>5} {'prefilter':>9} {'median s':>9} {'configs/s':>10} {'free':>6}")
    for name, mesh in (("box602", box602()), ("torus1225", torus1225())):
        lo, hi = mesh.bounds
        reach = float(np.linalg.norm(hi - lo) / 2)
        table = Plane((0.0, 0.0, float(lo[2])), (0.0, 0.0, 1.0))
        check_hand(shapes, poses(np.random.default_rng(1), 2, reach), mesh)  # builds the BVH
        for k in (100, 1000):
            links = poses(np.random.default_rng(args.seed), k, reach)
            verdicts = []
            for prefilter in (True, False):
                options = HandCollisionOptions(prefilter=prefilter)
                times = []
                for _ in range(args.repeats):
                    start = time.perf_counter()
                    report = check_hand(shapes, links, mesh, [table], touching, skip, options)
                    times.append(time.perf_counter() - start)
                verdicts.append(report.free)
                median = statistics.median(times)
                print(
                    f"{name:<10} {k:>5} {'on' if prefilter else 'off':>9} {median:>9.3f} "
                    f"{k / median:>10.0f} {report.free.mean():>6.2f}"
                )
            assert np.array_equal(verdicts[0], verdicts[1]), "the prefilter changed a verdict"
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
