"""Contact frames, linearised friction cones and primitive wrenches.

Conventions (shared by every layer and test):

* Units are metres in the object frame; normals are *outward* unit normals ``n``, and a contact
  force points along the inward normal ``n_in = -n``.
* The friction cone is linearised by ``m`` edges inscribed in the Coulomb cone. Edge ``j`` has
  direction ``unit(n_in + mu * (cos(2 pi j / m) t1 + sin(2 pi j / m) t2))`` with
  ``t1 = unit(n_in x a)``, where ``a`` is the x axis unless ``|n_in . x| >= 0.9``, then the y axis,
  and ``t2 = n_in x t1``.
* The primitive wrench of a unit force direction ``l`` at contact point ``p`` is
  ``(l, (p - c) x l / rho)``, with ``c`` the centre of mass and ``rho`` the torque scale.
* A soft finger (torsional friction ``gamma`` > 0, metres: ``|tau_n| <= gamma f_n``) adds a
  torsion ``+-gamma f_n`` about the inward normal to every edge: ``2 m`` primitive wrenches
  ``(l, ((p - c) x l +- gamma (n_in . l) n_in) / rho)``, the ``+`` ones first (edge ``j`` and
  ``m + j``). The linearised soft contact is the prism "friction polygon x torsion interval".
"""

from __future__ import annotations

import numpy as np

from planner._rows import cross_rows, row_norms
from planner._types import FloatArray, Normals, Points
from planner.closure import _frame_kernels


def contact_frames(normals: Normals) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Inward normal and tangents of each contact.

    Parameters
    ----------
    normals : (n, 3) float
        Outward unit normals.

    Returns
    -------
    n_in, t1, t2 : (n, 3) float each
        Right-handed orthonormal frames ``(t1, t2, n_in)`` per the module's convention.
    """
    n_in = -np.asarray(normals, dtype=np.float64)
    axis = np.zeros_like(n_in)
    use_y = np.abs(n_in[:, 0]) >= 0.9
    axis[:, 0] = ~use_y
    axis[:, 1] = use_y
    t1 = cross_rows(n_in, axis)
    t1 /= row_norms(t1)[:, None]
    t2 = cross_rows(n_in, t1)
    return n_in, t1, t2


def cone_angles(cone_edges: int) -> FloatArray:
    """(m,) float, radians: the angle ``2 pi j / m`` of each edge ``j``."""
    return 2.0 * np.pi * np.arange(cone_edges) / cone_edges


def friction_cone_edges(normals: Normals, friction: float, cone_edges: int) -> FloatArray:
    """Unit edge directions of the linearised friction cones.

    Parameters
    ----------
    normals : (n, 3) float
        Outward unit normals.
    friction : float
        Coulomb coefficient mu > 0.
    cone_edges : int
        Number of edges m >= 3.

    Returns
    -------
    edges : (n, m, 3) float
        Unit force directions, edge ``j`` of contact ``i`` at ``edges[i, j]``.
    """
    n_in, t1, t2 = contact_frames(normals)
    theta = cone_angles(cone_edges)
    cos, sin = np.cos(theta), np.sin(theta)
    edges = n_in[:, None, :] + friction * (
        cos[None, :, None] * t1[:, None, :] + sin[None, :, None] * t2[:, None, :]
    )
    return edges / np.sqrt(1.0 + friction * friction)


def wrenches_of_forces(
    points: Points, forces: FloatArray, center: FloatArray, torque_scale: float
) -> FloatArray:
    """Wrenches ``(f, (p - c) x f / rho)`` of forces applied at points.

    Parameters
    ----------
    points : (n, 3) float
        Application points, metres.
    forces : (n, ..., 3) float
        Forces (any number of forces per point), newtons.
    center : (3,) float
        Reference point (centre of mass), metres.
    torque_scale : float
        rho, metres.

    Returns
    -------
    wrenches : (n, ..., 6) float
    """
    arm = np.asarray(points, dtype=np.float64) - center
    shape = (arm.shape[0],) + (1,) * (forces.ndim - 2) + (3,)
    torques = cross_rows(arm.reshape(shape), forces) / torque_scale
    return np.concatenate([forces, torques], axis=-1)


def primitive_wrenches(
    points: Points,
    normals: Normals,
    friction: float,
    cone_edges: int,
    center: FloatArray,
    torque_scale: float,
    torsional_friction: float = 0.0,
) -> FloatArray:
    """Primitive wrenches of the linearised friction cones.

    Parameters
    ----------
    torsional_friction : float, metres
        gamma >= 0; 0 (hard fingers) gives exactly the ``m`` edge wrenches.

    Returns
    -------
    wrenches : (n, m, 6) float, or (n, 2 m, 6) for soft fingers
        ``wrenches[i, j]`` is the wrench of edge ``j`` at contact ``i`` (soft: with torsion
        ``+gamma f_n``, and ``wrenches[i, m + j]`` with ``-gamma f_n``).
    """
    out = None
    if _frame_kernels.ready():  # the same bits in one compiled pass
        theta = cone_angles(cone_edges)
        denom = np.sqrt(1.0 + friction * friction)
        cos, sin = np.cos(theta), np.sin(theta)
        out = _frame_kernels.edge_wrenches(
            points, normals, cos, sin, friction, denom, center, torque_scale
        )
    if out is None:
        edges = friction_cone_edges(normals, friction, cone_edges)
        out = wrenches_of_forces(points, edges, center, torque_scale)
    if torsional_friction > 0:
        n_in = -np.asarray(normals, dtype=np.float64)
        f_n = 1.0 / np.sqrt(1.0 + friction * friction)  # n_in . l of every unit edge
        twist = (torsional_friction * f_n / torque_scale) * n_in[:, None, :]
        plus, minus = out.copy(), out.copy()
        plus[..., 3:] += twist
        minus[..., 3:] -= twist
        out = np.concatenate([plus, minus], axis=1)
    return out


def normal_wrenches(
    points: Points, normals: Normals, center: FloatArray, torque_scale: float
) -> FloatArray:
    """(n, 6) float: the wrench of a unit force along the inward normal at each point."""
    n_in = -np.asarray(normals, dtype=np.float64)
    return wrenches_of_forces(points, n_in[:, None, :], center, torque_scale)[:, 0, :]
