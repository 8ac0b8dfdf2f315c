"""hand_forces (issue 24, item 3): the demo hand holding a load on the demo object, its joint
torques J^T f recomputed in numpy and within the model's effort limits (0.7 N m), the fast path
against the cvxpy reference, motors too weak for the load, and bad input."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from planner import (
    DEMO_HAND_FINGERS,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    ForceOptions,
    ForceStatus,
    HandPose,
    InputError,
    Load,
    contact_jacobians,
    demo_hand,
    hand_forces,
    torus1225,
    verify_forces,
)
from planner.geometry.mesh import as_mesh_info
from planner.pipeline.hand import fingertip_contacts

#: the thumb where plan(torus1225(), hand=demo pose, finger="th", obstacles=[table]) puts it
#: (its best grasp; the table a plane at z = -0.02)
THUMB = {
    "th_0": 0.08016536252229772,
    "th_1": 0.2736585592592244,
    "th_2": 0.6691191007012165,
    "th_3": 0.37356431259302625,
}
FINGERS = (*DEMO_HAND_FINGERS, "th")


@pytest.fixture(scope="module")
def scene() -> tuple[Any, HandPose]:
    return as_mesh_info(torus1225()), HandPose(
        demo_hand(), DEMO_HAND_WRIST, {**DEMO_HAND_JOINTS, **THUMB}
    )


def _raw(info: Any, pose: HandPose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    contacts = fingertip_contacts(info, pose, FINGERS, None)
    points = contacts[:, :3]
    return points, contacts[:, 3:], contact_jacobians(pose, FINGERS, points)


def test_the_demo_hand_holds_a_light_load_within_its_motors(scene: Any) -> None:
    info, pose = scene
    r = hand_forces(info, pose, FINGERS, load=Load(0.1))
    assert r.status is ForceStatus.OPTIMAL and r.torques is not None
    points, normals, jac = _raw(info, pose)
    np.testing.assert_allclose(r.torques, np.einsum("ic,icj->j", r.forces, jac), atol=1e-12)
    effort = [j.effort for j in pose.hand.joints]
    assert effort == [0.7] * 16
    assert np.abs(r.torques).max() <= 0.7 + 1e-9
    check = verify_forces(
        points,
        normals,
        r,
        load=Load(0.1),
        center=info.center_of_mass,
        jacobians=jac,
        effort=effort,
    )
    assert check.valid, check.reasons
    ref = hand_forces(info, pose, FINGERS, load=Load(0.1), options=ForceOptions(backend="cvxpy"))
    assert ref.objective is not None and r.objective is not None
    assert abs(ref.objective - r.objective) <= 1e-6 * r.objective


def test_motors_too_weak_for_the_load_are_infeasible_with_a_certificate(scene: Any) -> None:
    info, pose = scene
    free = hand_forces(info, pose, FINGERS, load=Load(0.3), effort=[None] * 16)
    assert free.feasible and free.torques is not None
    weak = 0.5 * float(np.abs(free.torques).max())
    r = hand_forces(info, pose, FINGERS, load=Load(0.3), effort=[weak] * 16)
    assert r.status is ForceStatus.INFEASIBLE and r.certificate is not None
    points, normals, jac = _raw(info, pose)
    kw: dict[str, Any] = dict(load=Load(0.3), center=info.center_of_mass, jacobians=jac)
    assert verify_forces(points, normals, r, effort=[weak] * 16, **kw).valid
    assert not verify_forces(points, normals, r, effort=[None] * 16, **kw).valid


def test_bad_input_names_the_field(scene: Any) -> None:
    info, pose = scene
    with pytest.raises(InputError) as err:
        hand_forces(info, pose, "th", load=Load(0.1))
    assert err.value.field == "fingers"
    off = {**DEMO_HAND_JOINTS, **THUMB, "th_1": THUMB["th_1"] - 0.1}  # 2.4 mm off the surface
    with pytest.raises(InputError, match="touching the surface") as err:
        hand_forces(info, HandPose(pose.hand, DEMO_HAND_WRIST, off), FINGERS, load=Load(0.1))
    assert err.value.field == "hand.th"
    with pytest.raises(InputError) as err:
        hand_forces(info, pose, FINGERS, load=Load(0.1), effort=[0.7] * 3)
    assert err.value.field == "effort"
    with pytest.raises(InputError) as err:
        hand_forces(info, object(), FINGERS, load=Load(0.1))  # type: ignore[arg-type]
    assert err.value.field == "hand"
