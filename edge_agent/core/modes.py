"""Estimation modes: how a building gets the consensus error δ_i that its controller acts on.

Declared once here; the simulator, the edge agent, the CLI's ``--mode`` and the benchmark all
read this table.  ``paper`` is the published method exactly; the others go beyond the paper
(marked ``from_paper=False``) or are baselines for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Estimator = Literal["sta", "finite-difference", "meter", "open-loop", "fixed-offset"]
Discretization = Literal["explicit", "implicit"]
# the baselines for comparison: they integrate nothing and follow no trajectory (no recovery)
BASELINE_ESTIMATORS: tuple[Estimator, ...] = ("open-loop", "fixed-offset")


@dataclass(frozen=True)
class EstimationMode:
    name: str
    summary: str
    estimator: Estimator
    discretization: Discretization
    from_paper: bool = False
    known_input: bool = False  # the STA observer includes B_i U_i
    feedforward: bool = False  # add the neighbours' mean input effect to u
    # poles of each building's loop: −1/τ_ξ and −1/τ_ε (True) or a double pole at −1/τ_ξ
    slow_comfort_pole: bool = False
    lowpass: bool = False  # low-pass the finite-difference derivative
    campus_loop: bool = False  # the leader closes a slow loop on the campus meter
    shares: str = "measured comfort index ε"
    # explicit sign terms chatter with an amplitude ∝ step: these modes need a faster loop than
    # the campus default to meet the noise-free accuracy they are capable of
    recommended_step_s: float | None = None


MODES: dict[str, EstimationMode] = {
    mode.name: mode
    for mode in (
        EstimationMode(
            "paper",
            "eq. (11)-(15) as published: STA observer of δ from y^δ alone, forward Euler",
            "sta", "explicit", from_paper=True, recommended_step_s=1.0,
        ),
        EstimationMode(
            "paper-implicit",
            "eq. (11)-(15) with the implicit (set-valued) discretization of the sign terms",
            "sta", "implicit",
        ),
        EstimationMode(
            "sta-input",
            "STA observer that also integrates the known inputs B_i U_i (own and neighbours' "
            "ramps); implicit",
            "sta", "implicit", known_input=True, feedforward=True, slow_comfort_pole=True,
            shares="measured ε and input effect b·u",
        ),
        EstimationMode(
            "meter",
            "each building estimates its own (ε, ξ) from its power meter and eq. (3) "
            "(Luenberger observer with a bias state); neighbours share x̂; implicit",
            "meter", "implicit", feedforward=True, slow_comfort_pole=True,
            shares="estimated state (ε̂, ξ̂), b·u",
        ),
        EstimationMode(
            "meter-campus",
            "meter, plus a slow outer loop of the leader on the campus main meter that "
            "removes aggregate model error",
            "meter", "implicit", feedforward=True, slow_comfort_pole=True, campus_loop=True,
            shares="estimated state (ε̂, ξ̂), b·u",
        ),
        EstimationMode(
            "fd",
            "baseline: δ2 by finite difference of y^δ (the paper's eq. after (10))",
            "finite-difference", "explicit", recommended_step_s=1.0,
        ),
        EstimationMode(
            "fd-lowpass",
            "baseline: finite difference of y^δ through a first-order low-pass filter",
            "finite-difference", "explicit", lowpass=True, recommended_step_s=1.0,
        ),
        EstimationMode(
            "open-loop",
            "baseline: every building cuts an equal fraction R*/N of the commitment from its "
            "own baseline, no feedback",
            "open-loop", "explicit", shares="nothing (the commitment is broadcast)",
        ),
        EstimationMode(
            "fixed-offset",
            "baseline, common practice: every building's thermostat +1.1 °C while a "
            "reduction is committed, whatever its size, no feedback",
            "fixed-offset", "explicit", shares="nothing (it needs only the event's start and end)",
        ),
    )
}

DEFAULT_MODE = "meter-campus"
# what an edge agent runs: a baseline's followers would need the commitment, which only the
# leader hears (the simulator gives it to every building), so the baselines are the simulator's
AGENT_MODES = tuple(name for name, mode in MODES.items()
                    if mode.estimator not in BASELINE_ESTIMATORS)


def get_mode(name: str) -> EstimationMode:
    try:
        return MODES[name]
    except KeyError:
        raise ValueError(f"unknown mode {name!r}; choose one of {', '.join(MODES)}") from None
