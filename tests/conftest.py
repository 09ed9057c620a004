"""Shared fixtures: the embedded campus, loaded once; integration tests share the machine."""

from __future__ import annotations

import json
import os
import resource
import time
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
def _record_cost(request: pytest.FixtureRequest, _share_the_machine: None) -> Iterator[None]:
    """With ``CAMPUS_DR_TEST_COST=FILE``: append each test's wall span (its wait for the
    machine left out) and CPU seconds (this worker and the processes it reaped) as a JSON
    line, to keep FILE_S and the markers true."""
    path = os.environ.get("CAMPUS_DR_TEST_COST")
    if not path:
        yield
        return

    def cpu() -> float:
        own, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF,
                                                       resource.RUSAGE_CHILDREN))
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    start, cpu0 = time.time(), cpu()
    yield
    line = {"test": request.node.nodeid, "worker": os.environ.get("PYTEST_XDIST_WORKER", ""),
            "start": start, "end": time.time(), "cpu": cpu() - cpu0}
    with open(path, "a", encoding="utf-8") as out:
        out.write(json.dumps(line) + "\n")


@pytest.fixture(autouse=True)
def _share_the_machine(request: pytest.FixtureRequest) -> Iterator[None]:
    """Under pytest-xdist an integration test holds its load of the machine while it runs
    (tests/machine_share.py); the unit tests take no part."""
    if request.node.get_closest_marker("integration") is None:
        yield
        return
    with machine_share(load(request.node)):
        yield


# Wall seconds of the integration test files (a file's tests in all), measured on the 2-core
# CI machine under pytest-xdist (CAMPUS_DR_TEST_COST; tests sharing the machine by their
# loads): they start longest first, so that the workers end together (longest-processing-time
# first); a file not listed counts as 10 s.
FILE_S = {
    "test_bms_campus.py": 258, "test_hosts_try_multihost.py": 249, "test_openadr.py": 197,
    "test_fault_campus.py": 191, "test_wheel_install.py": 143, "test_dashboard_campus.py": 124,
    "test_hosts_leader_restart.py": 105, "test_console_campus.py": 96, "test_agent_campus.py": 90,
    "test_exclude_campus.py": 87, "test_openadr_2b.py": 86, "test_hosts_router_failover.py": 84,
    "test_hosts_portfolio.py": 75, "test_openadr3.py": 70,
    "test_calendar_independent_starts.py": 69, "test_energyplus_run.py": 65,
    "test_exclude_bms.py": 61, "test_commission_energyplus.py": 61,
    "test_calendar_midnight.py": 57, "test_hosts_campus_and_clock.py": 56,
    "test_calendar_weather.py": 51, "test_reproduction_doc_exact.py": 40,
    "test_heat_wave_cli.py": 39, "test_bms_plant.py": 31, "test_virtual_bms.py": 29,
    "test_energyplus_bms.py": 28, "test_security.py": 26, "test_bms_discover.py": 22,
    "test_openadr3_notices.py": 19, "test_agent_lifecycle.py": 18, "test_console_cli.py": 15,
    "test_openadr_tls.py": 14, "test_cli_errors.py": 14, "test_calendar_week.py": 13,
    "test_isolation_reported.py": 13, "test_hosts_sd_notify.py": 11, "test_launcher.py": 10,
    "test_dashboard.py": 10, "test_bms_agent.py": 9, "test_agent_isolation.py": 8,
    "test_district_kpis.py": 8, "test_meter_history.py": 7, "test_hosts_systemd_units.py": 7,
    "test_lean_imports.py": 6, "test_recovery_cli.py": 4, "test_reading_faults.py": 4,
    "test_hosts_secure_default.py": 3, "test_fault_fuzz.py": 56,
}

# The cores an integration test holds while it runs (tests/machine_share.py): by ``file::test``
# (without parameters) or by file, else DEFAULT_CORES.  What it uses, measured as for FILE_S
# (CPU seconds of the test and the processes it started, over its wall time, rounded up to
# 0.1), or, where its assertions are sensitive to wall-clock timing, what it reserves so that
# the processes beside it cannot make it miss a deadline; a test marked ``timing`` (it asserts
# on wall-clock timing: a watchdog's timeout, a loop's rate) reserves TIMING_CORES.
CORES = {
    # reserved: twelve processes at 60x and the watchdog's wall-clock timeout (uses 1.3)
    "test_bms_campus.py": 1.4,
    # reserved: with a second campus test beside it B3's lost and late inputs pile up (200
    # late at B3/B4 instead of ~30) and the error measures the machine, not the loss (0.4)
    "test_fault_campus.py::test_commitment_met_with_packet_loss": 1.0,
    # reserved: a BMS agent's ticks beside seven processes (test_bms_campus.py's; 0.6)
    "test_exclude_bms.py": 0.8,
    # reserved: every process starts each tick within 50 ms of the others (0.2)
    "test_calendar_independent_starts.py": 0.5,
    # reserved: a notice within 2 s, a reminder before the deadline (0.2)
    "test_openadr3_notices.py": 0.5,
    # measured
    "test_hosts_secure_default.py": 1.2, "test_recovery_cli.py": 1.1, "test_fault_fuzz.py": 1.1,
    "test_launcher.py": 1.1, "test_commission_energyplus.py": 0.9, "test_bms_agent.py": 0.9,
    "test_dashboard_campus.py": 0.9, "test_bms_plant.py": 0.8, "test_lean_imports.py": 0.8,
    "test_console_campus.py": 0.8, "test_agent_campus.py": 0.7, "test_bms_discover.py": 0.6,
    "test_openadr.py": 0.6, "test_district_kpis.py": 0.6, "test_fault_campus.py": 0.6,
    "test_hosts_try_multihost.py::test_try_multihost_passes": 0.8,
    "test_hosts_try_multihost.py": 0.2, "test_calendar_week.py": 0.5, "test_openadr3.py": 0.5,
    "test_wheel_install.py": 0.5, "test_virtual_bms.py": 0.5, "test_console_cli.py": 0.5,
    "test_exclude_campus.py": 0.5, "test_openadr_2b.py": 0.5, "test_energyplus_bms.py": 0.4,
    "test_calendar_midnight.py": 0.4, "test_hosts_portfolio.py": 0.4,
    "test_hosts_systemd_units.py": 0.4, "test_energyplus_run.py": 0.4,
    "test_hosts_router_failover.py": 0.4, "test_heat_wave_cli.py": 0.3, "test_dashboard.py": 0.3,
    "test_openadr_tls.py": 0.3, "test_reproduction_doc_exact.py": 0.3,
    "test_agent_lifecycle.py": 0.3, "test_meter_history.py": 0.3, "test_cli_errors.py": 0.3,
    "test_hosts_campus_and_clock.py": 0.3, "test_hosts_sd_notify.py": 0.2, "test_security.py": 0.2,
    "test_agent_isolation.py": 0.2, "test_calendar_weather.py": 0.2,
    "test_hosts_leader_restart.py": 0.2, "test_isolation_reported.py": 0.2,
    "test_reading_faults.py": 0.1,
}
DEFAULT_CORES = 0.5
TIMING_CORES = 1.0
UNIT_S = 55.0  # all the unit tests, one worker


def load(item: pytest.Item) -> float:
    """The cores ``item`` holds: CORES, at least TIMING_CORES for a ``timing`` test."""
    name = item.name.split("[")[0]
    cores = CORES.get(f"{item.path.name}::{name}", CORES.get(item.path.name, DEFAULT_CORES))
    if item.get_closest_marker("timing") is not None:
        return max(cores, TIMING_CORES)
    return cores


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The unit tests first (they take no part in the share: on every worker they are done in
    about half a minute), then the integration tests longest first."""
    def integration(item: pytest.Item) -> bool:
        return item.get_closest_marker("integration") is not None

    per_file: dict[str, int] = {}
    for item in items:
        per_file[item.path.name] = per_file.get(item.path.name, 0) + 1

    def seconds(item: pytest.Item) -> float:
        return FILE_S.get(item.path.name, 10.0) / per_file[item.path.name]

    units = [i for i in items if not integration(i)]
    others = sorted((i for i in items if integration(i)), key=seconds, reverse=True)
    items[:] = units + others
