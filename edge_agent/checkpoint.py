"""The own-power observer's checkpoint: its bias ŵ, saved every tick, restored on a restart.

ŵ is a slowly varying model offset; assuming the building settled, as a first start does,
would be wrong mid-event by the building's comfort rate.  Written atomically
(``edge_agent/config/state.py``).
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import numpy as np

from edge_agent.config.state import write_json_atomic
from edge_agent.core.consensus import ConsensusCore, ObserverCheckpoint

MAX_PLAUSIBLE_BIAS = 1e-2  # |ŵ| [1/s]: far beyond any model offset of a real building


def save_observer(path: Path, checkpoint: ObserverCheckpoint) -> None:
    """One building's observer checkpoint: ``{"bias": ŵ, "samples": k}``."""
    write_json_atomic(path, {"bias": checkpoint.bias[0], "samples": checkpoint.samples})


def load_observer(path: Path) -> ObserverCheckpoint:
    """The checkpoint of :func:`save_observer`; ValueError (or OSError) if it cannot be used."""
    try:
        data = json.loads(path.read_text())
        bias, samples = float(data["bias"]), int(data["samples"])
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{type(exc).__name__}: {exc}") from None
    if not math.isfinite(bias) or abs(bias) > MAX_PLAUSIBLE_BIAS or samples < 0:
        raise ValueError(f"bias {bias!r}, samples {samples!r}")
    return ObserverCheckpoint(bias=(bias,), samples=samples)


class ObserverCheckpointFile:
    """The meter observer's checkpoint of one agent: saved every tick, restored on start."""

    def __init__(self, path: Path, log: logging.Logger) -> None:
        self.path = path
        self.log = log

    def save(self, core: ConsensusCore) -> None:
        save_observer(self.path, core.checkpoint())

    def restore(self, core: ConsensusCore, comfort_index: float, power_kw: float) -> None:
        """Resume ``core`` from the file if there is a usable one (else say why not)."""
        if not self.path.exists():
            return
        try:
            checkpoint = load_observer(self.path)
        except (OSError, ValueError) as exc:
            self.log.warning("observer state %s not used (%s): assuming a settled building",
                             self.path, exc)
            return
        core.restore(checkpoint, np.array([comfort_index]), np.array([power_kw]))
        self.log.warning("observer state restored from %s: bias %.3e after %d samples",
                         self.path, checkpoint.bias[0], checkpoint.samples)
