"""planner.warm_up compiles every kernel a plan uses, the hand's kinematics and the payload's
simplex and re-checks too: in a fresh process, after warm_up, moving and solving the demo hand
and the payloads of a plan compile nothing new."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

PROBE = """
import json
import planner
from planner.forces import _checks, _simplex, simplex
from planner.hands import _ik_kernel

def signatures():
    out = {n: len(_ik_kernel._COMPILED[n].signatures) for n in ("frames", "descend")
           if n in _ik_kernel._COMPILED}
    if "solve" in _simplex._COMPILED:
        out["simplex"] = len(_simplex._COMPILED["solve"].signatures)
    for name, kernel in _checks._kernel.compiled.items():
        out[name] = len(kernel.signatures)
    return out

planner.warm_up()
warm = signatures()
tables = set(simplex._COMBINATIONS)
hand = planner.demo_hand()
q = hand.neutral()
planner.forward_kinematics(hand, q, ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
for finger in hand.finger_names:
    planner.solve_ik(hand, finger, planner.fingertip_centres(hand, finger, q), base=q)
mesh = planner.mesh_from_arrays(planner.torus1225().vertices, planner.torus1225().faces)
contacts = [planner.Contact(mesh.mesh.vertices[i]) for i in planner.DEMO_CONTACT_VERTICES]
for law in ("linearized", "coulomb"):
    planner.plan(mesh, contacts, top_k=2, max_force=10.0, friction_model=law)
ready = _ik_kernel.ready() and _simplex.ready()
tables_built = len(tables) == 1 and set(simplex._COMBINATIONS) == tables
print(json.dumps({"ready": ready, "warm": warm, "used": signatures(), "tables": tables_built}))
"""


def test_warm_up_leaves_the_hand_and_payload_kernels_compiled_for_a_plan_s_calls() -> None:
    out = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, cwd=ROOT, timeout=600
    )
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert doc["ready"]
    assert doc["tables"]  # the payload pruning's combinations: built by warm_up, not the plans
    assert doc["warm"] == {
        "frames": 1,
        "descend": 1,
        "simplex": 1,
        "_failures": 1,
        "_upper_bounds": 1,
    }
    # the hand's and the payloads' calls found their machine code compiled
    assert doc["used"] == doc["warm"]
