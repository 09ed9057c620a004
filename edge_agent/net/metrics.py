"""Prometheus metrics of one process, opt-in (``--metrics [HOST:]PORT``; ``docs/deploy.md``).

Each program that runs for months (an agent, the meter, the VEN) can serve its metrics over
HTTP for a Prometheus server to scrape: ``campus_dr_*`` series with the campus and the process
(a building, ``meter``, ``ven``) as labels, so one dashboard shows every host.  Updating a
metric is a few microseconds; the HTTP server runs on its own daemon thread, so a scrape never
delays a tick.  Importing this module costs prometheus-client (imported only with the flag).
"""

from __future__ import annotations

from collections.abc import Mapping

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, start_http_server

LAG_BUCKETS_S = (0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0)
ROUND_TRIP_BUCKETS_S = (0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5)
LABELS = ("campus", "process")


class MetricsServer:
    """One registry served over HTTP at ``address:port`` until :meth:`close`."""

    def __init__(self, endpoint: tuple[str, int], campus: str, process: str) -> None:
        self.registry = CollectorRegistry()
        self.labels = {"campus": campus, "process": process}
        self._server, self._thread = start_http_server(endpoint[1], endpoint[0], self.registry)
        self.port = int(self._server.server_port)

    def gauge(self, name: str, documentation: str, *extra: str) -> Gauge:
        return Gauge(name, documentation, (*LABELS, *extra), registry=self.registry)

    def counter(self, name: str, documentation: str, *extra: str) -> Counter:
        return Counter(name, documentation, (*LABELS, *extra), registry=self.registry)

    def histogram(self, name: str, documentation: str, buckets: tuple[float, ...],
                  *extra: str) -> Histogram:
        return Histogram(name, documentation, (*LABELS, *extra), buckets=buckets,
                         registry=self.registry)

    def close(self) -> None:
        self._server.shutdown()
        self._server.server_close()

    def for_agent(self) -> AgentMetrics:
        return AgentMetrics(self)

    def for_meter(self) -> MeterMetrics:
        return MeterMetrics(self)

    def for_ven(self) -> VenMetrics:
        return VenMetrics(self)


class RejectedMessages:
    """The decoder's rejected-message counts, per reason (a counter that only goes up)."""

    def __init__(self, server: MetricsServer) -> None:
        self._metric = server.counter("campus_dr_rejected_messages",
                                      "messages that failed validation, per reason", "reason")
        self._labels = server.labels
        self._seen: dict[str, int] = {}

    def update(self, counts: Mapping[str, int]) -> None:
        for reason, count in counts.items():
            grown = count - self._seen.get(reason, 0)
            if grown > 0:
                self._metric.labels(**self._labels, reason=reason).inc(grown)
                self._seen[reason] = count


class TickMetrics:
    """What every ticking process reports: each tick's lag, the ticks, rejected messages."""

    def __init__(self, server: MetricsServer, ticks: str) -> None:
        labels = server.labels
        self.lag = server.histogram("campus_dr_tick_lag_seconds", "wall seconds between a "
                                    "tick's instant and its start", LAG_BUCKETS_S
                                    ).labels(**labels)
        self.ticks = server.counter("campus_dr_ticks", ticks).labels(**labels)
        self.rejected = RejectedMessages(server)

    def tick(self, lag_s: float, rejected: Mapping[str, int]) -> None:
        self.lag.observe(max(lag_s, 0.0))
        self.ticks.inc()
        self.rejected.update(rejected)


class AgentMetrics:
    """An edge agent's tick: its lag, stale inputs, following, faults, the plant's round
    trips (a BMS's reads and writes) and, on the leader, the plan version."""

    def __init__(self, server: MetricsServer) -> None:
        s, labels = server, server.labels
        self.every_tick = TickMetrics(server, "control ticks done")
        self.stale = s.counter("campus_dr_stale_inputs", "neighbour (and meter) inputs not "
                               "of the previous tick").labels(**labels)
        self.following = s.gauge("campus_dr_following", "1 while the building follows the "
                                 "leader (0: isolated, guarded or faulted)").labels(**labels)
        self.isolated = s.gauge("campus_dr_isolated", "1 while no live source reaches the "
                                "building (back to its baseline)").labels(**labels)
        self.guard = s.gauge("campus_dr_comfort_guard", "+1 too warm, -1 too cold: the comfort "
                             "guard overrides DR").labels(**labels)
        self._fault = s.gauge("campus_dr_fault", "1 while the reading guard reports this "
                              "fault", "fault")
        self._faults: set[str] = set()
        self._labels = labels
        self.round_trip = s.histogram("campus_dr_plant_round_trip_seconds", "wall seconds of "
                                      "one plant read or command (a BMS's round trip)",
                                      ROUND_TRIP_BUCKETS_S, "operation")
        self.power = s.gauge("campus_dr_power_kw", "metered power").labels(**labels)
        self.temperature = s.gauge("campus_dr_temperature_c", "zone temperature"
                                   ).labels(**labels)
        self.plan_version = s.gauge("campus_dr_plan_version", "the plan version the leader "
                                    "follows (-1: none)").labels(**labels)
        self.commitment = s.gauge("campus_dr_commitment_kw", "R*(t), the leader's commitment"
                                  ).labels(**labels)

    def observe(self, lag_s: float, stale: int, following: float, isolated: bool, guard: int,
                fault: str | None, power_kw: float, temperature_c: float,
                round_trips_s: Mapping[str, float], plan: tuple[int, float] | None,
                rejected: Mapping[str, int]) -> None:
        self.every_tick.tick(lag_s, rejected)
        if stale:
            self.stale.inc(stale)
        self.following.set(following)
        self.isolated.set(1.0 if isolated else 0.0)
        self.guard.set(guard)
        for name in self._faults | ({fault} if fault else set()):
            self._fault.labels(**self._labels, fault=name).set(1.0 if name == fault else 0.0)
        if fault:
            self._faults.add(fault)
        self.power.set(power_kw)
        self.temperature.set(temperature_c)
        for operation, seconds in round_trips_s.items():
            self.round_trip.labels(**self._labels, operation=operation).observe(seconds)
        if plan is not None:
            self.plan_version.set(plan[0])
            self.commitment.set(plan[1])


class MeterMetrics:
    """The campus meter's tick: its lag, completeness, and who was measured, held or
    modelled."""

    def __init__(self, server: MetricsServer) -> None:
        s, labels = server, server.labels
        self.every_tick = TickMetrics(server, "meter ticks published")
        self.incomplete = s.counter("campus_dr_meter_incomplete_ticks", "ticks without every "
                                    "building's reading of the tick").labels(**labels)
        self.power = s.gauge("campus_dr_campus_power_kw", "the campus meter").labels(**labels)
        self._quality = s.gauge("campus_dr_meter_buildings", "buildings by the quality of "
                                "their reading at the last tick", "quality")
        self._labels = labels
        self.plan_version = s.gauge("campus_dr_plan_version", "the plan version the leader "
                                    "follows, as its readings say (-1: none)").labels(**labels)

    def observe(self, lag_s: float, complete: bool, power_kw: float,
                qualities: Mapping[str, int], plan_version: int | None,
                rejected: Mapping[str, int]) -> None:
        self.every_tick.tick(lag_s, rejected)
        if not complete:
            self.incomplete.inc()
        self.power.set(power_kw)
        for quality in ("measured", "held", "modelled", "missing"):
            self._quality.labels(**self._labels, quality=quality).set(qualities.get(quality, 0))
        if plan_version is not None:
            self.plan_version.set(plan_version)


class VenMetrics:
    """The VEN: whether the utility's VTN answers, when it last did, the events by status,
    the plan version it committed, and what it owes the VTN (answers and reports waiting)."""

    def __init__(self, server: MetricsServer) -> None:
        s, labels = server, server.labels
        self.reachable = s.gauge("campus_dr_vtn_reachable", "1 if the last request to the "
                                 "VTN was answered").labels(**labels)
        self.last_contact = s.gauge("campus_dr_vtn_last_contact_timestamp_seconds", "UNIX "
                                    "time of the VTN's last answer").labels(**labels)
        self.failures = s.counter("campus_dr_vtn_failed_requests", "requests to the VTN "
                                  "that were not answered").labels(**labels)
        self._events = s.gauge("campus_dr_openadr_events", "the VEN's events by status",
                               "status")
        self._labels = labels
        self._statuses: set[str] = set()
        self.plan_version = s.gauge("campus_dr_plan_version", "the newest plan version the "
                                    "VEN committed (-1: none)").labels(**labels)
        self.plan_version.set(-1)
        self.answers_waiting = s.gauge("campus_dr_openadr_answers_waiting", "answers decided "
                                       "but not yet sent to the VTN").labels(**labels)
        self.reports_waiting = s.gauge("campus_dr_openadr_reports_waiting", "reports made "
                                       "but not yet sent to the VTN").labels(**labels)

    def contact(self, answered: bool, wall_time_s: float) -> None:
        self.reachable.set(1.0 if answered else 0.0)
        if answered:
            self.last_contact.set(wall_time_s)
        else:
            self.failures.inc()

    def events(self, by_status: Mapping[str, int]) -> None:
        """The count of each status (a status seen before and absent now reads 0)."""
        self._statuses |= set(by_status)
        for status in self._statuses:
            self._events.labels(**self._labels, status=status).set(by_status.get(status, 0))

    def owed(self, plan_version: int | None, answers: int, reports: int) -> None:
        self.plan_version.set(-1 if plan_version is None else plan_version)
        self.answers_waiting.set(answers)
        self.reports_waiting.set(reports)
