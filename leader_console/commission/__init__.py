"""Commissioning a building's campus-file row from its BMS trend log (docs/commissioning.md)."""
