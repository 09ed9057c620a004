"""``edge-agent``: one building of the campus as its own process over Zenoh.

    edge-agent --campus deploy/campus.toml --building B1 --zenoh-mode client \\
        --connect tcp/127.0.0.1:7447 --time-scale 60 --epoch 1760000000 --start 15:45

``--mode`` is the estimation mode (as ``leader-console simulate --mode``); the Zenoh session's
mode is ``--zenoh-mode``.  SIGTERM or SIGINT stops the agent within a second: the record is
flushed, the liveliness token dropped and the session closed.

Dashboard: ``--rrd FILE`` writes the building's live state of every tick to a Rerun file,
``--viewer URL`` streams it to a viewer (``rerun+http://127.0.0.1:9876/proxy``; absent, late
or restarted viewers are fine), both under ``--recording-id`` (the same for every process of
one campus run, so one viewer or one merged file shows the whole campus).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import threading
import time
from collections.abc import Sequence
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from edge_agent.agent import AgentSettings, EdgeAgent
from edge_agent.cli.args import (
    add_clock_arguments,
    add_log_level_argument,
    add_metrics_argument,
    add_version_argument,
    add_weather_argument,
    add_zenoh_arguments,
    positive_int,
    weather_source,
    zenoh_options,
)
from edge_agent.cli.exit_codes import EXIT_RUNTIME, EXIT_USAGE
from edge_agent.cli.lifecycle import (
    Notifier,
    install_stop_handlers,
    run_service,
    serve_metrics,
    setup_logging,
)
from edge_agent.clock.campus_clock import CampusClock
from edge_agent.clock.offset import apply_injected_offset
from edge_agent.config.campus import DEFAULT_CAMPUS, CampusConfig, ConfigError, load_campus
from edge_agent.core.modes import AGENT_MODES, DEFAULT_MODE
from edge_agent.core.schedule import SCENARIOS, CommitmentSchedule
from edge_agent.core.thermal import AmbientProfile, BuildingParameters, TemperatureSensor
from edge_agent.core.weather import WeatherSource
from edge_agent.net.session import close_session, open_session
from edge_agent.plant.base import Plant, PlantConfigError, PlantStateError
from edge_agent.plant.replay import ReplayAdapter
from edge_agent.plant.simulated import SimulatedPlant
from edge_agent.reading_guard import GuardSettings

if TYPE_CHECKING:
    from edge_agent.dashboard.stream import DashboardStream

PLANTS = ("simulated", "bms")

# time to flush the dashboard at the end of the run, and its share of the one-second stop on
# SIGTERM (the file sink flushes in milliseconds; a stuck viewer connection is abandoned)
DASHBOARD_CLOSE_S, DASHBOARD_CLOSE_ON_STOP_S = 1.5, 0.5


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="edge-agent", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--campus", type=Path, default=DEFAULT_CAMPUS, metavar="FILE",
                        help=f"campus file (default {DEFAULT_CAMPUS})")
    parser.add_argument("--building", required=True, metavar="ID", help="this building's id")
    parser.add_argument("--mode", choices=AGENT_MODES, default=DEFAULT_MODE,
                        help=f"estimation mode, as leader-console simulate --mode (default "
                             f"{DEFAULT_MODE}; the baselines open-loop and fixed-offset are the "
                             f"simulator's); NOT the zenoh mode (--zenoh-mode)")
    plan = parser.add_mutually_exclusive_group()
    plan.add_argument("--scenario", choices=sorted(SCENARIOS),
                      help="leader only: the plan to follow until the console sends one")
    plan.add_argument("--schedule", type=Path, metavar="FILE.json",
                      help="leader only: a CommitmentSchedule as JSON, as --scenario")
    parser.add_argument("--replay", type=Path, metavar="FILE.csv",
                        help="read measurements from a CSV (time,temperature_c,power_kw,"
                             "ambient_c) instead of simulating the building")
    parser.add_argument("--plant", choices=PLANTS, default="simulated",
                        help="simulated: eq. (1) in-process (default); bms: the building's BMS "
                             "over BACnet/IP and Modbus TCP, as --points describes")
    parser.add_argument("--points", type=Path, metavar="FILE.toml",
                        help="--plant bms: the building's point list (docs/integrator.md)")
    parser.add_argument("--stuck-periods", type=positive_int, metavar="N",
                        help="a reading unchanged bit for bit for N periods is bad (for noisy "
                             "field sensors; default off)")
    parser.add_argument("--seed", type=int, help="sensor noise seed (default: building index)")
    parser.add_argument("--plant-state", type=Path, metavar="FILE.json",
                        help="checkpoint the simulated plant's physical state (temperature, "
                             "power) here every tick, the meter observer's bias in "
                             "FILE.observer, and restore both on start: a restarted agent "
                             "finds its building as it left it; --plant bms: its own writes "
                             "in FILE.bms-writes (default: in the state directory)")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="campus seconds to run from --start (default: until stopped)")
    parser.add_argument("--record", type=Path, metavar="FILE.jsonl",
                        help="write one JSON line per control tick")
    parser.add_argument("--wait-fraction", type=float, default=0.4, metavar="F",
                        help="wait at most F of the period for neighbours' messages of the "
                             "previous tick (default 0.4)")
    add_weather_argument(parser)
    add_metrics_argument(parser)
    add_log_level_argument(parser)
    dash = parser.add_argument_group("dashboard (Rerun)")
    dash.add_argument("--rrd", type=Path, metavar="FILE.rrd",
                      help="write this building's live state to a Rerun recording file")
    dash.add_argument("--viewer", metavar="URL",
                      help="stream it to a Rerun viewer's gRPC proxy, e.g. "
                           "rerun+http://127.0.0.1:9876/proxy (reconnects if restarted)")
    dash.add_argument("--recording-id", default="campus", metavar="ID",
                      help="Rerun recording id, the same for every process of one campus run "
                           "(default: campus)")
    add_clock_arguments(parser)
    add_zenoh_arguments(parser)
    add_version_argument(parser)
    return parser


def load_schedule(args: argparse.Namespace, campus: CampusConfig, clock: CampusClock
                  ) -> CommitmentSchedule | None:
    """The leader's plan until one arrives: ``--scenario`` on the campus clock's local day,
    or ``--schedule``."""
    if args.scenario:
        calendar = campus.calendar
        return SCENARIOS[args.scenario].on(calendar, calendar.day_of(clock.campus_time()))
    if args.schedule:
        return CommitmentSchedule.model_validate_json(args.schedule.read_text())
    return None


def make_plant(args: argparse.Namespace, campus: CampusConfig, clock: CampusClock,
               log: logging.Logger) -> Plant:
    """The CSV replay of ``--replay``, else the simulated building (restored from
    ``--plant-state`` if there is one; PlantStateError if it cannot be used)."""
    if args.replay:
        return ReplayAdapter(args.replay, campus.calendar)
    if args.plant == "bms":  # PlantConfigError (exit 2) or RuntimeError (no answer)
        if args.points is None:
            raise PlantConfigError("--plant bms needs --points FILE (the point list)")
        # measured lazy import: bacpypes3 and pymodbus cost a simulated agent ~0.5 s and ~20 MB
        from edge_agent.bms.open_plant import open_bms_plant
        # the record of its own writes (an exclusive priority) lives beside its plant state
        writes = None if args.plant_state is None else \
            args.plant_state.with_name(args.plant_state.name + ".bms-writes")
        return open_bms_plant(args.points, campus, args.building, log, writes)
    index = campus.ids.index(args.building)
    params = BuildingParameters.from_config(campus.buildings).subset([index])
    sensor = TemperatureSensor(campus.sensors.temperature_noise,
                               campus.sensors.temperature_quantization)
    first = max(clock.tick_at(clock.campus_time(), campus.control.step), 0)
    simulated = SimulatedPlant(params, AmbientProfile.of_campus(campus), sensor,
                               clock.tick_time(first, campus.control.step),
                               seed=index if args.seed is None else args.seed,
                               state_file=args.plant_state)
    if simulated.restored_from is not None:
        log.warning("plant state restored from %s: %s", args.plant_state,
                    json.dumps(simulated.restored_from))
    return simulated


def agent_settings(args: argparse.Namespace, clock: CampusClock,
                   schedule: CommitmentSchedule | None, weather: WeatherSource | None = None
                   ) -> AgentSettings:
    return AgentSettings(weather=weather, mode=args.mode, clock=clock, duration_s=args.duration,
                         wait_fraction=args.wait_fraction, record=args.record, schedule=schedule,
                         observer_state=None if args.plant_state is None else
                         args.plant_state.with_name(args.plant_state.name + ".observer"),
                         reading_guard=GuardSettings(stuck_periods=args.stuck_periods),
                         leader_state=None if args.plant_state is None else
                         args.plant_state.with_name(args.plant_state.name + ".leader"))


def open_dashboard(args: argparse.Namespace) -> DashboardStream | None:
    """The dashboard stream of ``--rrd``/``--viewer``, None without either."""
    if args.rrd is None and args.viewer is None:
        return None
    # measured lazy import: rerun costs every agent ~67 MB and ~0.7 s (docs/architecture.md)
    from edge_agent.dashboard.schema import APPLICATION_ID
    from edge_agent.dashboard.stream import DashboardStream
    if args.rrd is not None:
        args.rrd.parent.mkdir(parents=True, exist_ok=True)
    return DashboardStream(APPLICATION_ID, args.recording_id, file_path=args.rrd,
                           grpc_url=args.viewer)


def close_dashboard(dashboard: DashboardStream, stop: threading.Event, log: logging.Logger
                    ) -> None:
    """Flush what is queued, within a bounded time (shorter when stopped by a signal)."""
    dashboard.close(timeout=DASHBOARD_CLOSE_ON_STOP_S if stop.is_set() else DASHBOARD_CLOSE_S)
    stats = dashboard.stats
    log.info("dashboard: %d snapshots sent, %d dropped, %d left queued", stats.sent,
             stats.dropped, stats.queued)


def summary(agent: EdgeAgent, ticks: int, wall_s: float, cpu_s: float) -> dict[str, Any]:
    lat = np.array(agent.latencies_s) * 1e3
    return {
        "building": agent.building, "ticks": ticks, "wall_s": round(wall_s, 3),
        "cpu_s": round(cpu_s, 3), "stale_inputs": agent.stale_inputs,
        "rejected": agent.decoder.counts(), "accepted": agent.decoder.accepted,
        "latency_ms": {"n": int(lat.size), **({
            "p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)),
            "max": float(lat.max())} if lat.size else {})},
    }


def run_agent(args: argparse.Namespace, campus: CampusConfig, plant: Plant,
              settings: AgentSettings, stop: threading.Event, log: logging.Logger) -> int:
    """Open the dashboard and the session, run the agent until done or stopped, close all."""
    options = zenoh_options(args)
    log.info("%s%s, mode %s, %s, step %g s, time scale %g", args.building,
             " (leader)" if args.building == campus.leader else "", args.mode,
             options.describe(), campus.control.step, settings.clock.time_scale)

    def body(notifier: Notifier, resources: ExitStack) -> None:
        resources.callback(plant.close)  # hand the building back, whatever happened
        dashboard = open_dashboard(args)
        if dashboard is not None:
            resources.callback(close_dashboard, dashboard, stop, log)
        metrics = serve_metrics(args.metrics, campus.name, args.building, resources, log)
        session = open_session(options, log)
        resources.callback(close_session, session)
        settings_now = dataclasses.replace(
            settings, on_tick=notifier.watchdog,
            metrics=None if metrics is None else metrics.for_agent())
        agent = EdgeAgent(campus, args.building, plant, session, settings_now, log, dashboard)
        resources.callback(agent.close)
        agent.declare()
        notifier.ready(f"{args.building}: session open, {options.describe()}")
        started, cpu = time.perf_counter(), time.process_time()
        ticks = agent.run(stop)
        log.info("summary %s", json.dumps(summary(agent, ticks, time.perf_counter() - started,
                                                  time.process_time() - cpu)))
    return run_service(log, body)


def main(argv: Sequence[str] | None = None) -> int:
    arguments = list(sys.argv[1:] if argv is None else argv)
    if arguments[:1] == ["points"]:  # `edge-agent points discover|probe` (no agent runs)
        # lazy import: bacpypes3 and pymodbus only for the points commands
        from edge_agent.cli.points import main as points_main
        return points_main(arguments[1:])
    parser = build_parser()
    args = parser.parse_args(arguments)
    log = setup_logging(args.building, args.log_level)
    apply_injected_offset()  # tests only: a host whose clock is off (edge_agent.clock.offset)
    try:
        campus = load_campus(args.campus)
        campus.building(args.building)
        clock = CampusClock.from_args(args.epoch, args.start, args.time_scale, campus.calendar)
        schedule = load_schedule(args, campus, clock)
        weather = None if campus.leader != args.building else weather_source(
            parser, args, campus, campus.calendar.day_of(clock.campus_time()).year)
    except (ConfigError, KeyError, ValueError) as exc:
        log.error("%s", exc)
        return EXIT_USAGE
    stop = install_stop_handlers(threading.Event())
    try:
        plant = make_plant(args, campus, clock, log)
    except (PlantStateError, PlantConfigError, RuntimeError) as exc:
        log.error("%s", exc)
        return EXIT_RUNTIME if isinstance(exc, RuntimeError) else EXIT_USAGE
    return run_agent(args, campus, plant, agent_settings(args, clock, schedule, weather), stop,
                     log)


if __name__ == "__main__":
    sys.exit(main())
