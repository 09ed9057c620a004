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
