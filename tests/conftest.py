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
    """Under pytest-xdist: an ``exclusive`` test runs alone (tests/machine_share.py); unit
    tests and the light integration tests take no part in the share."""
    if request.node.get_closest_marker("integration") is None or light(request.node):
        yield
        return
    with machine_share(request.node.get_closest_marker("exclusive") is not None):
        yield


# Wall seconds of the integration test files (a file's tests in all; TEST_S for a test whose
# file's tests differ much), measured on the 2-core CI machine (the cost log of a full run,
# 2026-12-24): under pytest-xdist (``-n 2 --maxschedchunk 1``, one test at a time to the next
# free worker) the longest start first, so that the two workers end together
# (longest-processing-time first); a file not listed counts as 10 s.
FILE_S = {
    "test_bms_campus.py": 275, "test_openadr.py": 195, "test_fault_campus.py": 170,
    "test_agent_campus.py": 90, "test_dashboard_campus.py": 130, "test_console_campus.py": 95,
    "test_openadr_2b.py": 90, "test_exclude_campus.py": 87, "test_hosts_router_failover.py": 87,
    "test_bms_discover.py": 80, "test_calendar_independent_starts.py": 75,
    "test_hosts_portfolio.py": 74, "test_openadr3.py": 71, "test_wheel_install.py": 70,
    "test_fault_fuzz.py": 67, "test_silent_campus.py": 62, "test_exclude_bms.py": 61,
    "test_calendar_weather.py": 60, "test_calendar_midnight.py": 60,
    "test_hosts_campus_and_clock.py": 58, "test_virtual_bms.py": 40, "test_security.py": 30,
    "test_bms_plant.py": 28, "test_commission_energyplus.py": 25, "test_agent_lifecycle.py": 21,
    "test_openadr_tls.py": 21, "test_openadr3_notices.py": 20, "test_cli_errors.py": 20,
    "test_energyplus_bms.py": 19, "test_launcher.py": 18, "test_calendar_week.py": 18,
    "test_district_kpis.py": 17, "test_isolation_reported.py": 16, "test_energyplus_run.py": 16,
    "test_reproduction_doc_exact.py": 14, "test_bms_agent.py": 12, "test_hosts_sd_notify.py": 12,
    "test_dashboard.py": 11, "test_meter_history.py": 11, "test_lean_imports.py": 9,
    "test_agent_isolation.py": 9, "test_heat_wave_cli.py": 8, "test_hosts_systemd_units.py": 7,
    "test_console_cli.py": 7, "test_hosts_secure_default.py": 4, "test_recovery_cli.py": 4,
    "test_reading_faults.py": 4,
}
TEST_S = {
    "test_hosts_leader_restart.py::"
    "test_leader_restarted_without_resend_and_a_late_console_adopts_its_plan": 162,
    "test_hosts_leader_restart.py::test_late_leader_gets_the_plan_from_the_console_cache": 10,
    "test_hosts_try_multihost.py::test_try_multihost_passes": 86,
    "test_hosts_try_multihost.py::test_try_multihost_real_time_with_the_units_commands": 153,
}
# Light integration tests: one process (or a client and its server) that needs at most one
# core, asserts no wall-clock timing and starts no campus.  Like the unit tests they run
# beside anything, an exclusive test too, and fill the other worker while one runs.
LIGHT_FILES = frozenset({
    "test_wheel_install.py", "test_reproduction_doc_exact.py", "test_cli_errors.py",
    "test_heat_wave_cli.py", "test_recovery_cli.py", "test_hosts_systemd_units.py",
    "test_lean_imports.py", "test_hosts_secure_default.py", "test_bms_plant.py",
    "test_bms_agent.py", "test_meter_history.py", "test_console_cli.py", "test_openadr_tls.py",
    "test_district_kpis.py", "test_bms_discover.py", "test_isolation_reported.py",
})
# Quiet integration tests: agents on a slow clock (real time, or at most 30x) that need about
# a fifth of a core in all (the cost log: CPU seconds over wall seconds 0.17-0.23, less than
# most light tests), and whose bounds a neighbour's load does not move (a restart's seconds of
# wall time are 0.6 % of the plateau at 10x; at real time a late tick is a late tick).  They
# run beside anything, as the light tests do: the longest fill the other worker beside the
# longest exclusive tests, where it would otherwise wait.
QUIET = frozenset({
    "test_hosts_leader_restart.py",  # 10x
    "test_hosts_try_multihost.py::test_try_multihost_real_time_with_the_units_commands",  # 1x
    "test_calendar_weather.py",  # 30x, two agents on trend logs and a few `plan` calls
})


UNIT_S = 55.0  # all the unit tests, one worker


def _named(item: pytest.Item, names: frozenset[str]) -> bool:
    return item.path.name in names or f"{item.path.name}::{item.name}" in names


def light(item: pytest.Item) -> bool:
    """Light or quiet, by its file or by ``file::test``: it runs beside anything, and takes
    no part in the share; never an exclusive test."""
    named = _named(item, LIGHT_FILES) or _named(item, QUIET)
    return named and item.get_closest_marker("exclusive") is None


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The longest exclusive test first, the unit tests beside it (they take no lock: the
    other worker would only wait), each other exclusive test after a batch of light tests
    about as long as the exclusive test before it (what the other worker does meanwhile),
    then the other integration tests longest first, then what is left of the light ones."""
    def exclusive(item: pytest.Item) -> bool:
        return item.get_closest_marker("exclusive") is not None

    def integration(item: pytest.Item) -> bool:
        return item.get_closest_marker("integration") is not None

    per_file: dict[str, int] = {}
    for item in items:
        per_file[item.path.name] = per_file.get(item.path.name, 0) + 1

    units = [i for i in items if not integration(i)]

    def seconds(item: pytest.Item) -> float:
        if not integration(item):
            return UNIT_S / len(units)
        timed = TEST_S.get(f"{item.path.name}::{item.name}")
        if timed is not None:
            return timed
        return FILE_S.get(item.path.name, 10.0) / per_file[item.path.name]

    alone = sorted((i for i in items if integration(i) and exclusive(i)), key=seconds,
                   reverse=True)
    fillers = sorted((i for i in items if integration(i) and light(i)),
                     key=seconds, reverse=True)
    others = sorted((i for i in items if integration(i) and not light(i) and not exclusive(i)),
                    key=seconds, reverse=True)
    order: list[pytest.Item] = [] if alone else list(units)
    beside = -sum(seconds(i) for i in units)  # the unit tests run beside the first
    for test in alone:
        while fillers and beside > 0:
            beside -= seconds(fillers[0])
            order.append(fillers.pop(0))
        order.append(test)
        if test is alone[0]:
            order += units
        beside += seconds(test)
    while fillers and beside > 0:  # beside the last exclusive test too
        beside -= seconds(fillers[0])
        order.append(fillers.pop(0))
    items[:] = order + others + fillers
