"""Hand kinematics on the demo hand: IK over 10,000 fingertip targets and FK over 10,000
configurations (the planner's numpy code, vectorised), beside Pinocchio's own forward
kinematics called once per configuration.

Targets are fingertip centres of seeded random configurations within the limits (so every one
is reachable and the rate placed is the IK's completeness), and, for the thumb, points uniform
in a box of 30 x 30 x 30 cm around the hand (most out of reach: what a plan's candidates on an
object are). Times are medians of ``--runs``.

    python bench/hand_ik.py [--targets 10000] [--runs 5] [--json PATH]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin
from _targets import print_targets, write_json

from planner import (
    IK_SEEDS,
    IK_TOLERANCE,
    demo_hand,
    fingertip_centres,
    forward_kinematics,
    solve_ik,
)
from planner.hands.demo import demo_hand_path

GOAL_IK_MS = 50.0


def _median_ms(fn: Callable[[], object], runs: int) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(times)


def _pinocchio_fk(q: np.ndarray) -> Callable[[], None]:
    model = pin.buildModelFromUrdf(str(demo_hand_path("urdf")))
    data = model.createData()
    qs = [np.asarray(row, dtype=float) for row in q]  # our joint order is Pinocchio's here

    def run() -> None:
        for row in qs:
            pin.forwardKinematics(model, data, row)
            pin.updateFramePlacements(model, data)

    return run


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--targets", type=int, default=10000)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    hand = demo_hand()
    rng = np.random.default_rng(0)
    q = rng.uniform(hand.lower, hand.upper, (args.targets, hand.dof))
    rows = []
    for finger in hand.finger_names:
        targets = fingertip_centres(hand, finger, q)
        result = solve_ik(hand, finger, targets)
        ms = _median_ms(lambda f=finger, t=targets: solve_ik(hand, f, t), args.runs)
        rows.append(
            {
                "stage": f"IK {finger}",
                "count": args.targets,
                "ms": round(ms, 2),
                "placed": round(float(result.converged.mean()), 5),
            }
        )
    # the planner's case: candidates on an object, most out of the finger's reach
    box = rng.uniform([-0.1, -0.15, 0.0], [0.2, 0.15, 0.3], (args.targets, 3))
    result = solve_ik(hand, "th", box)
    ms = _median_ms(lambda: solve_ik(hand, "th", box), args.runs)
    placed = round(float(result.converged.mean()), 5)
    rows.append(
        {"stage": "IK th, box", "count": args.targets, "ms": round(ms, 2), "placed": placed}
    )
    fk_ms = _median_ms(lambda: forward_kinematics(hand, q), args.runs)
    rows.append({"stage": "FK all links", "count": args.targets, "ms": round(fk_ms, 2)})
    pin_ms = _median_ms(_pinocchio_fk(q), args.runs)
    rows.append({"stage": "Pinocchio FK loop", "count": args.targets, "ms": round(pin_ms, 2)})
    print(
        f"demo hand, {hand.dof} joints, {len(hand.links)} links; IK tolerance "
        f"{IK_TOLERANCE * 1000:.1f} mm, up to {IK_SEEDS} seeds; median of {args.runs} runs"
    )
    print(f"{'stage':<20} {'count':>7} {'ms':>9} {'placed':>8}")
    for row in rows:
        placed = f"{row['placed']:.2%}" if "placed" in row else ""
        print(f"{row['stage']:<20} {row['count']:>7} {row['ms']:>9.2f} {placed:>8}")
    worst = max(r["ms"] for r in rows if r["stage"].startswith("IK") and "box" not in r["stage"])
    print_targets(
        [
            (
                f"IK over {args.targets} targets <= {GOAL_IK_MS:g} ms (worst finger "
                f"{worst:.1f} ms)",
                worst <= GOAL_IK_MS,
            )
        ]
    )
    if args.json:
        write_json(args.json, "hand_ik.py", argv, {"rows": rows})


if __name__ == "__main__":
    main(sys.argv[1:])
