"""The array types of the vectorized mathematics: one entry per building (or per sample)."""

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
