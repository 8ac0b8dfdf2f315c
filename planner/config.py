"""Tolerances shared by every test, in one frozen object passed explicitly."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Tolerances:
    """Numerical tolerances. All are relative to the data's scale: wrenches are normalised
    (unit forces, torques divided by the torque scale), so the values below are dimensionless.

    Attributes
    ----------
    strict : float
        A margin must exceed this to count as strictly positive (force closure is a strict
        condition: the origin strictly inside the hull). Values in ``[-strict, strict]`` are
        boundary cases and count as *not* force closure, for every method alike.
    rank : float
        Relative singular-value threshold for the rank of a set of wrenches.
    basis_condition : float
        A 6-subset of fixed wrenches is used as a basis only if its condition number is below this.
    facet_dedupe : float
        Two facet normals closer than this (Euclidean, unit normals) are the same facet.
    conic : float
        Under the Coulomb law (:mod:`planner.closure.coulomb`), a conic margin ``t*`` (the
        smallest contact slack of a unit total normal force) must exceed this to count as force
        closure: the interior-point solver's accuracy (about 1e-8) is coarser than ``strict``,
        so its boundary band is wider.
    """

    strict: float = 1e-9
    rank: float = 1e-9
    basis_condition: float = 1e6
    facet_dedupe: float = 1e-7
    conic: float = 1e-7


DEFAULT_TOLERANCES = Tolerances()
