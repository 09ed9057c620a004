"""The campus's public holidays (the ``holidays`` package): never similar days of a baseline.

Utilities exclude holidays from the similar days of a customer baseline (CAISO's and PJM's
rules both do); the campus file names whose holidays it keeps (``holidays = { country = "US",
subdivision = "CA" }``), observed days included (2026-07-03 for the 4th of July).
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterable

from edge_agent.config.campus import HolidayConfig


def campus_holidays(config: HolidayConfig | None, days: Iterable[dt.date]) -> dict[dt.date, str]:
    """Holiday → its name, for the years of ``days`` (empty without a holiday config)."""
    if config is None:
        return {}
    years = sorted({d.year for d in days})
    if not years:
        return {}
    # measured lazy import: the holidays package takes ~0.8 s to import, paid only here
    import holidays
    calendar = holidays.country_holidays(config.country, subdiv=config.subdivision,
                                         years=years)
    return {d: str(name) for d, name in calendar.items()}
