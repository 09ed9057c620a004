"""The KPIs of a run streamed while it steps, so that a district fits in memory.

``simulate(..., history="kpis")`` hands every step to a :class:`KpiStream` instead of keeping
(T, n) histories.  The stream buffers a chunk of samples (at most ``CHUNK_ELEMENTS`` per
series, a few steps for 100,000 buildings) and reduces each full chunk, vectorized over its
samples and buildings, to the totals of :class:`~leader_console.simulation.kpi.EventTotals`:
per-building sums and maxima, scalar maxima, and the (T,) campus series.  Memory is then
O(chunk·n + T) instead of O(T·n).

The totals are the same numbers as those of the full histories (kpi.event_totals): the same
element-wise formulas on the same samples; only sums over samples are associated per chunk,
which moves them by rounding (~1e-15 relative; tests/unit/leader_console/simulation/
test_streaming.py holds them to 1e-9).  A chunk boundary is put at the event's first sample, so
that the day-of baseline's offset (the mean over the window before the event) is known for
every sample from then on.  The campus reduction of the samples before the event, which no KPI
but the first change's 60 s moving average reads, is Σ(counterfactual − P) plus that offset.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from edge_agent.core.arrays import FloatArray
from edge_agent.core.consensus import PlanReference, StepResult
from edge_agent.core.graph import CommunicationGraph
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.thermal import BuildingParameters
from leader_console.simulation.kpi import (
    PRE_EVENT_WINDOW_S,
    SETTLE_S,
    EventTotals,
    settled_mask,
)
from leader_console.simulation.rebound import RecoveryTotals, first_back, pre_event_window
from leader_console.simulation.true_consensus import ConsensusError

# floats buffered per (T, n) series: 256 KiB each, so that a chunk's reductions run in the
# cache (measured at 10,000 buildings: 1 MiB chunks cost 1.3× as much, and 2 MiB chunks as
# much, ±5 %, in one run this round); a district of 100,000 buildings is reduced step by step
CHUNK_ELEMENTS = 1 << 16


class KpiStream:
    """Receives each step of a run (``store``) and returns its KPI totals (``finish``)."""

    def __init__(self, params: BuildingParameters, graph: CommunicationGraph,
                 schedule: CommitmentSchedule, times: FloatArray, ambient: FloatArray,
                 following: NDArray[np.bool_], settle_s: float = SETTLE_S,
                 chunk_elements: int | None = None) -> None:
        """``chunk_elements``: floats buffered per series (default ``CHUNK_ELEMENTS``)."""
        steps, n = len(times), len(params)
        chunk_elements = CHUNK_ELEMENTS if chunk_elements is None else chunk_elements
        self.params, self.graph, self.schedule = params, graph, schedule
        self.times, self.ambient, self.following, self.settle_s = times, ambient, following, \
            settle_s
        self.rows = max(1, min(steps, chunk_elements // max(n, 1)))
        # eq. (4)'s coefficients, computed once (BuildingParameters computes them per call)
        self._a, self._b = params.a, params.b
        self._everyone = bool(following.all())
        self._consensus_error = ConsensusError(graph)
        # the buffered chunk: samples [start, start + count)
        self.temperature = np.empty((self.rows, n))
        self.power = np.empty((self.rows, n))
        self.ramp = np.empty((self.rows, n))
        self.estimate = np.empty((self.rows, n, 2))
        self._start = self._count = 0
        # (T,) series, as the full history keeps them
        self.reference = np.empty((steps, 2))
        self.commitment = np.empty(steps)
        self.effective = np.empty(steps)
        self.campus_reduction = np.empty(steps)
        self.gap = np.full(steps, np.nan)  # recovery: max |ε − ε_pre| of the followers
        # which samples count for what
        start, end = schedule.start_s, schedule.end_s
        self.k0 = min(int(np.searchsorted(times, start)), steps - 1)
        first = min(int(np.searchsorted(times, start - PRE_EVENT_WINDOW_S)), self.k0)
        self.offset_window = np.zeros(steps, dtype=bool)
        self.offset_window[first:self.k0 + 1] = True
        self.comfort_window = pre_event_window(times, start)
        self.during = times >= start
        self.in_event = (times >= start) & (times < end)
        self.settled = settled_mask(times, schedule, settle_s)
        self.after = times >= end
        # running totals
        self._offset_sum, self._comfort_sum = np.zeros(n), np.zeros(n)
        self.offset: FloatArray | None = None
        self.pre_comfort: FloatArray | None = None
        self.baseline_at_start = np.full(n, np.nan)
        self.discomfort = np.zeros(n)
        self.band_use_max = -np.inf
        self.comfort_max = np.full(n, -np.inf)
        self.spread_max = -np.inf
        self.gap_max_settled = -np.inf
        self.variation = 0.0
        self._last_power: FloatArray | None = None  # the previous sample during the event
        self._last_sign = np.zeros(n)  # the last non-zero sign of u during the event
        self.reversals = np.zeros(n)
        self.reduction_in_event = np.zeros(n)
        self.observer_max = np.full(2, -np.inf)
        self.after_spread_max = -np.inf

    def store(self, k: int, temperature: FloatArray, measured: FloatArray, power: FloatArray,
              result: StepResult, ref: PlanReference, effective: float) -> None:
        """Step ``k``'s true temperature and power, the controller's u and δ̂, the plan."""
        if k == self.k0 and self._count:
            self._flush()  # the event's first sample opens a chunk: the offset is known in it
        j = self._count
        if j == 0:
            self._start = k
        self.temperature[j] = temperature
        self.power[j] = power
        self.ramp[j] = result.ramp
        self.estimate[j] = result.consensus_estimate
        self.reference[k] = (ref.comfort_index, ref.comfort_rate)
        self.commitment[k] = ref.commitment_kw
        self.effective[k] = effective
        self._count += 1
        if self._count == self.rows:
            self._flush()

    def finish(self) -> EventTotals:
        """The totals, once every step has been stored."""
        self._flush()
        offset = self.offset if self.offset is not None else np.zeros(len(self.params))
        before = np.zeros(len(self.times), dtype=bool)
        before[:self.k0] = True  # the chunks reduced before the offset was known
        self.campus_reduction[before] += float(offset.sum())
        hold = self.after & np.isfinite(self.gap)
        return EventTotals(
            baseline_at_start=self.baseline_at_start,
            campus_reduction=self.campus_reduction,
            discomfort_kh=self.discomfort * self._step / 3600.0,
            band_use_max=_finite_or_nan(self.band_use_max),
            comfort_index_max=self.comfort_max,
            comfort_spread_max=_finite_or_nan(self.spread_max),
            consensus_gap_max_settled=_finite_or_nan(self.gap_max_settled),
            power_variation_kw=self.variation,
            sign_reversals=self.reversals,
            reduction_in_event=self.reduction_in_event,
            observer_comfort_error_max=_finite_or_nan(float(self.observer_max[0])),
            observer_rate_error_max=_finite_or_nan(float(self.observer_max[1])),
            recovery=RecoveryTotals(
                above_kw=-self.campus_reduction,
                time_to_comfort_s=first_back(self.times, np.where(hold, self.gap, np.inf),
                                             self.schedule.end_s,
                                             self.schedule.recovery.tolerance),
                comfort_gap_end=float(self.gap[-1]),
                comfort_spread_max=float(self.after_spread_max) if self.after.any() else 0.0),
            settle_s=self.settle_s)

    @property
    def _step(self) -> float:
        return float(self.times[1] - self.times[0]) if len(self.times) > 1 else 1.0

    def _flush(self) -> None:
        m = self._count
        if m == 0:
            return
        lo, hi = self._start, self._start + m
        self._count = 0
        params = self.params
        temperature, power = self.temperature[:m], self.power[:m]
        counterfactual = params.drawn_without_dr(self.ambient[lo:hi, None])
        comfort = params.comfort_index(temperature)
        self._pre_event(lo, hi, power, counterfactual, comfort)
        if self.offset is None:  # before the event: the offset is added in finish()
            self.campus_reduction[lo:hi] = (counterfactual - power).sum(axis=1)
            return
        reduction = (counterfactual + self.offset) - power
        self.campus_reduction[lo:hi] = reduction.sum(axis=1)
        self._in_event(lo, hi, reduction)
        self._during(lo, hi, temperature, power, comfort)
        self._settled(lo, hi, power, comfort)
        self._recovery(lo, hi, comfort)

    def _pre_event(self, lo: int, hi: int, power: FloatArray, counterfactual: FloatArray,
                   comfort: FloatArray) -> None:
        """The day-of baseline's offset and the pre-event comfort: means over the window
        before the event, summed sample by sample as numpy's mean over axis 0 does."""
        for k in np.flatnonzero(self.offset_window[lo:hi]):
            self._offset_sum += power[k] - counterfactual[k]
        for k in np.flatnonzero(self.comfort_window[lo:hi]):
            self._comfort_sum += comfort[k]
        if lo <= self.k0 < hi:
            self.offset = self._offset_sum / np.count_nonzero(self.offset_window)
            self.baseline_at_start = counterfactual[self.k0 - lo] + self.offset
            self.pre_comfort = self._comfort_sum / np.count_nonzero(self.comfort_window)

    def _in_event(self, lo: int, hi: int, reduction: FloatArray) -> None:
        mask = self.in_event[lo:hi]
        if mask.any():
            self.reduction_in_event += np.sum(reduction[_rows(mask)], axis=0)

    def _during(self, lo: int, hi: int, temperature: FloatArray, power: FloatArray,
                comfort: FloatArray) -> None:
        mask = self.during[lo:hi]
        if not mask.any():
            return
        take = _rows(mask)
        params = self.params
        deviation = np.abs(temperature[take] - params.setpoint)
        self.discomfort += np.sum(np.maximum(deviation - params.tolerance, 0.0), axis=0)
        self.band_use_max = max(self.band_use_max, float((deviation / params.tolerance).max()))
        used = comfort[take]
        self.comfort_max = np.maximum(self.comfort_max, used.max(axis=0))
        self.spread_max = max(self.spread_max, float((used.max(axis=1) - used.min(axis=1))
                                                     .max()))
        drawn = power[take]
        if self._last_power is not None:  # the step from the last chunk into this one
            self.variation += float(np.sum(np.abs(drawn[0] - self._last_power)))
        if len(drawn) > 1:
            self.variation += float(np.sum(np.abs(np.diff(drawn, axis=0))))
        self._last_power = drawn[-1].copy()
        self._count_reversals(self.ramp[:hi - lo][take])

    def _count_reversals(self, ramp: FloatArray) -> None:
        """kpi.sign_reversals over the chunks: each non-zero sign against the previous
        non-zero one of the same building (carried over from the last chunk)."""
        last = self._last_sign
        for row in ramp:
            signs = np.sign(row)
            self.reversals += signs * last < 0.0  # −1·+1: a flip; a zero on either side: none
            last = np.where(signs != 0.0, signs, last)
        self._last_sign = last

    def _settled(self, lo: int, hi: int, power: FloatArray, comfort: FloatArray) -> None:
        mask = self.settled[lo:hi]
        if not mask.any():
            return
        take = _rows(mask)
        leader = self.graph.leader
        used = comfort[take]
        self.gap_max_settled = max(self.gap_max_settled,
                                   float(np.abs(used - used[:, [leader]]).max()))
        params = self.params
        rate = self._a * used + self._b * power[take] + params.r(
            self.ambient[lo:hi][take][:, None])
        reference = self.reference[lo:hi][take]
        estimate = self.estimate[:hi - lo][take]
        for column, values in enumerate((used, rate)):
            error = self._consensus_error(values, reference[:, column]) - estimate[..., column]
            self.observer_max[column] = max(self.observer_max[column],
                                            float(np.abs(error).max()))

    def _recovery(self, lo: int, hi: int, comfort: FloatArray) -> None:
        if self.pre_comfort is None:
            return
        following = self.following
        ours = comfort if self._everyone else comfort[:, following]
        pre = self.pre_comfort if self._everyone else self.pre_comfort[following]
        self.gap[lo:hi] = np.abs(ours - pre).max(axis=1)
        mask = self.after[lo:hi]
        if mask.any():
            later = ours[_rows(mask)]
            self.after_spread_max = max(self.after_spread_max,
                                        float((later.max(axis=1) - later.min(axis=1)).max()))


def _rows(mask: NDArray[np.bool_]) -> slice | NDArray[np.bool_]:
    """The chunk's rows that ``mask`` selects: a slice (a view, no copy) when it is all."""
    return slice(None) if mask.all() else mask


def _finite_or_nan(value: float) -> float:
    return float(value) if np.isfinite(value) else float("nan")
