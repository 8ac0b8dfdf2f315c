"""planner.warm_up compiles every kernel a plan uses, the hand's kinematics too: in a fresh
process, after warm_up, moving and solving the demo hand compiles nothing new."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

PROBE = """
import json
import planner
from planner.hands import _ik_kernel

def signatures():
    return {n: len(_ik_kernel._COMPILED[n].signatures) for n in ("frames", "descend")
            if n in _ik_kernel._COMPILED}

planner.warm_up()
warm = signatures()
hand = planner.demo_hand()
q = hand.neutral()
planner.forward_kinematics(hand, q, ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
for finger in hand.finger_names:
    planner.solve_ik(hand, finger, planner.fingertip_centres(hand, finger, q), base=q)
print(json.dumps({"ready": _ik_kernel.ready(), "warm": warm, "used": signatures()}))
"""


def test_warm_up_leaves_the_hand_kernels_compiled_for_the_calls_a_plan_makes() -> None:
    out = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, cwd=ROOT, timeout=600
    )
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert doc["ready"]
    assert doc["warm"] == {"frames": 1, "descend": 1}
    assert doc["used"] == doc["warm"]  # the hand's calls found their machine code compiled
