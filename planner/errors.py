"""Exceptions raised by the planner (warnings are strings in each result's ``warnings``).

The tree::

    PlannerError                    base of everything the planner raises on purpose
    ├── InputError (ValueError)     an argument is invalid: names the field, what was expected
    │   └── DegenerateContactsError the fixed contacts do not span the wrench space (aligned)
    ├── SolverError (RuntimeError)  a numerical back end (qhull, an LP) failed on valid input
    └── MissingDependencyError      an optional extra is not installed (``pip install .[sim]``)
        (ImportError)
"""

from __future__ import annotations


class PlannerError(Exception):
    """Base class of every error the planner raises on purpose."""


class InputError(PlannerError, ValueError):
    """An argument is invalid.

    Attributes
    ----------
    field : str
        Name of the offending argument (``"fixed_points"``, ``"friction"``, ...).
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class LimitError(InputError):
    """The input is valid in form but larger than a configured limit (``max_faces``)."""


class DegenerateContactsError(InputError):
    """The fixed contacts' primitive wrenches have rank < 6 (for example three aligned contacts,
    the paper's Proposition 6), so no n-th finger can complete force closure with them."""

    def __init__(self, field: str, message: str, rank: int) -> None:
        super().__init__(field, message)
        self.rank = rank


class SolverError(PlannerError, RuntimeError):
    """A numerical back end failed on valid input (never a disguised "not force closure")."""


class MissingDependencyError(PlannerError, ImportError):
    """A feature needs a package of an optional extra that is not installed (the simulator's
    ``mujoco``: ``pip install 'grasp-planner[sim]'``).

    Attributes
    ----------
    package : str
        The missing package's import name (``"mujoco"``, ``"coacd"``).
    """

    def __init__(self, package: str, message: str) -> None:
        super().__init__(message, name=package)
        self.package = package
