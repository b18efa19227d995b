"""Type aliases shared by the package (for annotations only)."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

#: A float array of any shape. ``floating`` rather than ``float64``: numpy's stubs type the
#: result of arithmetic on float64 arrays as ``floating[Any]``; every array the package makes
#: is float64 at run time.
FloatArray = npt.NDArray[np.floating[Any]]
