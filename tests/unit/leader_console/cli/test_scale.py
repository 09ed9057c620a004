"""``--scale F``: a paper scenario at a campus's size (``plan``, ``start``, ``simulate`` and
``campus-launch``)."""

from __future__ import annotations

import datetime as dt

import pytest

from deploy import launch
from edge_agent.clock.calendar import CampusCalendar
from edge_agent.core.schedule import SCENARIOS, CommitmentSchedule
from leader_console.cli import build_parser
from leader_console.cli.args import schedule_from_args

CALENDAR = CampusCalendar("America/Denver")
DAY = ["--date", "2026-07-15"]


def schedule(argv: list[str]) -> tuple[str, str, CommitmentSchedule]:
    parser = build_parser("plan")
    args = parser.parse_args(["plan", *argv])
    return schedule_from_args(parser, args, CALENDAR)


def test_scale_multiplies_the_levels_and_keeps_the_times() -> None:
    label, description, scaled = schedule(["--scenario", "C", "--scale", "0.6", *DAY])
    paper = SCENARIOS["C"].on(CALENDAR, dt.date(2026, 7, 15))
    assert [c.level_kw for c in scaled.changes] == pytest.approx([180.0, 300.0, 0.0])
    assert [c.time_s for c in scaled.changes] == [c.time_s for c in paper.changes]
    assert label == "C×0.6" and "peak 300 kW" in description
    _, _, unscaled = schedule(["--scenario", "C", *DAY])
    assert unscaled.changes == paper.changes


@pytest.mark.parametrize(("argv", "message"), [
    (["--scale", "0"], "--scale: must be above 0 and at most 10, got '0'"),
    (["--scale", "nan"], "--scale: must be above 0 and at most 10, got 'nan'"),
    (["--reduce", "100kW", "--scale", "2"], "--scale is for --scenario"),
])
def test_bad_scales_are_one_line_errors(argv: list[str], message: str,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        schedule(argv)
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


def test_the_launcher_scales_only_a_plan_it_commits_through_the_console(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        launch.main(["--scale", "0.5", "--plan-via", "agent"])
    assert exit_.value.code == 2
    assert "--scale needs --plan-via console" in capsys.readouterr().err
    args = launch.build_parser().parse_args(["--scale", "0.5", "--record-dir", "/tmp/x"])
    assert args.scale == 0.5
