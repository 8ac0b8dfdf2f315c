"""Evaluate a whole grasp: is it force closure, how good is it, and a certificate.

The verdict is the exact test of :func:`planner.nth_finger` with the last contact playing the
n-th finger (the same verdict as the classic hull test, with a certificate over the other
contacts' wrenches); the quality is the Ferrari-Canny L1 epsilon of all contacts. With 2
contacts, or when the first k-1 contacts' wrenches have rank < 6, the hull test decides alone
(no certificate; two hard-finger contacts are never force closure: nothing resists a torque
about the line through them).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from planner.closure.certificates import Certificate
from planner.closure.nth_finger import nth_finger
from planner.closure.quality import QualityStatus, ferrari_canny
from planner.closure.verdict import DecidedBy
from planner.errors import DegenerateContactsError
from planner.geometry.contacts import Contact, FixedContact, snap_contacts
from planner.geometry.mesh import MeshInfo, as_mesh_info

__all__ = ["GraspEvaluation", "evaluate_grasp"]


@dataclass(frozen=True)
class GraspEvaluation:
    """Verdict and quality of a whole grasp.

    Attributes
    ----------
    force_closure : bool
    epsilon : float
        Ferrari-Canny L1 epsilon (0 when not force closure; ``nan`` when qhull failed).
    margin : float
        The exact-test margin of the last contact as the n-th finger (0 when not force closure
        or not computed).
    certificate : Certificate or None
        Basis over contacts ``0 .. k-2`` and the last contact's wrench.
    torque_scale : float, metres
    contacts : tuple of FixedContact
        The contacts after snapping.
    decided_by : DecidedBy
        The exact test's code for the last contact as the n-th finger, or ``DecidedBy.HULL``
        when the hull test alone decided (the first k-1 contacts do not reach rank 6).
    """

    force_closure: bool
    epsilon: float
    margin: float
    certificate: Certificate | None
    torque_scale: float
    contacts: tuple[FixedContact, ...]
    decided_by: DecidedBy

    def to_dict(self) -> dict[str, Any]:
        cert = None if self.certificate is None else self.certificate.to_dict()
        return {
            "force_closure": bool(self.force_closure),
            "epsilon": float(self.epsilon) if math.isfinite(self.epsilon) else None,
            "margin": float(self.margin),
            "certificate": cert,
            "torque_scale": float(self.torque_scale),
        }


def evaluate_grasp(
    mesh: MeshInfo | trimesh.Trimesh,
    contacts: Sequence[Contact] | Any,
    *,
    friction: float = 0.5,
    cone_edges: int = 8,
    snap_tolerance: float | None = None,
) -> GraspEvaluation:
    """Evaluate a grasp of k >= 2 contacts on ``mesh`` (see the module docstring).

    Parameters
    ----------
    mesh : MeshInfo or trimesh.Trimesh
    contacts : sequence of Contact, or (k, 3) / (k, 6) float
        Metres, object frame; snapped to the surface like :func:`planner.plan`'s.
    friction, cone_edges
        As for :func:`planner.nth_finger`.
    snap_tolerance : float, metres, optional

    Returns
    -------
    GraspEvaluation

    Raises
    ------
    InputError
        Naming the field (``contacts``, ``contacts[i]``, ``friction``, ``cone_edges``, ...).
    """
    info = as_mesh_info(mesh)
    snapped = snap_contacts(info, contacts, tolerance=snap_tolerance, min_contacts=2)
    pts = np.array([c.position for c in snapped])
    nrm = np.array([c.normal for c in snapped])
    center, rho = info.center_of_mass, info.torque_scale
    eps = ferrari_canny(
        pts, nrm, friction=friction, cone_edges=cone_edges, center=center, torque_scale=rho
    )
    value = eps.value
    if len(pts) >= 3:
        try:
            res = nth_finger(
                pts[:-1],
                nrm[:-1],
                pts[-1:],
                nrm[-1:],
                friction=friction,
                cone_edges=cone_edges,
                center=center,
                torque_scale=rho,
            )
        except DegenerateContactsError:
            pass
        else:
            fc = bool(res.feasible[0])
            if not fc:
                value = 0.0 if eps.status is not QualityStatus.QHULL_ERROR else math.nan
            return GraspEvaluation(
                force_closure=fc,
                epsilon=max(value, 0.0) if fc and math.isfinite(value) else value,
                margin=float(res.margin[0]),
                certificate=res.certificate(0),
                torque_scale=rho,
                contacts=snapped,
                decided_by=DecidedBy(int(res.decided_by[0])),
            )
    return GraspEvaluation(
        force_closure=eps.force_closure,
        epsilon=value,
        margin=0.0,
        certificate=None,
        torque_scale=rho,
        contacts=snapped,
        decided_by=DecidedBy.HULL,
    )
