"""Shared fixtures: the embedded campus, loaded once."""

from __future__ import annotations

import os

import pytest

from edge_agent.config import CampusConfig, load_campus
from leader_console.simulate import Campus

os.environ.setdefault("RERUN", "off")
os.environ.setdefault("RERUN_ANALYTICS", "0")


@pytest.fixture(scope="session")
def campus_config() -> CampusConfig:
    return load_campus()


@pytest.fixture(scope="session")
def campus(campus_config: CampusConfig) -> Campus:
    return Campus.from_config(campus_config)
