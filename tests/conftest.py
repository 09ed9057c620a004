"""Shared fixtures: the embedded campus, loaded once; integration tests share the machine."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from machine_share import machine_share

from edge_agent.config.campus import CampusConfig, load_campus
from leader_console.simulation.simulate import Campus

os.environ.setdefault("RERUN", "off")
os.environ.setdefault("RERUN_ANALYTICS", "0")


@pytest.fixture(scope="session")
def campus_config() -> CampusConfig:
    return load_campus()


@pytest.fixture(scope="session")
def campus(campus_config: CampusConfig) -> Campus:
    return Campus.from_config(campus_config)


@pytest.fixture(autouse=True)
def _share_the_machine(request: pytest.FixtureRequest) -> Iterator[None]:
    """Under pytest-xdist: an ``exclusive`` test runs alone (tests/machine_share.py)."""
    if request.node.get_closest_marker("integration") is None:
        yield
        return
    with machine_share(request.node.get_closest_marker("exclusive") is not None):
        yield


# Wall seconds of the longest integration test files, measured on the 2-core CI machine: under
# pytest-xdist (``-n 2 --maxschedchunk 1``, one test at a time to the next free worker) the
# longest start first, so that the two workers end together (longest-processing-time first).
LONG_FILES_S = {
    "test_bms_campus.py": 270, "test_openadr.py": 190, "test_hosts_leader_restart.py": 105,
    "test_console_campus.py": 88, "test_fault_campus.py": 190, "test_agent_campus.py": 81,
    "test_hosts_router_failover.py": 80, "test_hosts_try_multihost.py": 80,
    "test_dashboard_campus.py": 90, "test_hosts_campus_and_clock.py": 56,
    "test_fault_fuzz.py": 40, "test_wheel_install.py": 57, "test_openadr3.py": 70,
    "test_openadr_2b.py": 81, "test_calendar_midnight.py": 57, "test_calendar_weather.py": 50,
    "test_calendar_week.py": 15, "test_energyplus_run.py": 40, "test_energyplus_bms.py": 30,
}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The longest exclusive test first, the unit tests beside it (they take no lock: the
    other worker would only wait), then the other exclusive tests (one at a time anyway), then
    the integration tests by their file's measured duration, longest first."""
    def exclusive(item: pytest.Item) -> bool:
        return item.get_closest_marker("exclusive") is not None

    def integration(item: pytest.Item) -> bool:
        return item.get_closest_marker("integration") is not None

    longest = max((i for i in items if integration(i) and exclusive(i)),
                  key=lambda i: LONG_FILES_S.get(i.path.name, 0), default=None)

    def order(item: pytest.Item) -> tuple[int, float]:
        if item is longest:
            return 0, 0.0
        if not integration(item):
            return 1, 0.0
        if exclusive(item):
            return 2, 0.0
        return 3, -LONG_FILES_S.get(item.path.name, 0)

    items.sort(key=order)
