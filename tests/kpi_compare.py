"""Two KPI trees (``event_kpis``) compared number by number."""

from __future__ import annotations

import math
from typing import Any

RELATIVE = 1e-9


def differences(full: Any, streamed: Any, path: str = "", relative: float = RELATIVE
                ) -> list[str]:
    """Where two KPI trees differ by more than ``relative`` (nan equals nan; wall times are
    not compared)."""
    if isinstance(full, dict):
        if set(full) != set(streamed):
            return [f"{path}: keys {sorted(set(full) ^ set(streamed))}"]
        return [d for key in full for d in differences(full[key], streamed[key],
                                                       f"{path}.{key}", relative)]
    if isinstance(full, list):
        if len(full) != len(streamed):
            return [f"{path}: {len(full)} != {len(streamed)} items"]
        return [d for i, (a, b) in enumerate(zip(full, streamed, strict=True))
                for d in differences(a, b, f"{path}[{i}]", relative)]
    if isinstance(full, float) and isinstance(streamed, float):
        if path.endswith("wall_time_s") or (math.isnan(full) and math.isnan(streamed)):
            return []
        close = math.isclose(full, streamed, rel_tol=relative, abs_tol=1e-300)
        return [] if close else [f"{path}: {full!r} != {streamed!r}"]
    return [] if full == streamed else [f"{path}: {full!r} != {streamed!r}"]
