"""The offline commands: ``simulate`` (the whole campus in one process), ``certify`` (the
paper's assumptions and Theorem 1), ``merge`` (one recording from a campus run's files).

    leader-console simulate --scenario A            the paper's Scenario A, whole campus in-process
    leader-console simulate --reduce 300kW --start 16:00 --for 1h --change 16:30=100kW
    leader-console certify                          the paper's assumptions and Theorem 1 bounds
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from edge_agent.cli.args import add_campus_argument, add_json_argument, typed
from edge_agent.cli.exit_codes import EXIT_INFEASIBLE, EXIT_OK, EXIT_RUNTIME
from edge_agent.config.campus import load_campus
from edge_agent.core.modes import DEFAULT_MODE, MODES, get_mode
from leader_console.cli.args import (
    add_schedule_arguments,
    fraction,
    non_negative,
    schedule_from_args,
)
from leader_console.cli.progress import ProgressBar
from leader_console.cli.settlement import add_simulated_history_arguments, run_simulate_history
from leader_console.planning.certify import certify
from leader_console.planning.feasibility import feasibility
from leader_console.simulation.kpi import event_kpis
from leader_console.simulation.simulate import (
    Campus,
    SimulationOptions,
    SimulationResult,
    StreamedResult,
    simulate,
)
from leader_console.simulation.synthetic import synthetic_campus

if TYPE_CHECKING:
    Commands = argparse._SubParsersAction[argparse.ArgumentParser]


def register(commands: Commands) -> None:
    add_simulate(commands)
    add_certify(commands)
    add_merge(commands)


def add_simulate(commands: Commands) -> None:
    """``simulate``: the whole campus in one process."""
    sim = commands.add_parser(
        "simulate", help="run the whole campus in one process, faster than real time",
        description="Simulate a DR event on the whole campus in one process (the same "
                    "observer and controller code the edge agents run) and print its KPIs.",
        epilog="Modes: " + "; ".join(f"{m.name}: {m.summary}" for m in MODES.values()))
    add_campus_argument(sim)
    add_schedule_arguments(sim)
    sim.add_argument("--mode", choices=list(MODES), default=DEFAULT_MODE,
                     help=f"estimation mode (default {DEFAULT_MODE}; 'paper' is the published "
                          "method exactly)")
    sim.add_argument("--sensor-noise", type=typed(non_negative, "--sensor-noise"),
                     default=None, metavar="DEGC", help="white noise std of temperature sensors")
    sim.add_argument("--quantization", type=typed(non_negative, "--quantization"),
                     default=None, metavar="DEGC", help="resolution of temperature sensors")
    sim.add_argument("--model-error", type=typed(fraction, "--model-error"), default=0.0,
                     metavar="FRACTION",
                     help="controllers' R and C differ from the plant's by up to this fraction")
    sim.add_argument("--seed", type=int, default=0, help="random seed (noise, model error)")
    sim.add_argument("--synthetic", type=int, default=None, metavar="N",
                     help="a random heterogeneous campus of N buildings instead of --campus; "
                          "the commitment is scaled with the campus baseline, or to 80 %% of "
                          "its ceiling if that is lower")
    sim.add_argument("--step", type=typed(non_negative, "--step"), default=None,
                     metavar="SECONDS", help="control step (default: the campus file's, 1 s "
                                             "for the explicit modes)")
    sim.add_argument("--allow-infeasible", action="store_true",
                     help="simulate a commitment above the feasibility ceiling anyway")
    sim.add_argument("--json", action="store_true", help="print the KPIs as one JSON object")
    sim.add_argument("--plot", type=Path, default=None, metavar="DIR",
                     help="write PNG figures like the paper's into DIR")
    sim.add_argument("--rrd", type=Path, default=None, metavar="FILE",
                     help="write a Rerun recording (same entities and blueprint as a live "
                          "event); open it with `rerun FILE`")
    add_simulated_history_arguments(sim)
    sim.set_defaults(run=run_simulate, command_parser=sim)


def add_certify(commands: Commands) -> None:
    """``certify``: the paper's assumptions and Theorem 1."""
    cert = commands.add_parser(
        "certify", help="check the paper's assumptions and print the Theorem 1 bounds",
        description="Check Assumptions 1-5 and the conditions of Theorem 1 for a campus file "
                    "and the gain design of a mode; print the bounds or say which condition "
                    "fails. Exit status 0 if all hold, 1 otherwise.")
    add_campus_argument(cert)
    add_schedule_arguments(cert)
    cert.add_argument("--mode", choices=list(MODES), default="paper",
                      help="whose gain design to certify (default paper)")
    cert.add_argument("--json", action="store_true", help="print the certificate as JSON")
    cert.set_defaults(run=run_certify, command_parser=cert)


def add_merge(commands: Commands) -> None:
    """``merge``: one recording from the processes' ``.rrd`` files."""
    merge = commands.add_parser(
        "merge", help="merge the .rrd files of a campus run into one recording",
        description="Merge the Rerun recordings that the processes of one campus run wrote "
                    "(same recording id) into one file.")
    merge.add_argument("inputs", nargs="+", type=Path, metavar="FILE.rrd")
    merge.add_argument("-o", "--output", type=Path, required=True, metavar="FILE.rrd")
    add_json_argument(merge, "the merged file and its inputs")
    merge.set_defaults(run=run_merge, command_parser=merge)


def _print_simulation(kpis: dict[str, Any], description: str, campus_name: str, steps: int
                      ) -> None:
    c, comfort, act = kpis["commitment"], kpis["comfort"], kpis["actuation"]
    settle = ", ".join("not before the next change" if t is None else f"{t:.0f} s"
                       for t in c["time_to_5pct_s"])
    print(f"Scenario {kpis['scenario']}: {description}")
    print(f"  campus {campus_name}, mode {kpis['mode']}, step {kpis['step_s']:g} s")
    print(f"  schedule   {kpis['schedule']}")
    print(f"  baseline at event start  {kpis['baseline_kw']:8.1f} kW; feasibility ceiling "
          f"{kpis['feasibility']['ceiling_kw']:.1f} kW ({kpis['feasibility']['binding_building']}"
          f", {kpis['feasibility']['binding_limit']})")
    print(f"  commitment RMS error {c['rms_error_kw']:.2f} kW ({c['rms_error_pct']:.2f} % of "
          f"{c['peak_kw']:g} kW), max {c['max_error_kw']:.2f} kW; within 5 % after: {settle}")
    print(f"  comfort    band use max {comfort['band_use_max']:.3f}, ε max "
          f"{comfort['comfort_index_max']:.4f}, ε spread max {comfort['comfort_spread_max']:.4f}"
          f", discomfort {sum(comfort['discomfort_kh'].values()):.3f} K·h")
    print(f"  actuation  power variation {act['power_variation_kw_per_h']:.1f} kW/h, input sign "
          f"reversals {act['input_sign_reversals_per_h']:.1f} /h per building")
    rec = kpis["recovery"]
    if rec["enabled"]:
        back = "not within the run" if rec["time_to_comfort_s"] is None else \
            f"{rec['time_to_comfort_s'] / 60:.0f} min"
        print(f"  recovery   rebound peak {rec['rebound_peak_kw']:.1f} kW (cap "
              f"{rec['cap_kw']:.1f} kW), every building within {rec['tolerance']:g} of its "
              f"pre-event ε after {back} (predicted "
              f"{rec['predicted_time_to_comfort_s'] / 60:.0f} min), "
              f"{rec['energy_paid_back_kwh']:.0f} kWh paid back")
    buildings = kpis["buildings"]
    if len(buildings) <= 20:
        print(f"  {'building':<9}{'baseline kW':>12}{'share':>8}{'ε max':>8}{'K·h':>8}")
        for name, b in buildings.items():
            print(f"  {name:<9}{b['baseline_kw']:>12.1f}{b['reduction_share']:>8.3f}"
                  f"{b['comfort_index_max']:>8.4f}{b['discomfort_kh']:>8.3f}")
    print(f"  wall time {kpis['wall_time_s']:.3f} s for {steps} steps")


def run_simulate(args: argparse.Namespace) -> int:
    parser = args.command_parser
    config = load_campus(args.campus)
    label, description, schedule = schedule_from_args(parser, args, config.calendar)
    if args.history_days is not None:
        return run_simulate_history(args, config, schedule)
    if args.synthetic is not None:
        if args.synthetic < 1:
            parser.error("--synthetic needs at least 1 building")
        campus = synthetic_campus(args.synthetic, args.seed, base=config)
        reference = Campus.from_config(config)
        ambient = float(campus.ambient(schedule.start_s))
        factor = float(campus.params.counterfactual_power(ambient).sum()
                       / reference.params.counterfactual_power(ambient).sum())
        scaled = feasibility(schedule.scaled(factor), campus.params, campus.leader,
                             campus.ambient, edges=(campus.graph.source, campus.graph.target))
        ceiling = scaled.ceiling_kw
        if schedule.peak_kw * factor > ceiling:  # random campuses are often less flexible
            factor = 0.8 * ceiling / schedule.peak_kw
            description += " (scaled to 80 % of this campus's ceiling"
        else:
            description += " (scaled with the campus baseline"
        schedule = schedule.scaled(factor)
        description += f", ×{factor:.3g}, {args.synthetic} buildings)"
        # the ceiling is that of the schedule's shape, whatever its scale (feasibility's unit
        # trajectory): the check of the scaled schedule needs no second pass over a district
        check = replace(scaled, peak_kw=schedule.peak_kw, feasible=schedule.peak_kw <= ceiling)
    else:
        campus = Campus.from_config(config)
        check = feasibility(schedule, campus.params, campus.leader, campus.ambient,
                            edges=(campus.graph.source, campus.graph.target))
    if not check.feasible and not args.allow_infeasible:
        note = f"; {check.saturation_note()}" if check.saturated else ""
        print(f"leader-console: infeasible commitment: {schedule.peak_kw:g} kW exceeds the "
              f"ceiling of {check.ceiling_kw:.1f} kW for this schedule; {check.binding_building}"
              f" binds ({check.binding_limit} at {campus.calendar.format(check.binding_time_s)})"
              f"{note}. "
              "Lower the commitment or pass --allow-infeasible to simulate it anyway.",
              file=sys.stderr)
        return EXIT_INFEASIBLE
    options = SimulationOptions(mode=args.mode, sensor_noise=args.sensor_noise,
                                quantization=args.quantization, model_error=args.model_error,
                                seed=args.seed, step=args.step or None)
    progress = ProgressBar(f"simulating {label}") if not args.json else None
    # the (T, n) histories only for what draws them: a district's would not fit in memory
    if args.plot is not None or args.rrd is not None:
        result: SimulationResult | StreamedResult = simulate(campus, schedule, options,
                                                             progress)
    else:
        result = simulate(campus, schedule, options, progress, history="kpis")
    kpis = event_kpis(result, label)
    kpis["feasibility"] = {"feasible": check.feasible, "ceiling_kw": check.ceiling_kw,
                           "binding_building": check.binding_building,
                           "binding_limit": check.binding_limit}
    if isinstance(result, SimulationResult) and args.plot is not None:
        # measured lazy import: matplotlib costs ~1 s, paid only by --plot
        from leader_console.simulation.plots import write_figures
        args.plot.mkdir(parents=True, exist_ok=True)
        kpis["figures"] = [str(p) for p in write_figures(result, args.plot)]
    if isinstance(result, SimulationResult) and args.rrd is not None:
        # measured lazy import: rerun costs ~1.1 s, paid only by --rrd
        from leader_console.simulation.recording import write_simulation_rrd
        kpis["recording"] = str(write_simulation_rrd(result, args.rrd, label))
    if args.json:
        print(json.dumps(kpis, indent=2, allow_nan=True))
    else:
        _print_simulation(kpis, description, campus.name, len(result.time))
        if "recording" in kpis:
            print(f"  recording {kpis['recording']}")
        for figure in kpis.get("figures", []):
            print(f"  figure {figure}")
    return 0


def run_certify(args: argparse.Namespace) -> int:
    config = load_campus(args.campus)
    _, _, schedule = schedule_from_args(args.command_parser, args, config.calendar)
    campus = Campus.from_config(config)
    cert = certify(campus, get_mode(args.mode), schedule)
    if args.json:
        print(json.dumps({
            "holds": bool(cert.holds),
            "checks": [{"name": c.name, "holds": bool(c.holds), "detail": c.detail}
                       for c in cert.checks],
            "figures": {k: float(v) for k, v in cert.figures.items()},
            "closed_loop_eigenvalues": [[z.real, z.imag] for z in cert.closed_loop_eigenvalues],
        }, indent=2))
    else:
        print(f"Certificate for campus {campus.name}, gains of mode {args.mode} (SI units)")
        for check in cert.checks:
            print(f"  [{'ok' if check.holds else 'FAILS'}] {check.name}\n         {check.detail}")
        if cert.closed_loop_eigenvalues:
            poles = sorted({f"{z.real:.3e}" for z in cert.closed_loop_eigenvalues})
            print(f"  closed-loop eigenvalue real parts: {', '.join(poles)} 1/s")
        figures = cert.figures
        if "consensus_error_bound" in figures:
            print(f"  Theorem 1 (μ → ∞): limsup ‖δ‖ ≤ {figures['consensus_error_bound']:.3e}, "
                  f"limsup ‖x̃‖ ≤ {figures['tracking_error_bound']:.3e} "
                  "(valid only where every condition above holds)")
        failing = cert.failing()
        print("  all conditions hold" if not failing else
              "  fails: " + "; ".join(c.name for c in failing))
    return EXIT_OK if cert.holds else EXIT_RUNTIME


def run_merge(args: argparse.Namespace) -> int:
    # measured lazy import: rerun costs ~1.1 s, paid only by merge
    from leader_console.simulation.recording import merge_recordings
    missing = [str(p) for p in args.inputs if not p.exists()]
    if missing:
        args.command_parser.error(f"no such recording: {', '.join(missing)}")
    output = merge_recordings(args.inputs, args.output)
    print(json.dumps({"output": str(output), "inputs": [str(p) for p in args.inputs]})
          if args.json else output)
    return EXIT_OK
