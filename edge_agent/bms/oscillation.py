"""The local loop notices its own limit cycle and detunes itself (beyond the paper).

A setpoint-offset loop is tuned from the building's kick (:mod:`edge_agent.bms.tuning`), and
the kick a commissioning bump test shows is not the one the loop meets.  A +1 °C bump stops
the HVAC at once, so its first minutes show what the building draws, not how hard its
thermostat answers a small move.  In the EnergyPlus prototypes a ±0.1 °C move of the setpoint
from one minute to the next swings the meter by ±31…43 kW: 311–434 kW per °C in the first
minute, three to seven times what the commissioned row says (``tests/benchmarks/
bench_local_loop.py``; docs/integrator.md, "A loop that cycles detunes itself").  Tuned on the
smaller figure, the loop gain at the meter's period is above one, and the meter swings around
its reference every two to four minutes (the stand-alone retail building: 29.6 kW RMS around
82 kW, before any event).

Nobody can tune that from the trend log, but the loop can see it.  A limit cycle is the relay
experiment of Åström and Hägglund's auto-tuner ("Automatic tuning of simple regulators with
specifications on phase and amplitude margins", Automatica, 1984): while it lasts, the loop sits
at its ultimate gain K_u, and the cycle's period is the ultimate period P_u.  Ziegler and
Nichols's PI rule ("Optimum settings for automatic controllers", Trans. ASME, 1942) then gives
K_p = 0.45·K_u and T_i = P_u/1.2.

:class:`OscillationWatch` follows the power error the PI sees.  Between two sign changes of the
error is a half-period.  It counts as one of a cycle when its mean |error| is at least
``threshold_kw`` and it lasts MIN_HALF_PERIOD_S to MAX_HALF_PERIOD_S.  HALF_PERIODS such
half-periods in a row are a limit cycle when each is within a factor REGULARITY of the others
in length, and the later cycle keeps at least SUSTAINED of the earlier one's mean |error| (a
cycle that dies away after a detune is not one more).  A loop is detuned at most MAX_DETUNES
times.  A meter's noise does not keep its sign for three ticks, and a ramp or a load step does
not flip it four times, so neither looks like a cycle.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

HALF_PERIODS = 4  # two full cycles
MIN_HALF_PERIOD_S = 15.0  # three ticks: a noisy meter flips sign faster
MAX_HALF_PERIOD_S = 600.0  # slower swings are the building's, not the loop's
REGULARITY = 2.0  # the longest of the half-periods at most this times the shortest
SUSTAINED = 0.8  # the later cycle's mean |error| at least this share of the earlier one's
MAX_DETUNES = 3  # 0.45³ ≈ 0.09 of the configured gain at the least
THRESHOLD_SHARE = 0.02  # of the building's rated power: a swing worth a detune
ZN_GAIN = 0.45  # Ziegler–Nichols PI: K_p = 0.45·K_u
ZN_INTEGRAL = 1.0 / 1.2  # T_i = P_u/1.2


@dataclass(frozen=True)
class LimitCycle:
    period_s: float  # P_u, the mean of the last two full cycles
    amplitude_kw: float  # the mean |error| over them


class OscillationWatch:
    """Half-periods of the power error, and the limit cycle they make."""

    def __init__(self, threshold_kw: float) -> None:
        self.threshold_kw = threshold_kw
        self.detunes = 0
        self._halves: deque[tuple[float, float]] = deque(maxlen=HALF_PERIODS)  # (s, mean |e|)
        self._sign = 0.0
        self._span_s = 0.0
        self._area = 0.0

    def reset(self) -> None:
        self._halves.clear()
        self._sign, self._span_s, self._area = 0.0, 0.0, 0.0

    def update(self, error_kw: float, step_s: float) -> LimitCycle | None:
        """One period of the loop; the limit cycle when the last HALF_PERIODS make one."""
        sign = 1.0 if error_kw > 0 else -1.0 if error_kw < 0 else self._sign
        if self._sign != 0.0 and sign != self._sign:
            if self._span_s < MIN_HALF_PERIOD_S:
                self._halves.clear()
            else:
                self._halves.append((self._span_s, self._area / self._span_s))
            self._span_s, self._area = 0.0, 0.0
        self._sign = sign
        self._span_s += step_s
        self._area += abs(error_kw) * step_s
        if self._span_s > MAX_HALF_PERIOD_S:
            self._halves.clear()
        return self._cycle()

    def _cycle(self) -> LimitCycle | None:
        if len(self._halves) < HALF_PERIODS or self.detunes >= MAX_DETUNES:
            return None
        spans = [s for s, _ in self._halves]
        amplitudes = [a for _, a in self._halves]
        half = HALF_PERIODS // 2
        dying = sum(amplitudes[half:]) < SUSTAINED * sum(amplitudes[:half])
        if min(amplitudes) < self.threshold_kw or max(spans) > REGULARITY * min(spans) or dying:
            return None
        self.detunes += 1
        self._halves.clear()
        return LimitCycle(period_s=2.0 * sum(spans) / len(spans),
                          amplitude_kw=sum(amplitudes) / len(amplitudes))


def ziegler_nichols(gain: float, integral_time_s: float, cycle: LimitCycle
                    ) -> tuple[float, float]:
    """(K_p, T_i) from a limit cycle at ``gain`` (taken as K_u): never faster than before."""
    return ZN_GAIN * gain, max(integral_time_s, ZN_INTEGRAL * cycle.period_s)
