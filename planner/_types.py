"""Named array aliases. Rows are items; units are metres in the object frame."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

#: (n, 3) float, metres, object frame
Points = FloatArray
#: (n, 3) float, unit outward surface normals
Normals = FloatArray
#: (n, 6) float, normalised wrenches (force; torque / torque_scale)
Wrenches = FloatArray


def readonly(arr: npt.ArrayLike) -> FloatArray:
    """A float64 copy of ``arr`` that cannot be written (arrays held by frozen results)."""
    out = np.array(arr, dtype=np.float64)
    out.setflags(write=False)
    return out
