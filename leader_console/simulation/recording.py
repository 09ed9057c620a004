"""The console's side of the Rerun dashboard: offline recordings, the blueprint, merging.

``write_simulation_rrd`` logs a :class:`SimulationResult` on the entity paths of
:mod:`edge_agent.dashboard.schema` (what the live agents stream), plus the demand-response side:
campus power against its baseline, the reduction against the commitment, the leader's plan,
and the plan's changes as a text log; with :func:`campus_blueprint` as the default view.
An offline scenario and a live event therefore look alike in the viewer.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from edge_agent.core.arrays import FloatArray
from edge_agent.dashboard import schema as d
from leader_console.simulation.kpi import commitment_tracking, day_of_baseline

if TYPE_CHECKING:
    from leader_console.simulation.simulate import SimulationResult


def campus_blueprint(ids: Sequence[str], columns: int | None = None,
                     window: tuple[float, float] | None = None) -> rrb.Blueprint:
    """Campus reduction against commitment on top, then per-building power, temperatures
    against their bands, comfort consensus, observer errors, and the decisions' text log.

    ``window`` (campus s) fixes every plot's time axis, e.g. the whole offline run; by default
    the axes span all the data. The time cursor follows the newest data."""
    ids = list(ids)
    columns = columns or min(len(ids), 6)
    if window is None:
        start, end = rrb.TimeRangeBoundary.infinite(), rrb.TimeRangeBoundary.infinite()
    else:
        start = rrb.TimeRangeBoundary.absolute(seconds=window[0])
        end = rrb.TimeRangeBoundary.absolute(seconds=window[1])
    axis = rrb.TimeAxis(link="Independent", view_range=rr.TimeRange(start=start, end=end))

    def plot(name: str, contents: list[str], legend: bool = True) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(name=name, contents=contents, axis_x=axis,
                                  plot_legend=rrb.PlotLegend(visible=legend))

    def each(leaf: str) -> list[str]:
        return [d.building_path(b, leaf) for b in ids]

    top = rrb.Horizontal(
        plot("Campus reduction vs commitment (kW)",
             [d.CAMPUS_REDUCTION, d.CAMPUS_COMMITMENT, d.CAMPUS_EFFECTIVE]),
        plot("Campus power vs baseline (kW)", [d.CAMPUS_POWER, d.CAMPUS_BASELINE]),
        rrb.TextLogView(name="Decisions and events", contents=[d.CAMPUS_EVENTS, *each(d.EVENTS)]),
        column_shares=[2, 2, 1.3])
    # per-building grids: no legends (grey is the baseline or the band, colour the building)
    power = rrb.Grid(*[plot(f"{b} power (kW)",
                            [d.building_path(b, d.POWER), d.building_path(b, d.BASELINE)],
                            legend=False)
                       for b in ids], grid_columns=columns, name="Building power")
    temperature = rrb.Grid(*[plot(f"{b} temperature (°C)",
                                  [d.building_path(b, d.TEMPERATURE),
                                   d.building_path(b, d.BAND_LOW), d.building_path(b, d.BAND_HIGH)],
                                  legend=False)
                             for b in ids], grid_columns=columns, name="Temperatures and bands")
    consensus = rrb.Horizontal(
        plot("Comfort consensus: ε of every building and the plan",
             [d.CAMPUS_PLAN[0], *each(d.COMFORT_ESTIMATE), *each(d.COMFORT_TRUE)]),
        plot("Observer error δ − δ̂ (comfort)", each(d.OBSERVER_ERROR[0])),
        plot("Observer error δ − δ̂ (rate, 1/s)", each(d.OBSERVER_ERROR[1])))
    layout = rrb.Vertical(top, power, temperature, consensus, row_shares=[1.3, 1, 1, 1.2])
    # a live viewer follows the newest data by itself; TimePanel has no play state since 0.46
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=d.TIMELINE, state="collapsed"),
                         collapse_panels=True)


def simulation_series(result: SimulationResult) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Entity path → (campus time s, values) of everything a simulation shows."""
    time = result.time
    params = result.campus.params
    n = len(result.ids)
    baseline = day_of_baseline(time, result.power, result.counterfactual,
                               result.schedule.start_s)
    comfort_measured = params.comfort_index(result.measured_temperature)
    band_low = np.broadcast_to(params.setpoint - params.tolerance, (len(time), n))
    band_high = np.broadcast_to(params.setpoint + params.tolerance, (len(time), n))
    consensus_error = result.consensus_error
    observer_error = result.observer_error
    per_building: dict[str, FloatArray] = {
        d.COMFORT_MEASURED: comfort_measured, d.COMFORT_TRUE: result.comfort_index,
        d.TEMPERATURE: result.measured_temperature, d.BAND_LOW: band_low,
        d.BAND_HIGH: band_high, d.POWER: result.power, d.BASELINE: baseline,
        d.RAMP: result.ramp}
    for k in range(2):
        per_building[d.CONSENSUS_ERROR[k]] = consensus_error[:, :, k]
        per_building[d.CONSENSUS_ESTIMATE[k]] = result.consensus_estimate[:, :, k]
        per_building[d.OBSERVER_ERROR[k]] = observer_error[:, :, k]
    series: dict[str, tuple[FloatArray, FloatArray]] = {}
    ones = np.ones_like(time)
    for i, building in enumerate(result.ids):  # one building at a time, as an agent would
        for leaf, values in per_building.items():
            series[d.building_path(building, leaf)] = (time, np.ascontiguousarray(values[:, i]))
        for neighbour in result.campus.graph.neighbours_of(building):
            series[d.neighbour_alive_path(building, neighbour)] = (time, ones)
    campus_power = result.power.sum(axis=1)
    campus_baseline = baseline.sum(axis=1)
    series.update({
        d.CAMPUS_POWER: (time, campus_power), d.CAMPUS_BASELINE: (time, campus_baseline),
        d.CAMPUS_REDUCTION: (time, campus_baseline - campus_power),
        d.CAMPUS_COMMITMENT: (time, result.commitment),
        d.CAMPUS_EFFECTIVE: (time, result.effective_commitment),
        d.CAMPUS_PLAN[0]: (time, result.reference[:, 0]),
        d.CAMPUS_PLAN[1]: (time, result.reference[:, 1])})
    return series


def simulation_events(result: SimulationResult, scenario: str | None = None
                      ) -> list[tuple[float, str, str]]:
    """(campus time, level, text) of the plan's versions and the run's outcome."""
    schedule = result.schedule
    t0 = float(result.time[0])
    label = f"Scenario {scenario}: " if scenario else ""
    events = [(t0, "INFO", f"{label}mode {result.mode.name}, {len(result.ids)} buildings; "
                           f"plan {schedule.describe(result.campus.calendar)}")]
    previous = 0.0
    for k, change in enumerate(schedule.changes):
        verb = ("request" if k == 0 else "end of event" if change.level_kw == 0
                else "revision")
        events.append((change.time_s, "WARN" if k and change.level_kw else "INFO",
                       f"plan v{k + 1} ({verb}) at "
                       f"{result.campus.calendar.format(change.time_s)}: "
                       f"{previous:g} → {change.level_kw:g} kW over {change.ramp_s:g} s"))
        previous = change.level_kw
    reduction = (day_of_baseline(result.time, result.power, result.counterfactual,
                                 schedule.start_s) - result.power).sum(axis=1)
    kpis = commitment_tracking(result.time, reduction, schedule)
    events.append((float(result.time[-1]), "INFO",
                   f"tracking RMS {kpis.rms_error_kw:.1f} kW, max {kpis.max_error_kw:.1f} kW "
                   f"({kpis.rms_error_pct:.1f} % of peak)"))
    return events


def write_simulation_rrd(result: SimulationResult, path: str | os.PathLike[str],
                         scenario: str | None = None, *,
                         application_id: str = d.APPLICATION_ID,
                         recording_id: str | None = None) -> Path:
    """Write ``result`` (and the blueprint) to an ``.rrd`` file; returns its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id, recording_id=recording_id or _default_id(scenario),
                             default_enabled=True)
    rec.set_sinks(rr.FileSink(path))
    rec.send_blueprint(campus_blueprint(
        result.ids, window=(float(result.time[0]), float(result.time[-1]))))
    graph = result.campus.graph
    for building in result.ids:
        d.log_styles(rec, d.building_styles(building, graph.neighbours_of(building)))
    d.log_styles(rec, d.campus_styles())
    d.send_scalar_columns(rec, simulation_series(result))
    for level in ("INFO", "WARN"):
        chosen = [(t, text) for t, lvl, text in simulation_events(result, scenario)
                  if lvl == level]
        if chosen:
            times, texts = zip(*chosen, strict=True)
            d.send_text_events(rec, d.CAMPUS_EVENTS, times, texts, level=level)
    rec.flush(timeout_sec=30.0)
    rec.disconnect()
    return path


def _default_id(scenario: str | None) -> str:
    return f"simulation-{scenario}" if scenario else "simulation"


def rerun_executable() -> str:
    """The ``rerun`` CLI binary shipped in the rerun-sdk wheel (``rerun_cli``), else on PATH."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        bundled = Path(spec.origin).parent / ("rerun.exe" if os.name == "nt" else "rerun")
        if bundled.exists():
            return str(bundled)
    found = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    return found


def merge_recordings(inputs: Sequence[str | os.PathLike[str]],
                     output: str | os.PathLike[str]) -> Path:
    """Merge several processes' ``.rrd`` files (same recording id) into one, with
    ``rerun rrd merge``; the output has a footer even when the inputs had none."""
    if not inputs:
        raise ValueError("nothing to merge")
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    command = [rerun_executable(), "rrd", "merge", *map(str, inputs), "-o", str(output)]
    done = subprocess.run(command, capture_output=True, text=True, check=False, timeout=300)
    if done.returncode != 0 or not output.exists():
        raise RuntimeError(f"rerun rrd merge failed ({done.returncode}): {done.stderr.strip()}")
    return output


def read_scalar_series(path: str | os.PathLike[str], recording_id: str | None = None
                       ) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Every temporal scalar entity of an ``.rrd`` file, read with Rerun's own reader:
    entity path (no leading '/') → (campus time s, values), sorted by time."""

    with warnings.catch_warnings():  # agents' and live viewers' files have no footer: fine here
        warnings.filterwarnings("ignore", message=".*no footer.*")
        reader = RrdReader(str(path))
    store = None
    if recording_id is not None:
        store = next((s for s in reader.recordings() if s.recording_id == recording_id), None)
        if store is None:
            raise ValueError(f"{path}: no recording {recording_id!r}")
    parts: dict[str, tuple[list[FloatArray], list[FloatArray]]] = {}
    for chunk in reader.stream(store=store):
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if d.TIMELINE not in names or "Scalars:scalars" not in names:
            continue
        times = batch.column(d.TIMELINE).cast("int64").to_numpy(zero_copy_only=False) * 1e-9
        values = batch.column("Scalars:scalars").flatten().to_numpy(zero_copy_only=False)
        if len(values) != len(times):  # more than one scalar per row: keep the first
            offsets = batch.column("Scalars:scalars").offsets.to_numpy()[:-1]
            values = values[offsets]
        times_list, values_list = parts.setdefault(chunk.entity_path.lstrip("/"), ([], []))
        times_list.append(times)
        values_list.append(np.asarray(values, dtype=np.float64))
    out: dict[str, tuple[FloatArray, FloatArray]] = {}
    for entity, (times_list, values_list) in parts.items():
        t = np.concatenate(times_list)
        v = np.concatenate(values_list)
        order = np.argsort(t, kind="stable")
        out[entity] = (t[order], v[order])
    return out
