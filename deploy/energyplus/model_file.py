"""Prepare a prototype IDF for a run: a copy in the run directory, edited as text.

What is changed (everything else of the prototype stays byte-identical, ``idf.edit``):

- every ``RunPeriod`` is replaced by one, ``deploy-energyplus``, from the first to the last
  chosen calendar day, its *Day of Week for Start Day* the real weekday of the first day (else
  EnergyPlus starts on the prototype's "Sunday" and the building runs unoccupied at its
  setback); Begin/End Year left blank (EnergyPlus picks a year with that weekday; the TMY3
  weather is a typical year anyway); weather-file holidays off, the weather file's daylight
  saving period off (the one below is used), weekend-holiday rule off, rain and snow on;
- ``RunPeriodControl:DaylightSavingTime`` is replaced by the daylight saving period of the
  campus time zone in that year (none if the zone has none), so the building's schedules follow
  the campus's civil clock; EnergyPlus's own clock stays local *standard* time
  (``runner.py`` maps it to UTC with the zone's standard offset);
- ``Timestep`` becomes ``TIMESTEPS_PER_HOUR`` (60: one-minute zone steps, the trend log's row
  and the virtual BMS's update; a prototype day takes ~5-7 s wall at 60);
- ``SimulationControl``: zone, system and plant sizing stay on (the prototypes autosize their
  equipment); sizing-period simulations and HVAC sizing simulation off, the weather-file run
  period on;
- output that costs time and nothing here reads is removed: ``Output:Variable``,
  ``Output:Meter*``, ``Output:Table:*``, ``OutputControl:Table:Style``, ``Output:SQLite``,
  ``Output:JSON``, ``Output:EnergyManagementSystem``; the runner reads its values through the
  runtime API instead.  ``OutputControl:Files`` turns off the files nobody reads (at one-minute
  steps the zone-sizing CSV alone is ~14 MB for a school): CSV, MTR, ESO, tabular, SQLite,
  JSON, audit, the sizing CSVs, DXF, BND, RDD, MDD, MTD.  The ``.eio`` (with the design
  capacities), ``eplusout.err`` and ``eplusout.end`` stay.
"""

from __future__ import annotations

import datetime as dt
import shutil
from dataclasses import dataclass
from pathlib import Path
from zoneinfo import ZoneInfo

from deploy.energyplus import idf

TIMESTEPS_PER_HOUR = 60
RUN_PERIOD_NAME = "deploy-energyplus"
MAX_DAYS = 366
REMOVED_OUTPUTS = (
    "Output:Variable", "Output:Meter", "Output:Meter:MeterFileOnly", "Output:Meter:Cumulative",
    "Output:Meter:Cumulative:MeterFileOnly", "Output:Table:SummaryReports",
    "Output:Table:Monthly", "Output:Table:TimeBins", "Output:Table:Annual",
    "OutputControl:Table:Style", "Output:SQLite", "Output:JSON",
    "Output:EnergyManagementSystem", "Output:VariableDictionary",
)
REPLACED = ("RunPeriod", "RunPeriodControl:DaylightSavingTime", "Timestep", "SimulationControl",
            "OutputControl:Files")
# OutputControl:Files, in its IDD order (EnergyPlus 25.2); the fields after MTD stay default
OUTPUT_FILES = (("No", "Output CSV"), ("No", "Output MTR"), ("No", "Output ESO"),
                ("Yes", "Output EIO"), ("No", "Output Tabular"), ("No", "Output SQLite"),
                ("No", "Output JSON"), ("No", "Output AUDIT"), ("No", "Output Space Sizing"),
                ("No", "Output Zone Sizing"), ("No", "Output System Sizing"),
                ("No", "Output DXF"), ("No", "Output BND"), ("No", "Output RDD"),
                ("No", "Output MDD"), ("No", "Output MTD"))


@dataclass(frozen=True)
class RunDays:
    """The calendar days a run simulates: ``days`` local days from ``first``."""

    first: dt.date
    days: int = 1

    def __post_init__(self) -> None:
        if not 1 <= self.days <= MAX_DAYS:
            raise ValueError(f"days must be 1…{MAX_DAYS}; got {self.days}")
        if self.last.year != self.first.year:
            # EnergyPlus wraps a run period over New Year onto the same weather year; the
            # weekday bookkeeping here does not follow it
            raise ValueError(f"the run {self.first}…{self.last} crosses a New Year; split it")

    @property
    def last(self) -> dt.date:
        return self.first + dt.timedelta(days=self.days - 1)


def daylight_saving_days(year: int, time_zone: str) -> tuple[dt.date, dt.date] | None:
    """The first and the last-switch day of ``time_zone``'s daylight saving time in ``year``
    (the days whose noon is, resp. is no longer, on summer time); None if it has none."""
    zone = ZoneInfo(time_zone)
    day = dt.date(year, 1, 1)
    on = [bool(dt.datetime(year, d.month, d.day, 12, tzinfo=zone).dst())
          for d in (day + dt.timedelta(days=k) for k in range(366 if _leap(year) else 365))]
    if not any(on) or all(on):
        return None  # none, or the southern hemisphere's wrap-around: not supported here
    begin = on.index(True)
    end = begin + on[begin:].index(False) if False in on[begin:] else len(on) - 1
    return day + dt.timedelta(days=begin), day + dt.timedelta(days=end)


def _leap(year: int) -> bool:
    return year % 4 == 0 and (year % 100 != 0 or year % 400 == 0)


def run_objects(days: RunDays, time_zone: str) -> list[str]:
    """The objects that replace ``REPLACED``."""
    objects = [
        idf.render("SimulationControl", [
            ("Yes", "Do Zone Sizing Calculation"), ("Yes", "Do System Sizing Calculation"),
            ("Yes", "Do Plant Sizing Calculation"), ("No", "Run Simulation for Sizing Periods"),
            ("Yes", "Run Simulation for Weather File Run Periods"),
            ("No", "Do HVAC Sizing Simulation for Sizing Periods"),
            ("1", "Maximum Number of HVAC Sizing Simulation Passes")]),
        idf.render("Timestep", [(str(TIMESTEPS_PER_HOUR), "Number of Timesteps per Hour")]),
        idf.render("OutputControl:Files", OUTPUT_FILES),
        idf.render("RunPeriod", [
            (RUN_PERIOD_NAME, "Name"), (str(days.first.month), "Begin Month"),
            (str(days.first.day), "Begin Day of Month"), ("", "Begin Year"),
            (str(days.last.month), "End Month"), (str(days.last.day), "End Day of Month"),
            ("", "End Year"), (days.first.strftime("%A"), "Day of Week for Start Day"),
            ("No", "Use Weather File Holidays and Special Days"),
            ("No", "Use Weather File Daylight Saving Period"),
            ("No", "Apply Weekend Holiday Rule"), ("Yes", "Use Weather File Rain Indicators"),
            ("Yes", "Use Weather File Snow Indicators")]),
    ]
    dst = daylight_saving_days(days.first.year, time_zone)
    if dst is not None:
        objects.append(idf.render("RunPeriodControl:DaylightSavingTime", [
            (f"{dst[0].month}/{dst[0].day}", "Start Date"),
            (f"{dst[1].month}/{dst[1].day}", "End Date")]))
    return objects


def prepare_text(text: str, days: RunDays, time_zone: str) -> str:
    """The prototype's text with the run's changes (module docstring)."""
    edited, _ = idf.edit(text, (*REPLACED, *REMOVED_OUTPUTS), run_objects(days, time_zone))
    return edited


def prepare(model: Path, weather: Path, run_dir: Path, days: RunDays, time_zone: str
            ) -> tuple[Path, Path]:
    """``run_dir/in.idf`` and ``run_dir/in.epw``, ready for EnergyPlus."""
    run_dir.mkdir(parents=True, exist_ok=True)
    prepared = run_dir / "in.idf"
    prepared.write_text(prepare_text(model.read_text(errors="replace"), days, time_zone))
    epw = run_dir / "in.epw"
    shutil.copyfile(weather, epw)
    return prepared, epw
