"""Campus files the tests derive from the embedded one."""

from __future__ import annotations

from pathlib import Path

from edge_agent.config.campus import DEFAULT_CAMPUS

HEAT_WAVE = """
[ambient]
note = "A heat wave: 38 degC all day (B4 saturates above 36.5 degC, B3 above 37.5 degC)."
profile = [{ time = "00:00", temperature = "38.0 degC" }]

"""


def heat_wave_file(directory: Path) -> Path:
    text = DEFAULT_CAMPUS.read_text()
    start, end = text.index("[ambient]"), text.index("[control]")
    path = directory / "campus-38degC.toml"
    path.write_text(text[:start] + HEAT_WAVE + text[end:])
    return path


RISING_HEAT = """
[ambient]
note = "Heat rising over a 16:00-17:00 event: 35 degC to 37 degC (B4 saturates at 36.5 degC)."
profile = [
    { time = "00:00", temperature = "28.0 degC" },
    { time = "12:00", temperature = "33.0 degC" },
    { time = "16:00", temperature = "35.0 degC" },
    { time = "17:00", temperature = "37.0 degC" },
    { time = "19:00", temperature = "35.0 degC" },
    { time = "23:59", temperature = "28.0 degC" },
]

"""


def rising_heat_file(directory: Path) -> Path:
    """The embedded campus under an ambient of 35 °C at 16:00 rising to 37 °C at 17:00
    (issue 20 item 4: B4 saturates at 16:45 mid-event, B5 is cut off behind it)."""
    text = DEFAULT_CAMPUS.read_text()
    start, end = text.index("[ambient]"), text.index("[control]")
    path = directory / "campus-35-to-37degC.toml"
    path.write_text(text[:start] + RISING_HEAT + text[end:])
    return path
