"""The design cooling capacity EnergyPlus sized for a prototype, from its ``eplusout.eio``.

The prototypes autosize their equipment on the design days of their (Denver) sizing periods;
EnergyPlus writes every autosized value as a ``Component Sizing Information`` line.  The
building's cooling capacity here is the sum of its cooling *sources*: each DX cooling coil's
largest "Gross Rated Total Cooling Capacity" (a two-speed coil reports one per speed) plus each
chiller's "Reference Capacity".  Chilled-water coils are not added (their chillers are the
source).  Units: kW (the file's W / 1000).
"""

from __future__ import annotations

from pathlib import Path


def design_cooling_kw(eio: Path) -> float | None:
    """The sum above, or None if the file lists no cooling source."""
    sources: dict[tuple[str, str], float] = {}
    for line in eio.read_text(errors="replace").splitlines():
        parts = [p.strip() for p in line.split(",")]
        if len(parts) < 5 or parts[0] != "Component Sizing Information":
            continue
        kind, name, description = parts[1], parts[2], parts[3]
        dx = (kind.startswith("Coil:Cooling:DX")
              and "Gross Rated Total Cooling Capacity" in description)
        chiller = kind.startswith("Chiller:") and "Reference Capacity" in description
        if not (dx or chiller):
            continue
        try:
            watts = float(parts[4])
        except ValueError:
            continue
        key = (kind.lower(), name.lower())
        sources[key] = max(sources.get(key, 0.0), watts)
    return sum(sources.values()) / 1000.0 if sources else None
