"""The demo's grasps simulated in MuJoCo (planner.simulate_grasp): how long one grasp's six
directions take, and the share of the hand-aware plan's top grasps that hold.

The plan (linearised unless ``--friction-model coulomb``, the library's default: the figures
of docs/library/hands.md are the linearised plan's): the thumb (DEMO_HAND_FREE) on the demo
torus, the demo hand at DEMO_HAND_WRIST with DEMO_HAND_JOINTS, a table 2 cm under the torus'
centre (as bench/hand.py). Each grasp is the placed joints merged with the thumb's, all four
fingertips touching. The torus is decomposed once with CoACD (timed apart); after one untimed
warm-up call, each grasp is simulated ``--runs`` times (the median time is reported; the
verdicts are the same every run). Verdicts under the project's rule (2 cm, 10 degrees) and
DexGraspBench's (5 cm, 15 degrees).

    python bench/simulate.py [--top 10] [--runs 3] [--friction-model coulomb] [--json PATH]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time

import numpy as np
from _targets import write_json

from planner import (
    DEMO_HAND_FINGERS,
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    HandPose,
    Plane,
    SimulationOptions,
    convex_pieces,
    demo_hand,
    plan,
    simulate_grasp,
    torus1225,
)
from planner.geometry.mesh import as_mesh_info


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=10)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--mass", type=float, default=None, help="kg (default 0.1)")
    parser.add_argument("--friction", type=float, default=0.5)
    parser.add_argument("--grip", type=float, default=2.0, help="newtons (balanced squeeze)")
    parser.add_argument("--squeeze", choices=("balanced", "normal"), default="balanced")
    parser.add_argument(
        "--friction-model",
        choices=["linearized", "coulomb"],
        default="linearized",
        help="the plan's friction law (linearized: as docs/library/hands.md measured it)",
    )
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    common = {"mass": args.mass, "friction": args.friction, "grip": args.grip}
    common["squeeze"] = args.squeeze

    hand, info = demo_hand(), as_mesh_info(torus1225())
    pose = HandPose(hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    table = Plane((0.0, 0.0, -0.02), (0.0, 0.0, 1.0))
    grasps = plan(
        info, hand=pose, finger=DEMO_HAND_FREE, obstacles=[table], top_k=args.top,
        friction=args.friction, friction_model=args.friction_model,
    )  # fmt: skip
    start = time.perf_counter()
    pieces = convex_pieces(info.mesh)
    decompose_s = time.perf_counter() - start
    print(f"CoACD: {len(pieces.vertices)} pieces in {decompose_s:.2f} s")
    touching = (*DEMO_HAND_FINGERS, DEMO_HAND_FREE)
    strict = SimulationOptions(**common)
    loose = SimulationOptions(max_translation=0.05, max_rotation=math.radians(15.0), **common)
    first = {**DEMO_HAND_JOINTS, **grasps.grasps[0].joints}
    simulate_grasp(info, hand, DEMO_HAND_WRIST, first, touching, strict, pieces=pieces)  # warm
    rows = []
    print("rank  epsilon  held (+x -x +y -y +z -z)  max move mm  max turn deg  DGB rule  ms")
    for g in grasps.grasps:
        joints = {**DEMO_HAND_JOINTS, **g.joints}
        times = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            r = simulate_grasp(info, hand, DEMO_HAND_WRIST, joints, touching, strict, pieces=pieces)
            times.append((time.perf_counter() - t0) * 1000.0)
        dgb = simulate_grasp(info, hand, DEMO_HAND_WRIST, joints, touching, loose, pieces=pieces)
        ms = statistics.median(times)
        rows.append(
            {
                "rank": g.rank,
                "epsilon": g.epsilon,
                "held": r.held.tolist(),
                "holds": r.holds,
                "holds_dexgraspbench_rule": dgb.holds,
                "held_dexgraspbench_rule": dgb.held.tolist(),
                "translation_m": r.translation.tolist(),
                "rotation_rad": r.rotation.tolist(),
                "ms": ms,
                "warnings": list(r.warnings),
            }
        )
        print(
            f"{g.rank:4d}  {g.epsilon:7.4f}  {''.join('1' if h else '0' for h in r.held):>24}"
            f"  {np.max(r.translation) * 1e3:11.1f}  {math.degrees(np.max(r.rotation)):12.1f}"
            f"  {int(dgb.held.sum())}/6 {'yes' if dgb.holds else 'no ':>3}  {ms:6.0f}"
        )
    n = len(rows)
    share = sum(r["holds"] for r in rows) / max(n, 1)
    share_dgb = sum(r["holds_dexgraspbench_rule"] for r in rows) / max(n, 1)
    directions = sum(sum(r["held"]) for r in rows) / max(6 * n, 1)
    print(
        f"top {n}: {share:.0%} hold in all six directions (2 cm, 10 deg); "
        f"{share_dgb:.0%} under DexGraspBench's 5 cm, 15 deg; "
        f"{directions:.0%} of the grasp-directions hold; median "
        f"{statistics.median(r['ms'] for r in rows):.0f} ms per grasp (six directions)"
    )
    if args.json:
        write_json(
            args.json,
            "simulate.py",
            argv,
            {"decompose_s": decompose_s, "pieces": len(pieces.vertices), "grasps": rows},
        )


if __name__ == "__main__":
    main(sys.argv[1:])
