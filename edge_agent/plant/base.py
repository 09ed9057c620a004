"""What an edge agent reads from its building and commands to it: the :class:`Plant` protocol.

A plant is the whole interface a building needs: read the room temperature, the building's
metered power and the outdoor temperature at the start of a control period, then command the
ramp u = dP/dt for that period (or hand the actuator back).  Implementations:
:class:`edge_agent.plant.simulated.SimulatedPlant` (eq. 1), :class:`edge_agent.plant.replay.
ReplayAdapter` (a CSV), :class:`edge_agent.bms.plant.BmsPlant` (a real BMS).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@dataclass(frozen=True)
class Measurement:
    temperature_c: float  # room, as the sensor reads it
    power_kw: float  # the building's meter
    ambient_c: float  # outdoor
    # None: healthy; else a short reason the reading or the actuator cannot be trusted
    # ("override", "unreachable", "timeout", "bad-value", "device-error", ...): the agent's
    # ReadingGuard then holds the last good reading and, after a few periods, stops following
    fault: str | None = None
    # the ambient is the building's own outdoor-air reading, not the campus file's profile
    ambient_measured: bool = False


@runtime_checkable
class Plant(Protocol):
    """One building as the agent sees it."""

    def read(self, campus_time_s: float) -> Measurement:
        """Measurements at the start of the period beginning at ``campus_time_s``."""
        ...

    def command_ramp(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float,
                     accepted_kw: float | None = None, held: bool = False) -> None:
        """Hold u = dP/dt for the period [campus_time_s, campus_time_s + step_s).

        ``accepted_kw``: the building's power as the agent's reading guard accepted it (the
        last good one while readings are held); ``held``: the guard holds an older reading.
        A plant with a local loop of its own (a BMS) follows only accepted readings and holds
        its output while they are held; a simulated plant ignores both."""
        ...

    def true_temperature(self) -> float | None:
        """The true room temperature if the plant is simulated, else None."""
        ...

    def controlled_power(self) -> float | None:
        """The power the controller's model takes as this building's P, if not the reading:
        a BMS plant's local-loop reference in cascade (``controller_power = "reference"``),
        else None (the reading, as in the paper)."""
        ...

    def release(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float) -> None:
        """The building does not follow for this period: hand the actuator back to the
        building's own control (a BMS plant relinquishes its write; the next ``command_ramp``
        takes it again).  A plant without control of its own (simulated) holds
        ``ramp_kw_per_s``, what the building's own control would do (back to baseline, or
        the comfort guard)."""
        ...

    def close(self) -> None:
        """Hand everything back and free the plant's resources; idempotent."""
        ...


class PlantConfigError(ValueError):
    """A plant's configuration that cannot be used (a point list, its units): exit 2, one
    line that names the file and the field.  Declared here so that a program can catch it
    without importing the BMS clients."""


class PlantStateError(ValueError):
    """A ``--plant-state`` checkpoint that cannot be used; the message names the field."""
