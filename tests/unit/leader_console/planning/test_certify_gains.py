"""`certify` says "ok" for observer gains only where the cited results cover them (issue 13)."""

from __future__ import annotations

from dataclasses import replace

import pytest
from campus_time import scenario_schedule

from edge_agent.core.modes import get_mode
from leader_console.planning.certify import certify, observer_gains_covered
from leader_console.simulation.simulate import Campus


@pytest.mark.parametrize(("k1", "k2", "moreno", "levant"), [
    (1.5, 1.1, False, True),  # Levant's setting: Seeber & Horn 2017
    (1.5, 40.0, False, False),  # k2 far above k1: neither result covers it
    (1.6, 1.1, False, False),  # a neighbour of Levant's pair is not what was proven
    (5.0, 2.0, True, False),  # 25 > 4·2·3/1 = 24: Moreno–Osorio
    (4.8, 2.0, False, False),  # 23.04 < 24: just outside
    (10.0, 1.0, False, False),  # k2 must exceed 1
])
def test_both_sides_of_each_condition(k1: float, k2: float, moreno: bool, levant: bool) -> None:
    assert observer_gains_covered(k1, k2) == (moreno, levant)


def observer_check(campus: Campus, k1: float, k2: float) -> tuple[bool, str]:
    control = campus.control.model_copy(update={"observer_k1": k1, "observer_k2": k2})
    cert = certify(replace(campus, control=control), get_mode("paper"), scenario_schedule("A"))
    (check,) = [c for c in cert.checks if c.name.startswith("observer gains")]
    return check.holds, check.detail


def test_certify_prints_ok_only_for_covered_pairs(campus: Campus) -> None:
    assert observer_check(campus, 1.5, 1.1)[0]
    holds, detail = observer_check(campus, 1.5, 40.0)
    assert not holds and "is not Levant's pair" in detail and "not met" in detail
    assert observer_check(campus, 5.0, 2.0)[0]
