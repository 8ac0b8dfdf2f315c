"""Each contact's force variables, their wrenches and their cone; margins and dual cones.

Every contact ``i`` has ``d`` variables ``x_i`` (newtons) with a linear map to its force
(``force`` (d, 3)), its torsion about the inward normal (``torsion`` (d,), N m per N), its
normal force (``normal`` (d,)) and its wrench about the centre (``wrench`` (d, 6)):

* ``kind == "soc"`` (Coulomb, mu > 0): ``x = (f_n, f_t1, f_t2)`` in the contact frame of
  :func:`planner.closure.wrenches.contact_frames`, the cone ``sigma_0 x_0 >= ||sigma' x'||``
  with ``sigma = (mu, 1, 1)``; a soft finger adds ``x_3 = mu tau / gamma`` (so its cone
  ``||(f_t, mu tau / gamma)|| <= mu f_n`` is again second order).
* ``kind == "rays"`` (the linearised pyramid, or frictionless fingers): ``x >= 0`` weighs the
  generators ``n_in + mu (cos t1 + sin t2)`` of planner.closure's edges (the same angles, so
  the two agree as the edges grow), each with a unit normal force; a soft finger doubles them
  with torsions ``+gamma`` and ``-gamma`` (the prism). Frictionless: the one generator
  ``n_in`` (soft: ``n_in`` with ``+-gamma``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner._rows import cross_rows, dots
from planner._types import FloatArray, Normals, Points
from planner.closure.contact_model import ContactModel
from planner.closure.wrenches import cone_angles, contact_frames


@dataclass(frozen=True)
class Columns:
    """The variables of n contacts (module docstring), ``d`` per contact."""

    kind: Literal["soc", "rays"]
    force: FloatArray  # (n, d, 3)
    torsion: FloatArray  # (n, d)
    normal: FloatArray  # (n, d)
    wrench: FloatArray  # (n, d, 6)
    sigma: FloatArray  # (d,): the second-order cone's scaling ("soc")

    @property
    def shape(self) -> tuple[int, int]:
        return self.normal.shape[0], self.normal.shape[1]


def columns(points: Points, normals: Normals, model: ContactModel, center: FloatArray) -> Columns:
    """The contacts' variables under ``model`` (its friction may be 0), torques about
    ``center`` (3,) metres."""
    n_in, t1, t2 = contact_frames(normals)
    mu, gamma = model.friction, model.torsional_friction
    n = len(n_in)
    if model.friction_model == "coulomb" and mu > 0:
        force = np.stack([n_in, t1, t2], axis=1)
        sigma = np.array([mu, 1.0, 1.0])
        normal = np.tile([1.0, 0.0, 0.0], (n, 1))
        torsion = np.zeros((n, 3))
        if gamma > 0:
            force = np.concatenate([force, np.zeros((n, 1, 3))], axis=1)
            sigma = np.append(sigma, 1.0)
            normal = np.concatenate([normal, np.zeros((n, 1))], axis=1)
            torsion = np.concatenate([torsion, np.full((n, 1), gamma / mu)], axis=1)
        kind: Literal["soc", "rays"] = "soc"
    else:
        if mu > 0:
            theta = cone_angles(model.cone_edges)
            force = n_in[:, None, :] + mu * (
                np.cos(theta)[None, :, None] * t1[:, None, :]
                + np.sin(theta)[None, :, None] * t2[:, None, :]
            )
        else:
            force = n_in[:, None, :]
        g = force.shape[1]
        torsion = np.zeros((n, g))
        if gamma > 0:
            force = np.concatenate([force, force], axis=1)
            torsion = np.concatenate([np.full((n, g), gamma), np.full((n, g), -gamma)], axis=1)
        normal = np.ones(torsion.shape)
        sigma = np.ones(torsion.shape[1])
        kind = "rays"
    return Columns(
        kind, force, torsion, normal, wrenches(points, normals, force, torsion, center), sigma
    )


def wrenches(
    points: Points, normals: Normals, force: FloatArray, torsion: FloatArray, center: FloatArray
) -> FloatArray:
    """(n, ..., 6) float, N and N m: the wrenches ``(f, (p - c) x f + tau n_in)`` of forces
    (n, ..., 3) N with torsions (n, ...) N m about each contact's inward normal."""
    arm = np.asarray(points, dtype=np.float64) - center
    n_in = -np.asarray(normals, dtype=np.float64)
    shape = (arm.shape[0],) + (1,) * (force.ndim - 2) + (3,)
    moments = cross_rows(arm.reshape(shape), force) + torsion[..., None] * n_in.reshape(shape)
    return np.concatenate([force, moments], axis=-1)


def margins(
    normals: Normals, forces: FloatArray, torsion: FloatArray, model: ContactModel
) -> FloatArray:
    """(n,) float, newtons: each force's margin in its cone (>= 0 inside).

    Coulomb: ``(mu f_n - ||f_t||) / sqrt(1 + mu^2)`` (the distance to the cone's surface;
    soft: ``||(f_t, mu tau / gamma)||`` in place of ``||f_t||``). Pyramid: the smallest
    distance to its facets' planes (soft: and ``gamma f_n - |tau|`` over ``gamma``).
    Frictionless: ``min(f_n, -||f_t||)`` (the cone is a ray: at most 0). A hard finger's
    torsion is not part of the margin (:func:`planner.verify_forces` checks it is 0)."""
    return margins_in_frames(contact_frames(normals), forces, torsion, model)


def margins_in_frames(
    frames: tuple[FloatArray, FloatArray, FloatArray],
    forces: FloatArray,
    torsion: FloatArray,
    model: ContactModel,
) -> FloatArray:
    """:func:`margins` (..., ) of forces (..., 3) N and torsions (...,) N m in the contact
    frames ``(n_in, t1, t2)`` of :func:`planner.closure.wrenches.contact_frames`, each
    (..., 3) and broadcast against the forces (many answers on the same contacts)."""
    n_in, t1, t2 = frames
    local = (dots(forces, n_in), dots(forces, t1), dots(forces, t2))
    return margins_of_local(local, torsion, model)


def margins_of_local(
    local: tuple[FloatArray, FloatArray, FloatArray], torsion: FloatArray, model: ContactModel
) -> FloatArray:
    """:func:`margins` (...,) of forces given in their contact frames: ``local`` the normal
    force ``f_n`` and the tangential components ``u1``, ``u2`` (each (...,) N, along
    ``n_in``, ``t1``, ``t2``), torsions (...,) N m."""
    f_n, u1, u2 = local
    mu, gamma = model.friction, model.torsional_friction
    if mu == 0:
        out = np.minimum(f_n, -np.hypot(u1, u2))
    elif model.friction_model == "coulomb":
        t = np.hypot(u1, u2)
        if gamma > 0:
            t = np.hypot(t, mu * torsion / gamma)
        return np.asarray((mu * f_n - t) / math.sqrt(1.0 + mu * mu))
    else:
        coords = np.stack([f_n, u1, u2]).reshape(3, -1)
        facets = pyramid_facets(model)
        out = (facets @ coords).min(axis=0).reshape(f_n.shape)  # (the nearest facet's distance)
    if gamma > 0:
        out = np.minimum(out, (gamma * f_n - np.abs(torsion)) / gamma)
    return np.asarray(out)


def pyramid_facets(model: ContactModel) -> FloatArray:
    """(m, 3) float: the inward unit normals of the pyramid's facets in the contact frame
    (``n_in``, ``t1``, ``t2``; facet ``j`` between edges ``j`` and ``j + 1``)."""
    half = math.pi / model.cone_edges
    mid = cone_angles(model.cone_edges) + half
    a_n = model.friction * math.cos(half)
    norm = math.hypot(a_n, 1.0)
    return np.stack([np.full(len(mid), a_n), -np.cos(mid), -np.sin(mid)], 1) / norm


def torque_columns(cols: Columns, jacobians: FloatArray) -> FloatArray:
    """(n, d, dof) float, N m per N: each variable's joint torques ``J_i^T force_ik``
    (``jacobians`` (n, 3, dof))."""
    return np.asarray(np.einsum("ikc,icj->ikj", cols.force, jacobians))


def dual_margins(
    cols: Columns,
    direction: FloatArray,
    bound: FloatArray,
    torque: FloatArray | None = None,
    joint: FloatArray | None = None,
) -> FloatArray:
    """(n,) float: how far each contact's ``y_i = W_i^T c + z_i normal_i (+ T_i^T v)`` is
    inside the dual of its cone (>= 0: ``c . W_i x + z_i f_n(x) + v . T_i x >= 0`` for every
    ``x`` of the cone), with ``torque`` (n, d, dof) the variables' joint torques
    (:func:`torque_columns`) and ``joint`` (dof,) their multipliers ``v``. Rays: the smallest
    ``y_ij``; second-order: ``y_0 / sigma_0 - ||y' / sigma'||``."""
    y = cols.wrench @ direction + bound[:, None] * cols.normal
    if torque is not None and joint is not None:
        y = y + torque @ joint
    if cols.kind == "rays":
        return np.asarray(y.min(axis=1))
    s = y / cols.sigma
    return np.asarray(s[:, 0] - np.linalg.norm(s[:, 1:], axis=1))
