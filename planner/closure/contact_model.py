"""The contact model: how every finger touches the object, as one typed description.

The same few numbers decide every wrench the engine builds (friction, cone edges, the
friction law, soft or hard fingers, the torque frame); :class:`ContactModel` carries them
together through :func:`planner.nth_finger`, :func:`planner.plan`,
:func:`planner.evaluate_grasp` and :func:`planner.synthesize` instead of six loose arguments.
It is checked once, at the public boundary (:func:`planner.validation.checked_contact_model`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from planner._types import FloatArray
from planner.closure.wrenches import primitive_wrenches

FrictionModel = Literal["linearized", "coulomb"]


@dataclass(frozen=True)
class ContactModel:
    """Every finger's contact with the object.

    Attributes
    ----------
    friction : float
        Coulomb coefficient mu, 0 < mu <= 100 (the same at every finger).
    cone_edges : int
        Edges m of each linearised friction cone, 3..64 (under ``"coulomb"`` only the
        resolution of the quality's linearisation: the brackets of the decision have
        :data:`planner.closure.bracket.BRACKET_EDGES` edges).
    friction_model : "coulomb" (default) or "linearized"
        The true cone ``||f_t|| <= mu f_n``, or the ``cone_edges``-edge polygon inscribed in
        it (the paper's model; the only one of ``method="sufficient"``).
    torsional_friction : float, metres
        gamma: 0 (hard fingers) or soft fingers resisting a torsion ``|tau_n| <= gamma f_n``
        about their normal (>= 1e-6 m).
    center : (3,) float, metres, optional
        The torque reference point (the centre of mass); None until the object sets it.
    torque_scale : float, metres, optional
        rho: torques are divided by it; None until the object (or the points) set it.
    """

    friction: float = 0.5
    cone_edges: int = 8
    friction_model: FrictionModel = "coulomb"
    torsional_friction: float = 0.0
    center: FloatArray | None = None
    torque_scale: float | None = None

    def framed(self, center: FloatArray, torque_scale: float) -> ContactModel:
        """The same model in the torque frame ``center`` (3,) metres, ``torque_scale`` metres."""
        return replace(self, center=center, torque_scale=torque_scale)

    @property
    def frame(self) -> tuple[FloatArray, float]:
        """``(center, torque_scale)``; an error before :meth:`framed` set them."""
        if self.center is None or self.torque_scale is None:
            raise ValueError("the contact model has no torque frame yet (see framed)")
        return self.center, self.torque_scale

    def wrenches(self, points: FloatArray, normals: FloatArray) -> FloatArray:
        """(n, g, 6) float: the linearised primitive wrenches of contacts at ``points`` (n, 3)
        metres with unit ``normals`` (n, 3) (:func:`planner.closure.wrenches.primitive_wrenches`;
        g = m, or 2 m for soft fingers), in this model's frame."""
        c, rho = self.frame
        return primitive_wrenches(
            points, normals, self.friction, self.cone_edges, c, rho, self.torsional_friction
        )
