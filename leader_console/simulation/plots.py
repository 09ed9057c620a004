"""PNG figures of a simulated DR event, like the paper's Section V.

``write_figures(result, directory)`` writes five figures and returns their paths:

(a) ``campus_power.png``   campus power against its baseline and baseline − R*(t); below it the
                           campus reduction against the commitment,
(b) ``building_power.png`` power of every building (dotted: its own baseline),
(c) ``temperatures.png``   indoor temperature of every building inside its shaded comfort band
                           [θset − Δθ, θset + Δθ], one panel per building,
(d) ``comfort_index.png``  comfort indices ε_i with the leader's plan ε_ref, and their slopes
                           ξ_i with ξ_ref,
(e) ``observer_error.png`` observer errors e1 = δ1 − δ̂1 (comfort) and e2 = δ2 − δ̂2 (rate).

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas: no display,
no pyplot global state, safe to call from a server thread.  Campuses larger than
``MAX_BUILDINGS`` show their first buildings only (the title says so).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, MultipleLocator

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.core.arrays import FloatArray
from edge_agent.core.schedule import SCENARIOS, CommitmentSchedule
from leader_console.simulation.kpi import day_of_baseline

MAX_BUILDINGS = 12
THIN_POINTS = 2000  # per line; the figures are 1000 px wide
DPI = 100
PER_HOUR = 3600.0  # ξ and e2 are shown in 1/h: 1e-5 1/s reads better as 0.036 1/h
_TICK_CHOICES_S = (60.0, 300.0, 600.0, 900.0, 1800.0, 3600.0, 7200.0, 10800.0, 21600.0)

FIGURE_NAMES = ("campus_power.png", "building_power.png", "temperatures.png",
                "comfort_index.png", "observer_error.png")


def thin(time: FloatArray, values: FloatArray, points: int = THIN_POINTS
         ) -> tuple[FloatArray, FloatArray]:
    """At most about ``points`` samples of one series that keep each bucket's min and max.

    A stride would hide the chattering of the explicit modes; the min/max envelope shows it
    at a fraction of the drawing time.
    """
    count = len(time)
    if count <= points or points < 2:
        return time, values
    size = -(-count // (points // 2))  # samples per bucket, ceil
    buckets = -(-count // size)
    padded = np.concatenate([values, np.full(size * buckets - count, values[-1])])
    blocks = padded.reshape(buckets, size)
    offsets = np.arange(buckets)[:, None] * size
    extremes = np.stack([np.argmin(blocks, axis=1), np.argmax(blocks, axis=1)], axis=1)
    index = np.unique(np.minimum(extremes + offsets, count - 1))  # sorted
    return time[index], values[index]


def _line(ax: Axes, time: FloatArray, values: FloatArray, **style: Any) -> None:
    ax.plot(*thin(time, np.asarray(values, dtype=np.float64)), **style)


def scenario_name(schedule: CommitmentSchedule, calendar: CampusCalendar) -> str | None:
    """The key of ``SCENARIOS`` whose schedule this is (on its day), if any."""
    day = calendar.day_of(schedule.start_s)
    for key, scenario in SCENARIOS.items():
        if scenario.on(calendar, day).changes == schedule.changes:
            return key
    return None


def write_figures(result: Any, directory: Path, scenario: str | None = None) -> list[Path]:
    """Write the five figures of ``result`` (a SimulationResult) into ``directory``.

    ``scenario`` labels the titles; by default it is looked up in ``SCENARIOS``.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    context = _Context(result, scenario)
    drawers = (_campus_power, _building_power, _temperatures, _comfort_index, _observer_error)
    paths: list[Path] = []
    for name, draw in zip(FIGURE_NAMES, drawers, strict=True):
        figure = draw(context)
        path = directory / name
        FigureCanvasAgg(figure)
        figure.savefig(path, dpi=DPI)
        paths.append(path)
    return paths


class _Context:
    """What every figure needs, computed once."""

    def __init__(self, result: Any, scenario: str | None) -> None:
        self.result = result
        self.time: FloatArray = np.asarray(result.time, dtype=np.float64)
        self.schedule: CommitmentSchedule = result.schedule
        params = result.campus.params
        n = len(params)
        self.n = n
        self.shown = list(range(min(n, MAX_BUILDINGS)))
        self.ids: tuple[str, ...] = tuple(params.ids)
        self.leader = int(result.campus.leader)
        self.baseline: FloatArray = day_of_baseline(self.time, result.power,
                                                    result.counterfactual, self.schedule.start_s)
        key = scenario if scenario is not None else \
            scenario_name(self.schedule, result.campus.calendar)
        label = f"Scenario {key}" if key else "custom schedule"
        step = float(self.time[1] - self.time[0]) if len(self.time) > 1 else float("nan")
        options = result.options
        noise = options.sensor_noise if options.sensor_noise is not None \
            else result.campus.sensor_noise
        self.title = f"{label} · mode {result.mode.name}"
        self.subtitle = (f"{result.campus.name}, {n} buildings, step {step:g} s, "
                         f"sensor noise {noise:g} °C, model error {options.model_error:g}")
        self.subset_note = f" (first {len(self.shown)} of {n} buildings shown)" \
            if n > len(self.shown) else ""
        colors = [f"C{i % 10}" for i in range(n)]
        self.colors = colors

    def figure(self, heading: str, rows: int, cols: int = 1, height: float = 3.2,
               width: float = 10.0, per_building: bool = True) -> tuple[Figure, list[Axes]]:
        figure = Figure(figsize=(width, 1.0 + height * rows), layout="constrained")
        grid = figure.subplots(rows, cols, sharex=True, squeeze=False)
        axes = [ax for row in grid for ax in row]
        note = self.subset_note if per_building else ""
        figure.suptitle(f"{heading} — {self.title}\n{self.subtitle}{note}", fontsize=10)
        return figure, axes

    def time_axis(self, axes: Sequence[Axes]) -> None:
        span = float(self.time[-1] - self.time[0]) if len(self.time) > 1 else 3600.0
        tick = next((c for c in _TICK_CHOICES_S if span / c <= 8), _TICK_CHOICES_S[-1])
        for ax in axes:
            ax.xaxis.set_major_locator(MultipleLocator(tick))
            ax.xaxis.set_major_formatter(FuncFormatter(
                lambda x, _pos: self.result.campus.calendar.local(x).strftime("%H:%M")))
            ax.set_xlim(self.time[0], self.time[-1])
            ax.grid(True, alpha=0.3)
            ax.axvspan(self.schedule.start_s, self.schedule.end_s, color="0.5", alpha=0.07,
                       lw=0)
            for change in self.schedule.changes:
                ax.axvline(change.time_s, color="0.5", lw=0.6, ls=":")
        # label only the bottom row (sharex hides the others' tick labels)
        bottom: dict[int, Axes] = {}
        for ax in axes:
            spec = ax.get_subplotspec()
            column = spec.colspan.start if spec is not None else 0
            bottom[column] = ax
        for ax in bottom.values():
            ax.set_xlabel("time of day [HH:MM]")


def _campus_power(c: _Context) -> Figure:
    figure, (top, bottom) = c.figure("(a) campus power", 2, height=3.0,
                                     per_building=False)
    result = c.result
    power = result.power.sum(axis=1)
    baseline = c.baseline.sum(axis=1)
    _line(top, c.time, power, color="C0", lw=1.5, label="campus power")
    _line(top, c.time, baseline, color="k", lw=1.0, ls="--", label="baseline")
    _line(top, c.time, baseline - result.commitment, color="C3", lw=1.0, ls=":",
             label="baseline − commitment R*")
    top.set_ylabel("power [kW]")
    top.legend(loc="best", fontsize=8)
    top.set_title("campus power against its baseline", fontsize=9, loc="left")

    reduction = baseline - power
    _line(bottom, c.time, reduction, color="C0", lw=1.5, label="campus reduction")
    _line(bottom, c.time, result.commitment, color="C3", lw=1.0, ls=":", label="commitment R*")
    if not np.allclose(result.effective_commitment, result.commitment):
        _line(bottom, c.time, result.effective_commitment, color="C2", lw=0.8, ls="-.",
                    label="R* + campus-loop correction")
    bottom.set_ylabel("reduction [kW]")
    bottom.legend(loc="best", fontsize=8)
    bottom.set_title("campus reduction (baseline − power) vs commitment", fontsize=9,
                     loc="left")
    c.time_axis([top, bottom])
    return figure


def _building_power(c: _Context) -> Figure:
    figure, (ax,) = c.figure("(b) power per building", 1, height=4.5)
    for i in c.shown:
        _line(ax, c.time, c.result.power[:, i], color=c.colors[i], lw=1.2, label=c.ids[i])
        _line(ax, c.time, c.baseline[:, i], color=c.colors[i], lw=0.7, ls=":")
    ax.set_ylabel("power [kW]")
    ax.set_title("solid: metered power; dotted: the building's baseline", fontsize=9, loc="left")
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    c.time_axis([ax])
    return figure


def _temperatures(c: _Context) -> Figure:
    shown = c.shown
    cols = 2 if len(shown) > 1 else 1
    rows = (len(shown) + cols - 1) // cols
    figure, axes = c.figure("(c) indoor temperatures in their comfort bands (shaded)", rows,
                            cols, height=2.0)
    params = c.result.campus.params
    for ax, i in zip(axes, shown, strict=False):
        setpoint, tolerance = float(params.setpoint[i]), float(params.tolerance[i])
        ax.axhspan(setpoint - tolerance, setpoint + tolerance, color=c.colors[i], alpha=0.12,
                   lw=0)
        ax.axhline(setpoint, color=c.colors[i], lw=0.7, ls="--")
        temperature = c.result.temperature[:, i]
        _line(ax, c.time, temperature, color=c.colors[i], lw=1.3)
        rise = float(np.max(temperature - setpoint))
        ax.text(0.01, 0.04, f"max θ − θset = {rise:+.2f} °C", transform=ax.transAxes,
                fontsize=7, color="0.25")
        ax.set_title(f"{c.ids[i]}: band {setpoint - tolerance:g}–{setpoint + tolerance:g} °C, "
                     f"setpoint {setpoint:g} °C", fontsize=8, loc="left")
        ax.set_ylabel("θ [°C]")
        low = min(setpoint - tolerance, float(temperature.min()))
        high = max(setpoint + tolerance, float(temperature.max()))
        margin = 0.1 * (high - low)
        ax.set_ylim(low - margin, high + margin)
    for ax in axes[len(shown):]:
        ax.set_visible(False)
    c.time_axis(axes[:len(shown)])
    return figure


def _comfort_index(c: _Context) -> Figure:
    figure, (top, bottom) = c.figure("(d) comfort indices and the leader's plan", 2,
                                     height=3.0)
    result = c.result
    for i in c.shown:
        role = " (leader)" if i == c.leader else ""
        _line(top, c.time, result.comfort_index[:, i], color=c.colors[i], lw=1.2,
                 label=c.ids[i] + role)
        _line(bottom, c.time, result.comfort_rate[:, i] * PER_HOUR, color=c.colors[i], lw=1.0)
    _line(top, c.time, result.reference[:, 0], color="k", lw=1.2, ls="--",
             label="leader plan ε_ref")
    _line(bottom, c.time, result.reference[:, 1] * PER_HOUR, color="k", lw=1.2, ls="--",
                label="leader plan ξ_ref")
    top.set_ylabel("comfort index ε [–]")
    top.set_title("comfort indices ε_i = (θ − θset + Δθ)/(2Δθ)", fontsize=9, loc="left")
    top.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    bottom.set_ylabel("comfort rate ξ [1/h]")
    bottom.set_title("comfort rates ξ_i = dε_i/dt", fontsize=9, loc="left")
    bottom.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    c.time_axis([top, bottom])
    return figure


def _observer_error(c: _Context) -> Figure:
    figure, (top, bottom) = c.figure("(e) observer errors", 2, height=3.0)
    error = c.result.observer_error
    for i in c.shown:
        _line(top, c.time, error[:, i, 0], color=c.colors[i], lw=1.0, label=c.ids[i])
        _line(bottom, c.time, error[:, i, 1] * PER_HOUR, color=c.colors[i], lw=1.0)
    top.set_ylabel("e1 [–]")
    top.set_title("e1 = δ1 − δ̂1 (comfort-index consensus error)",
                  fontsize=9, loc="left")
    top.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    bottom.set_ylabel("e2 [1/h]")
    bottom.set_title("e2 = δ2 − δ̂2 (its rate)", fontsize=9, loc="left")
    c.time_axis([top, bottom])
    return figure
