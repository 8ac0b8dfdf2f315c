"""The contact forces of a real hand's grasp: :func:`hand_forces`.

The contacts are the touching fingertips' (each snapped to the surface, as
``evaluate_grasp(hand=...)`` takes them: :func:`planner.pipeline.hand.fingertip_contacts`),
the load acts at the mesh's centre of mass, and the joint torques ``tau = sum_i J_i^T f_i``
(:func:`planner.contact_jacobians` at the contacts) stay within the model's effort limits
(:attr:`planner.Joint.effort`; a joint without one is not limited).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from planner.errors import InputError
from planner.forces import ContactForces, ForceOptions, Load, contact_forces
from planner.geometry.mesh import as_mesh_info
from planner.hands.jacobians import contact_jacobians
from planner.hands.pose import HandPose
from planner.pipeline.hand import fingertip_contacts


def hand_forces(
    mesh: Any,
    pose: HandPose,
    fingers: Sequence[str] | None = None,
    *,
    load: Load | None = None,
    wrench: Any = None,
    friction: float = 0.5,
    friction_model: str = "coulomb",
    cone_edges: int = 8,
    torsional_friction: float = 0.0,
    max_force: Any = None,
    objective: str = "max_normal",
    effort: Any = None,
    snap_tolerance: float | None = None,
    options: ForceOptions | None = None,
) -> ContactForces:
    """The forces a hand's touching fingertips press with to hold a load, and the joint
    torques that press with them, within the model's effort limits.

    Parameters
    ----------
    mesh : MeshInfo or trimesh.Trimesh
        The object (metres); the load acts at its ``center_of_mass``.
    pose : HandPose
        The hand on the object (wrist and joint values).
    fingers : sequence of str, optional
        The touching fingers, in the order of the result's rows (default ``pose.touching``,
        else every finger). Each fingertip must touch the surface within the snap tolerance
        (an InputError on field ``hand.<finger>`` otherwise).
    load, wrench, friction, friction_model, cone_edges, torsional_friction
        As :func:`planner.contact_forces`.
    max_force, objective, options
        As :func:`planner.contact_forces` (``max_force``: one number, or one per finger).
    effort : (dof,) float or None, N m or N, optional
        The joints' effort limits (None entries: not limited); default each
        :attr:`planner.Joint.effort` of the model.
    snap_tolerance : float, metres, optional
        As :func:`planner.evaluate_grasp`.

    Returns
    -------
    ContactForces
        Its rows are ``fingers``; ``torques`` (dof,) N m in :attr:`planner.Hand.joints` order.
    """
    if not isinstance(pose, HandPose):
        raise InputError("hand", f"expected a planner.HandPose; got {type(pose).__name__}")
    info = as_mesh_info(mesh)
    if fingers is None:
        names = tuple(pose.touching or pose.hand.finger_names)
    elif isinstance(fingers, str):
        raise InputError("fingers", f"expected a sequence of finger names; got {fingers!r}")
    else:
        names = tuple(pose.hand.finger(str(f)).name for f in fingers)
    contacts = fingertip_contacts(info, pose, names, snap_tolerance)
    points, normals = contacts[:, :3], contacts[:, 3:]
    limits = [j.effort for j in pose.hand.joints] if effort is None else effort
    return contact_forces(
        points,
        normals,
        wrench=wrench,
        load=load,
        friction=friction,
        friction_model=friction_model,
        cone_edges=cone_edges,
        torsional_friction=torsional_friction,
        center=info.center_of_mass,
        max_force=max_force,
        objective=objective,
        options=options,
        jacobians=contact_jacobians(pose, names, points),
        effort=limits,
    )
