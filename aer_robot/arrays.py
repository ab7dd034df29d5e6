"""Array type aliases of every layer above the device package (one home; thesis-neutral).

``FloatArray``: float64 arrays (angles in rad, torques in N.m, times in s...); ``IndexArray``:
index arrays (``np.intp``: DOF, joint, body or row numbers). The Dynamixel device package,
which imports nothing of AER, keeps its own (register values are int64 there).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.intp]

__all__ = ["FloatArray", "IndexArray"]
