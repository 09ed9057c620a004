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


# Wall seconds of the integration tests, by ``file::test`` (its parameters together) or by file
# (the file's other tests together), measured on the 2-core CI machine under pytest-xdist
# (CAMPUS_DR_TEST_COST; the tests sharing the machine by their loads): they start longest
# first, so that the workers end together (longest-processing-time first); a file not listed
# counts as 10 s.
FILE_S = {
    "test_openadr.py::test_vtn_events_answered_by_manager_and_policy": 199,
    "test_hosts_try_multihost.py::test_try_multihost_real_time_with_the_units_commands": 147,
    "test_bms_campus.py::test_scenario_a_over_virtual_bms": 141,
    "test_wheel_install.py::test_the_installed_wheel_runs_on_its_embedded_campus": 135,
    "test_fault_campus.py::test_event_runs_to_its_end_without_console_or_router": 115,
    ("test_hosts_leader_restart.py::test_leader_restarted_without_resend_and_a_late_console"
     "_adopts_its_plan"): 96,
    "test_console_campus.py::test_console_drives_scenarios_a_b_c": 94,
    "test_exclude_campus.py::test_b3_excluded_on_the_event_day_the_others_carry_it": 86,
    "test_hosts_try_multihost.py::test_try_multihost_passes": 85,
    "test_hosts_router_failover.py::test_router_killed_mid_event": 85,
    "test_hosts_portfolio.py::test_two_campuses_on_one_mesh_kept_apart": 77,
    "test_bms_campus.py::test_operator_override_and_sigkill_over_virtual_bms": 76,
    "test_calendar_independent_starts.py::test_agents_started_one_by_one_agree_on_ticks": 72,
    "test_openadr3.py::test_a_dispatch_setpoint_committed_below_the_request": 71,
    ("test_dashboard_campus.py::test_launcher_serves_the_web_viewer_and_leaves_the_campus"
     "_recording"): 66,
    "test_exclude_bms.py::test_b3_excluded_on_the_event_date_leaves_its_bms_slot_empty": 61,
    "test_calendar_weather.py::test_the_ceiling_follows_a_forecast_or_an_outdoor_air_point": 59,
    "test_calendar_midnight.py::test_a_plan_for_just_after_midnight": 57,
    "test_fault_fuzz.py::test_fuzz_running_agents": 57,
    "test_hosts_campus_and_clock.py::test_stale_campus_file_and_shifted_clock": 57,
    "test_openadr_2b.py::test_test_never_and_load_control_events_and_the_metrics": 57,
    "test_fault_campus.py::test_commitment_met_with_packet_loss": 53,
    "test_dashboard_campus.py::test_campus_recording_holds_what_the_agents_used": 48,
    "test_openadr_2b.py::test_status_of_an_overridden_bms_building_and_its_exclusion": 44,
    "test_agent_campus.py::test_agent_campus_loopback_matches_simulator": 44,
    "test_openadr_tls.py::test_ven_over_mutual_tls_with_signed_messages": 44,
    "test_agent_campus.py::test_agent_campus_across_namespaces": 43,
    "test_bms_campus.py::test_a_campus_sheds_through_every_kind_of_heartbeat": 38,
    "test_commission_energyplus.py::test_commissioned_row_predicts_the_step_and_certifies": 30,
    "test_security.py": 26, "test_virtual_bms.py": 24, "test_openadr3_notices.py": 23,
    "test_fault_campus.py": 22, "test_bms_discover.py": 22, "test_energyplus_bms.py": 22,
    "test_bms_plant.py": 21, "test_reproduction_doc_exact.py": 20, "test_energyplus_run.py": 18,
    "test_agent_lifecycle.py": 18, "test_cli_errors.py": 14, "test_isolation_reported.py": 13,
    "test_dashboard.py": 11, "test_hosts_leader_restart.py": 10, "test_heat_wave_cli.py": 10,
    "test_calendar_week.py": 10, "test_hosts_sd_notify.py": 10, "test_launcher.py": 9,
    "test_bms_agent.py": 9, "test_agent_isolation.py": 8, "test_district_kpis.py": 7,
    "test_meter_history.py": 6, "test_hosts_systemd_units.py": 6, "test_console_cli.py": 5,
    "test_reading_faults.py": 4, "test_lean_imports.py": 4, "test_hosts_secure_default.py": 3,
    "test_recovery_cli.py": 3,
}

# The cores an integration test holds while it runs (tests/machine_share.py): by ``file::test``
# (without parameters) or by file, else DEFAULT_CORES.  What it uses, measured as for FILE_S
# (CPU seconds of the test and the processes it started, over its wall time, rounded up to
# 0.1), or, where its assertions are sensitive to wall-clock timing, what it reserves so that
# the processes beside it cannot make it miss a deadline; a test marked ``timing`` (it asserts
# on wall-clock timing: a watchdog's timeout, a loop's rate) reserves TIMING_CORES.
CORES = {
    # reserved: twelve processes at 60x and the watchdog's wall-clock timeout (uses 1.1-1.3)
    "test_bms_campus.py": 1.3,
    # reserved: with a second campus test beside it B3's lost and late inputs pile up (200
    # late at B3/B4 instead of ~30) and the error measures the machine, not the loss (uses 0.4)
    "test_fault_campus.py::test_commitment_met_with_packet_loss": 1.0,
    # reserved: a BMS agent's ticks beside seven processes (test_bms_campus.py's; uses 0.6)
    "test_exclude_bms.py": 0.7,
    # reserved: every process starts each tick within 50 ms of the others, a restarted one is
    # on its neighbours' ticks at once (uses 0.2; it missed beside 2.2 cores of others)
    "test_calendar_independent_starts.py": 0.5,
    # reserved: a notice within 2 s, a reminder before the deadline (uses 0.2)
    "test_openadr3_notices.py": 0.4,
    # measured
    "test_commission_energyplus.py": 1.3, "test_hosts_secure_default.py": 1.2,
    "test_recovery_cli.py": 1.1, "test_launcher.py": 1.1, "test_lean_imports.py": 1.0,
    "test_console_cli.py": 1.0, "test_dashboard_campus.py": 0.9, "test_bms_agent.py": 0.9,
    "test_bms_plant.py": 0.9, "test_heat_wave_cli.py": 0.8, "test_console_campus.py": 0.8,
    "test_energyplus_run.py": 0.8, "test_agent_campus.py": 0.8, "test_bms_discover.py": 0.8,
    "test_district_kpis.py": 0.7, "test_calendar_week.py": 0.6, "test_openadr.py": 0.5,
    "test_reproduction_doc_exact.py": 0.6, "test_fault_campus.py": 0.6,
    "test_wheel_install.py": 0.6, "test_virtual_bms.py": 0.5, "test_openadr3.py": 0.5,
    "test_exclude_campus.py": 0.5, "test_openadr_2b.py": 0.5, "test_energyplus_bms.py": 0.4,
    "test_calendar_midnight.py": 0.4, "test_hosts_portfolio.py": 0.4, "test_fault_fuzz.py": 0.4,
    "test_hosts_systemd_units.py": 0.4, "test_hosts_try_multihost.py": 0.2,
    "test_hosts_router_failover.py": 0.4, "test_dashboard.py": 0.3, "test_openadr_tls.py": 0.3,
    "test_agent_lifecycle.py": 0.3, "test_meter_history.py": 0.3, "test_cli_errors.py": 0.3,
    "test_hosts_campus_and_clock.py": 0.3, "test_hosts_leader_restart.py": 0.3,
    "test_hosts_sd_notify.py": 0.2, "test_security.py": 0.2, "test_calendar_weather.py": 0.2,
    "test_agent_isolation.py": 0.2, "test_isolation_reported.py": 0.2,
    "test_reading_faults.py": 0.1, "test_hosts_try_multihost.py::test_try_multihost_passes": 0.8,
    "test_fault_campus.py::test_follower_killed_and_restarted": 1.0,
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
    per_test: dict[str, int] = {}
    for item in items:
        name = f"{item.path.name}::{item.name.split('[')[0]}"
        per_test[name] = per_test.get(name, 0) + 1
        if name not in FILE_S:
            per_file[item.path.name] = per_file.get(item.path.name, 0) + 1

    def seconds(item: pytest.Item) -> float:
        name = f"{item.path.name}::{item.name.split('[')[0]}"
        if name in FILE_S:
            return FILE_S[name] / per_test[name]
        return FILE_S.get(item.path.name, 10.0) / per_file[item.path.name]

    units = [i for i in items if not integration(i)]
    others = sorted((i for i in items if integration(i)), key=seconds, reverse=True)
    items[:] = units + others
