"""Which EnergyPlus prototype stands behind each building of the EnergyPlus campus.

``campus-launch --plant energyplus`` starts one ``virtual-bms --physics energyplus`` per
building of the campus file; this table says which prototype each building id is.  The campus
file (``--campus``, default ``campus-energyplus.toml`` next to this module) is what the *agents*
believe about the buildings; the table is what the buildings *are*.  The weather and the date
are the launcher's (``--weather``, ``--date``).
"""

from __future__ import annotations

from pathlib import Path

from edge_agent.config.campus import CampusConfig

ENERGYPLUS_CAMPUS = Path(__file__).resolve().parent / "campus-energyplus.toml"

# building id → prototype (deploy/energyplus/catalogue.py); six buildings drawing about 1 MW
# together on a hot Denver July weekday (docs/energyplus.md, "The campus")
PLANT: dict[str, str] = {
    "E0": "office_medium",
    "E1": "hotel_large",
    "E2": "office_medium",  # a second one: hotel_small warms up for minutes
    "E3": "school_primary",
    "E4": "retail_standalone",
    "E5": "retail_stripmall",
}


class PlantError(ValueError):
    """A campus building with no prototype behind it."""


def prototypes_of(campus: CampusConfig) -> dict[str, str]:
    """The prototype of every building of ``campus``; PlantError names the ones missing."""
    missing = [b for b in campus.ids if b not in PLANT]
    if missing:
        raise PlantError(f"no EnergyPlus prototype for building(s) {', '.join(missing)} "
                         f"(deploy/energyplus/campus_plant.py knows {', '.join(PLANT)})")
    return {b: PLANT[b] for b in campus.ids}
