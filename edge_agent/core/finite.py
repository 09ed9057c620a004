"""Defence in depth against non-finite measurements inside the control core.

The wire decoder and the plant adapters already refuse non-finite values (and the run-time
reading guard holds a bad sensor's last good value); this is the last line, inside
:class:`~edge_agent.core.consensus.ConsensusCore`, so that one NaN can never make the observer state
NaN for good or switch the comfort guard off: a non-finite entry is replaced by the last
finite value seen for that entry (the fallback before any), and counted.  The all-finite case,
every period but the rare bad one, costs one ``isfinite`` per input.
"""

from __future__ import annotations

import math

import numpy as np

from edge_agent.core.arrays import FloatArray


def all_finite(*values: FloatArray | float) -> bool:
    """Every entry of every value is finite (a few µs: it runs every control period)."""
    for value in values:
        if isinstance(value, float):
            if not math.isfinite(value):
                return False
        else:
            # not x·x (one BLAS call): BLAS threads that dot product from ~10^4 entries on,
            # and on a busy machine each call then cost milliseconds (3.6 ms at 10,000
            # buildings: half of a district's run); isfinite stays a few µs
            if not np.isfinite(value).all():
                return False
    return True


class LastFinite:
    """Holds the last finite value of each entry of a measurement vector of ``fallback``'s
    shape (a scalar measurement, e.g. one ambient for every building, is broadcast)."""

    def __init__(self, fallback: FloatArray) -> None:
        self.last: FloatArray | float = np.array(fallback, dtype=np.float64)
        self.shape = np.shape(fallback)
        self.rejected = np.zeros(self.shape, dtype=np.int64)  # per entry, since start

    def remember(self, values: FloatArray | float) -> None:
        """Keep ``values`` (all finite, not modified in place later) as the last good ones."""
        self.last = values

    def hold(self, values: FloatArray | float) -> FloatArray:
        """``values`` with every non-finite entry replaced by that entry's last finite one."""
        array = np.broadcast_to(np.asarray(values, dtype=np.float64), self.shape)
        finite = np.isfinite(array)
        self.rejected += ~finite
        held = np.where(finite, array, np.broadcast_to(self.last, self.shape))
        self.last = held
        return np.asarray(held, dtype=np.float64)

    @property
    def total_rejected(self) -> int:
        return int(self.rejected.sum())
