"""The hand-aware plan on the demo and the benchmark objects, beside the fingertip plan (issue 23).

For each object (the demo, ``torus1225`` with ``DEMO_HAND_WRIST`` / ``DEMO_HAND_JOINTS``, and
the Table I objects ``box602``, ``icosphere642``, ``cylinder546`` with the demo hand placed by
:func:`find_pose`, stored in :data:`POSES`), a table under the object, the thumb planned and
``ff``, ``mf``, ``rf`` placed: how many force-closure candidates there are, how many the thumb
reaches by IK, how many it reaches with the whole hand collision free, the time of each stage
of ``plan(hand=...)`` (its ``timings_ms`` names), and its wall time beside, on the same fixed
contacts (the placed fingertips),

* the fingertip plan: ``plan(contacts, finger=FingerModel(radius=<the thumb's tip radius>))``,
  today's finger model (a sphere and a capsule along the normal), the issue's comparison;
* ``plan(contacts)`` without a finger model.

Medians of ``--runs``, warm, each mesh loaded once (a ``MeshInfo``), the three plans
alternating in one run. Then IK over 10,000 reachable thumb targets (fingertip centres of seeded
random configurations), median of ``--runs``.

    python bench/hand.py [--runs 5] [--objects torus1225,box602,...] [--json PATH]
    python bench/hand.py --find-poses [--samples 4000]   # prints POSES (run once)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import fcl
import numpy as np
import trimesh
from _targets import print_targets, write_json

from planner import (
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    DegenerateContactsError,
    FingerModel,
    Hand,
    HandPose,
    InputError,
    MeshInfo,
    Plane,
    check_hand,
    demo_hand,
    fingertip_centres,
    forward_kinematics,
    mesh_from_arrays,
    plan,
    solve_ik,
)
from planner.geometry.collision import inside_from_nearest, mesh_collision_object
from planner.geometry.objects import benchmark_objects
from planner.hands.kinematics import wrist_matrix
from planner.hands.pose import link_shapes, skipped_pairs, touching_spheres

GOAL_RATIO = 3.0
GOAL_IK_MS = 50.0
PLACED = ("ff", "mf", "rf")
STAGES = ("snap", "candidates", "force_closure", "collisions", "ranking", "details")

#: the demo hand on the benchmark objects (a table under each), found by
#: ``python bench/hand.py --find-poses --samples 4000`` (:func:`find_pose`, seed 0): wrist
#: (position, metres; quaternion w x y z) and joint angles (radians); ff, mf, rf touch the
#: object, the thumb is straight
POSES: dict[str, tuple[tuple[tuple[float, ...], tuple[float, ...]], dict[str, float]]] = {
    # 1124 of 4000 samples reach, 101 free and touching; 5 thumb grasps, clearance 4.54 mm
    "box602": (
        ((0.120578, 0.088804, 0.046425), (-0.068264, -0.205948, -0.611907, 0.760589)),
        {
            "ff_0": -0.013400537,
            "ff_1": 0.538509732,
            "ff_2": 0.915374688,
            "ff_3": 0.083955042,
            "mf_0": -0.012910126,
            "mf_1": 0.527904384,
            "mf_2": 0.850165461,
            "mf_3": 0.138574136,
            "rf_0": 0.013363556,
            "rf_1": 0.572547098,
            "rf_2": 0.756586892,
            "rf_3": 0.443818958,
            "th_0": 0.0,
            "th_1": 0.0,
            "th_2": 0.0,
            "th_3": 0.0,
        },
    ),
    # 1086 of 4000 samples reach, 111 free and touching; 70 thumb grasps, clearance 10.30 mm
    "icosphere642": (
        ((0.148223, -0.041113, 0.027926), (0.253924, -0.498406, -0.510373, 0.653172)),
        {
            "ff_0": 0.040336933,
            "ff_1": 0.605398466,
            "ff_2": 0.485537079,
            "ff_3": 0.530469598,
            "mf_0": -0.032401097,
            "mf_1": 0.582842608,
            "mf_2": 0.579125916,
            "mf_3": 0.388071932,
            "rf_0": 0.056839218,
            "rf_1": 0.709500129,
            "rf_2": 0.343296917,
            "rf_3": 0.943205219,
            "th_0": 0.0,
            "th_1": 0.0,
            "th_2": 0.0,
            "th_3": 0.0,
        },
    ),
    # 1257 of 4000 samples reach, 96 free and touching; 33 thumb grasps, clearance 7.74 mm
    "cylinder546": (
        ((-0.011438, 0.151247, 0.065136), (-0.501681, -0.111684, -0.606457, 0.606673)),
        {
            "ff_0": -0.012479356,
            "ff_1": 0.543071938,
            "ff_2": 0.776400588,
            "ff_3": 0.46219888,
            "mf_0": 0.004309915,
            "mf_1": 0.555637429,
            "mf_2": 0.754979076,
            "mf_3": 0.445606157,
            "rf_0": 0.098666958,
            "rf_1": 0.613082513,
            "rf_2": 0.752207447,
            "rf_3": 0.55083898,
            "th_0": 0.0,
            "th_1": 0.0,
            "th_2": 0.0,
            "th_3": 0.0,
        },
    ),
}


def table_under(mesh: trimesh.Trimesh) -> Plane:
    """The table the object rests on: the plane z = the object's lowest point."""
    return Plane((0.0, 0.0, float(mesh.bounds[0, 2])), (0.0, 0.0, 1.0))


def pose_for(name: str, hand: Hand) -> HandPose:
    """The demo hand placed on object ``name``."""
    if name == "torus1225":
        return HandPose(hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    wrist, joints = POSES[name]
    return HandPose(hand, wrist, joints)


# ----------------------------------------------------------------------------------------------
# finding a pose (run once; the result is POSES)


def _rotations(quat: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations of unit quaternions (n, 4) w x y z."""
    return np.array([wrist_matrix(((0.0, 0.0, 0.0), tuple(q)))[:3, :3] for q in quat])


def _nearest(
    mesh: trimesh.Trimesh, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each point's nearest surface point (n, 3), distance (n,) and whether it is inside (n,):
    fcl's distance from a 1 nm sphere to the mesh, the side by the pseudonormal test."""
    target = mesh_collision_object(mesh)
    probe = fcl.CollisionObject(fcl.Sphere(1e-9), fcl.Transform())
    request = fcl.DistanceRequest(enable_nearest_points=True)
    closest, dist = points.copy(), np.zeros(len(points))
    faces = np.zeros(len(points), dtype=np.intp)
    for i, p in enumerate(points):
        probe.setTransform(fcl.Transform(p))
        result = fcl.DistanceResult()
        dist[i] = max(fcl.distance(target, probe, request, result), 0.0) + 1e-9
        closest[i], faces[i] = result.nearest_points[0], max(int(result.b1), 0)
    return closest, dist, inside_from_nearest(mesh, points, closest, faces)


def find_pose(
    hand: Hand, mesh: trimesh.Trimesh, samples: int, seed: int = 0
) -> tuple[tuple[tuple[float, ...], tuple[float, ...]], dict[str, float], str]:
    """A wrist pose and joint angles where ``ff``, ``mf`` and ``rf`` touch ``mesh`` and the hand
    is collision free (the object, the table under it, itself), the thumb straight.

    Seeded wrist samples: a random orientation, the point where the fingertips of a half-closed
    hand meet placed near a random surface point. For each sample and placed finger the
    half-closed fingertip's nearest surface point ``p`` (outward direction ``n`` from ``p`` to the
    fingertip) is the target ``p + r n`` of the finger's IK (all samples at once, in the
    root frame). Of the samples where all three converge, the whole hand is checked
    (:func:`planner.check_hand`, the placed tips touching); the free ones (at most 200, by
    clearance) are planned with the thumb (``plan(hand=...)``) and the one whose thumb reaches
    the most force-closure candidates collision free (then the largest clearance) is returned,
    with a note.
    """
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=(samples, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    rot = _rotations(quat)
    half = dict.fromkeys((f"{f}_{j}" for f in PLACED for j in (1, 2, 3)), 0.6)
    q0 = hand.configuration(half)
    tips0 = np.array([fingertip_centres(hand, f, q0)[0] for f in PLACED])  # root frame
    gather = tips0.mean(axis=0)
    surface = np.asarray(trimesh.sample.sample_surface(mesh, samples, seed=seed)[0])
    pos = surface - rot @ gather + rng.normal(0.0, 0.01, (samples, 3))
    q = np.tile(q0, (samples, 1))
    ok = np.ones(samples, dtype=bool)
    for f, tip in zip(PLACED, tips0, strict=True):
        world = rot @ tip + pos
        closest, dist, inside = _nearest(mesh, world)
        outside = ~inside & (dist > 1e-6)
        n = (world - closest) / np.maximum(dist, 1e-12)[:, None]
        target = closest + hand.finger(f).tip.radius * n
        local = np.einsum("kba,kb->ka", rot, target - pos)
        res = solve_ik(hand, f, local, base=q0, rng_seed=seed)
        cols = [hand.joint_index(j) for j in hand.finger(f).joints]
        q[:, cols] = res.q[:, cols]
        ok &= res.converged & outside
    rows = np.flatnonzero(ok)
    wrists = np.zeros((len(rows), 4, 4))
    wrists[:, :3, :3], wrists[:, :3, 3], wrists[:, 3, 3] = rot[rows], pos[rows], 1.0
    links = wrists[:, None] @ forward_kinematics(hand, q[rows])
    report = check_hand(
        link_shapes(hand),
        links,
        mesh,
        [table_under(mesh)],
        touching=touching_spheres(hand, PLACED),
        skip_pairs=skipped_pairs(hand),
    )
    touching = np.all(np.abs(report.tip_distances) <= 2e-4, axis=1)
    good = np.flatnonzero(report.free & touching)
    order = good[np.argsort(-report.clearance[good], kind="stable")][:200]
    info = mesh_from_arrays(mesh.vertices, mesh.faces)
    best: tuple[int, float, Any] = (-1, -np.inf, None)
    for i in order:
        r = rows[i]
        wrist = (
            tuple(round(float(x), 6) for x in pos[r]),
            tuple(round(float(x), 6) for x in quat[r]),
        )
        joints = {n: round(float(v), 9) for n, v in zip(hand.joint_names, q[r], strict=True)}
        try:
            result = plan(
                info, hand=HandPose(hand, wrist, joints), finger="th", obstacles=[table_under(mesh)]
            )
        except (InputError, DegenerateContactsError):
            continue
        score = (result.collision_free_count or 0, float(report.clearance[i]))
        if score > best[:2]:
            best = (*score, (wrist, joints))
    if best[2] is None:
        raise SystemExit("no pose found: more --samples")
    note = (
        f"{len(rows)} of {samples} samples reach, {len(good)} free and touching; "
        f"{best[0]} thumb grasps, clearance {best[1] * 1e3:.2f} mm"
    )
    return best[2][0], best[2][1], note


def _print_poses(samples: int) -> None:
    hand = demo_hand()
    for name, mesh in benchmark_objects().items():
        if name == "torus1225":
            continue
        wrist, joints, note = find_pose(hand, mesh, samples)
        print(f"    # {note}")
        print(f'    "{name}": (\n        ({wrist[0]},\n         {wrist[1]}),')
        print(f"        {joints},\n    ),")


# ----------------------------------------------------------------------------------------------
# the bench


def _median(values: list[float]) -> float:
    return float(statistics.median(values))


def measure(name: str, info: MeshInfo, table: Plane, pose: HandPose, runs: int) -> dict[str, Any]:
    """One object's row: counts, stage medians (ms) and the three plans' medians (s)."""
    radius = pose.hand.finger(DEMO_HAND_FREE).tip.radius
    fingertip = FingerModel(radius=radius)
    result = plan(info, hand=pose, finger=DEMO_HAND_FREE, obstacles=[table])  # warm
    contacts = np.array([np.r_[c.position, c.normal] for c in result.fixed_contacts])
    runs_of: dict[str, Callable[[], Any]] = {
        "hand": lambda: plan(info, hand=pose, finger=DEMO_HAND_FREE, obstacles=[table]),
        "fingertip": lambda: plan(info, contacts, finger=fingertip, obstacles=[table]),
        "none": lambda: plan(info, contacts, obstacles=[table]),
    }
    for fn in runs_of.values():
        fn()
    times: dict[str, list[float]] = {k: [] for k in runs_of}
    stages: dict[str, list[float]] = {s: [] for s in STAGES}
    for _ in range(runs):
        for key, fn in runs_of.items():
            start = time.perf_counter()
            out = fn()
            times[key].append(time.perf_counter() - start)
            if key == "hand":
                for s in STAGES:
                    stages[s].append(out.timings_ms[s])
    feasible = result.feasible_mask
    targets = result.candidate_points[feasible] + radius * result.candidate_normals[feasible]
    ik = solve_ik(pose.hand, DEMO_HAND_FREE, targets, base=pose.q, wrist=pose.wrist)
    med = {k: _median(v) for k, v in times.items()}
    return {
        "object": name,
        "feasible": int(result.feasible_count),
        "reached": int(ik.converged.sum()),
        "free": int(result.collision_free_count or 0),
        "stages_ms": {s: round(_median(v), 2) for s, v in stages.items()},
        "hand_s": round(med["hand"], 4),
        "fingertip_s": round(med["fingertip"], 4),
        "none_s": round(med["none"], 4),
        "ratio_fingertip": round(med["hand"] / med["fingertip"], 2),
        "ratio_none": round(med["hand"] / med["none"], 2),
    }


def ik_ms(hand: Hand, runs: int, count: int = 10000) -> float:
    """Median ms of the thumb's IK over ``count`` reachable targets."""
    rng = np.random.default_rng(0)
    q = rng.uniform(hand.lower, hand.upper, (count, hand.dof))
    targets = fingertip_centres(hand, DEMO_HAND_FREE, q)
    solve_ik(hand, DEMO_HAND_FREE, targets)
    out = []
    for _ in range(runs):
        start = time.perf_counter()
        solve_ik(hand, DEMO_HAND_FREE, targets)
        out.append((time.perf_counter() - start) * 1e3)
    return _median(out)


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--objects", default="torus1225,box602,icosphere642,cylinder546")
    parser.add_argument("--json", default=None)
    parser.add_argument("--find-poses", action="store_true")
    parser.add_argument("--samples", type=int, default=4000)
    args = parser.parse_args(argv)
    if args.find_poses:
        _print_poses(args.samples)
        return
    hand = demo_hand()
    meshes = benchmark_objects()
    rows = []
    for name in args.objects.split(","):
        mesh = meshes[name]
        info = mesh_from_arrays(mesh.vertices, mesh.faces)  # loaded once, as a lab does
        rows.append(measure(name, info, table_under(mesh), pose_for(name, hand), args.runs))
    ik = ik_ms(hand, args.runs)
    print(
        f"demo hand, thumb planned ({', '.join(PLACED)} placed), table under each object; "
        f"medians of {args.runs} runs, warm"
    )
    head = (
        "object",
        "FC",
        "reached",
        "free",
        *STAGES,
        "hand s",
        "tip s",
        "none s",
        "/tip",
        "/none",
    )
    print(
        f"{head[0]:<13}{head[1]:>5}{head[2]:>8}{head[3]:>5}"
        + "".join(f"{h:>14}" for h in head[4:10])
        + "".join(f"{h:>8}" for h in head[10:])
    )
    for r in rows:
        print(
            f"{r['object']:<13}{r['feasible']:>5}{r['reached']:>8}{r['free']:>5}"
            + "".join(f"{r['stages_ms'][s]:>11.2f} ms" for s in STAGES)
            + f"{r['hand_s']:>8.4f}{r['fingertip_s']:>8.4f}{r['none_s']:>8.4f}"
            + f"{r['ratio_fingertip']:>7.2f}x{r['ratio_none']:>7.2f}x"
        )
    print(f"IK {DEMO_HAND_FREE!r}, 10,000 reachable targets: {ik:.1f} ms")
    checks = [
        (
            f"{r['object']}: plan(hand) <= {GOAL_RATIO:g}x the fingertip plan "
            f"({r['ratio_fingertip']:.2f}x)",
            r["ratio_fingertip"] <= GOAL_RATIO,
        )
        for r in rows
    ]
    checks.append((f"IK over 10,000 targets <= {GOAL_IK_MS:g} ms ({ik:.1f} ms)", ik <= GOAL_IK_MS))
    print_targets(checks)
    if args.json:
        write_json(args.json, "hand.py", argv, {"rows": rows, "ik_ms": round(ik, 2)})


if __name__ == "__main__":
    main(sys.argv[1:])
