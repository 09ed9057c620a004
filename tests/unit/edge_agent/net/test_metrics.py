"""The Prometheus endpoint, served on loopback and scraped back over HTTP."""

from __future__ import annotations

import argparse
import urllib.request
from collections.abc import Iterator

import pytest
from prometheus_client.parser import text_string_to_metric_families

from edge_agent.cli.args import metrics_endpoint
from edge_agent.net.metrics import MetricsServer


@pytest.fixture
def server() -> Iterator[MetricsServer]:
    served = MetricsServer(("127.0.0.1", 0), "ucr", "B3")
    try:
        yield served
    finally:
        served.close()


def scrape(server: MetricsServer) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/metrics", timeout=5) as r:
        text = r.read().decode()
    return {(s.name, tuple(sorted((k, v) for k, v in s.labels.items()
                                  if k not in ("campus", "process")))): s.value
            for family in text_string_to_metric_families(text) for s in family.samples}


def test_an_agent_tick_is_scraped_back(server: MetricsServer) -> None:
    metrics = server.for_agent()
    metrics.observe(0.012, 2, 1.0, False, 0, None, 220.5, 24.1, {"read": 0.03, "command": 0.02},
                    (4, 300.0), {"schema": 1})
    metrics.observe(0.020, 0, 0.0, False, 0, "override", 230.0, 24.3,
                    {"read": 0.04, "command": 0.01}, (4, 300.0), {"schema": 3, "stale": 1})
    got = scrape(server)
    assert got[("campus_dr_ticks_total", ())] == 2
    assert got[("campus_dr_stale_inputs_total", ())] == 2
    assert got[("campus_dr_tick_lag_seconds_count", ())] == 2
    assert got[("campus_dr_tick_lag_seconds_sum", ())] == pytest.approx(0.032)
    assert got[("campus_dr_following", ())] == 0.0
    assert got[("campus_dr_fault", (("fault", "override"),))] == 1.0
    assert got[("campus_dr_plan_version", ())] == 4
    assert got[("campus_dr_plant_round_trip_seconds_count", (("operation", "read"),))] == 2
    assert got[("campus_dr_rejected_messages_total", (("reason", "schema"),))] == 3
    assert got[("campus_dr_rejected_messages_total", (("reason", "stale"),))] == 1
    metrics.observe(0.01, 0, 1.0, False, 0, None, 230.0, 24.3, {}, None, {"schema": 3})
    assert scrape(server)[("campus_dr_fault", (("fault", "override"),))] == 0.0  # cleared


def test_meter_and_ven(server: MetricsServer) -> None:
    meter = server.for_meter()
    meter.observe(0.004, False, 950.0, {"measured": 4, "held": 1, "missing": 1}, 2, {})
    got = scrape(server)
    assert got[("campus_dr_meter_incomplete_ticks_total", ())] == 1
    assert got[("campus_dr_meter_buildings", (("quality", "held"),))] == 1
    assert got[("campus_dr_meter_buildings", (("quality", "modelled"),))] == 0
    ven_server = MetricsServer(("127.0.0.1", 0), "ucr", "ven")
    try:
        ven = ven_server.for_ven()
        assert scrape(ven_server)[("campus_dr_plan_version", ())] == -1  # none yet
        ven.contact(True, 1.78e9)
        ven.contact(False, 1.78e9 + 60)
        ven.events({"active": 1, "pending": 2})
        ven.owed(7, 2, 30)
        got = scrape(ven_server)
        ven.events({"active": 1, "test": 1})  # the pending ones were answered
        later = scrape(ven_server)
    finally:
        ven_server.close()
    assert got[("campus_dr_vtn_reachable", ())] == 0.0
    assert got[("campus_dr_vtn_last_contact_timestamp_seconds", ())] == 1.78e9
    assert got[("campus_dr_vtn_failed_requests_total", ())] == 1
    assert got[("campus_dr_openadr_events", (("status", "pending"),))] == 2
    assert got[("campus_dr_plan_version", ())] == 7
    assert got[("campus_dr_openadr_answers_waiting", ())] == 2
    assert got[("campus_dr_openadr_reports_waiting", ())] == 30
    assert later[("campus_dr_openadr_events", (("status", "pending"),))] == 0
    assert later[("campus_dr_openadr_events", (("status", "test"),))] == 1


def test_endpoint_argument() -> None:
    assert metrics_endpoint("9101") == ("127.0.0.1", 9101)
    assert metrics_endpoint("0.0.0.0:9101") == ("0.0.0.0", 9101)
    assert metrics_endpoint("[::1]:9101") == ("::1", 9101)
    for bad in ("port", "70000", "host:"):
        with pytest.raises(argparse.ArgumentTypeError):
            metrics_endpoint(bad)
