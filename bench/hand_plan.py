"""The hand-aware plan beside the fingertip plan on the same fixed contacts (issue 23).

On the demo (``torus1225``, the demo hand at ``DEMO_HAND_WRIST`` / ``DEMO_HAND_JOINTS``, a
table under the torus, the thumb planned): how many force-closure candidates the finger
reaches and takes without a collision, and the median wall time of ``plan(hand=...)`` beside
``plan`` on the hand's fixed contacts without a finger model, warm, in one run, on a mesh
loaded once (a ``MeshInfo``: its collision structures are built once, as in a lab's loop or a
service worker).

    python bench/hand_plan.py [--runs 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from planner import (
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    HandPose,
    Plane,
    demo_hand,
    mesh_from_arrays,
    plan,
    solve_ik,
    torus1225,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    pose = HandPose(demo_hand(), DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    mesh = mesh_from_arrays(torus1225().vertices, torus1225().faces)  # loaded once, as a lab does
    table = Plane((0.0, 0.0, -0.02), (0.0, 0.0, 1.0))
    hand = plan(mesh, hand=pose, finger=DEMO_HAND_FREE, obstacles=[table])  # warm
    contacts = np.array([np.r_[c.position, c.normal] for c in hand.fixed_contacts])
    plan(mesh, contacts, obstacles=[table])
    with_hand, fingertips, stage = [], [], []
    for _ in range(args.runs):
        t = time.perf_counter()
        hand = plan(mesh, hand=pose, finger=DEMO_HAND_FREE, obstacles=[table])
        with_hand.append(time.perf_counter() - t)
        stage.append(hand.timings_ms["collisions"] / 1e3)
        t = time.perf_counter()
        plan(mesh, contacts, obstacles=[table])
        fingertips.append(time.perf_counter() - t)
    # the finger's reach over the force-closure candidates, by IK (the plan keeps only its
    # count of the reached and free ones)
    feasible = hand.feasible_mask
    radius = pose.hand.finger(DEMO_HAND_FREE).tip.radius
    targets = hand.candidate_points[feasible] + radius * hand.candidate_normals[feasible]
    ik = solve_ik(pose.hand, DEMO_HAND_FREE, targets, base=pose.q, wrist=pose.wrist)
    reached = int(ik.converged.sum())
    rows = [
        ("force-closure candidates", f"{hand.feasible_count}"),
        (f"reached by {DEMO_HAND_FREE!r}", f"{reached}"),
        ("reached and collision free", f"{hand.collision_free_count}"),
        ("plan(hand=...) median s", f"{np.median(with_hand):.3f}"),
        ("  of which reach + collisions s", f"{np.median(stage):.3f}"),
        ("plan(contacts) median s", f"{np.median(fingertips):.3f}"),
        ("ratio", f"{np.median(with_hand) / np.median(fingertips):.2f}x"),
    ]
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f"{name:<{width}}  {value}")


if __name__ == "__main__":
    main()
