"""Thermal model of the buildings, eq. (1)–(6), vectorized over buildings.

Internal units: s, kW, kJ, °C.  With C in kJ/°C the paper's coefficients are

    a_i = −1/(R_i C_i)                          [1/s]           (eq. 4)
    b_i = −η_i / (2 Δθ_i C_i n_i)               [1/(kW·s)]      (eq. 4)
    r_i = (θ_amb − θset_i + Δθ_i)/(2 Δθ_i C_i R_i)   [1/s]      (eq. 4)

and ξ_i = dε_i/dt = a_i ε_i + b_i P_i + r_i.  Δθ_i here is the control band Δθ_c = f·Δθ
(``BuildingParameters.control_band``): the comfort band itself where the zone follows the
setpoint (f = 1, the paper), its reachable part where it follows only f of it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
from typing import Self

import numpy as np
from numpy.typing import NDArray

from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.config.campus import AmbientConfig, BuildingConfig, CampusConfig
from edge_agent.core.arrays import FloatArray


@dataclass(frozen=True)
class BuildingParameters:
    """Table 1 in internal units, one entry per building."""

    ids: tuple[str, ...]
    cop: FloatArray
    tolerance: FloatArray  # Δθ [°C]
    setpoint: FloatArray  # θset [°C]
    resistance: FloatArray  # R [°C/kW]
    capacitance: FloatArray  # C [kJ/°C]
    tcl_count: FloatArray  # n
    max_power: FloatArray  # n·rated [kW]
    ramp_limit: FloatArray  # ū [kW/s]
    comfort_guard: FloatArray | None = None  # [°C] beyond the band edge; None: 1 °C
    setpoint_reach: FloatArray | None = None  # f ∈ (0, 1]; None: 1 (eq. (1)'s one node)

    @classmethod
    def from_config(cls, buildings: list[BuildingConfig]) -> Self:
        def column(name: str) -> FloatArray:
            return np.array([float(getattr(b, name)) for b in buildings])

        return cls(
            ids=tuple(b.id for b in buildings),
            cop=column("cop"),
            tolerance=column("comfort_tolerance"),
            setpoint=column("setpoint"),
            resistance=column("thermal_resistance"),
            capacitance=column("thermal_capacitance"),
            tcl_count=column("tcl_count"),
            max_power=np.array([b.max_power_kw for b in buildings]),
            ramp_limit=column("ramp_limit"),
            comfort_guard=column("comfort_guard"),
            setpoint_reach=column("setpoint_reach"),
        )

    def __len__(self) -> int:
        return len(self.ids)

    def subset(self, index: list[int] | NDArray[np.intp]) -> BuildingParameters:
        idx = np.asarray(index, dtype=np.intp)
        fields = {
            name: getattr(self, name)[idx]
            for name in ("cop", "tolerance", "setpoint", "resistance", "capacitance",
                         "tcl_count", "max_power", "ramp_limit", "guard", "reach")
        }
        fields["comfort_guard"] = fields.pop("guard")
        fields["setpoint_reach"] = fields.pop("reach")
        return BuildingParameters(ids=tuple(self.ids[i] for i in idx), **fields)

    def with_model_error(self, resistance_factor: FloatArray, capacitance_factor: FloatArray
                         ) -> BuildingParameters:
        """The same buildings as a controller with wrong R and C believes them to be."""
        return replace(self, resistance=self.resistance * resistance_factor,
                       capacitance=self.capacitance * capacitance_factor)

    @property
    def guard(self) -> FloatArray:
        return np.full(len(self.ids), 1.0) if self.comfort_guard is None else self.comfort_guard

    @property
    def reach(self) -> FloatArray:
        return np.ones(len(self.ids)) if self.setpoint_reach is None else self.setpoint_reach

    @cached_property
    def control_band(self) -> FloatArray:
        """Δθ_c = f·Δθ [°C]: the half-width of the band the comfort index ε spans.  The paper
        has f = 1, Δθ_c = Δθ.  Beyond the paper, a building whose weighted zone temperature
        follows only f of a setpoint move reaches only f·Δθ through an offset of at most Δθ
        (the point list's ``max_offset`` ≤ Δθ), so ε = 1 is that reach, not the band's edge:
        the consensus then asks of every building a share it can deliver (shares ∝ Δθ_c/g),
        and the comfort band Δθ itself stays what comfort is judged against."""
        return self.tolerance * self.reach

    # eq. (4) coefficients.  The per-building factors below are computed once per parameter
    # set (cached_property: a frozen dataclass's __dict__), as the simulator of a district
    # evaluates these every step for every building
    @cached_property
    def a(self) -> FloatArray:
        return -1.0 / self.time_constant

    @cached_property
    def b(self) -> FloatArray:
        return -self.cop / (2.0 * self.control_band * self.capacitance * self.tcl_count)

    def r(self, ambient: FloatArray | float) -> FloatArray:
        """eq. (4): r = (θamb − θset + Δθ)/(2Δθ C R)."""
        return (np.asarray(ambient) + self._band_floor) * self._r_scale

    def comfort_index(self, temperature: FloatArray) -> FloatArray:
        """eq. (2): ε = (θ − θset + Δθ_c)/(2Δθ_c); ε = ½ at the setpoint, [0, 1] is the
        control band (the comfort band when f = 1)."""
        return (temperature + self._band_floor) * self._comfort_scale

    @cached_property
    def time_constant(self) -> FloatArray:
        """τ = R·C [s]: eq. (1)'s time constant."""
        return self.resistance * self.capacitance

    @cached_property
    def kelvin_per_kw(self) -> FloatArray:
        """g = η·R/n [K/kW]: the steady temperature drop per kW of HVAC power."""
        return self.cop * self.resistance / self.tcl_count

    @cached_property
    def kw_per_kelvin(self) -> FloatArray:
        """n/(ηR): kW of the setpoint-holding power per K of ambient above the setpoint."""
        return self.tcl_count / (self.cop * self.resistance)

    @cached_property
    def _band_floor(self) -> FloatArray:
        """Δθ_c − θset: θ + this is θ's distance above the (control) band's floor."""
        return self.control_band - self.setpoint

    @cached_property
    def _comfort_scale(self) -> FloatArray:
        return 1.0 / (2.0 * self.control_band)

    @cached_property
    def _r_scale(self) -> FloatArray:
        return 1.0 / (2.0 * self.control_band * self.capacitance * self.resistance)

    def temperature(self, comfort_index: FloatArray) -> FloatArray:
        return self.setpoint + (comfort_index - 0.5) * 2.0 * self.control_band

    def comfort_rate(self, comfort_index: FloatArray, power: FloatArray,
                     ambient: FloatArray | float) -> FloatArray:
        """eq. (4): ξ = a ε + b P + r."""
        return self.a * comfort_index + self.b * power + self.r(ambient)

    def counterfactual_power(self, ambient: FloatArray | float) -> FloatArray:
        """Power that holds θ = θset at this ambient (ξ = 0 at ε = ½): n(θamb − θset)/(ηR)."""
        return (np.asarray(ambient) - self.setpoint) * self.kw_per_kelvin

    def drawn_without_dr(self, ambient: FloatArray | float) -> FloatArray:
        """What the building draws with no DR event: its counterfactual power, but never more
        than its rated power (a saturated building runs at rated and warms: saturation.py)."""
        return np.minimum(self.counterfactual_power(ambient), self.max_power)

    def reduction_for_state(self, comfort_index: FloatArray | float,
                            comfort_rate: FloatArray | float) -> FloatArray:
        """Reduction below baseline that realises (ε, ξ): (ξ + |a|(ε − ½))/|b| [kW].

        From eq. (4) with P = P_base − ΔP; the ambient term cancels against the baseline.
        """
        return (np.asarray(comfort_rate) + np.abs(self.a) * (np.asarray(comfort_index) - 0.5)
                ) / np.abs(self.b)

    @property
    def flexibility(self) -> FloatArray:
        """1/|b_i| [kW·s]: reduction per unit of comfort-index slope; shares follow it."""
        return 1.0 / np.abs(self.b)


@dataclass(frozen=True)
class AmbientProfile:
    """The campus file's daily outdoor temperature: piecewise-linear through the points by
    local time of day, held flat outside them, the same every day.  Called with campus
    instants (s of UTC); ``calendar`` gives each one's local time of day."""

    times: FloatArray  # s after local midnight
    temperatures: FloatArray
    calendar: CampusCalendar = UTC
    source: str = "daily profile"  # what `status` and the preview name as the weather source

    @classmethod
    def from_config(cls, config: AmbientConfig, calendar: CampusCalendar = UTC) -> Self:
        return cls(np.array([p.time for p in config.profile]),
                   np.array([p.temperature for p in config.profile]), calendar)

    @classmethod
    def of_campus(cls, campus: CampusConfig) -> Self:
        """The campus file's profile on the campus's calendar."""
        return cls.from_config(campus.ambient, campus.calendar)

    def __call__(self, t: FloatArray | float) -> FloatArray:
        local = self.calendar.seconds_of_day(np.asarray(t, dtype=np.float64))
        return np.asarray(np.interp(local, self.times, self.temperatures), dtype=np.float64)

    def shifted(self, offset_c: float) -> AmbientProfile:
        """The same profile ``offset_c`` warmer (a forecast's anomaly, a hotter day)."""
        return replace(self, temperatures=self.temperatures + offset_c)


class ThermalPlant:
    """The real buildings of eq. (1), integrated exactly over each step with P held.

    θ_{k+1} = θ∞ + (θ_k − θ∞)·exp(−h/RC), θ∞ = θ_amb − ηRP/n (zero-order hold on P and on the
    ambient at mid-step).  The power integrates the controller's ramp u = dP/dt, clipped at the
    ramp limit and at 0 … n·rated.
    """

    def __init__(self, params: BuildingParameters, temperature: FloatArray, power: FloatArray
                 ) -> None:
        self.params = params
        self.temperature = np.array(temperature, dtype=np.float64)
        self.power = np.array(power, dtype=np.float64)
        self._tau = params.time_constant
        self._gain = params.kelvin_per_kw
        self._decay: tuple[float, FloatArray] = (0.0, np.ones(len(params)))

    @classmethod
    def at_setpoint(cls, params: BuildingParameters, ambient: float) -> ThermalPlant:
        """Steady state at the setpoint: θ = θset, P = baseline (clipped to what it can draw)."""
        power = np.clip(params.counterfactual_power(ambient), 0.0, params.max_power)
        return cls(params, params.setpoint.copy(), power)

    def step(self, ramp: FloatArray, ambient_mid: FloatArray | float, step: float) -> FloatArray:
        """Apply u for one step and advance θ; returns the ramp the actuators really made.

        The power moves linearly from P_k to P_{k+1} within the step, so θ sees its mean.
        """
        limit = self.params.ramp_limit
        limited = np.minimum(np.maximum(ramp, -limit), limit)
        new_power = np.minimum(np.maximum(self.power + step * limited, 0.0),
                               self.params.max_power)
        realised = (new_power - self.power) / step
        steady = np.asarray(ambient_mid) - self._gain * 0.5 * (self.power + new_power)
        if self._decay[0] != step:
            self._decay = (step, np.exp(-step / self._tau))
        self.temperature = steady + (self.temperature - steady) * self._decay[1]
        self.power = new_power
        return realised


@dataclass(frozen=True)
class TemperatureSensor:
    """A room-temperature sensor: white noise of std ``noise`` [°C], then quantization."""

    noise: float = 0.0
    quantization: float = 0.0

    def read(self, temperature: FloatArray, rng: np.random.Generator | None) -> FloatArray:
        """``rng``: the noise's generator (None only for a noiseless sensor)."""
        if self.noise > 0 and rng is None:
            raise ValueError("a noisy sensor needs a random generator")
        reading = temperature + self.noise * rng.standard_normal(temperature.shape) \
            if self.noise > 0 and rng is not None else temperature.copy()
        if self.quantization > 0:
            reading = np.round(reading / self.quantization) * self.quantization
        return reading
